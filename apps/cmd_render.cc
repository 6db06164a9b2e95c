// `embody render`: a synthetic recording of a dressed subject (synth/sequence.h).
#include <cstdio>
#include <sstream>

#include "apps/commands.h"
#include "apps/progress.h"
#include "apps/shared_data.h"
#include "body/paths.h"
#include "core/error.h"
#include "synth/population.h"
#include "synth/sequence.h"

namespace embody::apps {
namespace {

std::vector<std::string> splitList(const std::string& text) {
  std::vector<std::string> items;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) items.push_back(item);
  }
  return items;
}

struct RenderArgs {
  SequenceOptions options;
  std::string out, name = "clip", poses, clothes = "male_casualsuit01,shoes01", bvh, background;
  int subject = -1;
  bool png = false, quiet = false;
  MacroParameters macro;
};

void addRenderOptions(CLI::App* sub, RenderArgs& args) {
  auto& o = args.options;
  sub->add_option("--out", args.out, "Output directory")->required();
  sub->add_option("--name", args.name, "Recording name: <out>/<name>.json + video")
      ->capture_default_str();
  sub->add_option("--bvh", args.bvh,
                  "Follow this BVH clip (e.g. ../shared/data/mocap/cmu_02_02.bvh)");
  sub->add_option("--bvh-first-frame", o.bvh_first_frame, "First clip frame")
      ->capture_default_str();
  sub->add_option("--bvh-step", o.bvh_frame_step, "Clip frames per rendered frame")
      ->capture_default_str();
  sub->add_option("--poses", args.poses,
                  "Without --bvh: comma-separated pose chain (MakeHuman names or rest)");
  sub->add_option("--frames-per-pose", o.frames_per_pose,
                  "Frames from one pose of the chain to the next")
      ->capture_default_str();
  sub->add_option("--frames", o.max_frames, "At most this many frames (0: all)")
      ->capture_default_str();
  sub->add_option("--fps", o.fps, "Frame rate of the recording")->capture_default_str();
  sub->add_option("--clothes", args.clothes, "Comma-separated clothes proxies ('' for none)")
      ->capture_default_str();
  sub->add_option("--skin", o.skin, "Skin texture name ('' for flat colour)")
      ->capture_default_str();
  sub->add_option(
      "--subject", args.subject,
      "Use subject N of the ANSUR-calibrated population (seed --seed) instead of --gender etc.");
  sub->add_option("--gender", args.macro.gender, "MakeHuman gender 0 (female) .. 1 (male)")
      ->capture_default_str();
  sub->add_option("--age", args.macro.age, "MakeHuman age 0..1 (0.5 = 25 years)")
      ->capture_default_str();
  sub->add_option("--muscle", args.macro.muscle, "MakeHuman muscle 0..1")->capture_default_str();
  sub->add_option("--weight", args.macro.weight, "MakeHuman weight 0..1")->capture_default_str();
  sub->add_option("--height", args.macro.height, "MakeHuman height 0..1")->capture_default_str();
  sub->add_option("--width", o.width, "Image width, pixels")->capture_default_str();
  sub->add_option("--image-height", o.height, "Image height, pixels")->capture_default_str();
  sub->add_option("--focal", o.focal_px, "Focal length, pixels")->capture_default_str();
  sub->add_option("--distance", o.camera_distance_m, "Camera distance from the subject, metres")
      ->capture_default_str();
  sub->add_option("--camera-height", o.camera_height_m, "Camera height above the floor, metres")
      ->capture_default_str();
  sub->add_option("--azimuth", o.azimuth_deg,
                  "Camera direction around the subject, degrees (0: in front)")
      ->capture_default_str();
  sub->add_option("--orbit", o.orbit_deg, "Moving camera: degrees it orbits over the sequence")
      ->capture_default_str();
  sub->add_option("--background", args.background, "Background image (default: a procedural room)");
  sub->add_option("--noise", o.render.noise_sigma, "Sensor noise, s.d. in 8-bit levels")
      ->capture_default_str();
  sub->add_option("--ambient", o.render.ambient, "Ambient light 0..1")->capture_default_str();
  sub->add_option("--seed", o.seed, "Seed of background, noise and population")
      ->capture_default_str();
  sub->add_flag("--png", args.png, "Write image + mask PNG pairs instead of videos");
  sub->add_flag("--quiet", args.quiet, "No progress bar");
}

// The sequence the arguments ask for: clothes, motion, storage and the subject's shape.
SequenceOptions sequenceOptions(const MakehumanData& data, const RenderArgs& args) {
  SequenceOptions options = args.options;
  options.clothes = splitList(args.clothes);
  options.bvh = args.bvh;
  options.background = args.background;
  if (!args.poses.empty()) options.pose_chain = splitList(args.poses);
  if (args.png) options.writer.storage = RecordingWriterOptions::Storage::kPngFrames;
  if (args.subject >= 0) {
    PopulationOptions population;
    population.subjects = args.subject + 1;
    population.seed = options.seed;
    population.ansur_dir = defaultSharedData("ansur");
    options.shape = samplePopulation(data, population).back().shape;
  } else {
    options.shape.macro = args.macro;
  }
  return options;
}

int runRender(const RenderArgs& args) {
  const MakehumanData data = MakehumanData::load(makehumanDir());
  const SequenceOptions options = sequenceOptions(data, args);
  std::filesystem::create_directories(args.out);
  const auto sidecar = std::filesystem::path(args.out) / (args.name + ".json");
  ProgressBar bar(!args.quiet);
  const SequenceReport report = renderSequence(
      data, options, sidecar, [&](int done, int total) { bar.update("frames", done, total); });
  std::printf("wrote %s: %d frames %dx%d (%s), render %.1f ms/frame, %.1f s in all\n",
              sidecar.c_str(), report.frames, options.width, options.height,
              report.video_codec.c_str(), report.render_ms_mean, report.seconds);
  return 0;
}

}  // namespace

Command addRenderCommand(CLI::App& app) {
  auto* sub = app.add_subcommand("render", "Render a synthetic recording with exact ground truth");
  auto args = std::make_shared<RenderArgs>();
  addRenderOptions(sub, *args);
  Command command;
  command.app = sub;
  command.run = [args] { return runRender(*args); };
  return command;
}

}  // namespace embody::apps
