// `embody eval fit` (synth/fit_evaluation.h) on one subject: the figures it reports are
// consistent with each other, the projected truth is the model's floor, and --naked
// renders the same scenes without clothes. The single-view metrology of its
// "metrology_prior_lens" reference, and the image fit's start on the evaluation's standing
// people. Needs MakeHuman and the default model.
#include "synth/fit_evaluation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "model/database.h"
#include "synth/default_models.h"
#include "synth/fit_eval_scene.h"
#include "synth/population.h"
#include "tests/support/default_model.h"
#include "tests/support/test_data.h"
#include "tracker/body_point.h"
#include "tracker/image_fit.h"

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
  options.records_path = std::filesystem::path(::testing::TempDir()) / "eval_records.jsonl";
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

  // The records: the fit and the projected truth, one line each, agreeing with the means.
  std::ifstream records(options.records_path);
  std::string line;
  int lines = 0;
  while (std::getline(records, line)) {
    const nlohmann::json r = nlohmann::json::parse(line);
    ++lines;
    EXPECT_EQ(r.at("subject"), 0);
    EXPECT_EQ(r.at("case"), "frontal");
    EXPECT_GT(r.at("true_height_m").get<double>(), 1.3);
    if (r.at("variant") == "") {
      EXPECT_EQ(r.at("scale"), "person_height");
      EXPECT_NEAR(r.at("weight_kg_error").get<double>(), fit.weight_kg_bias, 1e-9);
      EXPECT_NEAR(r.at("iou").get<double>(), fit.iou, 1e-9);
    } else {
      EXPECT_EQ(r.at("variant"), "projected_truth");
    }
  }
  EXPECT_EQ(lines, 2);

  options.naked = true;
  options.dump_dir.clear();
  options.records_path.clear();
  const FitEvaluation naked = evaluateFit(testing::makehuman(), topology, model, options);
  const FitErrors& bare = naked.comparisons.at("projected_truth").at("frontal").at("none");
  // The same subject: the same floor; the mask is the body now.
  EXPECT_DOUBLE_EQ(bare.weight_kg, floor.weight_kg);
  EXPECT_GT(bare.iou, floor.iou);
  EXPECT_GT(bare.iou, 0.95);
}

// The direction a body faces, about the camera's vertical: the angle of its
// right-to-left shoulder line in the camera's x-z plane (degrees).
double facingDeg(const BilinearModel& model, const Vertices& in_camera) {
  const Eigen::Vector3d across = bodyPoint(model, Marker::kLeftShoulder).evaluate(in_camera) -
                                 bodyPoint(model, Marker::kRightShoulder).evaluate(in_camera);
  return std::atan2(across.z(), across.x()) * 180.0 / M_PI;
}

PopulationOptions heldOut(int count) {
  PopulationOptions population;
  population.subjects = count;
  population.seed = 2026;  // the evaluation's
  return population;
}

// The first `count` subjects of the evaluation's held-out population and its renderer
// (which keeps the topology, so it lives here too).
struct EvalWorld {
  EvalWorld(const BilinearModel& model, int count)
      : topology(defaultTopology()),
        subjects(samplePopulation(testing::makehuman(), heldOut(count))),
        renderer(testing::makehuman(), topology, model.markers()) {}
  TrackingTopology topology;
  std::vector<Subject> subjects;
  EvalSceneRenderer renderer;
};

// The "metrology_prior_lens" reference: at the true focal length the image and the floor
// give the body's height; a camera tilted down reads a shorter focal length as a taller
// person (the horizon's image, f tan(tilt) above the centre, comes nearer the feet).
TEST(FitEvaluationTest, FloorMetrologyReadsTheHeightAtTheTrueFocalLength) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_DEFAULT_MODEL();
  if (!std::filesystem::exists(defaultDatabasePath())) GTEST_SKIP() << "no default database";
  const BilinearModel& model = *loadedDefaultModel();
  EvalWorld world(model, 1);
  EvalSceneOptions o;
  o.pose = "standing02";
  o.camera_height_m = 1.5;  // looking down at 0.9 m: about 8 degrees
  const EvalScene scene = world.renderer.render(world.subjects[0], o);
  const Eigen::VectorXd below = scene.posed_tracking * scene.floor.downInCamera();
  const double height = scene.floor.camera_height_m - below.minCoeff();
  const double f = scene.camera.K(0, 0);
  const double at_truth = floorMetrologyHeight(scene, f);
  const double short_lens = floorMetrologyHeight(scene, 0.9 * f);
  const double long_lens = floorMetrologyHeight(scene, 1.1 * f);
  std::cout << "highest point " << height << " m above the floor; metrology " << at_truth
            << " m at the true focal length, " << short_lens << " at 0.9 of it, " << long_lens
            << " at 1.1\n";
  EXPECT_NEAR(at_truth, height, 0.015);
  EXPECT_GT(short_lens, at_truth + 0.01);
  EXPECT_LT(long_lens, at_truth - 0.01);
}

// The start faces a standing person the way they face. The mean body stands in the rest
// pose, arms and legs apart; a person's hang closer, and a body turned 40 degrees brings
// them in, in the markers and the footprint both: before the start left the limbs out,
// the eval's naked frontal views started 31 degrees off on average (13 now).
TEST(FitEvaluationTest, TheStartFacesAStandingPersonTheWayTheyFace) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_DEFAULT_MODEL();
  if (!std::filesystem::exists(defaultDatabasePath())) GTEST_SKIP() << "no default database";
  const BilinearModel& model = *loadedDefaultModel();
  EvalWorld world(model, 4);
  const std::vector<Subject>& subjects = world.subjects;
  ImageFitter fitter(model);
  ImageFitOptions start;  // the orthographic start and one iteration
  start.max_iterations = start.orthographic_iterations = 1;
  start.refinement_steps = 0;
  start.silhouette_inside_weight = 1;
  double worst = 0, sum = 0;
  const std::vector<std::string> poses{"standing02", "standing04", "standing05", "standing06"};
  for (size_t i = 0; i < subjects.size(); ++i) {
    EvalSceneOptions o;
    o.pose = poses[i];
    o.azimuth_deg = -15.0 + 10.0 * i;
    o.seed = 7 + i;
    const EvalScene scene = world.renderer.render(subjects[i], o);
    const ImageFitResult fit = fitter.fit({scene.image}, start);
    const Eigen::Isometry3d& T = fit.images[0].camera.cam_from_world;
    const Vertices in_camera =
        (fit.images[0].mesh * T.linear().transpose()).rowwise() + T.translation().transpose();
    const double turn = facingDeg(model, in_camera) - facingDeg(model, scene.posed_tracking);
    const double error = std::abs(std::remainder(turn, 360.0));
    std::cout << o.pose << ", camera at " << o.azimuth_deg << " degrees: facing " << error
              << " degrees off\n";
    worst = std::max(worst, error);
    sum += error;
  }
  // Measured: 13 degrees on average, 19 at worst (the rest pose's limbs in: 33 and 70).
  EXPECT_LT(sum / subjects.size(), 15.0);
  EXPECT_LT(worst, 25.0);
}

}  // namespace
}  // namespace embody
