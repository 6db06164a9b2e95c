// The Poisson rebuild (model/poisson.h): exact recovery of meshes from their own maps,
// least squares for inconsistent maps, translation handling, the solver back ends, no
// allocation per call, concurrent solves with their own workspaces, bad input. The
// MakeHuman round trip mesh -> (R, D) -> maps -> mesh is in
// tests/synth/makehuman_tracking_test.cc.
#include "model/poisson.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <random>
#include <string>
#include <thread>

#include "core/error.h"
#include "model/rotation.h"
#include "model/topology.h"
#include "model/triangle_frames.h"
#include "tests/support/primitives.h"

namespace embody {
namespace {

using Maps = std::vector<Eigen::Matrix3d>;

Mesh tetrahedron() {
  Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << 1, 1, 1, 1, -1, -1, -1, 1, -1, -1, -1, 1;
  m.vertices *= 0.1;
  m.triangles.resize(4, 3);
  m.triangles << 0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2;
  return m;
}

Vertices centred(const Vertices& v) { return v.rowwise() - v.colwise().mean(); }

Vertices jiggle(const Vertices& v, double amount, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-amount, amount);
  Vertices out = v;
  for (int i = 0; i < out.size(); ++i) out(i) += u(rng);
  return out;
}

// Largest vertex distance, metres.
double maxDistance(const Vertices& a, const Vertices& b) {
  return (a - b).rowwise().norm().maxCoeff();
}

std::vector<PoissonOptions::Solver> solvers() {
  std::vector<PoissonOptions::Solver> s = {PoissonOptions::Solver::kEigen};
  if (PoissonRebuild::haveCholmod()) {
    s.push_back(PoissonOptions::Solver::kCholmodSimplicial);
    s.push_back(PoissonOptions::Solver::kCholmodSupernodal);
  }
  return s;
}

PoissonOptions with(PoissonOptions::Solver s) {
  PoissonOptions o;
  o.solver = s;
  return o;
}

// --- Exact recovery.

TEST(Poisson, TemplateMapsRebuildTheTemplate) {
  for (const Mesh& mesh : {tetrahedron(), subdividedCube(4, 1), bumpedGrid(7, 5, 0.2)}) {
    const TriangleTemplate t(mesh.vertices, mesh.triangles);
    Maps A;
    triangleMaps(t, mesh.vertices, A);
    for (auto s : solvers()) {
      const PoissonRebuild poisson(t, with(s));
      EXPECT_EQ(poisson.componentCount(), 1);
      Vertices out;
      poisson.solve(A, out);
      EXPECT_LT(maxDistance(out, centred(mesh.vertices)), 1e-13) << poisson.solverName();
      EXPECT_LT(out.colwise().mean().norm(), 1e-14);
    }
  }
}

TEST(Poisson, IdentityDeformationsWithTemplateRotationsRebuildTheTemplate) {
  // The "identity" of the parametrisation: deformation (1, 0, 1), rotation Q_k.
  const Mesh cube = subdividedCube(3, 0.5);
  const TriangleTemplate t(cube.vertices, cube.triangles);
  TriangleParameters rot(t.triangleCount(), 3), def(t.triangleCount(), 3);
  for (int k = 0; k < t.triangleCount(); ++k) {
    rot.row(k) = rotationLog(t.template_rotation[k]).transpose();
    def.row(k) << 1, 0, 1;
  }
  Maps A;
  composeMaps(rot, def, A);
  Vertices out;
  PoissonRebuild(cube.vertices, cube.triangles).solve(A, out);
  EXPECT_LT(maxDistance(out, centred(cube.vertices)), 1e-13);
}

TEST(Poisson, RotationAndScaleOfTheWholeMesh) {
  std::mt19937 rng(1);
  const Mesh cube = subdividedCube(4, 1);
  const TriangleTemplate t(cube.vertices, cube.triangles);
  const PoissonRebuild poisson(t);
  const double s = 0.7;
  const Eigen::Matrix3d R0 =
      Eigen::AngleAxisd(2.9, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  const Vertices expected = centred(s * cube.vertices * R0.transpose());
  // From the moved mesh's own maps ...
  const Vertices moved =
      (s * cube.vertices * R0.transpose()).rowwise() + Eigen::RowVector3d(4, 5, 6);
  Maps A;
  triangleMaps(t, moved, A);
  Vertices out;
  poisson.solve(A, out);
  EXPECT_LT(maxDistance(out, expected), 1e-13);
  // ... and from parameters: rotation R0 Q_k, deformation (s, 0, s).
  TriangleParameters rot(t.triangleCount(), 3), def(t.triangleCount(), 3);
  for (int k = 0; k < t.triangleCount(); ++k) {
    rot.row(k) = rotationLog(R0 * t.template_rotation[k]).transpose();
    def.row(k) << s, 0, s;
  }
  composeMaps(rot, def, A);
  poisson.solve(A, out);
  EXPECT_LT(maxDistance(out, expected), 1e-13);
}

TEST(Poisson, NonRigidDeformationIsRecoveredExactly) {
  std::mt19937 rng(2);
  const Mesh cube = subdividedCube(6, 1);
  const TriangleTemplate t(cube.vertices, cube.triangles);
  Vertices target = jiggle(cube.vertices, 0.03, rng);
  for (int v = 0; v < target.rows(); ++v) target(v, 0) *= 1 + 0.5 * target(v, 1);  // taper
  Maps A;
  triangleMaps(t, target, A);
  TriangleParameters rot, def;
  decompose(A, rot, def);
  composeMaps(rot, def, A);
  for (auto s : solvers()) {
    Vertices out;
    PoissonRebuild(t, with(s)).solve(A, out);
    EXPECT_LT(maxDistance(out, centred(target)), 1e-12) << static_cast<int>(s);
  }
}

// --- Least squares.

TEST(Poisson, InconsistentMapsGiveTheLeastSquaresMinimiser) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 0.2);
  const Mesh g = bumpedGrid(6, 6, 0.2);
  const TriangleTemplate t(g.vertices, g.triangles);
  Maps A;
  triangleMaps(t, g.vertices, A);
  for (auto& a : A) {
    for (int i = 0; i < 9; ++i) a(i) += n(rng);  // no mesh has these maps
  }
  const PoissonRebuild poisson(t);
  Vertices x;
  poisson.solve(A, x);
  const double e0 = poisson.energy(A, x);
  EXPECT_GT(e0, 1e-4);
  // Stationary and minimal: E(x + h d) - E(x) = h^2 d^T L d >= 0, with no linear term.
  for (int trial = 0; trial < 20; ++trial) {
    const Vertices d = jiggle(Vertices::Zero(x.rows(), 3), 1.0, rng);
    const double h = 1e-3;
    const double plus = poisson.energy(A, x + h * d), minus = poisson.energy(A, x - h * d);
    EXPECT_GT(plus, e0);
    EXPECT_GT(minus, e0);
    EXPECT_LT(std::abs(plus - minus), 1e-9 * (plus - e0 + minus - e0) + 1e-15);
  }
  // Translations do not change the energy (they are the null space).
  EXPECT_NEAR(poisson.energy(A, x.rowwise() + Eigen::RowVector3d(1, 2, 3)), e0, 1e-12);
  // The normal column of the maps does not enter.
  Maps A2 = A;
  for (auto& a : A2) a.col(2) *= -3;
  Vertices x2;
  poisson.solve(A2, x2);
  EXPECT_LT(maxDistance(x, x2), 1e-15);
}

