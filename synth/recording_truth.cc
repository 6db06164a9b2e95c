#include "synth/recording_truth.h"

#include <algorithm>

#include "capture/ply.h"
#include "core/error.h"

namespace embody {

Vertices recordedRestMesh(const BilinearModel& model, const Recording& recording) {
  if (!recording.subject || recording.subject->rest_mesh.empty())
    throw Error(recording.sidecar.string() + ": the recording has no rest mesh");
  const Mesh full = readPly(recording.resolve(recording.subject->rest_mesh));
  const std::vector<int>& full_vertex = model.fullVertex();
  Vertices rest(model.vertexCount(), 3);
  for (int v = 0; v < model.vertexCount(); ++v) {
    if (full_vertex[v] < 0 || full_vertex[v] >= full.vertices.rows())
      throw Error(recording.sidecar.string() + ": its rest mesh has " +
                  std::to_string(full.vertices.rows()) +
                  " vertices, not the full MakeHuman body the model maps to");
    rest.row(v) = full.vertices.row(full_vertex[v]);
  }
  return rest;
}

RigPose recordedRigPose(const BilinearModel& model, const FrameTruth& truth,
                        const Vertices& node_rest) {
  if (!model.hasRig()) throw Error("recordedRigPose: the model has no rig");
  if (!truth.root_position_m)
    throw Error("recordedRigPose: frame " + std::to_string(truth.index) + " has no root position");
  if (node_rest.rows() != static_cast<Eigen::Index>(model.rig().nodes.size()))
    throw Error("recordedRigPose: " + std::to_string(node_rest.rows()) +
                " rest nodes for a rig of " + std::to_string(model.rig().nodes.size()));
  RigPose pose;
  pose.bone_rotations.assign(model.rig().bone_count, Eigen::Quaterniond::Identity());
  const std::vector<std::string>& names = model.boneNames();
  for (const auto& [bone, q] : truth.pose) {
    const auto it = std::find(names.begin(), names.end(), bone);
    if (it != names.end()) pose.bone_rotations[it - names.begin()] = q;
  }
  // The rig's root is node 0 (parents come first).
  pose.root_offset_m = *truth.root_position_m - node_rest.row(0).transpose();
  return pose;
}

}  // namespace embody
