// BVH motion capture: a reader for the Biovision hierarchy format and a retargeter that
// turns a clip into BodyPoses of the MakeHuman default skeleton (body/makehuman.h).
//
// BVH conventions used here (the common ones; Blender's importer agrees):
// - Y is up; lengths are in the file's own units (cm, inches, CMU's 0.45 in, ...).
// - A joint's local rotation is the product of its rotation channels in file order,
//   intrinsic: "Zrotation Xrotation Yrotation" = Rz(a) * Rx(b) * Ry(c), angles in degrees.
// - A joint's local translation is its OFFSET; position channels (usually only the
//   root's) replace the matching OFFSET component, so the root's position channels are
//   its absolute position in the BVH's world.
// - Global: G_joint = G_parent * R_joint, P_joint = P_parent + G_parent * translation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "body/makehuman.h"

namespace embody {

enum class BvhChannel { Xposition, Yposition, Zposition, Xrotation, Yrotation, Zrotation };

struct BvhJoint {
  std::string name;
  int parent = -1;                                     // joint index; parents come first
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();    // from the parent, file units
  std::vector<BvhChannel> channels;                    // in file order
  Eigen::Vector3d end_site = Eigen::Vector3d::Zero();  // End Site OFFSET, if any
  bool has_end_site = false;
  int first_channel = 0;  // column of channels[0] in BvhClip::motion
};

// Forward kinematics of one frame in the BVH's own world (file units).
struct BvhPose {
  std::vector<Eigen::Quaterniond> global;  // per joint
  std::vector<Eigen::Vector3d> position;   // per joint
  std::vector<Eigen::Vector3d> end_site;   // per joint: its End Site, or its position
};

struct BvhClip {
  std::vector<BvhJoint> joints;  // depth-first file order, parents before children
  double frame_time_s = 0;
  Eigen::MatrixXd motion;  // frames x channels, file units and degrees
  std::string source;      // file name for messages

  int frameCount() const { return static_cast<int>(motion.rows()); }
  double fps() const { return frame_time_s > 0 ? 1.0 / frame_time_s : 0.0; }
  int channelCount() const { return static_cast<int>(motion.cols()); }
  int findJoint(const std::string& name) const;  // -1 if absent
  int root() const { return joints.empty() ? -1 : 0; }

