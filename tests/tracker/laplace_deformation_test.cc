#include "tracker/laplace_deformation.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <queue>
#include <random>
#include <vector>

#include "core/camera.h"
#include "tests/support/errors.h"
#include "tests/support/primitives.h"
#include "tracker/image_camera.h"

namespace embody {
namespace {

// The test's own cotangent Laplacian, dense, from the angles (atan2 then 1 / tan).
Eigen::MatrixXd denseCotanLaplacian(const Vertices& v, const Triangles& t) {
  const int n = static_cast<int>(v.rows());
  Eigen::MatrixXd L = Eigen::MatrixXd::Zero(n, n);
  for (int f = 0; f < t.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int a = t(f, k), b = t(f, (k + 1) % 3), c = t(f, (k + 2) % 3);
      const Eigen::Vector3d e1 = (v.row(b) - v.row(a)).transpose();
      const Eigen::Vector3d e2 = (v.row(c) - v.row(a)).transpose();
      const double angle = std::atan2(e1.cross(e2).norm(), e1.dot(e2));
      const double w = 0.5 / std::tan(angle);
      L(b, c) -= w;
      L(c, b) -= w;
      L(b, b) += w;
      L(c, c) += w;
    }
  }
  return L;
}

// A constraint as the test sees it: point = sum u_a v_{i_a}; line or plane.
struct TestConstraint {
  std::vector<int> vertices;
  std::vector<double> u;
  Eigen::Vector3d origin, direction;  // unit direction / normal
  double weight;
  bool ray;
};

Eigen::Vector3d pointOf(const TestConstraint& c, const Vertices& v) {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (size_t a = 0; a < c.vertices.size(); ++a) p += c.u[a] * v.row(c.vertices[a]).transpose();
  return p;
}

// E(v) of the header, computed from its definition.
double energy(const Vertices& v, const Vertices& v0, const Eigen::MatrixXd& L,
              const std::vector<TestConstraint>& cs, const LaplaceDeformationOptions& o) {
  const Eigen::MatrixXd lap = L * (v - v0);  // L v - delta
  double e = o.laplacian_weight * lap.squaredNorm() + o.anchor_weight * (v - v0).squaredNorm();
  for (const auto& c : cs) {
    const Eigen::Vector3d r = pointOf(c, v) - c.origin;
    if (c.ray) {
      e += o.ray_weight * c.weight * r.cross(c.direction).squaredNorm();
    } else {
      e += o.plane_weight * c.weight * std::pow(c.direction.dot(r), 2);
    }
  }
  return e;
}

void addAll(const std::vector<TestConstraint>& cs, LaplaceConstraints& out) {
  for (const auto& c : cs) {
    if (c.ray) {
      out.addRay(c.vertices, c.u, ViewRay{c.origin, c.direction}, c.weight);
    } else {
      out.addPlane(c.vertices, c.u, c.origin, c.direction, c.weight);
    }
  }
}

// Ring distance (edges) of every vertex from `sources`.
std::vector<int> ringDistance(const Mesh& m, const std::vector<int>& sources) {
  const int n = static_cast<int>(m.vertices.rows());
  std::vector<std::vector<int>> adj(n);
  for (int f = 0; f < m.triangles.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      adj[m.triangles(f, k)].push_back(m.triangles(f, (k + 1) % 3));
      adj[m.triangles(f, (k + 1) % 3)].push_back(m.triangles(f, k));
    }
  }
  std::vector<int> d(n, -1);
  std::queue<int> q;
  for (int s : sources) {
    d[s] = 0;
    q.push(s);
  }
  while (!q.empty()) {
    const int i = q.front();
    q.pop();
    for (int j : adj[i]) {
      if (d[j] < 0) {
        d[j] = d[i] + 1;
        q.push(j);
      }
    }
  }
  return d;
}

// An icosphere with a little noise, so that no symmetry hides an indexing mistake.
Mesh noisySphere(int frequency, unsigned seed = 1) {
  Mesh m = icosphere(frequency, 1.0, Eigen::Vector3d(0.1, -0.2, 0.3));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.01, 0.01);
  for (int i = 0; i < m.vertices.rows(); ++i) {
    for (int a = 0; a < 3; ++a) m.vertices(i, a) += u(rng);
  }
  return m;
}

