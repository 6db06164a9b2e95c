// The person segmentation (tracker/person_segmentation.h) as the fitter uses it (Hasler et
// al., CVPR 2010, Sec. 4.2): a body of the default model in clothes of two colours, rendered
// by the synthetic camera (synth/render.h) over the procedural room (synth/sequence.h), and
// the footprint of a fit that is off (mean shape, a few centimetres aside) rendered by
// tracker/model_silhouette.h. Skipped without the default model (scripts/setup.sh).
#include "tracker/person_segmentation.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <iostream>

#include "synth/default_models.h"
#include "synth/fit_scene.h"
#include "synth/render.h"
#include "synth/sequence.h"
#include "tests/support/default_model.h"
#include "tracker/image_camera.h"
#include "tracker/model_silhouette.h"

namespace embody {
namespace {

struct DressedScene {
  cv::Mat image, truth;  // the person as rendered, coat included
  cv::Mat footprint;     // the off fit's model footprint
  double footprint_iou = 0;
};

// The body's triangles split by height into a shirt (above the hips, arms included) and
// trousers; with `coat_m` > 0 the shirt's surface is pushed out along the normals by that
// much and reaches down to the knees: loose clothes the model's footprint does not have.
DressedScene dressedScene(const BilinearModel& model, double coat_m, uint64_t seed) {
  FitSceneOptions scene_options;
  scene_options.yaw_rad = 0.3;
  scene_options.seed = seed;
  const FitScene scene = renderFitScene(model, scene_options);
  const ImageCamera camera = ImageCamera::perspective(scene.camera);
  const Triangles& triangles = model.triangles();
  const Eigen::VectorXd height = scene.mesh.col(1);  // world y: up
  const double low = height.minCoeff(), high = height.maxCoeff();
  const double hips = low + 0.5 * (high - low), knees = low + 0.28 * (high - low);
  ModelSilhouette silhouette;
  silhouette.compute(scene.mesh, triangles, camera);
  Vertices coat = scene.mesh + coat_m * silhouette.vertexNormals();
  Triangles shirt(triangles.rows(), 3), trousers(triangles.rows(), 3);
  int shirt_count = 0, trousers_count = 0;
  for (Eigen::Index f = 0; f < triangles.rows(); ++f) {
    double y = 0;
    for (int k = 0; k < 3; ++k) y += height(triangles(f, k)) / 3;
    if (y > (coat_m > 0 ? knees : hips)) {
      shirt.row(shirt_count++) = triangles.row(f);
    } else {
      trousers.row(trousers_count++) = triangles.row(f);
    }
  }
  shirt.conservativeResize(shirt_count, 3);
  trousers.conservativeResize(trousers_count, 3);
  RenderLayer top, bottom;
  top.vertices = coat_m > 0 ? &coat : &scene.mesh;
  top.triangles = &shirt;
  top.colour_bgr = {60, 120, 200};
  bottom.vertices = &scene.mesh;
  bottom.triangles = &trousers;
  bottom.colour_bgr = {140, 90, 50};
  const RenderLayer layers[] = {top, bottom};
  RenderOptions render_options;
  render_options.noise_sigma = 3;
  render_options.noise_seed = seed;
  Renderer renderer;
  RenderOutput out;
  renderer.render(scene.camera, layers, proceduralBackground(640, 480, seed + 10), render_options,
                  out);

  // The fit: the mean shape in the true pose, 3 cm to the side and 2 cm up.
  BilinearModel::Workspace workspace;
  Vertices fitted;
  Eigen::Isometry3d world_from_body = Eigen::Isometry3d::Identity();
  world_from_body.linear() =
      Eigen::AngleAxisd(scene_options.yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  model.synthesize(model.meanShape(), scene.y, world_from_body, workspace, fitted);
  fitted.rowwise() +=
      (scene.mesh.colwise().mean() - fitted.colwise().mean() + Eigen::RowVector3d(0.03, 0.02, 0));
  DressedScene result;
  result.image = out.image;
  result.truth = out.mask;
  renderModelMask(fitted, triangles, camera, {}, result.footprint);
  result.footprint_iou = silhouetteIoU(result.footprint, result.truth);
  return result;
}

TEST(PersonSegmentationOnRenders, RecoversTheRenderedBodyFromAnOffFit) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  for (uint64_t seed : {3u, 4u}) {
    SCOPED_TRACE(seed);
    const DressedScene scene = dressedScene(*loadedDefaultModel(), 0.0, seed);
    PersonSegmenter segmenter;
    cv::Mat mask;
    segmenter.segment(scene.image, scene.footprint, {}, mask);  // warm-up: buffers sized
    const auto t0 = std::chrono::steady_clock::now();
    segmenter.segment(scene.image, scene.footprint, {}, mask);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    const double iou = silhouetteIoU(mask, scene.truth);
    std::cout << "seed " << seed << ": IoU " << iou << " (footprint " << scene.footprint_iou
              << "), " << ms << " ms\n";
    EXPECT_GT(iou, scene.footprint_iou);
    EXPECT_GT(iou, 0.93);
  }
}

TEST(PersonSegmentationOnRenders, RecoversLooseClothesBeyondTheModel) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const DressedScene scene = dressedScene(*loadedDefaultModel(), 0.04, 5);
  PersonSegmenter segmenter;
  cv::Mat mask;
  segmenter.segment(scene.image, scene.footprint, {}, mask);
  cv::Mat beyond, found;
  cv::bitwise_and(scene.truth, ~scene.footprint, beyond);
  cv::bitwise_and(beyond, mask, found);
  const int beyond_px = cv::countNonZero(beyond);
  ASSERT_GT(beyond_px, 3000);
  const double recovered = static_cast<double>(cv::countNonZero(found)) / beyond_px;
  const double iou = silhouetteIoU(mask, scene.truth);
  std::cout << "coat: " << 100 * recovered << " % of the " << beyond_px
            << " px beyond the footprint found, IoU " << iou << " (footprint "
            << scene.footprint_iou << ")\n";
  EXPECT_GT(recovered, 0.8);
  EXPECT_GT(iou, scene.footprint_iou + 0.05);
  EXPECT_GT(iou, 0.9);
}

}  // namespace
}  // namespace embody
