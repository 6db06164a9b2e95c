// Rotation vectors (axis times angle, radians) and the cross-product matrix, for the
// small rotation steps of Gauss-Newton solvers: R <- exp([w]x) R.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace embody {

// [v]x, so that skew(v) * u = v.cross(u).
inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// exp([omega]x): the rotation by |omega| about omega's direction.
inline Eigen::Matrix3d rotationFromVector(const Eigen::Vector3d& omega) {
  const double angle = omega.norm();
  if (!(angle > 1e-300)) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix();
}

}  // namespace embody
