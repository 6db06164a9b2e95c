#include "tracker/camera_calibration.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "tests/support/errors.h"

namespace embody {
namespace {

constexpr int kWidth = 640, kHeight = 480;

// A person-sized box, 0.4 x 1.75 x 0.25 m, feet at y = 0, facing +z.
std::vector<Eigen::Vector3d> bodyPoints(int n, std::mt19937& rng) {
  std::uniform_real_distribution<double> x(-0.2, 0.2), y(0.0, 1.75), z(-0.125, 0.125);
  std::vector<Eigen::Vector3d> points(n);
  for (auto& p : points) p = Eigen::Vector3d(x(rng), y(rng), z(rng));
  return points;
}

// A camera of a 35 mm equivalent focal length `focal_mm` at `distance_m` from the body's
// middle, from a random direction (any azimuth, elevation up to 25 degrees) and with a
// random roll up to 15 degrees.
PinholeCamera randomCamera(double focal_mm, double distance_m, std::mt19937& rng) {
  std::uniform_real_distribution<double> azimuth(-M_PI, M_PI), elevation(-0.44, 0.44),
      roll(-0.26, 0.26), shift(-0.1, 0.1);
  PinholeCamera camera =
      PinholeCamera::fromFocal(kWidth, kHeight, focalPxFrom35mm(focal_mm, kWidth));
  const Eigen::Vector3d target(shift(rng), 0.9 + shift(rng), shift(rng));
  const double a = azimuth(rng), e = elevation(rng);
  const Eigen::Vector3d direction(std::cos(e) * std::sin(a), std::sin(e),
                                  std::cos(e) * std::cos(a));
  camera.lookAt(target + distance_m * direction, target);
  camera.cam_from_world.prerotate(Eigen::AngleAxisd(roll(rng), Eigen::Vector3d::UnitZ()));
  return camera;
}

std::vector<Eigen::Vector2d> project(const PinholeCamera& camera,
                                     const std::vector<Eigen::Vector3d>& points, double noise_px,
                                     std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, noise_px > 0 ? noise_px : 1.0);
  std::vector<Eigen::Vector2d> pixels;
  for (const auto& p : points) {
    Eigen::Vector2d u = camera.project(p);
    if (noise_px > 0) u += Eigen::Vector2d(noise(rng), noise(rng));
    pixels.push_back(u);
  }
  return pixels;
}

// Moves every tenth pixel 20 to 60 px in a random direction (a wrong ICP match).
void addOutliers(std::vector<Eigen::Vector2d>& pixels, std::mt19937& rng) {
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), length(20, 60);
  for (size_t i = 0; i < pixels.size(); i += 10) {
    const double a = angle(rng);
    pixels[i] += length(rng) * Eigen::Vector2d(std::cos(a), std::sin(a));
  }
}

double angleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle();
}

struct CameraError {
  double focal_relative, rotation_deg, centre_m;
};

CameraError errorOf(const ImageCamera& estimate, const PinholeCamera& truth) {
  return {
      std::abs(estimate.K(0, 0) / truth.K(0, 0) - 1),
      angleBetween(estimate.cam_from_world.linear(), truth.cam_from_world.linear()) * 180 / M_PI,
      (estimate.pinhole().center_in_world() - truth.center_in_world()).norm()};
}

PerspectiveFitOptions unconstrained() {
  PerspectiveFitOptions options;
  options.zero_skew = options.square_pixels = options.principal_at_center = false;
  options.huber_px = 0;
  return options;
}

// ---------------------------------------------------------------------------------------
// RQ decomposition.

