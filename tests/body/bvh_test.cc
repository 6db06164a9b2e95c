// BVH reading and retargeting onto the MakeHuman default skeleton.
#include "body/bvh.h"

#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <fstream>
#include <iostream>
#include <memory>
#include <numbers>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "body/body.h"
#include "body/paths.h"
#include "core/error.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

using testing::scratchDir;
using testing::sharedDataDir;

double degreesBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / std::numbers::pi;
}

double degreesBetween(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  return a.angularDistance(b) * 180.0 / std::numbers::pi;
}

Eigen::Quaterniond axisAngle(double degrees, const Eigen::Vector3d& axis) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(degrees * std::numbers::pi / 180.0, axis));
}

std::filesystem::path writeFile(const std::string& name, const std::string& text) {
  const auto path = scratchDir() / name;
  std::ofstream(path) << text;
  return path;
}

// Runs `f`, expecting an embody::Error whose message holds every one of `parts`.
template <typename F>
void expectError(F&& f, const std::vector<std::string>& parts) {
  try {
    f();
    ADD_FAILURE() << "no embody::Error thrown";
  } catch (const Error& e) {
    for (const std::string& part : parts) {
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos)
          << "message \"" << e.what() << "\" lacks \"" << part << "\"";
    }
  }
}

// ---------------------------------------------------------------------------------------
// A 3-joint chain written here: the rotation channels' order and composition.

