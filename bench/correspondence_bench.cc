// The fitter's per-frame silhouette work at 640x480: rendering the model's footprint, the
// rim / outline vertices, and the ICP correspondences with the image silhouette. The mesh
// is a geodesic sphere of 4002 vertices / 8000 triangles (the size of the tracking mesh)
// imaged 360 px across; the image silhouette is the same sphere's, 6 px to the right.
#include <benchmark/benchmark.h>

#include <opencv2/imgproc.hpp>

#include "tests/support/primitives.h"
#include "tracker/model_silhouette.h"
#include "tracker/silhouette.h"
#include "tracker/silhouette_correspondences.h"

namespace {

using embody::ImageCamera;

ImageCamera camera(bool perspective) {
  if (perspective) {
    return ImageCamera::perspective(embody::PinholeCamera::fromFocal(640, 480, 1000.0));
  }
  return ImageCamera::orthographic(640, 480, Eigen::Matrix3d::Identity(), 360.0, {320.0, 240.0});
}

// 0.5 m sphere: orthographic 180 px radius; perspective at 2.8 m, about 180 px too.
embody::Mesh sphere() { return embody::icosphere(20, 0.5, Eigen::Vector3d(0, 0, 2.8)); }

embody::Silhouette imageSilhouette() {
  cv::Mat mask = cv::Mat::zeros(480, 640, CV_8UC1);
  cv::circle(mask, {326, 240}, 180, 255, cv::FILLED);
  embody::Silhouette silhouette;
  embody::extractSilhouette(mask, {}, silhouette);
  return silhouette;
}

void BM_RenderModelMask(benchmark::State& state) {
  const embody::Mesh mesh = sphere();
  const ImageCamera cam = camera(state.range(1) != 0);
  embody::ModelSilhouetteOptions options;
  options.mask_downscale = static_cast<int>(state.range(0));
  options.front_faces_only = state.range(2) != 0;
  cv::Mat mask;
  for (auto _ : state) {
    embody::renderModelMask(mesh.vertices, mesh.triangles, cam, options, mask);
    benchmark::DoNotOptimize(mask.data);
  }
  state.counters["mask_px"] = cv::countNonZero(mask);
}
BENCHMARK(BM_RenderModelMask)
    ->ArgNames({"downscale", "perspective", "front_only"})
    ->Args({1, 0, 0})
    ->Args({2, 0, 0})
    ->Args({1, 1, 0})
    ->Args({1, 0, 1})
    ->Args({2, 0, 1})
    ->Unit(benchmark::kMicrosecond);

// Render + facing + vertex normals + rim + outline test + 2-D normals.
void BM_ModelSilhouette(benchmark::State& state) {
  const embody::Mesh mesh = sphere();
  const ImageCamera cam = camera(state.range(1) != 0);
  embody::ModelSilhouetteOptions options;
  options.mask_downscale = static_cast<int>(state.range(0));
  embody::ModelSilhouette model;
  for (auto _ : state) {
    model.compute(mesh.vertices, mesh.triangles, cam, options);
    benchmark::DoNotOptimize(model.outline().data());
  }
  state.counters["rim"] = model.rimVertexCount();
  state.counters["outline"] = static_cast<double>(model.outline().size());
}
BENCHMARK(BM_ModelSilhouette)
    ->ArgNames({"downscale", "perspective"})
    ->Args({1, 0})
    ->Args({2, 0})
    ->Args({1, 1})
    ->Unit(benchmark::kMicrosecond);

// Indexing the image silhouette: once per image.
void BM_SetImage(benchmark::State& state) {
  const embody::Silhouette image = imageSilhouette();
  const ImageCamera cam = camera(false);
  cv::Mat valid;
  if (state.range(0)) {
    valid = cv::Mat::zeros(480, 640, CV_8UC1);
    valid.rowRange(0, 360).setTo(255);
  }
  embody::SilhouetteMatcher matcher;
  for (auto _ : state) {
    matcher.setImage(image, cam, valid);
    benchmark::DoNotOptimize(matcher.keptImagePoints().data());
  }
  state.counters["image_points"] = static_cast<double>(image.points_px.size());
  state.counters["kept"] = static_cast<double>(matcher.keptImagePoints().size());
}
BENCHMARK(BM_SetImage)->ArgName("valid_region")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// Forward (+ reverse) nearest compatible partners: once per ICP iteration.
void BM_Match(benchmark::State& state) {
  const embody::Mesh mesh = sphere();
  const ImageCamera cam = camera(false);
  embody::ModelSilhouette model;
  model.compute(mesh.vertices, mesh.triangles, cam);
  embody::CorrespondenceOptions options;
  options.reverse = state.range(0) != 0;
  embody::SilhouetteMatcher matcher;
  matcher.setImage(imageSilhouette(), cam, {}, options);
  std::vector<embody::SilhouetteCorrespondence> pairs;
  for (auto _ : state) {
    matcher.match(model.outline(), pairs);
    benchmark::DoNotOptimize(pairs.data());
  }
  state.counters["pairs"] = static_cast<double>(pairs.size());
}
BENCHMARK(BM_Match)->ArgName("reverse")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

// One frame: model silhouette, index the image, match, and Eq. 8's planes.
void BM_Frame(benchmark::State& state) {
  const embody::Mesh mesh = sphere();
  const ImageCamera cam = camera(state.range(0) != 0);
  const embody::Silhouette image = imageSilhouette();
  embody::ModelSilhouette model;
  embody::SilhouetteMatcher matcher;
  std::vector<embody::SilhouetteCorrespondence> pairs;
  std::vector<embody::SilhouettePlane> planes;
  for (auto _ : state) {
    model.compute(mesh.vertices, mesh.triangles, cam);
    matcher.setImage(image, cam);
    matcher.match(model.outline(), pairs);
    planes.clear();
    for (const auto& p : pairs) {
      planes.push_back(embody::silhouettePlane(cam, p, mesh.vertices.row(p.vertex)));
    }
    benchmark::DoNotOptimize(planes.data());
  }
  state.counters["pairs"] = static_cast<double>(pairs.size());
}
BENCHMARK(BM_Frame)->ArgName("perspective")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
