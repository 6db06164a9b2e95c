// The image fit (tracker/image_fit.h) on bodies of the default model rendered at 640x480
// (synth/fit_scene.h): one image, and four images of one person sharing its shape. Needs
// the default model (scripts/setup.sh); without it the benchmarks say so and stop.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "synth/default_models.h"
#include "synth/fit_scene.h"
#include "tracker/image_fit.h"

namespace {

using namespace embody;

std::vector<FitImage> views(const BilinearModel& model, int count) {
  std::vector<FitImage> images;
  for (int i = 0; i < count; ++i) {
    FitSceneOptions options;
    options.seed = 7;  // one person: the shape comes from the seed's first draws
    options.yaw_rad = -0.6 + 0.4 * i;
    images.push_back(renderFitScene(model, options).image);
  }
  return images;
}

void BM_FitImages(benchmark::State& state) {
  if (!loadedDefaultModel()) {
    state.SkipWithError("no default model: run scripts/setup.sh");
    return;
  }
  const std::vector<FitImage> images =
      views(*loadedDefaultModel(), static_cast<int>(state.range(0)));
  ImageFitter fitter(*loadedDefaultModel());
  ImageFitResult result;
  for (auto _ : state) {
    result = fitter.fit(images);
    benchmark::DoNotOptimize(result.x.x.data());
  }
  state.counters["iterations"] = static_cast<double>(result.iterations.size());
  state.counters["iou"] = result.iterations.back().iou;
}
BENCHMARK(BM_FitImages)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->Iterations(2);

}  // namespace

BENCHMARK_MAIN();
