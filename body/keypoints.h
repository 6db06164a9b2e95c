// COCO's 17 body keypoints on MakeHuman bodies: the ground truth the bilinear model's
// keypoint regressor learns from (synth/database_builder.h stores it per database pair).
// Metres, the body's frame (y up, facing +z, the person's left +x: "left_*" is the .L
// side). Definitions, each a point that moves with the shaped, posed body:
//  - shoulder, elbow, wrist, hip, knee, ankle: the head joint of the MakeHuman bones
//    upperarm01, lowerarm01, wrist (MakeHuman's hand bone), upperleg01, lowerleg01, foot;
//  - eye: the most forward (+z) vertex of the eyeball helper (materials helper-l-eye /
//    helper-r-eye) on the unshaped base mesh: the cornea's apex, the pupil's centre,
//    where COCO's annotators click. (Not the eye bones' joints: eye.L's head is the
//    eyeball's centre, inside the head, and its tail floats 2 cm in front of the face,
//    where a regressor of body vertices missed it by 12-15 mm on every body.)
//  - nose: the tail of the bone special03, which is the base mesh's nose-tip vertex (the
//    most forward vertex of the head);
//  - ear: the centroid of the outer ear, a fixed set of base-mesh body vertices chosen
//    on the unshaped body (above the head joint, at most 1.5 cm above the eyes' centres,
//    more than kEarMinHalfWidthM from the mid-plane x = 0, where the skull reaches at
//    most 7.4 cm from it: about 105 vertices each side), shaped and skinned like the body. It lies
//    over the concha, about 1 cm lateral of the ear canal's entrance: the ear as an image shows it.
#pragma once

#include <string>
#include <vector>

#include "body/body.h"
#include "body/makehuman.h"

namespace embody {

inline constexpr int kCocoKeypointCount = 17;
inline constexpr double kEarMinHalfWidthM = 0.078;

// nose, left_eye, right_eye, left_ear, right_ear, left_shoulder, right_shoulder,
// left_elbow, right_elbow, left_wrist, right_wrist, left_hip, right_hip, left_knee,
// right_knee, left_ankle, right_ankle (COCO's order).
const std::vector<std::string>& cocoKeypointNames();

class CocoKeypoints {
 public:
  // Resolves the bones and the eye and ear vertices in `data`; throws embody::Error
  // naming a bone the skeleton lacks, a missing eye material or an ear with no vertices.
  explicit CocoKeypoints(const MakehumanData& data);

  const std::vector<std::string>& names() const { return cocoKeypointNames(); }
  // The 17 x 3 keypoints of a shaped body in a pose, given skinningTransforms(skeleton,
  // body.joint_rest, pose). `out` is resized.
  void posed(const ShapedBody& body, const std::vector<Eigen::Isometry3d>& transforms,
             Vertices& out) const;
  // Which skeleton node keypoint k is (-1 for the eyes and ears), and the base-mesh
  // vertices whose mean it is (empty for the skeleton's).
  int node(int k) const { return node_[k]; }
  const std::vector<int>& vertices(int k) const { return vertices_[k]; }

 private:
  std::vector<int> node_;                   // per keypoint
  std::vector<std::vector<int>> vertices_;  // per keypoint
  std::vector<SkinWeights> skin_;           // per keypoint, of vertices_
};

}  // namespace embody