// The solve tests run for both solvers. kFast gets a tight tolerance here: conjugate
// gradients reach the exact minimiser (in exact arithmetic within rank(constraints) + 1
// iterations), so the same tolerances as kExact's hold; its default tolerance is checked
// against kExact separately (FastSolverMatchesExactAtDefaultTolerance).
class LaplaceSolvers : public ::testing::TestWithParam<LaplaceSolver> {
 protected:
  static LaplaceDeformationOptions withSolver(LaplaceDeformationOptions o = {}) {
    o.solver = GetParam();
    o.fast_tolerance = 1e-13;
    o.fast_max_iterations = 20000;
    return o;
  }
};

INSTANTIATE_TEST_SUITE_P(Solver, LaplaceSolvers,
                         ::testing::Values(LaplaceSolver::kExact, LaplaceSolver::kFast),
                         [](const auto& info) {
                           return info.param == LaplaceSolver::kExact ? "Exact" : "Fast";
                         });

TEST(LaplaceDeformation, LaplacianIsTheCotangentLaplacian) {
  const Mesh m = noisySphere(3);
  LaplaceDeformation deform(static_cast<int>(m.vertices.rows()), m.triangles);
  deform.setReference(m.vertices);
  const Eigen::MatrixXd expected = denseCotanLaplacian(m.vertices, m.triangles);
  EXPECT_LT((Eigen::MatrixXd(deform.laplacian()) - expected).cwiseAbs().maxCoeff(), 1e-12);
  // Flat interior vertices of a grid have zero Laplacian coordinates (linear precision).
  const Mesh grid = bumpedGrid(4, 4, 0.0);
  LaplaceDeformation flat(static_cast<int>(grid.vertices.rows()), grid.triangles);
  flat.setReference(grid.vertices);
  const Eigen::MatrixXd delta = Eigen::MatrixXd(flat.laplacian()) * grid.vertices;
  EXPECT_LT(delta.row(2 * 5 + 2).norm(), 1e-12);
  EXPECT_GT(delta.row(0).norm(), 1e-3);  // a corner's is not
}

TEST_P(LaplaceSolvers, NoConstraintsReturnsTheReference) {
  const Mesh m = noisySphere(4);
  LaplaceDeformation deform(static_cast<int>(m.vertices.rows()), m.triangles, {}, withSolver());
  Vertices out;
  ASSERT_TRUE(deform.solve(m.vertices, LaplaceConstraints(), out));
  EXPECT_LT((out - m.vertices).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_TRUE(deform.rayResiduals().empty());
}

// Every vertex on the camera's ray through its translated position: the mesh follows.
void expectTranslationRecovered(const ImageCamera& camera, const Eigen::Vector3d& t,
                                double anchor_weight, LaplaceDeformationOptions options) {
  const Mesh m = noisySphere(3);
  options.anchor_weight = anchor_weight;
  LaplaceDeformation deform(static_cast<int>(m.vertices.rows()), m.triangles, {}, options);
  LaplaceConstraints c;
  for (int i = 0; i < m.vertices.rows(); ++i) {
    const Eigen::Vector3d target = m.vertices.row(i).transpose() + t;
    c.addRay(i, camera.ray(camera.project(target)), 1e4);
  }
  Vertices out;
  ASSERT_TRUE(deform.solve(m.vertices, c, out));
  Vertices expected = m.vertices;
  expected.rowwise() += t.transpose();
  EXPECT_LT((out - expected).cwiseAbs().maxCoeff(), 1e-6);
  for (double r : deform.rayResiduals()) EXPECT_LT(r, 1e-6);
}

ImageCamera perspectiveCamera() {
  PinholeCamera pinhole = PinholeCamera::fromFocal(640, 480, 500.0);
  pinhole.lookAt({0.5, 0.8, -4.0}, {0.0, 0.0, 0.0});
  return ImageCamera::perspective(pinhole);
}

ImageCamera orthographicCamera() {
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.3, 1.0, 0.2).normalized()).toRotationMatrix() *
      Eigen::Vector3d(1, -1, -1).asDiagonal();
  ImageCamera camera = ImageCamera::orthographic(640, 480, R, 150.0, {320.0, 240.0});
  camera.cam_from_world.translation() = Eigen::Vector3d(0.0, 0.0, 5.0);
  return camera;
}