TEST(CameraCalibrationTest, DecomposeRecoversKRtUpToScaleAndSign) {
  std::mt19937 rng(1);
  for (double factor : {1.0, -1.0, 3.7, -0.02}) {
    PinholeCamera truth = randomCamera(50, 3.0, rng);
    truth.K << 900, 2.5, 310, 0, 870, 250, 0, 0, 1;
    const Eigen::Matrix<double, 3, 4> P = factor * truth.projection();
    Eigen::Matrix3d K;
    Eigen::Isometry3d cam_from_world;
    decomposeProjection(P, K, cam_from_world);
    const Eigen::Matrix3d& R = cam_from_world.linear();
    EXPECT_EQ(K(1, 0), 0);
    EXPECT_EQ(K(2, 0), 0);
    EXPECT_EQ(K(2, 1), 0);
    EXPECT_GT(K(0, 0), 0);
    EXPECT_GT(K(1, 1), 0);
    EXPECT_DOUBLE_EQ(K(2, 2), 1);
    EXPECT_LT((R * R.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(R.determinant(), 1, 1e-12);
    // K [R | t] == P up to a positive scale (the camera keeps the points in front).
    const Eigen::Matrix<double, 3, 4> rebuilt = K * cam_from_world.matrix().topRows<3>();
    const double scale = P.norm() / rebuilt.norm() * (factor < 0 ? -1 : 1);
    EXPECT_LT((scale * rebuilt - P).norm(), 1e-10 * P.norm()) << factor;
    // With a positive diagonal the decomposition is unique: the truth.
    EXPECT_LT((K - truth.K).norm(), 1e-9 * truth.K.norm()) << factor;
    EXPECT_LT(angleBetween(R, truth.cam_from_world.linear()), 1e-12) << factor;
    EXPECT_LT((cam_from_world.translation() - truth.cam_from_world.translation()).norm(), 1e-10);
  }
}

// ---------------------------------------------------------------------------------------
// DLT and the perspective fit.

TEST(CameraCalibrationTest, FullDltIsExactOnNoiseFreeData) {
  std::mt19937 rng(2);
  for (int n : {6, 300}) {
    PinholeCamera truth = randomCamera(35, 2.5, rng);
    truth.K << 560, 3.0, 300, 0, 590, 260, 0, 0, 1;  // skew, non-square, off-centre
    const auto points = bodyPoints(n, rng);
    const auto pixels = project(truth, points, 0, rng);
    const Eigen::Matrix<double, 3, 4> P = solveDlt(points, pixels, {});
    const Eigen::Matrix<double, 3, 4> Ptrue = truth.projection() / truth.projection().norm();
    EXPECT_LT(std::min((P - Ptrue).norm(), (P + Ptrue).norm()), 1e-9) << n;

    const CameraFit fit =
        fitPerspectiveCamera(points, pixels, {}, kWidth, kHeight, unconstrained());
    EXPECT_TRUE(fit.converged);
    EXPECT_LT(fit.rms_px, 1e-6);
    EXPECT_LT((fit.camera.K - truth.K).norm(), 1e-6 * truth.K.norm()) << fit.camera.K;
    EXPECT_LT(angleBetween(fit.camera.cam_from_world.linear(), truth.cam_from_world.linear()),
              1e-6);
    EXPECT_LT((fit.camera.cam_from_world.translation() - truth.cam_from_world.translation()).norm(),
              1e-6);
  }
}

TEST(CameraCalibrationTest, ConstrainedFitRecoversRealCamerasWithoutNoise) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 12; ++trial) {
    const double focal_mm = 24 + (85 - 24) * (trial % 4) / 3.0;
    const double distance_m = 2 + 4 * (trial / 4) / 2.0;
    const PinholeCamera truth = randomCamera(focal_mm, distance_m, rng);
    const auto points = bodyPoints(300, rng);
    const auto pixels = project(truth, points, 0, rng);
    const CameraFit fit = fitPerspectiveCamera(points, pixels, {}, kWidth, kHeight);
    const CameraError error = errorOf(fit.camera, truth);
    EXPECT_TRUE(fit.converged) << trial;
    EXPECT_LT(fit.rms_px, 1e-6) << trial;
    EXPECT_LT(error.focal_relative, 1e-6) << trial << " " << focal_mm << " mm " << distance_m;
    EXPECT_LT(error.rotation_deg, 1e-6) << trial;
    EXPECT_LT(error.centre_m, 1e-6) << trial;
    EXPECT_EQ(fit.camera.K(0, 1), 0);
    EXPECT_EQ(fit.camera.K(0, 0), fit.camera.K(1, 1));
    EXPECT_DOUBLE_EQ(fit.camera.K(0, 2), (kWidth - 1) * 0.5);
    EXPECT_DOUBLE_EQ(fit.camera.K(1, 2), (kHeight - 1) * 0.5);
  }
}

// Noise of 0.5 to 1 px, with or without 10 % outliers (Huber's loss on, by default).
struct NoisyCase {
  double focal_mm, distance_m, noise_px;
  bool outliers;
  double focal_tolerance, rotation_tolerance_deg, centre_tolerance_m;
};

