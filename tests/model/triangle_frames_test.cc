// Rotation kernels (model/rotation.h) and per-triangle maps (model/triangle_frames.h):
// polar decomposition, log/exp of log-quaternions, the quaternion mean, the canonical
// frames and the 3-parameter deformation, on random matrices and small synthetic meshes
// (on the MakeHuman tracking mesh: tests/synth/makehuman_tracking_test.cc).
#include "model/triangle_frames.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <random>
#include <string>

#include "core/error.h"
#include "model/rotation.h"
#include "model/topology.h"
#include "tests/support/primitives.h"

namespace embody {
namespace {

Eigen::Matrix3d randomMatrix(std::mt19937& rng, double scale = 1) {
  std::normal_distribution<double> n(0, scale);
  Eigen::Matrix3d m;
  for (int i = 0; i < 9; ++i) m(i) = n(rng);
  return m;
}

Eigen::Vector3d randomAxis(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  return Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
}

Eigen::Matrix3d axisAngle(const Eigen::Vector3d& axis, double angle) {
  return Eigen::AngleAxisd(angle, axis).toRotationMatrix();
}

// Angle between two rotations, radians.
double rotationDistance(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

// A regular tetrahedron, outward counter-clockwise.
Mesh tetrahedron() {
  Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << 1, 1, 1, 1, -1, -1, -1, 1, -1, -1, -1, 1;
  m.vertices *= 0.1;
  m.triangles.resize(4, 3);
  m.triangles << 0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2;
  return m;
}

// Every vertex moved randomly by up to `amount` (a non-rigid, non-affine deformation).
Vertices jiggle(const Vertices& v, double amount, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-amount, amount);
  Vertices out = v;
  for (int i = 0; i < out.size(); ++i) out(i) += u(rng);
  return out;
}

// --- Polar decomposition.

void expectProperPolar(const Eigen::Matrix3d& A, const Eigen::Matrix3d& R,
                       const Eigen::Matrix3d& D) {
  const double scale = A.norm();
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_NEAR(R.determinant(), 1, 1e-12);
  EXPECT_LT((D - D.transpose()).norm(), 1e-14 * scale);
  EXPECT_LT((R * D - A).norm(), 1e-12 * scale);
}

TEST(RotationPolar, RandomMatricesBothSigns) {
  std::mt19937 rng(1);
  int negative = 0, positive = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const Eigen::Matrix3d A = randomMatrix(rng, trial % 2 ? 1.0 : 1e-3);
    Eigen::Matrix3d R, D;
    polarDecomposition(A, R, D);
    expectProperPolar(A, R, D);
    const Eigen::Vector3d s = Eigen::JacobiSVD<Eigen::Matrix3d>(A).singularValues();
    const Eigen::Vector3d eig = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(D).eigenvalues();
    if (A.determinant() > 0) {
      ++positive;
      // The usual polar decomposition: D positive definite, eigenvalues = singular values.
      EXPECT_NEAR(eig(0), s(2), 1e-12 * s(0));
      EXPECT_NEAR(eig(2), s(0), 1e-12 * s(0));
    } else {
      ++negative;
      // The smallest singular direction flipped: D's one negative eigenvalue is -s3.
      EXPECT_NEAR(eig(0), -s(2), 1e-12 * s(0));
      EXPECT_NEAR(eig(1), s(1), 1e-12 * s(0));
      EXPECT_NEAR(eig(2), s(0), 1e-12 * s(0));
    }
  }
  EXPECT_GT(positive, 800);
  EXPECT_GT(negative, 800);
}

TEST(RotationPolar, RotationTimesStretchAndReflection) {
  std::mt19937 rng(2);
  const Eigen::Matrix3d R0 = axisAngle(randomAxis(rng), 2.0);
  const Eigen::Matrix3d S = Eigen::Vector3d(3, 2, 0.5).asDiagonal();
  Eigen::Matrix3d R, D;
  polarDecomposition(R0 * S, R, D);
  EXPECT_LT((R - R0).norm(), 1e-12);
  EXPECT_LT((D - S).norm(), 1e-12);
  // A mirror along the smallest stretch: the rotation is kept, D = diag(3, 2, -0.5).
  const Eigen::Matrix3d M = Eigen::Vector3d(1, 1, -1).asDiagonal();
  polarDecomposition(R0 * S * M, R, D);
  EXPECT_LT((R - R0).norm(), 1e-12);
  EXPECT_LT((D - S * M).norm(), 1e-12);
  // Identity and zero.
  polarDecomposition(Eigen::Matrix3d::Identity(), R, D);
  EXPECT_LT((R - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  polarDecomposition(Eigen::Matrix3d::Zero(), R, D);
  EXPECT_NEAR(R.determinant(), 1, 1e-12);
  EXPECT_LT(D.norm(), 1e-15);
}

// --- Log-quaternions.

TEST(RotationLog, RoundTripAllAnglesIncludingNearZeroAndPi) {
  std::mt19937 rng(3);
  const double angles[] = {0,           1e-300,      1e-15,        1e-12, 1e-9, 1e-7, 1e-5,
                           1e-4,        1e-3,        0.1,          1,     2,    3,    M_PI - 1e-3,
                           M_PI - 1e-6, M_PI - 1e-9, M_PI - 1e-12, M_PI};
  for (double angle : angles) {
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::Vector3d axis = randomAxis(rng);
      const Eigen::Matrix3d R = axisAngle(axis, angle);
      const Eigen::Vector3d l = rotationLog(R);
      // Half the rotation vector: |log q| = angle / 2 along the axis (either sign at pi).
      EXPECT_NEAR(l.norm(), angle / 2, 1e-9) << angle;
      if (angle > 1e-6 && angle < M_PI - 1e-6) {
        EXPECT_LT((l - axis * angle / 2).norm(), 1e-9 * std::max(1.0, angle)) << angle;
      }
      EXPECT_LE(l.norm(), M_PI / 2 + 1e-15);
      EXPECT_LT((rotationExp(l) - R).norm(), 1e-12) << angle;
      // The other way: log(exp(l)) = l for |l| < pi/2, exactly near 0.
      const Eigen::Vector3d l0 = axis * (angle / 2);
      if (angle < M_PI - 1e-6) {
        EXPECT_LT((quaternionLog(quaternionExp(l0)) - l0).norm(), 1e-15 + 1e-12 * angle) << angle;
      }
      EXPECT_NEAR(quaternionExp(l0).norm(), 1, 1e-15);
    }
  }
}

TEST(RotationLog, SmallAnglesAreRelativelyAccurate) {
  // Near 0 the log must not lose relative accuracy (no 0/0).
  const Eigen::Vector3d l(3e-10, -1e-10, 2e-10);
  const Eigen::Vector3d back = quaternionLog(quaternionExp(l));
  EXPECT_LT((back - l).norm(), 1e-14 * l.norm());
  const Eigen::Vector3d tiny(1e-200, 0, 0);
  EXPECT_EQ(quaternionLog(quaternionExp(tiny)), tiny);
  EXPECT_EQ(quaternionLog(Eigen::Quaterniond::Identity()), Eigen::Vector3d::Zero());
}

TEST(RotationLog, SignOfQuaternionDoesNotMatter) {
  std::mt19937 rng(4);
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::Quaterniond q(axisAngle(randomAxis(rng), 3.0 * trial / 100));
    Eigen::Quaterniond minus;
    minus.coeffs() = -q.coeffs();
    EXPECT_LT((quaternionLog(q) - quaternionLog(minus)).norm(), 1e-14);
    // Unnormalised input is normalised.
    Eigen::Quaterniond scaled;
    scaled.coeffs() = 2.5 * q.coeffs();
    EXPECT_LT((quaternionLog(scaled) - quaternionLog(q)).norm(), 1e-14);
  }
}

// --- Quaternion mean.

TEST(RotationMean, SymmetricClusterAveragesToItsCentre) {
  std::mt19937 rng(5);
  const Eigen::Quaterniond centre(axisAngle(randomAxis(rng), 2.5));
  std::vector<Eigen::Quaterniond> q;
  std::uniform_real_distribution<double> angle(0, 0.3);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d l = randomAxis(rng) * angle(rng);
    for (double sign : {1.0, -1.0}) {
      Eigen::Quaterniond r = centre * quaternionExp(sign * l);
      if (i % 3 == 0) r.coeffs() = -r.coeffs();  // either sign of the same rotation
      q.push_back(r);
    }
  }
  double concentration = 0;
  const Eigen::Quaterniond mean = meanRotation(q, {}, &concentration);
  EXPECT_LT(mean.angularDistance(centre), 1e-12);
  EXPECT_GE(mean.w(), 0);
  EXPECT_GT(concentration, 0.9);
  EXPECT_LE(concentration, 1 + 1e-12);
}

