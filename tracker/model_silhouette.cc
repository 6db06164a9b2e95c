#include "tracker/model_silhouette.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "core/error.h"
#include "core/mesh_geometry.h"

namespace embody {
namespace {

void checkMesh(const Vertices& vertices, const Triangles& triangles, const char* function) {
  if (vertices.rows() == 0 || triangles.rows() == 0) {
    throw Error(std::string(function) + ": empty mesh (" + std::to_string(vertices.rows()) +
                " vertices, " + std::to_string(triangles.rows()) + " triangles)");
  }
  checkTriangleIndices(vertices, triangles, function);
}

void checkCamera(const ImageCamera& camera, const char* function) {
  if (camera.width < 1 || camera.height < 1) {
    throw Error(std::string(function) + ": camera size " + std::to_string(camera.width) + "x" +
                std::to_string(camera.height) + " must be positive");
  }
}

void checkMask(const cv::Mat& mask, const char* what, const char* function) {
  if (mask.empty() || mask.type() != CV_8UC1) {
    throw Error(std::string(function) + ": " + what + " must be a non-empty CV_8UC1 image; got " +
                (mask.empty() ? std::string("an empty image")
                              : cv::typeToString(mask.type()) + " " + std::to_string(mask.cols) +
                                    "x" + std::to_string(mask.rows)));
  }
}

// Image pixel -> mask pixel for a mask downscaled by n (block centres, as INTER_AREA).
inline Eigen::Vector2d toMask(const Eigen::Vector2d& pixel, double n) {
  return (pixel.array() + 0.5) / n - 0.5;
}

// Projects every vertex (image pixels) and, for perspective, marks those in front of
// min_depth_m as usable.
void projectAll(const Vertices& vertices, const ImageCamera& camera, double min_depth_m,
                std::vector<Eigen::Vector2d>& pixels, std::vector<uint8_t>& usable) {
  const Eigen::Index n = vertices.rows();
  pixels.resize(n);
  usable.assign(n, 1);
  const Eigen::Matrix3d R = camera.cam_from_world.linear();
  const Eigen::Vector3d t = camera.cam_from_world.translation();
  if (camera.isPerspective()) {
    const Eigen::Matrix3d KR = camera.K * R;
    const Eigen::Vector3d Kt = camera.K * t;
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Vector3d q = KR * vertices.row(i).transpose() + Kt;
      // K(2,2) = 1 and K's last row is (0,0,1): q.z() is the camera depth.
      if (!(q.z() >= min_depth_m)) {
        usable[i] = 0;
        pixels[i].setZero();
        continue;
      }
      pixels[i] = q.head<2>() / q.z();
    }
  } else {
    const Eigen::Matrix<double, 2, 3> SR = camera.scale_px_per_m * R.topRows<2>();
    const Eigen::Vector2d offset = camera.scale_px_per_m * t.head<2>() + camera.principal_px;
    for (Eigen::Index i = 0; i < n; ++i) pixels[i] = SR * vertices.row(i).transpose() + offset;
  }
}

// floor and ceil of x in (-2^31, 2^31) without a libm call (baseline x86-64 has no
// SSE4.1 rounding instruction): the rasteriser calls them per row.
inline int floorSmall(double x) {
  const int t = static_cast<int>(x);
  return t - (x < t);
}
inline int ceilSmall(double x) {
  const int t = static_cast<int>(x);
  return t + (x > t);
}

// Most spans of a dense mesh are a few pixels: a plain loop beats a call to memset.
inline void fillSpan(uint8_t* p, int n) {
  if (n > 32) {
    std::memset(p, 255, static_cast<size_t>(n));
    return;
  }
  for (int i = 0; i < n; ++i) p[i] = 255;
}

// Fills every mask pixel whose centre is inside or on the triangle (a, b, c), mask pixels:
// scanlines between the edge from the top to the bottom vertex and the two others.
void fillTriangle(Eigen::Vector2d a, Eigen::Vector2d b, Eigen::Vector2d c, cv::Mat& mask) {
  if (!(a.allFinite() && b.allFinite() && c.allFinite())) return;
  if (a.y() > b.y()) std::swap(a, b);
  if (b.y() > c.y()) std::swap(b, c);
  if (a.y() > b.y()) std::swap(a, b);
  const double height = c.y() - a.y();
  // No area (or NaN), or wholly off the mask.
  if (!(height > 0) || !(c.y() >= 0) || !(a.y() <= mask.rows - 1)) return;
  const double min_x = std::min({a.x(), b.x(), c.x()}), max_x = std::max({a.x(), b.x(), c.x()});
  if (!(max_x >= 0 && min_x <= mask.cols - 1)) return;
  // Pixel centres on an edge count (a hair's tolerance): shared edges leave no cracks.
  constexpr double kTolerance = 1e-9;
  const int y_begin = std::max(0, ceilSmall(std::max(a.y(), -1.0)));
  const int y_mid = ceilSmall(std::clamp(b.y(), -1.0, mask.rows + 1.0));
  const int y_end = std::min(mask.rows - 1, floorSmall(std::min(c.y(), mask.rows + 1.0)));
  const double long_slope = (c.x() - a.x()) / height;
  const double x_limit = mask.cols + 1.0;
  const auto span = [&](int y, double x_short) {
    const double x_long = a.x() + (y - a.y()) * long_slope;
    const double lo = std::min(x_long, x_short) - kTolerance;
    const double hi = std::max(x_long, x_short) + kTolerance;
    const int from = std::max(0, ceilSmall(std::clamp(lo, -1.0, x_limit)));
    const int to = std::min(mask.cols - 1, floorSmall(std::clamp(hi, -1.0, x_limit)));
    if (from <= to) fillSpan(mask.ptr<uint8_t>(y) + from, to - from + 1);
  };
  if (b.y() > a.y()) {  // upper part: rows above b, between a -> c and a -> b
    const double slope = (b.x() - a.x()) / (b.y() - a.y());
    for (int y = y_begin, end = std::min(y_mid - 1, y_end); y <= end; ++y) {
      span(y, a.x() + (y - a.y()) * slope);
    }
  }
  // Lower part: rows from b down, between a -> c and b -> c (a flat bottom: just b).
  const double slope = c.y() > b.y() ? (c.x() - b.x()) / (c.y() - b.y()) : 0.0;
  for (int y = std::max(y_begin, y_mid); y <= y_end; ++y) span(y, b.x() + (y - b.y()) * slope);
}

// `mask_pixels` is a buffer for the vertices in mask pixels (unused at downscale 1).
void render(const Triangles& triangles, const std::vector<Eigen::Vector2d>& pixels,
            const std::vector<uint8_t>& usable, const ImageCamera& camera, int downscale,
            bool front_faces_only, std::vector<Eigen::Vector2d>& mask_pixels, cv::Mat& mask) {
  const int cols = (camera.width + downscale - 1) / downscale;
  const int rows = (camera.height + downscale - 1) / downscale;
  mask.create(rows, cols, CV_8UC1);
  mask.setTo(0);
  const std::vector<Eigen::Vector2d>* in_mask = &pixels;
  if (downscale > 1) {
    mask_pixels.resize(pixels.size());
    for (size_t i = 0; i < pixels.size(); ++i) mask_pixels[i] = toMask(pixels[i], downscale);
    in_mask = &mask_pixels;
  }
  const std::vector<Eigen::Vector2d>& p = *in_mask;
  for (Eigen::Index f = 0; f < triangles.rows(); ++f) {
    const int i = triangles(f, 0), j = triangles(f, 1), k = triangles(f, 2);
    if (!usable[i] || !usable[j] || !usable[k]) continue;
    const Eigen::Vector2d &a = p[i], &b = p[j], &c = p[k];
    // Projection keeps orientation (in front of the camera): a triangle facing the camera
    // (n . view < 0, counter-clockwise from outside) runs clockwise in pixels, y down.
    if (front_faces_only && !((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x() < 0)) {
      continue;
    }
    fillTriangle(a, b, c, mask);
  }
}

struct RenderScratch {
  std::vector<Eigen::Vector2d> pixels, mask_pixels;
  std::vector<uint8_t> usable;
};

}  // namespace

void ModelSilhouetteOptions::Check() const {
  if (mask_downscale < 1) {
    throw Error("ModelSilhouetteOptions::mask_downscale must be >= 1; got " +
                std::to_string(mask_downscale));
  }
  if (!(outline_tolerance_px > 0) || !std::isfinite(outline_tolerance_px)) {
    throw Error("ModelSilhouetteOptions::outline_tolerance_px must be positive and finite; got " +
                std::to_string(outline_tolerance_px));
  }
  if (!(min_depth_m > 0) || !std::isfinite(min_depth_m)) {
    throw Error("ModelSilhouetteOptions::min_depth_m must be positive and finite; got " +
                std::to_string(min_depth_m));
  }
}

void renderModelMask(const Vertices& vertices, const Triangles& triangles,
                     const ImageCamera& camera, const ModelSilhouetteOptions& options,
                     cv::Mat& mask) {
  options.Check();
  checkMesh(vertices, triangles, "renderModelMask");
  checkCamera(camera, "renderModelMask");
  thread_local RenderScratch scratch;
  projectAll(vertices, camera, options.min_depth_m, scratch.pixels, scratch.usable);
  render(triangles, scratch.pixels, scratch.usable, camera, options.mask_downscale,
         options.front_faces_only, scratch.mask_pixels, mask);
}

double silhouetteIoU(const cv::Mat& mask_a, const cv::Mat& mask_b, const cv::Mat& valid_region) {
  checkMask(mask_a, "mask_a", "silhouetteIoU");
  checkMask(mask_b, "mask_b", "silhouetteIoU");
  if (mask_a.size() != mask_b.size()) {
    throw Error("silhouetteIoU: mask_b's size " + std::to_string(mask_b.cols) + "x" +
                std::to_string(mask_b.rows) + " differs from mask_a's " +
                std::to_string(mask_a.cols) + "x" + std::to_string(mask_a.rows));
  }
  const bool restricted = !valid_region.empty();
  if (restricted) {
    checkMask(valid_region, "valid_region", "silhouetteIoU");
    if (valid_region.size() != mask_a.size()) {
      throw Error("silhouetteIoU: valid_region's size " + std::to_string(valid_region.cols) + "x" +
                  std::to_string(valid_region.rows) + " differs from the masks' " +
                  std::to_string(mask_a.cols) + "x" + std::to_string(mask_a.rows));
    }
  }
  int64_t intersection = 0, uni = 0;
  for (int y = 0; y < mask_a.rows; ++y) {
    const uint8_t* a = mask_a.ptr<uint8_t>(y);
    const uint8_t* b = mask_b.ptr<uint8_t>(y);
    const uint8_t* v = restricted ? valid_region.ptr<uint8_t>(y) : nullptr;
    for (int x = 0; x < mask_a.cols; ++x) {
      if (v && !v[x]) continue;
      const bool in_a = a[x] != 0, in_b = b[x] != 0;
      intersection += in_a && in_b;
      uni += in_a || in_b;
    }
  }
  return uni == 0 ? 1.0 : static_cast<double>(intersection) / static_cast<double>(uni);
}

void ModelSilhouette::compute(const Vertices& vertices, const Triangles& triangles,
                              const ImageCamera& camera, const ModelSilhouetteOptions& options) {
  options.Check();
  checkMesh(vertices, triangles, "ModelSilhouette::compute");
  checkCamera(camera, "ModelSilhouette::compute");
  const Eigen::Index nv = vertices.rows();
  projectAll(vertices, camera, options.min_depth_m, pixels_, usable_);
  render(triangles, pixels_, usable_, camera, options.mask_downscale, options.front_faces_only,
         mask_pixels_, mask_);

  // Facing per triangle; area-weighted vertex normals (the unnormalised cross product is
  // twice the area times the unit normal).
  vertex_normals_.setZero(nv, 3);
  facing_.assign(nv, 0);
  const bool perspective = camera.isPerspective();
  const Eigen::Vector3d centre = camera.cam_from_world.inverse().translation();
  const Eigen::Vector3d axis = camera.cam_from_world.linear().row(2).transpose();
  for (Eigen::Index f = 0; f < triangles.rows(); ++f) {
    const int i = triangles(f, 0), j = triangles(f, 1), k = triangles(f, 2);
    const Eigen::Vector3d a = vertices.row(i), b = vertices.row(j), c = vertices.row(k);
    const Eigen::Vector3d cross = (b - a).cross(c - a);
    vertex_normals_.row(i) += cross;
    vertex_normals_.row(j) += cross;
    vertex_normals_.row(k) += cross;
    if (!usable_[i] || !usable_[j] || !usable_[k]) continue;
    // Sign of n . view direction at the centroid (the view direction need not be unit).
    const Eigen::Vector3d view = perspective ? Eigen::Vector3d((a + b + c) / 3.0 - centre) : axis;
    const double s = cross.dot(view);
    if (s == 0) continue;  // edge-on or degenerate: neither side
    const uint8_t bit = s < 0 ? 1 : 2;
    facing_[i] |= bit;
    facing_[j] |= bit;
    facing_[k] |= bit;
  }
  for (Eigen::Index i = 0; i < nv; ++i) {
    const double norm = vertex_normals_.row(i).norm();
    if (norm > 0) vertex_normals_.row(i) /= norm;
  }

  // Outline test: a background mask pixel centre within the tolerance of the projection.
  const double n = options.mask_downscale;
  const double radius = std::max(options.outline_tolerance_px / n, 1.0);
  const int r = static_cast<int>(std::ceil(radius));
  const double radius2 = radius * radius;
  const Eigen::Matrix3d R = camera.cam_from_world.linear();
  // Image line of a plane through the camera centre with camera-frame normal m: K^-T m
  // (orthographic: the optical-axis-parallel plane's line has normal m.head<2>()).
  const Eigen::Matrix3d K_inv_T =
      perspective ? Eigen::Matrix3d(camera.K.inverse().transpose()) : Eigen::Matrix3d::Identity();
  outline_.clear();
  rim_count_ = 0;
  for (Eigen::Index i = 0; i < nv; ++i) {
    if (facing_[i] != 3) continue;
    ++rim_count_;
    const Eigen::Vector2d q = toMask(pixels_[i], n);
    const int cx = static_cast<int>(std::lround(q.x())), cy = static_cast<int>(std::lround(q.y()));
    if (cx < 0 || cy < 0 || cx >= mask_.cols || cy >= mask_.rows) continue;  // off the image
    bool near_background = false;
    for (int y = std::max(0, cy - r); y <= std::min(mask_.rows - 1, cy + r) && !near_background;
         ++y) {
      const uint8_t* row = mask_.ptr<uint8_t>(y);
      for (int x = std::max(0, cx - r); x <= std::min(mask_.cols - 1, cx + r); ++x) {
        const double dx = x - q.x(), dy = y - q.y();
        if (!row[x] && dx * dx + dy * dy <= radius2) {
          near_background = true;
          break;
        }
      }
    }
    if (!near_background) continue;
    const Eigen::Vector3d v = vertices.row(i);
    const Eigen::Vector3d view = perspective ? Eigen::Vector3d((v - centre).normalized()) : axis;
    const Eigen::Vector3d normal = vertex_normals_.row(i);
    const Eigen::Vector3d across = normal - normal.dot(view) * view;
    const Eigen::Vector2d image_normal = (K_inv_T * (R * across)).head<2>();
    const double length = image_normal.norm();
    if (!(length > 1e-12)) continue;  // the normal is along the view ray: no outline normal
    outline_.push_back({static_cast<int>(i), pixels_[i], image_normal / length});
  }
}

}  // namespace embody
