#include "model/pca.h"

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <type_traits>

#include "core/error.h"
#include "core/random.h"

namespace embody {
namespace {

// Orthonormal basis of the columns of Y (rows x l, rows >= l), in double.
Eigen::MatrixXd orthonormalColumns(const Eigen::MatrixXd& Y) {
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(Y);
  return qr.householderQ() * Eigen::MatrixXd::Identity(Y.rows(), Y.cols());
}

// Standard normal numbers from a seeded generator, portable (no std distribution, whose
// output is implementation-defined): Box-Muller on 53-bit uniforms.
Eigen::MatrixXd gaussianMatrix(int rows, int cols, uint64_t seed) {
  std::mt19937_64 gen(seed);  // not Random: the stream is part of the learned model
  const auto uniform = [&] { return uniform53Midpoint(gen); };
  Eigen::MatrixXd G(rows, cols);
  for (Eigen::Index i = 0; i < G.size(); i += 2) {
    const double r = std::sqrt(-2 * std::log(uniform())), t = 2 * M_PI * uniform();
    G.data()[i] = r * std::cos(t);
    if (i + 1 < G.size()) G.data()[i + 1] = r * std::sin(t);
  }
  return G;
}

// Keeps the k largest of ascending eigenvalues `values` (with vectors as columns),
// dropping numerically zero ones; returns them in decreasing order.
int leading(const Eigen::VectorXd& values, int k) {
  const int m = static_cast<int>(values.size());
  const double largest = m ? std::max(0.0, values(m - 1)) : 0.0;
  int kept = 0;
  while (kept < k && kept < m && values(m - 1 - kept) > 1e-12 * largest && largest > 0) ++kept;
  return kept;
}

template <typename Scalar>
PcaResult pcaImpl(const Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>& X,
                  const PcaOptions& options) {
  using MatrixS = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  options.Check();
  const int n = static_cast<int>(X.rows()), d = static_cast<int>(X.cols());
  if (n == 0 || d == 0) throw Error("principalComponents: empty sample matrix");
  PcaResult result;
  double total = 0;
  for (int j = 0; j < d; ++j) total += X.col(j).template cast<double>().squaredNorm();
  result.total_variance = total / n;
  const int m = std::min(n, d);
  const int k = std::min(options.components, m);

  if (m <= options.exact_limit || 4 * k > m) {
    result.exact = true;
    Eigen::MatrixXd Xd_storage;
    const Eigen::MatrixXd* Xd;
    if constexpr (std::is_same_v<Scalar, double>) {
      Xd = &X;
    } else {
      Xd_storage = X.template cast<double>();
      Xd = &Xd_storage;
    }
    if (d <= n) {
      Eigen::MatrixXd C = Eigen::MatrixXd::Zero(d, d);
      C.selfadjointView<Eigen::Lower>().rankUpdate(Xd->transpose());
      const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(C);
      const int kept = leading(eig.eigenvalues(), k);
      result.basis.resize(d, kept);
      result.variances.resize(kept);
      for (int i = 0; i < kept; ++i) {
        result.basis.col(i) = eig.eigenvectors().col(d - 1 - i);
        result.variances(i) = eig.eigenvalues()(d - 1 - i) / n;
      }
    } else {
      Eigen::MatrixXd G = Eigen::MatrixXd::Zero(n, n);
      G.selfadjointView<Eigen::Lower>().rankUpdate(*Xd);
      const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(G);
      const int kept = leading(eig.eigenvalues(), k);
      result.basis.resize(d, kept);
      result.variances.resize(kept);
      for (int i = 0; i < kept; ++i) {
        const double lambda = eig.eigenvalues()(n - 1 - i);
        result.basis.col(i).noalias() = Xd->transpose() * eig.eigenvectors().col(n - 1 - i);
        result.basis.col(i) /= std::sqrt(lambda);
        result.variances(i) = lambda / n;
      }
    }
    return result;
  }

  // Randomised subspace iteration (Halko et al. 2011, Alg. 4.4).
  result.exact = false;
  const int l = std::min(k + options.oversampling, m);
  MatrixS Q = orthonormalColumns(gaussianMatrix(d, l, options.seed)).template cast<Scalar>();
  MatrixS Y(n, l), Z(d, l);
  Y.noalias() = X * Q;
  Q = orthonormalColumns(Y.template cast<double>()).template cast<Scalar>();
  for (int it = 0; it < options.power_iterations; ++it) {
    Z.noalias() = X.transpose() * Q;
    const MatrixS Qz = orthonormalColumns(Z.template cast<double>()).template cast<Scalar>();
    Y.noalias() = X * Qz;
    Q = orthonormalColumns(Y.template cast<double>()).template cast<Scalar>();
  }
  // X^T Q = V S W^T (thin SVD, d x l): the leading right singular vectors of X within the
  // subspace Q, V = (X^T Q) W S^-1.
  Z.noalias() = X.transpose() * Q;
  const Eigen::MatrixXd Bt = Z.template cast<double>();
  const Eigen::MatrixXd BtB = Bt.transpose() * Bt;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(BtB);
  const int kept = leading(eig.eigenvalues(), k);
  result.basis.resize(d, kept);
  result.variances.resize(kept);
  for (int i = 0; i < kept; ++i) {
    const double lambda = eig.eigenvalues()(l - 1 - i);
    result.basis.col(i).noalias() = Bt * eig.eigenvectors().col(l - 1 - i);
    result.basis.col(i) /= std::sqrt(lambda);
    result.variances(i) = lambda / n;
  }
  return result;
}

}  // namespace

void PcaOptions::Check() const {
  if (components < 1) throw Error("PCA: components must be positive");
  if (exact_limit < 0) throw Error("PCA: negative exact_limit");
  if (power_iterations < 0) throw Error("PCA: negative power_iterations");
  if (oversampling < 0) throw Error("PCA: negative oversampling");
}

double PcaResult::explained() const {
  return total_variance > 0 ? variances.sum() / total_variance : 1.0;
}

PcaResult principalComponents(const Eigen::MatrixXd& X, const PcaOptions& options) {
  return pcaImpl<double>(X, options);
}

PcaResult principalComponents(const Eigen::MatrixXf& X, const PcaOptions& options) {
  return pcaImpl<float>(X, options);
}

}  // namespace embody
