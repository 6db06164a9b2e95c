// `embody replay`: the main job until the tracker exists. Replays a recording through
// the capture layer, segments each frame (the recording's mask, or the background
// model when it has none), extracts the silhouette the fitter will use, and checks the
// recording's ground truth against its images: the re-rendered true body must lie inside
// the dressed person's mask, and the true 3D joints must project onto the stored 2D ones.
// Shows it in a window with --display; writes a report (and overlay frames with --out).
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <fstream>
#include <optional>

#include "apps/commands.h"
#include "apps/progress.h"
#include "capture/frame_source.h"
#include "capture/recording.h"
#include "display/image_grid.h"
#include "display/viewer.h"  // Overlay; the Viewer itself only when EMBODY_HAVE_DISPLAY
#include "core/error.h"
#include "body/paths.h"
#include "synth/render.h"
#include "synth/shape_json.h"
#include "tracker/background.h"
#include "tracker/silhouette.h"

namespace embody::apps {
namespace {

// Everything needed to re-render the recorded subject from its ground truth.
struct TruthBody {
  MakehumanData data;
  ShapedBody body;
};

std::optional<TruthBody> loadTruthBody(const Recording& recording) {
  if (!recording.subject || !std::filesystem::exists(makehumanDir() / "public")) return {};
  TruthBody truth{MakehumanData::load(makehumanDir()), {}};
  truth.body = shapeBody(truth.data, shapeFromJson(recording.subject->parameters,
                                                   recording.sidecar.string() + " subject"));
  return truth;
}

// The recorded pose of a frame as a BodyPose of the skeleton.
BodyPose truthPose(const TruthBody& truth, const FrameTruth& frame, const std::string& what) {
  BodyPose pose = BodyPose::rest(truth.data.skeleton);
  for (const auto& [bone, q] : frame.pose) {
    const int b = truth.data.skeleton.findBone(bone);
    if (b < 0) throw Error(what + ": unknown bone '" + bone + "'");
    pose.bone_rotations[b] = q;
  }
  if (frame.root_position_m) {
    const int root = truth.data.skeleton.bones[0].head_node;
    pose.root_offset_m = *frame.root_position_m - truth.body.joint_rest.row(root).transpose();
  }
  return pose;
}

double fractionInside(const cv::Mat& inner, const cv::Mat& outer) {
  const int inner_px = cv::countNonZero(inner);
  if (inner_px == 0) return 1.0;
  cv::Mat both;
  cv::bitwise_and(inner, outer, both);
  return static_cast<double>(cv::countNonZero(both)) / inner_px;
}

}  // namespace

Command addReplayCommand(CLI::App& app) {
  auto* sub = app.add_subcommand("replay", "Replay a recording: segment, extract silhouettes, check ground truth");
  struct Args {
    std::string recording, out;
    bool display = false, json = false, quiet = false, segment = false;
    int max_frames = 0;
  };
  auto args = std::make_shared<Args>();
  sub->add_option("recording", args->recording, "Recording sidecar (.json)")->required();
  sub->add_option("--out", args->out, "Write report.json and overlay frames here");
  sub->add_flag("--display", args->display, "Show the replay in a window");
  sub->add_flag("--segment", args->segment, "Segment with the background model even if the recording has masks");
  sub->add_option("--frames", args->max_frames, "Stop after this many frames (0: all)");
  sub->add_flag("--json", args->json, "Print the report as JSON on the last line");
  sub->add_flag("--quiet", args->quiet, "No progress bar");
  Command command;
  command.app = sub;
  command.run = [args] {
    std::unique_ptr<FrameSource> source;
    CaptureStatus status = openRecording(args->recording, source);
    if (!status.ok()) throw Error(status.message);
    const Recording& recording = *recordingOf(*source);
    const std::optional<TruthBody> truth = loadTruthBody(recording);
#if EMBODY_HAVE_DISPLAY
    std::unique_ptr<Viewer> viewer;
    if (args->display) {
      std::string error;
      viewer = Viewer::open({"embody replay", recording.width, recording.height, true, false}, &error);
      if (!viewer) throw Error("cannot open a window: " + error);
    }
#else
    if (args->display) {
      throw Error("--display: this embody was built without display support "
                  "(EMBODY_BUILD_DISPLAY=OFF)");
    }
#endif
    if (!args->out.empty()) std::filesystem::create_directories(args->out);

    auto segmenter = createMixtureSegmenter();
    Frame frame;
    cv::Mat mask, overlay, canvas;
    Silhouette silhouette;
    Renderer renderer;
    RenderOutput rendered;
    Vertices posed;
    std::map<std::string, int> statuses;
    double inside_sum = 0, joint_error_sum = 0, joint_error_max = 0;
    int frames = 0, inside_frames = 0, joint_count = 0, contour_points = 0;
    const int total = args->max_frames > 0 ? std::min<int64_t>(args->max_frames, recording.frame_count)
                                           : static_cast<int>(recording.frame_count);
    ProgressBar bar(!args->quiet && !args->json);
    while (frames < total) {
      status = source->read(frame);
      if (status.code == CaptureStatus::Code::kEndOfStream) break;
      if (!status.ok()) throw Error(status.message);
      const cv::Mat* recorded_mask = maskOf(*source);
      if (recorded_mask && !recorded_mask->empty() && !args->segment) {
        mask = *recorded_mask;
      } else {
        segmenter->apply(frame.image, mask);
      }
      const SilhouetteStatus s = extractSilhouette(mask, SilhouetteOptions{}, silhouette);
      ++statuses[toString(s)];
      if (s == SilhouetteStatus::kOk) contour_points += static_cast<int>(silhouette.points_px.size());

      const FrameTruth* frame_truth = frameTruthOf(*source);
      const PinholeCamera camera = cameraAt(recording, frame.index);
      std::vector<Overlay> overlays;
      if (frame_truth) {
        for (size_t j = 0; j < frame_truth->joints_3d.size() && j < frame_truth->joints_2d.size(); ++j) {
          const double e = (camera.project(frame_truth->joints_3d[j]) - frame_truth->joints_2d[j]).norm();
          joint_error_sum += e;
          joint_error_max = std::max(joint_error_max, e);
          ++joint_count;
        }
        Overlay joints{{}, cv::Scalar(0, 0, 255), 5, false, true};
        for (const auto& p : frame_truth->joints_2d) joints.points_px.push_back(p.cast<float>());
        overlays.push_back(joints);
      }
      if (truth && frame_truth) {
        skinPoints(truth->body.rest_vertices, truth->data.mesh.skin,
                   skinningTransforms(truth->data.skeleton, truth->body.joint_rest,
                                      truthPose(*truth, *frame_truth, recording.sidecar.string() +
                                                " frame " + std::to_string(frame.index))),
                   posed);
        RenderLayer layer;
        layer.vertices = &posed;
        layer.triangles = &truth->data.mesh.body_triangles;
        renderer.render(camera, std::span<const RenderLayer>(&layer, 1), cv::Mat(), RenderOptions{}, rendered);
        inside_sum += fractionInside(rendered.mask, mask);
        ++inside_frames;
      }
      if (s == SilhouetteStatus::kOk) {
        overlays.insert(overlays.begin(), Overlay{silhouette.points_px, cv::Scalar(0, 255, 0), 2, true, false});
      }
#if EMBODY_HAVE_DISPLAY
      if (viewer) {
        viewer->show(frame.image, overlays);
        if (viewer->closeRequested()) break;
      }
#endif
      if (!args->out.empty() && frames % 10 == 0) {
        frame.image.copyTo(overlay);
        for (const Overlay& o : overlays) {
          std::vector<cv::Point> points;
          for (const auto& p : o.points_px) points.emplace_back(cvRound(p.x()), cvRound(p.y()));
          if (o.as_points) {
            for (const auto& p : points) cv::circle(overlay, p, 3, o.colour_bgr, cv::FILLED);
          } else {
            cv::polylines(overlay, points, o.closed, o.colour_bgr, 2);
          }
        }
        const GridTile tiles[] = {{overlay, "frame + silhouette + joints"}, {mask, "person mask"},
                                  {rendered.mask, "true body, re-rendered"}};
        tileImages(tiles, ImageGridOptions{{320, 240}, 3}, canvas);
        char name[64];
        std::snprintf(name, sizeof(name), "frame_%06lld.png", static_cast<long long>(frame.index));
        cv::imwrite((std::filesystem::path(args->out) / name).string(), canvas);
      }
      ++frames;
      bar.update("frames", frames, total);
    }
    nlohmann::json report;
    report["recording"] = args->recording;
    report["frames"] = frames;
    report["frame_count"] = recording.frame_count;
    report["silhouette_status"] = statuses;
    report["mean_contour_points"] = frames ? static_cast<double>(contour_points) / frames : 0.0;
    if (joint_count) {
      report["joint_reprojection_px_mean"] = joint_error_sum / joint_count;
      report["joint_reprojection_px_max"] = joint_error_max;
    }
    if (inside_frames) report["true_body_inside_mask"] = inside_sum / inside_frames;
    if (recording.subject) {
      const auto& m = recording.subject->measurements;
      if (m.height_m) report["subject_height_m"] = *m.height_m;
      if (m.weight_kg) report["subject_weight_kg"] = *m.weight_kg;
    }
    if (!args->out.empty()) {
      std::ofstream(std::filesystem::path(args->out) / "report.json") << report.dump(2) << "\n";
    }
    if (args->json) {
      std::printf("%s\n", report.dump().c_str());
    } else {
      std::printf("replayed %d/%lld frames of %s\n", frames, static_cast<long long>(recording.frame_count),
                  args->recording.c_str());
      for (const auto& [name, count] : statuses) std::printf("  silhouette %-15s %d frames\n", name.c_str(), count);
      if (joint_count) {
        std::printf("  2D joints vs projected 3D joints: mean %.3f px, max %.3f px\n",
                    joint_error_sum / joint_count, joint_error_max);
      }
      if (inside_frames) {
        std::printf("  re-rendered true body inside the person mask: %.2f %%\n", 100 * inside_sum / inside_frames);
      } else if (recording.subject) {
        std::printf("  (no MakeHuman cache: ground-truth body not re-rendered)\n");
      }
    }
    return 0;
  };
  return command;
}

}  // namespace embody::apps
