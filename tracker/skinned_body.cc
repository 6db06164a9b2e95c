#include "tracker/skinned_body.h"

#include <algorithm>

#include "core/error.h"
#include "core/rotation_vector.h"
#include "model/rotation.h"

namespace embody {

std::vector<int> trackedBones(const std::vector<std::string>& bone_names) {
  std::vector<int> bones;
  for (const char* name :
       {"root",         "spine05",      "spine04",      "spine03",    "spine02",    "spine01",
        "neck01",       "neck02",       "head",         "clavicle.L", "clavicle.R", "upperarm01.L",
        "upperarm01.R", "lowerarm01.L", "lowerarm01.R", "wrist.L",    "wrist.R",    "upperleg01.L",
        "upperleg01.R", "lowerleg01.L", "lowerleg01.R", "foot.L",     "foot.R"}) {
    const auto it = std::find(bone_names.begin(), bone_names.end(), name);
    if (it == bone_names.end())
      throw Error(std::string("trackedBones: the rig has no bone '") + name + "'");
    bones.push_back(static_cast<int>(it - bone_names.begin()));
  }
  return bones;
}

SkinnedBody::SkinnedBody(const SkeletonRig& rig, std::vector<int> tracked_bones)
    : rig_(rig), tracked_(std::move(tracked_bones)) {
  if (rig_.empty()) throw Error("SkinnedBody: the model has no rig");
  std::vector<int> bone_column(rig_.bone_count, -1);
  for (size_t i = 0; i < tracked_.size(); ++i) {
    const int b = tracked_[i];
    if (b < 0 || b >= rig_.bone_count)
      throw Error("SkinnedBody: tracked bone " + std::to_string(b) + " is not one of the rig's " +
                  std::to_string(rig_.bone_count));
    if (bone_column[b] >= 0)
      throw Error("SkinnedBody: bone " + std::to_string(b) + " is tracked twice");
    bone_column[b] = 3 + 3 * static_cast<int>(i);
  }
  root_bone_.assign(rig_.bone_count, false);
  for (const SkeletonRig::Node& node : rig_.nodes) {
    node_column_.push_back(node.bone >= 0 ? bone_column[node.bone] : -1);
    if (node.bone >= 0 && node.parent < 0) root_bone_[node.bone] = true;
  }
}

bool SkinnedBody::turnsARoot(int bone) const {
  return bone >= 0 && bone < rig_.bone_count && root_bone_[bone];
}

void SkinnedBody::setRest(const Vertices& rest_mesh, const Vertices& node_rest) {
  if (rest_mesh.rows() != rig_.vertexCount() || rest_mesh.cols() != 3)
    throw Error("SkinnedBody::setRest: a mesh of " + std::to_string(rest_mesh.rows()) +
                " vertices for a rig of " + std::to_string(rig_.vertexCount()));
  if (node_rest.rows() != static_cast<Eigen::Index>(rig_.nodes.size()) || node_rest.cols() != 3)
    throw Error("SkinnedBody::setRest: " + std::to_string(node_rest.rows()) +
                " node positions for a rig of " + std::to_string(rig_.nodes.size()));
  rest_ = rest_mesh;
  node_rest_ = node_rest;
  has_rest_ = true;
  if (has_pose_) setPose(pose_);
}

void SkinnedBody::setPose(const RigPose& pose, bool vertices) {
  if (!has_rest_) throw Error("SkinnedBody::setPose: no rest shape yet (setRest)");
  if (&pose != &pose_) {
    pose_.bone_rotations.resize(pose.bone_rotations.size());
    std::copy(pose.bone_rotations.begin(), pose.bone_rotations.end(), pose_.bone_rotations.begin());
    pose_.root_offset_m = pose.root_offset_m;
  }
  rigTransforms(rig_, node_rest_, pose_, transforms_);  // checks the bone count
  if (node_posed_.rows() != node_rest_.rows()) node_posed_.resize(node_rest_.rows(), 3);
  for (Eigen::Index n = 0; n < node_rest_.rows(); ++n)
    node_posed_.row(n) =
        (transforms_[n] * Eigen::Vector3d(node_rest_.row(n).transpose())).transpose();
  if (vertices) skinVertices(rig_, rest_, transforms_, posed_);
  has_pose_ = true;
}

void SkinnedBody::addCarried(int n, const Eigen::Vector3d& p, double weight,
                             Eigen::Matrix<double, 3, Eigen::Dynamic>& out) const {
  out.leftCols<3>().diagonal().array() += weight;
  for (int a = n; a >= 0; a = rig_.nodes[a].parent) {
    const int column = node_column_[a];
    if (column < 0) continue;
    const Eigen::Vector3d c = node_posed_.row(a).transpose();
    out.middleCols<3>(column) -= weight * skew(p - c) * transforms_[a].linear();
  }
}

void SkinnedBody::vertexJacobian(int v, Eigen::Matrix<double, 3, Eigen::Dynamic>& out) const {
  if (!has_pose_) throw Error("SkinnedBody::vertexJacobian: no pose yet (setPose)");
  if (v < 0 || v >= rest_.rows())
    throw Error("SkinnedBody::vertexJacobian: vertex " + std::to_string(v) + " out of range");
  if (out.cols() != parameterCount()) out.resize(3, parameterCount());
  out.setZero();
  const Eigen::Vector3d x = rest_.row(v).transpose();
  for (int k = rig_.skin_offset[v]; k < rig_.skin_offset[v + 1]; ++k) {
    const int n = rig_.skin_node[k];
    addCarried(n, transforms_[n] * x, rig_.skin_weight[k], out);
  }
}

void SkinnedBody::nodeJacobian(int n, Eigen::Matrix<double, 3, Eigen::Dynamic>& out) const {
  if (!has_pose_) throw Error("SkinnedBody::nodeJacobian: no pose yet (setPose)");
  if (n < 0 || n >= node_posed_.rows())
    throw Error("SkinnedBody::nodeJacobian: node " + std::to_string(n) + " out of range");
  if (out.cols() != parameterCount()) out.resize(3, parameterCount());
  out.setZero();
  addCarried(n, node_posed_.row(n).transpose(), 1.0, out);
}

void SkinnedBody::applyStep(const Eigen::VectorXd& step, RigPose& pose) const {
  if (step.size() != parameterCount())
    throw Error("SkinnedBody::applyStep: a step of " + std::to_string(step.size()) +
                " parameters, the body has " + std::to_string(parameterCount()));
  if (pose.bone_rotations.size() != static_cast<size_t>(rig_.bone_count))
    throw Error("SkinnedBody::applyStep: a pose of " + std::to_string(pose.bone_rotations.size()) +
                " bones, the rig has " + std::to_string(rig_.bone_count));
  pose.root_offset_m += step.head<3>();
  for (size_t i = 0; i < tracked_.size(); ++i) {
    Eigen::Quaterniond& q = pose.bone_rotations[tracked_[i]];
    q = (q * quaternionExp(0.5 * step.segment<3>(3 + 3 * i))).normalized();
  }
}

}  // namespace embody