TEST(CameraCalibrationTest, ConstrainedFitWithNoiseAndOutliers) {
  const NoisyCase cases[] = {
      {35, 2.5, 0.5, false, 0.05, 0.5, 0.10}, {35, 2.5, 1.0, false, 0.05, 0.5, 0.10},
      {35, 2.5, 1.0, true, 0.05, 1.0, 0.10},  {24, 2.0, 1.0, true, 0.05, 1.0, 0.10},
      {85, 6.0, 0.5, false, 0.30, 0.5, 1.5},  {50, 4.0, 1.0, true, 0.15, 1.0, 0.6},
  };
  std::mt19937 rng(4);
  for (const NoisyCase& c : cases) {
    double worst_focal = 0, worst_rotation = 0, worst_centre = 0;
    for (int trial = 0; trial < 5; ++trial) {
      const PinholeCamera truth = randomCamera(c.focal_mm, c.distance_m, rng);
      const auto points = bodyPoints(300, rng);
      auto pixels = project(truth, points, c.noise_px, rng);
      if (c.outliers) addOutliers(pixels, rng);
      const CameraFit fit = fitPerspectiveCamera(points, pixels, {}, kWidth, kHeight);
      const CameraError error = errorOf(fit.camera, truth);
      EXPECT_TRUE(fit.converged);
      worst_focal = std::max(worst_focal, error.focal_relative);
      worst_rotation = std::max(worst_rotation, error.rotation_deg);
      worst_centre = std::max(worst_centre, error.centre_m);
    }
    char label[96];
    std::snprintf(label, sizeof(label), "%g mm at %g m, %g px%s", c.focal_mm, c.distance_m,
                  c.noise_px, c.outliers ? " + 10 % outliers" : "");
    std::printf("[          ] %s: focal %.2f %%, rotation %.3f deg, centre %.1f cm\n", label,
                100 * worst_focal, worst_rotation, 100 * worst_centre);
    EXPECT_LT(worst_focal, c.focal_tolerance) << label;
    EXPECT_LT(worst_rotation, c.rotation_tolerance_deg) << label;
    EXPECT_LT(worst_centre, c.centre_tolerance_m) << label;
  }
}

TEST(CameraCalibrationTest, HuberLossResistsOutliersThatLeastSquaresDoesNot) {
  std::mt19937 rng(5);
  double robust_worst = 0, plain_worst = 0;
  for (int trial = 0; trial < 5; ++trial) {
    const PinholeCamera truth = randomCamera(35, 2.5, rng);
    const auto points = bodyPoints(300, rng);
    auto pixels = project(truth, points, 0.5, rng);
    addOutliers(pixels, rng);
    PerspectiveFitOptions plain;
    plain.huber_px = 0;
    robust_worst =
        std::max(robust_worst,
                 errorOf(fitPerspectiveCamera(points, pixels, {}, kWidth, kHeight).camera, truth)
                     .focal_relative);
    plain_worst = std::max(
        plain_worst,
        errorOf(fitPerspectiveCamera(points, pixels, {}, kWidth, kHeight, plain).camera, truth)
            .focal_relative);
  }
  EXPECT_LT(robust_worst, 0.05);
  EXPECT_LT(robust_worst, plain_worst);
}

TEST(CameraCalibrationTest, ZeroWeightsIgnorePoints) {
  std::mt19937 rng(6);
  const PinholeCamera truth = randomCamera(50, 3.0, rng);
  const auto points = bodyPoints(100, rng);
  auto pixels = project(truth, points, 0, rng);
  std::vector<double> weights(points.size(), 2.0);
  for (int i = 0; i < 100; i += 7) {
    pixels[i] += Eigen::Vector2d(80, -50);
    weights[i] = 0;
  }
  const CameraFit fit = fitPerspectiveCamera(points, pixels, weights, kWidth, kHeight);
  EXPECT_LT(fit.rms_px, 1e-6);
  EXPECT_LT(errorOf(fit.camera, truth).focal_relative, 1e-6);
}

TEST(CameraCalibrationTest, KnownIntrinsicsPnPFromDltAndFromOrthographic) {
  std::mt19937 rng(7);
  const PinholeCamera truth = randomCamera(35, 3.0, rng);
  const auto points = bodyPoints(200, rng);
  const auto pixels = project(truth, points, 0, rng);
  PerspectiveFitOptions options;
  options.known_K = truth.K;

  const CameraFit from_dlt = fitPerspectiveCamera(points, pixels, {}, kWidth, kHeight, options);
  EXPECT_EQ(from_dlt.camera.K, truth.K);
  EXPECT_LT(errorOf(from_dlt.camera, truth).rotation_deg, 1e-6);
  EXPECT_LT(errorOf(from_dlt.camera, truth).centre_m, 1e-6);

  // The fitter's path: scaled orthographic start, then perspective at the known focal.
  OrthographicFitOptions ortho_options;
  ortho_options.up_prior = false;  // the random camera may roll
  const CameraFit ortho = fitOrthographicCamera(points, pixels, {}, kWidth, kHeight, ortho_options);
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& p : points) centroid += p / points.size();
  const ImageCamera start = perspectiveFromOrthographic(ortho.camera, centroid, truth.K(0, 0));
  const CameraFit from_ortho = refinePerspectiveCamera(start, points, pixels, {}, options);
  EXPECT_TRUE(from_ortho.converged);
  EXPECT_LT(from_ortho.rms_px, 1e-6);
  EXPECT_LT(errorOf(from_ortho.camera, truth).rotation_deg, 1e-6);
  EXPECT_LT(errorOf(from_ortho.camera, truth).centre_m, 1e-6);

  // And with the focal unknown, the constrained refinement from the same start.
  const ImageCamera long_lens = perspectiveFromOrthographic(ortho.camera, centroid, 2000);
  const CameraFit focal_free = refinePerspectiveCamera(long_lens, points, pixels, {});
  EXPECT_LT(errorOf(focal_free.camera, truth).focal_relative, 1e-6);
  EXPECT_LT(errorOf(focal_free.camera, truth).centre_m, 1e-6);
}