const char* kChain = R"(HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT B
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT C
    {
      OFFSET 0 10 0
      CHANNELS 3 Xrotation Yrotation Zrotation
      End Site
      {
        OFFSET 0 5 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 30 45 60 10 20 30 10 20 30
)";

TEST(BvhReader, SyntheticChainRotations) {
  const BvhClip clip = parseBvh(kChain, "chain.bvh");
  ASSERT_EQ(clip.joints.size(), 3u);
  EXPECT_EQ(clip.joints[1].parent, 0);
  EXPECT_EQ(clip.joints[2].parent, 1);
  EXPECT_TRUE(clip.joints[2].has_end_site);
  EXPECT_EQ(clip.joints[2].first_channel, 9);
  EXPECT_EQ(clip.frameCount(), 2);
  EXPECT_EQ(clip.channelCount(), 12);
  EXPECT_DOUBLE_EQ(clip.fps(), 25.0);

  std::vector<Eigen::Quaterniond> local;
  Eigen::Vector3d root;
  clip.frameRotations(0, local, root);
  for (const auto& q : local) EXPECT_LT(degreesBetween(q, Eigen::Quaterniond::Identity()), 1e-12);
  EXPECT_LT(root.norm(), 1e-15);

  clip.frameRotations(1, local, root);
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(),
                        z = Eigen::Vector3d::UnitZ();
  // File order, intrinsic: "Zrotation Xrotation Yrotation" a b c = Rz(a) Rx(b) Ry(c).
  const Eigen::Quaterniond a = axisAngle(30, z) * axisAngle(45, x) * axisAngle(60, y);
  const Eigen::Quaterniond b = axisAngle(10, z) * axisAngle(20, x) * axisAngle(30, y);
  const Eigen::Quaterniond c = axisAngle(10, x) * axisAngle(20, y) * axisAngle(30, z);
  EXPECT_LT(degreesBetween(local[0], a), 1e-10);
  EXPECT_LT(degreesBetween(local[1], b), 1e-10);
  EXPECT_LT(degreesBetween(local[2], c), 1e-10);
  EXPECT_LT((root - Eigen::Vector3d(1, 2, 3)).norm(), 1e-15);
  // The same numbers in ZXY and XYZ order are different rotations: order matters.
  EXPECT_GT(degreesBetween(local[1], local[2]), 5.0);
  // The rotation matrix of the root is the intrinsic product (not the extrinsic one).
  EXPECT_GT(degreesBetween(local[0], axisAngle(60, y) * axisAngle(45, x) * axisAngle(30, z)), 5.0);

  // Forward kinematics: G_B = G_A R_B, P_C = P_B + G_B offset_C, end site from G_C.
  const BvhPose pose = clip.forwardKinematics(1);
  EXPECT_LT(degreesBetween(pose.global[2], a * b * c), 1e-10);
  const Eigen::Vector3d pb = Eigen::Vector3d(1, 2, 3) + a * Eigen::Vector3d(0, 10, 0);
  const Eigen::Vector3d pc = pb + (a * b) * Eigen::Vector3d(0, 10, 0);
  EXPECT_LT((pose.position[1] - pb).norm(), 1e-12);
  EXPECT_LT((pose.position[2] - pc).norm(), 1e-12);
  EXPECT_LT((pose.end_site[2] - (pc + (a * b * c) * Eigen::Vector3d(0, 5, 0))).norm(), 1e-12);
  // The rest pose: offsets only.
  const BvhPose rest = clip.forwardKinematics(-1);
  EXPECT_LT((rest.end_site[2] - Eigen::Vector3d(0, 25, 0)).norm(), 1e-15);
}

TEST(BvhReader, ReadsFromFile) {
  const BvhClip clip = readBvh(writeFile("chain.bvh", kChain));
  EXPECT_EQ(clip.frameCount(), 2);
  EXPECT_NE(clip.source.find("chain.bvh"), std::string::npos);
  EXPECT_DOUBLE_EQ(clip.motion(1, 3), 30.0);
  // Windows line endings and tabs read the same.
  std::string crlf;
  for (char c : std::string(kChain)) {
    if (c == '\n')
      crlf += "\r\n";
    else
      crlf += c == ' ' ? '\t' : c;
  }
  const BvhClip same = parseBvh(crlf, "crlf.bvh");
  EXPECT_EQ(same.joints.size(), 3u);
  EXPECT_EQ(same.motion, clip.motion);
}

TEST(BvhReader, Errors) {
  const std::string text = kChain;
  // Truncated: the last frame line is missing.
  const std::string truncated = text.substr(0, text.rfind("1 2 3"));
  expectError([&] { readBvh(writeFile("truncated.bvh", truncated)); },
              {"truncated.bvh", ":25:", "truncated", "1 of 2 frames"});
  // Cut inside the HIERARCHY.
  expectError([&] { readBvh(writeFile("cut.bvh", text.substr(0, text.find("End Site")))); },
              {"cut.bvh", "end of file"});
  // A frame line with too few numbers.
  std::string short_line = text;
  short_line.replace(short_line.rfind(" 10 20 30"), 9, "");
  expectError([&] { readBvh(writeFile("short.bvh", short_line)); },
              {"short.bvh", ":25:", "frame 1 has 9 values", "12 channels"});
  // A non-number.
  std::string word = text;
  word.replace(word.rfind("45"), 2, "4x");
  expectError([&] { readBvh(writeFile("word.bvh", word)); },
              {"word.bvh", ":25:", "'4x' is not a number"});
  // No MOTION section.
  expectError([&] { readBvh(writeFile("nomotion.bvh", text.substr(0, text.find("MOTION")))); },
              {"nomotion.bvh", "no MOTION section"});
  // A non-existent file.
  expectError([&] { readBvh(scratchDir() / "absent.bvh"); }, {"absent.bvh", "does not exist"});
  // Garbage in the hierarchy, an unknown channel.
  std::string channel = text;
  channel.replace(channel.find("Zrotation Xrotation Yrotation\n  JOINT"), 9, "Wrotation");
  expectError([&] { parseBvh(channel, "channel.bvh"); },
              {"channel.bvh:5:", "unknown channel 'Wrotation'"});
  expectError([&] { parseBvh("", "empty.bvh"); }, {"empty.bvh", "HIERARCHY"});
}

// ---------------------------------------------------------------------------------------
// The CMU clips of ../shared/data/mocap.

struct ClipFacts {
  const char* file;
  int joints;  // JOINT entries (the data README's count), plus the ROOT
  int frames;
  double fps;
};
const ClipFacts kClips[] = {
    {"cmu_02_02.bvh", 42, 299, 120.0},
    {"cmu_10_01.bvh", 18, 201, 30.0},
    {"cmu_12_03.bvh", 30, 566, 120.0},
};

TEST(BvhReader, CmuClipsParse) {
  EMBODY_REQUIRE_SHARED_DATA();
  for (const ClipFacts& facts : kClips) {
    SCOPED_TRACE(facts.file);
    const BvhClip clip = readBvh(sharedDataDir() / "mocap" / facts.file);
    EXPECT_EQ(static_cast<int>(clip.joints.size()), facts.joints + 1);
    EXPECT_EQ(clip.frameCount(), facts.frames);
    EXPECT_NEAR(clip.fps(), facts.fps, 0.01);
    EXPECT_EQ(clip.channelCount(), 6 + 3 * facts.joints);
    EXPECT_EQ(clip.joints[0].parent, -1);
    for (size_t j = 1; j < clip.joints.size(); ++j)
      EXPECT_LT(clip.joints[j].parent, static_cast<int>(j));
  }
  const BvhClip clip = readBvh(sharedDataDir() / "mocap/cmu_02_02.bvh");
  EXPECT_EQ(clip.joints[0].name, "hip");
  EXPECT_DOUBLE_EQ(clip.motion(0, 0), 52.6739);
  EXPECT_DOUBLE_EQ(clip.motion(0, 2), -219.415);
  ASSERT_GE(clip.findJoint("lShldr"), 0);
  EXPECT_EQ(clip.joints[clip.findJoint("lShldr")].parent, clip.findJoint("lCollar"));
}

class BvhRetargetTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!testing::haveMakehuman()) return;
    data_ = &testing::makehuman();
    body_ = std::make_unique<ShapedBody>(shapeBody(*data_, ShapeParameters{}));
  }
  static void TearDownTestSuite() {
    body_.reset();
    data_ = nullptr;
  }
  static const Skeleton& skeleton() { return data_->skeleton; }
  static int headNode(const std::string& bone) {
    const int b = skeleton().findBone(bone);
    EXPECT_GE(b, 0) << bone;
    return b >= 0 ? skeleton().bones[b].head_node : 0;
  }
  static int tailNode(const std::string& bone) {
    const int b = skeleton().findBone(bone);
    EXPECT_GE(b, 0) << bone;
    return b >= 0 ? skeleton().bones[b].tail_node : 0;
  }
  static Vertices posedJoints(const BodyPose& pose) {
    return poseJoints(skinningTransforms(skeleton(), body_->joint_rest, pose), body_->joint_rest);
  }
  static inline const MakehumanData* data_ = nullptr;
  static inline std::unique_ptr<ShapedBody> body_;
};

