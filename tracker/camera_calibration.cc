#include "tracker/camera_calibration.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include "core/error.h"
#include "core/rotation_vector.h"

namespace embody {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Fixed-capacity dynamic matrices: at most 11 parameters (full K + R + t), so the
// Levenberg-Marquardt solver never touches the heap.
constexpr int kMaxParams = 11;
using ParamVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxParams, 1>;
using PointJacobian = Eigen::Matrix<double, 2, Eigen::Dynamic, 0, 2, kMaxParams>;

std::string str(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

// The correspondences of one call, validated.
struct Data {
  const std::vector<Eigen::Vector3d>& points;
  const std::vector<Eigen::Vector2d>& pixels;
  const std::vector<double>& weights;

  int size() const { return static_cast<int>(points.size()); }
  double weight(int i) const { return weights.empty() ? 1.0 : weights[i]; }
};

void checkData(const char* where, const Data& data, int min_points, const char* min_reason) {
  const std::string prefix = std::string(where) + ": ";
  if (data.points.size() != data.pixels.size())
    throw Error(prefix + std::to_string(data.points.size()) + " points but " +
                std::to_string(data.pixels.size()) + " pixels");
  if (!data.weights.empty() && data.weights.size() != data.points.size())
    throw Error(prefix + "weights has " + std::to_string(data.weights.size()) + " entries for " +
                std::to_string(data.points.size()) + " points");
  if (data.size() < min_points)
    throw Error(prefix + std::to_string(data.size()) + " points, " + min_reason +
                " needs at least " + std::to_string(min_points));
  int positive = 0;
  for (int i = 0; i < data.size(); ++i) {
    if (!data.points[i].allFinite())
      throw Error(prefix + "point " + std::to_string(i) + " is not finite");
    if (!data.pixels[i].allFinite())
      throw Error(prefix + "pixel " + std::to_string(i) + " is not finite");
    const double w = data.weight(i);
    if (!std::isfinite(w)) throw Error(prefix + "weight " + std::to_string(i) + " is not finite");
    if (w < 0)
      throw Error(prefix + "weight " + std::to_string(i) + " is negative (" + str(w) + ")");
    if (w > 0) ++positive;
  }
  if (positive < min_points)
    throw Error(prefix + "only " + std::to_string(positive) + " points have a positive weight, " +
                min_reason + " needs at least " + std::to_string(min_points));
}

void checkImageSize(const char* where, int width, int height) {
  if (width <= 0 || height <= 0)
    throw Error(std::string(where) + ": width and height must be positive (" +
                std::to_string(width) + " x " + std::to_string(height) + ")");
}

Eigen::Vector2d imageCentre(int width, int height) {
  return {(width - 1) * 0.5, (height - 1) * 0.5};
}

double rotationAngle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle();
}

// Huber's loss of a residual of length e (pixels) and its IRLS weight (Huber 1964).
double robustCost(double e2, double huber_px) {
  if (huber_px <= 0 || e2 <= huber_px * huber_px) return e2;
  return 2 * huber_px * std::sqrt(e2) - huber_px * huber_px;
}
double robustWeight(double e2, double huber_px) {
  if (huber_px <= 0 || e2 <= huber_px * huber_px) return 1.0;
  return huber_px / std::sqrt(e2);
}

struct SolverResult {
  double cost = kInf;  // sum of w * huber(e)
  int iterations = 0;
  bool converged = false;
  double conditioning = 0;
};

// Levenberg-Marquardt (Marquardt's diagonal damping) with IRLS weights for Huber's loss.
// Model: numParams(); residual(i, r, J) sets r = predicted - observed pixel of point i and,
// if J is given, its 2 x n Jacobian, returning false when the point cannot be projected;
// apply(delta) moves the parameters.
template <typename Model>
double totalCost(const Model& model, const Data& data, double huber_px) {
  double cost = 0;
  Eigen::Vector2d r;
  for (int i = 0; i < data.size(); ++i) {
    const double w = data.weight(i);
    if (w == 0) continue;
    if (!model.residual(i, r, nullptr)) return kInf;
    cost += w * robustCost(r.squaredNorm(), huber_px);
  }
  for (int k = 0; k < model.priorCount(); ++k) {
    model.prior(k, r, nullptr);
    cost += r.squaredNorm();
  }
  return cost;
}

// Gauss-Newton normal equations J^T W J and gradient J^T W r with IRLS weights, n =
// model.numParams() parameters. One instantiation per model, with fixed capacity (no heap):
// a template per parameter count made this unit take over ten minutes to compile under
// the sanitizers, for no measurable speed (the products are at most 2 x 11).
using ParamMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxParams, kMaxParams>;

template <typename Model>
void normalEquations(const Model& model, const Data& data, double huber_px, ParamMatrix& H,
                     ParamVector& g) {
  const int n = model.numParams();
  H.setZero(n, n);
  g.setZero(n);
  Eigen::Vector2d r;
  PointJacobian J(2, n);
  for (int i = 0; i < data.size(); ++i) {
    const double w = data.weight(i);
    if (w == 0) continue;
    if (!model.residual(i, r, &J)) continue;
    const double wi = w * robustWeight(r.squaredNorm(), huber_px);
    H.noalias() += wi * J.leftCols(n).transpose() * J.leftCols(n);
    g.noalias() += wi * J.leftCols(n).transpose() * r;
  }
  for (int k = 0; k < model.priorCount(); ++k) {  // Gaussian priors: plain least squares
    model.prior(k, r, &J);
    H.noalias() += J.leftCols(n).transpose() * J.leftCols(n);
    g.noalias() += J.leftCols(n).transpose() * r;
  }
}

double conditioningOf(const ParamMatrix& H) {
  const int n = static_cast<int>(H.rows());
  ParamVector d(n);
  for (int k = 0; k < n; ++k) {
    if (!(H(k, k) > 0)) return 0;
    d(k) = 1 / std::sqrt(H(k, k));
  }
  const ParamMatrix C = d.asDiagonal() * H * d.asDiagonal();
  Eigen::SelfAdjointEigenSolver<ParamMatrix> eigen(C, Eigen::EigenvaluesOnly);
  const double lo = eigen.eigenvalues()(0), hi = eigen.eigenvalues()(n - 1);
  if (!(hi > 0) || !(lo > 0)) return 0;
  return std::sqrt(lo / hi);
}

template <typename Model>
SolverResult levenbergMarquardt(Model& model, const Data& data, double huber_px,
                                int max_iterations) {
  const int n = model.numParams();
  if (n > kMaxParams) throw Error("levenbergMarquardt: unsupported parameter count");
  SolverResult result;
  result.cost = totalCost(model, data, huber_px);
  ParamMatrix H, A;
  ParamVector g, delta;
  // Zero-padded to the capacity: the model reads only its own n entries.
  ParamVector step = ParamVector::Zero(kMaxParams);
  double lambda = 1e-3;
  if (std::isfinite(result.cost)) {
    for (int iteration = 0; iteration < max_iterations; ++iteration) {
      normalEquations(model, data, huber_px, H, g);
      result.iterations = iteration + 1;
      if (result.cost <= 1e-24 || g.lpNorm<Eigen::Infinity>() <= 1e-14 * (1 + result.cost)) {
        result.converged = true;
        break;
      }
      bool accepted = false;
      double new_cost = kInf;
      for (int attempt = 0; attempt < 12 && !accepted; ++attempt) {
        A = H;
        for (int k = 0; k < n; ++k) A(k, k) += lambda * H(k, k) + 1e-12 * (1 + H(k, k));
        delta = -A.ldlt().solve(g);
        if (!delta.allFinite()) {
          lambda *= 10;
          continue;
        }
        Model trial = model;
        step.head(n) = delta;
        trial.apply(step);
        new_cost = totalCost(trial, data, huber_px);
        if (new_cost < result.cost) {
          model = trial;
          accepted = true;
          lambda = std::max(lambda * 0.2, 1e-12);
        } else {
          lambda *= 10;
        }
      }
      if (!accepted) {  // no step lowers the cost: a (numerical) minimum
        result.converged = true;
        break;
      }
      const double decrease = result.cost - new_cost;
      result.cost = new_cost;
      if (decrease <= 1e-12 * new_cost || delta.norm() <= 1e-12) {
        result.converged = true;
        break;
      }
    }
  }
  normalEquations(model, data, 0.0, H, g);
  result.conditioning = conditioningOf(H);
  return result;
}

template <typename Model>
double rmsPx(const Model& model, const Data& data) {
  double sum = 0, weight = 0;
  Eigen::Vector2d r;
  for (int i = 0; i < data.size(); ++i) {
    const double w = data.weight(i);
    if (w == 0) continue;
    if (!model.residual(i, r, nullptr)) return kInf;
    sum += w * r.squaredNorm();
    weight += w;
  }
  return std::sqrt(sum / weight);
}

// ---------------------------------------------------------------------------------------
// Scaled orthographic camera: pixel = s * (R X).head<2>() + c.

struct OrthographicModel {
  const Data* data = nullptr;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  double log_scale = 0;
  Eigen::Vector2d offset = Eigen::Vector2d::Zero();
  bool fixed_rotation = false;

