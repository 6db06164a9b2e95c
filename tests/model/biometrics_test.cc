#include "model/biometrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "core/error.h"
#include "model/pca.h"
#include "model/topology.h"
#include "tests/support/errors.h"

namespace embody {
namespace {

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
    return testing::errorOf([&] { MeasurementRegressor::fromJson(b); });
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

}  // namespace
}  // namespace embody
