#include "model/biometrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "body/body.h"
#include "core/error.h"
#include "body/measure.h"
#include "model/pca.h"
#include "model/topology.h"
#include "tests/support/test_data.h"
#include "synth/makehuman_tracking.h"

namespace embody {
namespace {

std::string errorOf(const std::function<void()>& call) {
  try {
    call();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no exception)";
}

#define EXPECT_ERROR_HAS(call, text)                               \
  do {                                                             \
    const std::string message_ = errorOf([&] { call; });           \
    EXPECT_NE(message_.find(text), std::string::npos) << message_; \
  } while (0)

// ---- The regressor on synthetic data ----------------------------------------------------

std::vector<double> fieldsOf(const BodyMeasurements& m) {
  return {m.height_m, m.weight_kg, m.volume_m3, m.chest_girth_m, m.waist_girth_m, m.hip_girth_m};
}
BodyMeasurements fromFields(const Eigen::VectorXd& y) {
  BodyMeasurements m;
  m.height_m = y(0);
  m.weight_kg = y(1);
  m.volume_m3 = y(2);
  m.chest_girth_m = y(3);
  m.waist_girth_m = y(4);
  m.hip_girth_m = y(5);
  return m;
}

// y = b + W x, for random x of very different scales per coordinate (as PCA coefficients).
struct AffineData {
  Eigen::MatrixXd W;  // 6 x k
  Eigen::VectorXd b;  // 6
  Eigen::MatrixXd X;  // n x k
  std::vector<BodyMeasurements> truth;
};
AffineData affineData(int n, int k, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  AffineData d;
  d.W = Eigen::MatrixXd::NullaryExpr(6, k, [&] { return g(rng); });
  d.b = Eigen::VectorXd::NullaryExpr(6, [&] { return 10 * g(rng); });
  d.X = Eigen::MatrixXd::NullaryExpr(n, k, [&] { return g(rng); });
  for (int c = 0; c < k; ++c) d.X.col(c) *= std::pow(10.0, 1 - c % 3);  // 10, 1, 0.1
  d.X.rowwise() += Eigen::RowVectorXd::NullaryExpr(k, [&] { return 5 * g(rng); });
  for (int i = 0; i < n; ++i) d.truth.push_back(fromFields(d.b + d.W * d.X.row(i).transpose()));
  return d;
}

TEST(MeasurementRegressorTest, RecoversAnAffineMapExactly) {
  const AffineData d = affineData(30, 8, 1);
  const Eigen::RowVectorXd mean = d.X.colwise().mean();
  const Eigen::RowVectorXd spread =
      ((d.X.rowwise() - mean).colwise().squaredNorm() / d.X.rows()).cwiseSqrt();
  std::mt19937_64 rng(2);
  std::normal_distribution<double> g(0, 1);
  const auto expectExact = [&](const MeasurementRegressor& r, const Eigen::VectorXd& x,
                               double tol) {
    const std::vector<double> got = fieldsOf(r.predict(x));
    const Eigen::VectorXd want = d.b + d.W * x;
    for (int o = 0; o < 6; ++o) EXPECT_NEAR(got[o], want(o), tol * (1 + std::abs(want(o))));
  };
  // Least squares: anywhere, however far from the samples.
  const MeasurementRegressor ols = MeasurementRegressor::fit(d.X, d.truth, 0);
  EXPECT_FALSE(ols.empty());
  EXPECT_EQ(ols.inputSize(), 8);
  for (int trial = 0; trial < 5; ++trial) {
    expectExact(ols, Eigen::VectorXd::NullaryExpr(8, [&] { return 30 * g(rng); }), 1e-10);
  }
  // The default ridge shrinks the slope of the least varying coordinate (variance 0.01,
  // lambda ~3e-8) by ~3e-6: invisible within the samples' range (tens of standard
  // deviations away it shows, as ridge regression must).
  const MeasurementRegressor ridge = MeasurementRegressor::fit(d.X, d.truth);
  for (int trial = 0; trial < 5; ++trial) {
    const Eigen::RowVectorXd x =
        mean + spread.cwiseProduct(Eigen::RowVectorXd::NullaryExpr(8, [&] { return g(rng); }));
    expectExact(ridge, x.transpose(), 1e-6);
  }
  EXPECT_EQ(ols.predict(d.X.row(0).transpose()).chest_level_y_m, 0.0) << "levels are not predicted";
}

TEST(MeasurementRegressorTest, RidgeShrinksTheSlopeButNotTheMean) {
  // One coefficient: the ridge solution is the least-squares slope / (1 + ridge), since
  // lambda = ridge x var(x); the intercept keeps the prediction at mean x equal to mean y.
  const AffineData d = affineData(25, 1, 3);
  const MeasurementRegressor ols = MeasurementRegressor::fit(d.X, d.truth, 0);
  const double mean_x = d.X.col(0).mean();
  Eigen::VectorXd x0(1), x1(1);
  x0 << mean_x;
  x1 << mean_x + 1;
  const std::vector<double> ols0 = fieldsOf(ols.predict(x0)), ols1 = fieldsOf(ols.predict(x1));
  for (const double ridge : {0.1, 1.0, 9.0}) {
    const MeasurementRegressor r = MeasurementRegressor::fit(d.X, d.truth, ridge);
    const std::vector<double> r0 = fieldsOf(r.predict(x0)), r1 = fieldsOf(r.predict(x1));
    for (int o = 0; o < 6; ++o) {
      EXPECT_NEAR(r0[o], ols0[o], 1e-9 * (1 + std::abs(ols0[o]))) << "ridge " << ridge;
      EXPECT_NEAR(r1[o] - r0[o], (ols1[o] - ols0[o]) / (1 + ridge), 1e-9) << "ridge " << ridge;
    }
  }
  // An overwhelming ridge predicts the mean everywhere.
  const AffineData many = affineData(40, 6, 4);
  const MeasurementRegressor flat = MeasurementRegressor::fit(many.X, many.truth, 1e12);
  double mean_height = 0;
  for (const auto& t : many.truth) mean_height += t.height_m / 40;
  EXPECT_NEAR(flat.predict(Eigen::VectorXd::Constant(6, 100)).height_m, mean_height, 1e-6);
}

TEST(MeasurementRegressorTest, FewerSamplesThanCoefficientsStillFitTheSamples) {
  // n <= k: the samples do not determine W; the default ridge (or ridge 0, the
  // minimum-norm solution) still reproduces them, and nothing throws.
  const AffineData d = affineData(4, 10, 5);
  for (const double ridge : {0.0, MeasurementRegressor::kDefaultRidge}) {
    const MeasurementRegressor r = MeasurementRegressor::fit(d.X, d.truth, ridge);
    for (int i = 0; i < 4; ++i) {
      const std::vector<double> got = fieldsOf(r.predict(d.X.row(i).transpose()));
      const std::vector<double> want = fieldsOf(d.truth[i]);
      for (int o = 0; o < 6; ++o) EXPECT_NEAR(got[o], want[o], 1e-6 * (1 + std::abs(want[o])));
    }
  }
  // A coefficient that never varies gets no weight.
  AffineData c = affineData(20, 3, 6);
  c.X.col(1).setConstant(7);
  const MeasurementRegressor r = MeasurementRegressor::fit(c.X, c.truth);
  Eigen::VectorXd x = c.X.row(0).transpose();
  const double before = r.predict(x).weight_kg;
  x(1) = 1e6;
  EXPECT_NEAR(r.predict(x).weight_kg, before, 1e-6);
}

TEST(MeasurementRegressorTest, BadInputThrows) {
  const AffineData d = affineData(10, 3, 7);
  EXPECT_ERROR_HAS(MeasurementRegressor::fit(d.X.topRows(1), {d.truth[0]}), "at least 2");
  EXPECT_ERROR_HAS(MeasurementRegressor::fit(Eigen::MatrixXd(0, 3), {}), "at least 2");
  EXPECT_ERROR_HAS(MeasurementRegressor::fit(Eigen::MatrixXd(10, 0), d.truth), "k = 0");
  EXPECT_ERROR_HAS(MeasurementRegressor::fit(d.X, {d.truth.begin(), d.truth.end() - 1}),
                   "X has 10 rows but there are 9 measurements");
  Eigen::MatrixXd nan_x = d.X;
  nan_x(4, 1) = std::nan("");
  EXPECT_ERROR_HAS(MeasurementRegressor::fit(nan_x, d.truth), "row 4 of X is not finite");
  std::vector<BodyMeasurements> bad = d.truth;
  bad[6].waist_girth_m = INFINITY;
  EXPECT_ERROR_HAS(MeasurementRegressor::fit(d.X, bad), "measurement 6's waist_girth_m");
  EXPECT_ERROR_HAS(MeasurementRegressor::fit(d.X, d.truth, -1), "ridge");
  EXPECT_ERROR_HAS(MeasurementRegressor::fit(d.X, d.truth, NAN), "ridge");

  const MeasurementRegressor r = MeasurementRegressor::fit(d.X, d.truth);
  EXPECT_ERROR_HAS(r.predict(Eigen::VectorXd::Zero(4)),
                   "x has 4 coefficients, the regressor takes 3");
  EXPECT_ERROR_HAS(r.predict(Eigen::VectorXd::Constant(3, NAN)), "not finite");
  const MeasurementRegressor none;
  EXPECT_TRUE(none.empty());
  EXPECT_EQ(none.inputSize(), 0);
  EXPECT_ERROR_HAS(none.predict(Eigen::VectorXd::Zero(3)), "empty");
}

TEST(MeasurementRegressorTest, JsonRoundTripIsExact) {
  const AffineData d = affineData(12, 5, 8);
  const MeasurementRegressor r = MeasurementRegressor::fit(d.X, d.truth, 1e-3);
  const nlohmann::json j = r.toJson();
  EXPECT_EQ(j.at("input_size"), 5);
  EXPECT_EQ(j.at("fields").at("hip_girth_m").at("weights").size(), 5u);
  // Through text, as a file would hold it.
  const MeasurementRegressor back = MeasurementRegressor::fromJson(nlohmann::json::parse(j.dump()));
  EXPECT_EQ(back.inputSize(), 5);
  EXPECT_EQ(back.toJson(), j);
  for (int i = 0; i < 3; ++i) {
    const Eigen::VectorXd x = d.X.row(i).transpose();
    EXPECT_EQ(fieldsOf(back.predict(x)), fieldsOf(r.predict(x)));
  }
  EXPECT_TRUE(MeasurementRegressor::fromJson(MeasurementRegressor().toJson()).empty());

  const auto broken = [&](const std::function<void(nlohmann::json&)>& edit) {
    nlohmann::json b = j;
    edit(b);
    return errorOf([&] { MeasurementRegressor::fromJson(b); });
  };
  const auto has = [](const std::string& message, const std::string& text) {
    return message.find(text) != std::string::npos;
  };
  std::string m = broken([](auto& b) { b.erase("input_size"); });
  EXPECT_TRUE(has(m, "input_size")) << m;
  m = broken([](auto& b) { b["input_size"] = -2; });
  EXPECT_TRUE(has(m, "input_size")) << m;
  m = broken([](auto& b) { b["fields"].erase("waist_girth_m"); });
  EXPECT_TRUE(has(m, "fields.waist_girth_m")) << m;
  m = broken([](auto& b) { b["fields"]["chest_girth_m"]["weights"][3] = "x"; });
  EXPECT_TRUE(has(m, "fields.chest_girth_m.weights[3] is not a number")) << m;
  m = broken([](auto& b) { b["fields"]["height_m"]["weights"].erase(0); });
  EXPECT_TRUE(has(m, "fields.height_m.weights has 4 numbers, input_size is 5")) << m;
  m = broken([](auto& b) { b["fields"]["volume_m3"]["intercept"] = nullptr; });
  EXPECT_TRUE(has(m, "fields.volume_m3.intercept")) << m;
  m = broken([](auto& b) { b = nlohmann::json::array(); });
  EXPECT_TRUE(has(m, "not an object")) << m;
}

TEST(MeasurementsJson, RoundTripsAndNamesTheMissingField) {
  BodyMeasurements m;
  m.height_m = 1.75, m.weight_kg = 72.5, m.volume_m3 = 0.0707;
  m.chest_girth_m = 0.98, m.waist_girth_m = 0.84, m.hip_girth_m = 1.01;
  const nlohmann::json j = measurementsToJson(m);
  const BodyMeasurements back = measurementsFromJson(j, "subject 3");
  EXPECT_EQ(fieldsOf(back), fieldsOf(m));
  nlohmann::json broken = j;
  broken.erase("waist_girth_m");
  EXPECT_ERROR_HAS(measurementsFromJson(broken, "subject 3"),
                   "subject 3: measurements lack a number 'waist_girth_m'");
  broken = j;
  broken["weight_kg"] = "heavy";
  EXPECT_ERROR_HAS(measurementsFromJson(broken, "subject 3"), "'weight_kg'");
  EXPECT_ERROR_HAS(measurementsFromJson(nlohmann::json::array(), "subject 3"), "'height_m'");
}

// ---- MakeHuman bodies -----------------------------------------------------------------

class BiometricsBodyTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (testing::haveMakehuman() && !topology_) {
      topology_ = std::make_unique<TrackingTopology>(buildBodyTrackingTopology(data()));
      landmarks_ = trackingLandmarks(data(), topology_->full_vertex);
    }
  }
  static const MakehumanData& data() { return testing::makehuman(); }
  static const TrackingTopology& topology() { return *topology_; }

