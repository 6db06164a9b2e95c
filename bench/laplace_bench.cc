// Laplace deformation (tracker/laplace_deformation.h) on geodesic spheres standing in for
// the tracking mesh (about 4000 vertices and 8000 triangles at frequency 20; the
// MakeHuman mesh is not needed): construction (pattern, ordering, symbolic factor), the
// reference's Laplacian, and one solve (assembly, numeric factor, back-substitution) with
// a rim of up to 300 plane constraints and 10 rays. Run pinned to one core:
//   taskset -c 0 build/bench/embody_laplace_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <numeric>
#include <vector>

#include "tests/support/primitives.h"
#include "tracker/laplace_deformation.h"

namespace {

using embody::LaplaceConstraints;
using embody::LaplaceDeformation;
using embody::Mesh;
using embody::Vertices;

// The rim seen along z: the vertices nearest the plane z = 0, on planes 1 cm inside,
// and rays pulling 10 vertices 2 cm along x.
LaplaceConstraints rimConstraints(const Mesh& m, int max_planes = 300) {
  const int V = static_cast<int>(m.vertices.rows());
  std::vector<int> order(V);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return std::abs(m.vertices(a, 2)) < std::abs(m.vertices(b, 2)); });
  const int planes = std::min(max_planes, V / 2);
  LaplaceConstraints c;
  for (int k = 0; k < planes; ++k) {
    const int i = order[k];
    Eigen::Vector3d n = m.vertices.row(i).transpose();
    n.z() = 0;
    n.normalize();
    c.addPlane(i, m.vertices.row(i).transpose() - 0.01 * n, n, 100.0);
  }
  for (int k = 0; k < 10; ++k) {
    const int i = order[V - 1 - 7 * k];  // near the poles
    embody::ViewRay ray;
    ray.origin = m.vertices.row(i).transpose() + Eigen::Vector3d(0.02, 0, -5);
    ray.direction = Eigen::Vector3d::UnitZ();
    c.addRay(i, ray, 100.0);
  }
  return c;
}

void counters(benchmark::State& state, const Mesh& m, const LaplaceDeformation* d = nullptr) {
  state.counters["vertices"] = static_cast<double>(m.vertices.rows());
  state.counters["triangles"] = static_cast<double>(m.triangles.rows());
  if (d) state.counters["factor_nnz"] = static_cast<double>(d->factorNonZeros());
}

void BM_LaplaceConstruct(benchmark::State& state) {
  const Mesh m = embody::icosphere(static_cast<int>(state.range(0)), 0.3);
  for (auto _ : state) {
    LaplaceDeformation d(static_cast<int>(m.vertices.rows()), m.triangles);
    benchmark::DoNotOptimize(&d);
  }
  counters(state, m);
}

void BM_LaplaceSetReference(benchmark::State& state) {
  const Mesh m = embody::icosphere(static_cast<int>(state.range(0)), 0.3);
  LaplaceDeformation d(static_cast<int>(m.vertices.rows()), m.triangles);
  for (auto _ : state) d.setReference(m.vertices);
  counters(state, m, &d);
}

embody::LaplaceDeformationOptions solverOptions(embody::LaplaceSolver solver) {
  embody::LaplaceDeformationOptions o;
  o.solver = solver;
  return o;
}

void BM_LaplaceSolve(benchmark::State& state) {
  const Mesh m = embody::icosphere(static_cast<int>(state.range(0)), 0.3);
  LaplaceDeformation d(static_cast<int>(m.vertices.rows()), m.triangles, {},
                       solverOptions(embody::LaplaceSolver::kExact));
  d.setReference(m.vertices);
  const LaplaceConstraints c = rimConstraints(m);
  Vertices out;
  for (auto _ : state) {
    const bool ok = d.solve(c, out);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(out.data());
  }
  counters(state, m, &d);
  state.counters["planes"] = c.planeCount();
  state.counters["rays"] = c.rayCount();
}

// kFast (default options): args frequency, planes, whether the reference is set again
// before every solve (the fitter's case: the reference is the current body each
// iteration, so S is refactored every call) or kept (the factor is reused). Counters:
// CG iterations and the max vertex distance to kExact's solution (mm, computed once).
void BM_LaplaceFastSolve(benchmark::State& state) {
  const Mesh m = embody::icosphere(static_cast<int>(state.range(0)), 0.3);
  const int V = static_cast<int>(m.vertices.rows());
  const LaplaceConstraints c = rimConstraints(m, static_cast<int>(state.range(1)));
  const bool new_reference = state.range(2) != 0;
  LaplaceDeformation d(V, m.triangles);
  d.setReference(m.vertices);
  Vertices out, exact;
  for (auto _ : state) {
    if (new_reference) d.setReference(m.vertices);
    const bool ok = d.solve(c, out);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(out.data());
  }
  counters(state, m, &d);
  state.counters["planes"] = c.planeCount();
  state.counters["iterations"] = d.lastSolveStats().iterations;
  LaplaceDeformation reference(V, m.triangles, {}, solverOptions(embody::LaplaceSolver::kExact));
  reference.solve(m.vertices, c, exact);
  state.counters["err_mm"] = 1e3 * (out - exact).rowwise().norm().maxCoeff();
}

// Frequencies 5, 10, 14, 20: 252, 1002, 1962, 4002 vertices.
BENCHMARK(BM_LaplaceConstruct)->Arg(5)->Arg(10)->Arg(14)->Arg(20)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LaplaceSetReference)->Arg(5)->Arg(10)->Arg(14)->Arg(20)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LaplaceSolve)->Arg(5)->Arg(10)->Arg(14)->Arg(20)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LaplaceFastSolve)
    ->ArgsProduct({{10, 20}, {300, 600}, {0, 1}})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
