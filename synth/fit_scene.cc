#include "synth/fit_scene.h"

#include <Eigen/Geometry>
#include <cmath>

#include "core/error.h"
#include "core/random.h"
#include "synth/render.h"
#include "tracker/image_fit.h"

namespace embody {

FitScene renderFitScene(const BilinearModel& model, const FitSceneOptions& options,
                        const PoseCoefficients& pose) {
  if (options.width < 16 || options.height < 16 || !(options.focal_35mm > 0) ||
      !(options.distance_m > 0) || !(options.camera_height_m >= 0) || !(options.shape_sd >= 0) ||
      options.shape_components < 0 || !(options.marker_noise_px >= 0)) {
    throw Error("renderFitScene: an option is out of range");
  }
  Random random(options.seed);
  FitScene scene;
  scene.x = model.meanShape();
  const int varied = std::min(options.shape_components, static_cast<int>(scene.x.x.size()));
  for (int c = 0; c < varied; ++c) {
    scene.x.x(c) = options.shape_sd * random.normal() * std::sqrt(model.shapeVariances()(c));
  }
  scene.y = pose.y.size() ? pose : model.restPose();
  BilinearModel::Workspace workspace;
  Eigen::Isometry3d world_from_body = Eigen::Isometry3d::Identity();
  world_from_body.linear() =
      Eigen::AngleAxisd(options.yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  model.synthesize(scene.x, scene.y, world_from_body, workspace, scene.mesh);
  scene.camera = PinholeCamera::fromFocal(options.width, options.height,
                                          options.focal_35mm / 36.0 * options.width);
  const Eigen::Vector3d centre = scene.mesh.colwise().mean().transpose();
  const double floor_y = scene.mesh.col(1).minCoeff();
  Eigen::Vector3d eye = centre + Eigen::Vector3d(0, 0, options.distance_m);
  if (options.camera_height_m > 0) eye.y() = floor_y + options.camera_height_m;
  scene.camera.lookAt(eye, centre);
  const Eigen::Vector3d down = scene.camera.cam_from_world.linear() * -Eigen::Vector3d::UnitY();
  scene.floor.camera_height_m = eye.y() - floor_y;
  scene.floor.tilt_rad = std::asin(down.z());
  scene.floor.roll_rad = std::atan2(down.x(), down.y());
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
    scene.image.markers.push_back(
        {marker, scene.camera.project(p) + options.marker_noise_px * noise, 1.0});
  }
  return scene;
}

}  // namespace embody
