#include "tracker/model_refinement.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"
#include "core/rotation_vector.h"

namespace embody {

void ModelRefinementOptions::Check() const {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw Error(std::string("ModelRefinementOptions: ") + what);
  };
  require(pose_components_per_part >= 0, "pose_components_per_part must be >= 0");
  require(shape_components >= 0, "shape_components must be >= 0");
  require(marker_sigma_px > 0 && std::isfinite(marker_sigma_px), "marker_sigma_px must be > 0");
  require(silhouette_weight >= 0 && std::isfinite(silhouette_weight),
          "silhouette_weight must be >= 0");
  require(silhouette_inside_weight >= 0 && silhouette_inside_weight <= 1,
          "silhouette_inside_weight must be within [0, 1]");
  require(pose_prior_weight >= 0 && std::isfinite(pose_prior_weight),
          "pose_prior_weight must be >= 0");
  require(shape_prior_weight >= 0 && std::isfinite(shape_prior_weight),
          "shape_prior_weight must be >= 0");
  require(floor_sigma_m > 0 && std::isfinite(floor_sigma_m), "floor_sigma_m must be > 0");
  require(floor_contact_vertices >= 1, "floor_contact_vertices must be >= 1");
  require(height_sigma_m > 0 && std::isfinite(height_sigma_m), "height_sigma_m must be > 0");
  require(max_tries >= 1, "max_tries must be >= 1");
}

struct ModelRefiner::Impl {
  explicit Impl(const BilinearModel& m) : model(m) {
    if (m.hasMeasurementRegressor()) height = m.heightRegression();
  }
  // Each image's local parameters: rotation vector, translation, log of the focal
  // length's scale, then the shape and pose columns.
  static constexpr int kRigid = 7;

  const BilinearModel& model;
  BilinearModel::Workspace workspace;
  std::vector<int> shape_columns, pose_columns;
  int selected_per_part = -1, selected_shape = -1;  // what the columns were chosen for

  // One image's linearisation.
  struct Linear {
    std::vector<int> rows;    // vertices with Jacobian rows
    std::vector<int> row_of;  // per vertex: its index in rows, or -1
    std::vector<int> contact;
    Vertices body, world;  // body frame; world = world_from_body * body
    Eigen::MatrixXd Jv;    // 3 #rows x (shape + pose columns)
    Eigen::MatrixXd A;     // weighted residual rows x the image's local parameters
    Eigen::VectorXd r;
    double marker_total = 0;
  };
  std::vector<Linear> linear;
  std::vector<std::pair<double, int>> order;
  Eigen::MatrixXd H;
  Eigen::VectorXd g, delta;
  Eigen::Matrix<double, 3, Eigen::Dynamic> dX;
  BilinearModel::AffineHeight height;  // model.heightRegression(), when it has one
  double lambda = 1e-3;                // the damping, relative to the normal matrix's diagonal

  int ns() const { return static_cast<int>(shape_columns.size()); }
  int np() const { return static_cast<int>(pose_columns.size()); }
  int localCount() const { return kRigid + ns() + np(); }

  void select(const ModelRefinementOptions& o) {
    if (o.pose_components_per_part == selected_per_part && o.shape_components == selected_shape)
      return;
    pose_columns = model.leadingPoseComponents(o.pose_components_per_part);
    shape_columns.clear();
    for (int c = 0; c < std::min(o.shape_components, model.shapeComponentCount()); ++c)
      shape_columns.push_back(c);
    selected_per_part = o.pose_components_per_part;
    selected_shape = o.shape_components;
  }

  // The body of (x, y) in the body frame and the world.
  void pose(const ShapeCoefficients& x, const PoseCoefficients& y,
            const Eigen::Isometry3d& world_from_body, Linear& l) {
    model.synthesize(x, y, workspace, l.body);
    l.world = (l.body * world_from_body.linear().transpose()).rowwise() +
              world_from_body.translation().transpose();
  }