TEST_P(LaplaceSolvers, PerspectiveRaysRecoverATranslation) {
  // Rays through one centre fix all three components of the translation. They leave a
  // scaling about the centre free but for the Laplacian term: a tiny anchor, so that its
  // pull towards v0 does not show at 1e-6 m.
  expectTranslationRecovered(perspectiveCamera(), Eigen::Vector3d(0.05, -0.08, 0.3),
                             /*anchor_weight=*/1e-10, withSolver());
}

TEST_P(LaplaceSolvers, OrthographicRaysRecoverATranslationAcrossTheRays) {
  // Parallel rays say nothing about depth: a translation across them is recovered (the
  // anchor keeps the depth, so it must not be tiny).
  const ImageCamera camera = orthographicCamera();
  const Eigen::Vector3d axis = camera.viewDirection(Eigen::Vector3d::Zero());
  Eigen::Vector3d t(0.1, -0.05, 0.2);
  t -= axis.dot(t) * axis;
  expectTranslationRecovered(camera, t, LaplaceDeformationOptions().anchor_weight, withSolver());
}

TEST_P(LaplaceSolvers, PulledVertexLandsOnItsRayAndNeighboursFollowSmoothly) {
  const Mesh m = icosphere(6, 1.0);
  const int V = static_cast<int>(m.vertices.rows());
  const int pulled = 0;
  const Eigen::Vector3d v0 = m.vertices.row(pulled).transpose();
  // A ray across the radial direction through 1.15 v0: the vertex must move out.
  const Eigen::Vector3d across = v0.unitOrthogonal();
  LaplaceDeformationOptions options = withSolver();
  // No other constraint holds the sphere in place: the anchor keeps it from translating.
  options.anchor_weight = 1e-2;
  LaplaceDeformation deform(V, m.triangles, {}, options);
  LaplaceConstraints c;
  c.addRay(pulled, ViewRay{1.15 * v0 - 0.3 * across, across}, 1e6);
  Vertices out;
  ASSERT_TRUE(deform.solve(m.vertices, c, out));
  const Eigen::Vector3d p = out.row(pulled).transpose();
  EXPECT_LT((p - 1.15 * v0).cross(across).norm(), 1e-4);
  EXPECT_NEAR(deform.rayResiduals()[0], (p - 1.15 * v0).cross(across).norm(), 1e-12);

  // Mean displacement per ring: decreasing away from the pulled vertex.
  const std::vector<int> ring = ringDistance(m, {pulled});
  const int max_ring = *std::max_element(ring.begin(), ring.end());
  std::vector<double> sum(max_ring + 1, 0.0), count(max_ring + 1, 0.0);
  for (int i = 0; i < V; ++i) {
    sum[ring[i]] += (out.row(i) - m.vertices.row(i)).norm();
    count[ring[i]] += 1;
  }
  const double d0 = sum[0];
  EXPECT_GT(d0, 0.1);
  for (int k = 1; k <= 8; ++k) {
    EXPECT_LT(sum[k] / count[k], sum[k - 1] / count[k - 1]) << "ring " << k;
  }
  EXPECT_GT(sum[1] / count[1], 0.2 * d0);  // the 1-ring follows
  // The far side barely moves (the bi-Laplacian's small overshoot, about 6% here).
  for (int i = 0; i < V; ++i) {
    if (ring[i] >= max_ring - 2) {
      EXPECT_LT((out.row(i) - m.vertices.row(i)).norm(), 0.1 * d0) << i;
    }
  }
}

