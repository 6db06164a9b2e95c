// The person segmentation (tracker/person_segmentation.h) at 640x480: a body of the default
// model in two-coloured clothes over the procedural room, seeded by the footprint of an off
// fit (mean shape, 3 cm aside). GrabCut on the crop downscaled (each upsampling), on the
// crop at full resolution, and on the whole image (what the crop saves). Needs the default
// model (scripts/setup.sh); without it the benchmarks say so and stop.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "synth/default_models.h"
#include "synth/fit_scene.h"
#include "synth/render.h"
#include "synth/sequence.h"
#include "tracker/image_camera.h"
#include "tracker/model_silhouette.h"
#include "tracker/person_segmentation.h"

namespace {

using namespace embody;

struct Scene {
  cv::Mat image, truth, footprint;
};

const Scene& scene() {
  static const Scene s = [] {
    const BilinearModel& model = *loadedDefaultModel();
    FitSceneOptions options;
    options.yaw_rad = 0.3;
    options.seed = 3;
    const FitScene fit = renderFitScene(model, options);
    const Triangles& triangles = model.triangles();
    const double low = fit.mesh.col(1).minCoeff(), high = fit.mesh.col(1).maxCoeff();
    Triangles shirt(triangles.rows(), 3), trousers(triangles.rows(), 3);
    int n_shirt = 0, n_trousers = 0;
    for (Eigen::Index f = 0; f < triangles.rows(); ++f) {
      const double y = (fit.mesh(triangles(f, 0), 1) + fit.mesh(triangles(f, 1), 1) +
                        fit.mesh(triangles(f, 2), 1)) /
                       3;
      if (y > low + 0.5 * (high - low)) {
        shirt.row(n_shirt++) = triangles.row(f);
      } else {
        trousers.row(n_trousers++) = triangles.row(f);
      }
    }
    shirt.conservativeResize(n_shirt, 3);
    trousers.conservativeResize(n_trousers, 3);
    RenderLayer top, bottom;
    top.vertices = bottom.vertices = &fit.mesh;
    top.triangles = &shirt;
    top.colour_bgr = {60, 120, 200};
    bottom.triangles = &trousers;
    bottom.colour_bgr = {140, 90, 50};
    const RenderLayer layers[] = {top, bottom};
    RenderOptions render_options;
    render_options.noise_sigma = 3;
    Renderer renderer;
    RenderOutput out;
    renderer.render(fit.camera, layers, proceduralBackground(640, 480, 13), render_options, out);
    BilinearModel::Workspace workspace;
    Vertices fitted;
    Eigen::Isometry3d world_from_body = Eigen::Isometry3d::Identity();
    world_from_body.linear() =
        Eigen::AngleAxisd(options.yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
    model.synthesize(model.meanShape(), fit.y, world_from_body, workspace, fitted);
    fitted.rowwise() +=
        fit.mesh.colwise().mean() - fitted.colwise().mean() + Eigen::RowVector3d(0.03, 0.02, 0);
    Scene result;
    result.image = out.image;
    result.truth = out.mask;
    renderModelMask(fitted, triangles, ImageCamera::perspective(fit.camera), {}, result.footprint);
    return result;
  }();
  return s;
}

// range(0): GrabCut's work size (0 = full resolution); range(1): its iterations; range(2):
// the upsampling (0 threshold, 1 GrabCut in a band, 2 local colour); range(3):
// 1 = the whole image instead of the crop.
void BM_SegmentPerson(benchmark::State& state) {
  if (!loadedDefaultModel()) {
    state.SkipWithError("no default model: run scripts/setup.sh");
    return;
  }
  const Scene& s = scene();
  PersonSegmentationOptions options;
  options.work_size_px = static_cast<int>(state.range(0));
  options.iterations = static_cast<int>(state.range(1));
  options.upsampling = static_cast<SegmentationUpsampling>(state.range(2));
  if (state.range(3)) options.context_margin = 10;  // the crop grows to the whole image
  PersonSegmenter segmenter;
  cv::Mat mask;
  for (auto _ : state) {
    segmenter.segment(s.image, s.footprint, options, mask);
    benchmark::DoNotOptimize(mask.data);
  }
  state.counters["iou"] = silhouetteIoU(mask, s.truth);
  state.counters["footprint_iou"] = silhouetteIoU(s.footprint, s.truth);
  state.counters["scale"] = segmenter.stats().scale;
  state.counters["crop_px"] = segmenter.stats().crop.area();
}
BENCHMARK(BM_SegmentPerson)
    ->ArgNames({"work", "iterations", "upsampling", "whole"})
    ->Args({200, 2, 2, 0})  // the defaults
    ->Args({200, 2, 1, 0})
    ->Args({200, 2, 0, 0})
    ->Args({200, 3, 2, 0})
    ->Args({160, 2, 2, 0})
    ->Args({240, 2, 2, 0})
    ->Args({0, 2, 0, 0})  // the crop at full resolution
    ->Args({0, 2, 0, 1})  // the whole image at full resolution
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