// Triangle weights: a mesh's own maps are still rebuilt exactly; for inconsistent maps
// the minimiser is that of the weighted energy, and the heavily weighted triangles keep
// their gradients closer than with area weights alone.
TEST(Poisson, TriangleWeightsWeighTheLeastSquares) {
  std::mt19937 rng(4);
  std::normal_distribution<double> n(0, 0.2);
  const Mesh g = bumpedGrid(6, 6, 0.2);
  const TriangleTemplate t(g.vertices, g.triangles);
  const int F = t.triangleCount();
  PoissonOptions weighted;
  for (int k = 0; k < F; ++k) weighted.triangle_weights.push_back(k < F / 2 ? 100.0 : 1.0);
  const PoissonRebuild plain(t), heavy(t, weighted);
  Maps A;
  const Vertices target = jiggle(g.vertices, 0.02, rng);
  triangleMaps(t, target, A);
  Vertices x;
  heavy.solve(A, x);
  EXPECT_LT(maxDistance(x, centred(target)), 1e-12);
  for (int k = F / 2; k < F; ++k) {
    for (int i = 0; i < 9; ++i) A[k](i) += n(rng);  // only the light half disagrees
  }
  Vertices xp, xw;
  plain.solve(A, xp);
  heavy.solve(A, xw);
  // The weighted minimiser: stationary for the weighted energy.
  const double e0 = heavy.energy(A, xw);
  for (int trial = 0; trial < 10; ++trial) {
    const Vertices d = jiggle(Vertices::Zero(xw.rows(), 3), 1.0, rng);
    const double h = 1e-3;
    EXPECT_GT(heavy.energy(A, xw + h * d), e0);
    EXPECT_GT(heavy.energy(A, xw - h * d), e0);
  }
  // The heavy half's gradients (its maps are exact) are kept better.
  const auto heavyHalfError = [&](const Vertices& x) {
    Maps got;
    triangleMaps(t, x, got);
    Maps truth;
    triangleMaps(t, target, truth);
    double e = 0;
    for (int k = 0; k < F / 2; ++k) e += (got[k].leftCols<2>() - truth[k].leftCols<2>()).norm();
    return e;
  };
  EXPECT_LT(heavyHalfError(xw), 0.2 * heavyHalfError(xp));
  // Bad weights.
  PoissonOptions short_weights;
  short_weights.triangle_weights.assign(F - 1, 1.0);
  try {
    PoissonRebuild p(t, short_weights);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(std::to_string(F - 1) + " triangle weights"),
              std::string::npos)
        << e.what();
  }
  PoissonOptions zero = weighted;
  zero.triangle_weights[7] = 0;
  try {
    PoissonRebuild p(t, zero);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("triangle 7"), std::string::npos) << e.what();
  }
}

