// A realistic adult population of MakeHuman bodies. Each subject is made to match a real
// adult of the ANSUR II survey (US Army, 2012): gender, age, stature and weight are drawn
// from the survey (or, without its files, from its summary statistics compiled in), and
// MakeHuman's height and weight macro variables are solved so that the body's measured
// stature and weight equal them. Muscle, proportions and ethnic mix vary at random.
// Metres and kilograms.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "body/body.h"
#include "body/measure.h"

namespace embody {

// One person's measurements, as the survey gives them.
struct Anthropometry {
  bool male = false;
  double age_years = 30;
  double stature_m = 0;
  double weight_kg = 0;
  double chest_girth_m = 0;
  double waist_girth_m = 0;
  double hip_girth_m = 0;  // ANSUR buttockcircumference
};

// Both ANSUR II files of a directory (ANSUR_II_MALE_Public.csv, ANSUR_II_FEMALE_Public.csv).
// Throws embody::Error naming the file, line and column on bad data.
std::vector<Anthropometry> readAnsur(const std::filesystem::path& dir);

struct PopulationOptions {
  int subjects = 100;
  uint64_t seed = 1;
  double male_fraction = 0.5;
  std::filesystem::path ansur_dir;  // empty: the compiled-in summary statistics
  double muscle_sd = 0.12;          // spread of MakeHuman's muscle variable around 0.5
  double proportions_sd = 0.15;
  int solver_iterations = 6;  // Newton steps on (height, weight)
  void Check() const;
};

struct Subject {
  int id = 0;
  ShapeParameters shape;
  Anthropometry target;       // what the subject was drawn to match
  BodyMeasurements measured;  // what the solved body measures
};

// Deterministic from the seed. `progress(done, total)` is called after each subject.
std::vector<Subject> samplePopulation(const MakehumanData& data, const PopulationOptions& options,
                                      const std::function<void(int, int)>& progress = {});

// Mean and standard deviation of each measure, per gender.
struct MeasureStats {
  double mean = 0, sd = 0;
  int count = 0;
};
struct PopulationStats {
  MeasureStats stature_m, weight_kg, chest_girth_m, waist_girth_m, hip_girth_m;
};
PopulationStats statsOf(const std::vector<Anthropometry>& people, bool male);
PopulationStats statsOfMeasured(const std::vector<Subject>& subjects, bool male);
// ANSUR II's own statistics (compiled in), for when its files are absent.
PopulationStats ansurSummary(bool male);

}  // namespace embody
