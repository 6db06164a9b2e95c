// The evaluation of bilinear models (synth/model_evaluation.h): on a small database its
// figures are consistent (the model beats the vertex-offset baseline, reconstruction is
// better than transfer, counts match what was asked), bad inputs give clear errors, the
// rigid rebuild lowers the error of exact deformation transfer, and the set-up's default
// model meets the accuracy targets on its held-out subjects, evaluated as
// `embody eval model` does, and is no worse than the baseline in tests/baselines/.
#include "synth/model_evaluation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>
#include <tuple>
#include <vector>

#include "body/body.h"
#include "core/error.h"
#include "model/poisson.h"
#include "model/triangle_frames.h"
#include "synth/database_builder.h"
#include "synth/default_models.h"
#include "synth/shape_json.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

namespace fs = std::filesystem;

struct Small {
  Database db;
  BilinearModel model;  // trained on subjects 0..3; 4 and 5 held out
};

const Small& small() {
  static const Small* s = [] {
    auto* out = new Small;
    DatabaseOptions o;
    o.subjects = 6;
    o.poses = 10;
    o.seed = 3;
    const fs::path file = testing::scratchDir() / "db.embodydb";
    buildDatabase(testing::makehuman(), o, file);
    out->db = readDatabase(file);
    BilinearOptions options;
    options.parts = 12;
    options.components_per_part = 6;
    out->model = BilinearModel::learn(out->db, options, {0, 1, 2, 3});
    return out;
  }();
  return *s;
}

EvaluationOptions quick() {
  EvaluationOptions o;
  o.seen_poses_per_subject = 4;
  o.novel_clip_frames = 0;
  o.novel_jitter_poses = 3;
  o.synthesis_repeats = 5;
  return o;
}

TEST(ModelEvaluation, FiguresAreConsistent) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Small& s = small();
  const ModelEvaluation e = evaluateModel(testing::makehuman(), s.db, s.model, quick());
  EXPECT_EQ(e.held_out, (std::vector<int>{4, 5}));
  EXPECT_EQ(e.reconstruction_seen.meshes, 2 * 4);
  EXPECT_EQ(e.transfer_seen.meshes, 2 * 4);
  EXPECT_EQ(e.novel_poses.size(), 3u);
  EXPECT_EQ(e.reconstruction_novel.meshes, 2 * 3);
  for (const ErrorStats* st :
       {&e.reconstruction_seen, &e.transfer_seen, &e.reconstruction_novel, &e.transfer_novel,
        &e.offset_transfer_seen, &e.offset_transfer_novel}) {
    EXPECT_TRUE(std::isfinite(st->mean_mm));
    EXPECT_GT(st->mean_mm, 0);
    EXPECT_GT(st->p95_mm, st->mean_mm);  // a tail, not a typo of the mean
  }
  // Four training subjects are few, but the model must still separate pose from shape.
  EXPECT_LT(e.transfer_seen.mean_mm, e.offset_transfer_seen.mean_mm);
  EXPECT_LT(e.transfer_novel.mean_mm, e.offset_transfer_novel.mean_mm);
  EXPECT_LT(e.reconstruction_seen.mean_mm, e.transfer_seen.mean_mm);
  EXPECT_GT(e.synthesis_ms, 0);
  EXPECT_GT(e.projection_ms, 0);
  std::printf(
      "small model: recon seen %.1f mm, transfer seen %.1f mm (offset %.1f), novel %.1f / %.1f "
      "mm\n",
      e.reconstruction_seen.mean_mm, e.transfer_seen.mean_mm, e.offset_transfer_seen.mean_mm,
      e.reconstruction_novel.mean_mm, e.transfer_novel.mean_mm);
}

