// Numerical kernels of the bilinear model (model/bilinear_model.h): 2x2 and 3x3 polar
// decompositions, logs and exponentials of rotations and symmetric stretches, and the
// in-plane shape solve of projection. Free functions over small fixed-size Eigen types;
// the ones synthesis runs for every triangle are inline here. Stretches are symmetric
// positive definite; a "log-stretch" is the matrix logarithm L = log S, stored as
// (l_xx, l_xy, l_yy) in 2-D and (xx, xy, yy, xz, yz, zz) in 3-D (identity = 0).
// Rotations act canonical -> world; log-quaternions as in model/rotation.h.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>

namespace embody::bilinear {

using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
using Mat32 = Eigen::Matrix<double, 3, 2>;

// sqrt(a^2 + b^2) without std::hypot's overflow care, which costs more than the rest of
// a triangle's synthesis (the arguments here are stretches and matrix entries near 1).
inline double norm2(double a, double b) { return std::sqrt(a * a + b * b); }

// The symmetric [[a, b], [b, c]].
Mat2 sym2(double a, double b, double c);
template <typename V>
Mat2 sym2(const V& abc) {
  return sym2(abc(0), abc(1), abc(2));
}

// Rotation by the angle (c, s) = (cos, sin) about the canonical z axis.
Mat3 rotZ(double c, double s);

// 2-D polar decomposition M = R(theta) S, S symmetric (positive definite when det M > 0):
// (c, s) = (cos theta, sin theta).
void polar2(const Mat2& M, double& c, double& s, Mat2& S);

// The inverse, or the identity for a (nearly) singular m.
Mat2 safeInverse(const Mat2& m);

// The plane of a map's first two columns: U = [u1 u2 u3] (u1 along a1, u3 the normal)
// and [a1 a2] = [u1 u2] B, B upper triangular. False for collapsed columns.
bool planeFrame(const Vec3& a1, const Vec3& a2, Mat3& U, Mat2& B);

// Shape from a map given the pose stretch `sym`: W = U R_z(phi) and Ds symmetric with
// W [Sym Ds] = [a1 a2] (in-plane columns), trace Ds > 0. Identities for collapsed columns.
void solveShapeInPlane(const Vec3& a1, const Vec3& a2, const Mat2& sym, Mat3& W, Mat2& Ds);

// The 3x3 [[S, 0], [0, sqrt(det S)]]: the in-plane stretch with the normal's scale.
Mat3 withNormal(const Mat2& S);

// log S of a 2x2 stretch into l[0..2], in closed form.
void logSym2(const Mat2& S, double* l);
// log S of a 3x3 stretch into l[0..5] (an eigen-decomposition).
void logSym3(const Mat3& S, double* l);
// exp L of a 3x3 log-stretch by scaling and squaring (relative error below 5e-9).
Mat3 expSym3(const double* l);
// The smallest eigenvalue of exp L (2-D): exp(m - r).
double minStretch2(const double* l);

namespace detail {
// sum_i sign^i t^i / (2i + odd)!, i = 0..terms-1, by Horner on coefficients computed at
// compile time (multiplications only: a division per term would cost more than libm).
template <int terms, int odd, int sign>
constexpr std::array<double, terms> seriesCoefficients() {
  std::array<double, terms> c{};
  double f = 1;  // 1 / n!
  for (int n = 1; n <= 2 * terms + odd; ++n) {
    if ((n - odd) % 2 == 0 && n >= odd && (n - odd) / 2 < terms) {
      const int i = (n - odd) / 2;
      c[i] = (sign < 0 && (i & 1)) ? -f : f;
    }
    f /= n + 1;
  }
  if (odd == 0) c[0] = 1;
  return c;
}
template <int terms, int odd, int sign>
inline double evenSeries(double t) {
  static constexpr std::array<double, terms> c = seriesCoefficients<terms, odd, sign>();
  double acc = c[terms - 1];
  for (int i = terms - 2; i >= 0; --i) acc = acc * t + c[i];
  return acc;
}
}  // namespace detail

// cosh r and sinh(r)/r by their series in r^2 (to r^18: relative error below 1e-16 for
// r < 1), without a libm call; exp() above.
inline void coshSinhc(double r, double& ch, double& shc) {
  if (r < 1) {
    const double t = r * r;
    ch = detail::evenSeries<10, 0, 1>(t);
    shc = detail::evenSeries<10, 1, 1>(t);
  } else {
    const double ep = std::exp(r), em = 1 / ep;
    ch = 0.5 * (ep + em);
    shc = (ep - em) / (2 * r);
  }
}
// exp of a symmetric 2x2 L = m I + (L - m I): e^m (cosh r I + sinh(r)/r (L - m I)), r half
// the eigenvalue gap. One exp() per triangle (synthesis runs this for every triangle).
inline Mat2 expSym2(const double* l) {
  const double m = 0.5 * (l[0] + l[2]), h = 0.5 * (l[0] - l[2]), b = l[1];
  const double r = norm2(h, b), em = std::exp(m);
  double ch, shc;
  coshSinhc(r, ch, shc);
  const double alpha = em * ch, beta = em * shc;
  Mat2 S;
  S << alpha + beta * h, beta * b, beta * b, alpha - beta * h;
  return S;
}
// The rotation of a log-quaternion l (rotation.h's rotationExp without libm): q = (cos h,
// sin(h)/h l), h = |l|, both by their series in h^2 up to h^20 / h^21 (error below 1e-16
// for h <= pi/2, the range of w >= 0 logs); libm above.
inline Mat3 fastRotationExp(double lx, double ly, double lz) {
  const double t = lx * lx + ly * ly + lz * lz;
  double c, sc;
  if (t < 2.5) {
    c = detail::evenSeries<11, 0, -1>(t);
    sc = detail::evenSeries<11, 1, -1>(t);
  } else {
    const double h = std::sqrt(t);
    c = std::cos(h);
    sc = std::sin(h) / h;
  }
  const double w = c, x = sc * lx, y = sc * ly, z = sc * lz;
  const double tx = 2 * x, ty = 2 * y, tz = 2 * z;
  const double twx = tx * w, twy = ty * w, twz = tz * w, txx = tx * x, txy = ty * x, txz = tz * x,
               tyy = ty * y, tyz = tz * y, tzz = tz * z;
  Mat3 R;
  R << 1 - (tyy + tzz), txy - twz, txz + twy, txy + twz, 1 - (txx + tzz), tyz - twx, txz - twy,
      tyz + twx, 1 - (txx + tyy);
  return R;
}
inline Mat3 fastRotationExp(const Vec3& l) { return fastRotationExp(l(0), l(1), l(2)); }
// exp(L) C for a 3x2 C: below |L|_F = 1 Horner's rule on C directly, with as many terms
// as |L| needs for a truncation error below 1e-9 |C| (no squaring, and 3x2 instead of
// 3x3 products); above, expSym3.
inline Mat32 expSym3Times(const double* l, const Mat32& C) {
  const double diagonal = l[0] * l[0] + l[2] * l[2] + l[5] * l[5];
  const double n2 = diagonal + 2 * (l[1] * l[1] + l[3] * l[3] + l[4] * l[4]);
  if (n2 >= 1) return expSym3(l) * C;
  // Smallest m with n^(m+1) / (m+1)! < 1e-9, tabulated by |L|^2.
  const int order = n2 < 1e-6     ? 2
                    : n2 < 1e-4   ? 3
                    : n2 < 2.5e-3 ? 5
                    : n2 < 0.0156 ? 6
                    : n2 < 0.0625 ? 7
                    : n2 < 0.25   ? 9
                                  : 12;
  const double a = l[0], b = l[1], c = l[2], d = l[3], e = l[4], f = l[5];
  Mat32 W = C;
  for (int j = order; j >= 1; --j) {
    const double s = 1.0 / j;
    for (int col = 0; col < 2; ++col) {
      const double w0 = W(0, col), w1 = W(1, col), w2 = W(2, col);
      W(0, col) = C(0, col) + s * (a * w0 + b * w1 + d * w2);
      W(1, col) = C(1, col) + s * (b * w0 + c * w1 + e * w2);
      W(2, col) = C(2, col) + s * (d * w0 + e * w1 + f * w2);
    }
  }
  return W;
}

}  // namespace embody::bilinear
