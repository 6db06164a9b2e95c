// The camera of one image as the fitter sees it: orthographic while it starts (Hasler et
// al., CVPR 2010, Sec. 3: all projection rays parallel to the optical axis), perspective
// once calibrated (Sec. 3.1). OpenCV's convention: camera x right, y down, z forward;
// pixel (0,0) is the centre of the top-left pixel; metres for every length.
//   orthographic: pixel = scale_px_per_m * (cam_from_world * X).head<2>() + principal_px
//   perspective:  pixel = dehomogenise(K * (cam_from_world * X))
// For the orthographic camera cam_from_world's translation only sets the depth origin
// (its x and y are absorbed by principal_px).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/camera.h"

namespace embody {

// A line in the world: origin + s * direction, direction unit length.
struct ViewRay {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
};

struct ImageCamera {
  enum class Projection { kOrthographic, kPerspective };
  Projection projection = Projection::kOrthographic;
  int width = 640, height = 480;  // pixels
  Eigen::Isometry3d cam_from_world = Eigen::Isometry3d::Identity();
  // kOrthographic: pixels per metre and the image of the camera's optical axis.
  double scale_px_per_m = 1.0;
  Eigen::Vector2d principal_px = Eigen::Vector2d::Zero();
  // kPerspective: the intrinsics (upper triangular, K(2,2) = 1).
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();

  static ImageCamera orthographic(int width, int height,
                                  const Eigen::Matrix3d& cam_from_world_rotation,
                                  double scale_px_per_m, const Eigen::Vector2d& principal_px);
  static ImageCamera perspective(const PinholeCamera& camera);
  // The pinhole camera of a kPerspective camera (throws embody::Error otherwise).
  PinholeCamera pinhole() const;

  bool isPerspective() const { return projection == Projection::kPerspective; }

  // Pixel of a world point (perspective: the point must be in front, z > 0).
  Eigen::Vector2d project(const Eigen::Vector3d& point_in_world) const;
  // The world ray that images to `pixel`: perspective from the camera centre, orthographic
  // from the plane z_cam = 0; both pointing forward (away from the camera).
  ViewRay ray(const Eigen::Vector2d& pixel) const;
  // Unit direction in the world from the camera towards `point_in_world` (orthographic:
  // the optical axis, the same for every point). A surface with normal n faces the camera
  // where n . viewDirection(p) < 0.
  Eigen::Vector3d viewDirection(const Eigen::Vector3d& point_in_world) const;
  // 2x3 Jacobian of project() at a world point.
  Eigen::Matrix<double, 2, 3> projectionJacobian(const Eigen::Vector3d& point_in_world) const;
};

}  // namespace embody