  struct Body {
    std::string name;
    ShapedBody shaped;
    Vertices tracking;  // the tracking-resolution rest mesh
  };
  static Body body(const std::string& name, const ShapeParameters& shape) {
    Body b{name, shapeBody(data(), shape), {}};
    b.tracking = topology().select(b.shaped.rest_vertices);
    return b;
  }
  static ShapeParameters macro(double gender, double weight, double height = 0.5,
                               double muscle = 0.5, double breast = 0.5) {
    ShapeParameters s;
    s.macro.gender = gender;
    s.macro.weight = weight;
    s.macro.height = height;
    s.macro.muscle = muscle;
    s.macro.breast_size = breast;
    return s;
  }
  static BodyMeasurements full(const Body& b) {
    return measureBody(b.shaped.rest_vertices.topRows(data().mesh.body_vertex_count),
                       data().mesh.body_triangles, data().skeleton, b.shaped.joint_rest);
  }
  static BodyMeasurements tracking(const Body& b) {
    return measureTrackingBody(b.tracking, topology().triangles, landmarks_);
  }

  static std::unique_ptr<TrackingTopology> topology_;
  static TrackingLandmarks landmarks_;
};
std::unique_ptr<TrackingTopology> BiometricsBodyTest::topology_;
TrackingLandmarks BiometricsBodyTest::landmarks_;