  // Local rotation of every joint in frame f (rotation channels composed in file order,
  // intrinsic; identity for a joint without rotation channels), and the root's
  // translation (its position channels; its OFFSET where it has none).
  // Throws embody::Error when f is out of range.
  void frameRotations(int f, std::vector<Eigen::Quaterniond>& local,
                      Eigen::Vector3d& root_position) const;
  // Global rotations and positions of frame f; f = -1 is the rest pose (all channels
  // zero, the root at its OFFSET).
  BvhPose forwardKinematics(int f) const;
};

// Reads a BVH file. Throws embody::Error naming the file (and line) on malformed input:
// a missing or unreadable file, a bad HIERARCHY, no MOTION section, a frame line with the
// wrong number of values, a value that is not a finite number, a truncated file.
BvhClip readBvh(const std::filesystem::path& file);
// The same from text already in memory; `source` names it in messages.
BvhClip parseBvh(const std::string& text, const std::string& source);

struct RetargetOptions {
  // BVH joint -> MakeHuman bone, overriding (or extending) the built-in tables. An empty
  // bone name marks the joint as ignorable (it is passed through: its rotation still
  // moves its mapped descendants).
  std::map<std::string, std::string> extra_joint_map;
  // Treat joints that are neither mapped nor ignorable like ignorable ones instead of
  // throwing.
  bool ignore_unknown_joints = false;
  // Metres per BVH unit for the root translation; 0 = auto: the MakeHuman body's leg
  // length (hip to knee to ankle, i.e. the hip height of a straight leg) over the BVH
  // skeleton's.
  double scale_to_metres = 0;
  // Rotation from the BVH's world axes to MakeHuman's (y up, facing +z, left +x).
  // Identity suits Y-up files; use e.g. a -90 degree rotation about x for Z-up ones.
  Eigen::Matrix3d bvh_to_makehuman = Eigen::Matrix3d::Identity();
};

// One mapped pair: the BVH segment joint -> toward and the MakeHuman segment
// mh_from_node -> mh_toward_node that the retarget keeps parallel.
struct BvhBoneMapping {
  int joint = -1;                // BVH joint
  int bone = -1;                 // MakeHuman bone (rotates at its head node)
  int toward_joint = -1;         // BVH joint the segment points to, or -1
  bool toward_end_site = false;  // the segment points to `joint`'s End Site instead
  int mh_from_node = -1;         // the bone's head node
  int mh_toward_node = -1;       // node the MakeHuman segment points to
  bool has_direction = false;    // false: zero-length or undefined; the bone keeps its
                                 // rest angle to its mapped parent
  Eigen::Quaterniond rest_alignment = Eigen::Quaterniond::Identity();  // C, MakeHuman world
};

// How a frame is retargeted. Each mapped pair is a BVH segment (the joint to its mapped
// child, or to its End Site / single child / a named joint at a chain's end) and a
// MakeHuman segment (the bone's head to the head of the next mapped bone, or to a named
// node, e.g. the middle finger's base for the hand). With A = bvh_to_makehuman:
//  - Rest alignment C (per mapped bone, once): C_root turns the MakeHuman hips' left-right
//    axis onto the BVH's about the vertical (identity for these CMU clips: both face +z,
//    left +x). Down the chain C_b = S(C_parent d_mh -> A d_bvh) * C_parent with S the
//    least rotation between two directions and d_* the rest segments; so C_b maps the
//    MakeHuman rest segment onto the BVH rest segment (A-pose -> the BVH's T-pose or
//    arms-down rest) while adding no twist about the bone. A bone without a direction
//    (zero length, the Poser head, the cmu-bvh ankle) takes C_b = C_parent.
//  - Frame f: G_b = A G_joint A^T C_b with G_joint the BVH joint's global rotation, then
//    local_b = G_parent^-1 G_b with G_parent the nearest mapped MakeHuman ancestor's.
//    Bones in between (spine04, upperarm02/lowerarm02 twist bones, pelvis, fingers...)
//    keep identity local rotations and follow. Joints passed through inside a segment
//    (a finger base) are folded in by the least rotation that makes G_joint point the
//    segment where it points.
// So every mapped MakeHuman segment is parallel to its BVH segment in every frame.
class BvhRetargeter {
 public:
  // Maps the clip's joints onto the skeleton's bones. Built-in tables cover three naming
  // schemes: Poser/DAZ (hip, abdomen, chest, lCollar, lShldr, lThigh, ...), CMU in
  // Biovision style (Hips, LeftHip, LeftKnee, Chest, CS_BVH, LeftCollar, LeftShoulder,
  // LeftElbow, ...) and CMU/MotionBuilder (Hips, LHipJoint, LeftUpLeg, LowerBack, Spine,
  // Spine1, Neck1, LeftShoulder, LeftArm, LeftForeArm, ...); the scheme is chosen by which
  // table covers most of the clip's joint names. Fingers, toes, eyes and a few pass-through
  // joints are ignorable. A joint neither mapped nor ignorable throws embody::Error naming
  // it and the file (unless options.ignore_unknown_joints). `joint_rest` is the #nodes x 3
  // rest skeleton of the target body (ShapedBody::joint_rest).
  BvhRetargeter(const BvhClip& clip, const Skeleton& skeleton, const Vertices& joint_rest,
                const RetargetOptions& options = {});

  // Frame f of the clip as a BodyPose of the MakeHuman skeleton: local bone rotations
  // (world-aligned joint frames) and root_offset_m (metres). Horizontally the hips start
  // where the rest body's are and follow the clip's root motion; vertically the lowest
  // point the skeleton reaches in the clip (the floor) lands on the rest body's lowest
  // joint. Throws embody::Error when f is out of range.
  BodyPose pose(int frame) const;

  int frameCount() const { return clip_.frameCount(); }
  double fps() const { return clip_.fps(); }
  const BvhClip& clip() const { return clip_; }
  const std::string& scheme() const { return scheme_; }  // "poser", "cmu-bvh", "cmu-mb", "custom"
  double metresPerUnit() const { return scale_; }
  const std::vector<BvhBoneMapping>& mappings() const { return mappings_; }

 private:
  BvhClip clip_;
  std::string scheme_;
  double scale_ = 0;
  Eigen::Matrix3d axes_ = Eigen::Matrix3d::Identity();
  std::vector<BvhBoneMapping> mappings_;           // in the skeleton's parents-first bone order
  std::vector<Eigen::Vector3d> bvh_rest_segment_;  // per mapping, BVH axes and units
  std::vector<int> mapping_of_bone_;               // per bone: index into mappings_, or -1
  std::vector<int> mapped_ancestor_;  // per bone: nearest mapped proper ancestor, or -1
  // The skeleton's nodes, for the hip placement.
  std::vector<int> node_parent_, node_bone_;
  Vertices joint_rest_;
  int bone_count_ = 0;
  std::vector<int> bvh_hips_;  // BVH joints whose mean is the hip centre
  std::vector<int> mh_hips_;   // nodes whose mean is the MakeHuman hip centre
  Eigen::Vector3d bvh_hip_start_ = Eigen::Vector3d::Zero();  // frame 0, MakeHuman axes
  Eigen::Vector3d mh_hip_rest_ = Eigen::Vector3d::Zero();
  double bvh_floor_ = 0;  // MakeHuman axes, BVH units
  double mh_floor_ = 0;   // metres
};

}  // namespace embody