// A known direction (a standing body's vertical, gravity from a known floor) holds the
// camera's pitch and roll where a flat, distant body leaves them loose: starting 20
// degrees pitched, the refinement maps the direction onto the given one.
TEST(CameraCalibrationTest, KnownDirectionFixesPitchAndRoll) {
  std::mt19937 rng(9);
  PinholeCamera truth = PinholeCamera::fromFocal(kWidth, kHeight, focalPxFrom35mm(50, kWidth));
  truth.lookAt({0.3, 1.4, 4.5}, {0, 0.9, 0});
  auto points = bodyPoints(300, rng);
  for (auto& p : points) p.z() *= 0.2;
  const auto pixels = project(truth, points, 1.0, rng);
  const Eigen::Vector3d down_world(0, -1, 0);
  const Eigen::Vector3d down_camera = truth.cam_from_world.linear() * down_world;
  ImageCamera start = ImageCamera::perspective(truth);
  start.cam_from_world.linear() =
      Eigen::AngleAxisd(0.35, Eigen::Vector3d::UnitX()).toRotationMatrix() *
      start.cam_from_world.linear();
  PerspectiveFitOptions options;
  options.known_direction = std::make_pair(down_world, down_camera);
  const CameraFit fit = refinePerspectiveCamera(start, points, pixels, {}, options);
  const Eigen::Vector3d mapped = fit.camera.cam_from_world.linear() * down_world;
  EXPECT_LT(std::acos(std::min(1.0, mapped.dot(down_camera))), 0.01);
  EXPECT_LT(fit.rms_px, 3.0);
  options.known_direction = std::make_pair(Eigen::Vector3d::Zero(), down_camera);
  EXPECT_ERROR_HAS(refinePerspectiveCamera(start, points, pixels, {}, options),
                   "known_direction must be two finite non-zero vectors");
}

// A known camera height above a floor point (the feet): a body of small depth far away
// leaves focal length and distance trading against each other along the view; a mounted
// camera looking down moves up or down along it, so with the height given and the start
// 30 % too far, the refinement puts the camera back near where it was, its focal length
// closer than without the height.
TEST(CameraCalibrationTest, KnownHeightFixesTheDistance) {
  std::mt19937 rng(10);
  PinholeCamera truth = PinholeCamera::fromFocal(kWidth, kHeight, focalPxFrom35mm(50, kWidth));
  truth.lookAt({0.3, 2.2, 4.5}, {0, 0.9, 0});
  auto points = bodyPoints(300, rng);
  for (auto& p : points) p.z() *= 0.05;  // 2 cm deep: the data barely fix the distance
  const auto pixels = project(truth, points, 1.0, rng);
  const Eigen::Vector3d up(0, 1, 0);
  const Eigen::Vector3d floor_point(0, 0, 0);
  const double height = up.dot(truth.center_in_world() - floor_point);
  ImageCamera start = ImageCamera::perspective(truth);
  const Eigen::Vector3d far_centre = 1.3 * truth.center_in_world();
  start.cam_from_world.translation() = -(start.cam_from_world.linear() * far_centre);
  start.K(0, 0) = start.K(1, 1) = 1.3 * truth.K(0, 0);
  PerspectiveFitOptions options;
  options.known_height = PerspectiveFitOptions::KnownHeight{up, floor_point, height};
  const CameraFit fit = refinePerspectiveCamera(start, points, pixels, {}, options);
  const Eigen::Vector3d centre = fit.camera.cam_from_world.inverse().translation();
  EXPECT_NEAR(up.dot(centre - floor_point), height, 0.01);
  const CameraFit loose = refinePerspectiveCamera(start, points, pixels, {});
  std::cout << "centre error " << errorOf(fit.camera, truth).centre_m << " m (without the height "
            << errorOf(loose.camera, truth).centre_m << " m), focal error "
            << errorOf(fit.camera, truth).focal_relative << " ("
            << errorOf(loose.camera, truth).focal_relative << ")\n";
  EXPECT_LT(errorOf(fit.camera, truth).centre_m, 0.1);
  EXPECT_LT(errorOf(fit.camera, truth).focal_relative, 0.02);
  EXPECT_LT(errorOf(fit.camera, truth).focal_relative,
            0.6 * errorOf(loose.camera, truth).focal_relative);
  EXPECT_LT(fit.rms_px, 3.0);
  options.known_height->height_m = std::numeric_limits<double>::quiet_NaN();
  EXPECT_ERROR_HAS(refinePerspectiveCamera(start, points, pixels, {}, options),
                   "known_height must have");
}

