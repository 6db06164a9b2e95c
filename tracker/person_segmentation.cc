#include "tracker/person_segmentation.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <utility>

#include "core/error.h"

namespace embody {
namespace {

constexpr const char* kWhat = "PersonSegmenter::segment";

// cv::grabCut's k-means splits each side's seeds into 5 clusters: it needs at least that
// many pixels, and a few more to make the clusters meaningful.
constexpr int kMinColourSamples = 10;
// Work crops of at least this many pixels start their colour models from a 2x subsample.
constexpr int kSubsampledInitPx = 4096;

// Limb segments between markers: COCO's skeleton, and the model's anchors to their
// neighbours. Each lies inside the body whatever the pose (a hand to the pelvis would not).
constexpr std::array<std::pair<Marker, Marker>, 23> kLimbSegments{{
    {Marker::kLeftShoulder, Marker::kRightShoulder},
    {Marker::kLeftShoulder, Marker::kLeftElbow},
    {Marker::kLeftElbow, Marker::kLeftWrist},
    {Marker::kRightShoulder, Marker::kRightElbow},
    {Marker::kRightElbow, Marker::kRightWrist},
    {Marker::kLeftShoulder, Marker::kLeftHip},
    {Marker::kRightShoulder, Marker::kRightHip},
    {Marker::kLeftHip, Marker::kRightHip},
    {Marker::kLeftHip, Marker::kLeftKnee},
    {Marker::kLeftKnee, Marker::kLeftAnkle},
    {Marker::kRightHip, Marker::kRightKnee},
    {Marker::kRightKnee, Marker::kRightAnkle},
    {Marker::kNose, Marker::kLeftEye},
    {Marker::kNose, Marker::kRightEye},
    {Marker::kLeftEye, Marker::kLeftEar},
    {Marker::kRightEye, Marker::kRightEar},
    {Marker::kLeftWrist, Marker::kLeftHand},
    {Marker::kRightWrist, Marker::kRightHand},
    {Marker::kLeftAnkle, Marker::kLeftFoot},
    {Marker::kRightAnkle, Marker::kRightFoot},
    {Marker::kPelvis, Marker::kLeftHip},
    {Marker::kPelvis, Marker::kRightHip},
    {Marker::kHeadTop, Marker::kNose},
}};

std::string describe(const cv::Mat& m) {
  return m.empty() ? std::string("an empty image")
                   : cv::typeToString(m.type()) + " " + std::to_string(m.cols) + "x" +
                         std::to_string(m.rows);
}

void checkMaskInput(const cv::Mat& mask, const cv::Mat& image, const char* what) {
  if (mask.type() != CV_8UC1 || mask.size() != image.size()) {
    throw Error(std::string(kWhat) + ": the " + what + " must be CV_8UC1 of the image's size " +
                std::to_string(image.cols) + "x" + std::to_string(image.rows) + "; got " +
                describe(mask));
  }
}

void checkRange(bool ok, const char* field, const std::string& rule, double value) {
  if (!ok) {
    throw Error(std::string("PersonSegmentationOptions::") + field + " must be " + rule + "; got " +
                std::to_string(value));
  }
}

// Restores cv::theRNG() when GrabCut returns or throws.
class RngGuard {
 public:
  explicit RngGuard(uint64_t seed) : saved_(cv::theRNG().state) { cv::theRNG().state = seed; }
  ~RngGuard() { cv::theRNG().state = saved_; }
  RngGuard(const RngGuard&) = delete;
  RngGuard& operator=(const RngGuard&) = delete;

