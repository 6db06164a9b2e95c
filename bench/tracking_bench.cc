// The tracker's per-frame pose update (tracker/pose_solver.h) and its parts, on the
// bundled walk (recordings/walk_side.json, 640x480) with the subject's rest shape: posing
// the skinned body, its vertex Jacobian, and one frame's solve from the previous frame's
// true pose. Needs the default model with its rig (scripts/setup.sh); without it the
// benchmarks say so and stop.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "capture/frame_source.h"
#include "capture/recording.h"
#include "synth/default_models.h"
#include "synth/recording_truth.h"
#include "tracker/pose_solver.h"

namespace {

using namespace embody;

// The walk's frame 30 (mask, silhouette, camera), its true pose and frame 29's, and the
// subject's rest shape on the model's vertices.
struct WalkFrame {
  bool ok = false;
  Vertices rest, node_rest;
  cv::Mat mask;
  Silhouette silhouette;
  ImageCamera camera;
  RigPose pose, previous_pose;
};

const WalkFrame& walkFrame() {
  static const WalkFrame frame = [] {
    WalkFrame w;
    const BilinearModel* model = loadedDefaultModel();
    if (!model || !model->hasRig()) return w;
    std::unique_ptr<FrameSource> source;
    const auto sidecar = std::filesystem::path(EMBODY_SOURCE_DIR) / "recordings/walk_side.json";
    if (!openRecording(sidecar, source).ok()) return w;
    const Recording& recording = *recordingOf(*source);
    w.rest = recordedRestMesh(*model, recording);
    model->rigNodeRest(w.rest, w.node_rest);
    Frame f;
    while (source->read(f).ok() && f.index < 30)
      w.previous_pose = recordedRigPose(*model, *frameTruthOf(*source), w.node_rest);
    w.pose = recordedRigPose(*model, *frameTruthOf(*source), w.node_rest);
    w.mask = maskOf(*source)->clone();
    w.camera = ImageCamera::perspective(cameraAt(recording, f.index));
    w.ok = extractSilhouette(w.mask, {}, w.silhouette) == SilhouetteStatus::kOk;
    return w;
  }();
  return frame;
}

bool ready(benchmark::State& state) {
  if (walkFrame().ok) return true;
  state.SkipWithError("no default model with a rig, or no bundled walk: run scripts/setup.sh");
  return false;
}

// Skinning the whole body (3988 vertices) in a walking pose.
void BM_SkinnedBodyPose(benchmark::State& state) {
  if (!ready(state)) return;
  const BilinearModel& model = *loadedDefaultModel();
  SkinnedBody body(model.rig(), trackedBones(model.boneNames()));
  body.setRest(walkFrame().rest, walkFrame().node_rest);
  for (auto _ : state) {
    body.setPose(walkFrame().pose);
    benchmark::DoNotOptimize(body.vertices().data());
  }
}
BENCHMARK(BM_SkinnedBodyPose)->Unit(benchmark::kMicrosecond);

// The closed-form Jacobian of 400 vertices (a frame's outline pairs) over the root and
// 23 tracked bones (72 parameters).
void BM_SkinnedVertexJacobian(benchmark::State& state) {
  if (!ready(state)) return;
  const BilinearModel& model = *loadedDefaultModel();
  SkinnedBody body(model.rig(), trackedBones(model.boneNames()));
  body.setRest(walkFrame().rest, walkFrame().node_rest);
  body.setPose(walkFrame().pose);
  Eigen::Matrix<double, 3, Eigen::Dynamic> jacobian;
  for (auto _ : state) {
    for (int v = 0; v < 400; ++v) {
      body.vertexJacobian(v * 9, jacobian);
      benchmark::DoNotOptimize(jacobian.data());
    }
  }
}
BENCHMARK(BM_SkinnedVertexJacobian)->Unit(benchmark::kMicrosecond);

// One frame's pose update from the previous frame's true pose (the default options: 3
// correspondence rounds of 2 steps, the outline at half resolution, the floor given).
void BM_PoseSolveFrame(benchmark::State& state) {
  if (!ready(state)) return;
  const BilinearModel& model = *loadedDefaultModel();
  const WalkFrame& w = walkFrame();
  SkinnedBody body(model.rig(), trackedBones(model.boneNames()));
  body.setRest(w.rest, w.node_rest);
  PoseSolver solver(model);
  PoseSolveFrame input;
  input.camera = &w.camera;
  input.silhouette = &w.silhouette;
  input.floor = PoseSolveFrame::Floor{};
  PoseSolveOptions options;
  options.rounds = static_cast<int>(state.range(0));
  RigPose pose;
  PoseSolveReport report;
  for (auto _ : state) {
    pose = w.previous_pose;
    report = solver.solve(input, body, pose, options);
    benchmark::DoNotOptimize(pose.root_offset_m.data());
  }
  state.counters["pairs"] = report.pairs;
  state.counters["rms_px"] = report.rms_distance_px;
}
BENCHMARK(BM_PoseSolveFrame)->Arg(1)->Arg(3)->ArgName("rounds")->Unit(benchmark::kMillisecond);

}  // namespace
BENCHMARK_MAIN();
