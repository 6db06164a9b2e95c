// `embody eval model`: reconstruction, pose transfer and synthesis time of a bilinear
// model on subjects held out of its training (synth/model_evaluation.h), next to the
// seed's formulation; `--variants` trains every variant on the same subjects and prints
// the table of README.md.
#include <algorithm>
#include <chrono>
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
#include "synth/default_models.h"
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

}  // namespace

Command addEvalCommand(CLI::App& app) {
  auto* eval = app.add_subcommand(
      "eval", "Measure embody's parts against the synthetic world's ground truth");
  eval->require_subcommand(1);
  auto* sub = eval->add_subcommand(
      "model", "Reconstruction and pose transfer of a bilinear model on held-out subjects");
  auto args = std::make_shared<EvalArgs>();
  addEvalOptions(sub, *args);
  Command command;
  command.app = sub;
  command.run = [args] { return runEvalModel(*args); };
  return command;
}

}  // namespace embody::apps
