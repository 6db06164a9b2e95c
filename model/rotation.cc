#include "model/rotation.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <string>

#include "core/error.h"

namespace embody {

void polarDecomposition(const Eigen::Matrix3d& A, Eigen::Matrix3d& R, Eigen::Matrix3d& D) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Vector3d s = svd.singularValues();  // decreasing
  if ((U * V.transpose()).determinant() < 0) {
    // A reflection: flip the singular vector of the smallest singular value so R stays
    // proper; D takes the sign, D = V diag(s1, s2, -s3) V^T.
    U.col(2) = -U.col(2);
    s(2) = -s(2);
  }
  R = U * V.transpose();
  D = V * s.asDiagonal() * V.transpose();
  D = 0.5 * (D + D.transpose()).eval();  // exactly symmetric
}

Eigen::Vector3d quaternionLog(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();  // the representative with w >= 0
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();  // sin(theta/2)
  // theta/2 = atan2(s, w), accurate for all angles; (theta/2) / s -> 1/w as s -> 0 with
  // relative error s^2/3, below rounding for s < 1e-8.
  const double scale = s < 1e-8 ? 1.0 / q.w() : std::atan2(s, q.w()) / s;
  return scale * v;
}

Eigen::Quaterniond quaternionExp(const Eigen::Vector3d& log_q) {
  const double h = log_q.norm();  // theta/2
  // Both in one block, so the compiler computes them with one sincos.
  const double c = std::cos(h), s = std::sin(h);
  // sin(h)/h, with its series below 1e-4 (next term h^4/120 < 1e-18).
  const double sinc = h < 1e-4 ? 1.0 - h * h / 6.0 : s / h;
  Eigen::Quaterniond q;
  q.w() = c;
  q.vec() = sinc * log_q;
  return q;
}

Eigen::Vector3d rotationLog(const Eigen::Matrix3d& R) {
  return quaternionLog(Eigen::Quaterniond(R));
}

Eigen::Matrix3d rotationExp(const Eigen::Vector3d& log_q) {
  return quaternionExp(log_q).toRotationMatrix();
}

void QuaternionMean::add(const Eigen::Quaterniond& q, double weight) {
  const Eigen::Vector4d c = q.coeffs().normalized();  // (x, y, z, w)
  M_.noalias() += weight * c * c.transpose();
  total_weight_ += weight;
}

Eigen::Quaterniond QuaternionMean::mean(double* concentration, double* gap) const {
  const double trace = M_.trace();
  if (!(trace > 0)) {
    if (concentration) *concentration = 1;
    if (gap) *gap = 1;
    return Eigen::Quaterniond::Identity();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(M_);  // eigenvalues increasing
  const Eigen::Vector4d c = eig.eigenvectors().col(3).normalized();
  if (concentration) *concentration = eig.eigenvalues()(3) / trace;
  if (gap) *gap = (eig.eigenvalues()(3) - eig.eigenvalues()(2)) / trace;
  Eigen::Quaterniond q(c(3), c(0), c(1), c(2));
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  return q;
}

Eigen::Quaterniond meanRotation(const std::vector<Eigen::Quaterniond>& rotations,
                                const std::vector<double>& weights, double* concentration) {
  if (!weights.empty() && weights.size() != rotations.size()) {
    throw Error("meanRotation: " + std::to_string(weights.size()) + " weights for " +
                std::to_string(rotations.size()) + " rotations");
  }
  QuaternionMean mean;
  for (size_t i = 0; i < rotations.size(); ++i) {
    mean.add(rotations[i], weights.empty() ? 1.0 : weights[i]);
  }
  return mean.mean(concentration);
}

}  // namespace embody
