#include "tracker/silhouette_correspondences.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/error.h"

namespace embody {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Cells no smaller than this, so that a tiny max_distance_px does not make a huge grid.
constexpr double kMinCellPx = 8.0;

void checkFinitePositive(double value, const char* field) {
  if (!(value > 0) || !std::isfinite(value)) {
    throw Error(std::string("CorrespondenceOptions::") + field +
                " must be positive and finite; got " + std::to_string(value));
  }
}

inline int cellIndex(double coordinate, double cell, int count) {
  const double c = std::floor(coordinate / cell);
  if (!(c >= 0)) return 0;  // also NaN
  return c >= count - 1 ? count - 1 : static_cast<int>(c);
}

// The point of `grid` (over `points`) nearest to `query` within sqrt(max_d2) whose
// `compatible(index)` holds, or -1.
template <typename Compatible>
int nearest(const std::vector<int>& start, const std::vector<int>& items, double cell, int cols,
            int rows, const std::vector<Eigen::Vector2d>& points, const Eigen::Vector2d& query,
            double max_d2, Compatible&& compatible) {
  const int cx = cellIndex(query.x(), cell, cols), cy = cellIndex(query.y(), cell, rows);
  int best = -1;
  double best_d2 = max_d2;
  for (int y = std::max(0, cy - 1); y <= std::min(rows - 1, cy + 1); ++y) {
    for (int x = std::max(0, cx - 1); x <= std::min(cols - 1, cx + 1); ++x) {
      const int c = y * cols + x;
      for (int k = start[c]; k < start[c + 1]; ++k) {
        const int index = items[k];
        const double d2 = (points[index] - query).squaredNorm();
        // Ties go to the lower index, whatever the cell order.
        if ((d2 < best_d2 || (d2 == best_d2 && best >= 0 && index < best)) && compatible(index)) {
          best = index;
          best_d2 = d2;
        }
      }
    }
  }
  return best;
}

}  // namespace

void CorrespondenceOptions::Check() const {
  checkFinitePositive(max_distance_px, "max_distance_px");
  if (!(max_normal_angle_deg > 0 && max_normal_angle_deg <= 180)) {
    throw Error("CorrespondenceOptions::max_normal_angle_deg must be in (0, 180]; got " +
                std::to_string(max_normal_angle_deg));
  }
  checkFinitePositive(reverse_weight, "reverse_weight");
  if (!(valid_border_margin_px >= 0 && valid_border_margin_px <= 50)) {
    throw Error("CorrespondenceOptions::valid_border_margin_px must be in [0, 50]; got " +
                std::to_string(valid_border_margin_px));
  }
}

void SilhouetteMatcher::buildGrid(const std::vector<Eigen::Vector2d>& points, Grid& grid) const {
  grid.cell = std::max(options_.max_distance_px, kMinCellPx);
  grid.cols = std::max(1, static_cast<int>(std::ceil(width_ / grid.cell)));
  grid.rows = std::max(1, static_cast<int>(std::ceil(height_ / grid.cell)));
  const int cells = grid.cols * grid.rows;
  grid.start.assign(cells + 1, 0);
  grid.cell_of.resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const int c = cellIndex(points[i].y(), grid.cell, grid.rows) * grid.cols +
                  cellIndex(points[i].x(), grid.cell, grid.cols);
    grid.cell_of[i] = c;
    ++grid.start[c + 1];
  }
  for (int c = 0; c < cells; ++c) grid.start[c + 1] += grid.start[c];
  grid.items.resize(points.size());
  // Counting sort; cell_of is reused as the fill cursor.
  for (size_t i = 0; i < points.size(); ++i) {
    const int c = grid.cell_of[i];
    grid.cell_of[i] = grid.start[c];
    ++grid.start[c];
  }
  for (size_t i = 0; i < points.size(); ++i) grid.items[grid.cell_of[i]] = static_cast<int>(i);
  for (int c = cells; c > 0; --c) grid.start[c] = grid.start[c - 1];
  grid.start[0] = 0;
}