TEST_P(LaplaceSolvers, PlaneConstraintsFlattenACapAndKeepDetailElsewhere) {
  const Mesh m = noisySphere(5);
  const int V = static_cast<int>(m.vertices.rows());
  const double cut = 0.1 + 0.85;  // the plane x = centre.x + 0.85
  std::vector<int> capped;
  LaplaceConstraints c;
  for (int i = 0; i < V; ++i) {
    if (m.vertices(i, 0) > cut) {
      capped.push_back(i);
      c.addPlane(i, Eigen::Vector3d(cut, 5.0, -3.0), Eigen::Vector3d(-2.0, 0.0, 0.0), 1e6);
    }
  }
  ASSERT_GE(capped.size(), 5u);
  LaplaceDeformation deform(V, m.triangles, {}, withSolver());
  Vertices out;
  ASSERT_TRUE(deform.solve(m.vertices, c, out));
  for (size_t k = 0; k < capped.size(); ++k) {
    EXPECT_NEAR(out(capped[k], 0), cut, 1e-4) << capped[k];
    // Signed along the given normal (-x): -(x - cut).
    EXPECT_NEAR(deform.planeResiduals()[k], -(out(capped[k], 0) - cut), 1e-12);
  }
  // Laplacian coordinates: changed at the cap, kept away from it.
  const Eigen::MatrixXd L = denseCotanLaplacian(m.vertices, m.triangles);
  const Eigen::MatrixXd change = L * (out - m.vertices);
  const std::vector<int> ring = ringDistance(m, capped);
  double at_cap = 0, far = 0;
  for (int i = 0; i < V; ++i) {
    if (ring[i] == 0) at_cap = std::max(at_cap, change.row(i).norm());
    if (ring[i] >= 4) far = std::max(far, change.row(i).norm());
  }
  EXPECT_GT(at_cap, 1e-3);
  EXPECT_LT(far, 0.05 * at_cap);
}

// Random rays (perspective and parallel), planes and one multi-vertex point on a small
// mesh: the solve is the minimiser of E (zero gradient by central differences of the
// test's own E) and equals a dense solve of the normal equations built here.
TEST_P(LaplaceSolvers, SolveIsTheMinimiserOfTheEnergy) {
  const Mesh m = noisySphere(2, 7);
  const int V = static_cast<int>(m.vertices.rows());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> vertex(0, V - 1);
  auto randomUnit = [&] { return Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized(); };
  std::vector<TestConstraint> cs;
  const Eigen::Vector3d centre(0.2, 0.1, -4.0);
  for (int r = 0; r < 6; ++r) {  // perspective rays through `centre`
    const int i = vertex(rng);
    const Eigen::Vector3d target = m.vertices.row(i).transpose() + 0.1 * randomUnit();
    cs.push_back({{i}, {1.0}, centre, (target - centre).normalized(), 2.0 + u(rng), true});
  }
  for (int r = 0; r < 3; ++r) {  // parallel rays
    const int i = vertex(rng);
    cs.push_back({{i},
                  {1.0},
                  m.vertices.row(i).transpose() + 0.1 * randomUnit(),
                  Eigen::Vector3d::UnitZ(),
                  1.5,
                  true});
  }
  for (int r = 0; r < 8; ++r) {
    const int i = vertex(rng);
    cs.push_back({{i},
                  {1.0},
                  m.vertices.row(i).transpose() + 0.05 * randomUnit(),
                  randomUnit(),
                  3.0 + u(rng),
                  false});
  }
  const std::vector<int> joint = {1, 17, 30, 41};  // not neighbours of one another
  cs.push_back(
      {joint, {0.1, 0.2, 0.3, 0.4}, Eigen::Vector3d(0.3, 0.2, 0.1), randomUnit(), 4.0, true});
  cs.push_back({{5, 5}, {0.5, 0.5}, Eigen::Vector3d(0.0, 1.0, 0.0), randomUnit(), 1.0, false});

  LaplaceDeformationOptions o = withSolver();
  o.laplacian_weight = 2.0;
  o.anchor_weight = 0.01;
  o.ray_weight = 3.0;
  o.plane_weight = 0.5;
  LaplaceDeformation deform(V, m.triangles, {joint}, o);
  LaplaceConstraints c;
  addAll(cs, c);
  Vertices out;
  ASSERT_TRUE(deform.solve(m.vertices, c, out));

  const Eigen::MatrixXd L = denseCotanLaplacian(m.vertices, m.triangles);
  const double h = 1e-5;
  double max_gradient = 0;
  for (int i = 0; i < V; ++i) {
    for (int a = 0; a < 3; ++a) {
      Vertices plus = out, minus = out;
      plus(i, a) += h;
      minus(i, a) -= h;
      const double g =
          (energy(plus, m.vertices, L, cs, o) - energy(minus, m.vertices, L, cs, o)) / (2 * h);
      max_gradient = std::max(max_gradient, std::abs(g));
    }
  }
  EXPECT_LT(max_gradient, 1e-7);
  // The solution moved: the gradient at v0 is not zero.
  Vertices plus = m.vertices;
  plus(cs[0].vertices[0], 0) += h;
  EXPECT_GT(std::abs(energy(plus, m.vertices, L, cs, o) - energy(m.vertices, m.vertices, L, cs, o)),
            1e-9);

  // Dense normal equations H x = b, unknowns vertex-major (x0, y0, z0, x1, ...).
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(3 * V, 3 * V);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(3 * V);
  const Eigen::MatrixXd LtL = L.transpose() * L;
  const Eigen::MatrixXd ltl_v0 = LtL * m.vertices;
  for (int i = 0; i < V; ++i) {
    for (int j = 0; j < V; ++j) {
      H.block<3, 3>(3 * i, 3 * j) += o.laplacian_weight * LtL(i, j) * Eigen::Matrix3d::Identity();
    }
    H.block<3, 3>(3 * i, 3 * i) += o.anchor_weight * Eigen::Matrix3d::Identity();
    b.segment<3>(3 * i) += o.laplacian_weight * ltl_v0.row(i).transpose() +
                           o.anchor_weight * m.vertices.row(i).transpose();
  }
  for (const auto& con : cs) {
    const Eigen::Vector3d d = con.direction;
    const Eigen::Matrix3d M = con.ray
                                  ? Eigen::Matrix3d(Eigen::Matrix3d::Identity() - d * d.transpose())
                                  : Eigen::Matrix3d(d * d.transpose());
    const double w = (con.ray ? o.ray_weight : o.plane_weight) * con.weight;
    for (size_t x = 0; x < con.vertices.size(); ++x) {
      b.segment<3>(3 * con.vertices[x]) += w * con.u[x] * M * con.origin;
      for (size_t y = 0; y < con.vertices.size(); ++y) {
        H.block<3, 3>(3 * con.vertices[x], 3 * con.vertices[y]) += w * con.u[x] * con.u[y] * M;
      }
    }
  }
  const Eigen::VectorXd dense = H.ldlt().solve(b);
  double max_difference = 0;
  for (int i = 0; i < V; ++i) {
    max_difference =
        std::max(max_difference, (dense.segment<3>(3 * i) - out.row(i).transpose()).norm());
  }
  EXPECT_LT(max_difference, 1e-9);
  // The residuals are the distances of the solution's points.
  int r = 0, p = 0;
  for (const auto& con : cs) {
    const Eigen::Vector3d x = pointOf(con, out) - con.origin;
    if (con.ray) {
      EXPECT_NEAR(deform.rayResiduals()[r++], x.cross(con.direction).norm(), 1e-12);
    } else {
      EXPECT_NEAR(deform.planeResiduals()[p++], con.direction.dot(x), 1e-12);
    }
  }
}

