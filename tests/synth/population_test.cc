// The synthetic population against ANSUR II, and the solver that makes each body match.
#include "synth/population.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "body/paths.h"
#include "core/error.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

const MakehumanData& data() { return testing::makehuman(); }

TEST(Population, EveryBodyMatchesItsTarget) {
  EMBODY_REQUIRE_MAKEHUMAN();
  PopulationOptions options;
  options.subjects = 12;
  options.seed = 7;
  const auto subjects = samplePopulation(data(), options);
  ASSERT_EQ(subjects.size(), 12u);
  int matched = 0;
  for (const Subject& s : subjects) {
    EXPECT_GT(s.target.stature_m, 1.3);
    EXPECT_NEAR(s.measured.height_m, s.target.stature_m, 0.01) << "subject " << s.id;
    // The heaviest ANSUR soldiers are beyond MakeHuman's reach; the rest match within 1 kg.
    if (std::abs(s.measured.weight_kg - s.target.weight_kg) < 1.0) ++matched;
  }
  EXPECT_GE(matched, 10);
}

TEST(Population, IsDeterministicFromTheSeed) {
  EMBODY_REQUIRE_MAKEHUMAN();
  PopulationOptions options;
  options.subjects = 3;
  options.seed = 11;
  const auto a = samplePopulation(data(), options), b = samplePopulation(data(), options);
  options.seed = 12;
  const auto c = samplePopulation(data(), options);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(a[i].shape.macro.height, b[i].shape.macro.height);
    EXPECT_EQ(a[i].measured.weight_kg, b[i].measured.weight_kg);
  }
  EXPECT_NE(a[0].target.stature_m, c[0].target.stature_m);
}

TEST(Population, MatchesAnsurStatistics) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_SHARED_DATA();
  PopulationOptions options;
  options.subjects = 80;
  options.seed = 3;
  options.ansur_dir = testing::sharedDataDir() / "ansur";
  const auto subjects = samplePopulation(data(), options);
  const auto ansur = readAnsur(options.ansur_dir);
  EXPECT_EQ(ansur.size(), 4082u + 1986u);
  for (bool male : {true, false}) {
    const PopulationStats ours = statsOfMeasured(subjects, male), real = statsOf(ansur, male);
    ASSERT_GT(ours.stature_m.count, 25);
    const double n = ours.stature_m.count;
    // Means within about three standard errors, spreads within a factor of 1.5.
    EXPECT_NEAR(ours.stature_m.mean, real.stature_m.mean, 3 * real.stature_m.sd / std::sqrt(n));
    EXPECT_NEAR(ours.weight_kg.mean, real.weight_kg.mean, 3 * real.weight_kg.sd / std::sqrt(n));
    EXPECT_NEAR(ours.stature_m.sd, real.stature_m.sd, 0.5 * real.stature_m.sd);
    EXPECT_NEAR(ours.weight_kg.sd, real.weight_kg.sd, 0.5 * real.weight_kg.sd);
    // Girths follow from MakeHuman's shapes, not solved for: within 8 cm on average.
    EXPECT_NEAR(ours.chest_girth_m.mean, real.chest_girth_m.mean, 0.08);
    EXPECT_NEAR(ours.waist_girth_m.mean, real.waist_girth_m.mean, 0.08);
    EXPECT_NEAR(ours.hip_girth_m.mean, real.hip_girth_m.mean, 0.08);
  }
  // The compiled-in summary is the files' own statistics.
  const PopulationStats summary = ansurSummary(true), computed = statsOf(ansur, true);
  EXPECT_NEAR(summary.stature_m.mean, computed.stature_m.mean, 1e-3);
  EXPECT_NEAR(summary.weight_kg.sd, computed.weight_kg.sd, 0.05);
}

TEST(Population, BadAnsurFilesAreClearErrors) {
  const auto dir = testing::scratchDir();
  try {
    readAnsur(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ANSUR_II_MALE_Public.csv"), std::string::npos);
  }
  {
    std::ofstream(dir / "ANSUR_II_MALE_Public.csv")
        << "subjectid,stature,weightkg\r\n1,1750,800\r\n";
  }
  try {
    readAnsur(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("chestcircumference"), std::string::npos);
  }
  {
    std::ofstream(dir / "ANSUR_II_MALE_Public.csv")
        << "subjectid,stature,weightkg,chestcircumference,waistcircumference,buttockcircumference,"
           "Age\r\n"
        << "1,1750,eighty,1000,900,1000,30\r\n";
  }
  try {
    readAnsur(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(":2: 'weightkg'"), std::string::npos) << e.what();
  }
}

TEST(Population, BadOptionsAreClearErrors) {
  PopulationOptions options;
  options.subjects = 0;
  EXPECT_THROW(options.Check(), Error);
  options.subjects = 3;
  options.male_fraction = 2;
  EXPECT_THROW(options.Check(), Error);
}

}  // namespace
}  // namespace embody
