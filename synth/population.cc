#include "synth/population.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "core/random.h"

namespace embody {
namespace {

namespace fs = std::filesystem;

// ANSUR II summary statistics (means, SDs, stature-weight correlation), computed from the
// public files: 4082 men, 1986 women.
struct Summary {
  double stature_mean, stature_sd, weight_mean, weight_sd, stature_weight_r;
  double chest_mean, chest_sd, waist_mean, waist_sd, hip_mean, hip_sd, age_mean, age_sd;
};
constexpr Summary kAnsurMale{1.7562, 0.0685, 85.52,  14.22,  0.469, 1.0587, 0.0874,
                             0.9406, 0.1117, 1.0195, 0.0767, 30.2,  8.8};
constexpr Summary kAnsurFemale{1.6285, 0.0642, 67.76,  10.98,  0.533, 0.9469, 0.0827,
                               0.8609, 0.0999, 1.0212, 0.0759, 28.9,  8.3};

std::vector<std::string> splitCsv(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::stringstream in(line);
  while (std::getline(in, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

std::vector<Anthropometry> readAnsurFile(const fs::path& file, bool male) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error("cannot open ANSUR II file " + file.string());
  std::string line;
  if (!std::getline(in, line)) throw Error(file.string() + ": empty");
  auto strip = [](std::string& s) {
    while (!s.empty() && (s.back() == '\r' || s.back() == '\n')) s.pop_back();
  };
  strip(line);
  const auto header = splitCsv(line);
  auto column = [&](const char* name) {
    const auto it = std::find(header.begin(), header.end(), name);
    if (it == header.end()) throw Error(file.string() + ": no column '" + name + "'");
    return static_cast<size_t>(it - header.begin());
  };
  const size_t stature = column("stature"), weight = column("weightkg"),
               chest = column("chestcircumference"), waist = column("waistcircumference"),
               hip = column("buttockcircumference"), age = column("Age");
  std::vector<Anthropometry> people;
  int line_number = 1;
  while (std::getline(in, line)) {
    ++line_number;
    strip(line);
    if (line.empty()) continue;
    const auto cells = splitCsv(line);
    auto number = [&](size_t c, const char* name) {
      if (c >= cells.size()) {
        throw Error(file.string() + ":" + std::to_string(line_number) + ": no '" + name + "'");
      }
      try {
        return std::stod(cells[c]);
      } catch (const std::exception&) {
        throw Error(file.string() + ":" + std::to_string(line_number) + ": '" + name +
                    "' is not a number");
      }
    };
    Anthropometry person;
    person.male = male;
    person.stature_m = number(stature, "stature") * 1e-3;  // mm
    person.weight_kg = number(weight, "weightkg") * 0.1;   // units of 0.1 kg
    person.chest_girth_m = number(chest, "chestcircumference") * 1e-3;
    person.waist_girth_m = number(waist, "waistcircumference") * 1e-3;
    person.hip_girth_m = number(hip, "buttockcircumference") * 1e-3;
    person.age_years = number(age, "Age");
    people.push_back(person);
  }
  return people;
}

Anthropometry drawFromSummary(const Summary& s, bool male, Random& random) {
  Anthropometry person;
  person.male = male;
  const double z1 = random.normal(), z2 = random.normal();
  person.stature_m = s.stature_mean + s.stature_sd * z1;
  person.weight_kg =
      s.weight_mean + s.weight_sd * (s.stature_weight_r * z1 +
                                     std::sqrt(1 - s.stature_weight_r * s.stature_weight_r) * z2);
  person.chest_girth_m = s.chest_mean + s.chest_sd * random.normal();
  person.waist_girth_m = s.waist_mean + s.waist_sd * random.normal();
  person.hip_girth_m = s.hip_mean + s.hip_sd * random.normal();
  person.age_years = std::clamp(random.normal(s.age_mean, s.age_sd), 17.0, 58.0);
  return person;
}

// MakeHuman's bodies are lean next to ANSUR II's soldiers: its weight variable at 1 adds
// only about 10 % to a body's mass (a 1.73 m man: 63 -> 69 kg). Beyond that, "bulk"
// adds girth with regional modifiers (torso, belly, hips, buttocks, limbs, neck), which
// takes the same man to about 99 kg. One mass variable u in [0, 2] drives both: weight =
// min(u, 1), bulk = max(0, u - 1), so the solver sees a single monotone control.
constexpr std::pair<const char*, double> kBulkModifiers[] = {
    {"torso/torso-scale-depth-decr|incr", 1.0},  {"torso/torso-scale-horiz-decr|incr", 0.6},
    {"stomach/stomach-pregnant-decr|incr", 0.5}, {"hip/hip-scale-depth-decr|incr", 0.6},
    {"hip/hip-scale-horiz-decr|incr", 0.5},      {"buttocks/buttocks-volume-decr|incr", 0.5},
    {"neck/neck-double-less|more", 0.5},         {"armslegs/l-upperarm-skinny|fat", 1.0},
    {"armslegs/r-upperarm-skinny|fat", 1.0},     {"armslegs/l-lowerarm-skinny|fat", 0.5},
    {"armslegs/r-lowerarm-skinny|fat", 0.5},     {"armslegs/l-upperleg-skinny|fat", 1.0},
    {"armslegs/r-upperleg-skinny|fat", 1.0},     {"armslegs/l-lowerleg-skinny|fat", 0.6},
    {"armslegs/r-lowerleg-skinny|fat", 0.6}};
constexpr double kMaxMass = 2.0;

void setMass(double mass, ShapeParameters& shape) {
  shape.macro.weight = std::clamp(mass, 0.0, 1.0);
  const double bulk = std::clamp(mass - 1.0, 0.0, 1.0);
  for (const auto& [name, scale] : kBulkModifiers) {
    if (bulk > 0) {
      shape.modifiers[name] = scale * bulk;
    } else {
      shape.modifiers.erase(name);
    }
  }
}

BodyMeasurements measure(const MakehumanData& data, const ShapeParameters& shape) {
  const ShapedBody body = shapeBody(data, shape);
  return measureBody(body.rest_vertices.topRows(data.mesh.body_vertex_count),
                     data.mesh.body_triangles, data.skeleton, body.joint_rest);
}

// Newton's method on MakeHuman's height variable and the mass variable above so that the
// body's stature and weight match the target; the Jacobian by finite differences.
// Returns the final measurements.
BodyMeasurements solveHeightWeight(const MakehumanData& data, const Anthropometry& target,
                                   int iterations, ShapeParameters& shape) {
  double mass = shape.macro.weight;
  setMass(mass, shape);
  BodyMeasurements m = measure(data, shape);
  constexpr double kStep = 0.04;
  for (int it = 0; it < iterations; ++it) {
    const Eigen::Vector2d residual(m.height_m - target.stature_m, m.weight_kg - target.weight_kg);
    if (std::abs(residual[0]) < 0.002 && std::abs(residual[1]) < 0.2) break;
    Eigen::Matrix2d jacobian;
    for (int k = 0; k < 2; ++k) {
      ShapeParameters probe = shape;
      double step = kStep;
      if (k == 0) {
        if (probe.macro.height + step > 1.0) step = -step;
        probe.macro.height += step;
      } else {
        if (mass + step > kMaxMass) step = -step;
        setMass(mass + step, probe);
      }
      const BodyMeasurements mp = measure(data, probe);
      jacobian.col(k) << (mp.height_m - m.height_m) / step, (mp.weight_kg - m.weight_kg) / step;
    }
    Eigen::Vector2d delta = jacobian.fullPivLu().solve(-residual);
    if (!delta.allFinite()) break;
    delta = delta.cwiseMax(-0.3).cwiseMin(0.3);  // MakeHuman is piecewise linear: stay local
    shape.macro.height = std::clamp(shape.macro.height + delta[0], 0.0, 1.0);
    mass = std::clamp(mass + delta[1], 0.0, kMaxMass);
    setMass(mass, shape);
    m = measure(data, shape);
  }
  return m;
}

MeasureStats statsOfValues(const std::vector<double>& values) {
  MeasureStats s;
  s.count = static_cast<int>(values.size());
  if (values.empty()) return s;
  for (double v : values) s.mean += v;
  s.mean /= values.size();
  for (double v : values) s.sd += (v - s.mean) * (v - s.mean);
  s.sd = std::sqrt(s.sd / values.size());
  return s;
}

template <typename Get>
PopulationStats collect(size_t n, Get get) {
  std::vector<double> v[5];
  for (size_t i = 0; i < n; ++i) {
    Anthropometry a;
    if (!get(i, a)) continue;
    v[0].push_back(a.stature_m);
    v[1].push_back(a.weight_kg);
    v[2].push_back(a.chest_girth_m);
    v[3].push_back(a.waist_girth_m);
    v[4].push_back(a.hip_girth_m);
  }
  return {statsOfValues(v[0]), statsOfValues(v[1]), statsOfValues(v[2]), statsOfValues(v[3]),
          statsOfValues(v[4])};
}

}  // namespace

void PopulationOptions::Check() const {
  if (subjects <= 0) throw Error("population: subjects must be positive");
  if (!(male_fraction >= 0 && male_fraction <= 1))
    throw Error("population: male_fraction outside [0, 1]");
  if (muscle_sd < 0 || proportions_sd < 0) throw Error("population: negative spread");
  if (solver_iterations < 0) throw Error("population: negative solver_iterations");
}

std::vector<Anthropometry> readAnsur(const fs::path& dir) {
  auto people = readAnsurFile(dir / "ANSUR_II_MALE_Public.csv", true);
  auto women = readAnsurFile(dir / "ANSUR_II_FEMALE_Public.csv", false);
  people.insert(people.end(), women.begin(), women.end());
  return people;
}

std::vector<Subject> samplePopulation(const MakehumanData& data, const PopulationOptions& options,
                                      const std::function<void(int, int)>& progress) {
  options.Check();
  std::vector<Anthropometry> men, women;
  if (!options.ansur_dir.empty()) {
    for (const Anthropometry& a : readAnsur(options.ansur_dir)) (a.male ? men : women).push_back(a);
  }
  std::vector<Subject> subjects;
  for (int id = 0; id < options.subjects; ++id) {
    Random random = Random::derived(options.seed, static_cast<uint64_t>(id));
    Subject subject;
    subject.id = id;
    const bool male = random.uniform() < options.male_fraction;
    const auto& pool = male ? men : women;
    subject.target = pool.empty() ? drawFromSummary(male ? kAnsurMale : kAnsurFemale, male, random)
                                  : pool[random.index(static_cast<int>(pool.size()))];
    MacroParameters& macro = subject.shape.macro;
    macro.gender = male ? random.uniform(0.9, 1.0) : random.uniform(0.0, 0.1);
    macro.age = MacroParameters::ageFromYears(subject.target.age_years);
    // ANSUR II measured soldiers: a little more muscle than MakeHuman's average, men more.
    macro.muscle = std::clamp(random.normal(male ? 0.6 : 0.55, options.muscle_sd), 0.1, 0.9);
    macro.proportions = std::clamp(random.normal(0.5, options.proportions_sd), 0.0, 1.0);
    const double a = random.uniform(), b = random.uniform(), c = random.uniform();
    macro.african = a / (a + b + c);
    macro.asian = b / (a + b + c);
    macro.caucasian = c / (a + b + c);
    if (!male) macro.breast_size = std::clamp(random.normal(0.5, 0.15), 0.0, 1.0);
    subject.measured =
        solveHeightWeight(data, subject.target, options.solver_iterations, subject.shape);
    subjects.push_back(std::move(subject));
    if (progress) progress(id + 1, options.subjects);
  }
  return subjects;
}

PopulationStats statsOf(const std::vector<Anthropometry>& people, bool male) {
  return collect(people.size(), [&](size_t i, Anthropometry& a) {
    a = people[i];
    return a.male == male;
  });
}

PopulationStats statsOfMeasured(const std::vector<Subject>& subjects, bool male) {
  return collect(subjects.size(), [&](size_t i, Anthropometry& a) {
    const BodyMeasurements& m = subjects[i].measured;
    a = {subjects[i].target.male,
         subjects[i].target.age_years,
         m.height_m,
         m.weight_kg,
         m.chest_girth_m,
         m.waist_girth_m,
         m.hip_girth_m};
    return a.male == male;
  });
}

PopulationStats ansurSummary(bool male) {
  const Summary& s = male ? kAnsurMale : kAnsurFemale;
  const int n = male ? 4082 : 1986;
  return {{s.stature_mean, s.stature_sd, n},
          {s.weight_mean, s.weight_sd, n},
          {s.chest_mean, s.chest_sd, n},
          {s.waist_mean, s.waist_sd, n},
          {s.hip_mean, s.hip_sd, n}};
}

}  // namespace embody
