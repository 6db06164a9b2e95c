#include "model/bilinear_model.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "model/biometrics.h"
#include "core/error.h"
#include "model/parts.h"
#include "model/pca.h"
#include "model/poisson.h"
#include "model/rotation.h"

namespace embody {
namespace {

using json = nlohmann::json;
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;

// sqrt(a^2 + b^2) without std::hypot's overflow care, which costs more than the rest of
// a triangle's synthesis (the arguments here are stretches and matrix entries near 1).
inline double norm2(double a, double b) { return std::sqrt(a * a + b * b); }

constexpr int kShapeDims = 6;            // log R_rel (3), deformation (a, b, c)
constexpr double kRotationWeight = 2.0;  // log-quaternion -> rotation-vector units
constexpr double kOffDiagonalWeight = M_SQRT2;
constexpr int kFeatureSamples = 256;  // samples the part clustering looks at
constexpr char kMagic[8] = {'E', 'M', 'B', 'O', 'D', 'Y', 'M', 'D'};

int poseDims(PoseFrame frame) { return frame == PoseFrame::kNone ? 9 : 6; }

Mat2 sym2(double a, double b, double c) {
  Mat2 m;
  m << a, b, b, c;
  return m;
}
template <typename V>
Mat2 sym2(const V& abc) {
  return sym2(abc(0), abc(1), abc(2));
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
bool planeFrame(const Eigen::Vector3d& a1, const Eigen::Vector3d& a2, Mat3& U, Mat2& B) {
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
void solveShapeInPlane(const Eigen::Vector3d& a1, const Eigen::Vector3d& a2, const Mat2& sym,
                       Mat3& W, Mat2& Ds) {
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
// cosh r and sinh(r)/r by their series in r^2 (to r^18: relative error below 1e-16 for
// r < 1), without a libm call; exp() above.
inline void coshSinhc(double r, double& ch, double& shc) {
  if (r < 1) {
    const double t = r * r;
    ch = evenSeries<10, 0, 1>(t);
    shc = evenSeries<10, 1, 1>(t);
  } else {
    const double ep = std::exp(r), em = 1 / ep;
    ch = 0.5 * (ep + em);
    shc = (ep - em) / (2 * r);
  }
}
// exp of a symmetric 2x2 L = m I + (L - m I): e^m (cosh r I + sinh(r)/r (L - m I)), r half
// the eigenvalue gap. One exp() per triangle (synthesis runs this for every triangle).
Mat2 expSym2(const double* l) {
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
    c = evenSeries<11, 0, -1>(t);
    sc = evenSeries<11, 1, -1>(t);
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
// exp(L) C for a 3x2 C: below |L|_F = 1 Horner's rule on C directly, with as many terms
// as |L| needs for a truncation error below 1e-9 |C| (no squaring, and 3x2 instead of
// 3x3 products); above, expSym3.
Eigen::Matrix<double, 3, 2> expSym3Times(const double* l, const Eigen::Matrix<double, 3, 2>& C) {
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
  Eigen::Matrix<double, 3, 2> W = C;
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
// The smallest eigenvalue of exp L (2-D): exp(m - r).
double minStretch2(const double* l) {
  return std::exp(0.5 * (l[0] + l[2]) - norm2(0.5 * (l[0] - l[2]), l[1]));
}

uint64_t fnv1a(const char* data, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

// Little-endian scalar (de)serialisation into a byte string (the build hosts are
// little-endian; the asserts in the format say so).
static_assert(sizeof(double) == 8 && sizeof(float) == 4);
class ByteWriter {
 public:
  template <typename T>
  void put(const T& v) {
    buffer_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  template <typename T>
  void putArray(const T* v, size_t n) {
    buffer_.append(reinterpret_cast<const char*>(v), n * sizeof(T));
  }
  void putBytes(const std::string& s) { buffer_ += s; }
  std::string& buffer() { return buffer_; }

 private:
  std::string buffer_;
};

class ByteReader {
 public:
  ByteReader(const std::string& data, std::string what) : data_(data), what_(std::move(what)) {}
  void need(size_t n, const char* field) const {
    if (pos_ + n > data_.size()) {
      throw Error(what_ + ": truncated (" + field + " needs " + std::to_string(n) +
                  " bytes at offset " + std::to_string(pos_) + ", the file has " +
                  std::to_string(data_.size()) + ")");
    }
  }
  template <typename T>
  T get(const char* field) {
    need(sizeof(T), field);
    T v;
    std::memcpy(&v, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  template <typename T>
  void getArray(T* v, size_t n, const char* field) {
    need(n * sizeof(T), field);
    std::memcpy(v, data_.data() + pos_, n * sizeof(T));
    pos_ += n * sizeof(T);
  }
  std::string getBytes(size_t n, const char* field) {
    need(n, field);
    std::string s = data_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  size_t pos() const { return pos_; }
  const std::string& what() const { return what_; }

 private:
  const std::string& data_;
  std::string what_;
  size_t pos_ = 0;
};

template <typename E>
E enumFromName(const std::string& name, std::initializer_list<E> values, const char* (*namer)(E),
               const std::string& what) {
  for (E v : values) {
    if (name == namer(v)) return v;
  }
  throw Error(what + ": unknown value '" + name + "'");
}

// The six measurements of a database subject's measurements_json; false when the text
// is not JSON or a field is missing or not a number.
bool parseMeasurements(const std::string& text, BodyMeasurements& b) {
  const json j = json::parse(text, nullptr, false);
  if (!j.is_object()) return false;
  try {
    b = measurementsFromJson(j, "measurements");
  } catch (const Error&) {
    return false;
  }
  return true;
}

}  // namespace

const char* shapeDefinitionName(ShapeDefinition d) {
  return d == ShapeDefinition::kSeedMean ? "seed-mean" : "reference-pose";
}
const char* poseFrameName(PoseFrame f) {
  switch (f) {
    case PoseFrame::kFull:
      return "full";
    case PoseFrame::kDeformationOnly:
      return "deformation-only";
    case PoseFrame::kNone:
      return "none";
  }
  return "?";
}
const char* poseSpaceName(PoseSpace s) {
  return s == PoseSpace::kGlobalPca ? "global-pca" : "part-pca";
}

BilinearOptions seedFormulation(BilinearOptions like) {
  like.shape_definition = ShapeDefinition::kSeedMean;
  like.pose_frame = PoseFrame::kFull;
  like.pose_space = PoseSpace::kGlobalPca;
  like.rebuild_rigidity = 0;
  return like;
}

void BilinearOptions::Check() const {
  if (shape_components < 1) throw Error("bilinear model: shape_components must be positive");
  if (pose_components < 1) throw Error("bilinear model: pose_components must be positive");
  if (parts < 1) throw Error("bilinear model: parts must be positive");
  if (!(part_position_weight >= 0)) throw Error("bilinear model: negative part_position_weight");
  if (components_per_part < 1) throw Error("bilinear model: components_per_part must be positive");
  if (!(rebuild_rigidity >= 0) || !std::isfinite(rebuild_rigidity)) {
    throw Error("bilinear model: rebuild_rigidity must be finite and non-negative");
  }
  if (shape_definition == ShapeDefinition::kReferencePose && reference_pose.empty()) {
    throw Error("bilinear model: empty reference_pose");
  }
}

struct BilinearModel::Impl {
  struct Part {
    std::vector<int> triangles;  // increasing
    Eigen::MatrixXd basis;       // pose_dims * #triangles x k, unweighted
    Eigen::MatrixXf basis_f;     // basis in float, for synthesis (half the memory traffic)
    Eigen::VectorXd variances;   // k, of the PCA, weighted units
    double total_variance = 0;   // weighted units
    int offset = 0;              // of its coefficients in y
  };
  // Per-triangle shape state, for one x.
  struct ShapeState {
    std::vector<Mat3> rel;  // R_srel = R_s Q^T, world axes
    std::vector<Mat3> rot;  // R_s, canonical -> world
    std::vector<Mat2> def;  // D_s (in-plane)
    // kNone only: Q^T R_s[:, :2] D_s, the shape's side of A = R_p Q E (Q^T R_s D_s).
    std::vector<Eigen::Matrix<double, 3, 2>> none_cols;
    void resize(int F) {
      if (static_cast<int>(rel.size()) != F) {
        rel.resize(F);
        rot.resize(F);
        def.resize(F);
        none_cols.resize(F);
      }
    }
  };

  BilinearOptions options;
  std::string resolution = "tracking";
  Vertices template_vertices;
  Triangles triangles;
  std::vector<int> full_vertex;
  std::vector<std::string> bone_names, pose_names;
  std::vector<int> training_subjects;
  ModelMarkers markers;
  std::vector<int> core;
  int pose_dims = 6;

  Eigen::VectorXd shape_mean;       // 6F
  Eigen::MatrixXd shape_basis;      // 6F x Ks, unweighted
  Eigen::VectorXd shape_variances;  // Ks
  double shape_total_variance = 0;
  Eigen::VectorXd pose_centre;  // pose_dims F
  std::vector<int> triangle_part;
  std::vector<Part> parts;
  int pose_components = 0;
  MeasurementRegressor measurements;   // empty: none
  std::vector<double> rebuild_weight;  // #F: multipliers of the Poisson areas (empty: 1)

  // Derived from the above (at learn and load).
  std::unique_ptr<TriangleTemplate> tmpl;
  std::unique_ptr<PoissonRebuild> poisson;
  Eigen::VectorXd shape_w2, pose_w2;  // squared PCA weights per parameter

  // Scratch (mutable: a model is not thread-safe).
  // The per-triangle state of the last two shapes used (least recently used replaced), so
  // that a known body stays cached while another is synthesised or projected in between.
  struct CachedShape {
    Eigen::VectorXd x, s;  // coefficients, shape parameters (6F)
    ShapeState state;
    bool valid = false;
  };
  mutable CachedShape cache[2];
  mutable int current = 0;  // the entry updateShape chose last
  mutable Eigen::VectorXd p_vec, part_tmp;
  mutable Eigen::VectorXf y_f, part_tmp_f;
  mutable std::vector<Mat3> maps;
  // Projection.
  mutable std::vector<Mat3> mesh_maps, R_world, R_body;
  mutable TriangleParameters mesh_rot, mesh_def;
  mutable Eigen::VectorXd s_est, p_est, x_prev, y_prev, resid, omega;
  mutable Eigen::MatrixXd weighted_basis;
  mutable Eigen::LDLT<Eigen::MatrixXd> normal_ldlt;  // shapeStep's last normal matrix
  mutable bool normal_ready = false;

  int F() const { return static_cast<int>(triangles.rows()); }
  const Mat3& Q(int k) const { return tmpl->template_rotation[k]; }

  // --- derived state ---------------------------------------------------------------

  void buildDerived() {
    if (!tmpl) tmpl = std::make_unique<TriangleTemplate>(template_vertices, triangles);
    if (!poisson) {
      PoissonOptions po;
      po.triangle_weights = rebuild_weight;
      poisson = std::make_unique<PoissonRebuild>(*tmpl, po);
    }
    const int n = F();
    double mean_area = 0;
    for (double a : tmpl->area) mean_area += a;
    mean_area /= std::max(1, n);
    shape_w2.resize(kShapeDims * n);
    pose_w2.resize(pose_dims * n);
    for (int k = 0; k < n; ++k) {
      const double w2 = tmpl->area[k] / mean_area;
      const double r2 = kRotationWeight * kRotationWeight,
                   o2 = kOffDiagonalWeight * kOffDiagonalWeight;
      double* s = shape_w2.data() + kShapeDims * k;
      s[0] = s[1] = s[2] = r2 * w2;
      s[3] = w2, s[4] = o2 * w2, s[5] = w2;
      double* p = pose_w2.data() + pose_dims * k;
      // The pose PCA and fit weigh triangles as the rebuild does (rebuild_weight): their
      // least squares then approximate the rebuilt mesh's error.
      const double pw2 = rebuild_weight.empty() ? w2 : w2 * rebuild_weight[k];
      p[0] = p[1] = p[2] = r2 * pw2;
      if (pose_dims == 6) {
        p[3] = pw2, p[4] = o2 * pw2, p[5] = pw2;
      } else {  // xx, xy, yy, xz, yz, zz
        p[3] = pw2, p[4] = o2 * pw2, p[5] = pw2, p[6] = o2 * pw2, p[7] = o2 * pw2, p[8] = pw2;
      }
    }
    int offset = 0;
    for (Part& part : parts) {
      part.offset = offset;
      offset += static_cast<int>(part.basis.cols());
    }
    pose_components = offset;
    Eigen::Index rows = 0;
    for (Part& part : parts) {
      part.basis_f = part.basis.cast<float>();
      rows = std::max(rows, part.basis.rows());
    }
    part_tmp_f.resize(rows);
    y_f.resize(pose_components);
    for (CachedShape& c : cache) c.valid = false;
  }

  // Core triangles and markers from the template's geometry (see the header).
  void chooseCoreAndMarkers() {
    const Vertices& V = template_vertices;
    const double ymin = V.col(1).minCoeff(), ymax = V.col(1).maxCoeff(), H = ymax - ymin;
    const double cx = V.col(0).mean();
    core.clear();
    for (int k = 0; k < F(); ++k) {
      const Eigen::RowVector3d c =
          (V.row(triangles(k, 0)) + V.row(triangles(k, 1)) + V.row(triangles(k, 2))) / 3.0;
      if (c(1) >= ymin + 0.48 * H && c(1) <= ymin + 0.62 * H && std::abs(c(0) - cx) < 0.13) {
        core.push_back(k);
      }
    }
    if (core.empty()) {  // not a body: every triangle
      for (int k = 0; k < F(); ++k) core.push_back(k);
    }
    const int nv = static_cast<int>(V.rows());
    V.col(1).maxCoeff(&markers.head_top);
    V.col(0).maxCoeff(&markers.left_hand);
    V.col(0).minCoeff(&markers.right_hand);
    for (int side = 0; side < 2; ++side) {
      double low = std::numeric_limits<double>::infinity();
      for (int v = 0; v < nv; ++v) {
        if ((V(v, 0) > cx) == (side == 0)) low = std::min(low, V(v, 1));
      }
      int best = -1;
      for (int v = 0; v < nv; ++v) {
        if ((V(v, 0) > cx) != (side == 0) || V(v, 1) > low + 0.03) continue;
        if (best < 0 || V(v, 2) > V(best, 2)) best = v;
      }
      (side == 0 ? markers.left_foot : markers.right_foot) = best;
    }
    markers.pelvis = -1;
    const double yp = ymin + 0.55 * H;
    for (int v = 0; v < nv; ++v) {
      if (std::abs(V(v, 0) - cx) > 0.02 || std::abs(V(v, 1) - yp) > 0.02) continue;
      if (markers.pelvis < 0 || V(v, 2) > V(markers.pelvis, 2)) markers.pelvis = v;
    }
  }

  // --- per-triangle kernels ----------------------------------------------------------

  // Shape of triangle k from 6 parameters.
  void setShape(ShapeState& st, int k, const double* s) const {
    st.rel[k] = fastRotationExp(Vec3(s[0], s[1], s[2]));
    st.rot[k] = st.rel[k] * Q(k);
    st.def[k] = expSym2(s + 3);
    if (pose_dims == 9) st.none_cols[k].noalias() = Q(k).transpose() * st.rot[k].leftCols<2>() * st.def[k];
  }
  static void shapeParams(const Mat3& rel, const Mat2& def, double* s) {
    const Vec3 r = rotationLog(rel);
    s[0] = r(0), s[1] = r(1), s[2] = r(2);
    logSym2(def, s + 3);
  }

  // Pose residual of a body-frame triangle (R canonical -> body, deformation abc) against
  // shape k of `st`, into p (pose_dims). world_r / sym (optional) receive log R_p in
  // world axes and the conjugated stretch, whatever the frame.
  void extractPose(const ShapeState& st, int k, const Mat3& R, const Vec3& abc, double* p,
                   Vec3* world_r = nullptr, Mat2* sym_out = nullptr) const {
    const Mat2 M2 = sym2(abc) * safeInverse(st.def[k]);
    double c, s;
    Mat2 sym;
    polar2(M2, c, s, sym);
    const Mat3 Rp = R * rotZ(c, s) * st.rot[k].transpose();
    Vec3 r = rotationLog(Rp);
    if (world_r) *world_r = r;
    if (sym_out) *sym_out = sym;
    if (options.pose_frame == PoseFrame::kFull) r = st.rel[k].transpose() * r;
    p[0] = r(0), p[1] = r(1), p[2] = r(2);
    if (pose_dims == 6) {
      logSym2(sym, p + 3);
    } else {
      const Mat3 Qs = Q(k).transpose() * st.rel[k] * Q(k);
      logSym3(Qs * withNormal(sym) * Qs.transpose(), p + 3);
    }
  }

  // The in-plane columns of triangle k's map for pose parameters p on shape k.
  void composeMap(const ShapeState& st, int k, const double* p, Mat3& A) const {
    const Vec3 r(p[0], p[1], p[2]);
    Eigen::Matrix<double, 3, 2> cols;
    if (pose_dims == 6) {
      const Mat3 Rp = fastRotationExp(options.pose_frame == PoseFrame::kFull ? Vec3(st.rel[k] * r) : r);
      const Mat2 SD = expSym2(p + 3) * st.def[k];
      cols.noalias() = (Rp * st.rot[k].leftCols<2>()) * SD;
    } else {
      const Eigen::Matrix<double, 3, 2> ES = expSym3Times(p + 3, st.none_cols[k]);
      cols.noalias() = fastRotationExp(r) * (Q(k) * ES);
    }
    A.leftCols<2>() = cols;
    A.col(2).setZero();  // the rebuild reads the in-plane columns only
  }

  // The shape of a body-frame triangle given pose parameters p: rel (R_s Q^T), def.
  // `frame` is the model's, or kDeformationOnly for world-axis residuals (6 parameters).
  // Returns the estimate's conditioning: the smallest eigenvalue of the pose stretch
  // (errors of the estimate grow as its inverse), at most 1.
  double invertShape(int k, const Mat3& R, const Vec3& abc, const double* p, PoseFrame frame,
                     Mat3& rel, Mat2& def) const {
    double conditioning = 1;
    const Eigen::Matrix<double, 3, 2> A = R.leftCols<2>() * sym2(abc);
    const Vec3 r(p[0], p[1], p[2]);
    Mat3 Rs;
    if (frame != PoseFrame::kNone) {
      const Mat2 sym = expSym2(p + 3);
      conditioning = std::min(1.0, minStretch2(p + 3));
      if (frame == PoseFrame::kFull) {
        // A = R_s E_c Sym D_s, E_c = Q^T exp(r) Q (the pose rotation in canonical axes).
        const Mat3 Ec = Q(k).transpose() * fastRotationExp(r) * Q(k);
        Mat3 W;
        solveShapeInPlane(A.col(0), A.col(1), sym, W, def);
        Rs = W * Ec.transpose();
      } else {
        const Mat3 RpT = fastRotationExp(r).transpose();
        const Eigen::Matrix<double, 3, 2> M = RpT * A;
        solveShapeInPlane(M.col(0), M.col(1), sym, Rs, def);
      }
    } else {
      // A = R_p Q E Q^T R_s D_s: R_s D_s ~ Q E^-1 Q^T R_p^T A (E is symmetric but not in
      // general of the in-plane form, so this is the polar decomposition of an estimate).
      double neg[6];
      for (int c = 0; c < 6; ++c) neg[c] = -p[3 + c];
      const Mat3 Einv = expSym3(neg);
      // exp's smallest eigenvalue, exp(min eig L): L's eigenvalues in closed form.
      Mat3 L;
      L << p[3], p[4], p[6], p[4], p[5], p[7], p[6], p[7], p[8];
      Eigen::SelfAdjointEigenSolver<Mat3> eig;
      eig.computeDirect(L, Eigen::EigenvaluesOnly);
      conditioning = std::min(1.0, std::exp(eig.eigenvalues()(0)));
      const Eigen::Matrix<double, 3, 2> M =
          Q(k) * Einv * Q(k).transpose() * fastRotationExp(r).transpose() * A;
      Mat3 U;
      Mat2 B;
      if (!planeFrame(M.col(0), M.col(1), U, B)) {
        Rs = Q(k);
        def.setIdentity();
      } else {
        double c, s;
        polar2(B, c, s, def);
        Rs = U * rotZ(c, s);
      }
    }
    rel = Rs * Q(k).transpose();
    return conditioning;
  }

  // Body-to-world rotation: area-weighted quaternion mean over the core triangles of the
  // world rotation relative to the shape, R_world R_s^T.
  Mat3 globalRotation(const std::vector<Mat3>& Rw, const std::vector<Mat3>& Rs) const {
    QuaternionMean mean;
    for (int k : core) {
      mean.add(Eigen::Quaterniond(Mat3(Rw[k] * Rs[k].transpose())), tmpl->area[k]);
    }
    return mean.mean().toRotationMatrix();
  }

  // --- whole-mesh steps -------------------------------------------------------------

  // Per-triangle rotation matrices and deformations of a mesh into R, def.
  void meshFrames(const Vertices& mesh, std::vector<Mat3>& R, TriangleParameters& def) const {
    triangleMaps(*tmpl, mesh, mesh_maps);
    decompose(mesh_maps, mesh_rot, def);
    if (static_cast<int>(R.size()) != F()) R.resize(F());
    for (int k = 0; k < F(); ++k) R[k] = fastRotationExp(mesh_rot.row(k).transpose());
  }

  const ShapeState& shape() const { return cache[current].state; }
  const Eigen::VectorXd& shapeVector() const { return cache[current].s; }

  // Makes x the current shape. A miss replaces the least recently used entry, or with
  // `replace_current` the current one (projection's intermediate shapes must not evict
  // a body that stays in use).
  // Returns whether it computed the shape (a miss).
  bool updateShape(const Eigen::VectorXd& x, bool replace_current = false) const {
    for (int e = 0; e < 2; ++e) {
      const CachedShape& c = cache[e];
      if (c.valid && c.x.size() == x.size() && (c.x.array() == x.array()).all()) {
        current = e;
        return false;
      }
    }
    if (!replace_current && cache[current].valid) current = 1 - current;
    for (CachedShape& c : cache) {  // both sized at once: the second shape allocates nothing
      if (c.s.size() != shape_mean.size()) c.s.resize(shape_mean.size());
      if (c.x.size() != x.size()) c.x.resize(x.size());
      c.state.resize(F());
    }
    CachedShape& c = cache[current];
    c.s.noalias() = shape_basis * x;
    c.s += shape_mean;
    for (int k = 0; k < F(); ++k) setShape(c.state, k, c.s.data() + kShapeDims * k);
    c.x = x;
    c.valid = true;
    return true;
  }
  // p_vec = pose_centre + the parts' bases times y.
  void poseVector(const Eigen::VectorXd& y) const {
    if (p_vec.size() != pose_centre.size()) p_vec.resize(pose_centre.size());
    p_vec = pose_centre;
    for (const Part& part : parts) {
      const int n = static_cast<int>(part.basis.rows()), kc = static_cast<int>(part.basis.cols());
      if (part_tmp.size() < n) part_tmp.resize(n);
      part_tmp.head(n).noalias() = part.basis * y.segment(part.offset, kc);
      for (size_t i = 0; i < part.triangles.size(); ++i) {
        double* dst = p_vec.data() + pose_dims * part.triangles[i];
        const double* src = part_tmp.data() + pose_dims * i;
        for (int j = 0; j < pose_dims; ++j) dst[j] += src[j];
      }
    }
  }

  // y = the weighted least-squares fit of p_est on every part's basis.
  void fitPose(const Eigen::VectorXd& p, Eigen::VectorXd& y) const {
    if (y.size() != pose_components) y.resize(pose_components);
    for (const Part& part : parts) {
      const int n = static_cast<int>(part.basis.rows()), kc = static_cast<int>(part.basis.cols());
      if (part_tmp.size() < n) part_tmp.resize(n);
      for (size_t i = 0; i < part.triangles.size(); ++i) {
        const int base = pose_dims * part.triangles[i];
        for (int j = 0; j < pose_dims; ++j) {
          part_tmp(pose_dims * i + j) = (p(base + j) - pose_centre(base + j)) * pose_w2(base + j);
        }
      }
      // The basis is orthonormal in the weighted space: the fit is a projection.
      y.segment(part.offset, kc).noalias() = part.basis.transpose() * part_tmp.head(n);
    }
  }

  void fitShape(const Eigen::VectorXd& s, Eigen::VectorXd& x) const {
    if (resid.size() != s.size()) resid.resize(s.size());
    resid = (s - shape_mean).cwiseProduct(shape_w2);
    if (x.size() != shape_basis.cols()) x.resize(shape_basis.cols());
    x.noalias() = shape_basis.transpose() * resid;
  }

  void synthesizeBody(const Eigen::VectorXd& x, const Eigen::VectorXd& y, Vertices& out) const {
    if (x.size() != shape_basis.cols()) {
      throw Error("BilinearModel::synthesize: " + std::to_string(x.size()) +
                  " shape coefficients, the model has " + std::to_string(shape_basis.cols()));
    }
    if (y.size() != pose_components) {
      throw Error("BilinearModel::synthesize: " + std::to_string(y.size()) +
                  " pose coefficients, the model has " + std::to_string(pose_components));
    }
    updateShape(x);
    const ShapeState& st = shape();
    if (static_cast<int>(maps.size()) != F()) maps.resize(F());
    // Per part: its pose parameters (float product), then its triangles' maps while they
    // are in cache.
    y_f = y.cast<float>();
    double p[9];
    for (const Part& part : parts) {
      const Eigen::MatrixXf& basis = part.basis_f;
      const int n = static_cast<int>(basis.rows()), kc = static_cast<int>(basis.cols());
      part_tmp_f.head(n).noalias() = basis * y_f.segment(part.offset, kc);
      for (size_t i = 0; i < part.triangles.size(); ++i) {
        const int k = part.triangles[i];
        const double* centre = pose_centre.data() + pose_dims * k;
        const float* d = part_tmp_f.data() + pose_dims * i;
        for (int j = 0; j < pose_dims; ++j) p[j] = centre[j] + d[j];
        composeMap(st, k, p, maps[k]);
      }
    }
    poisson->solve(maps, out);
  }

  // The body frame of the mesh in R_world / mesh_def for the current shape: G, R_body.
  Mat3 toBody() const {
    const Mat3 G = globalRotation(R_world, shape().rot);
    if (static_cast<int>(R_body.size()) != F()) R_body.resize(F());
    for (int k = 0; k < F(); ++k) R_body[k] = G.transpose() * R_world[k];
    return G;
  }

  void poseStep(Eigen::VectorXd& y) const {
    if (p_est.size() != pose_dims * F()) p_est.resize(pose_dims * F());
    for (int k = 0; k < F(); ++k) {
      extractPose(shape(), k, R_body[k], mesh_def.row(k).transpose(), p_est.data() + pose_dims * k);
    }
    fitPose(p_est, y);
  }

  // x given y: per-triangle shape estimates, fitted on the shape basis by weighted least
  // squares. A triangle's weight is its conditioning squared (the estimate divides by
  // the pose stretch, so a crushed triangle's is unreliable) times a Cauchy weight of
  // its distance from the current shape (kRobustScale, weighted units): a few
  // triangles whose pose the PCA misses badly cannot drag x away.
  void shapeStep(const Eigen::VectorXd& y, Eigen::VectorXd& x, bool exact = true) const {
    constexpr double kRobustScale = 0.25;
    poseVector(y);
    const Eigen::VectorXd& s_now = shapeVector();
    const int n = F(), ks = static_cast<int>(shape_basis.cols());
    if (s_est.size() != kShapeDims * n) s_est.resize(kShapeDims * n);
    if (omega.size() != kShapeDims * n) omega.resize(kShapeDims * n);
    for (int k = 0; k < n; ++k) {
      Mat3 rel;
      Mat2 def;
      const double cond = invertShape(k, R_body[k], mesh_def.row(k).transpose(),
                                      p_vec.data() + pose_dims * k, options.pose_frame, rel, def);
      double* se = s_est.data() + kShapeDims * k;
      shapeParams(rel, def, se);
      double dev2 = 0;
      for (int c = 0; c < kShapeDims; ++c) {
        const double d = se[c] - s_now(kShapeDims * k + c);
        dev2 += shape_w2(kShapeDims * k + c) * d * d;
      }
      const double w = cond * cond / (1 + dev2 / (kRobustScale * kRobustScale));
      for (int c = 0; c < kShapeDims; ++c)
        omega(kShapeDims * k + c) = w * shape_w2(kShapeDims * k + c);
    }
    if (ks == 0) {
      x.resize(0);
      return;
    }
    // (B^T Omega B + eps I) x = B^T Omega (s - mean). The normal matrix (6F x Ks^2, most
    // of a projection's time) is formed only when `exact`; otherwise the last one
    // preconditions one refinement step from the current shape x,
    //   x += N^-1 B^T Omega (s - (mean + B x)),
    // whose fixed point is the same weighted solution (the weights settle in a few
    // iterations, so the projection loop converges to it as before).
    if (!exact && normal_ready && x.size() == ks) {
      resid = (s_est - s_now).cwiseProduct(omega);
      x.noalias() += normal_ldlt.solve(shape_basis.transpose() * resid);
      return;
    }
    if (weighted_basis.rows() != shape_basis.rows() || weighted_basis.cols() != ks) {
      weighted_basis.resize(shape_basis.rows(), ks);
    }
    weighted_basis = omega.asDiagonal() * shape_basis;
    Eigen::MatrixXd normal = shape_basis.transpose() * weighted_basis;
    normal.diagonal().array() += 1e-9 * std::max(1.0, normal.diagonal().maxCoeff());
    normal_ldlt.compute(normal);
    normal_ready = true;
    const Eigen::VectorXd rhs = weighted_basis.transpose() * (s_est - shape_mean);
    x = normal_ldlt.solve(rhs);
  }

  void checkMesh(const Vertices& mesh, const char* who) const {
    if (mesh.rows() != template_vertices.rows()) {
      throw Error(std::string("BilinearModel::") + who + ": mesh has " +
                  std::to_string(mesh.rows()) + " vertices, the model's topology " +
                  std::to_string(template_vertices.rows()));
    }
    if (!mesh.allFinite())
      throw Error(std::string("BilinearModel::") + who + ": mesh is not finite");
  }
};

// ------------------------------------------------------------------------------------
// Learning.

BilinearModel BilinearModel::learn(const Database& db, const BilinearOptions& options,
                                   const std::vector<int>& subjects_in,
                                   const std::function<void(const char*, int, int)>& progress) {
  options.Check();
  const DatabaseHeader& h = db.header;
  const int N = static_cast<int>(h.subjects.size());
  const int P = static_cast<int>(h.pose_names.size());
  if (static_cast<int>(db.meshes.size()) != N || static_cast<int>(h.present.size()) != N) {
    throw Error("bilinear model: the database's meshes do not match its header's subjects");
  }
  std::vector<int> train = subjects_in;
  if (train.empty()) {
    for (int j = 0; j < N; ++j) train.push_back(j);
  }
  if (train.empty()) throw Error("bilinear model: the database has no subjects");
  for (int j : train) {
    if (j < 0 || j >= N) {
      throw Error("bilinear model: subject index " + std::to_string(j) + " out of range (" +
                  std::to_string(N) + " subjects)");
    }
    int present = 0;
    for (int p = 0; p < P; ++p) present += h.present[j][p] && db.meshes[j][p].rows() > 0;
    if (present == 0) {
      throw Error("bilinear model: subject " + std::to_string(h.subjects[j].id) + " (index " +
                  std::to_string(j) + ") has no meshes");
    }
  }
  const auto has = [&](int j, int p) {
    return p >= 0 && h.present[j][p] && db.meshes[j][p].rows() > 0;
  };
  int ref = -1;
  for (int p = 0; p < P; ++p) {
    if (h.pose_names[p] == options.reference_pose) ref = p;
  }
  const bool reference = options.shape_definition == ShapeDefinition::kReferencePose;
  if (reference && ref < 0) {
    throw Error("bilinear model: the reference pose '" + options.reference_pose +
                "' is not among the database's " + std::to_string(P) + " poses");
  }
  int with_ref = 0;
  for (int j : train) with_ref += has(j, ref);
  if (reference && with_ref == 0) {
    throw Error("bilinear model: no training subject has the reference pose '" +
                options.reference_pose + "'");
  }

  BilinearModel model;
  auto& m = *model.impl_;
  m.options = options;
  m.resolution = h.resolution;
  m.triangles = h.triangles;
  m.full_vertex = h.full_vertex;
  m.bone_names = h.bone_names;
  m.pose_names = h.pose_names;
  m.pose_dims = poseDims(options.pose_frame);
  for (int j : train) m.training_subjects.push_back(h.subjects[j].id);
  const int F = static_cast<int>(h.triangles.rows());
  const int pd = m.pose_dims;

  // Template: the mean reference mesh (or the first subject's first mesh).
  if (with_ref > 0) {
    m.template_vertices = Vertices::Zero(h.vertex_count, 3);
    for (int j : train) {
      if (has(j, ref)) m.template_vertices += db.meshes[j][ref];
    }
    m.template_vertices /= with_ref;
  } else {
    for (int p = 0; p < P && m.template_vertices.rows() == 0; ++p) {
      if (has(train[0], p)) m.template_vertices = db.meshes[train[0]][p];
    }
  }
  m.template_vertices.rowwise() -= m.template_vertices.colwise().mean();
  m.tmpl = std::make_unique<TriangleTemplate>(m.template_vertices, m.triangles);
  m.chooseCoreAndMarkers();
  // Weights and the Poisson factor (parts are not known yet; buildDerived runs again).
  m.buildDerived();

  // Samples: every present pair of the training subjects, subject-major.
  struct Sample {
    int subject;  // index into train
    int pose;
  };
  std::vector<Sample> samples;
  for (int t = 0; t < static_cast<int>(train.size()); ++t) {
    for (int p = 0; p < P; ++p) {
      if (has(train[t], p)) samples.push_back({t, p});
    }
  }
  const int n = static_cast<int>(samples.size());
  const int T = static_cast<int>(train.size());
  if (n < 2) throw Error("bilinear model: at least two meshes are needed to learn");

  std::vector<Impl::ShapeState> shapes(T);
  std::vector<Mat3> Rw;
  TriangleParameters def;
  Impl::ShapeState template_shape;
  template_shape.resize(F);
  for (int k = 0; k < F; ++k) {
    template_shape.rel[k].setIdentity();
    template_shape.rot[k] = m.Q(k);
    template_shape.def[k].setIdentity();
  }
  const auto bodyFrames = [&](const Impl::ShapeState& st, std::vector<Mat3>& R) {
    const Mat3 G = m.globalRotation(R, st.rot);
    for (int k = 0; k < F; ++k) R[k] = G.transpose() * R[k];
  };

  // Shapes.
  std::vector<bool> shape_known(T, false);
  int done = 0;
  for (int t = 0; t < T; ++t) {
    const int j = train[t];
    Impl::ShapeState& st = shapes[t];
    st.resize(F);
    if (reference) {
      if (!has(j, ref)) continue;
      m.meshFrames(db.meshes[j][ref], Rw, def);
      for (int k = 0; k < F; ++k) {
        st.rel[k] = Rw[k] * m.Q(k).transpose();
        st.rot[k] = Rw[k];
        st.def[k] = sym2(def.row(k));
      }
    } else {
      // The seed's mean over the subject's body-frame meshes (brought to the body frame
      // against the template, the shape being what is sought).
      std::vector<QuaternionMean> rot_mean(F);
      std::vector<Mat2> def_sum(F, Mat2::Zero());
      int count = 0;
      for (int p = 0; p < P; ++p) {
        if (!has(j, p)) continue;
        m.meshFrames(db.meshes[j][p], Rw, def);
        bodyFrames(template_shape, Rw);
        for (int k = 0; k < F; ++k) {
          rot_mean[k].add(Eigen::Quaterniond(Mat3(Rw[k] * m.Q(k).transpose())));
          def_sum[k] += sym2(def.row(k));
        }
        ++count;
      }
      for (int k = 0; k < F; ++k) {
        st.rel[k] = rot_mean[k].mean().toRotationMatrix();
        st.rot[k] = st.rel[k] * m.Q(k);
        st.def[k] = def_sum[k] / count;
      }
    }
    shape_known[t] = true;
    if (progress) progress("shapes", ++done, T);
  }

  // Pose residuals into X (n x pd F, unweighted, float), with per-pose means of the
  // world-axis residuals of the subjects whose shapes are known (for the robust
  // estimate of the others).
  Eigen::MatrixXf X(n, static_cast<Eigen::Index>(pd) * F);
  Eigen::MatrixXd pose_sum;
  std::vector<int> pose_count(P, 0);
  const bool need_estimate =
      std::find(shape_known.begin(), shape_known.end(), false) != shape_known.end();
  if (need_estimate) pose_sum = Eigen::MatrixXd::Zero(P, 6 * F);
  std::vector<double> p(pd);
  const auto residualRow = [&](int row, bool accumulate) {
    const Sample& s = samples[row];
    const Impl::ShapeState& st = shapes[s.subject];
    m.meshFrames(db.meshes[train[s.subject]][s.pose], Rw, def);
    bodyFrames(st, Rw);
    for (int k = 0; k < F; ++k) {
      Vec3 wr;
      Mat2 sym;
      m.extractPose(st, k, Rw[k], def.row(k).transpose(), p.data(), &wr, &sym);
      for (int c = 0; c < pd; ++c) X(row, pd * k + c) = static_cast<float>(p[c]);
      if (accumulate) {
        pose_sum(s.pose, 6 * k + 0) += wr(0);
        pose_sum(s.pose, 6 * k + 1) += wr(1);
        pose_sum(s.pose, 6 * k + 2) += wr(2);
        double l[3];
        logSym2(sym, l);
        pose_sum(s.pose, 6 * k + 3) += l[0];
        pose_sum(s.pose, 6 * k + 4) += l[1];
        pose_sum(s.pose, 6 * k + 5) += l[2];
      }
    }
    if (accumulate) ++pose_count[s.pose];
  };
  done = 0;
  for (int row = 0; row < n; ++row) {
    if (!shape_known[samples[row].subject]) continue;
    residualRow(row, need_estimate);
    if (progress) progress("poses", ++done, n);
  }

  // Robust shape estimate for subjects without the reference pose. With at least two
  // complete subjects: a model learned from them alone (same options) projects each of
  // the subject's meshes; the exact per-triangle shape for that mesh's own fitted pose
  // (the x-step's estimate, with its weights) is averaged over the subject's meshes,
  // rotations by weighted quaternion averaging, log-stretches arithmetically. Otherwise
  // each mesh's pose is taken as the mean residual of that pose over the complete
  // subjects (identity when none has it), undone by the same exact inverse.
  if (need_estimate) {
    const std::vector<bool> had_reference = shape_known;
    std::vector<int> complete;
    for (int t = 0; t < T; ++t) {
      if (had_reference[t]) complete.push_back(train[t]);
    }
    std::unique_ptr<BilinearModel> first;
    if (complete.size() >= 2) {
      first = std::make_unique<BilinearModel>(learn(db, options, complete));
    }
    for (int t = 0; t < T; ++t) {
      if (shape_known[t]) continue;
      const int j = train[t];
      Impl::ShapeState guess = template_shape;
      std::vector<QuaternionMean> rot_mean(F);
      std::vector<Vec3> log_sum(F, Vec3::Zero());
      std::vector<double> weight_sum(F, 0.0);
      if (first) {
        const Impl& f = *first->impl_;
        for (int pz = 0; pz < P; ++pz) {
          if (!has(j, pz)) continue;
          ShapeCoefficients x;
          PoseCoefficients y;
          first->project(db.meshes[j][pz], x, y);
          Eigen::VectorXd x_again;
          f.shapeStep(y.y, x_again);  // s_est and omega for the final y
          for (int k = 0; k < F; ++k) {
            const double* se = f.s_est.data() + kShapeDims * k;
            const double w =
                f.omega(kShapeDims * k + 3) / std::max(1e-300, f.shape_w2(kShapeDims * k + 3));
            rot_mean[k].addLog(Vec3(se[0], se[1], se[2]), w);
            log_sum[k] += w * Vec3(se[3], se[4], se[5]);
            weight_sum[k] += w;
          }
        }
      } else {
        for (int round = 0; round < 2; ++round) {
          rot_mean.assign(F, QuaternionMean());
          log_sum.assign(F, Vec3::Zero());
          weight_sum.assign(F, 0.0);
          for (int pz = 0; pz < P; ++pz) {
            if (!has(j, pz)) continue;
            m.meshFrames(db.meshes[j][pz], Rw, def);
            bodyFrames(guess, Rw);
            for (int k = 0; k < F; ++k) {
              double mp[6] = {0, 0, 0, 0, 0, 0};
              if (pose_count[pz] > 0) {
                for (int c = 0; c < 6; ++c) mp[c] = pose_sum(pz, 6 * k + c) / pose_count[pz];
              }
              Mat3 rel;
              Mat2 d;
              const double cond = m.invertShape(k, Rw[k], def.row(k).transpose(), mp,
                                                PoseFrame::kDeformationOnly, rel, d);
              double l[3];
              logSym2(d, l);
              rot_mean[k].add(Eigen::Quaterniond(rel), cond * cond);
              log_sum[k] += cond * cond * Vec3(l[0], l[1], l[2]);
              weight_sum[k] += cond * cond;
            }
          }
          for (int k = 0; k < F; ++k) {
            guess.rel[k] = rot_mean[k].mean().toRotationMatrix();
            guess.rot[k] = guess.rel[k] * m.Q(k);
            const Vec3 l = log_sum[k] / std::max(1e-300, weight_sum[k]);
            guess.def[k] = expSym2(l.data());
          }
        }
      }
      for (int k = 0; k < F; ++k) {
        guess.rel[k] = rot_mean[k].mean().toRotationMatrix();
        guess.rot[k] = guess.rel[k] * m.Q(k);
        const Vec3 l = log_sum[k] / std::max(1e-300, weight_sum[k]);
        guess.def[k] = expSym2(l.data());
      }
      shapes[t] = guess;
      shape_known[t] = true;
    }
    for (int row = 0; row < n; ++row) {
      if (!had_reference[samples[row].subject]) {
        residualRow(row, false);
        if (progress) progress("poses", ++done, n);
      }
    }
  }

  // Pose centre: the mean reference-pose residual (identity for kReferencePose).
  m.pose_centre = Eigen::VectorXd::Zero(pd * F);
  {
    int count = 0;
    for (int row = 0; row < n; ++row) {
      if (samples[row].pose != ref) continue;
      m.pose_centre += X.row(row).transpose().cast<double>();
      ++count;
    }
    if (reference || count == 0) {
      // Exactly the identity residual (kReferencePose), or the mean of all samples when
      // the database has no reference pose.
      if (reference) {
        m.pose_centre.setZero();  // log R = 0, log-stretch 0
      } else {
        m.pose_centre = X.colwise().sum().transpose().cast<double>() / n;
      }
    } else {
      m.pose_centre /= count;
    }
  }

  // Rebuild weights (BilinearOptions::rebuild_rigidity): s_k, the mean over the samples
  // of the Frobenius norm of triangle k's pose log-stretch (off-diagonals twice).
  m.rebuild_weight.clear();
  if (options.rebuild_rigidity > 0) {
    std::vector<double> stretch(F);
    Eigen::ArrayXf square(n);
    const int stretch_dims = pd - 3;
    for (int k = 0; k < F; ++k) {
      square.setZero();
      for (int c = 0; c < stretch_dims; ++c) {
        const int col = pd * k + 3 + c;
        // 2x2: xx, xy, yy; 3x3: xx, xy, yy, xz, yz, zz.
        const bool off_diagonal = c == 1 || c == 3 || c == 4;
        square += (off_diagonal ? 2.0f : 1.0f) *
                  (X.col(col).array() - static_cast<float>(m.pose_centre(col))).square();
      }
      stretch[k] = square.sqrt().cast<double>().mean();
    }
    std::vector<double> sorted = stretch;
    std::nth_element(sorted.begin(), sorted.begin() + F / 2, sorted.end());
    const double scale = options.rebuild_rigidity * sorted[F / 2];
    if (scale > 0) {
      m.rebuild_weight.resize(F);
      for (int k = 0; k < F; ++k) {
        const double r = stretch[k] / scale;
        m.rebuild_weight[k] = 1 / (1 + r * r);
      }
      m.poisson.reset();
      m.buildDerived();  // the Poisson factor and the pose PCA's weights with them
    }
  }

  // Parts.
  m.triangle_part.assign(F, 0);
  int part_count = 1;
  if (options.pose_space == PoseSpace::kPartPca) {
    if (progress) progress("parts", 0, 1);
    const int ns = std::min(n, kFeatureSamples);
    Eigen::MatrixXf features(F, 3 * ns + 3);
    for (int i = 0; i < ns; ++i) {
      const int row = static_cast<int>((static_cast<int64_t>(i) * n) / ns);
      for (int k = 0; k < F; ++k) {
        for (int c = 0; c < 3; ++c) features(k, 3 * i + c) = X(row, pd * k + c);
      }
    }
    // Template position, so that parts are compact: squared feature distances are ns times
    // (mean squared log-rotation difference + (position_weight * metres)^2).
    const double posw = options.part_position_weight;
    for (int k = 0; k < F; ++k) {
      const Eigen::RowVector3d c =
          (m.template_vertices.row(m.triangles(k, 0)) + m.template_vertices.row(m.triangles(k, 1)) +
           m.template_vertices.row(m.triangles(k, 2))) /
          3.0;
      for (int j = 0; j < 3; ++j)
        features(k, 3 * ns + j) = static_cast<float>(c(j) * posw * std::sqrt(ns));
    }
    PartOptions po;
    po.parts = std::min(options.parts, F);
    po.seed = options.seed;
    m.triangle_part = clusterTriangles(features, m.triangles, po);
    part_count = *std::max_element(m.triangle_part.begin(), m.triangle_part.end()) + 1;
    if (progress) progress("parts", 1, 1);
  }
  m.parts.assign(part_count, {});
  for (int k = 0; k < F; ++k) m.parts[m.triangle_part[k]].triangles.push_back(k);

  // Shape PCA over the subjects, centred on their mean; each subject's coefficients.
  PcaOptions pca;
  pca.seed = options.seed;
  {
    Eigen::MatrixXd S(T, kShapeDims * F);
    Eigen::VectorXd row(kShapeDims * F);
    for (int t = 0; t < T; ++t) {
      for (int k = 0; k < F; ++k) {
        Impl::shapeParams(shapes[t].rel[k], shapes[t].def[k], row.data() + kShapeDims * k);
      }
      S.row(t) = row.transpose();
    }
    m.shape_mean = S.colwise().mean().transpose();
    const Eigen::VectorXd w = m.shape_w2.cwiseSqrt();
    const Eigen::MatrixXd Sw = (S.rowwise() - m.shape_mean.transpose()) * w.asDiagonal();
    pca.components = options.shape_components;
    const PcaResult r = principalComponents(Sw, pca);
    m.shape_basis = w.cwiseInverse().asDiagonal() * r.basis;
    m.shape_variances = r.variances;
    m.shape_total_variance = r.total_variance;
    // The measurement regressor, on the subjects' exact coefficients.
    const Eigen::MatrixXd coefficients = Sw * r.basis;
    std::vector<int> rows;
    std::vector<BodyMeasurements> truth;
    for (int t = 0; t < T; ++t) {
      BodyMeasurements b;
      if (parseMeasurements(h.subjects[train[t]].measurements_json, b)) {
        rows.push_back(t);
        truth.push_back(b);
      }
    }
    if (rows.size() >= 2 && r.components() > 0) {
      Eigen::MatrixXd Xm(rows.size(), r.components());
      for (size_t i = 0; i < rows.size(); ++i) Xm.row(i) = coefficients.row(rows[i]);
      m.measurements = MeasurementRegressor::fit(Xm, truth);
    }
  }
  // Pose PCA, per part (global: the one part of all triangles).
  for (int q = 0; q < part_count; ++q) {
    Impl::Part& part = m.parts[q];
    const int d = pd * static_cast<int>(part.triangles.size());
    pca.components = options.pose_space == PoseSpace::kGlobalPca ? options.pose_components
                                                                 : options.components_per_part;
    Eigen::VectorXd w(d);  // weights of the part's parameters
    for (size_t i = 0; i < part.triangles.size(); ++i) {
      for (int c = 0; c < pd; ++c) w(pd * i + c) = std::sqrt(m.pose_w2(pd * part.triangles[i] + c));
    }
    PcaResult fit;
    if (part_count == 1) {
      // All triangles in order: weigh and centre X in place, in float.
      for (int col = 0; col < d; ++col) {
        const float c = static_cast<float>(m.pose_centre(col)), wc = static_cast<float>(w(col));
        X.col(col) = (X.col(col).array() - c) * wc;
      }
      fit = principalComponents(X, pca);
    } else {
      Eigen::MatrixXd Xp(n, d);
      for (size_t i = 0; i < part.triangles.size(); ++i) {
        for (int c = 0; c < pd; ++c) {
          const int col = pd * part.triangles[i] + c;
          Xp.col(pd * i + c) =
              (X.col(col).cast<double>().array() - m.pose_centre(col)) * w(pd * i + c);
        }
      }
      fit = principalComponents(Xp, pca);
    }
    part.basis = w.cwiseInverse().asDiagonal() * fit.basis;
    part.variances = fit.variances;
    part.total_variance = fit.total_variance;
    if (progress) progress("pca", q + 1, part_count + 1);
  }
  X.resize(0, 0);
  m.buildDerived();
  if (progress) progress("pca", part_count + 1, part_count + 1);
  return model;
}

// ------------------------------------------------------------------------------------
// Synthesis and projection.

void BilinearModel::synthesize(const ShapeCoefficients& x, const PoseCoefficients& y,
                               Vertices& out) const {
  impl_->synthesizeBody(x.x, y.y, out);
}

void BilinearModel::synthesize(const ShapeCoefficients& x, const PoseCoefficients& y,
                               const Eigen::Isometry3d& body_to_world, Vertices& out) const {
  impl_->synthesizeBody(x.x, y.y, out);
  const Mat3 R = body_to_world.linear();
  const Vec3 t = body_to_world.translation();
  for (Eigen::Index i = 0; i < out.rows(); ++i) {
    const Vec3 v = out.row(i).transpose();
    out.row(i) = (R * v + t).transpose();
  }
}

int BilinearModel::project(const Vertices& mesh, ShapeCoefficients& x, PoseCoefficients& y,
                           Eigen::Isometry3d* body_to_world, int max_iterations,
                           double tolerance) const {
  const Impl& m = *impl_;
  m.checkMesh(mesh, "project");
  m.meshFrames(mesh, m.R_world, m.mesh_def);
  x.x = Eigen::VectorXd::Zero(m.shape_basis.cols());
  y.y = Eigen::VectorXd::Zero(m.pose_components);
  bool scratch = m.updateShape(x.x);  // the intermediate shapes then share one entry
  int it = 0;
  Mat3 G = Mat3::Identity();
  for (it = 1; it <= std::max(1, max_iterations); ++it) {
    m.x_prev = x.x;
    m.y_prev = y.y;
    G = m.toBody();
    m.poseStep(y.y);
    m.shapeStep(y.y, x.x, /*exact=*/(it & (it - 1)) == 0);  // iterations 1, 2, 4, 8, ...
    scratch = m.updateShape(x.x, scratch) || scratch;
    double change = 0;
    if (x.x.size()) change = std::max(change, (x.x - m.x_prev).cwiseAbs().maxCoeff());
    if (y.y.size()) change = std::max(change, (y.y - m.y_prev).cwiseAbs().maxCoeff());
    if (change < tolerance) break;
  }
  it = std::min(it, std::max(1, max_iterations));
  // y and G exactly for the final x.
  G = m.toBody();
  m.poseStep(y.y);
  if (body_to_world) {
    body_to_world->setIdentity();
    body_to_world->linear() = G;
    body_to_world->translation() = mesh.colwise().mean().transpose();
  }
  return it;
}

void BilinearModel::projectPose(const Vertices& mesh, const ShapeCoefficients& x,
                                PoseCoefficients& y, Eigen::Isometry3d* body_to_world) const {
  const Impl& m = *impl_;
  m.checkMesh(mesh, "projectPose");
  if (x.x.size() != m.shape_basis.cols()) {
    throw Error("BilinearModel::projectPose: " + std::to_string(x.x.size()) +
                " shape coefficients, the model has " + std::to_string(m.shape_basis.cols()));
  }
  m.meshFrames(mesh, m.R_world, m.mesh_def);
  m.updateShape(x.x);
  const Mat3 G = m.toBody();
  m.poseStep(y.y);
  if (body_to_world) {
    body_to_world->setIdentity();
    body_to_world->linear() = G;
    body_to_world->translation() = mesh.colwise().mean().transpose();
  }
}

void BilinearModel::projectShape(const Vertices& mesh, const PoseCoefficients& y,
                                 ShapeCoefficients& x, Eigen::Isometry3d* body_to_world) const {
  const Impl& m = *impl_;
  m.checkMesh(mesh, "projectShape");
  if (y.y.size() != m.pose_components) {
    throw Error("BilinearModel::projectShape: " + std::to_string(y.y.size()) +
                " pose coefficients, the model has " + std::to_string(m.pose_components));
  }
  m.meshFrames(mesh, m.R_world, m.mesh_def);
  x.x = Eigen::VectorXd::Zero(m.shape_basis.cols());
  bool scratch = m.updateShape(x.x);
  Mat3 G = Mat3::Identity();
  for (int it = 0; it < 30; ++it) {
    m.x_prev = x.x;
    G = m.toBody();
    m.shapeStep(y.y, x.x, /*exact=*/((it + 1) & it) == 0);  // iterations 1, 2, 4, 8, ...
    scratch = m.updateShape(x.x, scratch) || scratch;
    if (x.x.size() == 0 || (x.x - m.x_prev).cwiseAbs().maxCoeff() < 1e-7) break;
  }
  G = m.toBody();
  if (body_to_world) {
    body_to_world->setIdentity();
    body_to_world->linear() = G;
    body_to_world->translation() = mesh.colwise().mean().transpose();
  }
}

PoseCoefficients BilinearModel::restPose() const {
  return {Eigen::VectorXd::Zero(impl_->pose_components)};
}
ShapeCoefficients BilinearModel::meanShape() const {
  return {Eigen::VectorXd::Zero(impl_->shape_basis.cols())};
}

const BilinearOptions& BilinearModel::options() const { return impl_->options; }
const Triangles& BilinearModel::triangles() const { return impl_->triangles; }
int BilinearModel::vertexCount() const { return static_cast<int>(impl_->template_vertices.rows()); }
int BilinearModel::triangleCount() const { return impl_->F(); }
const Vertices& BilinearModel::templateVertices() const { return impl_->template_vertices; }
const std::vector<int>& BilinearModel::fullVertex() const { return impl_->full_vertex; }
const std::vector<int>& BilinearModel::triangleParts() const { return impl_->triangle_part; }
const std::vector<double>& BilinearModel::rebuildWeights() const { return impl_->rebuild_weight; }
int BilinearModel::partCount() const { return static_cast<int>(impl_->parts.size()); }
int BilinearModel::shapeComponentCount() const {
  return static_cast<int>(impl_->shape_basis.cols());
}
int BilinearModel::poseComponentCount() const { return impl_->pose_components; }
const std::vector<int>& BilinearModel::coreTriangles() const { return impl_->core; }
const ModelMarkers& BilinearModel::markers() const { return impl_->markers; }
const std::vector<std::string>& BilinearModel::boneNames() const { return impl_->bone_names; }
const std::vector<std::string>& BilinearModel::poseNames() const { return impl_->pose_names; }
const std::vector<int>& BilinearModel::trainingSubjects() const { return impl_->training_subjects; }

double BilinearModel::shapeExplainedVariance() const {
  const Impl& m = *impl_;
  return m.shape_total_variance > 0 ? m.shape_variances.sum() / m.shape_total_variance : 1.0;
}
bool BilinearModel::hasMeasurementRegressor() const { return !impl_->measurements.empty(); }
BodyMeasurements BilinearModel::predictMeasurements(const ShapeCoefficients& x) const {
  if (impl_->measurements.empty()) {
    throw Error("BilinearModel::predictMeasurements: the model has no measurement regressor");
  }
  if (x.x.size() != impl_->measurements.inputSize()) {
    throw Error("BilinearModel::predictMeasurements: " + std::to_string(x.x.size()) +
                " shape coefficients, the model has " +
                std::to_string(impl_->measurements.inputSize()));
  }
  return impl_->measurements.predict(x.x);
}

double BilinearModel::poseExplainedVariance() const {
  double held = 0, total = 0;
  for (const auto& part : impl_->parts) {
    held += part.variances.sum();
    total += part.total_variance;
  }
  return total > 0 ? held / total : 1.0;
}

// ------------------------------------------------------------------------------------
// File format (see the header).

void BilinearModel::save(const std::filesystem::path& file) const {
  const Impl& m = *impl_;
  json header;
  const BilinearOptions& o = m.options;
  header["options"] = {{"shape_definition", shapeDefinitionName(o.shape_definition)},
                       {"pose_frame", poseFrameName(o.pose_frame)},
                       {"pose_space", poseSpaceName(o.pose_space)},
                       {"shape_components", o.shape_components},
                       {"pose_components", o.pose_components},
                       {"parts", o.parts},
                       {"components_per_part", o.components_per_part},
                       {"part_position_weight", o.part_position_weight},
                       {"reference_pose", o.reference_pose},
                       {"rebuild_rigidity", o.rebuild_rigidity},
                       {"seed", o.seed}};
  header["resolution"] = m.resolution;
  header["vertex_count"] = m.template_vertices.rows();
  header["triangle_count"] = m.F();
  header["core_triangle_count"] = m.core.size();
  header["pose_dims"] = m.pose_dims;
  header["shape_components"] = m.shape_basis.cols();
  header["part_count"] = m.parts.size();
  std::vector<int> part_components, part_triangles;
  std::vector<double> part_total;
  for (const auto& part : m.parts) {
    part_components.push_back(static_cast<int>(part.basis.cols()));
    part_triangles.push_back(static_cast<int>(part.triangles.size()));
    part_total.push_back(part.total_variance);
  }
  header["part_components"] = part_components;
  header["part_triangles"] = part_triangles;
  header["part_total_variance"] = part_total;
  header["shape_total_variance"] = m.shape_total_variance;
  header["rebuild_weights"] = !m.rebuild_weight.empty();

  header["bone_names"] = m.bone_names;
  header["pose_names"] = m.pose_names;
  header["training_subjects"] = m.training_subjects;
  header["markers"] = {{"head_top", m.markers.head_top},     {"left_hand", m.markers.left_hand},
                       {"right_hand", m.markers.right_hand}, {"left_foot", m.markers.left_foot},
                       {"right_foot", m.markers.right_foot}, {"pelvis", m.markers.pelvis}};
  header["measurement_regressor"] = m.measurements.toJson();
  const std::string text = header.dump();

  ByteWriter w;
  w.putArray(kMagic, 8);
  w.put<uint32_t>(kModelVersion);
  w.put<uint32_t>(static_cast<uint32_t>(text.size()));
  w.putBytes(text);
  const int V = static_cast<int>(m.template_vertices.rows()), F = m.F();
  w.putArray(m.template_vertices.data(), static_cast<size_t>(V) * 3);  // row-major
  w.putArray(m.triangles.data(), static_cast<size_t>(F) * 3);
  std::vector<int32_t> full(V, -1);
  for (int v = 0; v < V && v < static_cast<int>(m.full_vertex.size()); ++v)
    full[v] = m.full_vertex[v];
  w.putArray(full.data(), full.size());
  w.putArray(m.triangle_part.data(), m.triangle_part.size());
  w.putArray(m.core.data(), m.core.size());
  w.putArray(m.shape_mean.data(), m.shape_mean.size());
  w.putArray(m.shape_basis.data(), m.shape_basis.size());  // column-major
  w.putArray(m.shape_variances.data(), m.shape_variances.size());
  w.putArray(m.pose_centre.data(), m.pose_centre.size());
  for (const auto& part : m.parts) {
    w.putArray(part.basis.data(), part.basis.size());
    w.putArray(part.variances.data(), part.variances.size());
  }
  w.putArray(m.rebuild_weight.data(), m.rebuild_weight.size());
  const uint64_t hash = fnv1a(w.buffer().data(), w.buffer().size());
  w.put<uint64_t>(hash);

  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  if (!out) throw Error("model file " + file.string() + ": cannot open for writing");
  out.write(w.buffer().data(), static_cast<std::streamsize>(w.buffer().size()));
  out.close();
  if (!out) throw Error("model file " + file.string() + ": write failed");
}

BilinearModel BilinearModel::load(const std::filesystem::path& file) {
  const std::string what = "model file " + file.string();
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error(what + ": cannot open");
  const std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ByteReader r(data, what);
  const std::string magic = r.getBytes(8, "magic");
  if (magic != std::string(kMagic, 8)) {
    throw Error(what + ": not an embody model (magic is not EMBODYMD)");
  }
  const uint32_t version = r.get<uint32_t>("version");
  if (version != kModelVersion) {
    throw Error(what + ": version " + std::to_string(version) + ", this build reads version " +
                std::to_string(kModelVersion));
  }
  const uint32_t header_bytes = r.get<uint32_t>("header size");
  const std::string text = r.getBytes(header_bytes, "JSON header");
  json header;
  try {
    header = json::parse(text);
  } catch (const std::exception& e) {
    throw Error(what + ": bad JSON header: " + e.what());
  }

  BilinearModel model;
  auto& m = *model.impl_;
  int V = 0, F = 0, C = 0, Ks = 0, K = 0;
  std::vector<int> part_components, part_triangles;
  std::vector<double> part_total;
  bool rebuild_weights = false;
  try {
    const json& o = header.at("options");
    BilinearOptions& opt = m.options;
    opt.shape_definition =
        enumFromName<ShapeDefinition>(o.at("shape_definition").get<std::string>(),
                                      {ShapeDefinition::kSeedMean, ShapeDefinition::kReferencePose},
                                      shapeDefinitionName, what + ": options.shape_definition");
    opt.pose_frame =
        enumFromName<PoseFrame>(o.at("pose_frame").get<std::string>(),
                                {PoseFrame::kFull, PoseFrame::kDeformationOnly, PoseFrame::kNone},
                                poseFrameName, what + ": options.pose_frame");
    opt.pose_space = enumFromName<PoseSpace>(o.at("pose_space").get<std::string>(),
                                             {PoseSpace::kGlobalPca, PoseSpace::kPartPca},
                                             poseSpaceName, what + ": options.pose_space");
    opt.shape_components = o.at("shape_components").get<int>();
    opt.pose_components = o.at("pose_components").get<int>();
    opt.parts = o.at("parts").get<int>();
    opt.components_per_part = o.at("components_per_part").get<int>();
    opt.part_position_weight = o.at("part_position_weight").get<double>();
    opt.reference_pose = o.at("reference_pose").get<std::string>();
    opt.rebuild_rigidity = o.at("rebuild_rigidity").get<double>();
    opt.seed = o.at("seed").get<uint64_t>();
    m.resolution = header.at("resolution").get<std::string>();
    m.bone_names = header.at("bone_names").get<std::vector<std::string>>();
    m.pose_names = header.at("pose_names").get<std::vector<std::string>>();
    m.training_subjects = header.at("training_subjects").get<std::vector<int>>();
    const json& mk = header.at("markers");
    m.markers = {mk.at("head_top").get<int>(),   mk.at("left_hand").get<int>(),
                 mk.at("right_hand").get<int>(), mk.at("left_foot").get<int>(),
                 mk.at("right_foot").get<int>(), mk.at("pelvis").get<int>()};
    V = header.at("vertex_count").get<int>();
    F = header.at("triangle_count").get<int>();
    C = header.at("core_triangle_count").get<int>();
    m.pose_dims = header.at("pose_dims").get<int>();
    Ks = header.at("shape_components").get<int>();
    K = header.at("part_count").get<int>();
    part_components = header.at("part_components").get<std::vector<int>>();
    part_triangles = header.at("part_triangles").get<std::vector<int>>();
    part_total = header.at("part_total_variance").get<std::vector<double>>();
    m.shape_total_variance = header.at("shape_total_variance").get<double>();
    rebuild_weights = header.at("rebuild_weights").get<bool>();
    if (header.contains("measurement_regressor")) {
      try {
        m.measurements = MeasurementRegressor::fromJson(header.at("measurement_regressor"));
      } catch (const Error& e) {
        throw Error(what + ": measurement_regressor: " + e.what());
      }
    }
  } catch (const json::exception& e) {
    throw Error(what + ": header field: " + e.what());
  }
  if (!m.measurements.empty() && m.measurements.inputSize() != Ks) {
    throw Error(what + ": the measurement regressor takes " +
                std::to_string(m.measurements.inputSize()) + " coefficients, the model has " +
                std::to_string(Ks));
  }
  if (V <= 0 || F <= 0 || C <= 0 || C > F || Ks < 0 || K <= 0 ||
      static_cast<int>(part_components.size()) != K ||
      static_cast<int>(part_triangles.size()) != K || static_cast<int>(part_total.size()) != K ||
      m.pose_dims != poseDims(m.options.pose_frame)) {
    throw Error(what + ": inconsistent header (counts or pose_dims)");
  }
  // The size the header implies, then the hash: a short file is "truncated", a wrong
  // byte "corrupt", before any field is read.
  uint64_t expected = r.pos();
  expected += 8ull * 3 * V + 4ull * 3 * F + 4ull * V + 4ull * F + 4ull * C;
  expected += 8ull * kShapeDims * F * (1 + static_cast<uint64_t>(Ks)) + 8ull * Ks;
  expected += 8ull * m.pose_dims * F;
  int64_t triangle_sum = 0;
  for (int q = 0; q < K; ++q) {
    if (part_components[q] < 0 || part_triangles[q] <= 0) {
      throw Error(what + ": inconsistent header (part " + std::to_string(q) + ")");
    }
    triangle_sum += part_triangles[q];
    expected +=
        8ull * (static_cast<uint64_t>(m.pose_dims) * part_triangles[q] + 1) * part_components[q];
  }
  if (rebuild_weights) expected += 8ull * F;
  expected += 8;  // the hash
  if (triangle_sum != F) throw Error(what + ": inconsistent header (part sizes)");
  if (data.size() < expected) {
    throw Error(what + ": truncated (" + std::to_string(data.size()) + " bytes, the header needs " +
                std::to_string(expected) + ")");
  }
  if (data.size() > expected) {
    throw Error(what + ": " + std::to_string(data.size() - expected) +
                " unexpected bytes after the model");
  }
  {
    uint64_t stored;
    std::memcpy(&stored, data.data() + data.size() - 8, 8);
    if (fnv1a(data.data(), data.size() - 8) != stored) {
      throw Error(what + ": corrupt (content hash mismatch)");
    }
  }
  m.template_vertices.resize(V, 3);
  r.getArray(m.template_vertices.data(), static_cast<size_t>(V) * 3, "template vertices");
  m.triangles.resize(F, 3);
  r.getArray(m.triangles.data(), static_cast<size_t>(F) * 3, "triangles");
  m.full_vertex.resize(V);
  r.getArray(m.full_vertex.data(), V, "full_vertex");
  m.triangle_part.resize(F);
  r.getArray(m.triangle_part.data(), F, "triangle parts");
  m.core.resize(C);
  r.getArray(m.core.data(), C, "core triangles");
  m.shape_mean.resize(kShapeDims * F);
  r.getArray(m.shape_mean.data(), m.shape_mean.size(), "shape mean");
  m.shape_basis.resize(kShapeDims * F, Ks);
  r.getArray(m.shape_basis.data(), m.shape_basis.size(), "shape basis");
  m.shape_variances.resize(Ks);
  r.getArray(m.shape_variances.data(), Ks, "shape variances");
  m.pose_centre.resize(static_cast<Eigen::Index>(m.pose_dims) * F);
  r.getArray(m.pose_centre.data(), m.pose_centre.size(), "pose centre");
  m.parts.assign(K, {});
  for (int k = 0; k < F; ++k) {
    if (m.triangles.row(k).minCoeff() < 0 || m.triangles.row(k).maxCoeff() >= V) {
      throw Error(what + ": triangle " + std::to_string(k) + " has a vertex index out of range");
    }
    if (m.triangle_part[k] < 0 || m.triangle_part[k] >= K) {
      throw Error(what + ": triangle " + std::to_string(k) + " has a part out of range");
    }
    m.parts[m.triangle_part[k]].triangles.push_back(k);
  }
  for (int c : m.core) {
    if (c < 0 || c >= F) throw Error(what + ": a core triangle is out of range");
  }
  for (int q = 0; q < K; ++q) {
    auto& part = m.parts[q];
    if (static_cast<int>(part.triangles.size()) != part_triangles[q]) {
      throw Error(what + ": part " + std::to_string(q) + " has " +
                  std::to_string(part.triangles.size()) + " triangles, the header says " +
                  std::to_string(part_triangles[q]));
    }
    part.basis.resize(m.pose_dims * static_cast<Eigen::Index>(part.triangles.size()),
                      part_components[q]);
    r.getArray(part.basis.data(), part.basis.size(), "pose basis");
    part.variances.resize(part_components[q]);
    r.getArray(part.variances.data(), part_components[q], "pose variances");
    part.total_variance = part_total[q];
  }
  if (rebuild_weights) {
    m.rebuild_weight.resize(F);
    r.getArray(m.rebuild_weight.data(), F, "rebuild weights");
  }
  if (r.pos() + 8 != data.size()) {
    throw Error(what + ": " + std::to_string(data.size() - r.pos() - 8) +
                " unexpected bytes before the hash");
  }
  for (int mv : {m.markers.head_top, m.markers.left_hand, m.markers.right_hand, m.markers.left_foot,
                 m.markers.right_foot, m.markers.pelvis}) {
    if (mv < -1 || mv >= V) throw Error(what + ": a marker vertex is out of range");
  }
  try {
    m.buildDerived();
  } catch (const Error& e) {
    throw Error(what + ": " + e.what());
  }
  return model;
}

BilinearModel::BilinearModel() : impl_(std::make_unique<Impl>()) {}
BilinearModel::~BilinearModel() = default;
BilinearModel::BilinearModel(BilinearModel&&) noexcept = default;
BilinearModel& BilinearModel::operator=(BilinearModel&&) noexcept = default;

}  // namespace embody
