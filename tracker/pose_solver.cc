#include "tracker/pose_solver.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "model/rotation.h"

namespace embody {
namespace {

// q as a rotation vector (radians): twice its log-quaternion.
Eigen::Vector3d rotationVector(const Eigen::Quaterniond& q) { return 2 * quaternionLog(q); }

}  // namespace

void PoseSolveOptions::Check() const {
  const auto positive = [](double v, const char* name) {
    if (!(v > 0) || !std::isfinite(v))
      throw Error(std::string("PoseSolveOptions: ") + name + " must be positive");
  };
  if (rounds < 1) throw Error("PoseSolveOptions: rounds must be at least 1");
  if (steps_per_round < 1) throw Error("PoseSolveOptions: steps_per_round must be at least 1");
  positive(silhouette_sigma_px, "silhouette_sigma_px");
  positive(silhouette_pairs, "silhouette_pairs");
  positive(marker_sigma_px, "marker_sigma_px");
  if (!(silhouette_inside_weight >= 0 && silhouette_inside_weight <= 1))
    throw Error("PoseSolveOptions: silhouette_inside_weight must be in [0, 1]");
  if (floor_contact_vertices < 1)
    throw Error("PoseSolveOptions: floor_contact_vertices must be at least 1");
  positive(floor_sigma_m, "floor_sigma_m");
  positive(temporal_rotation_sd_rad, "temporal_rotation_sd_rad");
  positive(temporal_offset_sd_m, "temporal_offset_sd_m");
  positive(rest_rotation_sd_rad, "rest_rotation_sd_rad");
  if (!(damping >= 0)) throw Error("PoseSolveOptions: damping must be >= 0");
  positive(max_step_rad, "max_step_rad");
  positive(max_step_m, "max_step_m");
  silhouette.Check();
  correspondence.Check();
}

// Buffers of the residuals' evaluation: the weighted Jacobian rows and residuals,
// gathered so that the normal equations are one symmetric rank-k update (a blocked
// product) instead of one rank-1 update per row.
struct PoseSolverWorkspace {
  Eigen::Matrix<double, 3, Eigen::Dynamic> vertex_jacobian, keypoint_jacobian;
  Eigen::Matrix<double, 1, Eigen::Dynamic> row;
  Eigen::MatrixXd rows;
  Eigen::VectorXd values;
};

PoseSolver::PoseSolver(const BilinearModel& model)
    : model_(model), workspace_(std::make_unique<PoseSolverWorkspace>()) {}
PoseSolver::~PoseSolver() = default;

namespace {

// The frame's residuals at one pose, and (with `normal`) their normal equations: what a
// damped step needs, and what its acceptance compares.
struct Residuals {
  const PoseSolveOptions& options;
  const PoseSolveFrame& frame;
  const std::vector<SilhouetteCorrespondence>& pairs;
  double pair_scale;  // the cap on the pairs' summed weight
  const RigPose& prediction;
  const BilinearModel& model;
  const std::vector<int>& contacts;  // floor contact vertices (with frame.floor)

