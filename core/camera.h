// Pinhole camera in OpenCV's convention: camera x right, y down, z forward (the optical
// axis); pixel (0,0) is the centre of the top-left pixel. Metres for every length.
//   point_in_cam = cam_from_world * point_in_world
//   pixel        = dehomogenise(K * point_in_cam)
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace embody {

struct PinholeCamera {
  int width = 640;                                                   // pixels
  int height = 480;                                                  // pixels
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();                   // intrinsics, pixels
  Eigen::Isometry3d cam_from_world = Eigen::Isometry3d::Identity();  // rigid, metres

  // Camera with focal length `focal_px` and the principal point at the image centre.
  static PinholeCamera fromFocal(int width, int height, double focal_px);

  // Camera at `eye_in_world` looking at `target_in_world`, with `up_in_world` mapped to
  // image up (camera -y).
  void lookAt(const Eigen::Vector3d& eye_in_world, const Eigen::Vector3d& target_in_world,
              const Eigen::Vector3d& up_in_world = Eigen::Vector3d::UnitY());

  Eigen::Vector3d center_in_world() const { return cam_from_world.inverse().translation(); }

  // Pixel of a world point; the point must be in front of the camera (z > 0).
  Eigen::Vector2d project(const Eigen::Vector3d& point_in_world) const {
    const Eigen::Vector3d p = K * (cam_from_world * point_in_world);
    return p.head<2>() / p.z();
  }

  // 3x4 projection matrix P = K [R | t].
  Eigen::Matrix<double, 3, 4> projection() const {
    return K * cam_from_world.matrix().topRows<3>();
  }
};

}  // namespace embody
