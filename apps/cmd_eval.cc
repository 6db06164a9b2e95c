// `embody eval model`: reconstruction, pose transfer and synthesis time of a bilinear
// model on subjects held out of its training (synth/model_evaluation.h), next to the
// seed's formulation; `--variants` trains every variant on the same subjects and prints
// the table of README.md.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>

#include "apps/commands.h"
#include "apps/progress.h"
#include "apps/shared_data.h"
#include "body/makehuman.h"
#include "body/paths.h"
#include "core/error.h"
#include "model/bilinear_model.h"
#include "model/database.h"
#include "model/topology.h"
#include "synth/default_models.h"
#include "synth/fit_evaluation.h"
#include "synth/model_evaluation.h"

namespace embody::apps {
namespace {

nlohmann::json errorsJson(const ModelEvaluation& e) {
  return {{"reconstruction_mm_seen", e.reconstruction_seen.mean_mm},
          {"transfer_mm_seen", e.transfer_seen.mean_mm},
          {"reconstruction_mm_novel", e.reconstruction_novel.mean_mm},
          {"transfer_mm_novel", e.transfer_novel.mean_mm}};
}

nlohmann::json biometricsJson(const BiometricErrors& b) {
  if (b.subjects == 0) return nullptr;
  return {{"height_cm_mae", b.height_cm}, {"weight_kg_mae", b.weight_kg},
          {"chest_cm_mae", b.chest_cm},   {"waist_cm_mae", b.waist_cm},
          {"hip_cm_mae", b.hip_cm},       {"subjects", b.subjects}};
}

// The better of the two ways, per measure (a way that did not run does not count).
double better(double measured, double regressed, int regressed_subjects) {
  return regressed_subjects > 0 ? std::min(measured, regressed) : measured;
}

nlohmann::json statsJson(const ErrorStats& s) {
  return {{"mean_mm", s.mean_mm}, {"p95_mm", s.p95_mm}, {"meshes", s.meshes}};
}

std::string variantName(const BilinearOptions& o) {
  return std::string(shapeDefinitionName(o.shape_definition)) + " / " +
         poseFrameName(o.pose_frame) + " / " + poseSpaceName(o.pose_space);
}

// One row of the variant table, as JSON: the four errors with their 95th percentiles.
nlohmann::json rowJson(const std::string& name, const ModelEvaluation& e, bool is_default) {
  nlohmann::json row = errorsJson(e);
  row["variant"] = name;
  row["default"] = is_default;
  row["p95_mm"] = {e.reconstruction_seen.p95_mm, e.transfer_seen.p95_mm,
                   e.reconstruction_novel.p95_mm, e.transfer_novel.p95_mm};
  return row;
}

void printRow(const std::string& name, const ModelEvaluation& e, bool mark) {
  std::printf("| %s%s | %.1f (%.1f) | %.1f (%.1f) | %.1f (%.1f) | %.1f (%.1f) |\n", name.c_str(),
              mark ? " **(default)**" : "", e.reconstruction_seen.mean_mm,
              e.reconstruction_seen.p95_mm, e.transfer_seen.mean_mm, e.transfer_seen.p95_mm,
              e.reconstruction_novel.mean_mm, e.reconstruction_novel.p95_mm,
              e.transfer_novel.mean_mm, e.transfer_novel.p95_mm);
}

struct EvalArgs {
  std::string model = defaultModelPath().string();
  std::string seed_model = defaultSeedModelPath().string();
  std::string database = defaultDatabasePath().string();
  std::string mocap = defaultSharedData("mocap").string();
  EvaluationOptions options;
  bool variants = false, json = false, quiet = false;
};

void addEvalOptions(CLI::App* sub, EvalArgs& args) {
  sub->add_option("--model", args.model, "Model file (.embodymd)")->capture_default_str();
  sub->add_option("--seed-model", args.seed_model,
                  "The seed's formulation trained on the same subjects (trained here when the file "
                  "is absent)")
      ->capture_default_str();
  sub->add_option("--database", args.database, "The database the model was trained from")
      ->capture_default_str();
  sub->add_option("--mocap", args.mocap, "Directory holding the held-out CMU clip")
      ->capture_default_str();
  sub->add_option("--held-out-clip", args.options.held_out_clip)->capture_default_str();
  sub->add_option("--seen-poses", args.options.seen_poses_per_subject,
                  "Database poses per held-out subject")
      ->capture_default_str();
  sub->add_option("--clip-frames", args.options.novel_clip_frames, "Frames of the held-out clip")
      ->capture_default_str();
  sub->add_option("--jitter-poses", args.options.novel_jitter_poses,
                  "MakeHuman poses with fresh variation")
      ->capture_default_str();
  sub->add_flag("--variants", args.variants,
                "Train every variant (shape x pose frame x pose space) on the model's training "
                "subjects and print the table");
  sub->add_flag("--json", args.json, "Print the figures as one JSON object on the last line");
  sub->add_flag("--quiet", args.quiet, "No progress bar");
}

// What one evaluation run shares: the model, its database and the MakeHuman data, and
// training of other variants on the model's training subjects.
struct EvalContext {
  const EvalArgs& args;
  const BilinearModel& model;
  const Database& db;
  const MakehumanData& data;
  const EvaluationOptions& options;
  const std::function<void(const char*, int, int)>& progress;
  std::vector<int> training;  // the training subjects as database indices