// A BVH segment (joint -> joint, or joint -> its End Site when `to` is empty) and the
// MakeHuman segment (node -> node) that must stay parallel to it. Written out here, apart
// from the retargeter's own tables.
struct Segment {
  std::string from, to;
  std::string mh_from, mh_to;  // "bone" = the bone's head node, "bone>" its tail node
};

// The right-side name of a left-side one (Left -> Right, .L -> .R, lThigh -> rThigh).
std::string mirror(std::string s) {
  for (const auto& [l, r] : {std::pair<std::string, std::string>{"Left", "Right"}, {".L", ".R"}}) {
    for (size_t p = s.find(l); p != std::string::npos; p = s.find(l, p + r.size())) {
      s.replace(p, l.size(), r);
    }
  }
  if (s.size() > 1 && s[0] == 'l' && std::isupper(static_cast<unsigned char>(s[1]))) s[0] = 'r';
  return s;
}

// The segments given and the right-side copies of the left-side ones.
std::vector<Segment> sided(const std::vector<Segment>& left) {
  std::vector<Segment> out = left;
  for (const Segment& s : left) {
    if (s.mh_from.find(".L") == std::string::npos) continue;
    out.push_back({mirror(s.from), mirror(s.to), mirror(s.mh_from), mirror(s.mh_to)});
  }
  return out;
}

