// Pose, shape and camera of one person from one or several images (Hasler et al., CVPR
// 2010, Sec. 3 and 4.4): the mean body under an orthographic camera fitted to the
// markers, then, until the body stops moving,
//   1. correspondences: markers to their projection rays (Eq. 7), the model's outline
//      (rim) vertices to the image silhouette by ICP, each a plane (Eq. 8);
//   2. Laplace deformation of the body onto them (tracker/laplace_deformation.h);
//   3. projection of the deformed meshes onto the bilinear model: each image's pose y
//      given the shared shape x, then x from every image's shape evidence summed
//      (information form: one shape for all images), and synthesis;
//   4. each image's camera from the synthesised body's 2D-3D correspondences (Sec. 3.1),
//      perspective from the `orthographic_iterations`-th iteration on;
// then, beyond the paper, a refinement of the best iteration in the model's own
// coefficients on the image residuals, the focal length with the body
// (tracker/model_refinement.h).
// Metres; pixels and cameras in OpenCV's convention (tracker/image_camera.h). Every
// image has its own world frame (the one its camera and its body's pose are in).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/body_measurements.h"
#include "core/mesh.h"
#include "model/bilinear_model.h"
#include "tracker/body_point.h"
#include "tracker/camera_calibration.h"
#include "tracker/fit_input.h"
#include "tracker/image_camera.h"
#include "tracker/laplace_deformation.h"
#include "tracker/markers.h"
#include "tracker/model_refinement.h"
#include "tracker/model_silhouette.h"
#include "tracker/person_segmentation.h"
#include "tracker/silhouette.h"
#include "tracker/silhouette_correspondences.h"

