#include "tracker/image_camera.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace embody {
namespace {

ImageCamera perspectiveCamera() {
  PinholeCamera pinhole = PinholeCamera::fromFocal(640, 480, 700.0);
  pinhole.K(0, 1) = 0.5;  // a skew, so that the upper triangle is used in full
  pinhole.lookAt({0.4, 1.3, -3.0}, {0.0, 1.0, 0.0});
  return ImageCamera::perspective(pinhole);
}

ImageCamera orthographicCamera() {
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1.0, 0.1).normalized()).toRotationMatrix() *
      Eigen::Vector3d(1, -1, -1).asDiagonal();  // y down, facing -z
  ImageCamera camera = ImageCamera::orthographic(640, 480, R, 180.0, {320.0, 250.0});
  camera.cam_from_world.translation() = Eigen::Vector3d(0.1, -0.2, 4.0);
  return camera;
}

void expectRaysImageToTheirPixel(const ImageCamera& camera) {
  for (const Eigen::Vector2d& pixel :
       {Eigen::Vector2d(10, 20), Eigen::Vector2d(320, 240), Eigen::Vector2d(600, 470)}) {
    const ViewRay ray = camera.ray(pixel);
    EXPECT_NEAR(ray.direction.norm(), 1.0, 1e-12);
    for (double s : {0.5, 2.0, 7.0}) {
      const Eigen::Vector3d point = ray.origin + s * ray.direction;
      EXPECT_LT((camera.project(point) - pixel).norm(), 1e-9) << s;
      // Forward: deeper along the ray is further from the camera.
      EXPECT_GT((camera.cam_from_world * point).z(),
                (camera.cam_from_world * ray.origin).z() - 1e-12);
      EXPECT_GT(ray.direction.dot(camera.viewDirection(point)), 1 - 1e-9);
    }
  }
}

void expectJacobianMatchesDifferences(const ImageCamera& camera) {
  const Eigen::Vector3d point =
      camera.ray({200, 300}).origin + 3.0 * camera.ray({200, 300}).direction;
  const Eigen::Matrix<double, 2, 3> J = camera.projectionJacobian(point);
  const double h = 1e-6;
  for (int c = 0; c < 3; ++c) {
    const Eigen::Vector3d step = h * Eigen::Vector3d::Unit(c);
    const Eigen::Vector2d numeric =
        (camera.project(point + step) - camera.project(point - step)) / (2 * h);
    EXPECT_LT((J.col(c) - numeric).norm(), 1e-4) << c;
  }
}

TEST(ImageCameraTest, PerspectiveRaysAndJacobian) {
  const ImageCamera camera = perspectiveCamera();
  expectRaysImageToTheirPixel(camera);
  expectJacobianMatchesDifferences(camera);
  const Eigen::Vector3d point(0.2, 1.1, 0.3);
  EXPECT_LT((camera.project(point) - camera.pinhole().project(point)).norm(), 1e-12);
  EXPECT_LT((camera.ray({5, 5}).origin - camera.pinhole().center_in_world()).norm(), 1e-12);
}

TEST(ImageCameraTest, OrthographicRaysAreParallelAndScaled) {
  const ImageCamera camera = orthographicCamera();
  expectRaysImageToTheirPixel(camera);
  expectJacobianMatchesDifferences(camera);
  EXPECT_LT((camera.ray({0, 0}).direction - camera.ray({600, 400}).direction).norm(), 1e-12);
  // Two points a metre apart across the optical axis are scale_px_per_m pixels apart.
  const Eigen::Vector3d across = camera.cam_from_world.linear().row(0).transpose();
  EXPECT_NEAR((camera.project(across) - camera.project(Eigen::Vector3d::Zero())).norm(), 180.0,
              1e-9);
  EXPECT_THROW(camera.pinhole(), Error);
}

}  // namespace
}  // namespace embody