TEST_F(BiometricsBodyTest, LandmarksAreNearTheFullBodyOnes) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Vertices& base = data().mesh.vertices;
  const auto at = [&](int tracking_vertex) -> Eigen::RowVector3d {
    return base.row(topology().full_vertex[tracking_vertex]);
  };
  EXPECT_LT((at(landmarks_.nipple_left) - base.row(kNippleVertexLeft)).norm(), 0.015);
  EXPECT_LT((at(landmarks_.nipple_right) - base.row(kNippleVertexRight)).norm(), 0.015);
  EXPECT_LT((at(landmarks_.navel) - base.row(kNavelVertex)).norm(), 0.015);
  EXPECT_LT(std::abs(at(landmarks_.crotch).x()), 0.01) << "on the midline";
  EXPECT_LT(at(landmarks_.crotch).y(), at(landmarks_.navel).y() - 0.15);
  EXPECT_GT(at(landmarks_.hand_left).x(), 0.4);
  EXPECT_LT(at(landmarks_.hand_right).x(), -0.4);
  EXPECT_GT(at(landmarks_.foot_left).x(), 0.05);
  EXPECT_LT(at(landmarks_.foot_right).x(), -0.05);
  for (const int foot : {landmarks_.foot_left, landmarks_.foot_right}) {
    EXPECT_LT(at(foot).y(), base.topRows(data().mesh.body_vertex_count).col(1).minCoeff() + 0.01);
  }

  // JSON round trip and its errors.
  const nlohmann::json j = landmarks_.toJson();
  EXPECT_EQ(j.at("navel"), landmarks_.navel);
  EXPECT_EQ(TrackingLandmarks::fromJson(nlohmann::json::parse(j.dump())), landmarks_);
  nlohmann::json missing = j;
  missing.erase("foot_right");
  EXPECT_ERROR_HAS(TrackingLandmarks::fromJson(missing), "foot_right");
  nlohmann::json negative = j;
  negative["crotch"] = -3;
  EXPECT_ERROR_HAS(TrackingLandmarks::fromJson(negative), "'crotch' is -3");
  nlohmann::json text = j;
  text["hand_left"] = "12";
  EXPECT_ERROR_HAS(TrackingLandmarks::fromJson(text), "'hand_left'");
  nlohmann::json fraction = j;
  fraction["navel"] = 2.5;
  EXPECT_ERROR_HAS(TrackingLandmarks::fromJson(fraction), "'navel' is 2.5");

  EXPECT_ERROR_HAS(trackingLandmarks(data(), {}), "no tracking vertices");
  EXPECT_ERROR_HAS(trackingLandmarks(data(), {0, 13380}), "outside the body's 13380");
}