// The rigid rebuild (BilinearOptions::rebuild_rigidity) where it acts, free of the pose
// PCA: subject A's exact per-triangle deformation (deformation transfer's, the normal
// as fourth vertex) applied to subject B's rest triangles and rebuilt, against B's mesh
// in exactly A's bone rotations. A model learned on 10 subjects gives the weights: they
// must lie in (0, 1] and bring the rebuild closer than area weights alone.
TEST(ModelEvaluation, RigidRebuildLowersTheTransferFloor) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_SKIP_UNDER_SANITIZER();
  const MakehumanData& data = testing::makehuman();
  DatabaseOptions o;
  o.subjects = 12;
  o.poses = 38;
  o.seed = 5;
  const fs::path file = testing::scratchDir() / "db12.embodydb";
  buildDatabase(data, o, file);
  const Database db = readDatabase(file);
  const DatabaseHeader& h = db.header;
  const BilinearModel model =
      BilinearModel::learn(db, BilinearOptions{}, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9});
  const std::vector<double>& weights = model.rebuildWeights();
  ASSERT_EQ(static_cast<int>(weights.size()), model.triangleCount());
  EXPECT_GT(*std::min_element(weights.begin(), weights.end()), 0.0);
  EXPECT_LE(*std::max_element(weights.begin(), weights.end()), 1.0);

  const TriangleTemplate tmpl(model.templateVertices(), model.triangles());
  PoissonOptions weighted;
  weighted.triangle_weights = weights;
  const PoissonRebuild area_rebuild(tmpl), rigid_rebuild(tmpl, weighted);
  const Triangles& T = h.triangles;
  const auto edges = [&](const Vertices& X, int k) {  // [e1, e2, n / sqrt|n|]
    const Eigen::Vector3d e1 = (X.row(T(k, 1)) - X.row(T(k, 0))).transpose(),
                          e2 = (X.row(T(k, 2)) - X.row(T(k, 0))).transpose(), n = e1.cross(e2);
    Eigen::Matrix3d E;
    E << e1, e2, n / std::sqrt(n.norm());
    return E;
  };
  const auto error_mm = [](const Vertices& a, const Vertices& b) {
    const Vertices d = (a.rowwise() - a.colwise().mean()) - (b.rowwise() - b.colwise().mean());
    return 1000 * d.rowwise().norm().mean();
  };
  const SkinWeights skin = selectSkin(data.mesh.skin, h.full_vertex);
  double area_sum = 0, rigid_sum = 0;
  int count = 0;
  std::vector<Eigen::Matrix3d> maps_b, maps(model.triangleCount());
  for (const auto& [a, b] : {std::pair{10, 11}, std::pair{11, 10}}) {
    const ShapedBody body = shapeBody(
        data, shapeFromJson(nlohmann::json::parse(h.subjects[b].parameters_json), "subject"));
    Vertices rest_b(h.vertex_count, 3);
    for (int v = 0; v < h.vertex_count; ++v)
      rest_b.row(v) = body.rest_vertices.row(h.full_vertex[v]);
    triangleMaps(tmpl, rest_b, maps_b);
    const Vertices& rest_a = db.meshes[a][0];  // the rest pose comes first
    for (int p = 1; p < static_cast<int>(h.pose_names.size()); p += 3) {
      const Vertices& posed_a = db.meshes[a][p];
      BodyPose pose = BodyPose::rest(data.skeleton);
      pose.bone_rotations = db.poses[a][p];
      Vertices truth, rebuilt;
      skinPoints(rest_b, skin, skinningTransforms(data.skeleton, body.joint_rest, pose), truth);
      for (int k = 0; k < model.triangleCount(); ++k) {
        maps[k] = edges(posed_a, k) * edges(rest_a, k).inverse() * maps_b[k];
      }
      area_rebuild.solve(maps, rebuilt);
      area_sum += error_mm(rebuilt, truth);
      rigid_rebuild.solve(maps, rebuilt);
      rigid_sum += error_mm(rebuilt, truth);
      ++count;
    }
  }
  std::printf(
      "exact deformation transfer, %d meshes: area weights %.2f mm, rigid rebuild %.2f mm\n", count,
      area_sum / count, rigid_sum / count);
  EXPECT_LT(rigid_sum, 0.97 * area_sum);
}

TEST(ModelEvaluation, BadInputsAreRejected) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Small& s = small();
  EvaluationOptions o = quick();
  o.held_out = {4};
  try {
    evaluateModel(testing::makehuman(), s.db, s.model, o);
    FAIL() << "one held-out subject accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("at least two held-out subjects"), std::string::npos)
        << e.what();
  }
  o.held_out = {4, 17};
  EXPECT_THROW(evaluateModel(testing::makehuman(), s.db, s.model, o), Error);
  o = quick();
  o.seen_poses_per_subject = -1;
  EXPECT_THROW(evaluateModel(testing::makehuman(), s.db, s.model, o), Error);

  Database other = s.db;  // another topology: one triangle flipped
  std::swap(other.header.triangles(0, 1), other.header.triangles(0, 2));
  try {
    evaluateModel(testing::makehuman(), other, s.model, quick());
    FAIL() << "a database of another topology accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not the model's topology"), std::string::npos)
        << e.what();
  }
}