  BilinearModel train(const BilinearOptions& o) const {
    return BilinearModel::learn(db, o, training, progress);
  }
  ModelEvaluation evaluate(const BilinearModel& m) const {
    return evaluateModel(data, db, m, options, progress);
  }
};

std::vector<int> trainingIndices(const BilinearModel& model, const Database& db) {
  std::vector<int> training;
  for (int id : model.trainingSubjects()) {
    for (int j = 0; j < static_cast<int>(db.header.subjects.size()); ++j) {
      if (db.header.subjects[j].id == id) training.push_back(j);
    }
  }
  return training;
}

// The seed's model is loaded (or trained) first, so that a stale or mismatched file
// fails before minutes of evaluation.
BilinearModel loadOrTrainSeed(const EvalContext& c) {
  if (std::filesystem::exists(c.args.seed_model)) {
    BilinearModel seed = BilinearModel::load(c.args.seed_model);
    if (seed.trainingSubjects() != c.model.trainingSubjects()) {
      throw Error("eval model: " + c.args.seed_model + " was trained on other subjects than " +
                  c.args.model);
    }
    return seed;
  }
  return c.train(seedFormulation(c.model.options()));
}

// With --variants, every other variant and the default with area weights alone, each
// printed as a row and appended to `rows`.
void variantRows(const EvalContext& c, const BilinearModel& seed, nlohmann::json& rows) {
  if (!c.args.variants) return;
  const BilinearOptions& ours = c.model.options();
  for (ShapeDefinition s : {ShapeDefinition::kReferencePose, ShapeDefinition::kSeedMean}) {
    for (PoseFrame f : {PoseFrame::kDeformationOnly, PoseFrame::kNone, PoseFrame::kFull}) {
      for (PoseSpace p : {PoseSpace::kPartPca, PoseSpace::kGlobalPca}) {
        BilinearOptions o = ours;
        o.shape_definition = s, o.pose_frame = f, o.pose_space = p;
        if (variantName(o) == variantName(ours)) continue;
        if (variantName(o) == variantName(seed.options())) continue;
        const ModelEvaluation e = c.evaluate(c.train(o));
        printRow(variantName(o), e, false);
        rows.push_back(rowJson(variantName(o), e, false));
      }
    }
  }
  if (ours.rebuild_rigidity > 0) {
    // What the rigid rebuild adds: the default with area weights alone.
    BilinearOptions o = ours;
    o.rebuild_rigidity = 0;
    const std::string name = variantName(o) + ", area-weighted rebuild";
    const ModelEvaluation e = c.evaluate(c.train(o));
    printRow(name, e, false);
    rows.push_back(rowJson(name, e, false));
  }
}

// The lines after the table: the vertex-offset baseline, biometrics, timing.
void printSummary(const ModelEvaluation& ours) {
  std::printf("| vertex offset B_rest + (A_posed - A_rest) | | %.1f (%.1f) | | %.1f (%.1f) |\n",
              ours.offset_transfer_seen.mean_mm, ours.offset_transfer_seen.p95_mm,
              ours.offset_transfer_novel.mean_mm, ours.offset_transfer_novel.p95_mm);
  const BiometricErrors& bm = ours.measured_biometrics;
  const BiometricErrors& br = ours.regressed_biometrics;
  std::printf(
      "biometrics, mean absolute error over %d held-out subjects: measured on the rest mesh: "
      "height "
      "%.2f cm, weight %.2f kg, chest %.2f cm, waist %.2f cm, hip %.2f cm\n",
      bm.subjects, bm.height_cm, bm.weight_kg, bm.chest_cm, bm.waist_cm, bm.hip_cm);
  if (br.subjects > 0) {
    std::printf(
        "  regressed from the shape coefficients: height %.2f cm, weight %.2f kg, chest %.2f cm, "
        "waist %.2f cm, hip %.2f cm\n",
        br.height_cm, br.weight_kg, br.chest_cm, br.waist_cm, br.hip_cm);
  }
  std::printf("synthesis %.3f ms (known body, new pose), %.3f ms (new body); projection %.1f ms\n",
              ours.synthesis_ms, ours.synthesis_new_shape_ms, ours.projection_ms);
  const KeypointErrors& k = ours.keypoints;
  if (k.meshes == 0) {
    std::printf(
        "keypoints: not measured (the model has no keypoint regressor or the database "
        "no keypoint truth)\n");
    return;
  }
  std::printf("keypoints, regressed vs skeleton truth on %d held-out meshes: mean %.1f mm\n",
              k.meshes, k.mean_mm_all);
  std::printf("| keypoint | mean mm | max mm |\n|---|---|---|\n");
  for (size_t i = 0; i < k.names.size(); ++i) {
    std::printf("| %s | %.1f | %.1f |\n", k.names[i].c_str(), k.mean_mm[i], k.max_mm[i]);
  }
}

nlohmann::json keypointsJson(const KeypointErrors& k) {
  if (k.meshes == 0) return nullptr;
  nlohmann::json j = {{"meshes", k.meshes}, {"mean_mm", k.mean_mm_all}};
  for (size_t i = 0; i < k.names.size(); ++i) {
    j["per_keypoint"][k.names[i]] = {{"mean_mm", k.mean_mm[i]}, {"max_mm", k.max_mm[i]}};
  }
  return j;
}

// The --json line.
nlohmann::json resultJson(const EvalContext& c, const ModelEvaluation& ours,
                          const ModelEvaluation& seeds, const nlohmann::json& rows) {
  const BiometricErrors& bm = ours.measured_biometrics;
  const BiometricErrors& br = ours.regressed_biometrics;
  const BilinearModel& model = c.model;
  nlohmann::json j = errorsJson(ours);
  j["offset_transfer_mm_novel"] = ours.offset_transfer_novel.mean_mm;
  j["offset_transfer_mm_seen"] = ours.offset_transfer_seen.mean_mm;
  j["seed_formulation"] = errorsJson(seeds);
  j["detail"] = {{"reconstruction_seen", statsJson(ours.reconstruction_seen)},
                 {"transfer_seen", statsJson(ours.transfer_seen)},
                 {"reconstruction_novel", statsJson(ours.reconstruction_novel)},
                 {"transfer_novel", statsJson(ours.transfer_novel)},
                 {"offset_transfer_novel", statsJson(ours.offset_transfer_novel)}};
  j["variants"] = rows;
  j["height_cm_mae"] = better(bm.height_cm, br.height_cm, br.subjects);
  j["weight_kg_mae"] = better(bm.weight_kg, br.weight_kg, br.subjects);
  j["biometrics"] = {{"measured", biometricsJson(bm)}, {"regressed", biometricsJson(br)}};
  j["synthesis_ms"] = ours.synthesis_ms;
  j["synthesis_new_shape_ms"] = ours.synthesis_new_shape_ms;
  j["projection_ms"] = ours.projection_ms;
  j["keypoint_mm_mean"] =
      ours.keypoints.meshes > 0 ? nlohmann::json(ours.keypoints.mean_mm_all) : nlohmann::json();
  j["keypoints"] = keypointsJson(ours.keypoints);
  nlohmann::json held_out = nlohmann::json::array();
  for (int i : ours.held_out) held_out.push_back(c.db.header.subjects[i].id);
  j["held_out"] = {{"subjects", held_out},
                   {"training_subjects", model.trainingSubjects().size()},
                   {"clip", c.options.mocap_dir.empty() ? "" : c.options.held_out_clip},
                   {"novel_poses", ours.novel_poses}};
  j["model"] = {{"shape_definition", shapeDefinitionName(model.options().shape_definition)},
                {"pose_frame", poseFrameName(model.options().pose_frame)},
                {"pose_space", poseSpaceName(model.options().pose_space)},
                {"parts", model.partCount()},
                {"pose_components", model.poseComponentCount()},
                {"shape_components", model.shapeComponentCount()}};
  return j;
}

int runEvalModel(const EvalArgs& args) {
  const BilinearModel model = BilinearModel::load(args.model);
  const Database db = readDatabase(args.database);
  const MakehumanData data = MakehumanData::load(makehumanDir());
  EvaluationOptions options = args.options;
  options.mocap_dir = existingOrEmpty(args.mocap);
  ProgressBar bar(!args.quiet);
  const std::function<void(const char*, int, int)> progress =
      [&](const char* stage, int done, int total) { bar.update(stage, done, total); };
  const EvalContext c{args, model, db, data, options, progress, trainingIndices(model, db)};
  const BilinearModel seed = loadOrTrainSeed(c);
  const ModelEvaluation ours = c.evaluate(model);
  const ModelEvaluation seeds = c.evaluate(seed);

  std::printf("held-out subjects: %zu of %zu (database %s); novel poses: %zu\n",
              ours.held_out.size(), db.header.subjects.size(), args.database.c_str(),
              ours.novel_poses.size());
  std::printf("mean vertex error, mm (95th percentile)\n");
  std::printf(
      "| variant (shape / pose frame / pose space) | reconstruction, seen | transfer, seen | "
      "reconstruction, novel | transfer, novel |\n|---|---|---|---|---|\n");
  nlohmann::json rows = nlohmann::json::array();
  printRow(variantName(model.options()), ours, true);
  rows.push_back(rowJson(variantName(model.options()), ours, true));
  variantRows(c, seed, rows);
  printRow(variantName(seed.options()) + " (the seed's)", seeds, false);
  rows.push_back(rowJson(variantName(seed.options()) + " (the seed's)", seeds, false));
  printSummary(ours);
  if (args.json) std::printf("%s\n", resultJson(c, ours, seeds, rows).dump().c_str());
  return 0;
}

// `embody eval fit`.
struct FitEvalArgs {
  std::string model = defaultModelPath().string();
  std::string database = defaultDatabasePath().string();
  std::string shared = sharedDataDir().string();
  std::vector<std::string> cases, scales;
  FitEvaluationOptions options;
  bool no_comparisons = false, json = false, quiet = false;
};

nlohmann::json numberOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nullptr; }

nlohmann::json fitErrorsJson(const FitErrors& e, const std::string& case_name) {
  nlohmann::json j = {{"height_cm_mae", numberOrNull(e.height_cm)},
                      {"weight_kg_mae", numberOrNull(e.weight_kg)},
                      {"girth_cm_mae", numberOrNull(e.girth_cm)},
                      {"height_cm_bias", numberOrNull(e.height_cm_bias)},
                      {"weight_kg_bias", numberOrNull(e.weight_kg_bias)},
                      {"girth_cm_bias", numberOrNull(e.girth_cm_bias)},
                      {"girth_to_height_pct", numberOrNull(e.girth_ratio_pct)},
                      {"vertex_mm_mean", numberOrNull(e.vertex_mm)},
                      {"vertex_mm_mean_scaled", numberOrNull(e.vertex_mm_scaled)},
                      {"posed_vertex_mm_mean", numberOrNull(e.posed_mm)},
                      {"iou_mean", numberOrNull(e.iou)},
                      {"focal_error_pct", numberOrNull(e.focal_pct)},
                      {"seconds_per_fit", numberOrNull(e.seconds)},
                      {"subjects", e.fits},
                      {"failures", e.failures}};
  if (case_name == "unknown_focal") {
    j["focal_error_pct_near"] = numberOrNull(e.focal_pct_near);
    j["near_fits"] = e.near_fits;
  }
  if (case_name == "multi4") j["height_cm_spread"] = numberOrNull(e.height_cm_spread);
  return j;
}

void printFitRow(const std::string& label, const FitErrors& e) {
  // A figure a row has no value for (a reference that estimates no weight, say): "-".
  auto cell = [](const char* format, double v) {
    if (!std::isfinite(v)) return std::string("-");
    char text[32];
    std::snprintf(text, sizeof text, format, v);
    return std::string(text);
  };
  auto withBias = [&](double mae, double bias) {
    return std::isfinite(mae) ? cell("%.2f", mae) + " (" + cell("%+.1f", bias) + ")" : "-";
  };
  std::printf("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %d%s |\n", label.c_str(),
              withBias(e.height_cm, e.height_cm_bias).c_str(),
              withBias(e.weight_kg, e.weight_kg_bias).c_str(),
              withBias(e.girth_cm, e.girth_cm_bias).c_str(),
              cell("%.1f", e.girth_ratio_pct).c_str(), cell("%.1f", e.vertex_mm).c_str(),
              cell("%.1f", e.vertex_mm_scaled).c_str(), cell("%.1f", e.posed_mm).c_str(),
              cell("%.3f", e.iou).c_str(), cell("%.1f", e.focal_pct).c_str(),
              cell("%.2f", e.seconds).c_str(), e.fits,
              e.failures ? (" (" + std::to_string(e.failures) + " failed)").c_str() : "");
}

int runEvalFit(const FitEvalArgs& args) {
  FitEvaluationOptions options = args.options;
  options.cases = args.cases;
  for (const std::string& name : args.scales) {
    const std::optional<ScaleReference> r = scaleReferenceFromName(name);
    if (!r) throw Error("eval fit: unknown scale reference \"" + name + "\"");
    options.scales.push_back(*r);
  }
  options.comparisons = !args.no_comparisons;
  options.shared_data_dir = existingOrEmpty(args.shared);
  options.Check();  // before minutes of loading
  if (!std::filesystem::exists(args.model)) {
    throw Error("eval fit: no model at " + args.model + " (scripts/setup.sh builds the default)");
  }
  const BilinearModel model = BilinearModel::load(args.model);
  const DatabaseHeader header = readDatabaseHeader(args.database);
  const MakehumanData data = MakehumanData::load(makehumanDir());
  TrackingTopology topology;
  topology.triangles = header.triangles;
  topology.full_vertex = header.full_vertex;
  topology.full_vertex_count = data.mesh.body_vertex_count;
  if (topology.vertexCount() != model.vertexCount()) {
    throw Error("eval fit: " + args.database + " is not the database of " + args.model);
  }
  ProgressBar bar(!args.quiet);
  const FitEvaluation e = evaluateFit(data, topology, model, options, [&](int done, int total) {
    bar.update("eval fit", done, total);
  });
  std::printf(
      "%d held-out dressed subjects (population seed %llu), markers: truth + 3 px noise, 15 %% "
      "dropped; intrinsics %s; errors: mean absolute (mean signed, estimate - truth)\n",
      e.subjects, static_cast<unsigned long long>(options.seed),
      options.intrinsics_given ? "given (--intrinsics-given)" : "unknown");
  if (options.naked) std::printf("naked (--naked): no clothes, no hair\n");
  const char* header_row =
      "| case / scale | height cm | weight kg | girths cm | girth/height %% | rest mm | rest mm "
      "(scaled) | posed mm | IoU | focal %% | s / fit | fits |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  std::printf(header_row);
  nlohmann::json j;
  for (const auto& [name, by_scale] : e.cases) {
    for (const auto& [scale, errors] : by_scale) {
      printFitRow(name + " / " + scale, errors);
      j[name][scale] = fitErrorsJson(errors, name);
    }
  }
  if (!e.comparisons.empty()) {
    std::printf("\ncomparisons\n");
    std::printf(header_row);
  }
  for (const auto& [variant, by_case] : e.comparisons) {
    for (const auto& [name, by_scale] : by_case) {
      for (const auto& [scale, errors] : by_scale) {
        printFitRow(name + " / " + scale + ", " + variant, errors);
        j["comparisons"][variant][name][scale] = fitErrorsJson(errors, name);
        if (variant == "independent" && j.contains(name) && j[name].contains(scale)) {
          j[name][scale]["height_cm_spread_independent"] = numberOrNull(errors.height_cm_spread);
          j[name][scale]["height_cm_spread_within_independent"] =
              numberOrNull(errors.height_cm_spread_within);
        }
      }
    }
  }
  if (e.cases.count("unknown_focal")) {
    for (const auto& [scale, errors] : e.cases.at("unknown_focal")) {
      std::printf("unknown_focal / %s: focal error %.1f %% over %d strong-perspective views\n",
                  scale.c_str(), errors.focal_pct_near, errors.near_fits);
    }
  }
  for (const std::string& f : e.failures) std::printf("failed: %s\n", f.c_str());
  if (args.json) std::printf("%s\n", j.dump().c_str());
  return 0;
}

}  // namespace

