// The body model's per-subject and per-frame costs on the MakeHuman package: shaping a
// random body (targets blended over all 19158 vertices), fitting its skeleton, posing it
// at full resolution, and measuring it (stature, volume/weight, ANSUR girths).
// Needs the package in the cache (scripts/setup.sh); every benchmark reports an error
// and skips without it.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>
#include <random>
#include <vector>

#include "body/body.h"
#include "body/makehuman.h"
#include "body/measure.h"
#include "body/paths.h"

namespace {

using namespace embody;

// The package, loaded once for all benchmarks (about a second), or null when absent.
const MakehumanData* data() {
  static const std::unique_ptr<MakehumanData> loaded = []() -> std::unique_ptr<MakehumanData> {
    if (!std::filesystem::exists(makehumanDir() / "public/data/targets/targets.bin"))
      return nullptr;
    return std::make_unique<MakehumanData>(MakehumanData::load(makehumanDir()));
  }();
  return loaded.get();
}

bool skipWithoutData(benchmark::State& state) {
  if (data()) return false;
  state.SkipWithError(("MakeHuman data not in the cache (" + makehumanDir().string() +
                       "): run scripts/setup.sh or set EMBODY_CACHE")
                          .c_str());
  return true;
}

// Random adult shapes: every macro variable uniform in its range (age 25-90 years), and a
// tenth of the regional modifiers at random values.
std::vector<ShapeParameters> randomShapes(int count) {
  std::mt19937 rng(20240607);
  std::uniform_real_distribution<double> unit(0, 1);
  const auto modifiers = regionalModifierNames(*data());
  std::vector<ShapeParameters> shapes(count);
  for (ShapeParameters& s : shapes) {
    MacroParameters& m = s.macro;
    m.gender = unit(rng);
    m.age = 0.5 + 0.5 * unit(rng);
    m.muscle = unit(rng);
    m.weight = unit(rng);
    m.height = unit(rng);
    m.proportions = unit(rng);
    m.african = unit(rng);
    m.asian = unit(rng);
    m.caucasian = unit(rng);
    m.breast_size = unit(rng);
    m.breast_firmness = unit(rng);
    for (const auto& name : modifiers) {
      if (unit(rng) < 0.1) s.modifiers[name] = 2 * unit(rng) - 1;
    }
  }
  return shapes;
}

void BM_ShapeVertices(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  const auto shapes = randomShapes(8);
  size_t i = 0, targets = 0;
  for (auto _ : state) {
    const ShapeParameters& shape = shapes[i++ % shapes.size()];
    Vertices v = shapeVertices(*data(), shape);
    benchmark::DoNotOptimize(v.data());
  }
  for (const auto& s : shapes)
    targets += targetWeights(data()->targets, s).size() + s.modifiers.size();
  state.counters["vertices"] = static_cast<double>(data()->mesh.vertices.rows());
  state.counters["targets/shape"] = static_cast<double>(targets) / shapes.size();
}
BENCHMARK(BM_ShapeVertices)->Unit(benchmark::kMillisecond);

void BM_ShapeBody(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  const auto shapes = randomShapes(8);
  size_t i = 0;
  for (auto _ : state) {
    ShapedBody body = shapeBody(*data(), shapes[i++ % shapes.size()]);
    benchmark::DoNotOptimize(body.joint_rest.data());
  }
}
BENCHMARK(BM_ShapeBody)->Unit(benchmark::kMillisecond);

void BM_PoseBody(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  const ShapedBody body = shapeBody(*data(), randomShapes(1)[0]);
  const BodyPose& pose = data()->pose("run01");
  for (auto _ : state) {
    Vertices posed = poseBody(*data(), body, pose);
    benchmark::DoNotOptimize(posed.data());
  }
  state.counters["vertices"] = static_cast<double>(body.rest_vertices.rows());
  state.SetItemsProcessed(state.iterations() * body.rest_vertices.rows());
}
BENCHMARK(BM_PoseBody)->Unit(benchmark::kMillisecond);

// The parts of measureBody: the volume of the closed body and one horizontal section.
void BM_ClosedMeshVolume(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  const Vertices v = data()->mesh.vertices.topRows(data()->mesh.body_vertex_count);
  for (auto _ : state) benchmark::DoNotOptimize(closedMeshVolume(v, data()->mesh.body_triangles));
  state.counters["triangles"] = static_cast<double>(data()->mesh.body_triangles.rows());
}
BENCHMARK(BM_ClosedMeshVolume)->Unit(benchmark::kMicrosecond);

void BM_HorizontalSection(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  const Vertices v = data()->mesh.vertices.topRows(data()->mesh.body_vertex_count);
  const double y = v(kNavelVertex, 1);
  size_t loops = 0;
  for (auto _ : state) {
    const auto section = horizontalSection(v, data()->mesh.body_triangles, y);
    loops = section.size();
    benchmark::DoNotOptimize(section.data());
  }
  state.counters["loops"] = static_cast<double>(loops);
}
BENCHMARK(BM_HorizontalSection)->Unit(benchmark::kMicrosecond);

// measureBody of the default (arg 0), a male (1) and a female (2) body, whose
// measurements are reported as counters.
void BM_MeasureBody(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  ShapeParameters shape;
  if (state.range(0) == 1) shape.macro.gender = 1.0;
  if (state.range(0) == 2) shape.macro.gender = 0.0;
  state.SetLabel(state.range(0) == 0 ? "default" : state.range(0) == 1 ? "male" : "female");
  const ShapedBody body = shapeBody(*data(), shape);
  const Vertices v = body.rest_vertices.topRows(data()->mesh.body_vertex_count);
  BodyMeasurements m;
  for (auto _ : state) {
    m = measureBody(v, data()->mesh.body_triangles, data()->skeleton, body.joint_rest);
    benchmark::DoNotOptimize(m);
  }
  state.counters["height_m"] = m.height_m;
  state.counters["weight_kg"] = m.weight_kg;
  state.counters["chest_m"] = m.chest_girth_m;
  state.counters["waist_m"] = m.waist_girth_m;
  state.counters["hip_m"] = m.hip_girth_m;
}
BENCHMARK(BM_MeasureBody)->DenseRange(0, 2)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