std::vector<Segment> segmentsOf(const std::string& file) {
  if (file == "cmu_02_02.bvh") {
    return sided({{"lThigh", "lShin", "upperleg01.L", "lowerleg01.L"},
                  {"lShin", "lFoot", "lowerleg01.L", "foot.L"},
                  {"lFoot", "", "foot.L", "toe3-1.L"},
                  {"lCollar", "lShldr", "clavicle.L", "upperarm01.L"},
                  {"lShldr", "lForeArm", "upperarm01.L", "lowerarm01.L"},
                  {"lForeArm", "lHand", "lowerarm01.L", "wrist.L"},
                  {"lHand", "lMid1", "wrist.L", "finger3-1.L"},
                  {"abdomen", "chest", "spine03", "spine02"},
                  {"chest", "neck", "spine02", "neck01"},
                  {"neck", "head", "neck01", "head"}});
  }
  if (file == "cmu_10_01.bvh") {
    return sided({{"LeftHip", "LeftKnee", "upperleg01.L", "lowerleg01.L"},
                  {"LeftKnee", "LeftAnkle", "lowerleg01.L", "foot.L"},
                  {"LeftCollar", "LeftShoulder", "clavicle.L", "upperarm01.L"},
                  {"LeftShoulder", "LeftElbow", "upperarm01.L", "lowerarm01.L"},
                  {"LeftElbow", "LeftWrist", "lowerarm01.L", "wrist.L"},
                  {"LeftWrist", "", "wrist.L", "finger3-1.L"},
                  {"Chest", "CS_BVH", "spine04", "spine02"},
                  {"CS_BVH", "Neck", "spine02", "neck01"},
                  {"Neck", "Head", "neck01", "head"},
                  {"Head", "", "head", "head>"}});
  }
  return sided({{"LeftUpLeg", "LeftLeg", "upperleg01.L", "lowerleg01.L"},
                {"LeftLeg", "LeftFoot", "lowerleg01.L", "foot.L"},
                {"LeftFoot", "LeftToeBase", "foot.L", "toe3-1.L"},
                {"LeftShoulder", "LeftArm", "clavicle.L", "upperarm01.L"},
                {"LeftArm", "LeftForeArm", "upperarm01.L", "lowerarm01.L"},
                {"LeftForeArm", "LeftHand", "lowerarm01.L", "wrist.L"},
                {"LeftHand", "LeftHandIndex1", "wrist.L", "finger3-1.L"},
                {"LowerBack", "Spine", "spine05", "spine02"},
                {"Spine", "Spine1", "spine02", "spine01"},
                {"Neck", "Neck1", "neck01", "neck02"},
                {"Neck1", "Head", "neck02", "head"},
                {"Head", "", "head", "head>"}});
}

