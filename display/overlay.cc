#include "display/overlay.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "core/error.h"

namespace embody {

void drawOverlays(std::span<const Overlay> overlays, cv::Mat& bgr) {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    throw Error("drawOverlays: image must be a non-empty CV_8UC3 (BGR) image; got " +
                (bgr.empty() ? std::string("an empty image") : cv::typeToString(bgr.type())));
  }
  std::vector<cv::Point> points;
  for (const Overlay& overlay : overlays) {
    points.clear();
    for (const Eigen::Vector2f& p : overlay.points_px) {
      points.emplace_back(cvRound(p.x()), cvRound(p.y()));
    }
    if (overlay.as_points) {
      const int radius = static_cast<int>(std::lround(overlay.width / 2));
      for (const cv::Point& p : points) cv::circle(bgr, p, radius, overlay.colour_bgr, cv::FILLED);
    } else {
      const int thickness = std::max(1, static_cast<int>(std::lround(overlay.width)));
      cv::polylines(bgr, points, overlay.closed, overlay.colour_bgr, thickness);
    }
  }
}

}  // namespace embody
