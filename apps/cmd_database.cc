// `embody database`: synthesise a registered database (synth/database_builder.h).
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "apps/progress.h"
#include "apps/shared_data.h"
#include "body/paths.h"
#include "model/database.h"
#include "synth/database_builder.h"

namespace embody::apps {
namespace {

nlohmann::json statsJson(const PopulationStats& s) {
  auto one = [](const MeasureStats& m) {
    return nlohmann::json{{"mean", m.mean}, {"sd", m.sd}, {"n", m.count}};
  };
  return {{"stature_m", one(s.stature_m)},
          {"weight_kg", one(s.weight_kg)},
          {"chest_girth_m", one(s.chest_girth_m)},
          {"waist_girth_m", one(s.waist_girth_m)},
          {"hip_girth_m", one(s.hip_girth_m)}};
}

void printStatsTable(const char* title, const PopulationStats& ours, const PopulationStats& ansur) {
  std::printf("%s            synthetic (mean ± sd)     ANSUR II (mean ± sd)\n", title);
  auto row = [](const char* name, const MeasureStats& a, const MeasureStats& b, double scale,
                const char* unit) {
    std::printf("  %-16s %7.1f ± %5.1f %-3s        %7.1f ± %5.1f %s\n", name, a.mean * scale,
                a.sd * scale, unit, b.mean * scale, b.sd * scale, unit);
  };
  row("stature", ours.stature_m, ansur.stature_m, 100, "cm");
  row("weight", ours.weight_kg, ansur.weight_kg, 1, "kg");
  row("chest girth", ours.chest_girth_m, ansur.chest_girth_m, 100, "cm");
  row("waist girth", ours.waist_girth_m, ansur.waist_girth_m, 100, "cm");
  row("hip girth", ours.hip_girth_m, ansur.hip_girth_m, 100, "cm");
}

}  // namespace

Command addDatabaseCommand(CLI::App& app) {
  auto* sub =
      app.add_subcommand("database", "Synthesise a registered database of N subjects x M poses");
  struct Args {
    DatabaseOptions options;
    std::string out;
    std::string ansur = defaultSharedData("ansur").string();
    std::string mocap = defaultSharedData("mocap").string();
    bool stats_json = false;
    bool quiet = false;
  };
  auto args = std::make_shared<Args>();
  sub->add_option("--subjects", args->options.subjects, "Number of subjects")
      ->capture_default_str();
  sub->add_option("--poses", args->options.poses,
                  "Number of poses: rest, the 37 MakeHuman poses, then CMU frames")
      ->capture_default_str();
  sub->add_option("--seed", args->options.seed, "Random seed (the database is a function of it)")
      ->capture_default_str();
  sub->add_option("--out", args->out, "Output file (.embodydb)")->required();
  sub->add_option("--drop", args->options.drop_fraction,
                  "Fraction of (subject, pose) pairs to leave out")
      ->capture_default_str();
  sub->add_option("--jitter-deg", args->options.pose_jitter_deg,
                  "Per-subject joint variation, s.d. in degrees")
      ->capture_default_str();
  sub->add_flag("--full-resolution", args->options.full_resolution,
                "Store the 13380-vertex body, not the tracking mesh");
  sub->add_option("--tracking-vertices", args->options.topology.target_vertices,
                  "Vertices of the tracking mesh")
      ->capture_default_str();
  sub->add_option("--ansur", args->ansur, "ANSUR II directory (empty: compiled-in statistics)")
      ->capture_default_str();
  sub->add_option("--mocap", args->mocap, "Directory of CMU BVH clips to sample poses from")
      ->capture_default_str();
  sub->add_option("--frames-per-clip", args->options.frames_per_clip,
                  "Frames sampled from each clip")
      ->capture_default_str();
  sub->add_option("--held-out-clip", args->options.held_out_clip,
                  "Clip never used (novel-pose tests)")
      ->capture_default_str();
  sub->add_flag("--stats-json", args->stats_json,
                "Print the population's stature/weight/girth means and s.d. next to ANSUR II's as "
                "JSON (last line)");
  sub->add_flag("--quiet", args->quiet, "No progress bar");
  Command command;
  command.app = sub;
  command.run = [args] {
    const MakehumanData data = MakehumanData::load(makehumanDir());
    DatabaseOptions options = args->options;
    options.population.ansur_dir = existingOrEmpty(args->ansur);
    options.mocap_dir = existingOrEmpty(args->mocap);
    ProgressBar bar(!args->quiet);
    const DatabaseReport report = buildDatabase(
        data, options, args->out,
        [&](const char* stage, int done, int total) { bar.update(stage, done, total); });
    const auto bytes = std::filesystem::file_size(args->out);
    std::printf(
        "wrote %s: %d subjects x %d poses, %d meshes, %.1f MB; population %.1f s, meshes %.1f s\n",
        args->out.c_str(), options.subjects, options.poses, report.pairs, bytes / 1e6,
        report.population_seconds, report.meshes_seconds);
    std::printf("population source: %s\n", options.population.ansur_dir.empty()
                                               ? "ANSUR II summary statistics (compiled in)"
                                               : options.population.ansur_dir.c_str());
    nlohmann::json stats;
    for (bool male : {true, false}) {
      const PopulationStats ours = statsOfMeasured(report.subjects, male);
      const PopulationStats ansur = options.population.ansur_dir.empty()
                                        ? ansurSummary(male)
                                        : statsOf(readAnsur(options.population.ansur_dir), male);
      if (!args->stats_json) printStatsTable(male ? "men  " : "women", ours, ansur);
      stats[male ? "male" : "female"] = {{"synthetic", statsJson(ours)},
                                         {"ansur", statsJson(ansur)}};
    }
    if (args->stats_json) std::printf("%s\n", stats.dump().c_str());
    return 0;
  };
  return command;
}

}  // namespace embody::apps