 private:
  uint64_t saved_;
};

// 255 where GrabCut's label is (probable) foreground: GC_FGD = 1, GC_PR_FGD = 3.
void foregroundOf(const cv::Mat& labels, cv::Mat& mask) {
  mask.create(labels.size(), CV_8UC1);
  for (int y = 0; y < labels.rows; ++y) {
    const uint8_t* l = labels.ptr<uint8_t>(y);
    uint8_t* m = mask.ptr<uint8_t>(y);
    for (int x = 0; x < labels.cols; ++x) m[x] = (l[x] & 1) ? 255 : 0;
  }
}

int countForeground(const cv::Mat& labels) {
  int n = 0;
  for (int y = 0; y < labels.rows; ++y) {
    const uint8_t* l = labels.ptr<uint8_t>(y);
    for (int x = 0; x < labels.cols; ++x) n += l[x] & 1;
  }
  return n;
}

// The bounding box of the probable labels, grown by a pixel and clipped to the labels.
cv::Rect openBox(const cv::Mat& labels) {
  int x0 = labels.cols, y0 = labels.rows, x1 = -1, y1 = -1;
  for (int y = 0; y < labels.rows; ++y) {
    const uint8_t* l = labels.ptr<uint8_t>(y);
    for (int x = 0; x < labels.cols; ++x) {
      if (l[x] == cv::GC_PR_BGD || l[x] == cv::GC_PR_FGD) {
        x0 = std::min(x0, x), x1 = std::max(x1, x);
        y0 = std::min(y0, y), y1 = std::max(y1, y);
      }
    }
  }
  if (x1 < 0) return {};
  return cv::Rect(x0 - 1, y0 - 1, x1 - x0 + 3, y1 - y0 + 3) &
         cv::Rect(0, 0, labels.cols, labels.rows);
}

}  // namespace

void PersonSegmentationOptions::Check() const {
  const auto finite_nonneg = [](double v) { return std::isfinite(v) && v >= 0; };
  checkRange(finite_nonneg(probable_foreground_erosion), "probable_foreground_erosion",
             ">= 0 and finite", probable_foreground_erosion);
  checkRange(finite_nonneg(sure_foreground_erosion) &&
                 sure_foreground_erosion >= probable_foreground_erosion,
             "sure_foreground_erosion", ">= probable_foreground_erosion and finite",
             sure_foreground_erosion);
  checkRange(std::isfinite(band_margin) && band_margin > 0, "band_margin", "positive and finite",
             band_margin);
  checkRange(finite_nonneg(context_margin), "context_margin", ">= 0 and finite", context_margin);
  checkRange(marker_line_px >= 1, "marker_line_px", ">= 1", marker_line_px);
  checkRange(min_marker_confidence >= 0 && min_marker_confidence <= 1, "min_marker_confidence",
             "in [0, 1]", min_marker_confidence);
  checkRange(iterations >= 1, "iterations", ">= 1", iterations);
  checkRange(work_size_px == 0 || work_size_px >= 32, "work_size_px", "0 or >= 32", work_size_px);
  checkRange(upsampling == SegmentationUpsampling::kThreshold ||
                 upsampling == SegmentationUpsampling::kGrabCutBand ||
                 upsampling == SegmentationUpsampling::kLocalColour,
             "upsampling", "kThreshold, kGrabCutBand or kLocalColour",
             static_cast<int>(upsampling));
  checkRange(refine_band_px >= 1, "refine_band_px", ">= 1", refine_band_px);
  checkRange(min_component_overlap >= 0 && min_component_overlap <= 1, "min_component_overlap",
             "in [0, 1]", min_component_overlap);
  checkRange(max_hole_fraction >= 0 && max_hole_fraction <= 1, "max_hole_fraction", "in [0, 1]",
             max_hole_fraction);
}

void PersonSegmenter::segment(const cv::Mat& image, const cv::Mat& footprint,
                              const PersonSegmentationOptions& options, cv::Mat& mask) {
  segment(image, footprint, {}, cv::Mat(), options, mask);
}

void PersonSegmenter::segment(const cv::Mat& image, const cv::Mat& footprint,
                              const std::vector<ImageMarker>& markers, const cv::Mat& valid_region,
                              const PersonSegmentationOptions& options, cv::Mat& mask) {
  options.Check();
  if (image.empty() || image.type() != CV_8UC3) {
    throw Error(std::string(kWhat) + ": the image must be a non-empty CV_8UC3 BGR image; got " +
                describe(image));
  }
  if (footprint.empty()) throw Error(std::string(kWhat) + ": the footprint is empty");
  checkMaskInput(footprint, image, "footprint");
  if (!valid_region.empty()) checkMaskInput(valid_region, image, "valid region");
  for (const ImageMarker& m : markers) {
    if (!m.pixel.allFinite()) {
      throw Error(std::string(kWhat) + ": marker " + std::string(markerName(m.marker)) +
                  " is not finite");
    }
  }
  stats_ = PersonSegmentationStats();
  stats_.footprint_px = cv::countNonZero(footprint);
  if (stats_.footprint_px == 0) {
    throw Error(std::string(kWhat) + ": the footprint has no pixels (nothing to seed GrabCut)");
  }
  if (!valid_region.empty()) {
    cv::bitwise_and(footprint, valid_region, full_labels_);
    if (cv::countNonZero(full_labels_) == 0) {
      throw Error(std::string(kWhat) + ": the footprint has no pixels in the valid region");
    }
  }

  // The crop: the band's bounding box plus the context of sure background.
  const cv::Rect box = cv::boundingRect(footprint);
  const double extent_px = std::max(box.width, box.height);
  const int margin =
      static_cast<int>(std::ceil((options.band_margin + options.context_margin) * extent_px)) + 2;
  const cv::Rect crop =
      cv::Rect(box.x - margin, box.y - margin, box.width + 2 * margin, box.height + 2 * margin) &
      cv::Rect(0, 0, image.cols, image.rows);
  stats_.crop = crop;
  const int longer = std::max(crop.width, crop.height);
  cv::Size work_size = crop.size();
  if (options.work_size_px > 0 && longer > options.work_size_px) {
    const double s = static_cast<double>(options.work_size_px) / longer;
    work_size = cv::Size(std::max(1, static_cast<int>(std::lround(crop.width * s))),
                         std::max(1, static_cast<int>(std::lround(crop.height * s))));
  }
  const bool downscaled = work_size != crop.size();
  stats_.scale = downscaled ? static_cast<double>(work_size.height) / crop.height : 1.0;

  // Full-resolution crops, binary (the footprint may be 0/1 or 0/255), and the distance of
  // every crop pixel to the footprint (the band).
  cv::compare(footprint(crop), 0, footprint_crop_, cv::CMP_NE);
  if (valid_region.empty()) {
    valid_crop_.release();
  } else {
    cv::compare(valid_region(crop), 0, valid_crop_, cv::CMP_NE);
  }
  cv::compare(footprint_crop_, 0, full_labels_, cv::CMP_EQ);
  cv::distanceTransform(full_labels_, full_outside_px_, cv::DIST_L2, cv::DIST_MASK_5);

  const cv::Mat image_crop = image(crop);
  cv::Mat work_image;  // a view of the caller's image, or our downscaled copy
  if (downscaled) {
    cv::resize(image_crop, work_image_, work_size, 0, 0, cv::INTER_AREA);
    cv::resize(footprint_crop_, upsampled_, work_size, 0, 0, cv::INTER_AREA);
    // Half-covered work pixels belong to the footprint; a footprint thinner than a work
    // pixel everywhere keeps every touched pixel.
    cv::threshold(upsampled_, work_footprint_, 127, 255, cv::THRESH_BINARY);
    if (cv::countNonZero(work_footprint_) == 0) {
      cv::threshold(upsampled_, work_footprint_, 0, 255, cv::THRESH_BINARY);
    }
    if (valid_crop_.empty()) {
      work_valid_.release();
    } else {  // a work pixel is valid only when (nearly) all of it is
      cv::resize(valid_crop_, upsampled_, work_size, 0, 0, cv::INTER_AREA);
      cv::threshold(upsampled_, work_valid_, 250, 255, cv::THRESH_BINARY);
    }
    work_image = work_image_;
  } else {
    footprint_crop_.copyTo(work_footprint_);
    if (valid_crop_.empty()) {
      work_valid_.release();
    } else {
      valid_crop_.copyTo(work_valid_);
    }
    work_image = image_crop;
  }

  makeSeeds(markers, options, extent_px);

  {
    const RngGuard rng(options.rng_seed);
    // k-means, GrabCut's start of the colour models, on every other pixel in each direction
    // of a larger crop: the clusters barely change and cost a quarter (its cost is about
    // half an iteration's on the whole crop).
    bool subsampled = false;
    if (work_size.area() >= kSubsampledInitPx) {
      const cv::Size half((work_size.width + 1) / 2, (work_size.height + 1) / 2);
      cv::resize(seeds_, labels_, half, 0, 0, cv::INTER_NEAREST);
      const int foreground = countForeground(labels_);
      subsampled = foreground >= kMinColourSamples &&
                   labels_.rows * labels_.cols - foreground >= kMinColourSamples;
    }
    if (subsampled) {
      cv::resize(work_image, init_image_, labels_.size(), 0, 0, cv::INTER_AREA);
      cv::grabCut(init_image_, labels_, cv::Rect(), bgd_model_, fgd_model_, 0,
                  cv::GC_INIT_WITH_MASK);
      seeds_.copyTo(labels_);
      cv::grabCut(work_image, labels_, cv::Rect(), bgd_model_, fgd_model_, options.iterations,
                  cv::GC_EVAL);
    } else {
      seeds_.copyTo(labels_);
      cv::grabCut(work_image, labels_, cv::Rect(), bgd_model_, fgd_model_, options.iterations,
                  cv::GC_INIT_WITH_MASK);
    }
    foregroundOf(labels_, work_person_);
    if (!downscaled) {
      work_person_.copyTo(crop_person_);
    } else {
      cv::resize(work_person_, upsampled_, crop.size(), 0, 0, cv::INTER_LINEAR);
      cv::threshold(upsampled_, crop_person_, 127, 255, cv::THRESH_BINARY);
      if (options.upsampling != SegmentationUpsampling::kThreshold) {
        // The upsampled outline is uncertain by a work pixel: only a band around it is
        // decided again, at full resolution, by the colour models just learnt (frozen).
        const int r =
            std::max(options.refine_band_px, static_cast<int>(std::ceil(1.0 / stats_.scale)));
        const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, {2 * r + 1, 2 * r + 1});
        cv::dilate(crop_person_, grown_, kernel);
        cv::erode(crop_person_, shrunk_, kernel);
        full_labels_.create(crop.size(), CV_8UC1);
        const float band_px = static_cast<float>(options.band_margin * extent_px);
        for (int y = 0; y < crop.height; ++y) {
          const uint8_t* c = crop_person_.ptr<uint8_t>(y);
          const uint8_t* g = grown_.ptr<uint8_t>(y);
          const uint8_t* s = shrunk_.ptr<uint8_t>(y);
          const float* d = full_outside_px_.ptr<float>(y);
          const uint8_t* v = valid_crop_.empty() ? nullptr : valid_crop_.ptr<uint8_t>(y);
          uint8_t* l = full_labels_.ptr<uint8_t>(y);
          for (int x = 0; x < crop.width; ++x) {
            if (!g[x] || d[x] > band_px || (v && !v[x])) {
              l[x] = cv::GC_BGD;
            } else if (s[x]) {
              l[x] = cv::GC_FGD;
            } else {
              l[x] = c[x] ? cv::GC_PR_FGD : cv::GC_PR_BGD;
            }
          }
        }
        // Only the band's bounding box (and a pixel of sure labels around it): GrabCut's graph
        // costs as much for a sure pixel as for an open one.
        const cv::Rect open = openBox(full_labels_);
        if (!open.empty()) {
          cv::Mat labels = full_labels_(open);
          if (options.upsampling == SegmentationUpsampling::kGrabCutBand) {
            cv::grabCut(image_crop(open), labels, cv::Rect(), bgd_model_, fgd_model_, 1,
                        cv::GC_EVAL_FREEZE_MODEL);
          } else {
            refineByLocalColour(image_crop(open), 2 * r + 2, labels);
          }
        }
        foregroundOf(full_labels_, crop_person_);
      }
    }
  }

