// The camera of one image from 2D-3D correspondences: the fitted body is the "virtual
// calibration object" of Hasler et al., CVPR 2010, Sec. 3.1. Image points (markers,
// silhouette contour points) are matched to 3D points of the synthesised body; these
// functions estimate the camera that best maps the 3D points onto their pixels.
//   - fitOrthographicCamera: the fitter's start (Sec. 3: the mean body rigidly rotated,
//     scaled and translated to fit a few markers), a scaled orthographic camera.
//   - perspectiveFromOrthographic: a perspective camera imaging the body like an
//     orthographic one, the start of the perspective refinement.
//   - fitPerspectiveCamera: Hartley-normalised DLT (Eq. 11: x cross P X = 0), RQ
//     decomposition into K [R | t], then Levenberg-Marquardt on the reprojection error
//     with the intrinsics of real cameras (zero skew, square pixels, principal point at
//     the image centre) unless told otherwise.
// Frames and units as in tracker/image_camera.h: world points in metres, pixels with x
// right, y down, (0, 0) the centre of the top-left pixel; camera x right, y down, z
// forward. Inputs: points_in_world[i] images to pixels[i]; `weights` is empty (every
// weight 1) or one weight >= 0 per point (0 ignores the point). Nothing here allocates
// on the heap: every buffer is a fixed-size accumulator, so the calls suit a 60 fps loop.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "tracker/image_camera.h"

namespace embody {

// What a fit achieved. Ordinary failure (no convergence) is reported here, not thrown.
struct CameraFit {
  ImageCamera camera;
  double rms_px = 0;   // weighted RMS reprojection error of `camera`: sqrt(sum w e^2 / sum w)
  int iterations = 0;  // Levenberg-Marquardt iterations of the returned solution
  bool converged = false;
  // How well the data determine the estimated parameters, in [0, 1]: the square root of
  // the ratio of the smallest to the largest eigenvalue of the Gauss-Newton normal matrix
  // with its diagonal scaled to 1 (independent of units). 0: some combination of
  // parameters (e.g. focal against distance for a flat body) is not determined at all.
  double conditioning = 0;
  // fitOrthographicCamera only: the depth-mirrored solution (the body turned the other
  // way about the image plane, e.g. yawed left instead of right) fits about as well as
  // `camera`, as it does for a nearly coplanar marker set; the caller should try both.
  bool ambiguous = false;
  // That mirrored solution, refined, and its RMS (filled by every rotation-estimating
  // orthographic fit; `ambiguous` says whether it is a real alternative).
  ImageCamera mirror_camera;
  double mirror_rms_px = 0;
};

struct OrthographicFitOptions {
  // Only solutions mapping up_in_world to image up (camera -y) are kept, which rules out
  // upside-down fits; if no local optimum is upright the best one is returned anyway.
  bool up_prior = true;
  Eigen::Vector3d up_in_world = Eigen::Vector3d::UnitY();  // also the axis of the starts
  // Known rotation (the rigid case): only scale and offset are estimated (closed form).
  std::optional<Eigen::Matrix3d> fixed_cam_from_world_rotation;
  double huber_px = 0;      // robust loss threshold in pixels; 0 = plain least squares
  int max_iterations = 50;  // per start
  // The mirrored solution counts as ambiguous when its RMS exceeds the best's by less than
  // max(ambiguity_rms_px, (ambiguity_ratio - 1) * best RMS).
  double ambiguity_rms_px = 2.0;
  double ambiguity_ratio = 1.5;

