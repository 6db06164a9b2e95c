// The per-frame pose solve (tracker/pose_solver.h) on the bundled walk: the subject's own
// rest shape, the recording's camera and masks, the first frame's pose from the truth,
// then every later frame from the previous estimate alone. This checks the pose update in
// isolation (initialisation, shape and camera are other parts' work): the fitted body
// must keep covering the person's mask and its joints must stay near the truth.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <random>

#include "capture/frame_source.h"
#include "capture/recording.h"
#include "synth/recording_truth.h"
#include "synth/sequence.h"
#include "tests/support/default_model.h"
#include "tests/support/errors.h"
#include "tracker/pose_solver.h"

namespace embody {
namespace {

struct Walk {
  std::unique_ptr<FrameSource> source;
  const Recording* recording = nullptr;
  Vertices rest, node_rest;
};

bool openWalk(const BilinearModel& model, Walk& walk) {
  const auto sidecar = std::filesystem::path(EMBODY_SOURCE_DIR) / "recordings" / "walk_side.json";
  const CaptureStatus status = openRecording(sidecar, walk.source);
  EXPECT_TRUE(status.ok()) << status.toString();
  if (!status.ok()) return false;
  walk.recording = recordingOf(*walk.source);
  walk.rest = recordedRestMesh(model, *walk.recording);
  model.rigNodeRest(walk.rest, walk.node_rest);
  return true;
}

// The recorded joints as rig nodes.
std::vector<int> jointNodes(const BilinearModel& model) {
  std::vector<int> joint_nodes;
  for (const auto& [name, node] : recordedJoints()) {
    int index = -1;
    for (size_t n = 0; n < model.rig().nodes.size(); ++n)
      if (model.rig().nodes[n].name == node) index = static_cast<int>(n);
    EXPECT_GE(index, 0) << node;
    joint_nodes.push_back(std::max(index, 0));
  }
  return joint_nodes;
}

double mpjpeMm(const SkinnedBody& body, const std::vector<int>& joint_nodes,
               const FrameTruth& truth) {
  double sum = 0;
  for (size_t j = 0; j < joint_nodes.size(); ++j)
    sum += (body.nodes().row(joint_nodes[j]).transpose() - truth.joints_3d[j]).norm();
  return 1000 * sum / joint_nodes.size();
}

double mean(const std::vector<double>& v, size_t from = 0) {
  double s = 0;
  for (size_t i = from; i < v.size(); ++i) s += v[i];
  return v.size() > from ? s / (v.size() - from) : 0.0;
}

constexpr int kFirstFrame = 1;  // the first frame tracked

enum class Start {
  kPreviousTruth,  // each frame from the previous frame's true pose: one update's reach
  kFreeRunning,    // the first frame's true pose, then the previous estimate alone
};

struct WalkRun {
  std::vector<double> iou, truth_iou, mpjpe_mm;
  double solve_ms = 0;
};

WalkRun trackWalk(const BilinearModel& model, Start start) {
  WalkRun run;
  Walk walk;
  if (!openWalk(model, walk)) return run;
  const std::vector<int> joint_nodes = jointNodes(model);
  SkinnedBody body(model.rig(), trackedBones(model.boneNames()));
  body.setRest(walk.rest, walk.node_rest);
  SkinnedBody exact(model.rig(), {});
  exact.setRest(walk.rest, walk.node_rest);
  PoseSolver solver(model);
  ModelSilhouette rendered;
  Silhouette silhouette;
  Frame frame;
  RigPose pose, previous_truth;
  while (walk.source->read(frame).ok()) {
    const FrameTruth& truth = *frameTruthOf(*walk.source);
    const cv::Mat& mask = *maskOf(*walk.source);
    const ImageCamera camera = ImageCamera::perspective(cameraAt(*walk.recording, frame.index));
    EXPECT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kOk);
    const RigPose true_pose = recordedRigPose(model, truth, walk.node_rest);
    // The clip's first frame is CMU's calibration T-pose; the walk starts on the next.
    if (frame.index < kFirstFrame) {
      previous_truth = true_pose;
      continue;
    }
    if (frame.index == kFirstFrame)
      pose = true_pose;
    else if (start == Start::kPreviousTruth)
      pose = previous_truth;
    previous_truth = true_pose;
    PoseSolveFrame input;
    input.camera = &camera;
    input.silhouette = &silhouette;
    input.floor = PoseSolveFrame::Floor{};  // the recording's world is its floor frame, y up
    const auto t0 = std::chrono::steady_clock::now();
    solver.solve(input, body, pose);
    run.solve_ms +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    rendered.compute(body.vertices(), model.triangles(), camera);
    run.iou.push_back(silhouetteIoU(rendered.mask(), mask));
    run.mpjpe_mm.push_back(mpjpeMm(body, joint_nodes, truth));
    exact.setPose(true_pose);  // the ceiling: the true pose on the same rig and shape
    rendered.compute(exact.vertices(), model.triangles(), camera);
    run.truth_iou.push_back(silhouetteIoU(rendered.mask(), mask));
  }
  run.solve_ms /= std::max<size_t>(1, run.iou.size());
  return run;
}

// One update reaches the frame from the previous frame's pose: a walker's limbs move a
// few centimetres a frame (frames 1-74; frame 0 is the clip's calibration T-pose). The body fits
// the dressed silhouette a little better than the true body does (clothes), and its joints stay
// within a few centimetres of the truth.
TEST(PoseTracking, OneUpdateFollowsTheWalkFromThePreviousPose) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  ASSERT_TRUE(model.hasRig()) << "the default model predates the rig: rerun scripts/setup.sh";
  const WalkRun run = trackWalk(model, Start::kPreviousTruth);
  ASSERT_EQ(run.iou.size(), 75u - kFirstFrame);
  std::printf(
      "  from the previous true pose: IoU %.3f (the true pose %.3f), MPJPE %.1f mm, "
      "%.2f ms a frame\n",
      mean(run.iou), mean(run.truth_iou), mean(run.mpjpe_mm), run.solve_ms);
  EXPECT_GT(mean(run.truth_iou), 0.8) << "the rig and the rest mesh are the recording's";
  EXPECT_GT(mean(run.iou), mean(run.truth_iou) - 0.03);
  EXPECT_LT(mean(run.mpjpe_mm), 70.0);  // 51 measured
  // Left to itself from the first frame the track drifts (silhouettes alone, a side view,
  // no motion prior yet): measured, not yet bounded. docs/tracking.md.
  const WalkRun free = trackWalk(model, Start::kFreeRunning);
  std::printf("  free-running from the first true pose: IoU %.3f, MPJPE %.1f mm\n", mean(free.iou),
              mean(free.mpjpe_mm));
}