TEST(Poisson, SolversAgree) {
  std::mt19937 rng(4);
  std::normal_distribution<double> n(0, 0.1);
  const Mesh cube = subdividedCube(5, 1);
  const TriangleTemplate t(cube.vertices, cube.triangles);
  Maps A;
  triangleMaps(t, jiggle(cube.vertices, 0.05, rng), A);
  for (auto& a : A) {
    for (int i = 0; i < 9; ++i) a(i) += n(rng);
  }
  Vertices reference;
  PoissonRebuild(t, with(PoissonOptions::Solver::kEigen)).solve(A, reference);
  for (auto s : solvers()) {
    const PoissonRebuild poisson(t, with(s));
    Vertices out;
    poisson.solve(A, out);
    EXPECT_LT(maxDistance(out, reference), 1e-12) << poisson.solverName();
  }
  const PoissonRebuild automatic(t);
  EXPECT_STREQ(automatic.solverName(),
               PoissonRebuild::haveCholmod() ? "cholmod-simplicial" : "eigen");
}

// --- Translation and components.

TEST(Poisson, ComponentsKeepTheirTemplateOffsets) {
  // Two tetrahedra apart, and a vertex of no triangle: three components.
  const Mesh tet = tetrahedron();
  Mesh two;
  two.vertices.resize(9, 3);
  two.vertices << tet.vertices, tet.vertices.rowwise() + Eigen::RowVector3d(1, 0, 0),
      Eigen::RowVector3d(0, 2, 0);
  two.triangles.resize(8, 3);
  two.triangles << tet.triangles, tet.triangles.array() + 4;
  const TriangleTemplate t(two.vertices, two.triangles);
  Maps A;
  triangleMaps(t, two.vertices, A);
  for (auto s : solvers()) {
    const PoissonRebuild poisson(t, with(s));
    EXPECT_EQ(poisson.componentCount(), 3);
    Vertices out;
    poisson.solve(A, out);
    EXPECT_LT(maxDistance(out, centred(two.vertices)), 1e-13) << poisson.solverName();
  }
  // Scaling every triangle scales each tetrahedron about its own centroid.
  for (auto& a : A) a *= 2;
  Vertices out;
  PoissonRebuild(t).solve(A, out);
  const Vertices c = centred(two.vertices);
  const Eigen::RowVector3d c0 = c.topRows(4).colwise().mean();
  EXPECT_LT(maxDistance(out.topRows(4), (2 * (c.topRows(4).rowwise() - c0)).rowwise() + c0), 1e-13);
}