  void chooseContacts(const RefinementImage& im, const ModelRefinementOptions& o, Linear& l) {
    l.contact.clear();
    if (!im.floor) return;
    const int n = static_cast<int>(l.world.rows());
    order.resize(n);
    for (int v = 0; v < n; ++v) order[v] = {im.floor->up.dot(l.world.row(v).transpose()), v};
    const int k = std::clamp(o.floor_contact_vertices, 1, n);
    std::nth_element(order.begin(), order.begin() + (k - 1), order.end());
    for (int i = 0; i < k; ++i) l.contact.push_back(order[i].second);
  }

  void chooseRows(const RefinementImage& im, Linear& l) {
    l.row_of.assign(model.vertexCount(), -1);
    l.rows.clear();
    auto add = [&](int v) {
      if (l.row_of[v] < 0) {
        l.row_of[v] = static_cast<int>(l.rows.size());
        l.rows.push_back(v);
      }
    };
    for (const BodyPoint& p : *im.points)
      for (int v : p.vertices) add(v);
    if (im.pairs)
      for (const SilhouetteCorrespondence& pair : *im.pairs) add(pair.vertex);
    for (int v : l.contact) add(v);
  }

  // The world point of `vertices` and, with `jacobian`, its derivative dX by the image's
  // local parameters (rotation vector, translation, the focal length's log scale, which
  // moves no point, shape columns, pose columns).
  Eigen::Vector3d point(const std::vector<int>& vertices, const double* weights,
                        const Eigen::Isometry3d& world_from_body, Linear& l, bool jacobian) {
    Eigen::Vector3d X = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < vertices.size(); ++i) {
      X += (weights ? weights[i] : 1.0) * l.world.row(vertices[i]).transpose();
    }
    if (!jacobian) return X;
    const Eigen::Matrix3d& R = world_from_body.linear();
    dX.resize(3, localCount());
    dX.setZero();
    dX.leftCols<3>() = -skew(X - world_from_body.translation());
    dX.middleCols<3>(3).setIdentity();
    dX.col(6).setZero();  // the focal length moves pixels, not points
    for (size_t i = 0; i < vertices.size(); ++i) {
      const int row = l.row_of[vertices[i]];
      dX.rightCols(ns() + np()).noalias() +=
          (weights ? weights[i] : 1.0) * (R * l.Jv.middleRows<3>(3 * row));
    }
    return X;
  }

  // The image's weighted residuals into l.r (and rows into l.A); returns their squared sum.
  double residuals(const RefinementImage& im, const ImageCamera& camera,
                   const ModelRefinementOptions& o, Linear& l,
                   const Eigen::Isometry3d& world_from_body, bool jacobian) {
    const int pairs = im.pairs ? static_cast<int>(im.pairs->size()) : 0;
    const int count =
        2 * static_cast<int>(im.markers->size()) + pairs + static_cast<int>(l.contact.size());
    l.r.resize(count);
    if (jacobian) l.A.resize(count, localCount());
    int row = 0;
    l.marker_total = 0;
    for (const ImageMarker& m : *im.markers) l.marker_total += m.confidence;
    for (size_t i = 0; i < im.markers->size(); ++i) {
      const ImageMarker& m = (*im.markers)[i];
      const BodyPoint& p = (*im.points)[i];
      const Eigen::Vector3d X = point(p.vertices, p.weights.data(), world_from_body, l, jacobian);
      const double s = std::sqrt(m.confidence) / o.marker_sigma_px;
      const Eigen::Vector2d pixel = camera.project(X);
      l.r.segment<2>(row) = s * (pixel - m.pixel);
      if (jacobian) {
        l.A.middleRows<2>(row).noalias() = s * camera.projectionJacobian(X) * dX;
        if (im.refine_focal) l.A.block<2, 1>(row, 6) = s * (pixel - principal(camera));
      }
      row += 2;
    }
    if (pairs) {
      double pair_total = 0;
      for (const SilhouetteCorrespondence& pair : *im.pairs) pair_total += pair.weight;
      const double scale = pair_total > 0 ? o.silhouette_weight * l.marker_total / pair_total : 0;
      std::vector<int> one(1);
      for (const SilhouetteCorrespondence& pair : *im.pairs) {
        one[0] = pair.vertex;
        const Eigen::Vector3d X = point(one, nullptr, world_from_body, l, jacobian);
        const Eigen::Vector2d pixel = camera.project(X);
        const double d = pair.image_normal.dot(pixel - pair.image_px);
        const double w = scale * pair.weight * (d < 0 ? o.silhouette_inside_weight : 1.0);
        const double s = std::sqrt(w) / o.marker_sigma_px;
        l.r(row) = s * d;
        if (jacobian) {
          l.A.row(row).noalias() =
              s * (pair.image_normal.transpose() * camera.projectionJacobian(X)) * dX;
          if (im.refine_focal) l.A(row, 6) = s * pair.image_normal.dot(pixel - principal(camera));
        }
        ++row;
      }
    }
    if (!l.contact.empty()) {
      const double s =
          std::sqrt(l.marker_total / static_cast<double>(l.contact.size())) / o.floor_sigma_m;
      std::vector<int> one(1);
      for (int v : l.contact) {
        one[0] = v;
        const Eigen::Vector3d X = point(one, nullptr, world_from_body, l, jacobian);
        l.r(row) = s * im.floor->up.dot(X - im.floor->point);
        if (jacobian) l.A.row(row).noalias() = s * im.floor->up.transpose() * dX;
        ++row;
      }
    }
    return l.r.squaredNorm();
  }

  static Eigen::Vector2d principal(const ImageCamera& camera) {
    return camera.isPerspective() ? Eigen::Vector2d(camera.K(0, 2), camera.K(1, 2))
                                  : camera.principal_px;
  }
  // The focal prior's cost of a camera.
  static double focalCost(const RefinementImage& im, const ImageCamera& camera,
                          const ModelRefinementOptions& o, double marker_total) {
    if (!im.refine_focal || !(im.focal_prior_px > 0)) return 0.0;
    const double z = std::log(camera.K(0, 0) / im.focal_prior_px) / im.focal_prior_log_sd;
    return o.focal_prior_weight * marker_total * z * z;
  }
  static ImageCamera scaledFocal(const ImageCamera& camera, double log_scale) {
    ImageCamera out = camera;
    const double s = std::exp(log_scale);
    out.K(0, 0) *= s;
    out.K(0, 1) *= s;
    out.K(1, 1) *= s;
    return out;
  }

  // The priors' and the stature's cost at (x, ys).
  double priorCost(const ShapeCoefficients& x, const std::vector<const PoseCoefficients*>& ys,
                   const ModelRefinementOptions& o, std::optional<double> height_m,
                   double marker_total) const {
    double cost = 0;
    const Eigen::VectorXd& sv = model.shapeVariances();
    for (int c : shape_columns) cost += o.shape_prior_weight * x.x(c) * x.x(c) / sv(c);
    const Eigen::VectorXd& pv = model.poseVariances();
    for (const PoseCoefficients* y : ys) {
      for (int c : pose_columns)
        cost += o.pose_prior_weight * y->y(c) * y->y(c) / std::max(pv(c), 1e-12);
    }
    if (height_m) {
      const double r = (height.offset + height.gradient.dot(x.x) - *height_m) / o.height_sigma_m;
      cost += marker_total * r * r;
    }
    return cost;
  }
};

