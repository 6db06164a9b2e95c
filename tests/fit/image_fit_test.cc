// The image fit (tracker/image_fit.h) on bodies of the default model, rendered by the
// synthetic camera (synth/render.h, an independent rasteriser) with exact ground truth.
#include "tracker/image_fit.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "synth/default_models.h"
#include "synth/fit_scene.h"
#include "tests/support/data_dirs.h"
#include "tests/support/default_model.h"
#include "tests/support/errors.h"

namespace embody {
namespace {

// The scene of the one-view tests: a body turned 0.2 rad from the camera.
FitScene turnedBody(const BilinearModel& model) {
  FitSceneOptions options;
  options.yaw_rad = 0.2;
  options.seed = 3;
  return renderFitScene(model, options);
}

Vertices restMesh(const BilinearModel& model, const ShapeCoefficients& x) {
  BilinearModel::Workspace workspace;
  Vertices rest;
  model.synthesize(x, model.restPose(), workspace, rest);
  return rest;
}

TEST(ImageFitTest, FitsARenderedBodyFromOneView) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  const FitScene scene = turnedBody(model);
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
  const Vertices true_rest = restMesh(model, scene.x);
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
  // What is reported is the best-scoring perspective iteration.
  ASSERT_GE(result.kept_iteration, 0);
  ASSERT_LT(result.kept_iteration, static_cast<int>(result.iterations.size()));
  const ImageFitIteration& kept = result.iterations[result.kept_iteration];
  EXPECT_TRUE(kept.perspective);
  EXPECT_FALSE(kept.refinement);
  for (const ImageFitIteration& it : result.iterations) {
    if (it.perspective && !it.refinement) {
      EXPECT_LE(it.score, kept.score);
    }
  }
  // The refinement starts from it and ends where the fit is reported.
  ASSERT_GE(result.refined_steps, 1);
  ASSERT_TRUE(result.iterations.back().refinement);
  EXPECT_DOUBLE_EQ(fitted.iou, result.iterations.back().iou);
  EXPECT_GT(fitted.iou, kept.iou - 0.01);
}

// With the person's stature given, the size is no longer the prior's: the fitted stature
// is the given one and the rest mesh is right without rescaling.
TEST(ImageFitTest, KnownHeightFixesTheSize) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  const FitScene scene = turnedBody(model);
  const double true_height = model.predictMeasurements(scene.x).height_m;
  ImageFitOptions options;
  options.scale = ScaleReference::kPersonHeight;
  options.person_height_m = true_height;
  ImageFitter fitter(model);
  const ImageFitResult result = fitter.fit({scene.image}, options);
  ASSERT_TRUE(result.measurements);
  EXPECT_EQ(result.scale, ScaleReference::kPersonHeight);
  EXPECT_NEAR(result.measurements->height_m, true_height, 0.01);
  const Vertices true_rest = restMesh(model, scene.x);
  const double rest_mm = 1e3 * (result.rest_mesh - true_rest).rowwise().norm().mean();
  std::cout << "known height: rest mesh " << rest_mm << " mm, weight "
            << result.measurements->weight_kg << " kg (truth "
            << model.predictMeasurements(scene.x).weight_kg << ")\n";
  EXPECT_LT(rest_mm, 10.0);
  EXPECT_GT(result.images[0].iou, 0.9);
  options.person_height_m = 17.5;  // centimetres by mistake
  EXPECT_ERROR_HAS(fitter.fit({scene.image}, options),
                   "person_height_m must be a stature in metres");
  options.scale = ScaleReference::kFloor;
  EXPECT_ERROR_HAS(fitter.fit({scene.image}, options), "needs its floor");
}

// The image's rays and silhouette planes all pass through the camera's centre, so they
// leave the body free to shrink towards it; the linear Laplace deformation does, a little
// each iteration, and the projection reads the smaller body as a smaller or bent one.
// keep_size scales each deformed body back about the centre. With the intrinsics and the stature
// given, the posed body at 4.5 m ends 10 cm too near with it, 14 cm without (the pose still bends
// in depth, which one view does not see).
TEST(ImageFitTest, TheBodyKeepsItsSizeAlongTheRays) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  FitScene scene = turnedBody(model);
  scene.image.K = scene.camera.K;
  ImageFitOptions options;
  options.silhouette_inside_weight = 1;  // a naked body: its silhouette is the body
  options.scale = ScaleReference::kPersonHeight;
  options.person_height_m = model.predictMeasurements(scene.x).height_m;
  auto depth = [](const Vertices& mesh, const Eigen::Isometry3d& cam_from_world) {
    return (cam_from_world * Eigen::Vector3d(mesh.colwise().mean().transpose())).z();
  };
  const double true_depth = depth(scene.mesh, scene.camera.cam_from_world);
  ImageFitter fitter(model);
  double error[2];
  for (const bool keep : {true, false}) {
    options.keep_size = keep;
    const ImageFitResult result = fitter.fit({scene.image}, options);
    const FittedImage& fitted = result.images[0];
    error[keep] = depth(fitted.mesh, fitted.camera.cam_from_world) - true_depth;
    std::cout << "keep_size " << keep << ": depth error " << error[keep] << " m, IoU " << fitted.iou
              << "\n";
  }
  EXPECT_LT(std::abs(error[true]), 0.12);
  EXPECT_LT(std::abs(error[true]), std::abs(error[false]));
}