TEST(CameraCalibrationTest, ConditioningFallsForAFlatDistantBody) {
  std::mt19937 rng(8);
  const PinholeCamera near = randomCamera(24, 2.0, rng);
  PinholeCamera far = PinholeCamera::fromFocal(kWidth, kHeight, focalPxFrom35mm(85, kWidth));
  far.lookAt({0, 0.9, 6.0}, {0, 0.9, 0});
  auto deep = bodyPoints(300, rng);
  auto flat = deep;
  for (auto& p : flat) p.z() *= 0.1;  // 2.5 cm deep, facing the camera
  const CameraFit good =
      fitPerspectiveCamera(deep, project(near, deep, 0, rng), {}, kWidth, kHeight);
  const CameraFit poor =
      fitPerspectiveCamera(flat, project(far, flat, 0, rng), {}, kWidth, kHeight);
  EXPECT_GT(good.conditioning, 0);
  EXPECT_LE(good.conditioning, 1);
  EXPECT_GT(poor.conditioning, 0);
  EXPECT_LT(poor.conditioning, 0.5 * good.conditioning);
}

TEST(CameraCalibrationTest, PerspectiveFromOrthographicKeepsPixelAndScaleAtTheCentroid) {
  const Eigen::Matrix3d R = Eigen::Vector3d(1, -1, -1).asDiagonal() *
                            Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const ImageCamera ortho = ImageCamera::orthographic(kWidth, kHeight, R, 150.0, {280, 230});
  const Eigen::Vector3d centroid(0.3, 0.9, -0.2);
  const double focal = 1200;
  const ImageCamera camera = perspectiveFromOrthographic(ortho, centroid, focal);
  ASSERT_TRUE(camera.isPerspective());
  EXPECT_LT((camera.project(centroid) - ortho.project(centroid)).norm(), 1e-9);
  EXPECT_NEAR((camera.cam_from_world * centroid).z(), focal / 150.0, 1e-9);
  EXPECT_LT(angleBetween(camera.cam_from_world.linear(), R), 1e-12);
  EXPECT_DOUBLE_EQ(camera.K(0, 2), (kWidth - 1) * 0.5);
  EXPECT_DOUBLE_EQ(camera.K(0, 0), focal);
  // Image scale at the centroid: a small step across the view moves the pixel s px/m.
  const Eigen::Vector3d across = R.row(0).transpose() * 1e-4;
  EXPECT_NEAR((camera.project(centroid + across) - camera.project(centroid - across)).norm() / 2e-4,
              150.0, 0.2);
  EXPECT_ERROR_HAS(perspectiveFromOrthographic(camera, centroid, focal), "already perspective");
  EXPECT_ERROR_HAS(perspectiveFromOrthographic(ortho, centroid, 0), "focal_px");
}

// ---------------------------------------------------------------------------------------
// Scaled orthographic fit.

std::vector<Eigen::Vector2d> projectOrthographic(const Eigen::Matrix3d& R, double scale,
                                                 const Eigen::Vector2d& offset,
                                                 const std::vector<Eigen::Vector3d>& points) {
  std::vector<Eigen::Vector2d> pixels;
  for (const auto& p : points) pixels.push_back(scale * (R * p).head<2>() + offset);
  return pixels;
}

// A camera in front of a person facing +z (world up = image up), turned by yaw and pitch.
Eigen::Matrix3d frontal(double yaw, double pitch = 0) {
  return Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()).toRotationMatrix() *
         Eigen::Vector3d(1, -1, -1).asDiagonal() *
         Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).toRotationMatrix();
}

// Head top, hands, feet, pelvis and chest of a person in an A-pose facing +z: nearly
// coplanar (within 2 cm).
std::vector<Eigen::Vector3d> aPoseMarkers() {
  return {{0, 1.75, 0.01},    {-0.7, 0.95, 0.02}, {0.7, 0.95, 0.015},
          {-0.15, 0.0, 0.02}, {0.15, 0.0, 0.01},  {0, 1.0, -0.01}};
}

void expectOrthographic(const ImageCamera& camera, const Eigen::Matrix3d& R, double scale,
                        const Eigen::Vector2d& offset, double tolerance) {
  EXPECT_FALSE(camera.isPerspective());
  EXPECT_LT(angleBetween(camera.cam_from_world.linear(), R), tolerance);
  EXPECT_NEAR(camera.scale_px_per_m, scale, tolerance * scale);
  EXPECT_LT((camera.principal_px - offset).norm(), tolerance * scale);
}