// The tracking mesh against the full body: decimation is the only difference.
TEST_F(BiometricsBodyTest, TrackingMeasurementsMatchTheFullBody) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const std::vector<Body> bodies = {
      body("default", ShapeParameters()),           body("heavy", macro(0.5, 1)),
      body("tall female", macro(0, 0.5, 1)),        body("small", macro(0.3, 0.2, 0)),
      body("heavy female", macro(0, 1, 0.5, 0, 1)),  // hands beside the buttocks
  };
  std::printf("%-13s %8s %8s %9s %9s %9s %9s\n", "body", "height", "weight", "weight", "chest",
              "waist", "hip");
  std::printf("%-13s %8s %8s %9s %9s %9s %9s\n", "", "mm", "kg", "%", "mm", "mm", "mm");
  for (const Body& b : bodies) {
    SCOPED_TRACE(b.name);
    const BodyMeasurements f = full(b), t = tracking(b);
    std::printf("%-13s %+8.2f %+8.3f %+9.2f %+9.2f %+9.2f %+9.2f\n", b.name.c_str(),
                1000 * (t.height_m - f.height_m), t.weight_kg - f.weight_kg,
                100 * (t.weight_kg - f.weight_kg) / f.weight_kg,
                1000 * (t.chest_girth_m - f.chest_girth_m),
                1000 * (t.waist_girth_m - f.waist_girth_m), 1000 * (t.hip_girth_m - f.hip_girth_m));
    EXPECT_NEAR(t.height_m, f.height_m, 0.005);
    // The tracking surface's vertices lie on the full one, and between them its flat
    // triangles cut chords across a body that is mostly convex: its volume is smaller,
    // by 1.2-2.0 % over 60 random adult shapes (0.3-2.6 kg), 2.14 % at most over the 64
    // corners of the gender/weight/height/muscle/breast/age box. A systematic bias of
    // the decimation; the bound leaves a margin on both sides.
    EXPECT_LT(t.weight_kg, f.weight_kg);
    EXPECT_GT(t.weight_kg, 0.975 * f.weight_kg);
    EXPECT_NEAR(t.weight_kg, kBodyDensityKgPerM3 * t.volume_m3, 1e-9);
    EXPECT_NEAR(t.chest_girth_m, f.chest_girth_m, 0.015);
    EXPECT_NEAR(t.waist_girth_m, f.waist_girth_m, 0.015);
    EXPECT_NEAR(t.hip_girth_m, f.hip_girth_m, 0.015);
    EXPECT_NEAR(t.chest_level_y_m, f.chest_level_y_m, 0.005);
    EXPECT_NEAR(t.waist_level_y_m, f.waist_level_y_m, 0.005);
    EXPECT_NEAR(t.hip_level_y_m, f.hip_level_y_m, 0.02);
  }
  // The heavy woman's finger tips reach the buttocks' level: the hip girth leaves them out.
  const Body& hf = bodies.back();
  const BodyMeasurements t = tracking(hf);
  const auto loops = horizontalSection(hf.tracking, topology().triangles, t.hip_level_y_m);
  ASSERT_GT(loops.size(), 1u);
  std::vector<Eigen::Vector2d> all;
  for (const auto& loop : loops) all.insert(all.end(), loop.begin(), loop.end());
  EXPECT_GT(convexHullPerimeter(all), 1.2 * t.hip_girth_m);
}

