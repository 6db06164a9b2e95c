// `embody replay`: the main job until the tracker exists. Replays a recording through the
// tracker's pipeline (tracker/pipeline.h: segmentation and silhouettes), checks the
// recording's ground truth against its images (synth/truth_check.h), shows it in a window
// with --display and writes a report (and overlay frames with --out). Only the wiring is
// here.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "apps/commands.h"
#include "apps/progress.h"
#include "capture/frame_source.h"
#include "capture/recording.h"
#include "core/error.h"
#include "display/image_grid.h"
#include "display/overlay.h"
#include "display/viewer.h"  // the Viewer only where EMBODY_HAVE_VIEWER
#include "synth/truth_check.h"
#include "tracker/pipeline.h"

namespace embody::apps {
namespace {

struct ReplayArgs {
  std::string recording, out;
  bool display = false, json = false, quiet = false, segment = false;
  int max_frames = 0;
};

// The silhouette (green) under the recorded 2D joints (red dots), as far as there are any.
std::vector<Overlay> frameOverlays(const PipelineFrame& f, const FrameTruth* truth) {
  std::vector<Overlay> overlays;
  if (f.status == SilhouetteStatus::kOk) {
    overlays.push_back(Overlay{f.silhouette.points_px, cv::Scalar(0, 255, 0), 2, true, false});
  }
  if (truth) {
    Overlay joints{{}, cv::Scalar(0, 0, 255), 5, false, true};
    for (const auto& p : truth->joints_2d) joints.points_px.push_back(p.cast<float>());
    overlays.push_back(std::move(joints));
  }
  return overlays;
}

// Writes DIR/frame_NNNNNN.png: the frame with its overlays, the person mask and the
// re-rendered true body side by side. `overlay` and `canvas` are reused.
void writeOverlayFrame(const std::filesystem::path& dir, const PipelineFrame& f,
                       std::span<const Overlay> overlays, const cv::Mat& true_body_mask,
                       cv::Mat& overlay, cv::Mat& canvas) {
  f.frame.image.copyTo(overlay);
  drawOverlays(overlays, overlay);
  const GridTile tiles[] = {{overlay, "frame + silhouette + joints"},
                            {f.mask, "person mask"},
                            {true_body_mask, "true body, re-rendered"}};
  tileImages(tiles, ImageGridOptions{{320, 240}, 3}, canvas);
  char name[64];
  std::snprintf(name, sizeof(name), "frame_%06lld.png", static_cast<long long>(f.frame.index));
  cv::imwrite((dir / name).string(), canvas);
}

nlohmann::json reportJson(const ReplayArgs& args, const Recording& recording,
                          const PipelineReport& pipeline, const TruthCheckReport& truth) {
  nlohmann::json report;
  report["recording"] = args.recording;
  report["frames"] = pipeline.frames;
  report["frame_count"] = recording.frame_count;
  report["silhouette_status"] = pipeline.silhouette_status;
  report["mean_contour_points"] = pipeline.meanContourPoints();
  if (truth.joints) {
    report["joint_reprojection_px_mean"] = truth.jointErrorPxMean();
    report["joint_reprojection_px_max"] = truth.joint_error_px_max;
  }
  if (truth.body_frames) report["true_body_inside_mask"] = truth.insideFractionMean();
  if (recording.subject) {
    const auto& m = recording.subject->measurements;
    if (m.height_m) report["subject_height_m"] = *m.height_m;
    if (m.weight_kg) report["subject_weight_kg"] = *m.weight_kg;
  }
  return report;
}

void printReport(const ReplayArgs& args, const Recording& recording, const PipelineReport& pipeline,
                 const TruthCheckReport& truth) {
  std::printf("replayed %lld/%lld frames of %s\n", static_cast<long long>(pipeline.frames),
              static_cast<long long>(recording.frame_count), args.recording.c_str());
  for (const auto& [name, count] : pipeline.silhouette_status) {
    std::printf("  silhouette %-15s %d frames\n", name.c_str(), count);
  }
  if (truth.joints) {
    std::printf("  2D joints vs projected 3D joints: mean %.3f px, max %.3f px\n",
                truth.jointErrorPxMean(), truth.joint_error_px_max);
  }
  if (truth.body_frames) {
    std::printf("  re-rendered true body inside the person mask: %.2f %%\n",
                100 * truth.insideFractionMean());
  } else if (recording.subject) {
    std::printf("  (no MakeHuman cache: ground-truth body not re-rendered)\n");
  }
}

int runReplay(const ReplayArgs& args) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openRecording(args.recording, source);
  if (!status.ok()) throw Error(status.message);
  const Recording& recording = *recordingOf(*source);
  TruthChecker truth(recording);
#if EMBODY_HAVE_VIEWER
  std::unique_ptr<Viewer> viewer;
  if (args.display) {
    std::string error;
    viewer =
        Viewer::open({"embody replay", recording.width, recording.height, true, false}, &error);
    if (!viewer) throw Error("cannot open a window: " + error);
  }
#else
  if (args.display) {
    throw Error("--display: this embody was built without the viewer (EMBODY_BUILD_DISPLAY=OFF)");
  }
#endif
  if (!args.out.empty()) std::filesystem::create_directories(args.out);

  PipelineOptions options;
  options.masks = args.segment ? PipelineOptions::Masks::kBackgroundModel
                               : PipelineOptions::Masks::kRecordedFirst;
  options.max_frames = std::max(args.max_frames, 0);
  ProgressBar bar(!args.quiet && !args.json);
  cv::Mat overlay, canvas;
  const PipelineReport report = runPipeline(*source, options, [&](const PipelineFrame& f) {
    const FrameTruth* frame_truth = frameTruthOf(*source);
    truth.check(f.frame.index, frame_truth, f.mask);
    const std::vector<Overlay> overlays = frameOverlays(f, frame_truth);
#if EMBODY_HAVE_VIEWER
    if (viewer) {
      viewer->show(f.frame.image, overlays);
      if (viewer->closeRequested()) return false;
    }
#endif
    if (!args.out.empty() && f.number % 10 == 0) {
      writeOverlayFrame(args.out, f, overlays, truth.renderedMask(), overlay, canvas);
    }
    bar.update("frames", static_cast<int>(f.number + 1), static_cast<int>(f.total));
    return true;
  });

  const nlohmann::json json = reportJson(args, recording, report, truth.report());
  if (!args.out.empty()) {
    std::ofstream(std::filesystem::path(args.out) / "report.json") << json.dump(2) << "\n";
  }
  if (args.json) {
    std::printf("%s\n", json.dump().c_str());
  } else {
    printReport(args, recording, report, truth.report());
  }
  return 0;
}

}  // namespace

Command addReplayCommand(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "replay", "Replay a recording: segment, extract silhouettes, check ground truth");
  auto args = std::make_shared<ReplayArgs>();
  sub->add_option("recording", args->recording, "Recording sidecar (.json)")->required();
  sub->add_option("--out", args->out, "Write report.json and overlay frames here");
  sub->add_flag("--display", args->display, "Show the replay in a window");
  sub->add_flag("--segment", args->segment,
                "Segment with the background model even if the recording has masks");
  sub->add_option("--frames", args->max_frames, "Stop after this many frames (0: all)");
  sub->add_flag("--json", args->json, "Print the report as JSON on the last line");
  sub->add_flag("--quiet", args->quiet, "No progress bar");
  Command command;
  command.app = sub;
  command.run = [args] { return runReplay(*args); };
  return command;
}

}  // namespace embody::apps
