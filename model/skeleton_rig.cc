#include "model/skeleton_rig.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace embody {

void SkeletonRig::check(int vertex_count, int bones, const std::string& what) const {
  if (bone_count != bones)
    throw Error(what + ": the rig has " + std::to_string(bone_count) + " bones, bone_names " +
                std::to_string(bones));
  const int N = static_cast<int>(nodes.size());
  for (int n = 0; n < N; ++n) {
    const Node& node = nodes[n];
    if (node.name.empty()) throw Error(what + ": rig node " + std::to_string(n) + " has no name");
    if (node.parent < -1 || node.parent >= n)
      throw Error(what + ": rig node '" + node.name + "' has parent " +
                  std::to_string(node.parent) + " (parents come before their children)");
    if (node.bone < -1 || node.bone >= bone_count)
      throw Error(what + ": rig node '" + node.name + "' has bone " + std::to_string(node.bone) +
                  " of " + std::to_string(bone_count));
  }
  if (vertexCount() != vertex_count || skin_offset.front() != 0)
    throw Error(what + ": the rig's skin has " + std::to_string(vertexCount()) + " rows for " +
                std::to_string(vertex_count) + " vertices");
  if (skin_node.size() != skin_weight.size() ||
      static_cast<size_t>(skin_offset.back()) != skin_node.size())
    throw Error(what + ": the rig's skin arrays disagree in length");
  for (int v = 0; v < vertex_count; ++v) {
    if (skin_offset[v + 1] <= skin_offset[v])
      throw Error(what + ": the rig's skin gives vertex " + std::to_string(v) + " no influence");
    double total = 0;
    for (int k = skin_offset[v]; k < skin_offset[v + 1]; ++k) {
      if (skin_node[k] < 0 || skin_node[k] >= N || !(skin_weight[k] > 0) ||
          !std::isfinite(skin_weight[k]))
        throw Error(what + ": the rig's skin of vertex " + std::to_string(v) +
                    " has a bad node or weight");
      total += skin_weight[k];
    }
    if (std::abs(total - 1) > 1e-4)
      throw Error(what + ": the rig's skin weights of vertex " + std::to_string(v) + " sum to " +
                  std::to_string(total));
  }
}

std::string nodeKeypointName(const std::string& node_name) { return "node:" + node_name; }

void rigTransforms(const SkeletonRig& rig, const Vertices& node_rest, const RigPose& pose,
                   std::vector<Eigen::Isometry3d>& out) {
  const size_t N = rig.nodes.size();
  if (node_rest.rows() != static_cast<Eigen::Index>(N))
    throw Error("rigTransforms: " + std::to_string(node_rest.rows()) + " node positions for " +
                std::to_string(N) + " nodes");
  if (pose.bone_rotations.size() != static_cast<size_t>(rig.bone_count))
    throw Error("rigTransforms: " + std::to_string(pose.bone_rotations.size()) +
                " bone rotations for " + std::to_string(rig.bone_count) + " bones");
  if (out.size() != N) out.resize(N);
  // out[n] holds node n's global transform until its children are done... they come after
  // it, so keep the globals in the output and subtract the rest position at the end.
  for (size_t n = 0; n < N; ++n) {
    const SkeletonRig::Node& node = rig.nodes[n];
    const Eigen::Vector3d p = node_rest.row(n).transpose();
    Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
    if (node.bone >= 0) local.linear() = pose.bone_rotations[node.bone].toRotationMatrix();
    if (node.parent < 0) {
      local.translation() = p + pose.root_offset_m;
      out[n] = local;
    } else {
      local.translation() = p - node_rest.row(node.parent).transpose();
      out[n] = out[node.parent] * local;
    }
  }
  for (size_t n = 0; n < N; ++n)
    out[n] = out[n] * Eigen::Translation3d(-Eigen::Vector3d(node_rest.row(n).transpose()));
}

void skinVertices(const SkeletonRig& rig, const Vertices& rest,
                  const std::vector<Eigen::Isometry3d>& transforms, Vertices& posed) {
  if (rest.rows() != rig.vertexCount())
    throw Error("skinVertices: " + std::to_string(rest.rows()) + " vertices, the rig skins " +
                std::to_string(rig.vertexCount()));
  if (transforms.size() != rig.nodes.size())
    throw Error("skinVertices: " + std::to_string(transforms.size()) + " transforms for " +
                std::to_string(rig.nodes.size()) + " nodes");
  if (posed.rows() != rest.rows()) posed.resize(rest.rows(), 3);
  for (Eigen::Index v = 0; v < rest.rows(); ++v) {
    Eigen::Matrix<double, 3, 4> blend = Eigen::Matrix<double, 3, 4>::Zero();
    for (int k = rig.skin_offset[v]; k < rig.skin_offset[v + 1]; ++k)
      blend += static_cast<double>(rig.skin_weight[k]) *
               transforms[rig.skin_node[k]].matrix().topRows<3>();
    posed.row(v) = (blend.leftCols<3>() * rest.row(v).transpose() + blend.col(3)).transpose();
  }
}

nlohmann::json rigToJson(const SkeletonRig& rig) {
  nlohmann::json nodes = nlohmann::json::array();
  for (const SkeletonRig::Node& n : rig.nodes)
    nodes.push_back({{"name", n.name}, {"parent", n.parent}, {"bone", n.bone}});
  return {{"nodes", nodes},
          {"bone_count", rig.bone_count},
          {"skin",
           {{"offset", rig.skin_offset}, {"node", rig.skin_node}, {"weight", rig.skin_weight}}}};
}

SkeletonRig rigFromJson(const nlohmann::json& j, int vertex_count, int bones,
                        const std::string& what) {
  SkeletonRig rig;
  try {
    for (const nlohmann::json& n : j.at("nodes"))
      rig.nodes.push_back(
          {n.at("name").get<std::string>(), n.at("parent").get<int>(), n.at("bone").get<int>()});
    rig.bone_count = j.at("bone_count").get<int>();
    const nlohmann::json& skin = j.at("skin");
    rig.skin_offset = skin.at("offset").get<std::vector<int>>();
    rig.skin_node = skin.at("node").get<std::vector<int>>();
    rig.skin_weight = skin.at("weight").get<std::vector<float>>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(what + ": field 'rig' is malformed: " + e.what());
  }
  if (rig.skin_offset.empty()) throw Error(what + ": field 'rig.skin.offset' is empty");
  rig.check(vertex_count, bones, what);
  return rig;
}

}  // namespace embody