TEST_F(BiometricsBodyTest, ChestPlaneMovesBelowTheArmpits) {
  EMBODY_REQUIRE_MAKEHUMAN();
  int shoulder = -1;
  for (size_t n = 0; n < data().skeleton.nodes.size(); ++n) {
    if (data().skeleton.nodes[n].name == "upperarm01.L____head") shoulder = static_cast<int>(n);
  }
  ASSERT_GE(shoulder, 0);
  for (const Body& b : {body("male", macro(1, 0.5)), body("female", macro(0, 1))}) {
    SCOPED_TRACE(b.name);
    const BodyMeasurements normal = tracking(b);
    // Nipples moved up to the shoulder joints: a plane there runs through the arms.
    Body moved = b;
    const double shoulder_y = b.shaped.joint_rest(shoulder, 1);
    moved.tracking(landmarks_.nipple_left, 1) = moved.tracking(landmarks_.nipple_right, 1) =
        shoulder_y;
    const BodyMeasurements m = tracking(moved);
    EXPECT_LT(m.chest_level_y_m, shoulder_y - 0.03);
    EXPECT_GT(m.chest_level_y_m, normal.chest_level_y_m);
    EXPECT_GE(horizontalSection(moved.tracking, topology().triangles, m.chest_level_y_m).size(), 3u)
        << "torso and two arms";
    EXPECT_NEAR(m.chest_girth_m, normal.chest_girth_m, 0.1 * normal.chest_girth_m);
  }
}

