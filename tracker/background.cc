#include "tracker/background.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/background_segm.hpp>
#include <vector>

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
    if (options_.min_region_fraction > 0) dropSmallRegions(mask);
    if (options_.fill_holes) fillHoles(mask);
  }

 private:
  BackgroundOptions options_;
  cv::Ptr<cv::BackgroundSubtractorMOG2> model_;
  // connectedComponentsWithStats writes into buffers kept across frames.
  void dropSmallRegions(cv::Mat& mask) {
    const int count =
        cv::connectedComponentsWithStats(mask, labels_, stats_, centroids_, 8, CV_32S);
    int best_area = 0;
    for (int c = 1; c < count; ++c)
      best_area = std::max(best_area, stats_.at<int>(c, cv::CC_STAT_AREA));
    if (count <= 2) return;  // none or one region: nothing to drop
    // A person often falls apart into a few regions (a forearm in front of a wall of its
    // colour): keep those of a fair size, drop the speckle.
    const int min_area = static_cast<int>(options_.min_region_fraction * best_area);
    keep_.assign(count, 0);
    bool drop_any = false;
    for (int c = 1; c < count; ++c) {
      keep_[c] = stats_.at<int>(c, cv::CC_STAT_AREA) >= min_area;
      drop_any = drop_any || !keep_[c];
    }
    if (!drop_any) return;
    for (int r = 0; r < mask.rows; ++r) {
      const int* label = labels_.ptr<int>(r);
      uchar* m = mask.ptr<uchar>(r);
      for (int c = 0; c < mask.cols; ++c)
        if (!keep_[label[c]]) m[c] = 0;
    }
  }

  // Background regions that do not reach the image border are holes.
  void fillHoles(cv::Mat& mask) {
    cv::bitwise_not(mask, inverse_);
    const int count =
        cv::connectedComponentsWithStats(inverse_, labels_, stats_, centroids_, 4, CV_32S);
    bool any_hole = false;
    hole_.assign(count, 0);
    for (int c = 1; c < count; ++c) {
      const int x = stats_.at<int>(c, cv::CC_STAT_LEFT), y = stats_.at<int>(c, cv::CC_STAT_TOP);
      const int w = stats_.at<int>(c, cv::CC_STAT_WIDTH), h = stats_.at<int>(c, cv::CC_STAT_HEIGHT);
      const bool border = x == 0 || y == 0 || x + w == mask.cols || y + h == mask.rows;
      hole_[c] = !border;
      any_hole = any_hole || !border;
    }
    if (!any_hole) return;
    for (int r = 0; r < mask.rows; ++r) {
      const int* label = labels_.ptr<int>(r);
      uchar* m = mask.ptr<uchar>(r);
      for (int c = 0; c < mask.cols; ++c)
        if (hole_[label[c]]) m[c] = 255;
    }
  }

  cv::Mat raw_, open_, close_;
  cv::Mat labels_, stats_, centroids_, inverse_;
  std::vector<uint8_t> hole_, keep_;
};

}  // namespace

void BackgroundOptions::Check() const {
  if (history_frames <= 0) throw Error("background: history_frames must be positive");
  if (variance_threshold <= 0) throw Error("background: variance_threshold must be positive");
  if (open_px < 0 || close_px < 0) throw Error("background: negative morphology size");
  if (!(min_region_fraction >= 0 && min_region_fraction < 1))
    throw Error("background: min_region_fraction must be in [0, 1)");
}

std::unique_ptr<BackgroundSegmenter> createMixtureSegmenter(const BackgroundOptions& options) {
  return std::make_unique<MixtureSegmenter>(options);
}

}  // namespace embody
