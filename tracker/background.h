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
  // One person is tracked: 8-connected regions smaller than this fraction of the largest
  // are dropped (speckle, a door moving; 0 keeps all), and holes inside the kept ones are
  // filled (clothes the colour of the wall behind). Off by default: on the bundled walk
  // they change the learned frames' IoU by 0.0002 (0.8489 -> 0.8491) and cost 4.9 ms a
  // 640x480 frame on top of the model's 3.2 (bench/background_bench.cc).
  double min_region_fraction = 0;
  bool fill_holes = false;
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