TEST(CameraCalibrationTest, OrthographicRecoversAGeneralPose) {
  const std::vector<Eigen::Vector3d> points = {{0, 1.75, 0},    {-0.4, 1.2, 0.3}, {0.5, 1.1, -0.2},
                                               {-0.1, 0, 0.25}, {0.2, 0.1, -0.3}, {0, 1.0, 0.1}};
  for (int trial = 0; trial < 6; ++trial) {
    const Eigen::Matrix3d R =
        trial < 3 ? frontal(0.9 * trial - 0.5, 0.2)
                  : Eigen::Matrix3d(Eigen::Quaterniond::UnitRandom());  // any orientation
    const Eigen::Vector2d offset(300 + 10 * trial, 200);
    const auto pixels = projectOrthographic(R, 180.0, offset, points);
    OrthographicFitOptions options;
    options.up_prior = trial < 3;
    const CameraFit fit = fitOrthographicCamera(points, pixels, {}, kWidth, kHeight, options);
    EXPECT_TRUE(fit.converged) << trial;
    EXPECT_LT(fit.rms_px, 1e-6) << trial;
    EXPECT_FALSE(fit.ambiguous) << trial;
    expectOrthographic(fit.camera, R, 180.0, offset, 1e-7);
    // The returned camera reproduces the pixels through ImageCamera::project, and the
    // points lie in front of its depth origin.
    for (size_t i = 0; i < points.size(); ++i) {
      EXPECT_LT((fit.camera.project(points[i]) - pixels[i]).norm(), 1e-6);
      EXPECT_GE((fit.camera.cam_from_world * points[i]).z(), -1e-12);
    }
  }
}

TEST(CameraCalibrationTest, OrthographicFlagsTheMirrorOfANearlyCoplanarSet) {
  const auto points = aPoseMarkers();
  for (double yaw : {0.35, -0.5}) {
    const Eigen::Matrix3d R = frontal(yaw, 0.1);
    const auto pixels = projectOrthographic(R, 200.0, {320, 240}, points);
    const CameraFit fit = fitOrthographicCamera(points, pixels, {}, kWidth, kHeight);
    EXPECT_LT(fit.rms_px, 1e-6);
    expectOrthographic(fit.camera, R, 200.0, {320, 240}, 1e-6);
    ASSERT_TRUE(fit.ambiguous) << yaw << " " << fit.mirror_rms_px;
    // The mirror is the body turned the other way (yaw and pitch negated), nearly as good.
    EXPECT_LT(angleBetween(fit.mirror_camera.cam_from_world.linear(), frontal(-yaw, -0.1)), 0.15);
    EXPECT_GT(angleBetween(fit.mirror_camera.cam_from_world.linear(), R), 0.5);
    EXPECT_LT(fit.mirror_rms_px, 2.0);
    EXPECT_GT(fit.mirror_rms_px, fit.rms_px);
  }
  // Tolerance 0: nothing is ambiguous unless it fits as well.
  OrthographicFitOptions strict;
  strict.ambiguity_rms_px = 0;
  const auto pixels = projectOrthographic(frontal(0.35, 0.1), 200.0, {320, 240}, points);
  EXPECT_FALSE(fitOrthographicCamera(points, pixels, {}, kWidth, kHeight, strict).ambiguous);
}

TEST(CameraCalibrationTest, OrthographicUpPriorSelectsTheUprightSolution) {
  // Three markers of a frontal set: exactly determined, so the mirror and the upside-down
  // turn are exact solutions as well; the prior keeps the upright pair.
  const std::vector<Eigen::Vector3d> points = {{0, 1.75, 0}, {-0.7, 0.95, 0}, {0.7, 0.95, 0}};
  const Eigen::Matrix3d R = frontal(0.3);
  const auto pixels = projectOrthographic(R, 200.0, {320, 240}, points);
  const CameraFit fit = fitOrthographicCamera(points, pixels, {}, kWidth, kHeight);
  EXPECT_LT(fit.rms_px, 1e-6);
  EXPECT_LT((fit.camera.cam_from_world.linear() * Eigen::Vector3d::UnitY()).y(), 0);

  // A person upside down (a handstand): without the prior the fit finds it, with the
  // prior it keeps an upright camera although that fits worse.
  const auto body = aPoseMarkers();
  const Eigen::Matrix3d handstand = Eigen::Vector3d(-1, -1, 1).asDiagonal() * frontal(0.8, 0.3);
  const auto upside_down_pixels = projectOrthographic(handstand, 200.0, {320, 240}, body);
  OrthographicFitOptions free;
  free.up_prior = false;
  const CameraFit unconstrained_fit =
      fitOrthographicCamera(body, upside_down_pixels, {}, kWidth, kHeight, free);
  EXPECT_LT(unconstrained_fit.rms_px, 1e-6);
  EXPECT_GT((unconstrained_fit.camera.cam_from_world.linear() * Eigen::Vector3d::UnitY()).y(), 0);
  const CameraFit upright_fit =
      fitOrthographicCamera(body, upside_down_pixels, {}, kWidth, kHeight);
  EXPECT_LT((upright_fit.camera.cam_from_world.linear() * Eigen::Vector3d::UnitY()).y(), 0);
  EXPECT_GT(upright_fit.rms_px, 1.0);
}

