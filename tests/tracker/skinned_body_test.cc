// The skinned body on a small rig: a bent arm of three nodes. Posing matches the rig's
// own skinning, and the closed-form Jacobians match finite differences.
#include "tracker/skinned_body.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/support/errors.h"

namespace embody {
namespace {

// Nodes: shoulder (root, bone 0) at the origin, elbow (bone 1) at x = 1, hand (a tail) at
// x = 2. Bone 2 turns nothing (a finger, say). Vertices along the arm, two rows, those
// near the elbow blended.
struct Arm {
  SkeletonRig rig;
  Vertices rest, nodes;
  Arm() {
    rig.nodes = {{"shoulder", -1, 0}, {"elbow", 0, 1}, {"hand", 1, -1}};
    rig.bone_count = 3;
    const int per_row = 9;
    rest.resize(2 * per_row, 3);
    for (int r = 0; r < 2; ++r) {
      for (int i = 0; i < per_row; ++i) {
        const double x = 2.0 * i / (per_row - 1);
        rest.row(r * per_row + i) << x, r == 0 ? 0.1 : -0.1, 0.05 * i;
        const double w_elbow = std::clamp((x - 0.7) / 0.6, 0.0, 1.0);
        if (w_elbow < 1) {
          rig.skin_node.push_back(0);
          rig.skin_weight.push_back(static_cast<float>(1 - w_elbow));
        }
        if (w_elbow > 0) {
          rig.skin_node.push_back(1);
          rig.skin_weight.push_back(static_cast<float>(w_elbow));
        }
        rig.skin_offset.push_back(static_cast<int>(rig.skin_node.size()));
      }
    }
    nodes.resize(3, 3);
    nodes << 0, 0, 0, 1, 0, 0, 2, 0, 0;
    rig.check(static_cast<int>(rest.rows()), rig.bone_count, "arm");
  }
  RigPose bent() const {
    RigPose pose;
    pose.bone_rotations = {
        Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d(0, 0, 1))),
        Eigen::Quaterniond(Eigen::AngleAxisd(0.9, Eigen::Vector3d(0, 1, 1).normalized())),
        Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()))};
    pose.root_offset_m = Eigen::Vector3d(0.2, -0.1, 0.5);
    return pose;
  }
};

TEST(SkinnedBody, PosesAsTheRigSkins) {
  const Arm arm;
  SkinnedBody body(arm.rig, {0, 1});
  body.setRest(arm.rest, arm.nodes);
  body.setPose(arm.bent());
  std::vector<Eigen::Isometry3d> transforms;
  rigTransforms(arm.rig, arm.nodes, arm.bent(), transforms);
  Vertices expected;
  skinVertices(arm.rig, arm.rest, transforms, expected);
  EXPECT_LT((body.vertices() - expected).cwiseAbs().maxCoeff(), 1e-12);
  // The elbow is one unit from the shoulder, which sits at the offset.
  EXPECT_LT((body.nodes().row(0).transpose() - arm.bent().root_offset_m).norm(), 1e-12);
  EXPECT_NEAR((body.nodes().row(1) - body.nodes().row(0)).norm(), 1.0, 1e-12);
  EXPECT_EQ(body.parameterCount(), 9);
  EXPECT_TRUE(body.turnsARoot(0));
  EXPECT_FALSE(body.turnsARoot(1));
  EXPECT_FALSE(body.turnsARoot(7));
}

TEST(SkinnedBody, JacobiansMatchFiniteDifferences) {
  const Arm arm;
  SkinnedBody body(arm.rig, {0, 1});
  body.setRest(arm.rest, arm.nodes);
  const RigPose pose = arm.bent();
  body.setPose(pose);
  const int P = body.parameterCount();
  std::vector<Eigen::Matrix<double, 3, Eigen::Dynamic>> vertex_j(arm.rest.rows()), node_j(3);
  for (int v = 0; v < arm.rest.rows(); ++v) body.vertexJacobian(v, vertex_j[v]);
  for (int n = 0; n < 3; ++n) body.nodeJacobian(n, node_j[n]);
  const Vertices base = body.vertices(), base_nodes = body.nodes();
  const double h = 1e-6;
  double worst = 0;
  for (int p = 0; p < P; ++p) {
    Eigen::VectorXd step = Eigen::VectorXd::Zero(P);
    step[p] = h;
    RigPose moved = pose;
    body.applyStep(step, moved);
    body.setPose(moved);
    for (int v = 0; v < arm.rest.rows(); ++v) {
      const Eigen::Vector3d numeric = (body.vertices().row(v) - base.row(v)).transpose() / h;
      worst = std::max(worst, (numeric - vertex_j[v].col(p)).norm());
    }
    for (int n = 0; n < 3; ++n) {
      const Eigen::Vector3d numeric = (body.nodes().row(n) - base_nodes.row(n)).transpose() / h;
      worst = std::max(worst, (numeric - node_j[n].col(p)).norm());
    }
  }
  EXPECT_LT(worst, 1e-5);
  // The shoulder's rotation moves the hand; the elbow's does not move the shoulder.
  EXPECT_GT(node_j[2].middleCols<3>(3).norm(), 0.5);
  EXPECT_EQ(node_j[0].middleCols<3>(6).norm(), 0.0);
}

TEST(SkinnedBody, UntrackedBonesKeepTheirRotation) {
  const Arm arm;
  SkinnedBody body(arm.rig, {1});
  body.setRest(arm.rest, arm.nodes);
  RigPose pose = arm.bent();
  Eigen::VectorXd step = Eigen::VectorXd::Zero(body.parameterCount());
  step << 0.1, 0, 0, 0, 0.2, 0;
  body.applyStep(step, pose);
  EXPECT_TRUE(pose.bone_rotations[0].isApprox(arm.bent().bone_rotations[0]));
  EXPECT_FALSE(pose.bone_rotations[1].isApprox(arm.bent().bone_rotations[1]));
  EXPECT_NEAR(pose.root_offset_m.x(), arm.bent().root_offset_m.x() + 0.1, 1e-15);
}

TEST(SkinnedBody, BadInputIsAClearError) {
  const Arm arm;
  EXPECT_ERROR_HAS(SkinnedBody(arm.rig, {0, 0}), "tracked twice");
  EXPECT_ERROR_HAS(SkinnedBody(arm.rig, {5}), "not one of the rig's 3");
  EXPECT_ERROR_HAS(SkinnedBody(SkeletonRig{}, {}), "no rig");
  SkinnedBody body(arm.rig, {0});
  EXPECT_ERROR_HAS(body.setPose(arm.bent()), "no rest shape");
  EXPECT_ERROR_HAS(body.setRest(arm.rest.topRows(3), arm.nodes), "a mesh of 3 vertices");
  body.setRest(arm.rest, arm.nodes);
  RigPose short_pose = arm.bent();
  short_pose.bone_rotations.pop_back();
  EXPECT_ERROR_HAS(body.setPose(short_pose), "2 bone rotations for 3 bones");
  EXPECT_ERROR_HAS(trackedBones({"root", "spine05"}), "no bone 'spine04'");
}

}  // namespace
}  // namespace embody
