// The keypoint regressor (model/keypoint_regressor.h): the simplex-constrained least
// squares against brute force over every support, recovery of a known regressor from
// deformed point clouds, rigid equivariance, and the checks of bad regressors.
#include "model/keypoint_regressor.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "core/error.h"
#include "tests/support/errors.h"

namespace embody {
namespace {

double objective(const Eigen::MatrixXd& G, const Eigen::VectorXd& c, const Eigen::VectorXd& w) {
  return 0.5 * w.dot(G * w) - c.dot(w);
}

// The optimum by enumeration: on every support the equality-constrained minimum, kept
// when it is feasible.
Eigen::VectorXd bruteForce(const Eigen::MatrixXd& G, const Eigen::VectorXd& c) {
  const int n = static_cast<int>(G.rows());
  Eigen::VectorXd best;
  double best_value = std::numeric_limits<double>::infinity();
  for (int mask = 1; mask < (1 << n); ++mask) {
    std::vector<int> S;
    for (int i = 0; i < n; ++i) {
      if (mask & (1 << i)) S.push_back(i);
    }
    const int m = static_cast<int>(S.size());
    Eigen::MatrixXd kkt = Eigen::MatrixXd::Zero(m + 1, m + 1);
    Eigen::VectorXd rhs(m + 1);
    for (int a = 0; a < m; ++a) {
      for (int b = 0; b < m; ++b) kkt(a, b) = G(S[a], S[b]);
      kkt(a, m) = kkt(m, a) = 1;
      rhs(a) = c(S[a]);
    }
    rhs(m) = 1;
    const Eigen::VectorXd sol = kkt.fullPivLu().solve(rhs);
    if (sol.head(m).minCoeff() < -1e-12) continue;
    Eigen::VectorXd w = Eigen::VectorXd::Zero(n);
    for (int a = 0; a < m; ++a) w(S[a]) = std::max(0.0, sol(a));
    if (objective(G, c, w) < best_value) {
      best_value = objective(G, c, w);
      best = w;
    }
  }
  return best;
}

TEST(KeypointRegressor, SimplexLeastSquaresMatchesBruteForce) {
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 2 + trial % 7;
    Eigen::MatrixXd A(n + 3, n);
    for (int i = 0; i < A.size(); ++i) A.data()[i] = normal(rng);
    const Eigen::MatrixXd G = A.transpose() * A + 1e-3 * Eigen::MatrixXd::Identity(n, n);
    Eigen::VectorXd c(n);
    for (int i = 0; i < n; ++i) c(i) = 3 * normal(rng);
    const Eigen::VectorXd w = simplexLeastSquares(G, c), truth = bruteForce(G, c);
    EXPECT_GE(w.minCoeff(), 0.0);
    EXPECT_NEAR(w.sum(), 1.0, 1e-12);
    EXPECT_NEAR(objective(G, c, w), objective(G, c, truth),
                1e-9 * (1 + std::abs(objective(G, c, truth))))
        << "trial " << trial;
    EXPECT_LT((w - truth).norm(), 1e-6) << "trial " << trial;
  }
  EXPECT_THROW(simplexLeastSquares(Eigen::MatrixXd(2, 3), Eigen::VectorXd(2)), Error);
}

// Point clouds of one "topology" deformed smoothly and moved rigidly; the truth is a
// known convex combination of a few vertices, which the fit must recover on clouds it
// did not see.
TEST(KeypointRegressor, RecoversAKnownRegressorAndIsRigidlyEquivariant) {
  std::mt19937 rng(3);
  std::normal_distribution<double> normal;
  const int V = 300;
  Vertices base(V, 3);
  for (int i = 0; i < base.size(); ++i) base.data()[i] = 0.2 * normal(rng);
  const std::vector<std::pair<int, double>> known = {{5, 0.1}, {17, 0.4}, {99, 0.3}, {250, 0.2}};
  const auto sample = [&](Vertices& mesh, Vertices& truth) {
    const Eigen::Matrix3d R = Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng))
                                  .normalized()
                                  .toRotationMatrix();
    const Eigen::RowVector3d t(normal(rng), normal(rng), normal(rng));
    const Eigen::Vector3d bend(normal(rng), normal(rng), normal(rng));
    mesh.resize(V, 3);
    for (int i = 0; i < V; ++i) {
      Eigen::Vector3d p = base.row(i).transpose();
      p += 0.3 * p.squaredNorm() * bend;  // a smooth non-rigid deformation
      mesh.row(i) = (R * p).transpose() + t;
    }
    truth.setZero(1, 3);
    for (const auto& [v, w] : known) truth.row(0) += w * mesh.row(v);
  };
  std::vector<Vertices> meshes(60), truths(60);
  for (int n = 0; n < 60; ++n) sample(meshes[n], truths[n]);
  std::vector<const Vertices*> pm, pt;
  for (int n = 0; n < 60; ++n) {
    pm.push_back(&meshes[n]);
    pt.push_back(&truths[n]);
  }
  KeypointRegressorOptions options;
  options.candidates = V;  // every vertex may be chosen
  options.ridge = 0;
  const KeypointRegressor r = fitKeypointRegressor({"joint"}, pm, pt, options);
  ASSERT_EQ(r.size(), 1);
  EXPECT_NO_THROW(r.check(V, "fit"));
  for (int trial = 0; trial < 10; ++trial) {
    Vertices mesh, truth;
    sample(mesh, truth);
    EXPECT_LT((r.apply(mesh, 0) - truth.row(0).transpose()).norm(), 1e-6);
  }
  // With the default candidates and ridge the fit is still close.
  const KeypointRegressor d = fitKeypointRegressor({"joint"}, pm, pt);
  EXPECT_LE(d.weights[0].size(), 96u);
  EXPECT_NO_THROW(d.check(V, "fit"));
  Vertices mesh, truth;
  sample(mesh, truth);
  EXPECT_LT((d.apply(mesh, 0) - truth.row(0).transpose()).norm(), 0.02);
  // A rigid motion of the mesh moves the regressed point with it.
  const Eigen::Isometry3d T = Eigen::Translation3d(1, -2, 0.5) *
                              Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized());
  Vertices moved(V, 3);
  for (int i = 0; i < V; ++i)
    moved.row(i) = (T * Eigen::Vector3d(mesh.row(i).transpose())).transpose();
  EXPECT_LT((d.apply(moved, 0) - T * d.apply(mesh, 0)).norm(), 1e-12);
  // Sizes and options.
  EXPECT_ERROR_HAS(fitKeypointRegressor({"a", "b"}, pm, pt), "expected 300 and 2");
  EXPECT_ERROR_HAS(fitKeypointRegressor({"a"}, {}, {}), "at least one");
  options.candidates = 0;
  EXPECT_ERROR_HAS(fitKeypointRegressor({"a"}, pm, pt, options), "candidates");
  options.candidates = 4;
  options.ridge = -1;
  EXPECT_ERROR_HAS(fitKeypointRegressor({"a"}, pm, pt, options), "ridge");
  EXPECT_ERROR_HAS(d.apply(mesh, 1), "out of range");
  EXPECT_ERROR_HAS(d.apply(Vertices::Zero(3, 3), 0), "the mesh has 3 vertices");
}