TEST(RotationMean, RandomClusterAndWeights) {
  std::mt19937 rng(6);
  const Eigen::Quaterniond centre(axisAngle(randomAxis(rng), 1.0));
  std::normal_distribution<double> noise(0, 0.05);  // about 6 degrees per axis
  QuaternionMean acc;
  std::vector<Eigen::Quaterniond> q;
  std::vector<double> w;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d l(noise(rng), noise(rng), noise(rng));
    q.push_back(centre * quaternionExp(l));
    w.push_back(1);
    acc.addLog(rotationLog(q.back().toRotationMatrix()));
  }
  // Outliers with weight 0 change nothing.
  for (int i = 0; i < 50; ++i) {
    q.push_back(Eigen::Quaterniond(axisAngle(randomAxis(rng), 2.0)));
    w.push_back(0);
  }
  const Eigen::Quaterniond mean = meanRotation(q, w);
  // Standard error of the mean: 2 * 0.05 / sqrt(2000) rad per axis, about 0.002.
  EXPECT_LT(mean.angularDistance(centre), 0.01);
  EXPECT_LT(acc.mean().angularDistance(mean), 1e-9);
  EXPECT_DOUBLE_EQ(acc.totalWeight(), 2000);
  EXPECT_THROW(meanRotation(q, {1.0, 2.0}), Error);
  double concentration = 0, gap = 0;
  EXPECT_TRUE(QuaternionMean().mean(&concentration, &gap).isApprox(Eigen::Quaterniond::Identity()));
}

