// The image fit (tracker/image_fit.h) on bodies of the default model, rendered by the
// synthetic camera (synth/render.h, an independent rasteriser) with exact ground truth.
#include "tracker/image_fit.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/random.h"
#include "synth/default_models.h"
#include "synth/render.h"
#include "tests/support/data_dirs.h"
#include "tests/support/errors.h"

namespace embody {
namespace {

const BilinearModel* defaultModel() {
  static const BilinearModel* model = [] {
    return std::filesystem::exists(defaultModelPath())
               ? new BilinearModel(BilinearModel::load(defaultModelPath()))
               : nullptr;
  }();
  return model;
}

#define REQUIRE_DEFAULT_MODEL()                                  \
  if (!defaultModel()) {                                         \
    GTEST_SKIP() << "no default model at " << defaultModelPath() \
                 << ": scripts/setup.sh builds it";              \
  }

struct Scene {
  ShapeCoefficients x;
  PoseCoefficients y;
  Vertices mesh;  // world
  PinholeCamera camera;
  FitImage image;
};

// A person of random shape (within the prior) in the rest pose, seen frontally through a
// 50 mm lens from 4.5 m, yawed by `yaw_rad`; markers are the anchors' true projections
// plus `noise_px` of noise.
Scene makeScene(const BilinearModel& model, uint64_t seed, double yaw_rad, double noise_px) {
  Random random(seed);
  Scene scene;
  scene.x = model.meanShape();
  for (int c = 0; c < std::min(8, static_cast<int>(scene.x.x.size())); ++c) {
    scene.x.x(c) = 0.6 * random.normal() * std::sqrt(model.shapeVariances()(c));
  }
  scene.y = model.restPose();
  BilinearModel::Workspace ws;
  Eigen::Isometry3d world_from_body = Eigen::Isometry3d::Identity();
  world_from_body.linear() =
      Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  model.synthesize(scene.x, scene.y, world_from_body, ws, scene.mesh);
  scene.camera = PinholeCamera::fromFocal(640, 480, 50.0 / 36.0 * 640);
  const Eigen::Vector3d centre = scene.mesh.colwise().mean().transpose();
  scene.camera.lookAt(centre + Eigen::Vector3d(0, 0, 4.5), centre);
  Renderer renderer;
  RenderOutput out;
  RenderLayer layer;
  layer.vertices = &scene.mesh;
  layer.triangles = &model.triangles();
  renderer.render(scene.camera, std::span<const RenderLayer>(&layer, 1), cv::Mat(), RenderOptions(),
                  out);
  scene.image.image = out.image;
  scene.image.mask = out.mask;
  for (Marker marker : {Marker::kHeadTop, Marker::kLeftHand, Marker::kRightHand, Marker::kLeftFoot,
                        Marker::kRightFoot, Marker::kPelvis}) {
    const Eigen::Vector3d p = bodyPoint(model, marker).evaluate(scene.mesh);
    const Eigen::Vector2d noise(random.normal(), random.normal());
    scene.image.markers.push_back({marker, scene.camera.project(p) + noise_px * noise, 1.0});
  }
  return scene;
}

TEST(ImageFitTest, FitsARenderedBodyFromOneView) {
  REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *defaultModel();
  const Scene scene = makeScene(model, 3, 0.2, 2.0);
  ImageFitter fitter(model);
  ImageFitOptions options;
  const ImageFitResult result = fitter.fit({scene.image}, options);
  ASSERT_EQ(result.images.size(), 1u);
  for (const ImageFitIteration& it : result.iterations) {
    std::cout << "iteration: markers " << it.marker_rms_px << " px, silhouette "
              << it.silhouette_rms_px << " px, IoU " << it.iou << ", change " << it.change_m * 1e3
              << " mm, " << (it.perspective ? "perspective" : "orthographic") << ", " << it.seconds
              << " s\n";
  }
  const FittedImage& fitted = result.images[0];
  std::cout << "focal " << fitted.camera.K(0, 0) << " px (truth " << scene.camera.K(0, 0) << "), "
            << result.seconds << " s\n";
  ASSERT_TRUE(result.measurements);
  // Against the truth: stature from the same regressor on the true shape, and the rest
  // mesh after removing translation (both are mean-centred) and after scaling to the true
  // stature (silhouettes alone leave the size to the model's prior).
  const double true_height = model.predictMeasurements(scene.x).height_m;
  BilinearModel::Workspace ws;
  Vertices true_rest;
  model.synthesize(scene.x, model.restPose(), ws, true_rest);
  const double rest_mm = 1e3 * (result.rest_mesh - true_rest).rowwise().norm().mean();
  const double scale = true_height / result.measurements->height_m;
  const double scaled_mm = 1e3 * (scale * result.rest_mesh - true_rest).rowwise().norm().mean();
  std::cout << "height " << result.measurements->height_m << " m (truth " << true_height
            << "), rest mesh " << rest_mm << " mm, scaled to the true height " << scaled_mm
            << " mm\n";
  EXPECT_LT(scaled_mm, 25.0);
  EXPECT_GT(fitted.iou, 0.85);
  EXPECT_GT(fitted.iou, result.iterations.front().iou - 1e-9);
  EXPECT_LT(result.iterations.back().marker_rms_px, 8.0);
  EXPECT_TRUE(fitted.camera.isPerspective());
  ASSERT_TRUE(result.measurements);
}

// A real photo (../shared/data/real/ryota.png, its mask, the anchors placed by hand in
// tests/fit/data/ryota_markers.json): the fitted body covers the person.
TEST(ImageFitTest, FitsARealPhoto) {
  REQUIRE_DEFAULT_MODEL();
  EMBODY_REQUIRE_SHARED_DATA();
  const std::filesystem::path real = testing::sharedDataDir() / "real";
  const std::filesystem::path fit_file = testing::scratchDir() / "fit.json";
  {
    std::ifstream fixture(std::filesystem::path(EMBODY_FIT_DATA_DIR) / "ryota_markers.json");
    nlohmann::json markers = nlohmann::json::parse(fixture);
    nlohmann::json fit;
    fit["images"] = {{{"image", (real / "ryota.png").string()},
                      {"mask", (real / "ryota_mask.png").string()},
                      {"markers", markers["markers"]}}};
    std::ofstream(fit_file) << fit.dump();
  }
  const FitInput input = readFitInput(fit_file);
  ImageFitter fitter(*defaultModel());
  const ImageFitResult result = fitter.fit(input.images);
  std::cout << "ryota: IoU " << result.images[0].iou << ", markers "
            << result.iterations.back().marker_rms_px << " px, " << result.seconds << " s\n";
  EXPECT_GT(result.images[0].iou, 0.9);
  EXPECT_LT(result.iterations.back().marker_rms_px, 6.0);
}

TEST(ImageFitTest, BadInputNamesTheImage) {
  REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *defaultModel();
  Scene scene = makeScene(model, 5, 0.0, 0.0);
  ImageFitter fitter(model);
  EXPECT_ERROR_HAS(fitter.fit({}), "no image");
  FitImage few = scene.image;
  few.markers.resize(2);
  EXPECT_ERROR_HAS(fitter.fit({few}), "image 0: 2 markers the model can place");
  FitImage no_mask = scene.image;
  no_mask.mask = cv::Mat();
  EXPECT_ERROR_HAS(fitter.fit({scene.image, no_mask}), "image 1: no mask");
  FitImage empty = scene.image;
  empty.mask.setTo(0);
  EXPECT_ERROR_HAS(fitter.fit({empty}), "the mask is empty");
  ImageFitOptions bad;
  bad.max_iterations = 0;
  EXPECT_ERROR_HAS(fitter.fit({scene.image}, bad), "max_iterations");
}

}  // namespace
}  // namespace embody
