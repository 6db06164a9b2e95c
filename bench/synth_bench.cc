// The synthetic world's costs: posing at tracking resolution (what database synthesis
// does per mesh), rendering a dressed, textured 640x480 frame, and generating a
// 100 subjects x 37 poses database. Needs the MakeHuman package in the cache.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>
#include <opencv2/imgcodecs.hpp>

#include "body/clothes.h"
#include "body/paths.h"
#include "model/topology.h"
#include "synth/database_builder.h"
#include "synth/render.h"
#include "synth/sequence.h"

namespace {

using namespace embody;
namespace fs = std::filesystem;

const MakehumanData* data() {
  static const std::unique_ptr<MakehumanData> loaded = []() -> std::unique_ptr<MakehumanData> {
    if (!fs::exists(makehumanDir() / "public/data/targets/targets.bin")) return nullptr;
    return std::make_unique<MakehumanData>(MakehumanData::load(makehumanDir()));
  }();
  return loaded.get();
}

bool skipWithoutData(benchmark::State& state) {
  if (data()) return false;
  state.SkipWithError("MakeHuman data not in the cache: run scripts/setup.sh");
  return true;
}

void BM_PoseTrackingResolution(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  const ShapedBody body = shapeBody(*data(), {});
  const int body_count = data()->mesh.body_vertex_count;
  const TrackingTopology topology =
      buildTrackingTopology(data()->mesh.vertices.topRows(body_count), data()->mesh.body_triangles);
  const SkinWeights skin = selectSkin(data()->mesh.skin, topology.full_vertex);
  const Vertices rest = topology.select(body.rest_vertices);
  const BodyPose& pose = data()->pose("run01");
  Vertices posed;
  for (auto _ : state) {
    skinPoints(rest, skin, skinningTransforms(data()->skeleton, body.joint_rest, pose), posed);
    benchmark::DoNotOptimize(posed.data());
  }
  state.counters["vertices"] = static_cast<double>(rest.rows());
}
BENCHMARK(BM_PoseTrackingResolution)->Unit(benchmark::kMicrosecond);

// One frame of `embody render`: a dressed (suit + shoes), skin-textured body over the
// procedural room at 640x480.
void BM_RenderDressedFrame(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  const ShapedBody body = shapeBody(*data(), {});
  BodyPose pose = data()->pose("standing02");
  pose.root_offset_m.y() = -body.rest_vertices.topRows(13380).col(1).minCoeff();
  const auto transforms = skinningTransforms(data()->skeleton, body.joint_rest, pose);
  Vertices posed;
  skinPoints(body.rest_vertices, data()->mesh.skin, transforms, posed);
  const cv::Mat skin = cv::imread(data()->skinTexture("young_caucasian_male").string());
  std::vector<ClothesProxy> proxies;
  std::vector<Vertices> garments;
  std::vector<cv::Mat> textures;
  for (const char* name : {"male_casualsuit01", "shoes01"}) {
    proxies.push_back(data()->loadClothes(name));
    garments.emplace_back();
    poseGarment(fitGarment(*data(), proxies.back(), body.rest_vertices), transforms,
                garments.back());
    textures.push_back(cv::imread(proxies.back().texture.string()));
  }
  std::vector<RenderLayer> layers(1);
  layers[0].vertices = &posed;
  layers[0].triangles = &data()->mesh.body_triangles;
  layers[0].corner_uvs = &data()->mesh.body_corner_uvs;
  layers[0].texture = &skin;
  for (size_t g = 0; g < proxies.size(); ++g) {
    RenderLayer layer;
    layer.vertices = &garments[g];
    layer.triangles = &proxies[g].triangles;
    layer.corner_uvs = &proxies[g].corner_uvs;
    layer.texture = &textures[g];
    layers.push_back(layer);
  }
  PinholeCamera camera = PinholeCamera::fromFocal(640, 480, 520);
  camera.lookAt({0, 1.3, 3.6}, {0, 0.9, 0});
  const cv::Mat background = proceduralBackground(640, 480, 1);
  Renderer renderer;
  RenderOutput out;
  RenderOptions options;
  options.noise_sigma = 2;
  for (auto _ : state) {
    renderer.render(camera, layers, background, options, out);
    benchmark::DoNotOptimize(out.image.data);
  }
  state.counters["person_px"] = cv::countNonZero(out.mask);
}
BENCHMARK(BM_RenderDressedFrame)->Unit(benchmark::kMillisecond);

// `embody database --subjects 100 --poses 38`: 100 x 37 MakeHuman poses + the rest pose,
// tracking resolution, ANSUR statistics compiled in (no file I/O beyond the output).
void BM_Database100x37(benchmark::State& state) {
  if (skipWithoutData(state)) return;
  const fs::path out = fs::temp_directory_path() / "embody_bench_database.embodydb";
  DatabaseOptions options;
  options.subjects = 100;
  options.poses = 38;
  DatabaseReport report;
  for (auto _ : state) report = buildDatabase(*data(), options, out);
  state.counters["population_s"] = report.population_seconds;
  state.counters["meshes_s"] = report.meshes_seconds;
  state.counters["MB"] = fs::file_size(out) / 1e6;
  fs::remove(out);
}
BENCHMARK(BM_Database100x37)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