  postProcess(options, extent_px);
  mask.create(image.size(), CV_8UC1);
  mask.setTo(0);
  crop_person_.copyTo(mask(crop));
  stats_.mask_px = cv::countNonZero(crop_person_);
}

void PersonSegmenter::refineByLocalColour(const cv::Mat& image, int radius, cv::Mat& labels) {
  // Colour sums and counts of the sure pixels on either side, over (2 radius + 1)^2 windows.
  image.convertTo(colour_, CV_32FC3);
  fg_colour_.create(labels.size(), CV_32FC3);
  bg_colour_.create(labels.size(), CV_32FC3);
  fg_weight_.create(labels.size(), CV_32FC1);
  bg_weight_.create(labels.size(), CV_32FC1);
  for (int y = 0; y < labels.rows; ++y) {
    const uint8_t* l = labels.ptr<uint8_t>(y);
    const cv::Vec3f* c = colour_.ptr<cv::Vec3f>(y);
    cv::Vec3f* fc = fg_colour_.ptr<cv::Vec3f>(y);
    cv::Vec3f* bc = bg_colour_.ptr<cv::Vec3f>(y);
    float* fw = fg_weight_.ptr<float>(y);
    float* bw = bg_weight_.ptr<float>(y);
    for (int x = 0; x < labels.cols; ++x) {
      fw[x] = l[x] == cv::GC_FGD ? 1.f : 0.f;
      bw[x] = l[x] == cv::GC_BGD ? 1.f : 0.f;
      fc[x] = c[x] * fw[x];
      bc[x] = c[x] * bw[x];
    }
  }
  const cv::Size window(2 * radius + 1, 2 * radius + 1);
  for (cv::Mat* m : {&fg_colour_, &bg_colour_, &fg_weight_, &bg_weight_}) {
    cv::boxFilter(*m, *m, -1, window, cv::Point(-1, -1), false, cv::BORDER_CONSTANT);
  }
  // Each open pixel joins the side whose local mean colour is nearer.
  for (int y = 0; y < labels.rows; ++y) {
    uint8_t* l = labels.ptr<uint8_t>(y);
    const cv::Vec3f* c = colour_.ptr<cv::Vec3f>(y);
    const cv::Vec3f* fc = fg_colour_.ptr<cv::Vec3f>(y);
    const cv::Vec3f* bc = bg_colour_.ptr<cv::Vec3f>(y);
    const float* fw = fg_weight_.ptr<float>(y);
    const float* bw = bg_weight_.ptr<float>(y);
    for (int x = 0; x < labels.cols; ++x) {
      if ((l[x] != cv::GC_PR_FGD && l[x] != cv::GC_PR_BGD) || fw[x] < 0.5f || bw[x] < 0.5f) {
        continue;  // sure, or one side unseen nearby: the upsampled label stands
      }
      const double to_fg = cv::norm(c[x] - fc[x] / fw[x], cv::NORM_L2SQR);
      const double to_bg = cv::norm(c[x] - bc[x] / bw[x], cv::NORM_L2SQR);
      l[x] = to_fg < to_bg ? cv::GC_PR_FGD : cv::GC_PR_BGD;
    }
  }
}