TEST(RotationMean, UniformRotationsHaveLowConcentration) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 1);
  QuaternionMean acc;
  for (int i = 0; i < 20000; ++i) {
    acc.add(Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)));  // uniform on SO(3)
  }
  double concentration = 0, gap = 0;
  acc.mean(&concentration, &gap);
  EXPECT_LT(concentration, 0.27);
  EXPECT_LT(gap, 0.03);
}

// --- Triangle frames.

TEST(TriangleFrames, CanonicalPlacement) {
  const Mesh tet = tetrahedron();
  const TriangleTemplate t(tet.vertices, tet.triangles);
  ASSERT_EQ(t.triangleCount(), 4);
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d v1 = tet.vertices.row(tet.triangles(k, 0)),
                          v2 = tet.vertices.row(tet.triangles(k, 1)),
                          v3 = tet.vertices.row(tet.triangles(k, 2));
    const Eigen::Vector3d e1 = v2 - v1, e2 = v3 - v1;
    const Eigen::Matrix3d T = t.frame_inverse[k].inverse();
    // First edge on +x, third corner in the upper half-plane, normal scaled by sqrt(2 area).
    EXPECT_NEAR(T(0, 0), e1.norm(), 1e-15);
    EXPECT_NEAR(T(1, 0), 0, 1e-15);
    EXPECT_GT(T(1, 1), 0);
    EXPECT_NEAR(T(0, 1), e1.dot(e2) / e1.norm(), 1e-15);
    EXPECT_NEAR(T(2, 2), std::sqrt(e1.cross(e2).norm()), 1e-15);
    EXPECT_NEAR(T(2, 0), 0, 1e-15);
    EXPECT_NEAR(T(2, 1), 0, 1e-15);
    EXPECT_NEAR(t.area[k], 0.5 * e1.cross(e2).norm(), 1e-15);
    // Q_k places the canonical triangle onto the template triangle.
    const Eigen::Matrix3d& Q = t.template_rotation[k];
    EXPECT_LT((Q.transpose() * Q - Eigen::Matrix3d::Identity()).norm(), 1e-14);
    EXPECT_NEAR(Q.determinant(), 1, 1e-14);
    EXPECT_LT((Q * T.col(0) - e1).norm(), 1e-15);
    EXPECT_LT((Q * T.col(1) - e2).norm(), 1e-15);
  }
}

