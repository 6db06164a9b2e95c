// Costs of the tracking topology: building it (a set-up cost, once per run), selecting the
// tracking vertices of a full-resolution mesh (per subject and frame), and, to weigh the
// vertex count, what the per-triangle model pays per frame at that resolution: one
// Poisson rebuild (cotangent Laplacian of the rest tracking mesh, factored once, three
// right-hand sides) and its factorisation. Needs the MakeHuman data in the cache.
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <filesystem>
#include <map>
#include <memory>
#include <numeric>

#include "body/makehuman.h"
#include "body/paths.h"
#include "model/mesh_quality.h"
#include "model/topology.h"
#include "synth/makehuman_tracking.h"

namespace {

using embody::TrackingTopology;
using embody::Vertices;

const embody::MakehumanData* data() {
  static const std::unique_ptr<embody::MakehumanData> loaded = [] {
    if (!std::filesystem::exists(embody::makehumanDir() / "public/data/targets/targets.bin")) {
      return std::unique_ptr<embody::MakehumanData>();
    }
    return std::make_unique<embody::MakehumanData>(
        embody::MakehumanData::load(embody::makehumanDir()));
  }();
  return loaded.get();
}

Vertices restBody() { return data()->mesh.vertices.topRows(data()->mesh.body_vertex_count); }

// Base-body topologies by vertex count, built once.
const TrackingTopology& topology(int vertices) {
  static std::map<int, TrackingTopology> cache;
  auto it = cache.find(vertices);
  if (it == cache.end()) {
    embody::TrackingTopologyOptions options;
    options.target_vertices = vertices;
    it = cache
             .emplace(vertices, embody::buildTrackingTopology(restBody(),
                                                              data()->mesh.body_triangles, options))
             .first;
  }
  return it->second;
}

void addQualityCounters(benchmark::State& state, const TrackingTopology& t) {
  const Vertices body = restBody();
  const Vertices v = t.select(body);
  const embody::MeshQuality q = embody::measureMeshQuality(v, t.triangles);
  const std::vector<double> d = embody::distanceToSurface(body, v, t.triangles);
  state.counters["vertices"] = t.vertexCount();
  state.counters["triangles"] = static_cast<double>(t.triangles.rows());
  state.counters["min_angle_deg"] = q.min_angle_deg;
  state.counters["max_aspect"] = q.max_aspect_ratio;
  state.counters["mean_mm"] = 1e3 * std::accumulate(d.begin(), d.end(), 0.0) / d.size();
  state.counters["max_mm"] = 1e3 * *std::max_element(d.begin(), d.end());
}

void BM_BuildTrackingTopology(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const Vertices body = restBody();
  embody::TrackingTopologyOptions options;
  options.target_vertices = static_cast<int>(state.range(0));
  TrackingTopology t;
  for (auto _ : state) {
    t = embody::buildTrackingTopology(body, data()->mesh.body_triangles, options);
    benchmark::DoNotOptimize(t.full_vertex.data());
  }
  addQualityCounters(state, t);
}
BENCHMARK(BM_BuildTrackingTopology)
    ->Arg(3000)
    ->Arg(4000)
    ->Arg(5000)
    ->Arg(6500)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

void BM_BuildBodyTrackingTopology(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  TrackingTopology t;
  for (auto _ : state) {
    t = embody::buildBodyTrackingTopology(*data());
    benchmark::DoNotOptimize(t.full_vertex.data());
  }
  addQualityCounters(state, t);
}
BENCHMARK(BM_BuildBodyTrackingTopology)->Iterations(1)->Unit(benchmark::kMillisecond);

// Selecting the tracking vertices of a whole 19158-vertex mesh into a sized matrix.
void BM_Select(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const TrackingTopology& t = topology(static_cast<int>(state.range(0)));
  const Vertices& whole = data()->mesh.vertices;
  Vertices out;
  t.select(whole, out);
  for (auto _ : state) {
    t.select(whole, out);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(state.iterations() * t.vertexCount() * 3 * sizeof(double));
}
BENCHMARK(BM_Select)->Arg(4000)->Arg(6500)->Unit(benchmark::kMicrosecond);

// Cotangent Laplacian of a mesh, slightly regularised to be positive definite (the
// rebuild pins the translation; here a tiny diagonal stands for that).
Eigen::SparseMatrix<double> cotangentLaplacian(const Vertices& v, const embody::Triangles& f) {
  std::vector<Eigen::Triplet<double>> entries;
  for (int t = 0; t < f.rows(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int i = f(t, (k + 1) % 3), j = f(t, (k + 2) % 3);
      const Eigen::Vector3d a = v.row(i) - v.row(f(t, k)), b = v.row(j) - v.row(f(t, k));
      const double w = 0.5 * a.dot(b) / a.cross(b).norm();
      entries.emplace_back(i, j, -w);
      entries.emplace_back(j, i, -w);
      entries.emplace_back(i, i, w);
      entries.emplace_back(j, j, w);
    }
  }
  for (int i = 0; i < v.rows(); ++i) entries.emplace_back(i, i, 1e-8);
  Eigen::SparseMatrix<double> L(v.rows(), v.rows());
  L.setFromTriplets(entries.begin(), entries.end());
  return L;
}

void BM_PoissonFactor(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const TrackingTopology& t = topology(static_cast<int>(state.range(0)));
  const Eigen::SparseMatrix<double> L = cotangentLaplacian(t.select(restBody()), t.triangles);
  for (auto _ : state) {
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(L);
    benchmark::DoNotOptimize(solver.info());
  }
  state.counters["vertices"] = t.vertexCount();
}
BENCHMARK(BM_PoissonFactor)
    ->Arg(3000)
    ->Arg(4000)
    ->Arg(5000)
    ->Arg(6500)
    ->Unit(benchmark::kMillisecond);

void BM_PoissonSolve(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const TrackingTopology& t = topology(static_cast<int>(state.range(0)));
  const Vertices v = t.select(restBody());
  const Eigen::SparseMatrix<double> L = cotangentLaplacian(v, t.triangles);
  const Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(L);
  const Eigen::MatrixXd rhs = L * Eigen::MatrixXd(v);
  Eigen::MatrixXd x(v.rows(), 3);
  for (auto _ : state) {
    x = solver.solve(rhs);
    benchmark::DoNotOptimize(x.data());
  }
  state.counters["vertices"] = t.vertexCount();
}
BENCHMARK(BM_PoissonSolve)
    ->Arg(3000)
    ->Arg(4000)
    ->Arg(5000)
    ->Arg(6500)
    ->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