ModelRefiner::ModelRefiner(const BilinearModel& model) : impl_(std::make_unique<Impl>(model)) {}
ModelRefiner::~ModelRefiner() = default;
void ModelRefiner::reset() { impl_->lambda = 1e-3; }

RefinementStep ModelRefiner::step(std::vector<RefinementImage>& images, ShapeCoefficients& x,
                                  const ModelRefinementOptions& o,
                                  std::optional<double> person_height_m) {
  o.Check();
  Impl& m = *impl_;
  const BilinearModel& model = m.model;
  for (size_t i = 0; i < images.size(); ++i) {
    const RefinementImage& im = images[i];
    if (!im.camera || !im.markers || !im.points || !im.y || !im.world_from_body ||
        im.points->size() != im.markers->size()) {
      throw Error("ModelRefiner::step: image " + std::to_string(i) +
                  " lacks its camera, markers, their body points or its coefficients");
    }
    if (im.refine_focal && !im.camera->isPerspective()) {
      throw Error("ModelRefiner::step: image " + std::to_string(i) +
                  ": an orthographic camera has no focal length to refine");
    }
    if (im.refine_focal && im.focal_prior_px > 0 && !(im.focal_prior_log_sd > 0)) {
      throw Error("ModelRefiner::step: image " + std::to_string(i) +
                  ": the focal prior's focal_prior_log_sd must be > 0");
    }
  }
  if (person_height_m) {
    if (!model.hasMeasurementRegressor()) {
      throw Error("ModelRefiner::step: a person's height needs the model's measurement regressor");
    }
  }
  m.select(o);
  constexpr int kRigid = Impl::kRigid;
  const int ns = m.ns(), np = m.np(), nl = m.localCount();
  const int I = static_cast<int>(images.size());
  const int n = ns + I * (kRigid + np);
  auto offset = [&](int i) { return ns + i * (kRigid + np); };
  m.linear.resize(images.size());
  m.H.setZero(n, n);
  m.g.setZero(n);
  RefinementStep result;
  double marker_total = 0;
  std::vector<const PoseCoefficients*> ys;
  // Linearise every image at its current body.
  for (int i = 0; i < I; ++i) {
    const RefinementImage& im = images[i];
    Impl::Linear& l = m.linear[i];
    m.pose(x, *im.y, *im.world_from_body, l);
    m.chooseContacts(im, o, l);
    m.chooseRows(im, l);
    model.vertexJacobian(x, *im.y, m.shape_columns, m.pose_columns, l.rows, m.workspace, l.Jv);
    result.cost_before += m.residuals(im, *im.camera, o, l, *im.world_from_body, true);
    marker_total += l.marker_total;
    ys.push_back(im.y);
    // Scatter the image's normal equations: its own block, and the shared shape's.
    const Eigen::MatrixXd AtA = l.A.transpose() * l.A;
    const Eigen::VectorXd Atr = l.A.transpose() * l.r;
    const int off = offset(i);
    auto global = [&](int local) {
      return local < kRigid
                 ? off + local
                 : (local < kRigid + ns ? local - kRigid : off + kRigid + (local - kRigid - ns));
    };
    for (int a = 0; a < nl; ++a) {
      m.g(global(a)) += Atr(a);
      for (int b = 0; b < nl; ++b) m.H(global(a), global(b)) += AtA(a, b);
    }
  }
  marker_total /= std::max(1, I);
  result.cost_before += m.priorCost(x, ys, o, person_height_m, marker_total);
  // Priors (diagonal) and the stature (a rank-one row on the shape).
  const Eigen::VectorXd& sv = model.shapeVariances();
  for (int j = 0; j < ns; ++j) {
    const int c = m.shape_columns[j];
    m.H(j, j) += o.shape_prior_weight / sv(c);
    m.g(j) += o.shape_prior_weight * x.x(c) / sv(c);
  }
  const Eigen::VectorXd& pv = model.poseVariances();
  for (int i = 0; i < I; ++i) {
    const RefinementImage& im = images[i];
    const int off = offset(i);
    for (int j = 0; j < np; ++j) {
      const int c = m.pose_columns[j];
      const double w = o.pose_prior_weight / std::max(pv(c), 1e-12);
      m.H(off + kRigid + j, off + kRigid + j) += w;
      m.g(off + kRigid + j) += w * im.y->y(c);
    }
    result.cost_before += Impl::focalCost(im, *im.camera, o, marker_total);
    if (!im.refine_focal) {
      m.H(off + 6, off + 6) += 1.0;  // its column is zero: the step leaves it at 0
    } else if (im.focal_prior_px > 0) {
      const double w =
          o.focal_prior_weight * marker_total / (im.focal_prior_log_sd * im.focal_prior_log_sd);
      m.H(off + 6, off + 6) += w;
      m.g(off + 6) += w * std::log(im.camera->K(0, 0) / im.focal_prior_px);
    }
  }
  if (person_height_m) {
    Eigen::VectorXd a(ns);
    for (int j = 0; j < ns; ++j) a(j) = m.height.gradient(m.shape_columns[j]) / o.height_sigma_m;
    const double r =
        (m.height.offset + m.height.gradient.dot(x.x) - *person_height_m) / o.height_sigma_m;
    m.H.topLeftCorner(ns, ns).noalias() += marker_total * a * a.transpose();
    m.g.head(ns) += marker_total * r * a;
  }
  // Levenberg-Marquardt: damp the diagonal until the step lowers the cost. The damping
  // carries over between steps (a tenth of the last accepted one), so a fit that needed
  // heavy damping does not spend its tries finding it again.
  const Eigen::VectorXd diagonal = m.H.diagonal().cwiseMax(1e-9);
  double& lambda = m.lambda;
  ShapeCoefficients x_try;
  std::vector<PoseCoefficients> y_try(images.size());
  std::vector<Eigen::Isometry3d> g_try(images.size());
  std::vector<ImageCamera> camera_try(images.size());
  for (int t = 0; t < o.max_tries; ++t, lambda = std::min(lambda * 10, 1e6)) {
    result.tries = t + 1;
    Eigen::MatrixXd damped = m.H;
    damped.diagonal() += lambda * diagonal;
    m.delta = damped.ldlt().solve(-m.g);
    if (!m.delta.allFinite()) continue;
    x_try = x;
    for (int j = 0; j < ns; ++j) x_try.x(m.shape_columns[j]) += m.delta(j);
    double cost = 0;
    std::vector<const PoseCoefficients*> ys_try;
    for (int i = 0; i < I; ++i) {
      const RefinementImage& im = images[i];
      const int off = offset(i);
      y_try[i] = *im.y;
      for (int j = 0; j < np; ++j) y_try[i].y(m.pose_columns[j]) += m.delta(off + kRigid + j);
      g_try[i] = *im.world_from_body;
      g_try[i].linear() =
          rotationFromVector(m.delta.segment<3>(off)) * im.world_from_body->linear();
      g_try[i].translation() += m.delta.segment<3>(off + 3);
      camera_try[i] =
          im.refine_focal ? Impl::scaledFocal(*im.camera, m.delta(off + 6)) : *im.camera;
      Impl::Linear& l = m.linear[i];
      m.pose(x_try, y_try[i], g_try[i], l);
      cost += m.residuals(im, camera_try[i], o, l, g_try[i], false);
      cost += Impl::focalCost(im, camera_try[i], o, marker_total);
      ys_try.push_back(&y_try[i]);
    }
    cost += m.priorCost(x_try, ys_try, o, person_height_m, marker_total);
    if (std::isfinite(cost) && cost < result.cost_before) {
      lambda = std::max(lambda / 10, 1e-6);
      result.cost_after = cost;
      result.accepted = true;
      x = x_try;
      for (int i = 0; i < I; ++i) {
        *images[i].y = y_try[i];
        *images[i].world_from_body = g_try[i];
        *images[i].camera = camera_try[i];
      }
      return result;
    }
  }
  result.cost_after = result.cost_before;
  return result;
}

}  // namespace embody