TEST_F(BvhRetargetTest, CmuClipsBoneDirectionsFollowTheBvh) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_SHARED_DATA();
  const auto node = [](const std::string& name) {
    return name.back() == '>' ? tailNode(name.substr(0, name.size() - 1)) : headNode(name);
  };
  for (const ClipFacts& facts : kClips) {
    SCOPED_TRACE(facts.file);
    const BvhClip clip = readBvh(sharedDataDir() / "mocap" / facts.file);
    const BvhRetargeter retarget(clip, skeleton(), body_->joint_rest);
    EXPECT_EQ(retarget.frameCount(), facts.frames);
    const std::vector<Segment> segments = segmentsOf(facts.file);
    const bool walking = std::string(facts.file) != "cmu_10_01.bvh";
    const int hip_l = headNode("upperleg01.L"), hip_r = headNode("upperleg01.R");
    const int head = headNode("head");
    const int bvh_hip_l = clip.findJoint(segments[0].from);
    const int bvh_hip_r = clip.findJoint(mirror(segments[0].from));
    const double rest_floor = body_->joint_rest.col(1).minCoeff();
    const Eigen::RowVector3d rest_hips =
        (body_->joint_rest.row(hip_l) + body_->joint_rest.row(hip_r)) / 2;
    double sum = 0, worst = 0, lateral_worst = 0, min_head_height = 1e9;
    int count = 0, knees_forward = 0;
    Eigen::Vector3d bvh_hips0 = Eigen::Vector3d::Zero(), mh_hips0 = Eigen::Vector3d::Zero();
    for (int f = 0; f < clip.frameCount(); ++f) {
      const BvhPose bvh = clip.forwardKinematics(f);
      const BodyPose pose = retarget.pose(f);
      const Vertices joints = posedJoints(pose);
      for (const Segment& s : segments) {
        const int from = clip.findJoint(s.from);
        ASSERT_GE(from, 0) << s.from;
        Eigen::Vector3d bvh_dir;
        if (s.to.empty()) {
          ASSERT_TRUE(clip.joints[from].has_end_site) << s.from;
          bvh_dir = bvh.end_site[from] - bvh.position[from];
        } else {
          const int to = clip.findJoint(s.to);
          ASSERT_GE(to, 0) << s.to;
          bvh_dir = bvh.position[to] - bvh.position[from];
        }
        const Eigen::Vector3d mh_dir =
            (joints.row(node(s.mh_to)) - joints.row(node(s.mh_from))).transpose();
        const double angle = degreesBetween(bvh_dir, mh_dir);
        // Exact by construction (measured ~1e-12 degrees); a few degrees would still do.
        EXPECT_LT(angle, 1.0) << "frame " << f << " " << s.from << " vs " << s.mh_from;
        sum += angle;
        worst = std::max(worst, angle);
        ++count;
      }
      // The pelvis turns with the BVH's (its left-right axis is the thigh joints').
      const Eigen::Vector3d mh_lateral = (joints.row(hip_l) - joints.row(hip_r)).transpose();
      lateral_worst =
          std::max(lateral_worst,
                   degreesBetween(mh_lateral, bvh.position[bvh_hip_l] - bvh.position[bvh_hip_r]));
      // Upright: the head is well above the hips.
      const double hips_y = (joints(hip_l, 1) + joints(hip_r, 1)) / 2;
      min_head_height = std::min(min_head_height, joints(head, 1) - hips_y);
      // Knees bend backwards (a mirrored axis conversion would bend them forwards).
      for (const char* side : {".L", ".R"}) {
        const Eigen::Vector3d hip =
            joints.row(headNode(std::string("upperleg01") + side)).transpose();
        const Eigen::Vector3d knee =
            joints.row(headNode(std::string("lowerleg01") + side)).transpose();
        const Eigen::Vector3d ankle = joints.row(headNode(std::string("foot") + side)).transpose();
        const double bend = degreesBetween(knee - hip, ankle - knee);
        if (bend > 20 && (knee - hip).cross(ankle - knee).dot(mh_lateral) < 0) ++knees_forward;
      }
      const Eigen::Vector3d mh_hips = (joints.row(hip_l) + joints.row(hip_r)).transpose() / 2;
      const Eigen::Vector3d bvh_hips = (bvh.position[bvh_hip_l] + bvh.position[bvh_hip_r]) / 2;
      if (f == 0) {
        bvh_hips0 = bvh_hips;
        mh_hips0 = mh_hips;
        // The clip starts at the rest body's place; its feet are on the rest floor.
        EXPECT_NEAR(mh_hips.x(), rest_hips.x(), 1e-9);
        EXPECT_NEAR(mh_hips.z(), rest_hips.z(), 1e-9);
        const double lowest = joints.col(1).minCoeff();
        if (walking) {
          EXPECT_NEAR(lowest, rest_floor, 0.10);
        }
        std::cout << facts.file << ": frame 0 lowest joint " << (lowest - rest_floor) * 100
                  << " cm from the rest floor\n";
      } else {
        // The root moves as the BVH's, scaled, in the same (MakeHuman = BVH) axes.
        const Eigen::Vector3d expected = retarget.metresPerUnit() * (bvh_hips - bvh_hips0);
        EXPECT_NEAR(mh_hips.x() - mh_hips0.x(), expected.x(), 1e-9);
        EXPECT_NEAR(mh_hips.y() - mh_hips0.y(), expected.y(), 1e-9);
        EXPECT_NEAR(mh_hips.z() - mh_hips0.z(), expected.z(), 1e-9);
      }
    }
    EXPECT_LT(lateral_worst, 3.0);
    EXPECT_GT(min_head_height, 0.4);
    EXPECT_EQ(knees_forward, 0);
    std::cout << facts.file << " (" << retarget.scheme() << ", " << retarget.metresPerUnit() * 100
              << " cm/unit): " << segments.size() << " segments x " << clip.frameCount()
              << " frames, direction error mean " << sum / count << " max " << worst
              << " deg; pelvis axis max " << lateral_worst
              << " deg; head above hips >= " << min_head_height << " m\n";
    if (walking) {
      // A walk goes forwards: the MakeHuman body, which faces +z at rest, travels along the
      // way its pelvis faces.
      const BodyPose last = retarget.pose(clip.frameCount() - 1);
      const Vertices joints = posedJoints(last);
      const Eigen::Vector3d travel =
          (joints.row(hip_l) + joints.row(hip_r)).transpose() / 2 - mh_hips0;
      const Eigen::Vector3d facing =
          last.bone_rotations[skeleton().findBone("root")] * Eigen::Vector3d::UnitZ();
      EXPECT_GT(travel.norm(), 1.0);
      EXPECT_GT(Eigen::Vector3d(travel.x(), 0, travel.z()).normalized().dot(facing), 0.8);
    }
  }
}