void SilhouetteMatcher::setImage(const Silhouette& silhouette, const ImageCamera& camera,
                                 const cv::Mat& valid_region,
                                 const CorrespondenceOptions& options) {
  ready_ = false;
  options.Check();
  if (camera.width < 1 || camera.height < 1) {
    throw Error("SilhouetteMatcher::setImage: camera size " + std::to_string(camera.width) + "x" +
                std::to_string(camera.height) + " must be positive");
  }
  if (silhouette.points_px.size() != silhouette.normals.size()) {
    throw Error("SilhouetteMatcher::setImage: the silhouette has " +
                std::to_string(silhouette.points_px.size()) + " points but " +
                std::to_string(silhouette.normals.size()) + " normals");
  }
  if (!valid_region.empty()) {
    if (valid_region.type() != CV_8UC1) {
      throw Error("SilhouetteMatcher::setImage: valid_region must be CV_8UC1; got " +
                  cv::typeToString(valid_region.type()));
    }
    if (valid_region.cols != camera.width || valid_region.rows != camera.height) {
      throw Error("SilhouetteMatcher::setImage: valid_region's size " +
                  std::to_string(valid_region.cols) + "x" + std::to_string(valid_region.rows) +
                  " differs from the camera's " + std::to_string(camera.width) + "x" +
                  std::to_string(camera.height));
    }
  }
  options_ = options;
  width_ = camera.width;
  height_ = camera.height;
  valid_ = valid_region;
  cos_max_angle_ = std::cos(options.max_normal_angle_deg * kPi / 180.0);

  kept_.clear();
  image_px_.clear();
  image_normal_.clear();
  const double margin = valid_.empty() ? 0.0 : options.valid_border_margin_px;
  const int r = static_cast<int>(std::ceil(margin));
  for (size_t i = 0; i < silhouette.points_px.size(); ++i) {
    const Eigen::Vector2d p = silhouette.points_px[i].cast<double>();
    const Eigen::Vector2d n = silhouette.normals[i].cast<double>();
    if (!p.allFinite() || !(n.norm() > 0.5)) continue;  // not a usable contour point
    if (!valid_.empty()) {
      const int px = std::clamp(static_cast<int>(std::lround(p.x())), 0, width_ - 1);
      const int py = std::clamp(static_cast<int>(std::lround(p.y())), 0, height_ - 1);
      if (!valid_.at<uint8_t>(py, px)) continue;
      // Any unknown pixel (inside the image) within the margin: the contour there may be
      // the cut along the valid region's border, not the person's outline.
      bool near_border = false;
      for (int y = std::max(0, py - r); y <= std::min(height_ - 1, py + r) && !near_border; ++y) {
        const uint8_t* row = valid_.ptr<uint8_t>(y);
        for (int x = std::max(0, px - r); x <= std::min(width_ - 1, px + r); ++x) {
          const double dx = x - p.x(), dy = y - p.y();
          if (!row[x] && dx * dx + dy * dy <= margin * margin) {
            near_border = true;
            break;
          }
        }
      }
      if (near_border) continue;
    }
    kept_.push_back(static_cast<int>(i));
    image_px_.push_back(p);
    image_normal_.push_back(n.normalized());
  }
  buildGrid(image_px_, image_grid_);
  ready_ = true;
}

