#include "core/camera.h"

namespace embody {

PinholeCamera PinholeCamera::fromFocal(int width, int height, double focal_px) {
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.K << focal_px, 0, (width - 1) * 0.5, 0, focal_px, (height - 1) * 0.5, 0, 0, 1;
  return camera;
}

void PinholeCamera::lookAt(const Eigen::Vector3d& eye_in_world,
                           const Eigen::Vector3d& target_in_world,
                           const Eigen::Vector3d& up_in_world) {
  const Eigen::Vector3d z = (target_in_world - eye_in_world).normalized();  // forward
  const Eigen::Vector3d x = z.cross(up_in_world).normalized();              // right (image x)
  const Eigen::Vector3d y = z.cross(x);                                     // down (image y)
  Eigen::Matrix3d world_from_cam_rotation;
  world_from_cam_rotation << x, y, z;
  cam_from_world.linear() = world_from_cam_rotation.transpose();
  cam_from_world.translation() = -(world_from_cam_rotation.transpose() * eye_in_world);
}

}  // namespace embody
