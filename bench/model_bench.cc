// Costs of the bilinear model (model/bilinear_model.h) at tracking resolution: learning
// from a small database (10 subjects x 38 poses, built once into the temp directory),
// synthesising one mesh (target under 1 ms on one core) with a new pose for a known body
// (the tracker's case: the shape's per-triangle part cached) and with a new shape and
// pose, projecting a mesh onto the model (shape and pose, and pose only), and loading a
// model file. Per variant for learning and synthesis. Needs the MakeHuman data in the
// cache. Run pinned to one core:
//   taskset -c 0 build/bench/embody_model_bench
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>
#include <memory>
#include <string>

#include "body/makehuman.h"
#include "body/paths.h"
#include "model/bilinear_model.h"
#include "model/database.h"
#include "synth/database_builder.h"

namespace {

using embody::BilinearModel;
using embody::BilinearOptions;
using embody::PoseFrame;
using embody::PoseSpace;

struct Data {
  embody::Database db;
  std::filesystem::path dir;
};

const Data* data() {
  static const std::unique_ptr<Data> d = []() -> std::unique_ptr<Data> {
    if (!std::filesystem::exists(embody::makehumanDir() / "public/data/targets/targets.bin")) {
      return nullptr;
    }
    const auto mh = embody::MakehumanData::load(embody::makehumanDir());
    auto out = std::make_unique<Data>();
    out->dir = std::filesystem::temp_directory_path() /
               ("embody-model-bench-" + std::to_string(::getpid()));
    std::filesystem::create_directories(out->dir);
    embody::DatabaseOptions o;
    o.subjects = 10;
    o.poses = 38;
    embody::buildDatabase(mh, o, out->dir / "db.embodydb");
    out->db = embody::readDatabase(out->dir / "db.embodydb");
    return out;
  }();
  return d.get();
}

// Variant argument: 0 default (reference pose, no conjugation, part PCA, rigid rebuild),
// 1 the seed's (mean shape, full conjugation, global PCA, area-weighted rebuild), 2
// default with global PCA, 3 default with the deformation-only frame (6 pose parameters
// per triangle instead of 9; the default before the rigid rebuild).
BilinearOptions variant(int64_t v) {
  BilinearOptions o;
  if (v == 1) {
    o = embody::seedFormulation();
  } else if (v == 2) {
    o.pose_space = PoseSpace::kGlobalPca;
  } else if (v == 3) {
    o.pose_frame = PoseFrame::kDeformationOnly;
  }
  return o;
}
const char* variantName(int64_t v) {
  return v == 0 ? "default" : v == 1 ? "seed" : v == 2 ? "global-pca" : "deformation-only";
}

std::vector<int> training() {
  std::vector<int> t;
  for (int j = 0; j < 9; ++j) t.push_back(j);  // subject 9 held out
  return t;
}

const BilinearModel& model(int64_t v) {
  static std::unique_ptr<BilinearModel> models[4];
  if (!models[v])
    models[v] =
        std::make_unique<BilinearModel>(BilinearModel::learn(data()->db, variant(v), training()));
  return *models[v];
}

void counters(benchmark::State& state, const BilinearModel& m, int64_t v) {
  state.counters["vertices"] = m.vertexCount();
  state.counters["parts"] = m.partCount();
  state.counters["pose_components"] = m.poseComponentCount();
  state.SetLabel(variantName(v));
}

void BM_Learn(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const auto& db = data()->db;
  for (auto _ : state) {
    BilinearModel m = BilinearModel::learn(db, variant(state.range(0)), training());
    benchmark::DoNotOptimize(m.poseComponentCount());
  }
  state.counters["meshes"] = 9 * 38;
  state.SetLabel(variantName(state.range(0)));
}
BENCHMARK(BM_Learn)->Arg(0)->Arg(1)->Unit(benchmark::kSecond)->Iterations(1);

// A new pose each call, the same body (shape cached).
void BM_Synthesize(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const BilinearModel& m = model(state.range(0));
  embody::ShapeCoefficients x;
  embody::PoseCoefficients y;
  Eigen::Isometry3d world_from_body;
  BilinearModel::Workspace workspace;
  m.project(data()->db.meshes[9][5], workspace, x, y, &world_from_body);
  embody::Vertices out;
  m.synthesize(x, y, world_from_body, workspace, out);
  int i = 0;
  for (auto _ : state) {
    y.y(i++ % y.y.size()) += 1e-3;
    m.synthesize(x, y, world_from_body, workspace, out);
    benchmark::DoNotOptimize(out.data());
  }
  counters(state, m, state.range(0));
}
BENCHMARK(BM_Synthesize)->DenseRange(0, 3)->Unit(benchmark::kMillisecond);

// A new shape and a new pose each call.
void BM_SynthesizeNewShape(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const BilinearModel& m = model(state.range(0));
  embody::ShapeCoefficients x;
  embody::PoseCoefficients y;
  Eigen::Isometry3d world_from_body;
  BilinearModel::Workspace workspace;
  m.project(data()->db.meshes[9][5], workspace, x, y, &world_from_body);
  embody::Vertices out;
  m.synthesize(x, y, world_from_body, workspace, out);
  int i = 0;
  for (auto _ : state) {
    y.y(i % y.y.size()) += 1e-3;
    x.x(i++ % x.x.size()) += 1e-3;
    m.synthesize(x, y, world_from_body, workspace, out);
    benchmark::DoNotOptimize(out.data());
  }
  counters(state, m, state.range(0));
}
BENCHMARK(BM_SynthesizeNewShape)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// Shape and pose of a held-out subject's mesh, to convergence.
void BM_Project(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const BilinearModel& m = model(state.range(0));
  embody::ShapeCoefficients x;
  embody::PoseCoefficients y;
  Eigen::Isometry3d world_from_body;
  BilinearModel::Workspace workspace;
  int iterations = 0, calls = 0;
  for (auto _ : state) {
    iterations += m.project(data()->db.meshes[9][7], workspace, x, y, &world_from_body).iterations;
    ++calls;
  }
  counters(state, m, state.range(0));
  state.counters["iterations"] = static_cast<double>(iterations) / std::max(1, calls);
}
BENCHMARK(BM_Project)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// Pose only, for a known body.
void BM_ProjectPose(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const BilinearModel& m = model(0);
  embody::ShapeCoefficients x;
  embody::PoseCoefficients y;
  BilinearModel::Workspace workspace;
  m.projectShape(data()->db.meshes[9][0], m.restPose(), workspace, x);
  for (auto _ : state) {
    m.projectPose(data()->db.meshes[9][7], x, workspace, y);
    benchmark::DoNotOptimize(y.y.data());
  }
  counters(state, m, 0);
}
BENCHMARK(BM_ProjectPose)->Unit(benchmark::kMillisecond);

// Reading a model file (including the Poisson factorisation).
void BM_Load(benchmark::State& state) {
  if (!data()) return state.SkipWithError("MakeHuman data not in the cache");
  const auto file = data()->dir / "model.embodymd";
  model(0).save(file);
  for (auto _ : state) {
    BilinearModel m = BilinearModel::load(file);
    benchmark::DoNotOptimize(m.vertexCount());
  }
  state.counters["bytes"] = static_cast<double>(std::filesystem::file_size(file));
}
BENCHMARK(BM_Load)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
