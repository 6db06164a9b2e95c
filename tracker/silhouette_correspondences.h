// ICP correspondences between the model's outline (tracker/model_silhouette.h) and the
// image silhouette (tracker/silhouette.h), and the plane constraint each one induces:
// Hasler et al., CVPR 2010, Sec. 3, Eq. 8, nu . (v - o) = 0, the mesh vertex v held to the
// back-projection of the image silhouette's tangent line. Pixels follow OpenCV (x right,
// y down, pixel centres at integer coordinates); metres for every 3-D length, world frame.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "tracker/image_camera.h"
#include "tracker/model_silhouette.h"
#include "tracker/silhouette.h"

namespace embody {

struct CorrespondenceOptions {
  double max_distance_px = 30.0;       // a pair's two pixels at most this far apart
  double max_normal_angle_deg = 60.0;  // between the outline's and the image's 2-D normal
  // Also pair each image contour point with its nearest compatible outline vertex, so
  // that image parts the model does not reach yet (a raised arm) pull the mesh.
  bool reverse = true;
  double reverse_weight = 1.0;  // weight of the pairs only the reverse search found
  // Image contour points this close (pixels) to a zero pixel of the valid region are not
  // a silhouette edge (the mask is cut there, e.g. by an occluder); the image border is not
  // such a boundary. Ignored without a valid region.
  double valid_border_margin_px = 2.0;

  // Throws embody::Error naming the first field out of range.
  void Check() const;
};

struct SilhouetteCorrespondence {
  int vertex = 0;                                      // row in the mesh's vertices
  int image_point = 0;                                 // index in the image Silhouette's points_px
  Eigen::Vector2d model_px = Eigen::Vector2d::Zero();  // the vertex's projection
  Eigen::Vector2d image_px = Eigen::Vector2d::Zero();  // the image contour point
  Eigen::Vector2d image_normal = Eigen::Vector2d::UnitX();  // unit, out of the image mask
  // image_normal . (model_px - image_px), pixels: positive where the model pokes out of
  // the image silhouette (the clothes term needs the sign).
  double signed_distance_px = 0.0;
  double weight = 1.0;
};

// The plane of Eq. 8: {x : normal . (x - point) = 0}, normal unit and outward, so that
// normal . (v - point) is v's signed distance (metres) outside the silhouette's
// back-projected tangent line.
struct SilhouettePlane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitX();
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
};

// Finds correspondences; index the image silhouette once per image with setImage(), then
// match() once per model outline (every ICP iteration). Buffers are reused across calls.
class SilhouetteMatcher {
 public:
  // Indexes `silhouette`'s points (points_px and unit normals of the same length) for an
  // image of camera.width x camera.height pixels. `valid_region` (empty = everything is
  // known, else CV_8UC1 of the image's size, nonzero = known) drops image points outside
  // it or within options.valid_border_margin_px of its zero pixels; match() also ignores
  // outline vertices that project outside it. The matcher keeps a shallow copy of
  // valid_region (its pixels must not change until the next setImage). Throws
  // embody::Error on bad options, a wrong mask type or size, or mismatched points and
  // normals.
  void setImage(const Silhouette& silhouette, const ImageCamera& camera,
                const cv::Mat& valid_region = cv::Mat(), const CorrespondenceOptions& options = {});

  // For each outline vertex (inside the valid region) its nearest image point whose normal
  // is compatible and within max_distance_px (weight 1); with options.reverse also, for
  // each kept image point, its nearest compatible outline vertex, a pair not found already
  // (weight reverse_weight). Forward pairs first, in outline order, then the reverse
  // ones in contour order. Throws embody::Error before setImage().
  void match(const std::vector<OutlineVertex>& outline,
             std::vector<SilhouetteCorrespondence>& correspondences);

  // Image points kept by setImage (indices into the silhouette's points_px).
  const std::vector<int>& keptImagePoints() const { return kept_; }

 private:
  struct Grid {
    double cell = 1.0;
    int cols = 0, rows = 0;
    std::vector<int> start;  // cols * rows + 1 offsets into items
    std::vector<int> items;
    std::vector<int> cell_of;
  };
  void buildGrid(const std::vector<Eigen::Vector2d>& points, Grid& grid) const;

  CorrespondenceOptions options_;
  bool ready_ = false;
  int width_ = 0, height_ = 0;
  cv::Mat valid_;
  double cos_max_angle_ = 0.5;
  std::vector<int> kept_;                      // silhouette point index per kept point
  std::vector<Eigen::Vector2d> image_px_;      // per kept point
  std::vector<Eigen::Vector2d> image_normal_;  // per kept point
  Grid image_grid_;
  // Per match() call.
  std::vector<int> outline_used_;  // outline indices inside the valid region
  std::vector<Eigen::Vector2d> outline_px_;
  std::vector<int> forward_match_;  // per used outline vertex: kept image point, or -1
  Grid outline_grid_;
};

// Correspondences in one call (a matcher per call: prefer SilhouetteMatcher in a loop).
std::vector<SilhouetteCorrespondence> findSilhouetteCorrespondences(
    const std::vector<OutlineVertex>& outline, const Silhouette& silhouette,
    const ImageCamera& camera, const cv::Mat& valid_region = cv::Mat(),
    const CorrespondenceOptions& options = {});

// Eq. 8's plane for a correspondence: the back-projection of the image silhouette's
// tangent line at image_px (tangent perpendicular to image_normal), i.e. the plane through
// the viewing ray of image_px and the tangent direction (perspective: through the camera
// centre; orthographic: parallel to the optical axis). `normal` points to the side that
// images beyond the line along image_normal (outside the silhouette); `point` is on
// image_px's viewing ray at `vertex_in_world`'s camera depth (so point projects to
// image_px; perspective: a vertex in front of the camera).
SilhouettePlane silhouettePlane(const ImageCamera& camera,
                                const SilhouetteCorrespondence& correspondence,
                                const Eigen::Vector3d& vertex_in_world);

}  // namespace embody