TEST_F(BvhRetargetTest, ShapedBodiesFollowToo) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_SHARED_DATA();
  ShapeParameters tall_man, girl;
  tall_man.macro.gender = 1.0;
  tall_man.macro.height = 0.9;
  girl.macro.gender = 0.0;
  girl.macro.age = 0.25;
  const BvhClip clip = readBvh(sharedDataDir() / "mocap/cmu_12_03.bvh");
  double previous_scale = 0;
  for (const ShapeParameters& shape : {girl, tall_man}) {
    const ShapedBody body = shapeBody(*data_, shape);
    const BvhRetargeter retarget(clip, skeleton(), body.joint_rest);
    EXPECT_GT(retarget.metresPerUnit(), previous_scale);  // the man's legs are longer
    previous_scale = retarget.metresPerUnit();
    const double rest_floor = body.joint_rest.col(1).minCoeff();
    for (int f = 0; f < clip.frameCount(); f += 37) {
      const BvhPose bvh = clip.forwardKinematics(f);
      const BodyPose pose = retarget.pose(f);
      const Vertices joints =
          poseJoints(skinningTransforms(skeleton(), body.joint_rest, pose), body.joint_rest);
      const auto check = [&](const char* from, const char* to, const char* mh_from,
                             const char* mh_to) {
        const Eigen::Vector3d b =
            bvh.position[clip.findJoint(to)] - bvh.position[clip.findJoint(from)];
        const Eigen::Vector3d m =
            (joints.row(headNode(mh_to)) - joints.row(headNode(mh_from))).transpose();
        EXPECT_LT(degreesBetween(b, m), 1.0) << "frame " << f << " " << from;
      };
      check("RightUpLeg", "RightLeg", "upperleg01.R", "lowerleg01.R");
      check("LeftArm", "LeftForeArm", "upperarm01.L", "lowerarm01.L");
      check("Spine", "Spine1", "spine02", "spine01");
      if (f == 0) {
        EXPECT_NEAR(joints.col(1).minCoeff(), rest_floor, 0.10);
      }
    }
  }
}

TEST_F(BvhRetargetTest, MappingsCoverTheLimbs) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_SHARED_DATA();
  const std::pair<const char*, const char*> schemes[] = {
      {"cmu_02_02.bvh", "poser"}, {"cmu_10_01.bvh", "cmu-bvh"}, {"cmu_12_03.bvh", "cmu-mb"}};
  for (const auto& [file, scheme] : schemes) {
    SCOPED_TRACE(file);
    const BvhRetargeter retarget(readBvh(sharedDataDir() / "mocap" / file), skeleton(),
                                 body_->joint_rest);
    EXPECT_EQ(retarget.scheme(), scheme);
    std::set<std::string> bones;
    for (const BvhBoneMapping& m : retarget.mappings()) bones.insert(skeleton().bones[m.bone].name);
    for (const char* bone :
         {"root", "upperleg01.L", "lowerleg01.L", "foot.L", "upperleg01.R", "lowerleg01.R",
          "foot.R", "clavicle.L", "upperarm01.L", "lowerarm01.L", "wrist.L", "clavicle.R",
          "upperarm01.R", "lowerarm01.R", "wrist.R", "neck01", "head"}) {
      EXPECT_TRUE(bones.count(bone)) << bone;
    }
    // Twist bones and the rest of the skeleton keep identity local rotations.
    const BodyPose pose = retarget.pose(retarget.frameCount() / 2);
    for (const char* bone : {"upperarm02.L", "lowerarm02.R", "upperleg02.L", "lowerleg02.R",
                             "pelvis.L", "finger2-1.L", "toe1-1.R", "jaw"}) {
      EXPECT_LT(degreesBetween(pose.bone_rotations[skeleton().findBone(bone)],
                               Eigen::Quaterniond::Identity()),
                1e-12)
          << bone;
    }
    // The scale is a human one: the MakeHuman legs are 0.8 m.
    EXPECT_GT(retarget.metresPerUnit() * 100, 0.5);
  }
}