TEST_P(LaplaceSolvers, MultiVertexPointLandsOnItsRay) {
  const Mesh m = noisySphere(4);
  const int V = static_cast<int>(m.vertices.rows());
  const std::vector<int> joint = {3, 40, 77, 100, 121};
  const std::vector<double> u = {0.1, 0.3, 0.2, 0.25, 0.15};
  Eigen::Vector3d p0 = Eigen::Vector3d::Zero();
  for (size_t a = 0; a < joint.size(); ++a) p0 += u[a] * m.vertices.row(joint[a]).transpose();
  const Eigen::Vector3d target = p0 + Eigen::Vector3d(0.05, 0.1, -0.03);
  const ImageCamera camera = perspectiveCamera();
  const ViewRay ray = camera.ray(camera.project(target));
  LaplaceConstraints c;
  c.addRay(joint, u, ray, 1e6);
  LaplaceDeformation deform(V, m.triangles, {joint}, withSolver());
  Vertices out;
  ASSERT_TRUE(deform.solve(m.vertices, c, out));
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (size_t a = 0; a < joint.size(); ++a) p += u[a] * out.row(joint[a]).transpose();
  EXPECT_GT((p0 - ray.origin).cross(ray.direction).norm(), 0.05);
  EXPECT_LT((p - ray.origin).cross(ray.direction).norm(), 1e-5);
  // Undeclared, the point's vertices are not coupled in the pattern: a clear error.
  LaplaceDeformation undeclared(V, m.triangles, {}, withSolver());
  undeclared.setReference(m.vertices);
  EXPECT_ERROR_HAS(undeclared.solve(c, out), "ray 0: vertices 3 and 40 are not coupled");
}