  int numParams() const { return fixed_rotation ? 3 : 6; }
  int priorCount() const { return 0; }
  void prior(int, Eigen::Vector2d&, PointJacobian*) const {}

  bool residual(int i, Eigen::Vector2d& r, PointJacobian* J) const {
    const Eigen::Vector3d p = R * data->points[i];
    const double s = std::exp(log_scale);
    r = s * p.head<2>() + offset - data->pixels[i];
    if (J != nullptr) {
      int c = 0;
      if (!fixed_rotation) {
        // d(exp(w) R X)/dw = -[R X]x; its first two rows, times s.
        J->leftCols<3>() = -s * skew(p).topRows<2>();
        c = 3;
      }
      J->col(c) = s * p.head<2>();
      J->middleCols<2>(c + 1).setIdentity();
    }
    return true;
  }

  void apply(const ParamVector& delta) {
    int c = 0;
    if (!fixed_rotation) {
      R = rotationFromVector(delta.head<3>()) * R;
      c = 3;
    }
    log_scale += delta(c);
    offset += delta.segment<2>(c + 1);
  }
};

// The weighted centroids of the points and of their pixels, and the total weight
// (positive: checkData ensures it).
double weightedCentroids(const Data& data, Eigen::Vector3d& x_mean, Eigen::Vector2d& u_mean) {
  double weight = 0;
  x_mean.setZero();
  u_mean.setZero();
  for (int i = 0; i < data.size(); ++i) {
    weight += data.weight(i);
    x_mean += data.weight(i) * data.points[i];
    u_mean += data.weight(i) * data.pixels[i];
  }
  x_mean /= weight;
  u_mean /= weight;
  return weight;
}

// Least-squares scale and offset for a given rotation (weighted, closed form). A
// non-positive scale (the rotation faces the wrong way) falls back to the ratio of spreads.
void fitScaleAndOffset(const Data& data, OrthographicModel& model) {
  double weight = 0;
  Eigen::Vector2d q_mean = Eigen::Vector2d::Zero(), u_mean = Eigen::Vector2d::Zero();
  for (int i = 0; i < data.size(); ++i) {
    const double w = data.weight(i);
    weight += w;
    q_mean += w * (model.R * data.points[i]).head<2>();
    u_mean += w * data.pixels[i];
  }
  q_mean /= weight;
  u_mean /= weight;
  double qq = 0, qu = 0, uu = 0;
  for (int i = 0; i < data.size(); ++i) {
    const double w = data.weight(i);
    const Eigen::Vector2d q = (model.R * data.points[i]).head<2>() - q_mean;
    const Eigen::Vector2d u = data.pixels[i] - u_mean;
    qq += w * q.squaredNorm();
    qu += w * q.dot(u);
    uu += w * u.squaredNorm();
  }
  double s = qq > 0 ? qu / qq : 0;
  if (!(s > 0)) s = qq > 0 && uu > 0 ? std::sqrt(uu / qq) : 1.0;
  model.log_scale = std::log(s);
  model.offset = u_mean - s * q_mean;
}

// The affine camera u = A X + b by weighted least squares and its nearest scaled rotation
// (rows of A orthonormalised by SVD). Only when the points span 3D well.
bool affineStart(const Data& data, Eigen::Matrix3d& R) {
  Eigen::Vector3d x_mean;
  Eigen::Vector2d u_mean;
  weightedCentroids(data, x_mean, u_mean);
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 2, 3> C = Eigen::Matrix<double, 2, 3>::Zero();
  for (int i = 0; i < data.size(); ++i) {
    const Eigen::Vector3d x = data.points[i] - x_mean;
    S += data.weight(i) * x * x.transpose();
    C += data.weight(i) * (data.pixels[i] - u_mean) * x.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(S);
  if (!(eigen.eigenvalues()(0) > 1e-4 * eigen.eigenvalues()(2))) return false;
  const Eigen::Matrix<double, 2, 3> A = C * S.inverse();
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(Eigen::MatrixXd(A),
                                        Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix<double, 2, 3> rows = svd.matrixU() * svd.matrixV().leftCols(2).transpose();
  R.row(0) = rows.row(0);
  R.row(1) = rows.row(1);
  R.row(2) = rows.row(0).cross(rows.row(1));
  return R.allFinite();
}

// A camera looking horizontally (perpendicular to `up`) with `up` mapped to image up: for
// up = +y it looks along -z, at a person facing +z.
Eigen::Matrix3d uprightBase(const Eigen::Vector3d& up) {
  Eigen::Vector3d forward = -Eigen::Vector3d::UnitZ();
  forward -= forward.dot(up) * up;
  if (forward.norm() < 1e-6) {
    forward = Eigen::Vector3d::UnitX() - up.x() * up;
  }
  forward.normalize();
  Eigen::Matrix3d R;
  R.row(1) = -up.transpose();
  R.row(2) = forward.transpose();
  R.row(0) = R.row(1).cross(R.row(2));
  return R;
}

struct OrthographicSolution {
  OrthographicModel model;
  SolverResult solver;
};

bool isUpright(const Eigen::Matrix3d& R, const Eigen::Vector3d& up) { return (R * up).y() < 0; }

ImageCamera toOrthographicCamera(const OrthographicModel& model, const Data& data, int width,
                                 int height) {
  ImageCamera camera =
      ImageCamera::orthographic(width, height, model.R, std::exp(model.log_scale), model.offset);
  double nearest = kInf;
  for (int i = 0; i < data.size(); ++i) nearest = std::min(nearest, (model.R * data.points[i]).z());
  camera.cam_from_world.translation() = Eigen::Vector3d(0, 0, -nearest);
  return camera;
}

// ---------------------------------------------------------------------------------------
// Perspective camera: pixel = dehomogenise(K (R X + t)).

struct PerspectiveModel {
  const Data* data = nullptr;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double fx = 1, fy = 1, skew_px = 0, cx = 0, cy = 0;
  // Which intrinsics are free (known_K: none).
  bool free_focal = true, square = true, free_skew = false, free_principal = false;
  // The focal length's log-normal prior as one residual, prior_scale * log(fx / prior_fx)
  // (square pixels only; prior_scale 0: none).
  double prior_fx = 1, prior_scale = 0;

  // A known direction: direction_scale * (R world_direction - camera_direction), its
  // three components in two residuals (the second's second entry 0).
  Eigen::Vector3d world_direction = Eigen::Vector3d::Zero(),
                  camera_direction = Eigen::Vector3d::Zero();
  double direction_scale = 0;
  // A known height: height_scale * (up . (c - floor_point) - height), c = -R^T t the
  // camera centre.
  Eigen::Vector3d height_up = Eigen::Vector3d::Zero(), floor_point = Eigen::Vector3d::Zero();
  double height_m = 0, height_scale = 0;

  bool focalPrior() const { return free_focal && square && prior_scale > 0; }
  int priorCount() const {
    return (focalPrior() ? 1 : 0) + (direction_scale > 0 ? 2 : 0) + (height_scale > 0 ? 1 : 0);
  }
  void prior(int k, Eigen::Vector2d& r, PointJacobian* J) const {
    if (J != nullptr) J->setZero();
    if (focalPrior() && k-- == 0) {
      r << prior_scale * std::log(fx / prior_fx), 0;
      if (J != nullptr) J->col(6) << prior_scale, 0;  // the log-focal parameter
      return;
    }
    if (direction_scale > 0 && k < 2) {
      const Eigen::Vector3d rd = R * world_direction;
      const Eigen::Vector3d e = direction_scale * (rd - camera_direction);
      // d(R d)/d(delta) for R <- exp(delta) R: -[R d]x.
      const Eigen::Matrix3d D = -direction_scale * skew(rd);
      if (k == 0) {
        r << e(0), e(1);
        if (J != nullptr) J->block<2, 3>(0, 0) = D.topRows<2>();
      } else {
        r << e(2), 0;
        if (J != nullptr) J->block<1, 3>(0, 0) = D.row(2);
      }
      return;
    }
    // The height: c = -R^T t; for R <- exp(delta) R, dc/d(delta) = -R^T [t]x, dc/dt = -R^T.
    const Eigen::Vector3d c = -R.transpose() * t;
    r << height_scale * (height_up.dot(c - floor_point) - height_m), 0;
    if (J != nullptr) {
      const Eigen::RowVector3d u = height_scale * height_up.transpose() * R.transpose();
      J->block<1, 3>(0, 0) = -u * skew(t);
      J->block<1, 3>(0, 3) = -u;
    }
  }

  int numParams() const {
    int n = 6;
    if (free_focal) n += square ? 1 : 2;
    if (free_skew) n += 1;
    if (free_principal) n += 2;
    return n;
  }

  bool residual(int i, Eigen::Vector2d& r, PointJacobian* J) const {
    const Eigen::Vector3d rx = R * data->points[i];
    const Eigen::Vector3d p = rx + t;
    if (!(p.z() > 1e-9)) return false;  // behind the camera
    const double iz = 1 / p.z();
    const double x = p.x() * iz, y = p.y() * iz;
    r << fx * x + skew_px * y + cx - data->pixels[i].x(), fy * y + cy - data->pixels[i].y();
    if (J != nullptr) {
      Eigen::Matrix<double, 2, 3> du_dp;
      du_dp << fx * iz, skew_px * iz, -(fx * x + skew_px * y) * iz, 0, fy * iz, -fy * y * iz;
      J->leftCols<3>() = -du_dp * skew(rx);
      J->middleCols<3>(3) = du_dp;
      int c = 6;
      if (free_focal) {  // log-focal parameters: d/d log f = f d/df
        if (square) {
          J->col(c++) << fx * x, fy * y;
        } else {
          J->col(c++) << fx * x, 0;
          J->col(c++) << 0, fy * y;
        }
      }
      if (free_skew) J->col(c++) << y, 0;
      if (free_principal) {
        J->col(c++) << 1, 0;
        J->col(c++) << 0, 1;
      }
    }
    return true;
  }

  void apply(const ParamVector& delta) {
    const Eigen::Matrix3d dR = rotationFromVector(delta.head<3>());
    R = dR * R;
    t += delta.segment<3>(3);
    int c = 6;
    if (free_focal) {
      if (square) {
        fx *= std::exp(delta(c));
        fy *= std::exp(delta(c++));
      } else {
        fx *= std::exp(delta(c++));
        fy *= std::exp(delta(c++));
      }
    }
    if (free_skew) skew_px += delta(c++);
    if (free_principal) {
      cx += delta(c++);
      cy += delta(c++);
    }
  }

  Eigen::Matrix3d K() const {
    Eigen::Matrix3d k;
    k << fx, skew_px, cx, 0, fy, cy, 0, 0, 1;
    return k;
  }
};

void checkIntrinsics(const char* where, const Eigen::Matrix3d& K) {
  if (!K.allFinite()) throw Error(std::string(where) + " is not finite");
  if (K(1, 0) != 0 || K(2, 0) != 0 || K(2, 1) != 0 || K(2, 2) != 1)
    throw Error(std::string(where) + " must be upper triangular with K(2,2) = 1");
  if (!(K(0, 0) > 0) || !(K(1, 1) > 0))
    throw Error(std::string(where) + " must have positive focal lengths");
}

CameraFit refine(const ImageCamera& initial, const Data& data,
                 const PerspectiveFitOptions& options) {
  PerspectiveModel model;
  model.data = &data;
  model.R = initial.cam_from_world.linear();
  model.t = initial.cam_from_world.translation();
  Eigen::Matrix3d K = initial.K;
  if (options.known_K) {
    K = *options.known_K;
    model.free_focal = false;
  } else {
    if (options.zero_skew) K(0, 1) = 0;
    if (options.square_pixels) K(0, 0) = K(1, 1) = std::sqrt(K(0, 0) * K(1, 1));
    if (options.principal_at_center)
      K.block<2, 1>(0, 2) = imageCentre(initial.width, initial.height);
    model.square = options.square_pixels;
    model.free_skew = !options.zero_skew;
    model.free_principal = !options.principal_at_center;
  }
  model.fx = K(0, 0);
  model.fy = K(1, 1);
  // Each prior is as strong as the data's total weight at focal_prior_noise_px per point
  // times its squared error in units of its s.d.
  double total = 0;
  for (int i = 0; i < data.size(); ++i) total += data.weight(i);
  if (options.focal_prior_35mm > 0) {
    // ((log f - log f0) / sd)^2: a nudge where the data determine the focal length, a
    // bound where they do not (the body's depth small against its distance).
    model.prior_fx = options.focal_prior_35mm / 36.0 * initial.width;
    model.prior_scale =
        std::sqrt(total) * options.focal_prior_noise_px / options.focal_prior_log_sd;
  }
  if (options.known_direction) {
    model.world_direction = options.known_direction->first.normalized();
    model.camera_direction = options.known_direction->second.normalized();
    model.direction_scale =
        std::sqrt(total) * options.focal_prior_noise_px / options.direction_noise_rad;
  }
  if (options.known_height) {
    model.height_up = options.known_height->up_in_world.normalized();
    model.floor_point = options.known_height->floor_point;
    model.height_m = options.known_height->height_m;
    model.height_scale = std::sqrt(total) * options.focal_prior_noise_px / options.height_noise_m;
  }
  model.skew_px = K(0, 1);
  model.cx = K(0, 2);
  model.cy = K(1, 2);

  CameraFit fit;
  const SolverResult solver =
      levenbergMarquardt(model, data, options.huber_px, options.max_iterations);
  PinholeCamera pinhole;
  pinhole.width = initial.width;
  pinhole.height = initial.height;
  pinhole.K = model.K();
  pinhole.cam_from_world.linear() = model.R;
  pinhole.cam_from_world.translation() = model.t;
  fit.camera = ImageCamera::perspective(pinhole);
  fit.rms_px = rmsPx(model, data);
  fit.iterations = solver.iterations;
  fit.converged = solver.converged && std::isfinite(solver.cost);
  fit.conditioning = solver.conditioning;
  return fit;
}

}  // namespace

// ---------------------------------------------------------------------------------------

void OrthographicFitOptions::Check() const {
  if (!up_in_world.allFinite() || up_in_world.norm() < 1e-9)
    throw Error("OrthographicFitOptions::up_in_world must be finite and nonzero");
  if (fixed_cam_from_world_rotation) {
    const Eigen::Matrix3d& R = *fixed_cam_from_world_rotation;
    if (!R.allFinite() || (R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
        R.determinant() < 0)
      throw Error("OrthographicFitOptions::fixed_cam_from_world_rotation is not a rotation");
  }
  if (!(huber_px >= 0) || !std::isfinite(huber_px))
    throw Error("OrthographicFitOptions::huber_px must be finite and >= 0 (" + str(huber_px) + ")");
  if (max_iterations < 1)
    throw Error("OrthographicFitOptions::max_iterations must be >= 1 (" +
                std::to_string(max_iterations) + ")");
  if (!(ambiguity_rms_px >= 0) || !std::isfinite(ambiguity_rms_px))
    throw Error("OrthographicFitOptions::ambiguity_rms_px must be finite and >= 0 (" +
                str(ambiguity_rms_px) + ")");
  if (!(ambiguity_ratio >= 1) || !std::isfinite(ambiguity_ratio))
    throw Error("OrthographicFitOptions::ambiguity_ratio must be finite and >= 1 (" +
                str(ambiguity_ratio) + ")");
}

CameraFit fitOrthographicCamera(const std::vector<Eigen::Vector3d>& points_in_world,
                                const std::vector<Eigen::Vector2d>& pixels,
                                const std::vector<double>& weights, int width, int height,
                                const OrthographicFitOptions& options) {
  const char* where = "fitOrthographicCamera";
  options.Check();
  checkImageSize(where, width, height);
  const Data data{points_in_world, pixels, weights};
  checkData(where, data, 3, "a scaled orthographic camera");
  const Eigen::Vector3d up = options.up_in_world.normalized();

  OrthographicModel start;
  start.data = &data;
  const auto solveFrom = [&](const Eigen::Matrix3d& R) {
    OrthographicSolution solution{start, {}};
    solution.model.R = R;
    fitScaleAndOffset(data, solution.model);
    solution.solver =
        levenbergMarquardt(solution.model, data, options.huber_px, options.max_iterations);
    return solution;
  };

  CameraFit fit;
  if (options.fixed_cam_from_world_rotation) {
    start.fixed_rotation = true;
    const OrthographicSolution solution = solveFrom(*options.fixed_cam_from_world_rotation);
    fit.camera = toOrthographicCamera(solution.model, data, width, height);
    fit.rms_px = rmsPx(solution.model, data);
    fit.iterations = solution.solver.iterations;
    fit.converged = solution.solver.converged;
    fit.conditioning = solution.solver.conditioning;
    return fit;
  }

  // The best local optimum over the starts (upright ones first under the up prior).
  OrthographicSolution best;
  bool best_upright = false;
  const auto consider = [&](const OrthographicSolution& solution) {
    const bool upright = !options.up_prior || isUpright(solution.model.R, up);
    if ((upright && !best_upright) ||
        (upright == best_upright && solution.solver.cost < best.solver.cost)) {
      best = solution;
      best_upright = upright;
    }
  };
  Eigen::Matrix3d affine;
  if (affineStart(data, affine)) consider(solveFrom(affine));
  const Eigen::Matrix3d base = uprightBase(up);
  const Eigen::Matrix3d upside_down = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  for (int k = 0; k < 8; ++k) {
    const Eigen::Matrix3d R = base * Eigen::AngleAxisd(k * M_PI / 4, up).toRotationMatrix();
    consider(solveFrom(R));
    if (!options.up_prior) consider(solveFrom(upside_down * R));
  }

  // The depth mirror D R D (D = diag(1, 1, -1)) images a planar set exactly like R: the
  // ambiguity of orthographic projection (the body turned one way or the other).
  const Eigen::Matrix3d D = Eigen::Vector3d(1, 1, -1).asDiagonal();
  OrthographicSolution mirror = solveFrom(D * best.model.R * D);
  if (mirror.solver.cost < best.solver.cost &&
      (!options.up_prior || isUpright(mirror.model.R, up) || !best_upright)) {
    std::swap(best, mirror);
  }
  fit.camera = toOrthographicCamera(best.model, data, width, height);
  fit.rms_px = rmsPx(best.model, data);
  fit.iterations = best.solver.iterations;
  fit.converged = best.solver.converged;
  fit.conditioning = best.solver.conditioning;

  const double mirror_rms = rmsPx(mirror.model, data);
  const bool distinct = rotationAngle(mirror.model.R, best.model.R) > 1e-2;  // > 0.6 degrees
  const bool mirror_allowed = !options.up_prior || isUpright(mirror.model.R, up) || !best_upright;
  const double tolerance =
      std::max(options.ambiguity_rms_px, (options.ambiguity_ratio - 1) * fit.rms_px);
  fit.mirror_rms_px = mirror_rms;
  fit.mirror_camera = toOrthographicCamera(mirror.model, data, width, height);
  if (distinct && mirror_allowed && mirror_rms - fit.rms_px < tolerance) {
    fit.ambiguous = true;
    fit.mirror_camera = toOrthographicCamera(mirror.model, data, width, height);
    fit.mirror_rms_px = mirror_rms;
  }
  return fit;
}

ImageCamera perspectiveFromOrthographic(const ImageCamera& orthographic,
                                        const Eigen::Vector3d& centroid_in_world, double focal_px) {
  if (orthographic.isPerspective())
    throw Error("perspectiveFromOrthographic: the camera is already perspective");
  if (!(orthographic.scale_px_per_m > 0) || !std::isfinite(orthographic.scale_px_per_m))
    throw Error("perspectiveFromOrthographic: scale_px_per_m must be positive (" +
                str(orthographic.scale_px_per_m) + ")");
  if (!(focal_px > 0) || !std::isfinite(focal_px))
    throw Error("perspectiveFromOrthographic: focal_px must be positive (" + str(focal_px) + ")");
  if (!centroid_in_world.allFinite())
    throw Error("perspectiveFromOrthographic: the centroid is not finite");
  checkImageSize("perspectiveFromOrthographic", orthographic.width, orthographic.height);
  // The centroid at depth D = f / s images at scale f / D = s; placed off the optical axis
  // so that it lands on the same pixel as orthographically.
  const double distance = focal_px / orthographic.scale_px_per_m;
  const Eigen::Vector2d centre = imageCentre(orthographic.width, orthographic.height);
  const Eigen::Vector2d pixel = orthographic.project(centroid_in_world);
  const Eigen::Vector3d centroid_in_cam((pixel.x() - centre.x()) / focal_px * distance,
                                        (pixel.y() - centre.y()) / focal_px * distance, distance);
  PinholeCamera pinhole =
      PinholeCamera::fromFocal(orthographic.width, orthographic.height, focal_px);
  const Eigen::Matrix3d R = orthographic.cam_from_world.linear();
  pinhole.cam_from_world.linear() = R;
  pinhole.cam_from_world.translation() = centroid_in_cam - R * centroid_in_world;
  return ImageCamera::perspective(pinhole);
}

void PerspectiveFitOptions::Check() const {
  if (known_K) checkIntrinsics("PerspectiveFitOptions::known_K", *known_K);
  if (!(huber_px >= 0) || !std::isfinite(huber_px))
    throw Error("PerspectiveFitOptions::huber_px must be finite and >= 0 (" + str(huber_px) + ")");
  if (max_iterations < 1)
    throw Error("PerspectiveFitOptions::max_iterations must be >= 1 (" +
                std::to_string(max_iterations) + ")");
  if (!(degenerate_singular_ratio > 0 && degenerate_singular_ratio < 1))
    throw Error("PerspectiveFitOptions::degenerate_singular_ratio must be in (0, 1) (" +
                str(degenerate_singular_ratio) + ")");
  if (!(focal_prior_35mm >= 0) || !std::isfinite(focal_prior_35mm))
    throw Error("PerspectiveFitOptions::focal_prior_35mm must be >= 0 (" + str(focal_prior_35mm) +
                ")");
  if (known_direction &&
      (!known_direction->first.allFinite() || !known_direction->second.allFinite() ||
       !(known_direction->first.norm() > 0) || !(known_direction->second.norm() > 0)))
    throw Error("PerspectiveFitOptions::known_direction must be two finite non-zero vectors");
  if (known_height &&
      (!known_height->up_in_world.allFinite() || !(known_height->up_in_world.norm() > 0) ||
       !known_height->floor_point.allFinite() || !std::isfinite(known_height->height_m)))
    throw Error(
        "PerspectiveFitOptions::known_height must have a finite non-zero up, a finite "
        "floor point and a finite height");
  if (!(height_noise_m > 0)) throw Error("PerspectiveFitOptions::height_noise_m must be > 0");
  if (!(direction_noise_rad > 0))
    throw Error("PerspectiveFitOptions::direction_noise_rad must be > 0");
  if (!(focal_prior_log_sd > 0) || !(focal_prior_noise_px > 0))
    throw Error("PerspectiveFitOptions::focal_prior_log_sd and focal_prior_noise_px must be > 0");
}

Eigen::Matrix<double, 3, 4> solveDlt(const std::vector<Eigen::Vector3d>& points_in_world,
                                     const std::vector<Eigen::Vector2d>& pixels,
                                     const std::vector<double>& weights,
                                     double degenerate_singular_ratio) {
  const char* where = "solveDlt";
  if (!(degenerate_singular_ratio > 0 && degenerate_singular_ratio < 1))
    throw Error("solveDlt: degenerate_singular_ratio must be in (0, 1) (" +
                str(degenerate_singular_ratio) + ")");
  const Data data{points_in_world, pixels, weights};
  checkData(where, data, 6, "the DLT");

  // Hartley normalisation: centroids at the origin, mean distances sqrt(2) and sqrt(3).
  Eigen::Vector3d x_mean;
  Eigen::Vector2d u_mean;
  const double weight = weightedCentroids(data, x_mean, u_mean);
  double x_spread = 0, u_spread = 0;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (int i = 0; i < data.size(); ++i) {
    const Eigen::Vector3d x = data.points[i] - x_mean;
    x_spread += data.weight(i) * x.norm();
    u_spread += data.weight(i) * (data.pixels[i] - u_mean).norm();
    scatter += data.weight(i) * x * x.transpose();
  }
  if (!(x_spread > 0)) throw Error("solveDlt: the points all coincide");
  if (!(u_spread > 0)) throw Error("solveDlt: the pixels all coincide");
  const double x_scale = std::sqrt(3.0) * weight / x_spread;
  const double u_scale = std::sqrt(2.0) * weight / u_spread;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> shape(scatter, Eigen::EigenvaluesOnly);
  if (shape.eigenvalues()(1) <= 1e-12 * shape.eigenvalues()(2))
    throw Error("solveDlt: the points are collinear");
  if (shape.eigenvalues()(0) <= 1e-12 * shape.eigenvalues()(2))
    throw Error("solveDlt: the points are coplanar");

  // Eq. 11: x cross P X = 0 gives two independent rows per point, [0, -X, y X] and
  // [X, 0, -x X] (X homogeneous, 1x4 blocks). A^T A is made of four weighted 4x4 moments,
  // accumulated without storing A; in Hartley's normalised coordinates it is well enough
  // conditioned for its eigenvectors, and its eigenvalues are A's squared singular values.
  Eigen::Matrix4d S0 = Eigen::Matrix4d::Zero(), Sx = S0, Sy = S0, Sr = S0;
  for (int i = 0; i < data.size(); ++i) {
    const double w = data.weight(i);
    if (w == 0) continue;
    const Eigen::Vector4d X = ((data.points[i] - x_mean) * x_scale).homogeneous();
    const Eigen::Vector2d u = (data.pixels[i] - u_mean) * u_scale;
    const Eigen::Matrix4d XX = w * X * X.transpose();
    S0 += XX;
    Sx += u.x() * XX;
    Sy += u.y() * XX;
    Sr += u.squaredNorm() * XX;
  }
  // Dynamic-size (the solver's fixed 12 x 12 instantiation took minutes to compile under
  // the sanitizers; the run time is the same).
  Eigen::MatrixXd AtA = Eigen::MatrixXd::Zero(12, 12);
  AtA.block<4, 4>(0, 0) = S0;
  AtA.block<4, 4>(4, 4) = S0;
  AtA.block<4, 4>(0, 8) = AtA.block<4, 4>(8, 0) = -Sx;
  AtA.block<4, 4>(4, 8) = AtA.block<4, 4>(8, 4) = -Sy;
  AtA.block<4, 4>(8, 8) = Sr;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(AtA);
  const auto& lambda = eigen.eigenvalues();  // ascending
  const double second_smallest = std::sqrt(std::max(lambda(1), 0.0) / lambda(11));
  if (!(second_smallest > degenerate_singular_ratio))
    throw Error("solveDlt: the correspondences are degenerate (second smallest singular value " +
                str(second_smallest) + " of the largest; coplanar or repeated points?)");
  const Eigen::VectorXd p = eigen.eigenvectors().col(0);
  Eigen::Matrix<double, 3, 4> P_normalised;
  P_normalised << p.segment<4>(0).transpose(), p.segment<4>(4).transpose(),
      p.segment<4>(8).transpose();

  // Undo the normalisation: P = T^-1 P_normalised U.
  Eigen::Matrix3d T_inverse = Eigen::Matrix3d::Identity();
  T_inverse.topLeftCorner<2, 2>() /= u_scale;
  T_inverse.topRightCorner<2, 1>() = u_mean;
  Eigen::Matrix4d U = Eigen::Matrix4d::Identity() * x_scale;
  U(3, 3) = 1;
  U.topRightCorner<3, 1>() = -x_scale * x_mean;
  Eigen::Matrix<double, 3, 4> P = T_inverse * P_normalised * U;
  return P / P.norm();
}

void decomposeProjection(const Eigen::Matrix<double, 3, 4>& P, Eigen::Matrix3d& K,
                         Eigen::Isometry3d& cam_from_world) {
  if (!P.allFinite()) throw Error("decomposeProjection: P is not finite");
  Eigen::Matrix3d M = P.leftCols<3>();
  Eigen::Vector3d p4 = P.col(3);
  const double det = M.determinant();
  const double norm = M.norm();
  if (!(std::abs(det) > 1e-12 * norm * norm * norm))
    throw Error("decomposeProjection: the left 3x3 block of P is singular");
  // det M = lambda^3 det K det R with det K > 0, det R = 1: lambda > 0 iff det M > 0.
  if (det < 0) {
    M = -M;
    p4 = -p4;
  }
  // RQ from QR: with J the exchange matrix, (J M)^T = Q U gives M = (J U^T J) (J Q^T).
  Eigen::Matrix3d J = Eigen::Matrix3d::Zero();
  J(0, 2) = J(1, 1) = J(2, 0) = 1;
  const Eigen::HouseholderQR<Eigen::Matrix3d> qr((J * M).transpose());
  const Eigen::Matrix3d Q = qr.householderQ();
  const Eigen::Matrix3d Upper = qr.matrixQR().triangularView<Eigen::Upper>();
  Eigen::Matrix3d Kraw = J * Upper.transpose() * J;
  Eigen::Matrix3d R = J * Q.transpose();
  // Positive diagonal: K D, D R with D = diag(sign K_ii).
  const Eigen::Vector3d signs(Kraw(0, 0) < 0 ? -1 : 1, Kraw(1, 1) < 0 ? -1 : 1,
                              Kraw(2, 2) < 0 ? -1 : 1);
  Kraw = Kraw * signs.asDiagonal();
  R = signs.asDiagonal() * R;
  const Eigen::Vector3d t = Kraw.triangularView<Eigen::Upper>().solve(p4);
  K = Kraw / Kraw(2, 2);
  K(1, 0) = K(2, 0) = K(2, 1) = 0;
  K(2, 2) = 1;
  cam_from_world.setIdentity();
  cam_from_world.linear() = R;
  cam_from_world.translation() = t;
}

CameraFit fitPerspectiveCamera(const std::vector<Eigen::Vector3d>& points_in_world,
                               const std::vector<Eigen::Vector2d>& pixels,
                               const std::vector<double>& weights, int width, int height,
                               const PerspectiveFitOptions& options) {
  options.Check();
  checkImageSize("fitPerspectiveCamera", width, height);
  Eigen::Matrix<double, 3, 4> P;
  try {
    P = solveDlt(points_in_world, pixels, weights, options.degenerate_singular_ratio);
  } catch (const Error& e) {
    throw Error(std::string("fitPerspectiveCamera: ") + e.what());
  }
  PinholeCamera pinhole;
  pinhole.width = width;
  pinhole.height = height;
  decomposeProjection(P, pinhole.K, pinhole.cam_from_world);
  const Data data{points_in_world, pixels, weights};
  return refine(ImageCamera::perspective(pinhole), data, options);
}

CameraFit refinePerspectiveCamera(const ImageCamera& initial,
                                  const std::vector<Eigen::Vector3d>& points_in_world,
                                  const std::vector<Eigen::Vector2d>& pixels,
                                  const std::vector<double>& weights,
                                  const PerspectiveFitOptions& options) {
  const char* where = "refinePerspectiveCamera";
  options.Check();
  if (!initial.isPerspective())
    throw Error("refinePerspectiveCamera: the initial camera is orthographic");
  checkImageSize(where, initial.width, initial.height);
  checkIntrinsics("refinePerspectiveCamera: the initial K", initial.K);
  if (!initial.cam_from_world.matrix().allFinite())
    throw Error("refinePerspectiveCamera: the initial cam_from_world is not finite");
  const Data data{points_in_world, pixels, weights};
  int parameters = 6;
  if (!options.known_K) {
    parameters += options.square_pixels ? 1 : 2;
    if (!options.zero_skew) parameters += 1;
    if (!options.principal_at_center) parameters += 2;
  }
  checkData(where, data, (parameters + 1) / 2, "the refinement");
  return refine(initial, data, options);
}

}  // namespace embody