void SilhouetteMatcher::match(const std::vector<OutlineVertex>& outline,
                              std::vector<SilhouetteCorrespondence>& correspondences) {
  if (!ready_) throw Error("SilhouetteMatcher::match: call setImage first");
  correspondences.clear();
  outline_used_.clear();
  outline_px_.clear();
  for (size_t j = 0; j < outline.size(); ++j) {
    const Eigen::Vector2d& p = outline[j].pixel;
    if (!p.allFinite() || !outline[j].normal.allFinite()) continue;
    if (!valid_.empty()) {
      const long px = std::lround(p.x()), py = std::lround(p.y());
      if (px < 0 || py < 0 || px >= width_ || py >= height_) continue;
      if (!valid_.at<uint8_t>(static_cast<int>(py), static_cast<int>(px))) continue;
    }
    outline_used_.push_back(static_cast<int>(j));
    outline_px_.push_back(p);
  }
  const double max_d2 = options_.max_distance_px * options_.max_distance_px;
  const auto add = [&](int used, int kept, double weight) {
    const OutlineVertex& o = outline[outline_used_[used]];
    SilhouetteCorrespondence c;
    c.vertex = o.vertex;
    c.image_point = kept_[kept];
    c.model_px = o.pixel;
    c.image_px = image_px_[kept];
    c.image_normal = image_normal_[kept];
    c.signed_distance_px = c.image_normal.dot(c.model_px - c.image_px);
    c.weight = weight;
    correspondences.push_back(c);
  };

  forward_match_.assign(outline_used_.size(), -1);
  for (size_t u = 0; u < outline_used_.size(); ++u) {
    const Eigen::Vector2d& normal = outline[outline_used_[u]].normal;
    const int best = nearest(image_grid_.start, image_grid_.items, image_grid_.cell,
                             image_grid_.cols, image_grid_.rows, image_px_, outline_px_[u], max_d2,
                             [&](int k) { return normal.dot(image_normal_[k]) > cos_max_angle_; });
    if (best < 0) continue;
    forward_match_[u] = best;
    add(static_cast<int>(u), best, 1.0);
  }
  if (!options_.reverse || outline_used_.empty()) return;

  buildGrid(outline_px_, outline_grid_);
  for (size_t k = 0; k < image_px_.size(); ++k) {
    const Eigen::Vector2d& normal = image_normal_[k];
    const int best = nearest(
        outline_grid_.start, outline_grid_.items, outline_grid_.cell, outline_grid_.cols,
        outline_grid_.rows, outline_px_, image_px_[k], max_d2,
        [&](int u) { return normal.dot(outline[outline_used_[u]].normal) > cos_max_angle_; });
    if (best < 0 || forward_match_[best] == static_cast<int>(k)) continue;  // none, or a dup
    add(best, static_cast<int>(k), options_.reverse_weight);
  }
}

std::vector<SilhouetteCorrespondence> findSilhouetteCorrespondences(
    const std::vector<OutlineVertex>& outline, const Silhouette& silhouette,
    const ImageCamera& camera, const cv::Mat& valid_region, const CorrespondenceOptions& options) {
  SilhouetteMatcher matcher;
  matcher.setImage(silhouette, camera, valid_region, options);
  std::vector<SilhouetteCorrespondence> correspondences;
  matcher.match(outline, correspondences);
  return correspondences;
}

SilhouettePlane silhouettePlane(const ImageCamera& camera,
                                const SilhouetteCorrespondence& correspondence,
                                const Eigen::Vector3d& vertex_in_world) {
  const Eigen::Vector2d& p = correspondence.image_px;
  const Eigen::Vector2d m = correspondence.image_normal.normalized();
  const Eigen::Matrix3d R = camera.cam_from_world.linear();
  const Eigen::Isometry3d world_from_cam = camera.cam_from_world.inverse();
  const double depth = (camera.cam_from_world * vertex_in_world).z();
  SilhouettePlane plane;
  Eigen::Vector3d point_in_cam;
  Eigen::Vector3d normal_in_cam;
  if (camera.isPerspective()) {
    // The image line l = (m, -m . p) back-projects to the plane K^T l through the camera
    // centre; l . x > 0 beyond the line, so K^T l . X > 0 for points in front that image
    // there: outward.
    const Eigen::Vector3d line(m.x(), m.y(), -m.dot(p));
    normal_in_cam = camera.K.transpose() * line;
    point_in_cam = depth * camera.K.triangularView<Eigen::Upper>().solve(p.homogeneous());
  } else {
    // Uniform scale: the plane parallel to the optical axis with the line's normal.
    normal_in_cam = Eigen::Vector3d(m.x(), m.y(), 0.0);
    const Eigen::Vector2d xy = (p - camera.principal_px) / camera.scale_px_per_m;
    point_in_cam = Eigen::Vector3d(xy.x(), xy.y(), depth);
  }
  plane.normal = (R.transpose() * normal_in_cam).normalized();
  plane.point = world_from_cam * point_in_cam;
  return plane;
}

}  // namespace embody