void PersonSegmenter::makeSeeds(const std::vector<ImageMarker>& markers,
                                const PersonSegmentationOptions& options, double extent_px) {
  const cv::Size size = work_footprint_.size();
  const cv::Rect crop = stats_.crop;
  const double scale_x = static_cast<double>(size.width) / crop.width;
  const double scale_y = static_cast<double>(size.height) / crop.height;
  const double work_extent = extent_px * stats_.scale;
  const float sure_px = static_cast<float>(options.sure_foreground_erosion * work_extent);
  const float probable_px = static_cast<float>(options.probable_foreground_erosion * work_extent);
  const float band_px = static_cast<float>(options.band_margin * work_extent);

  // Distances (work pixels) from each footprint pixel to the nearest pixel outside, and
  // from each pixel outside to the nearest footprint pixel.
  cv::distanceTransform(work_footprint_, inside_px_, cv::DIST_L2, cv::DIST_MASK_5);
  cv::compare(work_footprint_, 0, marker_lines_, cv::CMP_EQ);
  cv::distanceTransform(marker_lines_, outside_px_, cv::DIST_L2, cv::DIST_MASK_5);

  // Limb segments, in work pixels (1/16 pixel fixed point).
  marker_lines_.create(size, CV_8UC1);
  marker_lines_.setTo(0);
  std::array<std::optional<Eigen::Vector2d>, kMarkerCount> at;
  for (const ImageMarker& m : markers) {
    if (m.confidence < options.min_marker_confidence) continue;
    const int i = static_cast<int>(m.marker);
    if (i < 0 || i >= kMarkerCount) continue;
    // Clamped far outside the crop so that the fixed point cannot overflow.
    at[i] = Eigen::Vector2d(std::clamp((m.pixel.x() - crop.x + 0.5) * scale_x - 0.5, -1e5, 1e5),
                            std::clamp((m.pixel.y() - crop.y + 0.5) * scale_y - 0.5, -1e5, 1e5));
  }
  const auto fixed = [](const Eigen::Vector2d& p) {
    return cv::Point(static_cast<int>(std::lround(p.x() * 16)),
                     static_cast<int>(std::lround(p.y() * 16)));
  };
  for (const auto& [a, b] : kLimbSegments) {
    const auto& pa = at[static_cast<int>(a)];
    const auto& pb = at[static_cast<int>(b)];
    if (pa && pb) {
      cv::line(marker_lines_, fixed(*pa), fixed(*pb), 255, options.marker_line_px, cv::LINE_8, 4);
    }
  }

  seeds_.create(size, CV_8UC1);
  int fg = 0, bg = 0;
  for (int y = 0; y < size.height; ++y) {
    const uint8_t* f = work_footprint_.ptr<uint8_t>(y);
    const float* in = inside_px_.ptr<float>(y);
    const float* out = outside_px_.ptr<float>(y);
    const uint8_t* v = work_valid_.empty() ? nullptr : work_valid_.ptr<uint8_t>(y);
    const uint8_t* line = marker_lines_.ptr<uint8_t>(y);
    uint8_t* s = seeds_.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x) {
      uint8_t label;
      if (v && !v[x]) {
        label = cv::GC_BGD;
      } else if (f[x]) {
        label = in[x] > sure_px ? cv::GC_FGD : in[x] > probable_px ? cv::GC_PR_FGD : cv::GC_PR_BGD;
      } else {
        label = out[x] <= band_px ? cv::GC_PR_BGD : cv::GC_BGD;
      }
      if (line[x] && label != cv::GC_BGD) label = cv::GC_FGD;
      s[x] = label;
      (label & 1 ? fg : bg) += 1;
    }
  }
  // A footprint too thin for its erosion: all of it is probable foreground.
  if (fg == 0) {
    for (int y = 0; y < size.height; ++y) {
      const uint8_t* f = work_footprint_.ptr<uint8_t>(y);
      uint8_t* s = seeds_.ptr<uint8_t>(y);
      for (int x = 0; x < size.width; ++x) {
        if (f[x] && s[x] == cv::GC_PR_BGD) s[x] = cv::GC_PR_FGD;
      }
    }
  }
  for (int y = 0; y < size.height; ++y) {
    const uint8_t* s = seeds_.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x) {
      switch (s[x]) {
        case cv::GC_FGD:
          ++stats_.sure_foreground_px;
          break;
        case cv::GC_PR_FGD:
          ++stats_.probable_foreground_px;
          break;
        case cv::GC_PR_BGD:
          ++stats_.probable_background_px;
          break;
        default:
          ++stats_.sure_background_px;
          break;
      }
    }
  }
  const int foreground = stats_.sure_foreground_px + stats_.probable_foreground_px;
  const int background = stats_.sure_background_px + stats_.probable_background_px;
  if (foreground < kMinColourSamples) {
    throw Error(std::string(kWhat) + ": the footprint gives " + std::to_string(foreground) +
                " foreground seed pixels at GrabCut's scale; at least " +
                std::to_string(kMinColourSamples) + " are needed for a colour model");
  }
  if (background < kMinColourSamples) {
    throw Error(std::string(kWhat) + ": the footprint leaves " + std::to_string(background) +
                " background pixels in the image; at least " + std::to_string(kMinColourSamples) +
                " are needed for a colour model");
  }
}