TEST_P(LaplaceSolvers, ReferenceReusedForSeveralSolves) {
  const Mesh m = noisySphere(3);
  const int V = static_cast<int>(m.vertices.rows());
  LaplaceDeformation reused(V, m.triangles, {}, withSolver());
  reused.setReference(m.vertices);
  Vertices a, b;
  for (int round = 0; round < 3; ++round) {
    LaplaceConstraints c;
    c.addPlane(round, m.vertices.row(round).transpose() * 1.1, m.vertices.row(round).transpose(),
               100.0);
    c.addRay(10 + round, ViewRay{Eigen::Vector3d(0, 0, -5), Eigen::Vector3d(0.01, 0.02, 1.0)},
             50.0);
    ASSERT_TRUE(reused.solve(c, a));
    LaplaceDeformation fresh(V, m.triangles, {}, withSolver());
    ASSERT_TRUE(fresh.solve(m.vertices, c, b));
    // kFast: both runs iterate to the same tolerance from the same start.
    EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-12) << round;
    EXPECT_GT((a - m.vertices).cwiseAbs().maxCoeff(), 1e-3) << round;
  }
}

TEST_P(LaplaceSolvers, ReweightedPlanesMakeAOneSidedConstraint) {
  // Planes through points 5 cm inside the sphere: weight 1 everywhere pulls all in; the
  // caller zeroes the weight of the planes whose point is already inside and re-solves.
  const Mesh m = noisySphere(3);
  const int V = static_cast<int>(m.vertices.rows());
  LaplaceDeformation deform(V, m.triangles, {}, withSolver());
  deform.setReference(m.vertices);
  LaplaceConstraints c;
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d n =
        (m.vertices.row(i).transpose() - Eigen::Vector3d(0.1, -0.2, 0.3)).normalized();
    c.addPlane(i, m.vertices.row(i).transpose() + (i % 2 ? 0.05 : -0.05) * n, n, 1e4);
  }
  Vertices out;
  ASSERT_TRUE(deform.solve(c, out));
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(deform.planeResiduals()[k], 0.0, 1e-3);
  // Zero the planes the body is inside of (residual < 0 at the reference: i odd).
  for (int k = 0; k < 4; ++k) {
    if (k % 2) c.setPlaneWeight(k, 0.0);
  }
  EXPECT_EQ(c.planeWeight(1), 0.0);
  ASSERT_TRUE(deform.solve(c, out));
  EXPECT_NEAR(deform.planeResiduals()[0], 0.0, 1e-3);
  EXPECT_LT(deform.planeResiduals()[1], -0.03);  // left where it was, inside
}

// A rim like the bench's on a sphere of radius 0.3 m: planes 1 cm inside at the vertices
// nearest z = 0 (normals across the z view), rays pulling vertices near the poles 2 cm
// along x; weights 100.
LaplaceConstraints rimConstraints(const Mesh& m, int planes, double shift_x = 0.02) {
  const int V = static_cast<int>(m.vertices.rows());
  std::vector<int> order(V);
  for (int i = 0; i < V; ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return std::abs(m.vertices(a, 2)) < std::abs(m.vertices(b, 2)); });
  LaplaceConstraints c;
  for (int k = 0; k < planes; ++k) {
    const int i = order[k];
    Eigen::Vector3d n = m.vertices.row(i).transpose();
    n.z() = 0;
    n.normalize();
    c.addPlane(i, m.vertices.row(i).transpose() - 0.01 * n, n, 100.0);
  }
  for (int k = 0; k < 6; ++k) {
    const int i = order[V - 1 - 5 * k];
    const Eigen::Vector3d origin = m.vertices.row(i).transpose() + Eigen::Vector3d(shift_x, 0, -5);
    c.addRay(i, ViewRay{origin, Eigen::Vector3d::UnitZ()}, 100.0);
  }
  return c;
}

