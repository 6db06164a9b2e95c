// Costs of the per-triangle geometry of the bilinear model at tracking resolution
// (buildBodyTrackingTopology, about 4000 vertices) and full resolution (the 13380-vertex
// body): factoring the Poisson matrix (once per template), one Poisson solve (maps ->
// vertices, per synthesised mesh; target under 1 ms on one core at tracking resolution),
// composeMaps (parameters -> maps), and triangleMaps + decompose (mesh -> parameters).
// Per solver back end. Needs the MakeHuman data in the cache. Run pinned to one core:
//   taskset -c 0 build/bench/embody_poisson_bench
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>

#include "body/body.h"
#include "body/makehuman.h"
#include "body/paths.h"
#include "model/poisson.h"
#include "model/topology.h"
#include "model/triangle_frames.h"
#include "synth/makehuman_tracking.h"

namespace {

using embody::PoissonOptions;
using embody::PoissonRebuild;
using embody::TriangleParameters;
using embody::TriangleTemplate;
using embody::Vertices;

// One resolution: template (unshaped rest body), target (a shaped body in run01).
struct Case {
  std::unique_ptr<TriangleTemplate> tmpl;
  Vertices target;
};

const Case* testCase(int resolution) {  // 0 tracking, 1 full
  static const std::unique_ptr<Case[]> cases = []() -> std::unique_ptr<Case[]> {
    if (!std::filesystem::exists(embody::makehumanDir() / "public/data/targets/targets.bin")) {
      return nullptr;
    }
    const auto data = embody::MakehumanData::load(embody::makehumanDir());
    const int nb = data.mesh.body_vertex_count;
    const Vertices body = data.mesh.vertices.topRows(nb);
    embody::ShapeParameters shape;
    shape.macro.gender = 0.8;
    shape.macro.weight = 0.7;
    const Vertices posed =
        embody::poseBody(data, embody::shapeBody(data, shape), data.pose("run01")).topRows(nb);
    const embody::TrackingTopology topology = embody::buildBodyTrackingTopology(data);
    auto c = std::make_unique<Case[]>(2);
    c[0].tmpl = std::make_unique<TriangleTemplate>(topology.select(body), topology.triangles);
    c[0].target = topology.select(posed);
    c[1].tmpl = std::make_unique<TriangleTemplate>(body, data.mesh.body_triangles);
    c[1].target = posed;
    return c;
  }();
  return cases ? &cases[resolution] : nullptr;
}

PoissonOptions options(int64_t solver) {
  PoissonOptions o;
  o.solver = static_cast<PoissonOptions::Solver>(solver);
  return o;
}

void counters(benchmark::State& state, const Case& c, const PoissonRebuild* p = nullptr) {
  state.counters["vertices"] = c.tmpl->vertexCount();
  state.counters["triangles"] = c.tmpl->triangleCount();
  if (p) state.SetLabel(p->solverName());
}

// Arguments: resolution (0 tracking, 1 full), solver (PoissonOptions::Solver).
void solverArgs(benchmark::internal::Benchmark* b) {
  for (int res : {0, 1}) {
    b->Args({res, static_cast<int>(PoissonOptions::Solver::kCholmodSimplicial)});
    b->Args({res, static_cast<int>(PoissonOptions::Solver::kCholmodSupernodal)});
    b->Args({res, static_cast<int>(PoissonOptions::Solver::kEigen)});
  }
}

// L assembly, ordering and factorisation (TriangleTemplate already built).
void BM_PoissonFactor(benchmark::State& state) {
  const Case* c = testCase(static_cast<int>(state.range(0)));
  if (!c) return state.SkipWithError("MakeHuman data not in the cache");
  std::unique_ptr<PoissonRebuild> p;
  for (auto _ : state) {
    p = std::make_unique<PoissonRebuild>(*c->tmpl, options(state.range(1)));
    benchmark::DoNotOptimize(p.get());
  }
  counters(state, *c, p.get());
}
BENCHMARK(BM_PoissonFactor)->Apply(solverArgs)->Unit(benchmark::kMillisecond);

// One rebuild: right-hand sides from the maps, back-substitution, centring.
void BM_PoissonSolve(benchmark::State& state) {
  const Case* c = testCase(static_cast<int>(state.range(0)));
  if (!c) return state.SkipWithError("MakeHuman data not in the cache");
  const PoissonRebuild p(*c->tmpl, options(state.range(1)));
  std::vector<Eigen::Matrix3d> A;
  embody::triangleMaps(*c->tmpl, c->target, A);
  Vertices out;
  p.solve(A, out);
  for (auto _ : state) {
    p.solve(A, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  counters(state, *c, &p);
}
BENCHMARK(BM_PoissonSolve)->Apply(solverArgs)->Unit(benchmark::kMicrosecond);

// Parameters -> maps (exp of every log-quaternion, times the deformation).
void BM_ComposeMaps(benchmark::State& state) {
  const Case* c = testCase(static_cast<int>(state.range(0)));
  if (!c) return state.SkipWithError("MakeHuman data not in the cache");
  std::vector<Eigen::Matrix3d> A;
  TriangleParameters rot, def;
  embody::triangleMaps(*c->tmpl, c->target, A);
  embody::decompose(A, rot, def);
  for (auto _ : state) {
    embody::composeMaps(rot, def, A);
    benchmark::DoNotOptimize(A.data());
    benchmark::ClobberMemory();
  }
  counters(state, *c);
}
BENCHMARK(BM_ComposeMaps)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// Parameters -> vertices: composeMaps + one solve with the default solver.
void BM_Synthesis(benchmark::State& state) {
  const Case* c = testCase(static_cast<int>(state.range(0)));
  if (!c) return state.SkipWithError("MakeHuman data not in the cache");
  const PoissonRebuild p(*c->tmpl);
  std::vector<Eigen::Matrix3d> A;
  TriangleParameters rot, def;
  embody::triangleMaps(*c->tmpl, c->target, A);
  embody::decompose(A, rot, def);
  Vertices out;
  p.solve(A, out);
  for (auto _ : state) {
    embody::composeMaps(rot, def, A);
    p.solve(A, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  counters(state, *c, &p);
}
BENCHMARK(BM_Synthesis)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// Mesh -> parameters: triangleMaps + decompose.
void BM_TriangleMapsDecompose(benchmark::State& state) {
  const Case* c = testCase(static_cast<int>(state.range(0)));
  if (!c) return state.SkipWithError("MakeHuman data not in the cache");
  std::vector<Eigen::Matrix3d> A;
  TriangleParameters rot, def;
  for (auto _ : state) {
    embody::triangleMaps(*c->tmpl, c->target, A);
    embody::decompose(A, rot, def);
    benchmark::DoNotOptimize(rot.data());
    benchmark::DoNotOptimize(def.data());
    benchmark::ClobberMemory();
  }
  counters(state, *c);
}
BENCHMARK(BM_TriangleMapsDecompose)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// The template's canonical frames (once per template).
void BM_TriangleTemplate(benchmark::State& state) {
  const Case* c = testCase(static_cast<int>(state.range(0)));
  if (!c) return state.SkipWithError("MakeHuman data not in the cache");
  for (auto _ : state) {
    TriangleTemplate t(c->tmpl->vertices, c->tmpl->triangles);
    benchmark::DoNotOptimize(t.frame_inverse.data());
  }
  counters(state, *c);
}
BENCHMARK(BM_TriangleTemplate)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