TEST(PoseTracking, RecordedTruthOnTheRigRefusesWhatItCannotPlace) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  ASSERT_TRUE(model.hasRig());
  Walk walk;
  if (!openWalk(model, walk)) return;
  FrameTruth truth;
  truth.index = 4;
  EXPECT_ERROR_HAS(recordedRigPose(model, truth, walk.node_rest), "frame 4 has no root position");
  truth.root_position_m = Eigen::Vector3d(0, 1, 0);
  EXPECT_ERROR_HAS(recordedRigPose(model, truth, walk.node_rest.topRows(2)), "2 rest nodes");
  truth.pose["no-such-bone"] = Eigen::Quaterniond(0, 1, 0, 0);
  const RigPose pose = recordedRigPose(model, truth, walk.node_rest);
  for (const Eigen::Quaterniond& q : pose.bone_rotations)
    EXPECT_TRUE(q.isApprox(Eigen::Quaterniond::Identity()));
  Recording bare = *walk.recording;
  bare.subject->rest_mesh.clear();
  EXPECT_ERROR_HAS(recordedRestMesh(model, bare), "no rest mesh");
}

// From a true pose disturbed (the body 6 cm off, every tracked bone turned 0.15 rad), the
// solve moves the joints back towards the truth and the outline onto the silhouette.
TEST(PoseTracking, RecoversFromADisturbedPose) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  ASSERT_TRUE(model.hasRig());
  Walk walk;
  if (!openWalk(model, walk)) return;
  const std::vector<int> joint_nodes = jointNodes(model);
  SkinnedBody body(model.rig(), trackedBones(model.boneNames()));
  body.setRest(walk.rest, walk.node_rest);
  PoseSolver solver(model);
  ModelSilhouette rendered;
  Silhouette silhouette;
  Frame frame;
  std::mt19937 random(7);
  std::normal_distribution<double> normal;
  double before_mm = 0, after_mm = 0, before_iou = 0, after_iou = 0;
  int tried = 0;
  while (walk.source->read(frame).ok()) {
    if (frame.index % 15 != 5) continue;
    const FrameTruth& truth = *frameTruthOf(*walk.source);
    const cv::Mat& mask = *maskOf(*walk.source);
    const ImageCamera camera = ImageCamera::perspective(cameraAt(*walk.recording, frame.index));
    ASSERT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kOk);
    RigPose pose = recordedRigPose(model, truth, walk.node_rest);
    pose.root_offset_m += Eigen::Vector3d(0.06, 0, 0.03);
    for (int b : body.trackedBoneIndices()) {
      const Eigen::Vector3d axis = Eigen::Vector3d(normal(random), normal(random), normal(random));
      pose.bone_rotations[b] =
          pose.bone_rotations[b] * Eigen::Quaterniond(Eigen::AngleAxisd(0.15, axis.normalized()));
    }
    body.setPose(pose);
    before_mm += mpjpeMm(body, joint_nodes, truth);
    rendered.compute(body.vertices(), model.triangles(), camera);
    before_iou += silhouetteIoU(rendered.mask(), mask);
    PoseSolveFrame input;
    input.camera = &camera;
    input.silhouette = &silhouette;
    input.floor = PoseSolveFrame::Floor{};
    PoseSolveOptions options;
    options.rounds = 6;
    const PoseSolveReport report = solver.solve(input, body, pose, options);
    EXPECT_GT(report.pairs, 100);
    EXPECT_LE(report.cost_after, report.cost_before);
    after_mm += mpjpeMm(body, joint_nodes, truth);
    rendered.compute(body.vertices(), model.triangles(), camera);
    after_iou += silhouetteIoU(rendered.mask(), mask);
    ++tried;
  }
  ASSERT_EQ(tried, 5);
  std::printf("  disturbed: MPJPE %.1f -> %.1f mm, IoU %.3f -> %.3f\n", before_mm / tried,
              after_mm / tried, before_iou / tried, after_iou / tried);
  // 109 -> 83 mm measured: the dressed outline biases the joints, and the loose floor
  // (PoseSolveOptions::floor_sigma_m) brings the depth back slowly.
  EXPECT_LT(after_mm, 0.85 * before_mm);
  EXPECT_GT(after_iou, before_iou + 0.2);  // 0.57 -> 0.85
}

}  // namespace
}  // namespace embody