TEST(TriangleFrames, TemplateMapsAreTheCanonicalRotations) {
  const Mesh g = bumpedGrid(4, 3, 0.2);
  const TriangleTemplate t(g.vertices, g.triangles);
  std::vector<Eigen::Matrix3d> A;
  triangleMaps(t, g.vertices, A);
  ASSERT_EQ(A.size(), g.triangles.rows());
  TriangleParameters rot, def;
  decompose(A, rot, def);
  for (int k = 0; k < t.triangleCount(); ++k) {
    EXPECT_LT((A[k] - t.template_rotation[k]).norm(), 1e-14);
    EXPECT_LT((def.row(k) - Eigen::RowVector3d(1, 0, 1)).norm(), 1e-14);
    EXPECT_LT((rotationExp(rot.row(k)) - t.template_rotation[k]).norm(), 1e-14);
  }
}

TEST(TriangleFrames, MapsTakeCanonicalEdgesToMeshEdges) {
  std::mt19937 rng(8);
  const Mesh g = bumpedGrid(5, 5, 0.2);
  const TriangleTemplate t(g.vertices, g.triangles);
  const Vertices target = jiggle(g.vertices, 0.05, rng);
  std::vector<Eigen::Matrix3d> A;
  triangleMaps(t, target, A);
  for (int k = 0; k < t.triangleCount(); ++k) {
    const Eigen::Matrix3d T = t.frame_inverse[k].inverse();
    const Eigen::Vector3d v1 = target.row(g.triangles(k, 0));
    const Eigen::Vector3d e1 = Eigen::Vector3d(target.row(g.triangles(k, 1))) - v1;
    const Eigen::Vector3d e2 = Eigen::Vector3d(target.row(g.triangles(k, 2))) - v1;
    EXPECT_LT((A[k] * T.col(0) - e1).norm(), 1e-15);
    EXPECT_LT((A[k] * T.col(1) - e2).norm(), 1e-15);
    const Eigen::Vector3d n = A[k] * Eigen::Vector3d::UnitZ() * T(2, 2);
    EXPECT_LT((n - e1.cross(e2) / std::sqrt(e1.cross(e2).norm())).norm(), 1e-15);
    EXPECT_GT(A[k].determinant(), 0);
  }
}

TEST(TriangleFrames, ThreeParameterDeformationReproducesThePolarDecomposition) {
  std::mt19937 rng(9);
  const Mesh g = bumpedGrid(6, 6, 0.3);
  const TriangleTemplate t(g.vertices, g.triangles);
  // A strong non-rigid deformation: random rotation, anisotropic scale, per-vertex noise.
  const Eigen::Matrix3d R0 = axisAngle(randomAxis(rng), 2.8);
  Vertices target = g.vertices * (R0 * Eigen::Vector3d(1.7, 0.6, 1.2).asDiagonal()).transpose();
  target = jiggle(target, 0.04, rng);
  std::vector<Eigen::Matrix3d> A;
  triangleMaps(t, target, A);
  TriangleParameters rot, def;
  decompose(A, rot, def);
  double max_offblock = 0;
  for (int k = 0; k < t.triangleCount(); ++k) {
    Eigen::Matrix3d R, D;
    polarDecomposition(A[k], R, D);
    const double scale = A[k].norm();
    // D is block diagonal in the canonical frame, D_zz = sqrt(det of the 2x2 block).
    max_offblock = std::max({max_offblock, std::abs(D(0, 2)) / scale, std::abs(D(1, 2)) / scale});
    EXPECT_NEAR(D(2, 2), std::sqrt(D.topLeftCorner<2, 2>().determinant()), 1e-12 * scale);
    // The closed form of decompose equals the general decomposition ...
    EXPECT_LT((deformationMatrix(def.row(k).transpose()) - D).norm(), 1e-12 * scale) << k;
    EXPECT_LT(rotationDistance(rotationExp(rot.row(k).transpose()), R), 1e-12) << k;
    // ... and the 3 parameters rebuild the map exactly.
    EXPECT_LT(
        (rotationExp(rot.row(k).transpose()) * deformationMatrix(def.row(k).transpose()) - A[k])
            .norm(),
        1e-12 * scale)
        << k;
  }
  EXPECT_LT(max_offblock, 1e-13);
  std::vector<Eigen::Matrix3d> back;
  composeMaps(rot, def, back);
  ASSERT_EQ(back.size(), A.size());
  for (size_t k = 0; k < A.size(); ++k) EXPECT_LT((back[k] - A[k]).norm(), 1e-12 * A[k].norm());
}