// The default tolerance (2e-4) against kExact: a few tenths of a millimetre is what the
// fitter needs (it projects the result onto the statistical model afterwards); the
// deformation itself is about 1-2 cm here, so the bound is not met by doing nothing.
TEST(LaplaceDeformation, FastSolverMatchesExactAtDefaultTolerance) {
  const Mesh m = icosphere(8, 0.3);
  const int V = static_cast<int>(m.vertices.rows());
  const LaplaceConstraints c = rimConstraints(m, 120);
  LaplaceDeformationOptions exact_options;
  exact_options.solver = LaplaceSolver::kExact;
  LaplaceDeformation exact(V, m.triangles, {}, exact_options);
  LaplaceDeformation fast(V, m.triangles);
  EXPECT_EQ(fast.options().solver, LaplaceSolver::kFast);  // the default
  Vertices a, b;
  ASSERT_TRUE(exact.solve(m.vertices, c, a));
  ASSERT_TRUE(fast.solve(m.vertices, c, b));
  EXPECT_GT((a - m.vertices).rowwise().norm().maxCoeff(), 0.01);
  EXPECT_LT((a - b).rowwise().norm().maxCoeff(), 3e-4);
  const LaplaceSolveStats& s = fast.lastSolveStats();
  EXPECT_TRUE(s.converged);
  EXPECT_TRUE(s.refactored);
  EXPECT_GT(s.iterations, 1);
  EXPECT_LE(s.relative_residual, 2e-4);
  EXPECT_GT(fast.factorNonZeros(), V);
  EXPECT_LT(fast.factorNonZeros(), exact.factorNonZeros());

  // Without the coarse space (plain S^-1 (x) I3): the same minimiser, more iterations.
  LaplaceDeformationOptions one_level;
  one_level.fast_coarse_size = 0;
  LaplaceDeformation plain(V, m.triangles, {}, one_level);
  Vertices p;
  ASSERT_TRUE(plain.solve(m.vertices, c, p));
  EXPECT_TRUE(plain.lastSolveStats().converged);
  EXPECT_GT(plain.lastSolveStats().iterations, s.iterations);
  EXPECT_LT((a - p).rowwise().norm().maxCoeff(), 3e-4);

  // Same reference again: S is not refactored.
  ASSERT_TRUE(fast.solve(c, b));
  EXPECT_FALSE(fast.lastSolveStats().refactored);
  // The iteration cap: stops there, says so, still returns its iterate.
  LaplaceDeformationOptions capped;
  capped.fast_max_iterations = 2;
  fast.setOptions(capped);
  ASSERT_TRUE(fast.solve(c, b));
  EXPECT_EQ(fast.lastSolveStats().iterations, 2);
  EXPECT_FALSE(fast.lastSolveStats().converged);
  EXPECT_GT(fast.lastSolveStats().relative_residual, 2e-4);
}

TEST(LaplaceDeformation, WarmStartNeedsFewerIterations) {
  const Mesh m = icosphere(6, 0.3);
  const int V = static_cast<int>(m.vertices.rows());
  LaplaceDeformationOptions warm_options;
  warm_options.warm_start = true;
  LaplaceDeformation warm(V, m.triangles, {}, warm_options), cold(V, m.triangles);
  warm.setReference(m.vertices);
  cold.setReference(m.vertices);
  Vertices a, b;
  ASSERT_TRUE(warm.solve(rimConstraints(m, 80, 0.02), a));
  // The next "frame": the rays moved 1 mm.
  const LaplaceConstraints next = rimConstraints(m, 80, 0.021);
  ASSERT_TRUE(warm.solve(next, a));
  ASSERT_TRUE(cold.solve(next, b));
  EXPECT_TRUE(warm.lastSolveStats().converged);
  EXPECT_LT(warm.lastSolveStats().iterations, cold.lastSolveStats().iterations);
  EXPECT_LT((a - b).rowwise().norm().maxCoeff(), 3e-4);
  // The same constraints again: the start already meets the tolerance.
  ASSERT_TRUE(warm.solve(next, a));
  EXPECT_EQ(warm.lastSolveStats().iterations, 0);
}

