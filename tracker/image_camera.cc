#include "tracker/image_camera.h"

#include "core/error.h"

namespace embody {

ImageCamera ImageCamera::orthographic(int width, int height,
                                      const Eigen::Matrix3d& cam_from_world_rotation,
                                      double scale_px_per_m, const Eigen::Vector2d& principal_px) {
  ImageCamera camera;
  camera.projection = Projection::kOrthographic;
  camera.width = width;
  camera.height = height;
  camera.cam_from_world.linear() = cam_from_world_rotation;
  camera.scale_px_per_m = scale_px_per_m;
  camera.principal_px = principal_px;
  return camera;
}

ImageCamera ImageCamera::perspective(const PinholeCamera& pinhole) {
  ImageCamera camera;
  camera.projection = Projection::kPerspective;
  camera.width = pinhole.width;
  camera.height = pinhole.height;
  camera.cam_from_world = pinhole.cam_from_world;
  camera.K = pinhole.K;
  return camera;
}

PinholeCamera ImageCamera::pinhole() const {
  if (!isPerspective()) throw Error("ImageCamera::pinhole: the camera is orthographic");
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.K = K;
  camera.cam_from_world = cam_from_world;
  return camera;
}

Eigen::Vector2d ImageCamera::project(const Eigen::Vector3d& point_in_world) const {
  const Eigen::Vector3d p = cam_from_world * point_in_world;
  if (!isPerspective()) return scale_px_per_m * p.head<2>() + principal_px;
  const Eigen::Vector3d q = K * p;
  return q.head<2>() / q.z();
}

ViewRay ImageCamera::ray(const Eigen::Vector2d& pixel) const {
  const Eigen::Isometry3d world_from_cam = cam_from_world.inverse();
  ViewRay ray;
  if (isPerspective()) {
    const Eigen::Vector3d in_cam = K.triangularView<Eigen::Upper>().solve(pixel.homogeneous());
    ray.origin = world_from_cam.translation();
    ray.direction = (world_from_cam.linear() * in_cam).normalized();
  } else {
    const Eigen::Vector2d xy = (pixel - principal_px) / scale_px_per_m;
    ray.origin = world_from_cam * Eigen::Vector3d(xy.x(), xy.y(), 0.0);
    ray.direction = world_from_cam.linear().col(2);
  }
  return ray;
}

Eigen::Vector3d ImageCamera::viewDirection(const Eigen::Vector3d& point_in_world) const {
  if (!isPerspective()) return cam_from_world.linear().row(2).transpose();
  return (point_in_world - cam_from_world.inverse().translation()).normalized();
}

Eigen::Matrix<double, 2, 3> ImageCamera::projectionJacobian(
    const Eigen::Vector3d& point_in_world) const {
  const Eigen::Matrix3d R = cam_from_world.linear();
  if (!isPerspective()) return scale_px_per_m * R.topRows<2>();
  const Eigen::Vector3d q = K * (cam_from_world * point_in_world);
  Eigen::Matrix<double, 2, 3> d_pixel_d_q;
  d_pixel_d_q << 1 / q.z(), 0, -q.x() / (q.z() * q.z()), 0, 1 / q.z(), -q.y() / (q.z() * q.z());
  return d_pixel_d_q * K * R;
}

}  // namespace embody
