#include "model/bilinear_kernels.h"

#include <Eigen/Eigenvalues>
#include <algorithm>

namespace embody::bilinear {

Mat2 sym2(double a, double b, double c) {
  Mat2 m;
  m << a, b, b, c;
  return m;
}

// Rotation by the angle (c, s) = (cos, sin) about the canonical z axis.
Mat3 rotZ(double c, double s) {
  Mat3 r;
  r << c, -s, 0, s, c, 0, 0, 0, 1;
  return r;
}

// 2-D polar decomposition M = R(theta) S, S symmetric (positive definite when det M > 0):
// R^T M is symmetric exactly when tan theta = (m10 - m01) / (m00 + m11).
void polar2(const Mat2& M, double& c, double& s, Mat2& S) {
  const double h = norm2(M(0, 0) + M(1, 1), M(1, 0) - M(0, 1));
  if (h > 0) {
    c = (M(0, 0) + M(1, 1)) / h;
    s = (M(1, 0) - M(0, 1)) / h;
  } else {
    c = 1;
    s = 0;
  }
  Mat2 Rt;
  Rt << c, s, -s, c;
  S = Rt * M;
  S(0, 1) = S(1, 0) = 0.5 * (S(0, 1) + S(1, 0));
}

Mat2 safeInverse(const Mat2& m) {
  const double det = m.determinant();
  if (!(std::abs(det) > 1e-12)) return Mat2::Identity();
  return m.inverse();
}

// The plane of a map's first two columns: U = [u1 u2 u3] (u1 along a1, u3 the normal)
// and [a1 a2] = [u1 u2] B, B upper triangular. False for collapsed columns.
bool planeFrame(const Vec3& a1, const Vec3& a2, Mat3& U, Mat2& B) {
  const Vec3 cross = a1.cross(a2);
  const double cn = cross.norm(), l1 = a1.norm();
  if (!(cn > 1e-14 * (a1.squaredNorm() + a2.squaredNorm())) || !(l1 > 0)) return false;
  const Vec3 u1 = a1 / l1, u3 = cross / cn, u2 = u3.cross(u1);
  U.col(0) = u1;
  U.col(1) = u2;
  U.col(2) = u3;
  B << l1, u1.dot(a2), 0, cn / l1;
  return true;
}

// Shape from a map given the pose stretch: W = U R_z(phi) and Ds symmetric with
// W [Sym Ds] = [a1 a2] (in-plane columns). Sym Ds = R(-phi) B; Ds = C R(-phi) B with
// C = Sym^-1, R(-phi) = cI + sK (K = [[0, 1], [-1, 0]]): symmetric when
// c asym(C B) + s asym(C K B) = 0, the sign chosen so that trace Ds > 0.
void solveShapeInPlane(const Vec3& a1, const Vec3& a2, const Mat2& sym, Mat3& W, Mat2& Ds) {
  Mat3 U;
  Mat2 B;
  if (!planeFrame(a1, a2, U, B)) {
    W.setIdentity();
    Ds.setIdentity();
    return;
  }
  const Mat2 C = safeInverse(sym);
  Mat2 K;
  K << 0, 1, -1, 0;
  const Mat2 X1 = C * B, X2 = C * K * B;
  const double as1 = X1(0, 1) - X1(1, 0), as2 = X2(0, 1) - X2(1, 0);
  double h = norm2(as1, as2), c = 1, s = 0;
  if (h > 1e-300) {
    c = as2 / h;
    s = -as1 / h;
  }
  Mat2 D = c * X1 + s * X2;
  if (D.trace() < 0) {
    c = -c;
    s = -s;
    D = -D;
  }
  Ds = D;
  Ds(0, 1) = Ds(1, 0) = 0.5 * (D(0, 1) + D(1, 0));
  W = U * rotZ(c, s);
}

Mat3 withNormal(const Mat2& S) {
  Mat3 m = Mat3::Zero();
  m.topLeftCorner<2, 2>() = S;
  m(2, 2) = std::sqrt(std::max(0.0, S.determinant()));
  return m;
}

// Log-stretch parameters. A symmetric positive definite stretch S is stored as its matrix
// logarithm L = log S (symmetric), 3 numbers (l_xx, l_xy, l_yy) in 2-D, 6 (xx, xy, yy,
// xz, yz, zz) in 3-D: every linear combination the PCA makes is again a valid stretch
// (exp L is positive definite), and stretches compose nearly additively. The identity is 0.
// 2-D in closed form: with m = tr/2 and r = sqrt(((l00 - l11)/2)^2 + l01^2) (half the
// eigenvalue gap), f(S) = f(m) ... via f(X) = alpha I + beta (X - m I).
void logSym2(const Mat2& S, double* l) {
  const double m = 0.5 * (S(0, 0) + S(1, 1)), h = 0.5 * (S(0, 0) - S(1, 1));
  const double b = 0.5 * (S(0, 1) + S(1, 0));
  const double r = norm2(h, b);
  const double l1 = std::log(std::max(m + r, 1e-12)), l2 = std::log(std::max(m - r, 1e-12));
  // (log l1 - log l2) / (l1 - l2), -> 1/m as r -> 0.
  const double beta = r > 1e-9 * m ? (l1 - l2) / (2 * r) : 1.0 / m;
  const double alpha = 0.5 * (l1 + l2);
  l[0] = alpha + beta * h;
  l[1] = beta * b;
  l[2] = alpha - beta * h;
}

void logSym3(const Mat3& S, double* l) {
  Eigen::SelfAdjointEigenSolver<Mat3> eig;
  eig.computeDirect(S);
  const Eigen::Vector3d lv = eig.eigenvalues().cwiseMax(1e-12).array().log();
  const Mat3 L = eig.eigenvectors() * lv.asDiagonal() * eig.eigenvectors().transpose();
  l[0] = L(0, 0), l[1] = L(0, 1), l[2] = L(1, 1), l[3] = L(0, 2), l[4] = L(1, 2), l[5] = L(2, 2);
}
// exp L by scaling and squaring: L / 2^s with |L / 2^s|_F <= 1/8, its Taylor series to
// at most the 5th power (relative error below (1/8)^6 / 720 = 5e-9), squared s times:
// a few 3x3 products, several times cheaper than an eigen-decomposition (kNone's
// projection; synthesis uses expSym3Times below).
Mat3 expSym3(const double* l) {
  Mat3 L;
  L << l[0], l[1], l[3], l[1], l[2], l[4], l[3], l[4], l[5];
  const double norm = L.norm();
  int squarings = 0;
  if (norm > 0.125) {
    squarings = static_cast<int>(std::ceil(std::log2(norm / 0.125)));
    L /= std::ldexp(1.0, squarings);
  }
  // Horner, with only as many terms as |L| needs for 1e-9 (most triangles' pose stretch
  // is nearly the identity).
  const double n = std::min(norm, 0.125);
  const int order = n < 1e-3 ? 2 : n < 1e-2 ? 3 : n < 0.05 ? 4 : 5;
  const Mat3 I = Mat3::Identity();
  Mat3 E = I + L / order;
  for (int j = order - 1; j >= 1; --j) E = I + (L * E) / j;
  for (int i = 0; i < squarings; ++i) E = (E * E).eval();
  return E;
}
// The smallest eigenvalue of exp L (2-D): exp(m - r).
double minStretch2(const double* l) {
  return std::exp(0.5 * (l[0] + l[2]) - norm2(0.5 * (l[0] - l[2]), l[1]));
}

}  // namespace embody::bilinear