TEST_F(BiometricsBodyTest, BadInputThrows) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Body b = body("default", ShapeParameters());
  const Triangles& f = topology().triangles;
  const int n = topology().vertexCount();
  EXPECT_ERROR_HAS(measureTrackingBody(Vertices(0, 3), f, landmarks_), "empty mesh");
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, Triangles(0, 3), landmarks_), "empty mesh");
  Triangles bad = f;
  bad(10, 2) = n;
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, bad, landmarks_),
                   "triangle 10 uses vertex " + std::to_string(n));
  TrackingLandmarks out = landmarks_;
  out.foot_left = n;
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, f, out),
                   "landmark foot_left = " + std::to_string(n) + " is outside the " +
                       std::to_string(n) + " vertices");
  out = landmarks_;
  out.nipple_left = -1;
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, f, out), "landmark nipple_left = -1");
  // Landmarks of another mesh: the order of the planes is wrong.
  out = landmarks_;
  std::swap(out.navel, out.crotch);
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, f, out), "do not fit this mesh");
  Vertices nan = b.tracking;
  nan(7, 0) = NAN;
  EXPECT_ERROR_HAS(measureTrackingBody(nan, f, landmarks_), "vertex 7 is not finite");
  // A hole is capped (a triangle of the back, far from every section); a flipped
  // triangle leaves the mesh unclosable.
  const double volume = tracking(b).volume_m3;
  int back = 0;
  for (int t = 0; t < f.rows(); ++t) {
    if (b.tracking(f(t, 0), 2) < b.tracking(f(back, 0), 2)) back = t;
  }
  Triangles open(f.rows() - 1, 3);
  open << f.topRows(back), f.bottomRows(f.rows() - back - 1);
  const BodyMeasurements capped = measureTrackingBody(b.tracking, open, landmarks_);
  EXPECT_NEAR(capped.volume_m3, volume, 1e-4 * volume);
  EXPECT_NEAR(capped.hip_girth_m, tracking(b).hip_girth_m, 0.002) << "sections through the cap";
  Triangles flipped = f;
  std::swap(flipped(5, 0), flipped(5, 1));
  EXPECT_ERROR_HAS(measureTrackingBody(b.tracking, flipped, landmarks_), "not closed");
}