// The floor fixes the size: with the camera's height above it and its tilt and roll
// given, the body that stands on it has the true stature; with the height alone (the
// tilt estimated from the body) the stature is reported beside it.
TEST(ImageFitTest, TheFloorFixesTheSize) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  FitSceneOptions scene_options;
  scene_options.distance_m = 3.6;
  scene_options.camera_height_m = 1.3;
  scene_options.yaw_rad = 0.35;
  scene_options.seed = 5;
  FitScene scene = renderFitScene(model, scene_options);
  const double true_height = model.predictMeasurements(scene.x).height_m;
  ASSERT_GT(*scene.floor.tilt_rad, 0.02);  // the camera looks down at the body
  ImageFitter fitter(model);
  ImageFitOptions options;
  options.silhouette_inside_weight = 1;  // a naked body: its silhouette is the body
  options.scale = ScaleReference::kFloor;
  scene.image.floor = scene.floor;
  const ImageFitResult on_floor = fitter.fit({scene.image}, options);
  ASSERT_TRUE(on_floor.measurements);
  EXPECT_EQ(on_floor.scale, ScaleReference::kFloor);
  ASSERT_TRUE(on_floor.images[0].floor);
  EXPECT_NEAR(on_floor.images[0].floor_gap_m, 0.0, 0.01);  // it stands on the floor at the end
  std::cout << "floor: height " << on_floor.measurements->height_m << " m (truth " << true_height
            << ")\n";
  // The focal length is weakly determined at this distance and the stature follows it
  // (the horizon's image moves with it, FitEvaluationTest.FloorMetrology...): 7.5 cm
  // measured for this person 6 cm shorter than the mean body, the shape prior (1 since
  // it held the weight of the eval's subjects 1.3-4.3 kg nearer) pulling the stature
  // towards the population's and the focal length following it (4.0 cm at 0.1).
  EXPECT_NEAR(on_floor.measurements->height_m, true_height, 0.09);

  // With the intrinsics given the focal length no longer trades against the size: the
  // body, scaled about its feet to the markers' rays at the first perspective camera,
  // has nearly the true stature (3.3 cm measured; 2.1 with the shape prior at 0.1, 1.6
  // with the start that turned the body to narrow it).
  FitImage calibrated = scene.image;
  calibrated.K = scene.camera.K;
  const ImageFitResult known_camera = fitter.fit({calibrated}, options);
  ASSERT_TRUE(known_camera.measurements);
  std::cout << "floor, intrinsics given: height " << known_camera.measurements->height_m << " m\n";
  EXPECT_NEAR(known_camera.measurements->height_m, true_height, 0.04);
  // The size step is the loop's (the refinement after it takes both to within millimetres).
  ImageFitOptions loop_only = options;
  loop_only.refinement_steps = 0;
  const ImageFitResult sized = fitter.fit({calibrated}, loop_only);
  loop_only.floor_size_steps = 0;
  const ImageFitResult unsized = fitter.fit({calibrated}, loop_only);
  std::cout << "floor, intrinsics given, the loop alone: height " << sized.measurements->height_m
            << " m, without the size steps " << unsized.measurements->height_m << " m\n";
  EXPECT_LT(std::abs(sized.measurements->height_m - true_height),
            std::abs(unsized.measurements->height_m - true_height));

  FloorInCamera height_only = scene.floor;
  height_only.tilt_rad.reset();
  height_only.roll_rad.reset();
  scene.image.floor = height_only;
  options.scale = ScaleReference::kCameraHeight;
  const ImageFitResult on_height = fitter.fit({scene.image}, options);
  ASSERT_TRUE(on_height.measurements);
  ASSERT_TRUE(on_height.images[0].floor && on_height.images[0].floor->tilt_rad);
  const double tilt_error_deg =
      (*on_height.images[0].floor->tilt_rad - *scene.floor.tilt_rad) * 180.0 / M_PI;
  std::cout << "camera height: height " << on_height.measurements->height_m << " m, tilt error "
            << tilt_error_deg << " deg\n";
  // The tilt is barely observable (gravity taken along the body's head-to-ankles line) and
  // a degree of it moves the stature by about 6 % here: what the camera height gives is
  // reported, not relied on.
  EXPECT_LT(std::abs(tilt_error_deg), 3.0);
  EXPECT_NEAR(on_height.measurements->height_m, true_height, 0.12);
}