// A small CMU/MotionBuilder-named skeleton in a T-pose: the rest pose turns the A-posed
// MakeHuman body into a T-pose, a known elbow rotation bends its forearm the same way.
const char* kSmallSkeleton = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT LeftUpLeg
  {
    OFFSET 2 -1 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT LeftLeg
    {
      OFFSET 0 -7 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      JOINT LeftFoot
      {
        OFFSET 0 -7 0
        CHANNELS 3 Zrotation Yrotation Xrotation
        End Site
        {
          OFFSET 0 -1 2
        }
      }
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -2 -1 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT RightLeg
    {
      OFFSET 0 -7 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      JOINT RightFoot
      {
        OFFSET 0 -7 0
        CHANNELS 3 Zrotation Yrotation Xrotation
        End Site
        {
          OFFSET 0 -1 2
        }
      }
    }
  }
  JOINT Spine
  {
    OFFSET 0 4 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT LeftArm
    {
      OFFSET 3 4 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      JOINT LeftForeArm
      {
        OFFSET 5 0 0
        CHANNELS 3 Zrotation Yrotation Xrotation
        JOINT LeftHand
        {
          OFFSET 4 0 0
          CHANNELS 3 Zrotation Yrotation Xrotation
          End Site
          {
            OFFSET 1.5 0 0
          }
        }
      }
    }
    JOINT Tail
    {
      OFFSET 0 6 0
      CHANNELS 3 Zrotation Yrotation Xrotation
      End Site
      {
        OFFSET 0 2 0
      }
    }
  }
}
)";

// Two frames of kSmallSkeleton: its rest with the hips 16 units up, then the hips moved by
// (10, 0, 20) and LeftForeArm's Yrotation at 90 degrees.
std::string smallSkeletonClip() {
  const BvhClip shape =
      parseBvh(std::string(kSmallSkeleton) + "MOTION\nFrames: 0\nFrame Time: 0.04\n", "small.bvh");
  Eigen::MatrixXd motion = Eigen::MatrixXd::Zero(2, shape.channelCount());
  motion(0, 1) = motion(1, 1) = 16;
  motion(1, 0) = 10;
  motion(1, 2) = 20;
  motion(1, shape.joints[shape.findJoint("LeftForeArm")].first_channel + 1) = 90;
  std::ostringstream text;
  text << kSmallSkeleton << "MOTION\nFrames: 2\nFrame Time: 0.04\n";
  for (int f = 0; f < 2; ++f) {
    for (int c = 0; c < motion.cols(); ++c) text << (c ? " " : "") << motion(f, c);
    text << "\n";
  }
  return text.str();
}