  // Throws embody::Error naming the first bad field.
  void Check() const;
};

// Scaled orthographic camera: pixel = s * (R X).head<2>() + c (Sec. 3). Unknowns R (3), s
// in px/m (1), c in px (2); >= 3 points. Starts: the affine fit's nearest scaled rotation
// when the points span 3D well, and rotations about up_in_world every 45 degrees (facing
// the camera, facing away and in between); each refined by Levenberg-Marquardt on the
// weighted (Huber) reprojection error, the best kept. The returned camera's
// cam_from_world has zero x, y translation and puts the nearest point at depth 0.
// Throws embody::Error for fewer than 3 points, mismatched sizes, non-finite input,
// negative weights, fewer than 3 points of positive weight, non-positive width or
// height, or bad options.
CameraFit fitOrthographicCamera(const std::vector<Eigen::Vector3d>& points_in_world,
                                const std::vector<Eigen::Vector2d>& pixels,
                                const std::vector<double>& weights, int width, int height,
                                const OrthographicFitOptions& options = {});

// A perspective camera with focal length `focal_px` and the principal point at the image
// centre ((width - 1) / 2, (height - 1) / 2) that images `centroid_in_world` where the
// orthographic camera does, at the same scale (distance = focal_px / scale_px_per_m) and
// with the same orientation. Throws embody::Error unless `orthographic` is orthographic
// with a positive scale and focal_px > 0.
ImageCamera perspectiveFromOrthographic(const ImageCamera& orthographic,
                                        const Eigen::Vector3d& centroid_in_world, double focal_px);

// The focal length in pixels of a lens of `focal_mm` on 35 mm film (36 mm wide) for an
// image `width_px` wide: focal_mm / 36 * width_px.
inline double focalPxFrom35mm(double focal_mm, int width_px) { return focal_mm / 36.0 * width_px; }

struct PerspectiveFitOptions {
  // Constraints of the refinement (all on by default: only focal, R and t are estimated,
  // so a body of small depth still determines the focal length). Off: that intrinsic
  // keeps its DLT value as the start and is estimated too.
  bool zero_skew = true;
  bool square_pixels = true;
  bool principal_at_center = true;  // at ((width - 1) / 2, (height - 1) / 2)
  // Known intrinsics (upper triangular, K(2,2) = 1): only R and t are estimated (PnP);
  // the constraints above are then ignored.
  std::optional<Eigen::Matrix3d> known_K;
  double huber_px = 3.0;    // robust loss threshold in pixels (ICP outliers); 0 = off
  int max_iterations = 50;  // Levenberg-Marquardt iterations
  // A log-normal prior on the focal length (square pixels, focal free): centred on this
  // lens (35 mm equivalent; 0: no prior) with this s.d. of log f, weighted as if every
  // correspondence had focal_prior_noise_px of noise. Where the body's depth is small
  // against its distance the data barely fix the focal length and it would run off
  // (towards the orthographic limit); the prior holds it to a plausible lens.
  double focal_prior_35mm = 0;
  double focal_prior_log_sd = 0.5;
  double focal_prior_noise_px = 2.0;
  // A known direction: the camera must map `world_direction` (unit, world) to
  // `camera_direction` (unit, camera frame), e.g. a standing body's head-to-feet line to
  // gravity from a known floor. Weighted like the data at direction_noise_rad per
  // correspondence: it fixes the camera's pitch and roll against the body, which the
  // data barely do when the body's depth is small against its distance.
  std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> known_direction;
  double direction_noise_rad = 0.005;
  // A known height: the camera centre c lies height_m above floor_point along
  // up_in_world (up . (c - floor_point) = height_m), e.g. a camera of known height over
  // the floor the body's feet stand on. Weighted like the data at height_noise_m per
  // correspondence.
  struct KnownHeight {
    Eigen::Vector3d up_in_world = Eigen::Vector3d::UnitY();
    Eigen::Vector3d floor_point = Eigen::Vector3d::Zero();
    double height_m = 0;
  };
  std::optional<KnownHeight> known_height;
  double height_noise_m = 0.002;
  // The DLT is rejected as degenerate when the second smallest singular value of its
  // (normalised) design matrix is below this fraction of the largest: the solution is
  // then not unique (coplanar or collinear points, too few distinct points).
  double degenerate_singular_ratio = 1e-6;

  // Throws embody::Error naming the first bad field.
  void Check() const;
};

// Hartley-normalised DLT (Eq. 11): the 3x4 projection matrix P, up to scale and sign,
// minimising the algebraic error of the weighted correspondences. >= 6 points, not
// coplanar. Throws embody::Error naming the problem (count, sizes, NaN, weights,
// coplanar or otherwise degenerate points).
Eigen::Matrix<double, 3, 4> solveDlt(const std::vector<Eigen::Vector3d>& points_in_world,
                                     const std::vector<Eigen::Vector2d>& pixels,
                                     const std::vector<double>& weights,
                                     double degenerate_singular_ratio = 1e-6);

// RQ decomposition P = lambda K [R | t] (lambda != 0 of either sign): K upper triangular
// with positive diagonal and K(2,2) = 1, R a rotation (det +1), the camera in front of
// the points P was made for (P's sign is fixed so that lambda > 0). Throws embody::Error
// when the left 3x3 block of P is singular or P is not finite.
void decomposeProjection(const Eigen::Matrix<double, 3, 4>& P, Eigen::Matrix3d& K,
                         Eigen::Isometry3d& cam_from_world);

// Perspective camera from >= 6 non-coplanar points: solveDlt, decomposeProjection, then
// the constrained refinement below started from the decomposed camera. Throws like solveDlt, or for
// non-positive width/height or bad options.
CameraFit fitPerspectiveCamera(const std::vector<Eigen::Vector3d>& points_in_world,
                               const std::vector<Eigen::Vector2d>& pixels,
                               const std::vector<double>& weights, int width, int height,
                               const PerspectiveFitOptions& options = {});

// Levenberg-Marquardt on the weighted (Huber) reprojection error from `initial` (a
// perspective camera, e.g. from perspectiveFromOrthographic or a previous frame), with the
// options' constraints imposed on its K first (or options.known_K substituted). Needs no
// DLT: half as many points of positive weight as estimated parameters suffice (3 when K
// is known, 4 with every constraint on, 6 with none; coplanar is fine). Throws embody::Error for an
// orthographic `initial`, bad input or options.
CameraFit refinePerspectiveCamera(const ImageCamera& initial,
                                  const std::vector<Eigen::Vector3d>& points_in_world,
                                  const std::vector<Eigen::Vector2d>& pixels,
                                  const std::vector<double>& weights,
                                  const PerspectiveFitOptions& options = {});

}  // namespace embody
