// `embody eval fit` (synth/fit_evaluation.h) on one subject: the figures it reports are
// consistent with each other, the projected truth is the model's floor, and --naked
// renders the same scenes without clothes. Needs MakeHuman and the default model.
#include "synth/fit_evaluation.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "model/database.h"
#include "synth/default_models.h"
#include "tests/support/default_model.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

TrackingTopology defaultTopology() {
  const DatabaseHeader header = readDatabaseHeader(defaultDatabasePath());
  TrackingTopology topology;
  topology.triangles = header.triangles;
  topology.full_vertex = header.full_vertex;
  topology.full_vertex_count = testing::makehuman().mesh.body_vertex_count;
  return topology;
}

TEST(FitEvaluationTest, ReportsTheFitBesideTheModelsFloor) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_DEFAULT_MODEL();
  if (!std::filesystem::exists(defaultDatabasePath())) GTEST_SKIP() << "no default database";
  const BilinearModel& model = *loadedDefaultModel();
  FitEvaluationOptions options;
  options.subjects = 1;
  options.cases = {"frontal"};
  options.scales = {ScaleReference::kPersonHeight};
  options.comparisons = false;
  const std::filesystem::path dump = std::filesystem::path(::testing::TempDir()) / "eval_dump";
  std::filesystem::remove_all(dump);
  options.dump_dir = dump;
  const TrackingTopology topology = defaultTopology();
  const FitEvaluation dressed = evaluateFit(testing::makehuman(), topology, model, options);
  ASSERT_EQ(dressed.failures.size(), 0u);
  const FitErrors& fit = dressed.cases.at("frontal").at("person_height");
  EXPECT_EQ(fit.fits, 1);
  EXPECT_NEAR(fit.height_cm, 0.0, 1.0);  // the stature given
  // One subject: the weight's mean absolute error is its signed mean's absolute value;
  // the girths' pools three girths, so it bounds the signed mean.
  EXPECT_NEAR(fit.weight_kg, std::abs(fit.weight_kg_bias), 1e-9);
  EXPECT_LE(std::abs(fit.girth_cm_bias), fit.girth_cm + 1e-9);
  EXPECT_GT(fit.iou, 0.6);
  // The true rest body projected onto the shape space: within the model's own figures
  // (README: 1.4 kg, 0.4 cm on held-out subjects), its posed bodies within a few mm.
  const FitErrors& floor = dressed.comparisons.at("projected_truth").at("frontal").at("none");
  EXPECT_LT(floor.weight_kg, 4.0);
  EXPECT_LT(floor.girth_cm, 1.5);
  EXPECT_LT(floor.vertex_mm, 3.0);
  EXPECT_LT(floor.posed_mm, 6.0);
  EXPECT_GT(floor.iou, 0.8);  // against the dressed mask: clothes and hair lower it
  // The dump holds what `embody fit` reads and the truth's meshes.
  const std::filesystem::path dir = dump / "subject0_frontal";
  for (const char* file : {"fit.json", "truth.json", "truth0.ply", "truth_rest.ply"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / file)) << file;
  }

  options.naked = true;
  options.dump_dir.clear();
  const FitEvaluation naked = evaluateFit(testing::makehuman(), topology, model, options);
  const FitErrors& bare = naked.comparisons.at("projected_truth").at("frontal").at("none");
  // The same subject: the same floor; the mask is the body now.
  EXPECT_DOUBLE_EQ(bare.weight_kg, floor.weight_kg);
  EXPECT_GT(bare.iou, floor.iou);
  EXPECT_GT(bare.iou, 0.95);
}

}  // namespace
}  // namespace embody
