#include "model/keypoint_regressor.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/error.h"

namespace embody {
namespace {

// The solution on the passive set P of min 1/2 w^T G w - c^T w, sum(w) = 1: z =
// G_PP^-1 (c_P - mu 1) with mu making the sum 1. Returns mu.
double solvePassive(const Eigen::MatrixXd& G, const Eigen::VectorXd& c, const std::vector<int>& P,
                    Eigen::VectorXd& z) {
  const int n = static_cast<int>(P.size());
  Eigen::MatrixXd Gp(n, n);
  Eigen::VectorXd cp(n);
  for (int a = 0; a < n; ++a) {
    cp(a) = c(P[a]);
    for (int b = 0; b < n; ++b) Gp(a, b) = G(P[a], P[b]);
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(Gp);
  if (llt.info() != Eigen::Success) throw Error("simplexLeastSquares: G is not positive definite");
  const Eigen::VectorXd gc = llt.solve(cp), g1 = llt.solve(Eigen::VectorXd::Ones(n));
  const double mu = (gc.sum() - 1.0) / g1.sum();
  z = gc - mu * g1;
  return mu;
}

}  // namespace

void KeypointRegressorOptions::Check() const {
  if (candidates < 1) throw Error("keypoint regressor: candidates must be at least 1");
  if (selection_samples < 1)
    throw Error("keypoint regressor: selection_samples must be at least 1");
  if (!(ridge >= 0 && std::isfinite(ridge)))
    throw Error("keypoint regressor: ridge must be finite and >= 0");
}

Eigen::Vector3d KeypointRegressor::apply(const Vertices& mesh, int k) const {
  if (k < 0 || k >= size()) {
    throw Error("keypoint " + std::to_string(k) + " out of range (" + std::to_string(size()) +
                " keypoints)");
  }
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (const auto& [v, w] : weights[k]) {
    if (v >= mesh.rows()) {
      throw Error("keypoint '" + names[k] + "': the mesh has " + std::to_string(mesh.rows()) +
                  " vertices, the regressor uses vertex " + std::to_string(v));
    }
    p += w * mesh.row(v).transpose();
  }
  return p;
}

void KeypointRegressor::check(int vertex_count, const std::string& what) const {
  if (weights.size() != names.size()) {
    throw Error(what + ": " + std::to_string(weights.size()) + " weight lists for " +
                std::to_string(names.size()) + " keypoint names");
  }
  for (size_t k = 0; k < names.size(); ++k) {
    if (names[k].empty()) throw Error(what + ": keypoint " + std::to_string(k) + " has no name");
    for (size_t l = 0; l < k; ++l) {
      if (names[l] == names[k]) throw Error(what + ": keypoint '" + names[k] + "' appears twice");
    }
    const std::string who = what + ": keypoint '" + names[k] + "'";
    if (weights[k].empty()) throw Error(who + " has no weights");
    double sum = 0;
    int last = -1;
    for (const auto& [v, w] : weights[k]) {
      if (v <= last || v >= vertex_count) {
        throw Error(who + ": vertex " + std::to_string(v) +
                    " out of range or out of order (vertices increase, below " +
                    std::to_string(vertex_count) + ")");
      }
      if (!(std::isfinite(w) && w >= 0)) {
        throw Error(who + ": weight " + std::to_string(w) + " is negative or not finite");
      }
      last = v;
      sum += w;
    }
    if (!(std::abs(sum - 1.0) <= 1e-9)) {
      throw Error(who + ": weights sum to " + std::to_string(sum) + ", not 1");
    }
  }
}

Eigen::VectorXd simplexLeastSquares(const Eigen::MatrixXd& G, const Eigen::VectorXd& c) {
  const int n = static_cast<int>(G.rows());
  if (n == 0 || G.cols() != n || c.size() != n) throw Error("simplexLeastSquares: bad sizes");
  // Start at the best single vertex (a feasible point).
  int best = 0;
  for (int i = 1; i < n; ++i) {
    if (0.5 * G(i, i) - c(i) < 0.5 * G(best, best) - c(best)) best = i;
  }
  Eigen::VectorXd w = Eigen::VectorXd::Zero(n), z;
  w(best) = 1;
  std::vector<int> P{best};
  std::vector<bool> in(n, false);
  in[best] = true;
  const double scale = G.diagonal().cwiseAbs().maxCoeff() + c.cwiseAbs().maxCoeff();
  const double tol = 1e-12 * std::max(scale, 1e-300);
  for (int outer = 0; outer < 4 * n + 10; ++outer) {
    // Multipliers of the bounds: lambda = G w - c + mu 1 (>= 0 at the optimum).
    const double mu = solvePassive(G, c, P, z);
    const Eigen::VectorXd gradient = G * w - c;
    int enter = -1;
    double most = -tol;
    for (int i = 0; i < n; ++i) {
      if (!in[i] && gradient(i) + mu < most) {
        most = gradient(i) + mu;
        enter = i;
      }
    }
    if (enter < 0) break;
    P.push_back(enter);
    in[enter] = true;
    for (int inner = 0; inner < 4 * n + 10; ++inner) {
      solvePassive(G, c, P, z);
      if (z.minCoeff() > 0) {
        for (size_t a = 0; a < P.size(); ++a) w(P[a]) = z(a);
        break;
      }
      // Step from w towards z until the first weight reaches 0; drop those at 0.
      double alpha = 1;
      for (size_t a = 0; a < P.size(); ++a) {
        if (z(a) <= 0) alpha = std::min(alpha, w(P[a]) / (w(P[a]) - z(a)));
      }
      for (size_t a = 0; a < P.size(); ++a) w(P[a]) += alpha * (z(a) - w(P[a]));
      std::vector<int> kept;
      for (int i : P) {
        if (w(i) > 1e-15) {
          kept.push_back(i);
        } else {
          w(i) = 0;
          in[i] = false;
        }
      }
      P = kept;
      if (P.empty()) throw Error("simplexLeastSquares: no weights left (G is singular)");
    }
  }
  w = w.cwiseMax(0.0);
  return w / w.sum();
}

KeypointRegressor fitKeypointRegressor(const std::vector<std::string>& names,
                                       const std::vector<const Vertices*>& meshes,
                                       const std::vector<const Vertices*>& truth,
                                       const KeypointRegressorOptions& options) {
  options.Check();
  if (meshes.empty() || meshes.size() != truth.size()) {
    throw Error("keypoint regressor: " + std::to_string(meshes.size()) + " meshes and " +
                std::to_string(truth.size()) + " keypoint sets (need as many, at least one)");
  }
  const int N = static_cast<int>(meshes.size()), K = static_cast<int>(names.size());
  const Eigen::Index V = meshes[0]->rows();
  for (int n = 0; n < N; ++n) {
    if (meshes[n]->rows() != V || truth[n]->rows() != K || V == 0) {
      throw Error("keypoint regressor: pair " + std::to_string(n) + " has " +
                  std::to_string(meshes[n]->rows()) + " vertices and " +
                  std::to_string(truth[n]->rows()) + " keypoints, expected " + std::to_string(V) +
                  " and " + std::to_string(K));
    }
  }
  const int C = static_cast<int>(std::min<Eigen::Index>(options.candidates, V));
  const int S = std::min(N, options.selection_samples);
  KeypointRegressor r;
  r.names = names;
  r.weights.resize(K);
  Eigen::VectorXd distance(V);
  std::vector<int> order(V);
  for (int k = 0; k < K; ++k) {
    // The candidates: nearest on average over evenly spaced pairs.
    distance.setZero();
    for (int s = 0; s < S; ++s) {
      const int n = static_cast<int>((static_cast<int64_t>(s) * N) / S);
      distance += (meshes[n]->rowwise() - truth[n]->row(k)).rowwise().norm();
    }
    std::iota(order.begin(), order.end(), 0);
    std::partial_sort(order.begin(), order.begin() + C, order.end(),
                      [&](int a, int b) { return distance(a) < distance(b); });
    std::vector<int> cand(order.begin(), order.begin() + C);
    std::sort(cand.begin(), cand.end());
    // Normal equations over all pairs, each centred on its candidates' mean (the sum-to-1
    // constraint makes the fit invariant to that shift; it conditions G).
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(C, C), A(3, C);
    Eigen::VectorXd c = Eigen::VectorXd::Zero(C);
    for (int n = 0; n < N; ++n) {
      for (int a = 0; a < C; ++a) A.col(a) = meshes[n]->row(cand[a]).transpose();
      const Eigen::Vector3d centre = A.rowwise().mean();
      A.colwise() -= centre;
      const Eigen::Vector3d b = truth[n]->row(k).transpose() - centre;
      G.noalias() += A.transpose() * A;
      c.noalias() += A.transpose() * b;
    }
    const double mean_diagonal = G.diagonal().mean();
    G.diagonal().array() += options.ridge * mean_diagonal + 1e-12 * (mean_diagonal + 1e-300);
    const Eigen::VectorXd w = simplexLeastSquares(G, c);
    double sum = 0;
    for (int a = 0; a < C; ++a) {
      if (w(a) > 0) {
        r.weights[k].emplace_back(cand[a], w(a));
        sum += w(a);
      }
    }
    for (auto& entry : r.weights[k]) entry.second /= sum;  // exactly 1 up to rounding
  }
  return r;
}

}  // namespace embody