TEST(TriangleFrames, RigidRotationAndUniformScale) {
  std::mt19937 rng(10);
  const Mesh tet = tetrahedron();
  const TriangleTemplate t(tet.vertices, tet.triangles);
  const double s = 1.3;
  const Eigen::Matrix3d R0 = axisAngle(randomAxis(rng), 1.1);
  Vertices target = (s * tet.vertices * R0.transpose()).rowwise() + Eigen::RowVector3d(1, 2, 3);
  std::vector<Eigen::Matrix3d> A;
  triangleMaps(t, target, A);
  TriangleParameters rot, def;
  decompose(A, rot, def);
  for (int k = 0; k < 4; ++k) {
    EXPECT_LT((A[k] - s * R0 * t.template_rotation[k]).norm(), 1e-14);
    EXPECT_LT((def.row(k) - Eigen::RowVector3d(s, 0, s)).norm(), 1e-14);
    EXPECT_LT(rotationDistance(rotationExp(rot.row(k).transpose()), R0 * t.template_rotation[k]),
              1e-14);
  }
}

TEST(TriangleFrames, CollapsedMeshTriangleDecomposesFinitely) {
  const Mesh tet = tetrahedron();
  const TriangleTemplate t(tet.vertices, tet.triangles);
  Vertices flat = tet.vertices;
  flat.row(3) = flat.row(0);  // triangle 1 (0, 3, 1) collapses to an edge
  std::vector<Eigen::Matrix3d> A;
  triangleMaps(t, flat, A);
  TriangleParameters rot, def;
  decompose(A, rot, def);
  EXPECT_TRUE(rot.allFinite());
  EXPECT_TRUE(def.allFinite());
  EXPECT_NEAR(deformationMatrix(def.row(1).transpose()).determinant(), 0, 1e-12);
}

TEST(TriangleFrames, BadInput) {
  Mesh tet = tetrahedron();
  // A degenerate template triangle: its corners on one line.
  Mesh bad = tet;
  bad.vertices.row(3) = 0.5 * (bad.vertices.row(0) + bad.vertices.row(1));
  try {
    TriangleTemplate t(bad.vertices, bad.triangles);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("triangle 1 (vertices 0, 3, 1)"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("degenerate"), std::string::npos) << e.what();
  }
  bad = tet;
  bad.triangles(2, 1) = bad.triangles(2, 0);  // repeated corner
  EXPECT_THROW(TriangleTemplate(bad.vertices, bad.triangles), Error);
  bad = tet;
  bad.triangles(3, 2) = 4;  // out of range
  EXPECT_THROW(TriangleTemplate(bad.vertices, bad.triangles), Error);
  bad = tet;
  bad.vertices(0, 0) = std::nan("");
  EXPECT_THROW(TriangleTemplate(bad.vertices, bad.triangles), Error);

  const TriangleTemplate t(tet.vertices, tet.triangles);
  std::vector<Eigen::Matrix3d> A;
  try {
    triangleMaps(t, Vertices::Zero(5, 3), A);
    FAIL() << "no throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("5 vertices"), std::string::npos) << e.what();
  }
  EXPECT_THROW(composeMaps(TriangleParameters::Zero(4, 3), TriangleParameters::Zero(3, 3), A),
               Error);
}

TEST(TriangleFrames, OutputsKeepTheirStorage) {
  std::mt19937 rng(11);
  const Mesh g = bumpedGrid(3, 3, 0.2);
  const TriangleTemplate t(g.vertices, g.triangles);
  std::vector<Eigen::Matrix3d> A;
  TriangleParameters rot, def;
  triangleMaps(t, g.vertices, A);
  decompose(A, rot, def);
  const auto* a = A.data();
  const double *r = rot.data(), *d = def.data();
  for (int i = 0; i < 3; ++i) {
    triangleMaps(t, jiggle(g.vertices, 0.02, rng), A);
    decompose(A, rot, def);
    composeMaps(rot, def, A);
  }
  EXPECT_EQ(A.data(), a);
  EXPECT_EQ(rot.data(), r);
  EXPECT_EQ(def.data(), d);
}

}  // namespace
}  // namespace embody
