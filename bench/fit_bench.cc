// The image fit (tracker/image_fit.h) on bodies of the default model rendered at 640x480
// (synth/fit_scene.h): one image, and four images of one person sharing its shape, with
// and without the refinement in the model's coefficients; and that refinement's parts,
// the model's vertex Jacobian and one step. Needs the default model (scripts/setup.sh);
// without it the benchmarks say so and stop.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "synth/default_models.h"
#include "synth/fit_scene.h"
#include "tracker/image_fit.h"
#include "tracker/model_refinement.h"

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
  ImageFitOptions options;
  if (state.range(1) >= 0) options.refinement_steps = static_cast<int>(state.range(1));
  ImageFitResult result;
  for (auto _ : state) {
    result = fitter.fit(images, options);
    benchmark::DoNotOptimize(result.x.x.data());
  }
  state.counters["iterations"] = static_cast<double>(result.iterations.size());
  state.counters["iou"] = result.iterations.back().iou;
}
// Second argument: the refinement's steps (-1: the default).
BENCHMARK(BM_FitImages)
    ->ArgsProduct({{1, 4}, {-1, 0}})
    ->ArgNames({"images", "refinement"})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2);

// The vertex Jacobian of a posed body for 800 vertices (a fit's outline, markers and
// feet): the leading 20 shape components and every part's leading `per_part` pose ones.
void BM_VertexJacobian(benchmark::State& state) {
  if (!loadedDefaultModel()) {
    state.SkipWithError("no default model: run scripts/setup.sh");
    return;
  }
  const BilinearModel& model = *loadedDefaultModel();
  const FitScene scene = renderFitScene(model, {});
  std::vector<int> shape(20), rows;
  for (int c = 0; c < 20; ++c) shape[c] = c;
  for (int v = 0; v < model.vertexCount(); v += 5) rows.push_back(v);
  const std::vector<int> pose = model.leadingPoseComponents(static_cast<int>(state.range(0)));
  BilinearModel::Workspace workspace;
  Eigen::MatrixXd J;
  for (auto _ : state) {
    model.vertexJacobian(scene.x, scene.y, shape, pose, rows, workspace, J);
    benchmark::DoNotOptimize(J.data());
  }
  state.counters["columns"] = static_cast<double>(J.cols());
}
BENCHMARK(BM_VertexJacobian)->Arg(1)->Arg(3)->Arg(6)->Unit(benchmark::kMillisecond);

// One refinement step of one image from a body moved off the truth, the focal length
// free, the pairs and the markers given (the step alone: no ICP).
void BM_RefinementStep(benchmark::State& state) {
  if (!loadedDefaultModel()) {
    state.SkipWithError("no default model: run scripts/setup.sh");
    return;
  }
  const BilinearModel& model = *loadedDefaultModel();
  const FitScene scene = renderFitScene(model, {});
  const ImageCamera camera = ImageCamera::perspective(scene.camera);
  std::vector<ImageMarker> markers;
  std::vector<BodyPoint> points;
  for (const ImageMarker& m : scene.image.markers) {
    BodyPoint point = bodyPoint(model, m.marker);
    if (point.empty()) continue;
    markers.push_back(m);
    points.push_back(std::move(point));
  }
  Silhouette silhouette;
  extractSilhouette(scene.image.mask, {}, silhouette);
  SilhouetteMatcher matcher;
  matcher.setImage(silhouette, camera);
  ModelSilhouette outline;
  outline.compute(scene.mesh, model.triangles(), camera);
  std::vector<SilhouetteCorrespondence> pairs;
  matcher.match(outline.outline(), pairs);
  BilinearModel::Workspace workspace;
  PoseCoefficients y0;
  Eigen::Isometry3d start;
  model.projectPose(scene.mesh, scene.x, workspace, y0, &start);
  start.translation().x() += 0.03;
  ModelRefinementOptions options;
  options.pose_components_per_part = static_cast<int>(state.range(0));
  ModelRefiner refiner(model);
  for (auto _ : state) {
    ShapeCoefficients x = model.meanShape();
    PoseCoefficients y = y0;
    Eigen::Isometry3d world_from_body = start;
    ImageCamera focal_free = camera;
    RefinementImage view;
    view.camera = &focal_free;
    view.refine_focal = true;
    view.markers = &markers;
    view.points = &points;
    view.pairs = &pairs;
    view.y = &y;
    view.world_from_body = &world_from_body;
    std::vector<RefinementImage> views{view};
    benchmark::DoNotOptimize(refiner.step(views, x, options).cost_after);
  }
  state.counters["pairs"] = static_cast<double>(pairs.size());
}
BENCHMARK(BM_RefinementStep)->Arg(1)->Arg(3)->Arg(6)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