// The fit ends with the refinement in the model's coefficients (tracker/model_refinement.h),
// the focal length refined with the body: its steps are recorded, and against the loop
// alone the body fits the silhouette better and its rest shape is nearer the truth, with
// the intrinsics known and without them.
TEST(ImageFitTest, TheRefinementInTheModelsCoefficientsImprovesTheLoopsFit) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  FitScene scene = turnedBody(model);
  ImageFitter fitter(model);
  ImageFitOptions options;
  options.silhouette_inside_weight = 1;  // naked bodies
  ImageFitOptions loop_only = options;
  loop_only.refinement_steps = 0;
  auto refinementSteps = [](const ImageFitResult& r) {
    int n = 0;
    for (const ImageFitIteration& it : r.iterations) n += it.refinement;
    return n;
  };
  const Vertices true_rest = restMesh(model, scene.x);
  for (bool calibrated : {false, true}) {
    SCOPED_TRACE(calibrated ? "intrinsics given" : "intrinsics unknown");
    if (calibrated) scene.image.K = scene.camera.K;
    const ImageFitResult refined = fitter.fit({scene.image}, options);
    const ImageFitResult unrefined = fitter.fit({scene.image}, loop_only);
    EXPECT_EQ(refinementSteps(unrefined), 0);
    EXPECT_EQ(unrefined.refined_steps, 0);
    EXPECT_GE(refined.refined_steps, 1);
    EXPECT_GE(refinementSteps(refined), 1);
    EXPECT_LE(refinementSteps(refined), options.refinement_steps);
    const double refined_mm = 1e3 * (refined.rest_mesh - true_rest).rowwise().norm().mean();
    const double unrefined_mm = 1e3 * (unrefined.rest_mesh - true_rest).rowwise().norm().mean();
    const double focal_error = refined.images[0].camera.K(0, 0) / scene.camera.K(0, 0) - 1;
    std::cout << (calibrated ? "intrinsics given" : "intrinsics unknown") << ": IoU "
              << unrefined.images[0].iou << " -> " << refined.images[0].iou << ", rest mesh "
              << unrefined_mm << " -> " << refined_mm << " mm, focal error " << 100 * focal_error
              << " %, " << unrefined.seconds << " -> " << refined.seconds << " s\n";
    EXPECT_GT(refined.images[0].iou, unrefined.images[0].iou);
    EXPECT_LT(refined_mm, unrefined_mm);
    if (calibrated) {
      EXPECT_DOUBLE_EQ(refined.images[0].camera.K(0, 0), scene.camera.K(0, 0));
    }
  }
}

// Near with a wide lens, one image: the refinement's weak focal prior
// (ModelRefinementOptions::focal_prior_weight) leaves the focal length near the loop's,
// where a heavier one pulls it towards the 50 mm prior, and with the floor's tilt the
// stature follows it.
TEST(ImageFitTest, ANearWideViewIsNotPulledToThePriorsLens) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  FitSceneOptions scene_options;
  scene_options.focal_35mm = 24;
  scene_options.distance_m = 2.2;
  scene_options.camera_height_m = 1.3;
  scene_options.yaw_rad = 0.3;
  scene_options.seed = 11;
  FitScene scene = renderFitScene(model, scene_options);
  scene.image.floor = scene.floor;
  ImageFitter fitter(model);
  ImageFitOptions options;
  options.silhouette_inside_weight = 1;  // naked
  options.scale = ScaleReference::kFloor;
  const ImageFitResult weak = fitter.fit({scene.image}, options);
  options.refinement.focal_prior_weight = 0.5;
  const ImageFitResult heavy = fitter.fit({scene.image}, options);
  ASSERT_GE(weak.refined_steps, 1);
  ASSERT_GE(heavy.refined_steps, 1);
  const double truth_px = scene.camera.K(0, 0);
  const double truth_m = model.predictMeasurements(scene.x).height_m;
  std::cout << "focal length " << truth_px << " px: weak prior " << weak.images[0].camera.K(0, 0)
            << ", heavy " << heavy.images[0].camera.K(0, 0) << "; stature " << truth_m
            << " m: weak " << weak.measurements->height_m << ", heavy "
            << heavy.measurements->height_m << "\n";
  EXPECT_LT(std::abs(weak.images[0].camera.K(0, 0) - truth_px),
            std::abs(heavy.images[0].camera.K(0, 0) - truth_px));
  EXPECT_LT(std::abs(weak.measurements->height_m - truth_m),
            std::abs(heavy.measurements->height_m - truth_m));
  EXPECT_NEAR(weak.measurements->height_m, truth_m, 0.10);  // 5.5 cm short measured
}

