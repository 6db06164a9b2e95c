#include "body/keypoints.h"

#include "core/error.h"

namespace embody {
namespace {

int boneNode(const Skeleton& skeleton, const std::string& bone, bool tail) {
  const int b = skeleton.findBone(bone);
  if (b < 0) throw Error("COCO keypoints: the skeleton lacks bone '" + bone + "'");
  return tail ? skeleton.bones[b].tail_node : skeleton.bones[b].head_node;
}

}  // namespace

const std::vector<std::string>& cocoKeypointNames() {
  static const std::vector<std::string> names = {
      "nose",           "left_eye",   "right_eye",   "left_ear",   "right_ear",   "left_shoulder",
      "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
      "right_hip",      "left_knee",  "right_knee",  "left_ankle", "right_ankle"};
  return names;
}

CocoKeypoints::CocoKeypoints(const MakehumanData& data) {
  const Skeleton& sk = data.skeleton;
  node_ = {boneNode(sk, "special03", true), -1, -1, -1, -1};
  for (const char* bone :
       {"upperarm01", "lowerarm01", "wrist", "upperleg01", "lowerleg01", "foot"}) {
    node_.push_back(boneNode(sk, std::string(bone) + ".L", false));
    node_.push_back(boneNode(sk, std::string(bone) + ".R", false));
  }
  vertices_.resize(kCocoKeypointCount);
  skin_.resize(kCocoKeypointCount);
  const BaseMesh& mesh = data.mesh;
  // The eyes: the most forward vertex of each eyeball helper on the unshaped base mesh.
  for (int side = 0; side < 2; ++side) {
    const double sign = side == 0 ? 1.0 : -1.0;  // the person's left is +x
    const std::string material = side == 0 ? "helper-l-eye" : "helper-r-eye";
    int apex = -1;
    for (Eigen::Index t = 0; t < mesh.triangles.rows(); ++t) {
      if (mesh.material_names.at(mesh.triangle_material[t]) != material) continue;
      for (int c = 0; c < 3; ++c) {
        const int v = mesh.triangles(t, c);
        if (sign * mesh.vertices(v, 0) > 0 &&
            (apex < 0 || mesh.vertices(v, 2) > mesh.vertices(apex, 2)))
          apex = v;
      }
    }
    if (apex < 0) throw Error("COCO keypoints: the base mesh has no material '" + material + "'");
    vertices_[1 + side] = {apex};
  }
  // The outer ears on the unshaped base mesh, between the head joint's height and 1.5 cm
  // above the eyes' centres.
  const Vertices joints = sk.jointPositions(mesh.vertices);
  const double low = joints(boneNode(sk, "head", false), 1);
  const double high = joints(boneNode(sk, "eye.L", false), 1) + 0.015;
  for (int side = 0; side < 2; ++side) {
    const double sign = side == 0 ? 1.0 : -1.0;
    std::vector<int>& ear = vertices_[3 + side];
    for (int v = 0; v < mesh.body_vertex_count; ++v) {
      const auto p = mesh.vertices.row(v);
      if (p(1) > low && p(1) < high && sign * p(0) > kEarMinHalfWidthM) ear.push_back(v);
    }
    if (ear.empty()) throw Error("COCO keypoints: no outer-ear vertices found");
  }
  for (int k = 1; k <= 4; ++k) skin_[k] = selectSkin(mesh.skin, vertices_[k]);
}

void CocoKeypoints::posed(const ShapedBody& body, const std::vector<Eigen::Isometry3d>& transforms,
                          Vertices& out) const {
  out.resize(kCocoKeypointCount, 3);
  const Vertices joints = poseJoints(transforms, body.joint_rest);
  Vertices rest, skinned;
  for (int k = 0; k < kCocoKeypointCount; ++k) {
    if (node_[k] >= 0) {
      out.row(k) = joints.row(node_[k]);
      continue;
    }
    const std::vector<int>& ids = vertices_[k];
    rest.resize(static_cast<Eigen::Index>(ids.size()), 3);
    for (size_t i = 0; i < ids.size(); ++i) rest.row(i) = body.rest_vertices.row(ids[i]);
    skinPoints(rest, skin_[k], transforms, skinned);
    out.row(k) = skinned.colwise().mean();
  }
}

}  // namespace embody