Command addEvalCommand(CLI::App& app) {
  auto* eval = app.add_subcommand(
      "eval", "Measure embody's parts against the synthetic world's ground truth");
  eval->require_subcommand(1);
  auto* sub = eval->add_subcommand(
      "model", "Reconstruction and pose transfer of a bilinear model on held-out subjects");
  auto args = std::make_shared<EvalArgs>();
  addEvalOptions(sub, *args);
  auto* fit = eval->add_subcommand(
      "fit", "The image fit on rendered, dressed subjects never trained on, against the truth");
  auto fit_args = std::make_shared<FitEvalArgs>();
  fit->add_option("--model", fit_args->model, "Model file (.embodymd)")->capture_default_str();
  fit->add_option("--database", fit_args->database, "The database the model was trained from")
      ->capture_default_str();
  fit->add_option("--shared-data", fit_args->shared, "Shared data (ANSUR, the real hall backdrop)")
      ->capture_default_str();
  fit->add_option("--subjects", fit_args->options.subjects)->capture_default_str();
  fit->add_option("--seed", fit_args->options.seed, "The population's seed")->capture_default_str();
  fit->add_option("--threads", fit_args->options.threads, "Subjects fitted in parallel")
      ->capture_default_str();
  fit->add_option("--cases", fit_args->cases,
                  "frontal, unknown_focal, multi4, occluded, loose_clothes, auto_segmentation "
                  "(default: all)")
      ->delimiter(',');
  fit->add_option("--scales", fit_args->scales,
                  "floor, camera_height, person_height, none (default: all)")
      ->delimiter(',');
  fit->add_option("--dump", fit_args->options.dump_dir,
                  "Write each case as a fit file (and its truth) into this folder");
  fit->add_option("--records", fit_args->options.records_path,
                  "Write one JSON line per fit there (subject, case, scale, truth, signed errors)");
  addImageFitOptions(fit, fit_args->options.fit);
  fit->add_flag("--intrinsics-given", fit_args->options.intrinsics_given,
                "Give the fitter each camera's true intrinsics (what the focal length costs)");
  fit->add_flag(
      "--naked", fit_args->options.naked,
      "Subjects without clothes and hair, the scenes otherwise the same (what clothes cost)");
  fit->add_flag(
      "--no-comparisons", fit_args->no_comparisons,
      "Leave out the orthographic-only, markers-only, symmetric, independent and paper-loop fits");
  fit->add_flag("--json", fit_args->json, "Print the figures as one JSON object on the last line");
  fit->add_flag("--quiet", fit_args->quiet, "No progress bar");
  // `eval` requires one of its two subcommands; the one given runs.
  Command command;
  command.app = eval;
  command.run = [args, fit_args, fit] {
    return fit->parsed() ? runEvalFit(*fit_args) : runEvalModel(*args);
  };
  return command;
}

}  // namespace embody::apps
