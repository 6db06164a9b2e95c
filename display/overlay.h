// 2D overlays on a camera frame (silhouette contours, projected joints, mesh outlines): what
// the Viewer draws on screen, and drawOverlays() draws into an image for screenshots and
// written frames.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

namespace embody {

// A polyline or a set of points in image pixels (the frame's coordinates, pixel centres at
// integers), drawn on top of the frame.
struct Overlay {
  std::vector<Eigen::Vector2f> points_px;
  cv::Scalar colour_bgr;  // 0..255 per channel
  // Line width or point size: window pixels in the Viewer, image pixels in drawOverlays().
  float width = 2;
  bool closed = false;     // join the last point back to the first
  bool as_points = false;  // a dot at each point instead of a polyline
};

// Draws `overlays` in order into `bgr` (CV_8UC3) at the image's own scale, points rounded to
// the nearest pixel: polylines round(width) pixels wide (at least 1), dots as filled discs
// of radius round(width / 2). The Viewer draws square dots instead. Throws embody::Error
// for an image of another type.
void drawOverlays(std::span<const Overlay> overlays, cv::Mat& bgr);

}  // namespace embody
