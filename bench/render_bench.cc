// The synthetic camera's cost: a 640 x 480 frame of a ~30k-triangle sphere filling about
// half the image, plain, flat-shaded, textured, textured with sensor noise; and a
// textured 27k-triangle sphere covering as much of the frame as a whole body would.
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>

#include "synth/render.h"
#include "tests/support/primitives.h"

namespace embody {
namespace {

struct SphereScene {
  Mesh sphere;
  PinholeCamera camera = PinholeCamera::fromFocal(640, 480, 620);
  Eigen::MatrixX2f uvs;
  cv::Mat texture = cv::Mat(1024, 1024, CV_8UC3);
  cv::Mat background = cv::Mat(480, 640, CV_8UC3);
  SphereScene(int frequency, double distance_m)
      : sphere(icosphere(frequency, 1.0, {0, 0, distance_m})) {
    cv::randu(texture, 0, 256);
    cv::randu(background, 0, 256);
    uvs.resize(3 * sphere.triangles.rows(), 2);
    for (int f = 0; f < sphere.triangles.rows(); ++f)
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d p = sphere.vertices.row(sphere.triangles(f, k));
        uvs.row(3 * f + k) << float(0.5 + 0.45 * p.x()), float(0.5 - 0.45 * p.y());
      }
  }
  RenderLayer layer(bool textured) const {
    RenderLayer layer;
    layer.vertices = &sphere.vertices;
    layer.triangles = &sphere.triangles;
    if (textured) {
      layer.corner_uvs = &uvs;
      layer.texture = &texture;
    }
    return layer;
  }
};

// Radius 1 m at 3 m, f = 620 px: a disc of ~219 px radius, ~49 % of the frame; 30420 faces.
const SphereScene& halfFrameScene() {
  static const SphereScene scene(39, 3.0);
  return scene;
}
// About a body's load: 27380 faces covering ~19 % of the frame (a person 3.5 m away).
const SphereScene& bodySizedScene() {
  static const SphereScene scene(37, 4.6);
  return scene;
}

void renderSphere(benchmark::State& state, const SphereScene& scene, bool textured,
                  double noise_sigma, Shading shading) {
  const RenderLayer layer = scene.layer(textured);
  RenderOptions options;
  options.noise_sigma = noise_sigma;
  options.shading = shading;
  Renderer renderer;
  RenderOutput out;
  for (auto _ : state) {
    renderer.render(scene.camera, {&layer, 1}, scene.background, options, out);
    benchmark::DoNotOptimize(out.image.data);
    benchmark::ClobberMemory();
  }
  state.counters["triangles"] = static_cast<double>(scene.sphere.triangles.rows());
  state.counters["covered_px"] = cv::countNonZero(out.mask);
  state.counters["fragments"] = static_cast<double>(out.stats.fragments);
  state.counters["fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_RenderSphere(benchmark::State& state) {
  renderSphere(state, halfFrameScene(), false, 0.0, Shading::kSmooth);
}
void BM_RenderSphereFlat(benchmark::State& state) {
  renderSphere(state, halfFrameScene(), false, 0.0, Shading::kFlat);
}
void BM_RenderSphereTextured(benchmark::State& state) {
  renderSphere(state, halfFrameScene(), true, 0.0, Shading::kSmooth);
}
void BM_RenderSphereTexturedNoisy(benchmark::State& state) {
  renderSphere(state, halfFrameScene(), true, 3.0, Shading::kSmooth);
}
void BM_RenderBodySizedSphereTextured(benchmark::State& state) {
  renderSphere(state, bodySizedScene(), true, 0.0, Shading::kSmooth);
}
BENCHMARK(BM_RenderSphere)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RenderSphereFlat)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RenderSphereTextured)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RenderSphereTexturedNoisy)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RenderBodySizedSphereTextured)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace embody

BENCHMARK_MAIN();