TEST_F(BvhRetargetTest, SyntheticSkeleton) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const BvhClip clip = parseBvh(smallSkeletonClip(), "small.bvh");
  // "Tail" is in no table.
  expectError([&] { (void)BvhRetargeter(clip, skeleton(), body_->joint_rest); },
              {"small.bvh", "'Tail'", "neither mapped"});
  RetargetOptions options;
  options.ignore_unknown_joints = true;
  const BvhRetargeter ignoring(clip, skeleton(), body_->joint_rest, options);
  EXPECT_EQ(ignoring.scheme(), "cmu-mb");
  options.ignore_unknown_joints = false;
  options.extra_joint_map["Tail"] = "head";
  const BvhRetargeter retarget(clip, skeleton(), body_->joint_rest, options);
  options.extra_joint_map["Tail"] = "no-such-bone";
  expectError([&] { (void)BvhRetargeter(clip, skeleton(), body_->joint_rest, options); },
              {"small.bvh", "'Tail'", "no-such-bone"});

  const auto direction = [](const Vertices& joints, const std::string& from,
                            const std::string& to) -> Eigen::Vector3d {
    return (joints.row(headNode(to)) - joints.row(headNode(from))).transpose();
  };
  // Frame 0 is the BVH's rest: a T-pose with straight legs.
  const Vertices rest = posedJoints(retarget.pose(0));
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(),
                        z = Eigen::Vector3d::UnitZ();
  EXPECT_LT(degreesBetween(direction(rest, "upperarm01.L", "lowerarm01.L"), x), 1e-6);
  EXPECT_LT(degreesBetween(direction(rest, "lowerarm01.L", "wrist.L"), x), 1e-6);
  EXPECT_LT(degreesBetween(direction(rest, "upperleg01.L", "lowerleg01.L"), -y), 1e-6);
  EXPECT_LT(degreesBetween(direction(rest, "lowerleg01.R", "foot.R"), -y), 1e-6);
  // Unmapped arm (right) and the body rest as MakeHuman's A-pose relative to their parents.
  EXPECT_LT(degreesBetween(retarget.pose(0).bone_rotations[skeleton().findBone("upperarm01.R")],
                           Eigen::Quaterniond::Identity()),
            1e-12);

  // Frame 1: LeftForeArm "Zrotation Yrotation Xrotation" = 0 90 0, a quarter turn about y:
  // the forearm, along +x at rest, points along -z; the upper arm stays along +x.
  const BodyPose moved = retarget.pose(1);
  const Vertices joints = posedJoints(moved);
  EXPECT_LT(degreesBetween(direction(joints, "lowerarm01.L", "wrist.L"), -z), 1e-6);
  EXPECT_LT(degreesBetween(direction(joints, "upperarm01.L", "lowerarm01.L"), x), 1e-6);
  // Its local rotation is the elbow's quarter turn, seen through the rest alignments.
  const Eigen::Quaterniond elbow = moved.bone_rotations[skeleton().findBone("lowerarm01.L")];
  const Eigen::Quaterniond elbow0 =
      retarget.pose(0).bone_rotations[skeleton().findBone("lowerarm01.L")];
  EXPECT_NEAR(degreesBetween(elbow, elbow0), 90.0, 1e-6);
  // The root moved 10 units along x and 20 along z, scaled by the legs' length ratio.
  const double s = retarget.metresPerUnit();
  const double mh_legs =
      (body_->joint_rest.row(headNode("lowerleg01.L")) -
       body_->joint_rest.row(headNode("upperleg01.L")))
          .norm() +
      (body_->joint_rest.row(headNode("foot.L")) - body_->joint_rest.row(headNode("lowerleg01.L")))
          .norm();
  EXPECT_NEAR(s, mh_legs / 14.0,
              0.02 * s);  // both legs average; left and right MakeHuman legs differ slightly
  const Eigen::Vector3d hips_rest =
      (joints.row(headNode("upperleg01.L")) + joints.row(headNode("upperleg01.R"))).transpose() /
          2 -
      (rest.row(headNode("upperleg01.L")) + rest.row(headNode("upperleg01.R"))).transpose() / 2;
  EXPECT_LT((hips_rest - s * Eigen::Vector3d(10, 0, 20)).norm(), 1e-9);
  // Vertically, the lowest point the clip reaches (the foot End Sites) is the rest floor.
  EXPECT_NEAR(rest.col(1).minCoeff(), body_->joint_rest.col(1).minCoeff(), 0.05);

  // Other world axes: a BVH whose world is turned a quarter turn about y.
  RetargetOptions turned;
  turned.ignore_unknown_joints = true;
  turned.bvh_to_makehuman = Eigen::AngleAxisd(std::numbers::pi / 2, y).toRotationMatrix();
  const BvhRetargeter retarget_turned(clip, skeleton(), body_->joint_rest, turned);
  const Vertices turned_joints = posedJoints(retarget_turned.pose(1));
  EXPECT_LT(degreesBetween(direction(turned_joints, "lowerarm01.L", "wrist.L"), -x), 1e-6);
  EXPECT_LT(degreesBetween(direction(turned_joints, "upperarm01.L", "lowerarm01.L"), -z), 1e-6);

  // Errors of the retargeter: frames out of range.
  expectError([&] { retarget.pose(2); }, {"small.bvh", "frame 2"});
  expectError([&] { retarget.pose(-1); }, {"small.bvh", "frame -1"});
}

}  // namespace
}  // namespace embody