TEST(LaplaceDeformation, BadInputThrowsNamingTheConstraintAndField) {
  const Mesh m = icosphere(2, 1.0);
  const int V = static_cast<int>(m.vertices.rows());
  LaplaceDeformation deform(V, m.triangles);
  Vertices out;
  const ViewRay ray{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()};
  const Eigen::Vector3d o = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::UnitX();
  const double nan = std::nan("");

  EXPECT_ERROR_HAS(deform.solve(LaplaceConstraints(), out), "setReference first");
  EXPECT_ERROR_HAS(deform.setReference(m.vertices.topRows(V - 1)), "41 vertices, the topology 42");
  Vertices bad = m.vertices;
  bad(7, 1) = nan;
  EXPECT_ERROR_HAS(deform.setReference(bad), "reference vertex 7 is not finite");
  deform.setReference(m.vertices);

  auto expectError = [&](const std::function<void(LaplaceConstraints&)>& fill, const char* text) {
    LaplaceConstraints c;
    c.addRay(0, ray);
    c.addPlane(1, o, n);
    fill(c);
    EXPECT_ERROR_HAS(deform.solve(c, out), text);
  };
  expectError([&](auto& c) { c.addRay(V, ray); }, "ray 1: vertices[0] = 42 out of range");
  expectError([&](auto& c) { c.addPlane(-1, o, n); }, "plane 1: vertices[0] = -1 out of range");
  expectError([&](auto& c) { c.addRay(2, ray, -1.0); }, "ray 1: weight");
  expectError([&](auto& c) { c.addPlane(2, o, n, nan); }, "plane 1: weight");
  expectError(
      [&](auto& c) {
        c.addRay(2, ViewRay{o, Eigen::Vector3d::Zero()});
      },
      "ray 1: direction has zero length");
  expectError([&](auto& c) { c.addPlane(2, o, Eigen::Vector3d::Zero()); },
              "plane 1: normal has zero length");
  expectError(
      [&](auto& c) {
        c.addRay(2, ViewRay{Eigen::Vector3d(nan, 0, 0), n});
      },
      "ray 1: origin is not finite");
  expectError([&](auto& c) { c.addPlane(2, o, Eigen::Vector3d(0, nan, 1)); },
              "plane 1: normal is not finite");
  const std::vector<int> two = {2, 3};
  const std::vector<double> negative = {1.5, -0.5}, half = {0.5, 0.2}, one = {1.0};
  expectError([&](auto& c) { c.addRay(two, negative, ray); }, "ray 1: point_weights[1] = -0.5");
  expectError([&](auto& c) { c.addPlane(two, half, o, n); }, "plane 1: point_weights sum to 0.7");
  expectError([&](auto& c) { c.addPlane(two, one, o, n); }, "plane 1: vertices and point_weights");

  EXPECT_ERROR_HAS(LaplaceConstraints().setPlaneWeight(0, 1.0), "plane 0 out of range");
  LaplaceDeformationOptions opt;
  opt.anchor_weight = 0.0;
  EXPECT_ERROR_HAS(opt.Check(), "anchor_weight");
  opt = {};
  opt.fast_tolerance = 1.0;
  EXPECT_ERROR_HAS(opt.Check(), "fast_tolerance");
  opt = {};
  opt.fast_max_iterations = 0;
  EXPECT_ERROR_HAS(opt.Check(), "fast_max_iterations");
  opt = {};
  opt.fast_coarse_size = -1;
  EXPECT_ERROR_HAS(opt.Check(), "fast_coarse_size");
  opt = {};
  opt.ray_weight = -1;
  EXPECT_ERROR_HAS(LaplaceDeformation(V, m.triangles, {}, opt), "ray_weight");
  opt = {};
  opt.laplacian_weight = nan;
  EXPECT_ERROR_HAS(deform.setOptions(opt), "laplacian_weight");
  Triangles t = m.triangles;
  t(3, 2) = V;
  EXPECT_ERROR_HAS(LaplaceDeformation(V, t), "triangle 3 corner 2 = 42 out of range");
  EXPECT_ERROR_HAS(LaplaceDeformation(V, m.triangles, {{1, 99}}), "multi_vertex_points[0][1] = 99");
  EXPECT_ERROR_HAS(LaplaceDeformation(0, Triangles(0, 3)), "vertex_count = 0");
}

}  // namespace
}  // namespace embody