TEST(CameraCalibrationTest, OrthographicFixedRotationEstimatesScaleAndOffset) {
  const auto points = aPoseMarkers();
  const Eigen::Matrix3d R = frontal(0.2, 0.1);
  std::vector<Eigen::Vector2d> pixels = projectOrthographic(R, 123.0, {50, -20}, points);
  std::vector<double> weights(points.size(), 1.0);
  pixels[2] += Eigen::Vector2d(40, 40);  // ignored
  weights[2] = 0;
  OrthographicFitOptions options;
  options.fixed_cam_from_world_rotation = R;
  const CameraFit fit = fitOrthographicCamera(points, pixels, weights, kWidth, kHeight, options);
  EXPECT_LT(fit.rms_px, 1e-9);
  EXPECT_EQ(fit.camera.cam_from_world.linear(), R);
  EXPECT_NEAR(fit.camera.scale_px_per_m, 123.0, 1e-9);
  EXPECT_LT((fit.camera.principal_px - Eigen::Vector2d(50, -20)).norm(), 1e-9);
  EXPECT_GT(fit.conditioning, 0);
}

TEST(CameraCalibrationTest, OrthographicNoisyMarkersWithHuber) {
  std::mt19937 rng(10);
  std::normal_distribution<double> noise(0, 1.0);
  auto points = aPoseMarkers();
  points.push_back({0, 1.45, 0.1});  // chin, off the plane
  points.push_back({0.2, 0.5, 0.12});
  const Eigen::Matrix3d R = frontal(1.2, 0.15);  // turned well away from frontal
  auto pixels = projectOrthographic(R, 200.0, {320, 240}, points);
  for (auto& u : pixels) u += Eigen::Vector2d(noise(rng), noise(rng));
  pixels[3] += Eigen::Vector2d(30, 0);  // one marker misplaced
  OrthographicFitOptions options;
  options.huber_px = 2.0;
  const CameraFit fit = fitOrthographicCamera(points, pixels, {}, kWidth, kHeight, options);
  EXPECT_TRUE(fit.converged);
  const double error =
      std::min(angleBetween(fit.camera.cam_from_world.linear(), R),
               fit.ambiguous ? angleBetween(fit.mirror_camera.cam_from_world.linear(), R) : 10.0);
  EXPECT_LT(error, 0.1);
  EXPECT_NEAR(fit.camera.scale_px_per_m, 200.0, 10.0);
}

// ---------------------------------------------------------------------------------------
// Errors.

