#include "tracker/background.h"

#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>

#include "core/error.h"

namespace embody {
namespace {

class MixtureSegmenter final : public BackgroundSegmenter {
 public:
  explicit MixtureSegmenter(const BackgroundOptions& options) : options_(options) {
    options.Check();
    model_ = cv::createBackgroundSubtractorMOG2(options.history_frames, options.variance_threshold,
                                                options.suppress_shadows);
    if (options.open_px > 0) {
      open_ = cv::getStructuringElement(cv::MORPH_ELLIPSE, {options.open_px, options.open_px});
    }
    if (options.close_px > 0) {
      close_ = cv::getStructuringElement(cv::MORPH_ELLIPSE, {options.close_px, options.close_px});
    }
  }

  void apply(const cv::Mat& bgr, cv::Mat& mask) override {
    if (bgr.type() != CV_8UC3) throw Error("background segmentation needs a CV_8UC3 BGR frame");
    model_->apply(bgr, raw_);
    // MOG2 marks shadows 127: keep only confident foreground.
    cv::threshold(raw_, mask, 200, 255, cv::THRESH_BINARY);
    if (!open_.empty()) cv::morphologyEx(mask, mask, cv::MORPH_OPEN, open_);
    if (!close_.empty()) cv::morphologyEx(mask, mask, cv::MORPH_CLOSE, close_);
  }

 private:
  BackgroundOptions options_;
  cv::Ptr<cv::BackgroundSubtractorMOG2> model_;
  cv::Mat raw_, open_, close_;
};

}  // namespace

void BackgroundOptions::Check() const {
  if (history_frames <= 0) throw Error("background: history_frames must be positive");
  if (variance_threshold <= 0) throw Error("background: variance_threshold must be positive");
  if (open_px < 0 || close_px < 0) throw Error("background: negative morphology size");
}

std::unique_ptr<BackgroundSegmenter> createMixtureSegmenter(const BackgroundOptions& options) {
  return std::make_unique<MixtureSegmenter>(options);
}

}  // namespace embody