// The set-up's default model (60 subjects, the last 10 held out) evaluated as
// `embody eval model` evaluates it (EvaluationOptions' defaults, the held-out CMU clip
// when ../shared/data has it), once for the tests below; nullptr when there is none.
const ModelEvaluation* defaultEvaluation() {
  static const ModelEvaluation* evaluation = []() -> const ModelEvaluation* {
    if (!testing::haveMakehuman() || !fs::exists(defaultModelPath()) ||
        !fs::exists(defaultDatabasePath())) {
      return nullptr;
    }
    const Database db = readDatabase(defaultDatabasePath());
    const BilinearModel model = BilinearModel::load(defaultModelPath());
    EvaluationOptions o;
    o.synthesis_repeats = 20;  // timing only: the figures do not depend on it
    if (!testing::sharedDataDir().empty()) o.mocap_dir = testing::sharedDataDir() / "mocap";
    auto* e = new ModelEvaluation(evaluateModel(testing::makehuman(), db, model, o));
    std::printf(
        "default model: recon seen %.4f mm, transfer seen %.4f mm, recon novel %.4f mm, "
        "transfer novel %.4f mm (offset %.4f); height %.4f / %.4f cm, weight %.4f / %.4f "
        "kg (measured / regressed)\n",
        e->reconstruction_seen.mean_mm, e->transfer_seen.mean_mm, e->reconstruction_novel.mean_mm,
        e->transfer_novel.mean_mm, e->offset_transfer_novel.mean_mm,
        e->measured_biometrics.height_cm, e->regressed_biometrics.height_cm,
        e->measured_biometrics.weight_kg, e->regressed_biometrics.weight_kg);
    return e;
  }();
  return evaluation;
}

#define EMBODY_REQUIRE_DEFAULT_MODEL()                                           \
  do {                                                                           \
    EMBODY_REQUIRE_MAKEHUMAN();                                                  \
    EMBODY_SKIP_UNDER_SANITIZER();                                               \
    if (!defaultEvaluation())                                                    \
      GTEST_SKIP() << "no default model in " << defaultModelPath().parent_path() \
                   << ": run scripts/setup.sh";                                  \
  } while (0)

// Whether the default database has CMU motion poses (named "<clip>@<frame>"): only a
// set-up that found ../shared/data makes them.
bool databaseHasMotion(const Database& db) {
  return std::any_of(db.header.pose_names.begin(), db.header.pose_names.end(),
                     [](const std::string& name) { return name.find('@') != std::string::npos; });
}

// The acceptance targets of the bilinear model (issue 3) on the default model's held-out
// subjects: seen poses reconstruct below 5 mm and transfer below 8 mm, novel poses below
// 15 mm both; height within 1 cm, weight within 1.5 kg, the better of the two ways. The
// novel-pose targets are far above what the model reaches (4.0 and 8.5 mm): the baseline
// test below guards those figures.
TEST(ModelEvaluation, DefaultModelMeetsTheTargets) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const ModelEvaluation& e = *defaultEvaluation();
  EXPECT_EQ(e.held_out.size(), 10u);
  EXPECT_LT(e.reconstruction_seen.mean_mm, 5.0);
  // The target holds for the set-up's database with CMU motion. Without ../shared/data
  // (a user's clone) the database has MakeHuman's 37 poses only, whose extreme poses
  // dominate the seen set; that database is not the target's, and its bound only guards
  // against gross errors.
  const bool with_motion = databaseHasMotion(readDatabase(defaultDatabasePath()));
  EXPECT_LT(e.transfer_seen.mean_mm, with_motion ? 8.0 : 10.5);
  EXPECT_LT(e.transfer_seen.mean_mm, 0.5 * e.offset_transfer_seen.mean_mm);
  EXPECT_LT(e.reconstruction_novel.mean_mm, 15.0);
  EXPECT_LT(e.transfer_novel.mean_mm, 15.0);
  EXPECT_LT(e.transfer_novel.mean_mm, 0.5 * e.offset_transfer_novel.mean_mm);
  const BiometricErrors& m = e.measured_biometrics;
  const BiometricErrors& r = e.regressed_biometrics;
  ASSERT_EQ(m.subjects, 10);
  ASSERT_EQ(r.subjects, 10) << "the default model has no measurement regressor";
  EXPECT_LT(std::min(m.height_cm, r.height_cm), 1.0);
  EXPECT_LT(std::min(m.weight_kg, r.weight_kg), 1.5);
}