// Without a mask the fit segments the image itself (the markers' fit seeds GrabCut): the
// segmentation it reports covers the person, and the body fits it.
TEST(ImageFitTest, SegmentsAnImageWithoutAMask) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  FitScene scene = turnedBody(model);
  const cv::Mat truth = scene.image.mask.clone();
  scene.image.mask = cv::Mat();
  ImageFitter fitter(model);
  ImageFitOptions options;
  options.silhouette_inside_weight = 1;  // a naked body: its silhouette is the body
  const ImageFitResult result = fitter.fit({scene.image}, options);
  const FittedImage& fitted = result.images[0];
  ASSERT_FALSE(fitted.segmentation.empty());
  const double segmentation_iou = silhouetteIoU(fitted.segmentation, truth);
  cv::Mat footprint;
  renderModelMask(fitted.mesh, model.triangles(), fitted.camera, {}, footprint);
  const double fit_iou = silhouetteIoU(footprint, truth);
  std::cout << "segmentation IoU " << segmentation_iou << ", fitted body IoU " << fit_iou << "\n";
  // On this flat backdrop GrabCut loses part of the body (0.79 measured; the evaluation's
  // auto_segmentation case measures it on real and procedural backdrops), and the fit
  // keeps its best iteration against that mask (0.84 against the true one).
  EXPECT_GT(segmentation_iou, 0.75);
  EXPECT_GT(fit_iou, 0.82);
  ImageFitOptions one_round = options;
  one_round.segmentation_rounds = 0;
  EXPECT_ERROR_HAS(fitter.fit({scene.image}, one_round), "segmentation_rounds must be >= 1");
}

// A real photo (../shared/data/real/ryota.png, its mask, the anchors placed by hand in
// tests/fit/data/ryota_markers.json) of a man in a loose hoodie and tight trousers. The
// paper's symmetric term makes the body cover the person; the default, clothes-aware
// one keeps it inside the clothes.
TEST(ImageFitTest, FitsARealPhoto) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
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
  const BilinearModel& model = *loadedDefaultModel();
  ImageFitter fitter(model);
  ImageFitOptions symmetric;
  symmetric.silhouette_inside_weight = 1;
  const ImageFitResult covering = fitter.fit(input.images, symmetric);
  const ImageFitResult inside = fitter.fit(input.images);
  const cv::Mat& mask = input.images[0].mask;
  cv::Mat footprint;
  renderModelMask(inside.images[0].mesh, model.triangles(), inside.images[0].camera, {}, footprint);
  const double footprint_px = cv::countNonZero(footprint);
  cv::Mat outside = footprint & (mask == 0);
  const double outside_share = cv::countNonZero(outside) / std::max(1.0, footprint_px);
  std::cout << "ryota: symmetric IoU " << covering.images[0].iou << ", markers "
            << covering.iterations[covering.kept_iteration].marker_rms_px << " px, "
            << covering.seconds << " s; clothes-aware IoU " << inside.images[0].iou << ", "
            << 100 * outside_share << " % of the body outside the mask\n";
  EXPECT_GT(covering.images[0].iou, 0.9);
  EXPECT_LT(covering.iterations[covering.kept_iteration].marker_rms_px, 6.0);
  EXPECT_GT(inside.images[0].iou, 0.8);
  EXPECT_LT(outside_share, 0.03);
  EXPECT_LT(inside.iterations[inside.kept_iteration].marker_rms_px, 6.0);
}

TEST(ImageFitTest, BadInputNamesTheImage) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  FitSceneOptions scene_options;
  scene_options.seed = 5;
  const FitScene scene = renderFitScene(model, scene_options);
  ImageFitter fitter(model);
  EXPECT_ERROR_HAS(fitter.fit({}), "no image");
  FitImage few = scene.image;
  few.markers.resize(2);
  EXPECT_ERROR_HAS(fitter.fit({few}), "image 0: 2 markers the model can place");
  FitImage no_mask = scene.image;
  no_mask.mask = cv::Mat();
  const ImageFitResult segmented = fitter.fit({scene.image, no_mask});  // segments image 1
  EXPECT_TRUE(segmented.images[0].segmentation.empty());
  EXPECT_FALSE(segmented.images[1].segmentation.empty());
  FitImage empty = scene.image;
  empty.mask.setTo(0);
  EXPECT_ERROR_HAS(fitter.fit({empty}), "the mask is empty");
  ImageFitOptions bad;
  bad.max_iterations = 0;
  EXPECT_ERROR_HAS(fitter.fit({scene.image}, bad), "max_iterations");
}

}  // namespace
}  // namespace embody