void PersonSegmenter::postProcess(const PersonSegmentationOptions& options, double extent_px) {
  const cv::Size size = crop_person_.size();
  // Never beyond the band, never outside the valid region (upsampling may spill a pixel).
  const float band_px = static_cast<float>(options.band_margin * extent_px);
  for (int y = 0; y < size.height; ++y) {
    const float* d = full_outside_px_.ptr<float>(y);
    const uint8_t* v = valid_crop_.empty() ? nullptr : valid_crop_.ptr<uint8_t>(y);
    uint8_t* p = crop_person_.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x) {
      if (d[x] > band_px || (v && !v[x])) p[x] = 0;
    }
  }

  // Connected components that overlap the footprint.
  const int footprint_px = cv::countNonZero(footprint_crop_);
  int n = cv::connectedComponentsWithStats(crop_person_, components_, component_stats_, centroids_,
                                           8, CV_32S);
  overlap_.assign(n, 0);
  for (int y = 0; y < size.height; ++y) {
    const int* c = components_.ptr<int>(y);
    const uint8_t* f = footprint_crop_.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x) overlap_[c[x]] += f[x] ? 1 : 0;
  }
  keep_.assign(n, 0);
  for (int i = 1; i < n; ++i) {
    const int area = component_stats_.at<int>(i, cv::CC_STAT_AREA);
    keep_[i] = overlap_[i] > 0 && (overlap_[i] >= options.min_component_overlap * footprint_px ||
                                   2 * overlap_[i] >= area);
    (keep_[i] ? stats_.components_kept : stats_.components_dropped) += 1;
  }
  int mask_px = 0;
  for (int y = 0; y < size.height; ++y) {
    const int* c = components_.ptr<int>(y);
    uint8_t* p = crop_person_.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x) {
      p[x] = keep_[c[x]] ? 255 : 0;
      mask_px += p[x] ? 1 : 0;
    }
  }

  // Holes: background components (4-neighbours, the dual of the foreground's 8) that do not
  // reach the crop's edge. The crop reaches past the band except at the image's edge, where
  // a region enclosed by the person and the edge is no hole.
  cv::compare(crop_person_, 0, grown_, cv::CMP_EQ);
  n = cv::connectedComponentsWithStats(grown_, components_, component_stats_, centroids_, 4,
                                       CV_32S);
  overlap_.assign(n, 0);
  for (int y = 0; y < size.height; ++y) {
    const int* c = components_.ptr<int>(y);
    const uint8_t* f = footprint_crop_.ptr<uint8_t>(y);
    for (int x = 0; x < size.width; ++x) overlap_[c[x]] += f[x] ? 1 : 0;
  }
  keep_.assign(n, 0);  // here: fill
  for (int i = 1; i < n; ++i) {
    const int left = component_stats_.at<int>(i, cv::CC_STAT_LEFT);
    const int top = component_stats_.at<int>(i, cv::CC_STAT_TOP);
    const int width = component_stats_.at<int>(i, cv::CC_STAT_WIDTH);
    const int height = component_stats_.at<int>(i, cv::CC_STAT_HEIGHT);
    const int area = component_stats_.at<int>(i, cv::CC_STAT_AREA);
    const bool at_edge =
        left == 0 || top == 0 || left + width == size.width || top + height == size.height;
    if (at_edge) continue;
    keep_[i] = area <= options.max_hole_fraction * mask_px || 2 * overlap_[i] >= area;
    stats_.holes_filled += keep_[i];
  }
  if (stats_.holes_filled > 0) {
    for (int y = 0; y < size.height; ++y) {
      const int* c = components_.ptr<int>(y);
      uint8_t* p = crop_person_.ptr<uint8_t>(y);
      for (int x = 0; x < size.width; ++x) {
        if (keep_[c[x]]) p[x] = 255;
      }
    }
  }
}

}  // namespace embody
