// The bilinear model's numerical kernels (model/bilinear_kernels.h) on small matrices:
// the closed forms against Eigen's general ones, and the round trips.
#include "model/bilinear_kernels.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <unsupported/Eigen/MatrixFunctions>

namespace embody::bilinear {
namespace {

Mat3 symmetric3(const double* l) {
  Mat3 L;
  L << l[0], l[1], l[3], l[1], l[2], l[4], l[3], l[4], l[5];
  return L;
}

TEST(BilinearKernelsTest, LogAndExpOfA2x2StretchRoundTrip) {
  const Mat2 S = sym2(1.3, 0.2, 0.8);
  double l[3];
  logSym2(S, l);
  EXPECT_LT((expSym2(l) - S).norm(), 1e-12);
  const Mat2 L = sym2(l[0], l[1], l[2]);
  EXPECT_LT((L.exp() - S).norm(), 1e-12);
  EXPECT_NEAR(minStretch2(l), Eigen::SelfAdjointEigenSolver<Mat2>(S).eigenvalues()(0), 1e-12);
  const double zero[3] = {0, 0, 0};
  EXPECT_EQ(expSym2(zero), Mat2::Identity());
}

TEST(BilinearKernelsTest, LogAndExpOfA3x3StretchRoundTrip) {
  const double l[6] = {0.3, 0.1, -0.2, 0.05, 0.02, 0.4};
  const Mat3 E = symmetric3(l).exp();
  EXPECT_LT((expSym3(l) - E).norm(), 1e-8);
  double back[6];
  logSym3(E, back);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(back[i], l[i], 1e-10);
  // Large and small norms: scaling and squaring, and the short series.
  const double big[6] = {2.0, 0.5, -1.0, 0.3, 0.2, 1.5}, tiny[6] = {1e-4, 0, 2e-4, 0, 0, -1e-4};
  EXPECT_LT((expSym3(big) - symmetric3(big).exp()).norm() / symmetric3(big).exp().norm(), 1e-8);
  EXPECT_LT((expSym3(tiny) - symmetric3(tiny).exp()).norm(), 1e-11);
}

TEST(BilinearKernelsTest, ExpTimesMatchesTheFullExponential) {
  Mat32 C;
  C << 1, 0.2, -0.3, 0.9, 0.1, 0.4;
  for (double scale : {1e-4, 0.05, 0.3, 0.9, 2.0}) {
    double l[6] = {0.3, 0.1, -0.2, 0.05, 0.02, 0.4};
    for (double& v : l) v *= scale;
    const Mat32 expected = symmetric3(l).exp() * C;
    EXPECT_LT((expSym3Times(l, C) - expected).norm(), 1e-8 * C.norm()) << scale;
  }
}

TEST(BilinearKernelsTest, FastRotationExpIsTheQuaternionExponential) {
  for (const Vec3& l : {Vec3(0.1, -0.2, 0.3), Vec3(0.9, 0.4, -0.6), Vec3(1.2, 0.8, 0.5)}) {
    // q = (cos |l|, sin |l| l / |l|): a rotation by 2 |l| about l.
    const Eigen::AngleAxisd expected(2 * l.norm(), l.normalized());
    EXPECT_LT((fastRotationExp(l) - expected.toRotationMatrix()).norm(), 1e-14);
  }
  EXPECT_EQ(fastRotationExp(Vec3::Zero()), Mat3::Identity());
}

TEST(BilinearKernelsTest, PolarDecompositionIsRotationTimesSymmetric) {
  Mat2 M;
  M << 1.2, -0.4, 0.5, 0.9;
  double c, s;
  Mat2 S;
  polar2(M, c, s, S);
  EXPECT_NEAR(c * c + s * s, 1, 1e-14);
  EXPECT_NEAR(S(0, 1), S(1, 0), 1e-15);
  EXPECT_LT((rotZ(c, s).topLeftCorner<2, 2>() * S - M).norm(), 1e-12);
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Mat2>(S).eigenvalues()(0), 0);
}

TEST(BilinearKernelsTest, PlaneFrameAndShapeSolveRebuildTheColumns) {
  const Vec3 a1(0.9, 0.1, 0.2), a2(0.2, 1.1, -0.1);
  Mat3 U;
  Mat2 B;
  ASSERT_TRUE(planeFrame(a1, a2, U, B));
  EXPECT_LT((U.transpose() * U - Mat3::Identity()).norm(), 1e-14);
  EXPECT_LT((U.leftCols<2>() * B.col(0) - a1).norm(), 1e-14);
  EXPECT_LT((U.leftCols<2>() * B.col(1) - a2).norm(), 1e-14);
  EXPECT_FALSE(planeFrame(a1, 2 * a1, U, B));  // collapsed
  // W [Sym Ds] = [a1 a2] with Ds symmetric.
  const Mat2 sym = sym2(1.1, 0.05, 0.95);
  Mat3 W;
  Mat2 Ds;
  solveShapeInPlane(a1, a2, sym, W, Ds);
  EXPECT_NEAR(Ds(0, 1), Ds(1, 0), 1e-15);
  EXPECT_GT(Ds.trace(), 0);
  const Eigen::Matrix<double, 3, 2> cols = W.leftCols<2>() * (sym * Ds);
  EXPECT_LT((cols.col(0) - a1).norm(), 1e-10);
  EXPECT_LT((cols.col(1) - a2).norm(), 1e-10);
  EXPECT_EQ(safeInverse(Mat2::Zero()), Mat2::Identity());
  EXPECT_NEAR(withNormal(sym)(2, 2), std::sqrt(sym.determinant()), 1e-15);
}

}  // namespace
}  // namespace embody::bilinear
