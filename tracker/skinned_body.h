// A body of known shape posed by its skeleton rig (model/skeleton_rig.h), with the
// derivatives of its vertices and nodes in closed form: what the tracker's per-frame pose
// solve needs. Posing costs one pass over the skin (microseconds), where the bilinear
// model's synthesis costs a Poisson solve (0.76 ms) and its Jacobian one per coefficient.
//
// The unknowns of a pose are the root offset (3, metres) and, per tracked bone, a small
// rotation (3, radians) applied in the bone's own frame: R_b <- R_b exp([d_b]x). The other
// bones keep the rotation the pose holds. Frames: the rig's (metres, y up); the tracker
// places the body in its world through the root bone's rotation and the offset.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "model/skeleton_rig.h"

namespace embody {

// The bones a tracker turns by default: the root, the spine, neck and head, the clavicles,
// upper and lower arms, wrists, upper and lower legs and feet of MakeHuman's skeleton (the
// joints the database varies, synth/database_builder.cc). Their rig indices; throws
// embody::Error naming a bone the rig's names lack.
std::vector<int> trackedBones(const std::vector<std::string>& bone_names);

class SkinnedBody {
 public:
  // `rig` is borrowed and must outlive this. Throws embody::Error on an empty rig or a
  // tracked bone out of range or repeated.
  SkinnedBody(const SkeletonRig& rig, std::vector<int> tracked_bones);

  // The shape: the rest mesh (#V x 3, the rig's vertices) and its nodes' rest positions
  // (#nodes x 3, BilinearModel::rigNodeRest). Throws embody::Error on wrong sizes.
  void setRest(const Vertices& rest_mesh, const Vertices& node_rest);
  // Poses the body: transforms, node positions and (with vertices) the skinned mesh.
  // Allocates nothing once the sizes are set. Throws embody::Error before setRest or on
  // a pose with the wrong bone count.
  void setPose(const RigPose& pose, bool vertices = true);

  const RigPose& pose() const { return pose_; }
  const Vertices& vertices() const { return posed_; }    // #V x 3, after setPose
  const Vertices& nodes() const { return node_posed_; }  // #nodes x 3, after setPose
  const std::vector<int>& trackedBoneIndices() const { return tracked_; }
  // True when `bone` turns a root node (the body's heading, which no prior holds).
  bool turnsARoot(int bone) const;
  // 3 (the root offset) + 3 per tracked bone.
  int parameterCount() const { return 3 + 3 * static_cast<int>(tracked_.size()); }

  // d(vertex v) / d(parameters) at the current pose into `out` (3 x parameterCount(),
  // resized only when its size differs).
  void vertexJacobian(int v, Eigen::Matrix<double, 3, Eigen::Dynamic>& out) const;
  // d(node n's position) / d(parameters), the same way.
  void nodeJacobian(int n, Eigen::Matrix<double, 3, Eigen::Dynamic>& out) const;

  // `pose` moved by `step` (parameterCount()): the offset plus step[0..2], each tracked
  // bone's rotation times exp([step_b]x).
  void applyStep(const Eigen::VectorXd& step, RigPose& pose) const;

 private:
  // Adds -[p - c_a]x R_a, times `weight`, for every tracked ancestor a of node n (n
  // itself included), and `weight` times the identity for the offset.
  void addCarried(int n, const Eigen::Vector3d& p, double weight,
                  Eigen::Matrix<double, 3, Eigen::Dynamic>& out) const;

  const SkeletonRig& rig_;
  std::vector<int> tracked_;
  std::vector<int> node_column_;  // per node: its bone's first column, or -1 (untracked)
  std::vector<bool> root_bone_;   // per bone: it turns a root node
  Vertices rest_, node_rest_, posed_, node_posed_;
  std::vector<Eigen::Isometry3d> transforms_;
  RigPose pose_;
  bool has_rest_ = false, has_pose_ = false;
};

}  // namespace embody