namespace embody {

enum class CameraMethod {
  kDlt,     // the paper's: DLT on the correspondences, then the constrained refinement
  kRefine,  // the constrained refinement alone, from the previous camera
};

struct ImageFitOptions {
  int max_iterations = 8;
  // Iterations under the orthographic camera before the first perspective one (0: the
  // perspective camera from the start; max_iterations or more: orthographic only).
  int orthographic_iterations = 2;
  double start_focal_35mm = 50.0;  // the first perspective camera's lens (35 mm equivalent)
  CameraMethod camera_method = CameraMethod::kRefine;
  // Converged when no image's body changes shape or pose by more than this between
  // iterations (mean vertex displacement of the posed body in its own frame, metres: the
  // global motion is left out, since body and camera may slide together along the view
  // where the focal length is weakly determined).
  double convergence_m = 0.5e-3;
  // Each iteration is scored (ImageFitIteration::score); the fit reports the best one
  // that has a reportable camera, and stops once an iteration scores this much below it.
  double divergence_score = 0.1;
  bool use_silhouette = true;  // false: markers only (no mask needed)
  // Images without a mask are segmented automatically (Sec. 4.2): the body fitted to the
  // markers alone seeds GrabCut (tracker/person_segmentation.h), the fit runs on its mask,
  // and each further round seeds GrabCut again with the better fit.
  int segmentation_rounds = 2;
  int segmentation_marker_iterations = 4;  // the markers-only fit that seeds the first round
  PersonSegmentationOptions segmentation;
  // Constraint weights: a marker's ray times its confidence, a silhouette plane (their
  // sum over all planes of an image is scaled to silhouette_weight times the markers').
  double marker_weight = 1.0;
  double silhouette_weight = 1.0;
  // Clothes only ever make a silhouette larger than the body: from the first perspective
  // iteration on, a silhouette pair where the body lies inside the image silhouette weighs
  // this much of one where it pokes out (the orthographic iterations, which place the body
  // and its pose, are symmetric). 1 is the paper's symmetric fit, which grows the body
  // into the clothes (docs/image-fit.md: on dressed subjects 0 halves the stature error);
  // on a tight silhouette 0 leaves the body thin where nothing pulls it out.
  double silhouette_inside_weight = 0.0;
  // The body's lowest points (kFloor, kCameraHeight): the mean of this many vertices
  // lowest along gravity is what stands on the floor.
  int floor_contact_vertices = 12;
  // kFloor, kCameraHeight: a standing person. From the first perspective iteration on,
  // the world's up is gravity's (kFloor, the body turned upright in it; the cameras keep
  // their pitch and roll against it) or the body's then (kCameraHeight), and the body
  // leans from it by at most this much (head to ankles).
  double max_lean_deg = 10.0;
  // kFloor, kCameraHeight, perspective iterations: the floor's plane on the body's lowest
  // vertices in the Laplace deformation, this much of the markers' total weight.
  double floor_weight = 1.0;
  // kFloor, at the first perspective camera: this many rounds of scaling the body about
  // its feet to fit the markers' rays and refitting the camera to it.
  int floor_size_steps = 3;
  // The scale reference (tracker/fit_input.h). kPersonHeight: the shape's regressed
  // stature is held at person_height_m. kFloor: each image's floor (FitImage::floor, with
  // tilt and roll) is where the body's lowest points stand: every perspective camera is
  // fitted with its centre at the floor's camera height above them and with gravity's
  // direction, so the image's rays (the head's, the feet's) fix the body's size, as in
  // single-view metrology, nearly whatever the focal length. kCameraHeight: the same
  // with the world's up taken from the body (a standing person) at the first perspective
  // iteration, only the camera's height given. Both need perspective iterations.
  ScaleReference scale = ScaleReference::kNone;
  double person_height_m = 0;  // metres, for kPersonHeight
  // Perspective iterations without a floor: the Laplace-deformed body is scaled about the
  // camera's centre back to its size before the deformation (which changes no marker ray
  // or silhouette plane residual: they pass through the centre).
  bool keep_size = true;
  // The shape prior (BilinearModel::solveShape): 0 none.
  double shape_prior_weight = 1e-4;
  // After the loop (perspective fits): up to this many steps of the refinement in the
  // model's own coefficients (tracker/model_refinement.h) on the image residuals, with
  // each unknown focal length (under the focal prior below); 0 none. Automatic
  // segmentation refines only its last round's fit. The refinement's floor contacts are
  // floor_contact_vertices, and its inside weight at least silhouette_inside_weight.
  int refinement_steps = 4;
  ModelRefinementOptions refinement;
  // Whether the refinement refines each unknown focal length with the body (under
  // refinement.focal_prior_weight's share of the focal prior).
  bool refine_focal = true;
  LaplaceDeformationOptions laplace;
  CorrespondenceOptions correspondences;
  ModelSilhouetteOptions model_silhouette;
  SilhouetteOptions silhouette;
  // The cameras' refinement; its focal prior defaults to start_focal_35mm here.
  PerspectiveFitOptions perspective = [] {
    PerspectiveFitOptions o;
    o.focal_prior_35mm = 50.0;
    return o;
  }();
  // Throws embody::Error naming the first bad field.
  void Check() const;
};

// Where the fit placed a marker it was given.
struct FittedMarker {
  Marker marker = Marker::kHeadTop;
  Eigen::Vector2d given_px = Eigen::Vector2d::Zero();
  Eigen::Vector2d fitted_px = Eigen::Vector2d::Zero();  // the fitted body point's image
};

struct ImageFitIteration {
  double marker_rms_px = 0;      // over the markers used, per image then pooled
  double silhouette_rms_px = 0;  // ICP pairs' distance along the image normal
  double iou = 0;                // mean over images with a mask
  double change_m = 0;           // the largest image's change of shape and pose (above)
  bool perspective = false;      // the cameras were perspective
  // Mean over images of the IoU with the mask (0 without one) less twice the markers' RMS
  // error relative to the markers' extent in the image.
  double score = 0;
  bool refinement = false;  // a step of the refinement in the model's coefficients
  double seconds = 0;
};

struct FittedImage {
  ImageCamera camera;
  PoseCoefficients y;
  Eigen::Isometry3d world_from_body = Eigen::Isometry3d::Identity();
  Vertices mesh;  // #V x 3, this image's world frame
  std::vector<FittedMarker> markers;
  std::vector<Marker> ignored_markers;  // names the model cannot place
  double iou = 0;                       // model vs image mask (valid region only), 0 without a mask
  double camera_rms_px = 0;             // the last camera fit's reprojection error
  // kFloor, kCameraHeight: the floor used (kCameraHeight: its tilt and roll as estimated
  // from the body), and how far the camera's height above the body's lowest points is
  // from the floor's (m; 0 when the body stands on it).
  std::optional<FloorInCamera> floor;
  double floor_gap_m = 0;
  cv::Mat segmentation;  // the automatic segmentation's mask (CV_8UC1), for an image without one
};

struct ImageFitResult {
  ShapeCoefficients x;  // shared by all images
  std::vector<FittedImage> images;
  std::vector<ImageFitIteration> iterations;
  bool converged = false;
  // The loop's iteration whose shape, poses and cameras are kept: the best-scoring one
  // with the cameras asked for (perspective unless orthographic only); -1 if none. The
  // refinement starts from it.
  int kept_iteration = -1;
  // The refinement steps in what is reported (the last of iterations when > 0); 0: the
  // loop's kept iteration, also when the refinement scored more than divergence_score
  // below it (its steps are still in iterations).
  int refined_steps = 0;
  Vertices rest_mesh;                            // shape x in the rest pose, body frame
  std::optional<BodyMeasurements> measurements;  // from x, when the model has a regressor
  ScaleReference scale = ScaleReference::kNone;  // the reference that fixed the size
  double seconds = 0;
};

// Reusable fitter for one model: the Laplace deformation's symbolic factorisation and
// every buffer are made once and kept across fits (same topology).
class ImageFitter {
 public:
  explicit ImageFitter(const BilinearModel& model);
  ~ImageFitter();

  // Fits `images` with the shape shared by all of them; images without a mask are
  // segmented automatically (ImageFitOptions::segmentation_rounds). `progress(done, total)`
  // after each iteration and refinement step (total: max_iterations + refinement_steps; a
  // fit that converges early stops short of it). Throws embody::Error naming the image for: no
  // image, a missing mask, an unusable silhouette (empty, too small), fewer than 3 markers the
  // model can place, bad options.
  ImageFitResult fit(const std::vector<FitImage>& images, const ImageFitOptions& options = {},
                     const std::function<void(int, int)>& progress = {});

 private:
  // One fit of images that all have masks (or of markers alone).
  ImageFitResult fitOnce(const std::vector<FitImage>& images, const ImageFitOptions& options,
                         const std::function<void(int, int)>& progress);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