  // Sum of squared weighted residuals; J^T J (lower triangle) and J^T r when `normal` is
  // set.
  double evaluate(const SkinnedBody& body, Eigen::MatrixXd* normal, Eigen::VectorXd* gradient,
                  PoseSolverWorkspace& ws) const {
    const int P = body.parameterCount();
    auto& vertex_jacobian = ws.vertex_jacobian;
    auto& keypoint_jacobian = ws.keypoint_jacobian;
    auto& row = ws.row;
    Eigen::Index filled = 0;
    if (normal) {
      const Eigen::Index count = static_cast<Eigen::Index>(pairs.size() + 2 * frame.markers.size() +
                                                           (frame.floor ? contacts.size() : 0));
      // Grown, never shrunk: the rows in use are the top `filled`.
      if (ws.rows.rows() < count || ws.rows.cols() != P) {
        ws.rows.resize(count + count / 4 + 16, P);
        ws.values.resize(ws.rows.rows());
      }
    }
    double cost = 0;
    const ImageCamera& camera = *frame.camera;
    const Vertices& V = body.vertices();
    const auto addRow = [&](double r, double weight) {
      // row holds d r / d params (unweighted); weight multiplies the squared residual.
      cost += weight * r * r;
      if (!normal) return;
      const double s = std::sqrt(weight);
      ws.rows.row(filled) = s * row;
      ws.values[filled] = s * r;
      ++filled;
    };
    // Silhouette pairs: the vertex's projection along the image normal.
    for (const SilhouetteCorrespondence& c : pairs) {
      const Eigen::Vector3d v = V.row(c.vertex).transpose();
      const Eigen::Vector2d px = camera.project(v);
      const double r = c.image_normal.dot(px - c.image_px) / options.silhouette_sigma_px;
      // Inside or out by the pair's distance when it was found (fixed for the round, so
      // that the cost stays smooth).
      const double weight = c.weight * pair_scale *
                            (c.signed_distance_px < 0 ? options.silhouette_inside_weight : 1.0);
      if (normal) {
        body.vertexJacobian(c.vertex, vertex_jacobian);
        row.noalias() = (c.image_normal.transpose() * camera.projectionJacobian(v)) *
                        vertex_jacobian / options.silhouette_sigma_px;
      }
      addRow(r, weight);
    }
    // Markers: the regressed keypoint's projection, both image axes.
    for (const PoseMarker& m : frame.markers) {
      const auto& weights = model.keypointWeights(m.keypoint);
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (const auto& [v, w] : weights) p += w * V.row(v).transpose();
      const Eigen::Vector2d e = (camera.project(p) - m.pixel) / options.marker_sigma_px;
      if (normal) {
        keypoint_jacobian.setZero(3, P);
        for (const auto& [v, w] : weights) {
          body.vertexJacobian(v, vertex_jacobian);
          keypoint_jacobian += w * vertex_jacobian;
        }
      }
      const Eigen::Matrix<double, 2, 3> pj = camera.projectionJacobian(p);
      for (int axis = 0; axis < 2; ++axis) {
        if (normal) row.noalias() = pj.row(axis) * keypoint_jacobian / options.marker_sigma_px;
        addRow(e[axis], m.confidence);
      }
    }
    // The floor: the contact vertices' heights above it.
    if (frame.floor) {
      const Eigen::Vector3d up = frame.floor->up;
      const double weight = 1.0 / contacts.size();
      for (int v : contacts) {
        const double r = up.dot(V.row(v).transpose() - frame.floor->point) / options.floor_sigma_m;
        if (normal) {
          body.vertexJacobian(v, vertex_jacobian);
          row.noalias() = up.transpose() * vertex_jacobian / options.floor_sigma_m;
        }
        addRow(r, weight);
      }
    }
    if (normal) {
      normal->setZero(P, P);
      normal->selfadjointView<Eigen::Lower>().rankUpdate(ws.rows.topRows(filled).transpose());
      gradient->noalias() = ws.rows.topRows(filled).transpose() * ws.values.head(filled);
    }
    // Priors, in the tangent space of each tracked bone (exact to first order).
    const RigPose& pose = body.pose();
    const auto& tracked = body.trackedBoneIndices();
    const auto addPrior = [&](int column, const Eigen::Vector3d& e, double sd) {
      cost += e.squaredNorm() / (sd * sd);
      if (!normal) return;
      for (int a = 0; a < 3; ++a) {
        (*normal)(column + a, column + a) += 1 / (sd * sd);
        (*gradient)[column + a] += e[a] / (sd * sd);
      }
    };
    addPrior(0, pose.root_offset_m - prediction.root_offset_m, options.temporal_offset_sd_m);
    for (size_t i = 0; i < tracked.size(); ++i) {
      const int b = tracked[i], column = 3 + 3 * static_cast<int>(i);
      addPrior(column,
               rotationVector(prediction.bone_rotations[b].conjugate() * pose.bone_rotations[b]),
               options.temporal_rotation_sd_rad);
      if (!body.turnsARoot(b))  // a root bone's rotation is the body's heading: free
        addPrior(column, rotationVector(pose.bone_rotations[b]), options.rest_rotation_sd_rad);
    }
    return cost;
  }
};

}  // namespace

PoseSolveReport PoseSolver::solve(const PoseSolveFrame& frame, SkinnedBody& body, RigPose& pose,
                                  const PoseSolveOptions& options) {
  options.Check();
  if (frame.camera == nullptr || frame.silhouette == nullptr)
    throw Error("PoseSolver::solve: a frame needs a camera and a silhouette");
  for (const PoseMarker& m : frame.markers) {
    if (m.keypoint < 0 || m.keypoint >= static_cast<int>(model_.keypointNames().size()))
      throw Error("PoseSolver::solve: marker keypoint " + std::to_string(m.keypoint) +
                  " is not one of the model's");
  }
  const ImageCamera& camera = *frame.camera;
  matcher_.setImage(*frame.silhouette, camera, frame.valid_region, options.correspondence);
  prediction_.bone_rotations.resize(pose.bone_rotations.size());
  std::copy(pose.bone_rotations.begin(), pose.bone_rotations.end(),
            prediction_.bone_rotations.begin());
  prediction_.root_offset_m = pose.root_offset_m;
  trial_.bone_rotations.resize(pose.bone_rotations.size());

  PoseSolveReport report;
  double lambda = options.damping;
  for (int round = 0; round < options.rounds; ++round) {
    body.setPose(pose);
    model_silhouette_.compute(body.vertices(), model_.triangles(), camera, options.silhouette);
    matcher_.match(model_silhouette_.outline(), pairs_);
    double total_weight = 0;
    for (const SilhouetteCorrespondence& c : pairs_) total_weight += c.weight;
    const double pair_scale =
        total_weight > options.silhouette_pairs ? options.silhouette_pairs / total_weight : 1.0;
    contacts_.clear();
    if (frame.floor) {  // the lowest vertices now: the feet that stand
      const Vertices& V = body.vertices();
      heights_.resize(V.rows());
      for (Eigen::Index v = 0; v < V.rows(); ++v)
        heights_[v] = {frame.floor->up.dot(V.row(v).transpose()), static_cast<int>(v)};
      const int k = std::min<int>(options.floor_contact_vertices, static_cast<int>(V.rows()));
      std::partial_sort(heights_.begin(), heights_.begin() + k, heights_.end());
      for (int i = 0; i < k; ++i) contacts_.push_back(heights_[i].second);
    }
    const Residuals residuals{options, frame, pairs_, pair_scale, prediction_, model_, contacts_};
    for (int s = 0; s < options.steps_per_round; ++s) {
      const double cost = residuals.evaluate(body, &normal_, &gradient_, *workspace_);
      if (round == options.rounds - 1 && s == 0) report.cost_before = cost;
      report.cost_after = cost;
      bool accepted = false;
      for (int attempt = 0; attempt < 4 && !accepted; ++attempt) {
        damped_ = normal_.selfadjointView<Eigen::Lower>();
        damped_.diagonal() *= 1 + lambda;
        damped_.diagonal().array() += 1e-9;
        ldlt_.compute(damped_);
        step_ = ldlt_.solve(-gradient_);
        // A trust region: the linearisation holds for small turns only, and a long step
        // that happens to lower the cost (a limb swung onto another part of the outline)
        // is how a track is lost.
        double longest = step_.head<3>().norm() / options.max_step_m;
        for (Eigen::Index i = 3; i + 2 < step_.size(); i += 3)
          longest = std::max(longest, step_.segment<3>(i).norm() / options.max_step_rad);
        if (longest > 1) step_ /= longest;
        std::copy(pose.bone_rotations.begin(), pose.bone_rotations.end(),
                  trial_.bone_rotations.begin());
        trial_.root_offset_m = pose.root_offset_m;
        body.applyStep(step_, trial_);
        body.setPose(trial_);
        const double trial_cost = residuals.evaluate(body, nullptr, nullptr, *workspace_);
        if (trial_cost < cost) {
          std::copy(trial_.bone_rotations.begin(), trial_.bone_rotations.end(),
                    pose.bone_rotations.begin());
          pose.root_offset_m = trial_.root_offset_m;
          report.cost_after = trial_cost;
          lambda = std::max(lambda / 3, 1e-6);
          accepted = true;
        } else {
          lambda *= 4;
        }
      }
      if (!accepted) {
        body.setPose(pose);
        break;
      }
    }
  }
  body.setPose(pose);
  report.pairs = static_cast<int>(pairs_.size());
  double sum = 0;
  for (const SilhouetteCorrespondence& c : pairs_) {
    const double d =
        c.image_normal.dot(camera.project(body.vertices().row(c.vertex).transpose()) - c.image_px);
    sum += d * d;
  }
  report.rms_distance_px = pairs_.empty() ? 0 : std::sqrt(sum / pairs_.size());
  return report;
}

}  // namespace embody