TEST(KeypointRegressor, CheckNamesWhatIsWrong) {
  KeypointRegressor r;
  r.names = {"nose", "left_eye"};
  r.weights = {{{0, 0.25}, {3, 0.75}}, {{2, 1.0}}};
  EXPECT_NO_THROW(r.check(4, "m"));
  EXPECT_ERROR_HAS(r.check(3, "m"), "m: keypoint 'nose': vertex 3 out of range");
  KeypointRegressor bad = r;
  bad.weights[0][0].second = -0.25;
  bad.weights[0][1].second = 1.25;
  EXPECT_ERROR_HAS(bad.check(4, "m"), "weight -0.25");
  bad = r;
  bad.weights[1][0].second = 0.9;
  EXPECT_ERROR_HAS(bad.check(4, "m"), "'left_eye': weights sum to 0.9");
  bad = r;
  bad.weights[0] = {{3, 0.5}, {0, 0.5}};
  EXPECT_ERROR_HAS(bad.check(4, "m"), "out of order");
  bad = r;
  bad.weights[1].clear();
  EXPECT_ERROR_HAS(bad.check(4, "m"), "has no weights");
  bad = r;
  bad.names[1] = "nose";
  EXPECT_ERROR_HAS(bad.check(4, "m"), "'nose' appears twice");
  bad = r;
  bad.weights.pop_back();
  EXPECT_ERROR_HAS(bad.check(4, "m"), "1 weight lists for 2 keypoint names");
}

}  // namespace
}  // namespace embody
