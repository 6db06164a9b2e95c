// Background segmentation of a static camera's frames: a person mask per frame.
// Interface + factory, like OpenCV's BackgroundSubtractor; state lives in the .cc.
#pragma once

#include <memory>
#include <opencv2/core/mat.hpp>

namespace embody {

struct BackgroundOptions {
  int history_frames = 120;        // frames the background model remembers
  double variance_threshold = 24;  // squared Mahalanobis distance to call a pixel foreground
  bool suppress_shadows = true;    // shadows (darker, same chroma) count as background
  int open_px = 3;                 // morphological opening, removes speckle
  int close_px = 7;                // closing, fills small holes in the person
  void Check() const;
};

class BackgroundSegmenter {
 public:
  virtual ~BackgroundSegmenter() = default;
  // Updates the model with a BGR frame and writes the person mask (CV_8UC1, 0/255).
  // `mask` is reused across calls.
  virtual void apply(const cv::Mat& bgr, cv::Mat& mask) = 0;
};

// Gaussian-mixture background model (Zivkovic, ICPR 2004) with morphological clean-up.
std::unique_ptr<BackgroundSegmenter> createMixtureSegmenter(const BackgroundOptions& options = {});

}  // namespace embody
