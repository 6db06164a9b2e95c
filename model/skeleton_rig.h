// A skeleton rig over the model's mesh: the skeleton's nodes (joints) with their parents,
// the bone whose rotation turns each node, and linear-blend skin weights of every vertex
// over the nodes. It is the rig that posed the database's bodies (MakeHuman's default
// skeleton, synth/database_builder.h), carried through the database into the model, so
// that the tracker can pose a body of known shape by skinning (a few microseconds per
// vertex, with analytic derivatives) instead of a Poisson rebuild per pose. A node's rest
// position is regressed from the rest mesh (the model's keypoint named
// nodeKeypointName(node)).
//
// Frames as MakeHuman's (body/body.h): metres, y up, the body faces +z. A bone's rotation
// is relative to its rest orientation in a world-aligned joint frame (BVH's convention):
// node n's transform is global(parent) * [R_bone(n) | rest(n) - rest(parent)], and a
// vertex moves by sum_n w_n global(n) * (v - rest(n)).
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace embody {

struct SkeletonRig {
  struct Node {
    std::string name;
    int parent = -1;  // node index, parents before children; -1 for a root
    int bone = -1;    // the bone whose rotation this node takes, or -1 (a tail: no rotation)
  };
  std::vector<Node> nodes;
  int bone_count = 0;  // bone rotations a pose has (a database's bone_names)
  // Skin weights, compressed rows: vertex v's influences are skin_node / skin_weight
  // [skin_offset[v], skin_offset[v + 1]), weights > 0 summing to 1.
  std::vector<int> skin_offset{0};
  std::vector<int> skin_node;
  std::vector<float> skin_weight;

  bool empty() const { return nodes.empty(); }
  int vertexCount() const { return static_cast<int>(skin_offset.size()) - 1; }
  // Throws embody::Error starting with `what` unless bone_count is `bones` (the bone
  // rotations of the file's poses), the nodes are named, their parents come first, their
  // bones are below bone_count, and the skin has vertex_count rows of in-range nodes with
  // positive weights summing to 1 (1e-4).
  void check(int vertex_count, int bones, const std::string& what) const;
};

// The keypoint name under which a node's position is stored and regressed: "node:NAME".
std::string nodeKeypointName(const std::string& node_name);

// A pose of the rig: one rotation per bone (identity: the rest pose) and the root nodes'
// offset from their rest positions, metres.
struct RigPose {
  std::vector<Eigen::Quaterniond> bone_rotations;
  Eigen::Vector3d root_offset_m = Eigen::Vector3d::Zero();
};

// Each node's skinning transform for `pose`: node_from_rest[n] maps a rest point that
// moves rigidly with node n to its posed position. `node_rest` is #nodes x 3. Resizes
// `out` only when its size differs. Throws embody::Error on mismatched sizes.
void rigTransforms(const SkeletonRig& rig, const Vertices& node_rest, const RigPose& pose,
                   std::vector<Eigen::Isometry3d>& out);

// Linear blend skinning of `rest` (#V x 3) by the transforms into `posed` (resized to
// #V x 3 only when its size differs). Throws embody::Error on mismatched sizes.
void skinVertices(const SkeletonRig& rig, const Vertices& rest,
                  const std::vector<Eigen::Isometry3d>& transforms, Vertices& posed);

// The rig as JSON (nodes [{name, parent, bone}], bone_count, skin {offset, node, weight})
// and back; rigFromJson checks it (SkeletonRig::check) against vertex_count and bones.
nlohmann::json rigToJson(const SkeletonRig& rig);
SkeletonRig rigFromJson(const nlohmann::json& j, int vertex_count, int bones,
                        const std::string& what);

}  // namespace embody