// --- Allocation and bad input.

TEST(Poisson, SolveKeepsTheOutputStorage) {
  std::mt19937 rng(5);
  const Mesh cube = subdividedCube(4, 1);
  const TriangleTemplate t(cube.vertices, cube.triangles);
  for (auto s : solvers()) {
    const PoissonRebuild poisson(t, with(s));
    Maps A;
    Vertices out(1, 3);  // wrong size: resized once
    triangleMaps(t, cube.vertices, A);
    poisson.solve(A, out);
    ASSERT_EQ(out.rows(), cube.vertices.rows());
    const double* data = out.data();
    for (int i = 0; i < 5; ++i) {
      const Vertices target = jiggle(cube.vertices, 0.05, rng);
      triangleMaps(t, target, A);
      poisson.solve(A, out);
      EXPECT_EQ(out.data(), data);
      EXPECT_LT(maxDistance(out, centred(target)), 1e-12);
    }
  }
}

TEST(Poisson, WorkspaceKeepsItsStorageAndFollowsTheRebuild) {
  std::mt19937 rng(6);
  const Mesh cube = subdividedCube(4, 1), tet = tetrahedron();
  const TriangleTemplate t_cube(cube.vertices, cube.triangles), t_tet(tet.vertices, tet.triangles);
  for (auto s : solvers()) {
    const PoissonRebuild p_cube(t_cube, with(s)), p_tet(t_tet, with(s));
    Maps A_cube, A_tet;
    triangleMaps(t_cube, jiggle(cube.vertices, 0.05, rng), A_cube);
    triangleMaps(t_tet, jiggle(tet.vertices, 0.02, rng), A_tet);
    Vertices ref_cube, ref_tet;
    p_cube.solve(A_cube, ref_cube);
    p_tet.solve(A_tet, ref_tet);
    // One workspace used in turn with two rebuilds of different sizes: re-sized each time.
    PoissonRebuild::Workspace ws;
    Vertices out_cube, out_tet;
    for (int i = 0; i < 3; ++i) {
      p_cube.solve(A_cube, ws, out_cube);
      EXPECT_TRUE((out_cube.array() == ref_cube.array()).all()) << static_cast<int>(s);
      p_tet.solve(A_tet, ws, out_tet);
      EXPECT_TRUE((out_tet.array() == ref_tet.array()).all()) << static_cast<int>(s);
    }
    const double* data = out_cube.data();
    p_cube.solve(A_cube, ws, out_cube);
    EXPECT_EQ(out_cube.data(), data);
    // A moved-from workspace still works; the moved-to one keeps its sizes.
    PoissonRebuild::Workspace moved = std::move(ws);
    p_cube.solve(A_cube, moved, out_cube);
    p_tet.solve(A_tet, ws, out_tet);
    EXPECT_TRUE((out_cube.array() == ref_cube.array()).all()) << static_cast<int>(s);
    EXPECT_TRUE((out_tet.array() == ref_tet.array()).all()) << static_cast<int>(s);
  }
}