// The seed's route end to end, without the bilinear model: a linear shape descriptor (PCA
// coefficients of the tracking rest vertices) regressed on measureBody's truth.
TEST_F(BiometricsBodyTest, RegressorPredictsHeldOutBodies) {
  EMBODY_REQUIRE_MAKEHUMAN();
  constexpr int kTrain = 40, kTest = 20, kComponents = 10;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  Eigen::MatrixXd V(kTrain + kTest, 3 * topology().vertexCount());
  std::vector<BodyMeasurements> truth;
  for (int i = 0; i < kTrain + kTest; ++i) {
    ShapeParameters s;  // adults of every build
    s.macro.gender = u(rng);
    s.macro.age = 0.5 + 0.3 * u(rng);
    s.macro.muscle = 0.2 + 0.6 * u(rng);
    s.macro.weight = 0.1 + 0.8 * u(rng);
    s.macro.height = 0.2 + 0.6 * u(rng);
    s.macro.proportions = 0.3 + 0.4 * u(rng);
    s.macro.breast_size = 0.2 + 0.6 * u(rng);
    const Body b = body("random", s);
    V.row(i) = Eigen::Map<const Eigen::RowVectorXd>(b.tracking.data(), b.tracking.size());
    truth.push_back(full(b));
  }
  const Eigen::RowVectorXd mean = V.topRows(kTrain).colwise().mean();
  const Eigen::MatrixXd centred = V.rowwise() - mean;
  PcaOptions options;
  options.components = kComponents;
  const PcaResult pca = principalComponents(Eigen::MatrixXd(centred.topRows(kTrain)), options);
  ASSERT_EQ(pca.components(), kComponents);
  const Eigen::MatrixXd X = centred * pca.basis;
  const MeasurementRegressor r =
      MeasurementRegressor::fit(X.topRows(kTrain), {truth.begin(), truth.begin() + kTrain});

  double height_mae = 0, weight_mae = 0, girth_mae = 0, height_spread = 0, weight_spread = 0;
  double mean_height = 0, mean_weight = 0;
  for (int i = kTrain; i < kTrain + kTest; ++i) {
    mean_height += truth[i].height_m / kTest;
    mean_weight += truth[i].weight_kg / kTest;
  }
  for (int i = kTrain; i < kTrain + kTest; ++i) {
    const BodyMeasurements p = r.predict(X.row(i).transpose());
    height_mae += std::abs(p.height_m - truth[i].height_m) / kTest;
    weight_mae += std::abs(p.weight_kg - truth[i].weight_kg) / kTest;
    girth_mae += (std::abs(p.chest_girth_m - truth[i].chest_girth_m) +
                  std::abs(p.waist_girth_m - truth[i].waist_girth_m) +
                  std::abs(p.hip_girth_m - truth[i].hip_girth_m)) /
                 (3 * kTest);
    height_spread += std::abs(truth[i].height_m - mean_height) / kTest;
    weight_spread += std::abs(truth[i].weight_kg - mean_weight) / kTest;
  }
  std::printf(
      "held-out MAE (%d training bodies, %d PCA coefficients): height %.2f mm "
      "(spread %.0f mm), weight %.2f kg (spread %.1f kg), girths %.1f mm\n",
      kTrain, kComponents, 1000 * height_mae, 1000 * height_spread, weight_mae, weight_spread,
      1000 * girth_mae);
  // Measured 0.5 mm, 1.5 kg and 4.8 mm. Height is nearly linear in the vertices (crown
  // minus sole); volume is cubic in them, which a linear map of 40 bodies only follows
  // to ~2 % of the weight.
  EXPECT_LT(height_mae, 0.002);
  EXPECT_LT(weight_mae, 3.0);
  EXPECT_LT(weight_mae, 0.3 * weight_spread);
  EXPECT_LT(girth_mae, 0.01);
}

}  // namespace
}  // namespace embody
