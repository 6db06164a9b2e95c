// The refinement in the model's coefficients (tracker/model_refinement.h) on bodies of the
// default model rendered by the synthetic camera, under the true camera: from a body
// moved, turned, reshaped and reposed away from the truth, its steps must bring the body
// back onto the image (markers and silhouette) and near the true one, and on the floor.
#include "tracker/model_refinement.h"

#include <gtest/gtest.h>

#include <iostream>

#include "core/error.h"
#include "synth/fit_scene.h"
#include "tests/support/default_model.h"
#include "tests/support/errors.h"
#include "tracker/model_silhouette.h"
#include "tracker/silhouette.h"

namespace embody {
namespace {

struct Refinement {
  ImageCamera camera;
  Silhouette silhouette;
  SilhouetteMatcher matcher;
  ModelSilhouette model_silhouette;
  std::vector<SilhouetteCorrespondence> pairs;
  std::vector<ImageMarker> markers;
  std::vector<BodyPoint> points;
  ShapeCoefficients x;
  PoseCoefficients y;
  Eigen::Isometry3d world_from_body = Eigen::Isometry3d::Identity();
  Vertices mesh;
  double iou = 0;
};

// The body of (x, y, world_from_body), its footprint's pairs and IoU.
void match(const BilinearModel& model, const FitScene& scene, BilinearModel::Workspace& ws,
           Refinement& r) {
  model.synthesize(r.x, r.y, r.world_from_body, ws, r.mesh);
  r.model_silhouette.compute(r.mesh, model.triangles(), r.camera);
  r.matcher.match(r.model_silhouette.outline(), r.pairs);
  r.iou = silhouetteIoU(r.model_silhouette.mask(), scene.image.mask, cv::Mat());
}

double markerRmsPx(const Refinement& r) {
  double sq = 0;
  for (size_t i = 0; i < r.markers.size(); ++i) {
    sq += (r.camera.project(r.points[i].evaluate(r.mesh)) - r.markers[i].pixel).squaredNorm();
  }
  return std::sqrt(sq / r.markers.size());
}

double meanSigned(const Refinement& r) {
  double sum = 0;
  for (const SilhouetteCorrespondence& p : r.pairs) sum += p.signed_distance_px;
  return r.pairs.empty() ? 0.0 : sum / r.pairs.size();
}

TEST(ModelRefinementTest, BringsAMovedAndReshapedBodyBackOntoTheImage) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  FitSceneOptions scene_options;
  scene_options.yaw_rad = 0.3;
  scene_options.camera_height_m = 1.4;
  scene_options.distance_m = 3.5;
  scene_options.seed = 5;
  const FitScene scene = renderFitScene(model, scene_options);
  BilinearModel::Workspace ws;
  Refinement r;
  r.camera = ImageCamera::perspective(scene.camera);
  ASSERT_EQ(extractSilhouette(scene.image.mask, {}, r.silhouette), SilhouetteStatus::kOk);
  r.matcher.setImage(r.silhouette, r.camera);
  for (const ImageMarker& m : scene.image.markers) {
    BodyPoint point = bodyPoint(model, m.marker);
    if (point.empty()) continue;
    r.markers.push_back(m);
    r.points.push_back(std::move(point));
  }
  // The truth's body frame, then a start away from it: 8 cm and 6 degrees off, the mean
  // shape, the leading pose components moved by half their deviation.
  Eigen::Isometry3d truth_from_body;
  PoseCoefficients true_y;
  model.projectPose(scene.mesh, scene.x, ws, true_y, &truth_from_body);
  r.x = model.meanShape();
  r.y = true_y;
  const Eigen::VectorXd& pv = model.poseVariances();
  for (int c : model.leadingPoseComponents(1)) r.y.y(c) += 0.5 * std::sqrt(pv(c));
  r.world_from_body = truth_from_body;
  r.world_from_body.translation() += Eigen::Vector3d(0.05, -0.03, 0.05);
  r.world_from_body.linear() =
      Eigen::AngleAxisd(0.1, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix() *
      truth_from_body.linear();
  match(model, scene, ws, r);
  const double start_mm = 1e3 * (r.mesh - scene.mesh).rowwise().norm().mean();
  const double start_iou = r.iou, start_rms = markerRmsPx(r);
  // The floor under the true soles (the scene's world has y up).
  RefinementImage view;
  view.camera = &r.camera;
  view.markers = &r.markers;
  view.points = &r.points;
  view.pairs = &r.pairs;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  const double floor_y = scene.mesh.col(1).minCoeff();
  view.floor = RefinementImage::Floor{floor_y * up, up};
  view.y = &r.y;
  view.world_from_body = &r.world_from_body;
  std::vector<RefinementImage> views{view};
  ModelRefinementOptions options;
  options.silhouette_inside_weight = 1.0;  // a naked body: the silhouette is the body
  ModelRefiner refiner(model);
  double last_cost = std::numeric_limits<double>::infinity();
  for (int step = 0; step < 20; ++step) {
    const RefinementStep done = refiner.step(views, r.x, options);
    match(model, scene, ws, r);
    std::cout << "step " << step << ": cost " << done.cost_before << " -> " << done.cost_after
              << ", tries " << done.tries << ", IoU " << r.iou << ", markers " << markerRmsPx(r)
              << " px, vertices " << 1e3 * (r.mesh - scene.mesh).rowwise().norm().mean()
              << " mm, pairs " << r.pairs.size() << " mean signed " << meanSigned(r) << " px\n";
    EXPECT_LE(done.cost_after, done.cost_before);
    last_cost = done.cost_after;
  }
  const double end_mm = 1e3 * (r.mesh - scene.mesh).rowwise().norm().mean();
  std::cout << "start: IoU " << start_iou << ", markers " << start_rms << " px, vertices "
            << start_mm << " mm\n";
  EXPECT_TRUE(std::isfinite(last_cost));
  EXPECT_GT(r.iou, 0.96);
  EXPECT_GT(r.iou, start_iou + 0.05);
  EXPECT_LT(markerRmsPx(r), 4.0);
  EXPECT_LT(end_mm, 0.25 * start_mm);
  // The soles on the floor.
  double lowest = std::numeric_limits<double>::infinity();
  for (Eigen::Index v = 0; v < r.mesh.rows(); ++v) {
    lowest = std::min(lowest, r.mesh(v, 1) - floor_y);
  }
  EXPECT_NEAR(lowest, 0.0, 0.02);
}

TEST(ModelRefinementTest, BadInputIsRejected) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  ModelRefiner refiner(model);
  ShapeCoefficients x = model.meanShape();
  std::vector<RefinementImage> views(1);
  EXPECT_ERROR_HAS(refiner.step(views, x, {}), "image 0 lacks");
  ModelRefinementOptions bad;
  bad.marker_sigma_px = 0;
  EXPECT_ERROR_HAS(refiner.step(views, x, bad), "marker_sigma_px");
}

}  // namespace
}  // namespace embody