// Two threads solving at once on one rebuild, each with its own workspace and maps, get
// the single-threaded meshes bit for bit. Two spheres: two components.
TEST(Poisson, ConcurrentSolvesWithTheirOwnWorkspacesMatchSingleThreaded) {
  std::mt19937 rng(7);
  const Mesh a = icosphere(3, 0.1), b = icosphere(2, 0.05, Eigen::Vector3d(0.3, 0, 0));
  Mesh m;
  m.vertices.resize(a.vertices.rows() + b.vertices.rows(), 3);
  m.vertices << a.vertices, b.vertices;
  m.triangles.resize(a.triangles.rows() + b.triangles.rows(), 3);
  m.triangles << a.triangles, (b.triangles.array() + static_cast<int>(a.vertices.rows())).matrix();
  const TriangleTemplate t(m.vertices, m.triangles);
  constexpr int kThreads = 2, kSets = 2, kIterations = 200;
  std::vector<Maps> maps(kThreads * kSets);  // thread i: sets i * kSets + j
  for (Maps& A : maps) triangleMaps(t, jiggle(m.vertices, 0.01, rng), A);
  // Inconsistent maps too (a least-squares solve, not an exact recovery).
  for (Eigen::Matrix3d& M : maps[1]) M = M * rotationExp(Eigen::Vector3d(0.02, 0, 0.01));
  for (auto s : solvers()) {
    const PoissonRebuild poisson(t, with(s));
    ASSERT_EQ(poisson.componentCount(), 2);
    std::vector<Vertices> reference(maps.size());
    for (size_t j = 0; j < maps.size(); ++j) poisson.solve(maps[j], reference[j]);
    int mismatches[kThreads] = {};
    std::vector<std::thread> threads;
    for (int i = 0; i < kThreads; ++i) {
      threads.emplace_back([&, i] {
        PoissonRebuild::Workspace ws;
        Vertices out;
        for (int it = 0; it < kIterations; ++it) {
          const int j = i * kSets + it % kSets;
          poisson.solve(maps[j], ws, out);
          if (!(out.array() == reference[j].array()).all()) ++mismatches[i];
        }
      });
    }
    for (std::thread& th : threads) th.join();
    for (int i = 0; i < kThreads; ++i) {
      EXPECT_EQ(mismatches[i], 0) << poisson.solverName() << ", thread " << i;
    }
  }
}

TEST(Poisson, MovedRebuildStillWorks) {
  const Mesh tet = tetrahedron();
  PoissonRebuild a(tet.vertices, tet.triangles);
  PoissonRebuild b = std::move(a);
  const TriangleTemplate t(tet.vertices, tet.triangles);
  Maps A;
  triangleMaps(t, tet.vertices, A);
  Vertices out;
  b.solve(A, out);
  EXPECT_LT(maxDistance(out, centred(tet.vertices)), 1e-14);
  EXPECT_EQ(b.vertexCount(), 4);
  EXPECT_EQ(b.triangleCount(), 4);
}

TEST(Poisson, BadInput) {
  const Mesh cube = subdividedCube(2, 1);
  const PoissonRebuild poisson(cube.vertices, cube.triangles);
  Vertices out;
  try {
    poisson.solve(Maps(5, Eigen::Matrix3d::Identity()), out);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("5 maps for 48 triangles"), std::string::npos) << e.what();
  }
  EXPECT_THROW(poisson.energy(Maps(48, Eigen::Matrix3d::Identity()), Vertices::Zero(3, 3)), Error);
  // A degenerate template triangle.
  Mesh bad = cube;
  const int a = bad.triangles(3, 0), b = bad.triangles(3, 1), c = bad.triangles(3, 2);
  bad.vertices.row(c) = 0.25 * bad.vertices.row(a) + 0.75 * bad.vertices.row(b);
  try {
    PoissonRebuild p(bad.vertices, bad.triangles);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("degenerate"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("triangle "), std::string::npos) << e.what();
  }
  Mesh out_of_range = cube;
  out_of_range.triangles(0, 0) = -1;
  EXPECT_THROW(PoissonRebuild(out_of_range.vertices, out_of_range.triangles), Error);
}

}  // namespace
}  // namespace embody