TEST(CameraCalibrationTest, BadInputNamesTheProblem) {
  std::mt19937 rng(11);
  const PinholeCamera truth = randomCamera(35, 3.0, rng);
  const auto points = bodyPoints(20, rng);
  const auto pixels = project(truth, points, 0, rng);
  const std::vector<Eigen::Vector3d> five(points.begin(), points.begin() + 5);
  const std::vector<Eigen::Vector2d> five_px(pixels.begin(), pixels.begin() + 5);
  const std::vector<Eigen::Vector3d> two(points.begin(), points.begin() + 2);
  const std::vector<Eigen::Vector2d> two_px(pixels.begin(), pixels.begin() + 2);

  EXPECT_ERROR_HAS(fitPerspectiveCamera(five, five_px, {}, kWidth, kHeight),
                   "5 points, the DLT needs at least 6");
  EXPECT_ERROR_HAS(solveDlt(five, five_px, {}), "5 points");
  EXPECT_ERROR_HAS(fitOrthographicCamera(two, two_px, {}, kWidth, kHeight),
                   "2 points, a scaled orthographic camera needs at least 3");
  EXPECT_ERROR_HAS(fitPerspectiveCamera(points, five_px, {}, kWidth, kHeight),
                   "20 points but 5 pixels");
  EXPECT_ERROR_HAS(fitOrthographicCamera(points, pixels, {1.0, 2.0}, kWidth, kHeight),
                   "weights has 2 entries for 20 points");

  auto nan_points = points;
  nan_points[4].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_ERROR_HAS(fitPerspectiveCamera(nan_points, pixels, {}, kWidth, kHeight),
                   "point 4 is not finite");
  auto nan_pixels = pixels;
  nan_pixels[7].x() = std::numeric_limits<double>::infinity();
  EXPECT_ERROR_HAS(fitOrthographicCamera(points, nan_pixels, {}, kWidth, kHeight),
                   "pixel 7 is not finite");
  std::vector<double> weights(points.size(), 1.0);
  weights[3] = -0.5;
  EXPECT_ERROR_HAS(fitPerspectiveCamera(points, pixels, weights, kWidth, kHeight),
                   "weight 3 is negative");
  std::vector<double> mostly_zero(points.size(), 0.0);
  mostly_zero[0] = mostly_zero[1] = 1;
  EXPECT_ERROR_HAS(fitOrthographicCamera(points, pixels, mostly_zero, kWidth, kHeight),
                   "only 2 points have a positive weight");

  auto coplanar = points;
  for (auto& p : coplanar) p.z() = 0.1 * p.x() + 0.05;
  EXPECT_ERROR_HAS(
      fitPerspectiveCamera(coplanar, project(truth, coplanar, 0, rng), {}, kWidth, kHeight),
      "coplanar");
  const std::vector<Eigen::Vector3d> repeated(8, Eigen::Vector3d(0, 1, 0));
  EXPECT_ERROR_HAS(solveDlt(repeated, std::vector<Eigen::Vector2d>(8, {1, 2}), {}), "coincide");
  EXPECT_ERROR_HAS(fitPerspectiveCamera(points, pixels, {}, 0, kHeight), "width and height");

  PerspectiveFitOptions perspective;
  perspective.huber_px = -1;
  EXPECT_ERROR_HAS(fitPerspectiveCamera(points, pixels, {}, kWidth, kHeight, perspective),
                   "huber_px");
  perspective = {};
  perspective.max_iterations = 0;
  EXPECT_ERROR_HAS(perspective.Check(), "max_iterations");
  perspective = {};
  perspective.degenerate_singular_ratio = 2;
  EXPECT_ERROR_HAS(perspective.Check(), "degenerate_singular_ratio");
  perspective = {};
  perspective.known_K = Eigen::Matrix3d::Identity() * -1;
  EXPECT_ERROR_HAS(perspective.Check(), "known_K");

  OrthographicFitOptions ortho;
  ortho.up_in_world = Eigen::Vector3d::Zero();
  EXPECT_ERROR_HAS(fitOrthographicCamera(points, pixels, {}, kWidth, kHeight, ortho),
                   "up_in_world");
  ortho = {};
  ortho.fixed_cam_from_world_rotation = 2 * Eigen::Matrix3d::Identity();
  EXPECT_ERROR_HAS(ortho.Check(), "fixed_cam_from_world_rotation");
  ortho = {};
  ortho.ambiguity_ratio = 0.5;
  EXPECT_ERROR_HAS(ortho.Check(), "ambiguity_ratio");

  EXPECT_ERROR_HAS(refinePerspectiveCamera(ImageCamera{}, points, pixels, {}), "orthographic");
  Eigen::Matrix<double, 3, 4> singular = Eigen::Matrix<double, 3, 4>::Zero();
  singular(0, 3) = 1;
  Eigen::Matrix3d K;
  Eigen::Isometry3d cam_from_world;
  EXPECT_ERROR_HAS(decomposeProjection(singular, K, cam_from_world), "singular");
}

void benchmarkDlt(const std::vector<Eigen::Vector3d>& points,
                  const std::vector<Eigen::Vector2d>& pixels) {
  const Eigen::Matrix<double, 3, 4> P = solveDlt(points, pixels, {});
  if (!P.allFinite()) std::printf("!");
}

// Speed: DLT + constrained refinement on 300 correspondences, printed (never asserted).
TEST(CameraCalibrationTest, TimingOf300Correspondences) {
  std::mt19937 rng(12);
  const PinholeCamera truth = randomCamera(35, 2.5, rng);
  const auto points = bodyPoints(300, rng);
  auto pixels = project(truth, points, 0.5, rng);
  addOutliers(pixels, rng);
  const int runs = 50;
  CameraFit fit;
  const auto start = std::chrono::steady_clock::now();
  for (int run = 0; run < runs; ++run)
    fit = fitPerspectiveCamera(points, pixels, {}, kWidth, kHeight);
  const double us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count() /
      runs;
  std::printf("[          ] fitPerspectiveCamera, 300 points: %.0f us, %d iterations\n", us,
              fit.iterations);
  const ImageCamera truth_camera = ImageCamera::perspective(truth);
  const auto refine_start = std::chrono::steady_clock::now();
  for (int run = 0; run < runs; ++run)
    fit = refinePerspectiveCamera(truth_camera, points, pixels, {});
  std::printf(
      "[          ] refine, 300 points: %.0f us %d iterations\n",
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - refine_start)
              .count() /
          runs,
      fit.iterations);
  const auto dlt_start = std::chrono::steady_clock::now();
  for (int run = 0; run < runs; ++run) benchmarkDlt(points, pixels);
  std::printf(
      "[          ] solveDlt, 300 points: %.0f us\n",
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - dlt_start)
              .count() /
          runs);
  EXPECT_TRUE(fit.converged);
}

}  // namespace
}  // namespace embody
