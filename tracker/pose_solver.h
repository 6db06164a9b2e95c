// The tracker's per-frame pose update: a skinned body (tracker/skinned_body.h) of known
// shape moved from its predicted pose to fit one frame's silhouette, in a few rounds of
// ICP correspondences (the model's outline against the image contour, Hasler et al., CVPR
// 2010, Sec. 3, Eq. 8, measured in the image: the pair's distance along the image
// normal) and damped Gauss-Newton steps over the root offset and the tracked bones'
// rotations, with closed-form Jacobians. A temporal prior holds the pose near the
// prediction (what the frame does not show stays where it was), a weak prior towards the
// rest pose keeps unseen bones from wandering, and 2-D markers (COCO keypoints, the
// model's regressor) pull where a detector gives them. Pixels in OpenCV's convention;
// metres; the body in the camera's world frame (tracker/image_camera.h).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "model/bilinear_model.h"
#include "tracker/image_camera.h"
#include "tracker/model_silhouette.h"
#include "tracker/silhouette.h"
#include "tracker/silhouette_correspondences.h"
#include "tracker/skinned_body.h"

namespace embody {

struct PoseSolveOptions {
  int rounds = 3;                    // correspondence searches per frame
  int steps_per_round = 2;           // Gauss-Newton steps on each round's pairs
  double silhouette_sigma_px = 2.0;  // a pair's distance along the image normal, 1 sd
  // The pairs' summed weight is capped at this many full-weight pairs: a long contour
  // does not drown the priors, a short one (a small person) keeps its say.
  double silhouette_pairs = 300;
  // A pair where the body lies inside the image silhouette weighs this fraction of one
  // where it pokes out: clothes and hair make a silhouette larger than the body, and a
  // symmetric fit fills them by bringing the body nearer (as ModelRefinementOptions).
  double silhouette_inside_weight = 0.2;
  double marker_sigma_px = 4.0;
  // PoseSolveFrame::floor: the lowest contact_vertices' heights above the floor, each of
  // 1 sd floor_sigma_m. Someone standing or walking always has a foot down, and that
  // fixes the body's depth, which the outline alone leaves loose (without it the bundled
  // walk's body came 0.8 m nearer the camera in 11 frames, filling the clothes). Not
  // tighter: soles hold the feet 1-2 cm above the floor, and the lowest vertices of a
  // walker are sometimes the other foot's toes (one update on the walk: 72 mm MPJPE at
  // 0.01, 59 at 0.02, 62 at 0.05).
  int floor_contact_vertices = 8;
  double floor_sigma_m = 0.02;
  // Per frame, 1 sd of the change from the prediction: bones turn a few degrees, the root
  // moves centimetres (a walker at 30 fps: about 4 cm).
  double temporal_rotation_sd_rad = 0.15;
  double temporal_offset_sd_m = 0.08;
  double rest_rotation_sd_rad = 1.2;  // the weak pull of each bone towards its rest
  double damping = 1e-3;              // Levenberg-Marquardt, relative to the diagonal
  // A step is shortened until no bone turns more than max_step_rad and the root moves
  // no more than max_step_m.
  double max_step_rad = 0.1;
  double max_step_m = 0.03;
  // The outline at half resolution, front faces only (the model's mesh is closed).
  ModelSilhouetteOptions silhouette{.mask_downscale = 2,
                                    .outline_tolerance_px = 1.5,
                                    .min_depth_m = 1e-3,
                                    .front_faces_only = true};
  CorrespondenceOptions correspondence;
  void Check() const;  // throws embody::Error naming the first bad field
};

// A 2-D marker on a model keypoint (BilinearModel::keypointIndex), with its confidence.
struct PoseMarker {
  int keypoint = -1;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double confidence = 1.0;
};

struct PoseSolveFrame {
  const ImageCamera* camera = nullptr;
  const Silhouette* silhouette = nullptr;  // kOk's: points and normals
  cv::Mat valid_region;                    // empty: the whole image is known
  std::vector<PoseMarker> markers;         // may be empty
  struct Floor {
    Eigen::Vector3d point = Eigen::Vector3d::Zero();
    Eigen::Vector3d up = Eigen::Vector3d::UnitY();  // unit, world frame
  };
  std::optional<Floor> floor;  // the plane the feet stand on, when known
};

struct PoseSolveReport {
  int pairs = 0;                           // correspondences of the last round
  double rms_distance_px = 0;              // their rms distance along the image normal
  double cost_before = 0, cost_after = 0;  // of the last round's pairs, squared sigmas
};

struct PoseSolverWorkspace;

class PoseSolver {
 public:
  // `model` (its triangles and keypoint regressor) is borrowed and must outlive this.
  explicit PoseSolver(const BilinearModel& model);
  ~PoseSolver();

  // Moves `pose` (in: the prediction; out: the estimate) to fit `frame`, posing `body`
  // (whose rest shape is set) at every step. Allocates nothing per frame once the sizes
  // are stable. Throws embody::Error on bad options or a frame without camera or
  // silhouette.
  PoseSolveReport solve(const PoseSolveFrame& frame, SkinnedBody& body, RigPose& pose,
                        const PoseSolveOptions& options = {});

 private:
  const BilinearModel& model_;
  ModelSilhouette model_silhouette_;
  SilhouetteMatcher matcher_;
  std::vector<SilhouetteCorrespondence> pairs_;
  Eigen::MatrixXd normal_;
  Eigen::VectorXd gradient_, step_;
  RigPose prediction_, trial_;
  std::vector<int> contacts_;  // the round's lowest vertices (the floor term)
  std::vector<std::pair<double, int>> heights_;
  Eigen::MatrixXd damped_;
  Eigen::LDLT<Eigen::MatrixXd> ldlt_;
  std::unique_ptr<PoseSolverWorkspace> workspace_;  // the residuals' buffers
};

}  // namespace embody