// The baseline: the last line of `embody eval model --json` on the set-up's default model
// (tests/baselines/default_model_eval.json), and the configuration it was made in
// (default_model_eval.config.json: the database's poses and subjects, whether the CMU
// clip was there). Empty when the configuration here differs, with the difference.
std::string readText(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw Error("cannot read " + file.string());
  return std::string(std::istreambuf_iterator<char>(in), {});
}

struct Baseline {
  nlohmann::json eval;
  std::string mismatch;
};

Baseline readBaseline(const ModelEvaluation& e) {
  const fs::path dir = EMBODY_BASELINE_DIR;
  Baseline b;
  if (!fs::exists(dir / "default_model_eval.json")) {
    b.mismatch = "there is no tests/baselines/default_model_eval.json (tests/baselines/README.md)";
    return b;
  }
  b.eval = nlohmann::json::parse(readText(dir / "default_model_eval.json"));
  const nlohmann::json config =
      nlohmann::json::parse(readText(dir / "default_model_eval.config.json"));
  const Database db = readDatabase(defaultDatabasePath());
  const nlohmann::json& held_out = b.eval.at("held_out");
  std::vector<int> ids;
  for (int i : e.held_out) ids.push_back(db.header.subjects[i].id);
  const auto differs = [&](const std::string& what, const auto& here, const auto& there) {
    if (b.mismatch.empty() && !(here == there)) {
      b.mismatch = what + " differs (here " + nlohmann::json(here).dump() + ", baseline " +
                   nlohmann::json(there).dump() + ")";
    }
  };
  differs("the database's pose count", static_cast<int>(db.header.pose_names.size()),
          config.at("database_poses").get<int>());
  differs("the database's subject count", static_cast<int>(db.header.subjects.size()),
          config.at("database_subjects").get<int>());
  differs("motion capture in the database", databaseHasMotion(db),
          config.at("database_has_motion").get<bool>());
  differs("the held-out subjects", ids, held_out.at("subjects").get<std::vector<int>>());
  differs("the novel poses", e.novel_poses,
          held_out.at("novel_poses").get<std::vector<std::string>>());
  return b;
}

// No figure of the default model worse than the baseline's by more than a small margin
// (0.3 mm, 0.1 cm, 0.1 kg): the targets above leave room the model does not use.
TEST(ModelEvaluation, DefaultModelHoldsItsBaseline) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const ModelEvaluation& e = *defaultEvaluation();
  const Baseline b = readBaseline(e);
  if (!b.mismatch.empty()) {
    GTEST_SKIP() << "no baseline for this configuration: " << b.mismatch;
  }
  const auto better = [](const BiometricErrors& m, const BiometricErrors& r,
                         double BiometricErrors::*f) { return std::min(m.*f, r.*f); };
  const std::vector<std::tuple<std::string, double, double>> figures = {
      {"reconstruction_mm_seen", e.reconstruction_seen.mean_mm, 0.3},
      {"transfer_mm_seen", e.transfer_seen.mean_mm, 0.3},
      {"reconstruction_mm_novel", e.reconstruction_novel.mean_mm, 0.3},
      {"transfer_mm_novel", e.transfer_novel.mean_mm, 0.3},
      {"height_cm_mae",
       better(e.measured_biometrics, e.regressed_biometrics, &BiometricErrors::height_cm), 0.1},
      {"weight_kg_mae",
       better(e.measured_biometrics, e.regressed_biometrics, &BiometricErrors::weight_kg), 0.1}};
  for (const auto& [key, value, margin] : figures) {
    const double baseline = b.eval.at(key).get<double>();
    EXPECT_LE(value, baseline + margin) << key << ": baseline " << baseline;
    std::printf("%s: %.4f (baseline %.4f)\n", key.c_str(), value, baseline);
  }
}

}  // namespace
}  // namespace embody
