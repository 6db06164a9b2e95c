// A fit's refinement in the model's own coefficients: Levenberg-Marquardt steps on the
// image residuals themselves (markers' reprojection, the silhouette pairs' distance along
// the image normal, the floor under the feet), over each image's global rotation and
// translation and reduced pose, and the shape shared by all images, with the model's
// Gaussian priors. The paper's loop (tracker/image_fit.h) fits a free mesh to the image
// and then projects it onto the model, which loses part of the fit (its least squares
// are in per-triangle rotations and stretches, not in pixels); this minimises the image
// error of the model's own bodies. The Jacobian of the vertices comes from the model
// (BilinearModel::vertexJacobian), so a step costs one Poisson solve per coefficient.
// Each camera's pose is held (the body's rigid motion stands for it), its focal length
// optionally refined with the body, so that the two no longer trade size between
// separate fits. Metres; pixels and cameras in OpenCV's convention
// (tracker/image_camera.h).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <vector>

#include "model/bilinear_model.h"
#include "tracker/body_point.h"
#include "tracker/image_camera.h"
#include "tracker/markers.h"
#include "tracker/silhouette_correspondences.h"

namespace embody {

struct ModelRefinementOptions {
  // The coefficients refined: every part's leading pose components, the leading shape
  // components (0: the shape is held).
  int pose_components_per_part = 3;
  int shape_components = 20;
  double marker_sigma_px = 3.0;  // a marker's residual in units of this, times its confidence
  // The silhouette pairs' summed weight, as a multiple of the markers' summed confidence
  // (an outline is known to a pixel or so, a marker to a few).
  double silhouette_weight = 5.0;
  // A pair where the body lies inside the image silhouette weighs this fraction of one
  // where it pokes out: clothes and hair only ever make a silhouette larger, and at 0
  // nothing but the prior would keep the body from shrinking inside them (1: symmetric,
  // for a silhouette that is the body's).
  double silhouette_inside_weight = 0.1;
  // Priors: a coefficient one prior deviation from the mean costs this many squared
  // marker sigmas. The shape's carries what a view cannot see: a frontal view shows the
  // width, and the depth that goes with it comes from the prior's correlations (measured,
  // docs/image-fit.md: 20 dressed frontal views with the person's height given, weight
  // 9.3 kg off at 0.1, 6.8 at 1, 6.9 at 2).
  double pose_prior_weight = 1.0;
  double shape_prior_weight = 1.0;
  // The floor (RefinementImage::floor): the mean of the contact vertices' squared
  // distances to its plane in units of floor_sigma_m weighs as much as all markers.
  double floor_sigma_m = 0.01;
  int floor_contact_vertices = 12;
  double height_sigma_m = 0.002;  // a person's given stature: the regressed one's
  // RefinementImage::focal_prior_px: ((log f - log f0) / sd)^2 weighs this multiple of the
  // markers' summed confidence. Weak: the image residuals barely move the focal length, so
  // a heavier prior only pulls it to the prior's lens (with a 50 mm prior, near views with
  // 20-30 mm lenses 41 % off at 0.5, their stature 16 cm; 21 % and 8.5 cm at 0.1), and the
  // loop's camera fit on the body has used the prior once already.
  double focal_prior_weight = 0.1;
  int max_tries = 5;   // damping increases before a step gives up
  void Check() const;  // throws embody::Error naming the first bad field
};

// One image's evidence, and its coefficients that a step updates.
struct RefinementImage {
  // Perspective (or orthographic with refine_focal false). Its pose is held: the body's
  // rigid motion stands for it.
  ImageCamera* camera = nullptr;
  // Refine the focal length too (fx, fy and the skew scaled together about the principal
  // point), with a log-normal prior about focal_prior_px (0: none) of s.d.
  // focal_prior_log_sd.
  bool refine_focal = false;
  double focal_prior_px = 0, focal_prior_log_sd = 0.5;
  const std::vector<ImageMarker>* markers = nullptr;
  const std::vector<BodyPoint>* points = nullptr;                // one per marker
  const std::vector<SilhouetteCorrespondence>* pairs = nullptr;  // none: markers only
  struct Floor {
    Eigen::Vector3d point = Eigen::Vector3d::Zero();
    Eigen::Vector3d up = Eigen::Vector3d::UnitY();  // unit, world frame
  };
  std::optional<Floor> floor;  // the plane the body's lowest vertices stand on
  PoseCoefficients* y = nullptr;
  Eigen::Isometry3d* world_from_body = nullptr;
};

struct RefinementStep {
  // The weighted squared residuals and priors (squared marker sigmas) before and after.
  double cost_before = 0, cost_after = 0;
  bool accepted = false;  // the step lowered the cost (else nothing changed)
  int tries = 0;          // damped solves tried
};

class ModelRefiner {
 public:
  explicit ModelRefiner(const BilinearModel& model);
  ~ModelRefiner();

  // One damped Gauss-Newton step on every image at once (their shape x is shared), the
  // silhouette pairs held as given. The damping carries over to the next step; reset()
  // starts a new fit's. With person_height_m the regressed stature is held
  // there. Updates x and each image's y and world_from_body when the cost falls. Throws
  // embody::Error on bad options, an image without camera, markers, points or
  // coefficients, or a person height without the model's measurement regressor.
  RefinementStep step(std::vector<RefinementImage>& images, ShapeCoefficients& x,
                      const ModelRefinementOptions& options,
                      std::optional<double> person_height_m = {});
  void reset();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
