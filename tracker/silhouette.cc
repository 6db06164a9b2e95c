#include "tracker/silhouette.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <string>

#include "core/error.h"
#include "core/mesh_geometry.h"

namespace embody {
namespace {

// Kept per thread so that tracking frame after frame reuses the buffers.
struct Scratch {
  std::vector<std::vector<cv::Point>> contours;
  std::vector<float> arc_length;  // cumulative, along the dense contour
  cv::Mat background;             // inverted mask for the distance transform
};

Scratch& scratch() {
  thread_local Scratch s;
  return s;
}

void checkMask(const cv::Mat& mask, const char* function) {
  if (mask.empty() || mask.type() != CV_8UC1) {
    throw Error(std::string(function) +
                ": mask must be a non-empty CV_8UC1 image (8-bit, one channel, nonzero = "
                "person); got " +
                (mask.empty() ? std::string("an empty image")
                              : cv::typeToString(mask.type()) + " " + std::to_string(mask.cols) +
                                    "x" + std::to_string(mask.rows)));
  }
}

void checkAtLeastOne(int value, const char* field) {
  if (value < 1) {
    throw Error(std::string("SilhouetteOptions.") + field + " must be >= 1 (got " +
                std::to_string(value) + ")");
  }
}

Eigen::Vector2f toVector(const cv::Point& p) {
  return Eigen::Vector2f(static_cast<float>(p.x), static_cast<float>(p.y));
}

// Point at arc length `s` (any real: wraps around) along the closed polygon `contour`,
// whose cumulative segment lengths are `arc` (arc[0] = 0, arc.back() = perimeter).
Eigen::Vector2f pointAtArcLength(const std::vector<cv::Point>& contour,
                                 const std::vector<float>& arc, float s) {
  const float perimeter = arc.back();
  s = std::fmod(s, perimeter);
  if (s < 0) s += perimeter;
  // Segment j runs from contour[j] (at arc[j]) to contour[j + 1] (at arc[j + 1]).
  const auto upper = std::upper_bound(arc.begin() + 1, arc.end(), s);
  const size_t j = std::min<size_t>(upper - arc.begin() - 1, contour.size() - 1);
  const Eigen::Vector2f a = toVector(contour[j]);
  const Eigen::Vector2f b = toVector(contour[(j + 1) % contour.size()]);
  const float length = arc[j + 1] - arc[j];
  const float t = length > 0 ? (s - arc[j]) / length : 0.f;
  return a + t * (b - a);
}

// Pixels inside and on an outer contour of pixel centres (the region with its holes
// filled), by Pick's theorem: area + boundary points / 2 + 1. Each step of an 8-connected
// contour joins neighbouring pixels, so the boundary points are the steps.
int enclosedPixels(const std::vector<cv::Point>& contour) {
  if (contour.size() < 2) return static_cast<int>(contour.size());
  const int64_t twice_area = twiceSignedAreaExact(contour);
  return static_cast<int>((std::abs(twice_area) + static_cast<int64_t>(contour.size())) / 2 + 1);
}

// A one-pixel region has a contour of length 0: its outline is the pixel's square.
void singlePixelOutline(const cv::Point& p, Silhouette& out) {
  const Eigen::Vector2f centre = toVector(p);
  const Eigen::Vector2f directions[] = {{0, -1}, {-1, 0}, {0, 1}, {1, 0}};
  for (const Eigen::Vector2f& d : directions) {
    out.points_px.push_back(centre + 0.5f * d);
    out.normals.push_back(d);
  }
}

// Resamples the dense contour (8-connected foreground pixel centres) every ~step pixels,
// with normals from the chord over +-window pixels of arc length, and moves each point
// half a pixel outwards onto the foreground/background boundary.
void resampleContour(const std::vector<cv::Point>& contour, const SilhouetteOptions& options,
                     std::vector<float>& arc, Silhouette& out) {
  arc.resize(contour.size() + 1);
  arc[0] = 0;
  for (size_t i = 0; i < contour.size(); ++i) {
    const cv::Point& a = contour[i];
    const cv::Point& b = contour[(i + 1) % contour.size()];
    arc[i + 1] = arc[i] + static_cast<float>(std::hypot(b.x - a.x, b.y - a.y));
  }
  const int64_t twice_signed_area = twiceSignedAreaExact(contour);
  const float perimeter = arc.back();
  if (perimeter <= 0) {
    singlePixelOutline(contour.front(), out);
    return;
  }
  // Outward is to the right of the tangent (t.y, -t.x) when the shoelace area is
  // positive. A one-pixel-wide region has area 0; there either choice is outward,
  // because the contour runs along each side in opposite directions.
  const float outward_sign = twice_signed_area < 0 ? -1.f : 1.f;
  const int count = std::max(4, static_cast<int>(std::lround(perimeter / options.sample_step_px)));
  const float spacing = perimeter / static_cast<float>(count);
  const float window = static_cast<float>(options.normal_window_px);
  out.points_px.reserve(count);
  out.normals.reserve(count);
  for (int k = 0; k < count; ++k) {
    const float s = spacing * static_cast<float>(k);
    const Eigen::Vector2f point = pointAtArcLength(contour, arc, s);
    const Eigen::Vector2f tangent =
        pointAtArcLength(contour, arc, s + window) - pointAtArcLength(contour, arc, s - window);
    Eigen::Vector2f normal = outward_sign * Eigen::Vector2f(tangent.y(), -tangent.x());
    if (normal.norm() < 1e-6f) {
      // The chord vanishes at the tip of a spike thinner than the window: the spike's own
      // direction points out.
      normal = point - pointAtArcLength(contour, arc, s + window);
    }
    normal = normal.norm() > 1e-6f ? Eigen::Vector2f(normal.normalized()) : Eigen::Vector2f(0, -1);
    out.points_px.push_back(point + 0.5f * normal);
    out.normals.push_back(normal);
  }
}

}  // namespace

void SilhouetteOptions::Check() const {
  checkAtLeastOne(min_area_px, "min_area_px");
  checkAtLeastOne(sample_step_px, "sample_step_px");
  checkAtLeastOne(normal_window_px, "normal_window_px");
}

SilhouetteStatus extractSilhouette(const cv::Mat& mask, const SilhouetteOptions& options,
                                   Silhouette& out) {
  checkMask(mask, "extractSilhouette");
  options.Check();
  out.points_px.clear();
  out.normals.clear();
  out.area_px = 0;
  out.bounding_box = cv::Rect();
  out.touches_border = false;

  const int foreground_px = cv::countNonZero(mask);
  if (foreground_px == 0) return SilhouetteStatus::kEmpty;
  if (static_cast<size_t>(foreground_px) == mask.total()) {
    out.area_px = foreground_px;
    out.bounding_box = cv::Rect(0, 0, mask.cols, mask.rows);
    out.touches_border = true;
    return SilhouetteStatus::kAllForeground;
  }

  // Outer contours only: one per region not nested in another region's hole. Far cheaper
  // than labelling connected components.
  Scratch& s = scratch();
  cv::findContours(mask, s.contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  const std::vector<cv::Point>* largest = nullptr;
  for (const std::vector<cv::Point>& contour : s.contours) {
    const int area = enclosedPixels(contour);
    if (area > out.area_px) {
      out.area_px = area;
      largest = &contour;
    }
  }
  if (!largest) return SilhouetteStatus::kEmpty;  // cannot happen: there is foreground
  const cv::Rect box = cv::boundingRect(*largest);
  out.bounding_box = box;
  out.touches_border =
      box.x == 0 || box.y == 0 || box.br().x == mask.cols || box.br().y == mask.rows;
  if (out.area_px < options.min_area_px) return SilhouetteStatus::kTooSmall;
  resampleContour(*largest, options, s.arc_length, out);
  return SilhouetteStatus::kOk;
}

const char* toString(SilhouetteStatus status) {
  switch (status) {
    case SilhouetteStatus::kOk:
      return "ok";
    case SilhouetteStatus::kEmpty:
      return "empty mask";
    case SilhouetteStatus::kAllForeground:
      return "all foreground";
    case SilhouetteStatus::kTooSmall:
      return "region too small";
  }
  return "unknown";
}

void silhouetteDistance(const cv::Mat& mask, cv::Mat& outside_distance_px) {
  checkMask(mask, "silhouetteDistance");
  Scratch& s = scratch();
  // distanceTransform measures to the nearest zero pixel, so the foreground must be zero.
  cv::compare(mask, 0, s.background, cv::CMP_EQ);
  if (static_cast<size_t>(cv::countNonZero(s.background)) == mask.total()) {
    outside_distance_px.create(mask.size(), CV_32FC1);
    outside_distance_px.setTo(std::numeric_limits<float>::infinity());
    return;
  }
  cv::distanceTransform(s.background, outside_distance_px, cv::DIST_L2, cv::DIST_MASK_PRECISE,
                        CV_32F);
}

}  // namespace embody
