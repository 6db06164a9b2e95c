#include "synth/render.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <vector>

#include "core/error.h"
#include "tests/support/primitives.h"

namespace embody {
namespace {

// Camera at the world origin looking down +z, so world = camera frame.
PinholeCamera axisCamera(int width, int height, double focal_px) {
  return PinholeCamera::fromFocal(width, height, focal_px);
}

// K = diag(100, 100, 1): the world point (u / 100, v / 100, 1) lands on pixel (u, v).
PinholeCamera pixelCamera(int width, int height) {
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.K << 100, 0, 0, 0, 100, 0, 0, 0, 1;
  return camera;
}

// A mesh of triangles given by pixel corners on the plane z = 1 of pixelCamera.
Mesh pixelTriangles(const std::vector<std::array<Eigen::Vector2d, 3>>& triangles) {
  Mesh mesh;
  mesh.vertices.resize(3 * static_cast<int>(triangles.size()), 3);
  mesh.triangles.resize(static_cast<int>(triangles.size()), 3);
  for (int f = 0; f < static_cast<int>(triangles.size()); ++f)
    for (int k = 0; k < 3; ++k) {
      mesh.vertices.row(3 * f + k) << triangles[f][k].x() / 100.0, triangles[f][k].y() / 100.0, 1.0;
      mesh.triangles(f, k) = 3 * f + k;
    }
  return mesh;
}

RenderLayer layerOf(const Mesh& mesh) {
  RenderLayer layer;
  layer.vertices = &mesh.vertices;
  layer.triangles = &mesh.triangles;
  return layer;
}

RenderOptions unlitOptions() {  // albedo straight to the image
  RenderOptions options;
  options.ambient = 1.0;
  options.diffuse = 0.0;
  return options;
}

bool equalMats(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  const cv::Mat differs = a != b;
  return cv::countNonZero(differs.reshape(1)) == 0;
}

TEST(Render, OnAxisSphereMaskAreaMatchesProjectedCircle) {
  const double r = 0.5, d = 3.0, f = 600.0;
  const Mesh sphere = icosphere(32, r, {0, 0, d});
  const RenderLayer layer = layerOf(sphere);
  Renderer renderer;
  RenderOutput out;
  renderer.render(axisCamera(640, 480, f), {&layer, 1}, cv::Mat(), RenderOptions(), out);
  const double radius_px = f * r / std::sqrt(d * d - r * r);
  const double expected = std::numbers::pi * radius_px * radius_px;
  EXPECT_NEAR(cv::countNonZero(out.mask), expected, 0.01 * expected);

  // The same view from a camera elsewhere in the world, looking at the sphere.
  PinholeCamera moved = axisCamera(640, 480, f);
  const Eigen::Vector3d centre(0, 0, d);
  moved.lookAt(centre + d * Eigen::Vector3d(0.6, 0.48, -0.64), centre);
  RenderOutput moved_out;
  renderer.render(moved, {&layer, 1}, cv::Mat(), RenderOptions(), moved_out);
  EXPECT_NEAR(cv::countNonZero(moved_out.mask), expected, 0.01 * expected);
  EXPECT_NE(moved_out.mask.at<uint8_t>(240, 320), 0);
}

TEST(Render, OffAxisSphereMaskAreaMatchesProjectedEllipse) {
  const Eigen::Vector3d centre(0.6, -0.35, 2.8);
  const double r = 0.4, f = 500.0;
  const Mesh sphere = icosphere(32, r, centre);
  const RenderLayer layer = layerOf(sphere);
  Renderer renderer;
  RenderOutput out;
  renderer.render(axisCamera(640, 480, f), {&layer, 1}, cv::Mat(), RenderOptions(), out);
  // The cone from the camera tangent to the sphere has half-angle alpha (sin = r / |c|)
  // and its axis is at beta from the optical axis; on the image plane z = 1 it cuts an
  // ellipse of semi-axes sin a cos a / (cos^2 b - sin^2 a) and sin a / sqrt(same).
  const double sin_alpha = r / centre.norm();
  const double cos_alpha = std::sqrt(1.0 - sin_alpha * sin_alpha);
  const double cos_beta = centre.z() / centre.norm();
  const double denominator = cos_beta * cos_beta - sin_alpha * sin_alpha;
  const double major = sin_alpha * cos_alpha / denominator;
  const double minor = sin_alpha / std::sqrt(denominator);
  const double expected = std::numbers::pi * major * minor * f * f;
  ASSERT_GT(major, minor * 1.01);  // really an ellipse
  EXPECT_NEAR(cv::countNonZero(out.mask), expected, 0.01 * expected);
  // Nothing reaches the border: the whole outline was counted.
  EXPECT_EQ(cv::countNonZero(out.mask.row(0)) + cv::countNonZero(out.mask.col(639)), 0);
}

TEST(Render, CentreDepthIsDistanceMinusRadiusAndCentreIsFullyLit) {
  const double r = 0.5, d = 3.0;
  const Mesh sphere = icosphere(32, r, {0, 0, d});
  RenderLayer layer = layerOf(sphere);
  layer.colour_bgr = {100, 150, 200};
  RenderOptions options;
  options.light_dir_in_cam = {0, 0, 1};  // from the camera: the centre faces it
  Renderer renderer;
  RenderOutput out;
  // A principal point on a pixel centre puts the optical axis through pixel (320, 240).
  PinholeCamera camera = axisCamera(640, 480, 600);
  camera.K(0, 2) = 320;
  camera.K(1, 2) = 240;
  renderer.render(camera, {&layer, 1}, cv::Mat(), options, out);
  EXPECT_NEAR(out.depth.at<float>(240, 320), d - r, 1e-3);
  EXPECT_EQ(out.depth.at<float>(0, 0), 0.0f);
  const cv::Vec3b centre = out.image.at<cv::Vec3b>(240, 320);
  EXPECT_NEAR(centre[0], 100, 1);
  EXPECT_NEAR(centre[1], 150, 1);
  EXPECT_NEAR(centre[2], 200, 1);
  EXPECT_EQ(out.labels.at<uint8_t>(240, 320), 1);
  EXPECT_EQ(out.labels.at<uint8_t>(0, 0), 0);
}

// A textured, noisy sphere in front of a patterned background.
struct Scene {
  Mesh sphere = icosphere(16, 0.5, {0.1, 0.05, 2.5});
  Eigen::MatrixX2f uvs;
  cv::Mat texture = cv::Mat(32, 32, CV_8UC3);
  cv::Mat background = cv::Mat(120, 160, CV_8UC3);
  RenderLayer layer;
  Scene() {
    cv::randu(texture, 0, 256);
    cv::randu(background, 0, 256);
    uvs.resize(3 * sphere.triangles.rows(), 2);
    for (int f = 0; f < sphere.triangles.rows(); ++f)
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d p = sphere.vertices.row(sphere.triangles(f, k));
        uvs.row(3 * f + k) << float(0.5 + 0.4 * p.x()), float(0.5 - 0.4 * p.y());
      }
    layer = layerOf(sphere);
    layer.corner_uvs = &uvs;
    layer.texture = &texture;
  }
};

TEST(Render, SameInputsGiveBitIdenticalOutputs) {
  const Scene scene;
  RenderOptions options;
  options.noise_sigma = 3.0;
  options.noise_seed = 42;
  const PinholeCamera camera = axisCamera(160, 120, 150);
  Renderer first, second;
  RenderOutput a, b, again;
  first.render(camera, {&scene.layer, 1}, scene.background, options, a);
  second.render(camera, {&scene.layer, 1}, scene.background, options, b);
  first.render(camera, {&scene.layer, 1}, scene.background, options, again);
  for (const RenderOutput* other : {&b, &again}) {
    EXPECT_TRUE(equalMats(a.image, other->image));
    EXPECT_TRUE(equalMats(a.mask, other->mask));
    EXPECT_TRUE(equalMats(a.depth, other->depth));
    EXPECT_TRUE(equalMats(a.labels, other->labels));
  }
  EXPECT_GT(cv::countNonZero(a.mask), 1000);
}

TEST(Render, NoiseChangesTheImageButNotTheMask) {
  const Scene scene;
  const PinholeCamera camera = axisCamera(160, 120, 150);
  Renderer renderer;
  RenderOutput clean, noisy, other_seed;
  RenderOptions options;
  renderer.render(camera, {&scene.layer, 1}, cv::Mat(), options, clean);
  options.noise_sigma = 4.0;
  options.noise_seed = 7;
  renderer.render(camera, {&scene.layer, 1}, cv::Mat(), options, noisy);
  options.noise_seed = 8;
  renderer.render(camera, {&scene.layer, 1}, cv::Mat(), options, other_seed);
  EXPECT_FALSE(equalMats(clean.image, noisy.image));
  EXPECT_FALSE(equalMats(noisy.image, other_seed.image));
  EXPECT_TRUE(equalMats(clean.mask, noisy.mask));
  EXPECT_TRUE(equalMats(clean.depth, noisy.depth));
  // On the flat grey background the noise is zero-mean with the asked sigma.
  cv::Mat difference;
  cv::Mat(noisy.image).convertTo(difference, CV_64FC3);
  difference -= cv::Scalar::all(128);
  cv::Scalar mean, stddev;
  cv::meanStdDev(difference, mean, stddev, clean.mask == 0);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(mean[c], 0.0, 0.1);
    EXPECT_NEAR(stddev[c], 4.0, 0.15);
  }
}

TEST(Render, TexturedQuadShowsTheTextureUprightWithVUp) {
  // Quadrants: top-left blue, top-right green, bottom-left red, bottom-right white (BGR).
  cv::Mat texture(64, 64, CV_8UC3);
  texture(cv::Rect(0, 0, 32, 32)).setTo(cv::Scalar(255, 0, 0));
  texture(cv::Rect(32, 0, 32, 32)).setTo(cv::Scalar(0, 255, 0));
  texture(cv::Rect(0, 32, 32, 32)).setTo(cv::Scalar(0, 0, 255));
  texture(cv::Rect(32, 32, 32, 32)).setTo(cv::Scalar(255, 255, 255));
  Mesh quad;
  quad.vertices.resize(4, 3);
  // Image top-left, top-right, bottom-right, bottom-left (camera y is down).
  quad.vertices << -0.5, -0.5, 2, 0.5, -0.5, 2, 0.5, 0.5, 2, -0.5, 0.5, 2;
  quad.triangles.resize(2, 3);
  quad.triangles << 0, 1, 2, 0, 2, 3;
  const float corner_uv[4][2] = {{0, 1}, {1, 1}, {1, 0}, {0, 0}};
  Eigen::MatrixX2f uvs(6, 2);
  for (int f = 0; f < 2; ++f)
    for (int k = 0; k < 3; ++k)
      uvs.row(3 * f + k) << corner_uv[quad.triangles(f, k)][0], corner_uv[quad.triangles(f, k)][1];
  RenderLayer layer = layerOf(quad);
  layer.corner_uvs = &uvs;
  layer.texture = &texture;
  Renderer renderer;
  RenderOutput out;
  // The quad covers pixels 25..74 in x and y.
  renderer.render(axisCamera(100, 100, 100), {&layer, 1}, cv::Mat(), unlitOptions(), out);
  EXPECT_EQ(out.image.at<cv::Vec3b>(35, 35), cv::Vec3b(255, 0, 0));
  EXPECT_EQ(out.image.at<cv::Vec3b>(35, 64), cv::Vec3b(0, 255, 0));
  EXPECT_EQ(out.image.at<cv::Vec3b>(64, 35), cv::Vec3b(0, 0, 255));
  EXPECT_EQ(out.image.at<cv::Vec3b>(64, 64), cv::Vec3b(255, 255, 255));
  EXPECT_EQ(cv::countNonZero(out.mask), 50 * 50);
}

TEST(Render, TiltedQuadInterpolatesUvAndDepthPerspectiveCorrectly) {
  // Red = texture column: 0..255 across a 256-wide texture.
  cv::Mat texture(4, 256, CV_8UC3);
  for (int x = 0; x < 256; ++x) texture.col(x).setTo(cv::Scalar(0, 0, x));
  // The plane z = 3 + x from x = -1 (z = 2) to x = 1 (z = 4), u = (x + 1) / 2.
  Mesh quad;
  quad.vertices.resize(4, 3);
  quad.vertices << -1, -0.6, 2, 1, -0.6, 4, 1, 0.6, 4, -1, 0.6, 2;
  quad.triangles.resize(2, 3);
  quad.triangles << 0, 1, 2, 0, 2, 3;
  const float corner_uv[4][2] = {{0, 1}, {1, 1}, {1, 0}, {0, 0}};
  Eigen::MatrixX2f uvs(6, 2);
  for (int f = 0; f < 2; ++f)
    for (int k = 0; k < 3; ++k)
      uvs.row(3 * f + k) << corner_uv[quad.triangles(f, k)][0], corner_uv[quad.triangles(f, k)][1];
  RenderLayer layer = layerOf(quad);
  layer.corner_uvs = &uvs;
  layer.texture = &texture;
  const PinholeCamera camera = axisCamera(200, 150, 100);
  Renderer renderer;
  RenderOutput out;
  renderer.render(camera, {&layer, 1}, cv::Mat(), unlitOptions(), out);
  int checked = 0;
  for (int y = 0; y < 150; ++y)
    for (int x = 0; x < 200; ++x) {
      const double dx = (x - camera.K(0, 2)) / 100.0, dy = (y - camera.K(1, 2)) / 100.0;
      const double t = 3.0 / (1.0 - dx);  // ray t * (dx, dy, 1) meets z - x = 3
      const double u = (t * dx + 1.0) / 2.0, world_y = t * dy;
      if (u < 0.02 || u > 0.98 || std::abs(world_y) > 0.58) continue;
      ASSERT_EQ(out.mask.at<uint8_t>(y, x), 255) << x << "," << y;
      const double red = std::clamp(u * 256.0 - 0.5, 0.0, 255.0);
      EXPECT_NEAR(out.image.at<cv::Vec3b>(y, x)[2], red, 1.0) << x << "," << y;
      EXPECT_NEAR(out.depth.at<float>(y, x), t, 1e-5 * t) << x << "," << y;
      ++checked;
    }
  EXPECT_GT(checked, 3000);
}

TEST(Render, TriangleBehindTheCameraDrawsNothing) {
  Mesh behind;
  behind.vertices.resize(3, 3);
  behind.vertices << -1, -1, -2, 1, -1, -2, 0, 1, -0.5;
  behind.triangles.resize(1, 3);
  behind.triangles << 0, 1, 2;
  const RenderLayer layer = layerOf(behind);
  Renderer renderer;
  RenderOutput out;
  renderer.render(axisCamera(160, 120, 100), {&layer, 1}, cv::Mat(), RenderOptions(), out);
  EXPECT_EQ(cv::countNonZero(out.mask), 0);
  EXPECT_EQ(out.stats.triangles_rasterised, 0);
  EXPECT_EQ(out.image.at<cv::Vec3b>(60, 80), cv::Vec3b(128, 128, 128));
}

// A floor triangle (plane y = 0.3, below the camera) reaching from behind the camera, one
// corner exactly at z = 0, to far ahead: only the part beyond the near plane is drawn, the
// same as casting each pixel's ray at the triangle.
TEST(Render, TriangleCrossingTheNearPlaneDrawsOnlyItsVisiblePart) {
  const double floor_y = 0.3;
  const Eigen::Vector2d corners_xz[3] = {{-2, -1}, {2, 0}, {0, 4}};
  Mesh floor;
  floor.vertices.resize(3, 3);
  for (int k = 0; k < 3; ++k)
    floor.vertices.row(k) << corners_xz[k].x(), floor_y, corners_xz[k].y();
  floor.triangles.resize(1, 3);
  floor.triangles << 0, 1, 2;
  const RenderLayer layer = layerOf(floor);
  const PinholeCamera camera = axisCamera(160, 120, 100);
  auto rayHits = [&](double x, double y, double near, double* depth) {
    const double dx = (x - camera.K(0, 2)) / 100.0, dy = (y - camera.K(1, 2)) / 100.0;
    if (dy <= 0) return false;
    const double t = floor_y / dy;  // the ray's z
    if (t < near) return false;
    const Eigen::Vector2d p(t * dx, t);
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector2d a = corners_xz[k], b = corners_xz[(k + 1) % 3];
      const Eigen::Vector2d c = corners_xz[(k + 2) % 3];
      const double side = (b - a).x() * (p - a).y() - (b - a).y() * (p - a).x();
      const double inside = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
      if (side * inside < 0) return false;
    }
    if (depth) *depth = t;
    return true;
  };
  for (const double near : {0.01, 1.0}) {  // at 1 m the cut crosses the image
    RenderOptions options;
    options.near_plane_m = near;
    Renderer renderer;
    RenderOutput out;
    renderer.render(camera, {&layer, 1}, cv::Mat(), options, out);
    int agreed = 0, covered = 0;
    for (int y = 0; y < 120; ++y)
      for (int x = 0; x < 160; ++x) {
        double depth = 0;
        const bool hit = rayHits(x, y, near, &depth);
        bool clear = true;  // the whole pixel is on one side of the outline
        for (const double ox : {-0.5, 0.5})
          for (const double oy : {-0.5, 0.5})
            clear = clear && rayHits(x + ox, y + oy, near, nullptr) == hit;
        if (!clear) continue;
        ++agreed;
        EXPECT_EQ(out.mask.at<uint8_t>(y, x) != 0, hit) << near << ": " << x << "," << y;
        if (hit) {
          ++covered;
          EXPECT_NEAR(out.depth.at<float>(y, x), depth, 1e-5 * depth);
        }
      }
    EXPECT_GT(agreed, 160 * 120 * 9 / 10);
    EXPECT_GT(covered, 1000);
    if (near == 1.0) {                               // the floor is 1 m away on row cy + 30 = 89.5
      EXPECT_EQ(out.mask.at<uint8_t>(88, 80), 255);  // 1.05 m away
      EXPECT_EQ(out.mask.at<uint8_t>(91, 80), 0);    // 0.95 m
      EXPECT_EQ(cv::countNonZero(out.mask.rowRange(90, 120)), 0);
    }
  }
}

TEST(Render, MeshCutByTheNearPlaneStaysWatertight) {
  // A floor grid of 8 x 8 quads (plane y = 0.3, x in [-2, 2], z in [-1, 4]) whose cut by a
  // 1 m near plane runs through many triangles: the clipped pieces neither crack nor overlap.
  const int cells = 8;
  Mesh floor;
  floor.vertices.resize((cells + 1) * (cells + 1), 3);
  for (int i = 0; i <= cells; ++i)
    for (int j = 0; j <= cells; ++j)
      floor.vertices.row(i * (cells + 1) + j) << -2.0 + 4.0 * j / cells, 0.3,
          -1.0 + 5.0 * i / cells;
  floor.triangles.resize(2 * cells * cells, 3);
  for (int i = 0; i < cells; ++i)
    for (int j = 0; j < cells; ++j) {
      const int a = i * (cells + 1) + j, b = a + 1, c = a + cells + 1, d = c + 1;
      floor.triangles.row(2 * (i * cells + j)) << a, b, d;
      floor.triangles.row(2 * (i * cells + j) + 1) << a, d, c;
    }
  const RenderLayer layer = layerOf(floor);
  const PinholeCamera camera = axisCamera(160, 120, 100);
  RenderOptions options;
  options.near_plane_m = 1.0;
  Renderer renderer;
  RenderOutput out;
  renderer.render(camera, {&layer, 1}, cv::Mat(), options, out);
  EXPECT_EQ(out.stats.fragments, cv::countNonZero(out.mask));  // no pixel drawn twice
  auto onFloor = [&](double x, double y) {  // the ray meets the floor at 1 m .. 4 m, |x| < 2
    const double dx = (x - camera.K(0, 2)) / 100.0, dy = (y - camera.K(1, 2)) / 100.0;
    if (dy <= 0) return false;
    const double t = 0.3 / dy;
    return t >= 1.0 && t <= 4.0 && std::abs(t * dx) <= 2.0;
  };
  int inside = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const bool hit = onFloor(x, y);
      bool clear = true;
      for (const double ox : {-0.5, 0.5})
        for (const double oy : {-0.5, 0.5}) clear = clear && onFloor(x + ox, y + oy) == hit;
      if (!clear) continue;
      inside += hit;
      EXPECT_EQ(out.mask.at<uint8_t>(y, x) != 0, hit) << x << "," << y;
    }
  EXPECT_GT(inside, 1000);
}

TEST(Render, HugeTrianglesAreClippedAndStillFillTheImage) {
  // A wall 1 m ahead reaching a kilometre each way: corners millions of pixels off-image.
  Mesh wall;
  wall.vertices.resize(4, 3);
  wall.vertices << -1000, -1000, 1, 1000, -1000, 1, 1000, 1000, 1, -1000, 1000, 1;
  wall.triangles.resize(2, 3);
  wall.triangles << 0, 1, 2, 0, 2, 3;
  const RenderLayer layer = layerOf(wall);
  Renderer renderer;
  RenderOutput out;
  renderer.render(axisCamera(160, 120, 100), {&layer, 1}, cv::Mat(), RenderOptions(), out);
  EXPECT_EQ(cv::countNonZero(out.mask), 160 * 120);
  EXPECT_EQ(out.stats.fragments, 160 * 120);
  double low, high;
  cv::minMaxLoc(out.depth, &low, &high);
  EXPECT_NEAR(low, 1.0, 1e-6);
  EXPECT_NEAR(high, 1.0, 1e-6);
}

TEST(Render, TwoTrianglesSharingAnEdgeCoverEveryPixelOnce) {
  // A 40 x 40 px square cut along its diagonal, which passes through pixel centres; its
  // sides lie on pixel centres too, where the top-left rule keeps the top and left ones.
  const Eigen::Vector2d a(10, 10), b(50, 10), c(50, 50), d(10, 50);
  const Mesh first = pixelTriangles({{a, b, c}});
  const Mesh second = pixelTriangles({{a, c, d}});
  const RenderLayer layers[2] = {layerOf(first), layerOf(second)};
  const PinholeCamera camera = pixelCamera(64, 64);
  Renderer renderer;
  RenderOutput both, only_first, only_second;
  renderer.render(camera, layers, cv::Mat(), RenderOptions(), both);
  renderer.render(camera, {&layers[0], 1}, cv::Mat(), RenderOptions(), only_first);
  renderer.render(camera, {&layers[1], 1}, cv::Mat(), RenderOptions(), only_second);
  EXPECT_EQ(cv::countNonZero(both.mask), 40 * 40);
  EXPECT_EQ(both.stats.fragments, 40 * 40);  // no pixel drawn by both
  EXPECT_EQ(cv::countNonZero(both.mask(cv::Rect(10, 10, 40, 40))), 40 * 40);
  EXPECT_EQ(cv::countNonZero(only_first.mask & only_second.mask), 0);
  EXPECT_TRUE(equalMats(only_first.mask | only_second.mask, both.mask));
  // Each diagonal pixel belongs to exactly one of the layers.
  for (int i = 10; i < 50; ++i) EXPECT_NE(both.labels.at<uint8_t>(i, i), 0);
}

TEST(Render, FanAroundAPixelCentreHasNoCrackAndNoOverlap) {
  // Twelve triangles around a centre on a pixel centre, which every spoke passes through;
  // the axis-aligned spokes run along whole rows and columns of pixel centres.
  const Eigen::Vector2d centre(40, 30);
  const int sides = 12;
  const double radius = 25.3;
  std::vector<std::array<Eigen::Vector2d, 3>> fan;
  std::vector<Eigen::Vector2d> rim;
  for (int i = 0; i < sides; ++i) {
    const double angle = 2 * std::numbers::pi * i / sides;
    rim.push_back(centre + radius * Eigen::Vector2d(std::cos(angle), std::sin(angle)));
  }
  rim[3] = centre + Eigen::Vector2d(0, 25);  // exactly vertical spoke
  rim[0] = centre + Eigen::Vector2d(25, 0);  // exactly horizontal spoke
  for (int i = 0; i < sides; ++i) fan.push_back({centre, rim[i], rim[(i + 1) % sides]});
  const Mesh mesh = pixelTriangles(fan);
  const RenderLayer layer = layerOf(mesh);
  Renderer renderer;
  RenderOutput out;
  renderer.render(pixelCamera(80, 60), {&layer, 1}, cv::Mat(), RenderOptions(), out);
  EXPECT_EQ(out.stats.fragments, cv::countNonZero(out.mask));
  // Pixel centres clearly inside the polygon are covered, those clearly outside are not.
  for (int y = 0; y < 60; ++y)
    for (int x = 0; x < 80; ++x) {
      double min_side = 1e9;
      for (int i = 0; i < sides; ++i) {
        const Eigen::Vector2d edge = rim[(i + 1) % sides] - rim[i];
        const Eigen::Vector2d to_pixel = Eigen::Vector2d(x, y) - rim[i];
        min_side =
            std::min(min_side, (edge.x() * to_pixel.y() - edge.y() * to_pixel.x()) / edge.norm());
      }
      if (std::abs(min_side) < 1e-6) continue;
      EXPECT_EQ(out.mask.at<uint8_t>(y, x) != 0, min_side > 0) << x << "," << y;
    }
}

TEST(Render, NearerLayerWinsWhateverTheOrder) {
  const Eigen::Vector2d a(10, 10), b(50, 10), c(50, 50), d(10, 50);
  Mesh near = pixelTriangles({{a, b, c}, {a, c, d}});
  Mesh far = pixelTriangles({{a, b, c}, {a, c, d}});
  near.vertices.col(0).array() += 0.1;  // shifted 10 px right at z = 1
  far.vertices *= 2.0;                  // same pixels, twice as far
  RenderLayer near_layer = layerOf(near), far_layer = layerOf(far);
  near_layer.colour_bgr = {0, 255, 0};
  far_layer.colour_bgr = {0, 0, 255};
  far_layer.in_mask = false;  // e.g. a backdrop
  for (const bool near_first : {true, false}) {
    const RenderLayer layers[2] = {near_first ? near_layer : far_layer,
                                   near_first ? far_layer : near_layer};
    const int near_label = near_first ? 1 : 2;
    Renderer renderer;
    RenderOutput out;
    renderer.render(pixelCamera(64, 64), layers, cv::Mat(), unlitOptions(), out);
    EXPECT_EQ(out.image.at<cv::Vec3b>(30, 30), cv::Vec3b(0, 255, 0));  // overlap
    EXPECT_EQ(out.image.at<cv::Vec3b>(30, 15), cv::Vec3b(0, 0, 255));  // far only
    EXPECT_EQ(out.image.at<cv::Vec3b>(30, 55), cv::Vec3b(0, 255, 0));  // near only
    EXPECT_EQ(out.labels.at<uint8_t>(30, 30), near_label);
    EXPECT_EQ(out.labels.at<uint8_t>(30, 15), 3 - near_label);
    EXPECT_FLOAT_EQ(out.depth.at<float>(30, 30), 1.0f);
    EXPECT_FLOAT_EQ(out.depth.at<float>(30, 15), 2.0f);
    EXPECT_EQ(out.mask.at<uint8_t>(30, 30), 255);
    EXPECT_EQ(out.mask.at<uint8_t>(30, 15), 0);  // the visible layer is not in the mask
    EXPECT_EQ(cv::countNonZero(out.mask), 40 * 40);
  }
}

TEST(Render, BackFacesAreDrawnAndLitWithTheFlippedNormalWhenTwoSided) {
  // Seen from the camera, a triangle wound counter-clockwise on screen (y down) has its
  // outward normal pointing at the camera; the other winding faces away.
  const Eigen::Vector2d a(10, 10), b(50, 10), c(10, 50);
  const Mesh facing_away = pixelTriangles({{a, b, c}});
  const Mesh facing_camera = pixelTriangles({{a, c, b}});
  RenderOptions options;
  options.ambient = 0.25;
  options.diffuse = 0.75;
  options.light_dir_in_cam = {0, 0, 1};  // travels away from the camera
  for (const bool two_sided : {true, false}) {
    options.two_sided = two_sided;
    for (const Mesh* mesh : {&facing_away, &facing_camera}) {
      RenderLayer layer = layerOf(*mesh);
      layer.colour_bgr = {200, 200, 200};
      Renderer renderer;
      RenderOutput out;
      renderer.render(pixelCamera(64, 64), {&layer, 1}, cv::Mat(), options, out);
      const bool lit = two_sided || mesh == &facing_camera;
      EXPECT_EQ(out.image.at<cv::Vec3b>(20, 20)[0], lit ? 200 : 50)
          << "two_sided " << two_sided << ", facing camera " << (mesh == &facing_camera);
    }
  }
}

TEST(Render, FlatShadingIsConstantPerFaceSmoothShadingIsNot) {
  // A roof of two faces hinged along the ridge x = 0, both facing the camera, the left one
  // straight into the light.
  Mesh roof;
  roof.vertices.resize(4, 3);
  roof.vertices << 0, -0.5, 1.5, 0, 0.5, 1.5, -0.5, 0, 2, 0.5, 0, 2;  // top, bottom, left, right
  roof.triangles.resize(2, 3);
  roof.triangles << 0, 2, 1, 0, 1, 3;
  const RenderLayer layer = layerOf(roof);
  RenderOptions options;
  options.light_dir_in_cam = {1, 0, 1};
  Renderer renderer;
  RenderOutput flat, smooth;
  options.shading = Shading::kFlat;
  renderer.render(axisCamera(100, 100, 100), {&layer, 1}, cv::Mat(), options, flat);
  options.shading = Shading::kSmooth;
  renderer.render(axisCamera(100, 100, 100), {&layer, 1}, cv::Mat(), options, smooth);
  const cv::Rect inside_left_face(38, 45, 8, 8);
  for (int c = 0; c < 3; ++c) {
    cv::Mat channel;
    double low, high;
    cv::extractChannel(flat.image(inside_left_face), channel, c);
    cv::minMaxLoc(channel, &low, &high);
    EXPECT_EQ(low, high);
    EXPECT_EQ(high, layer.colour_bgr[c]);  // fully lit
    cv::extractChannel(smooth.image(inside_left_face), channel, c);
    cv::minMaxLoc(channel, &low, &high);
    EXPECT_LT(low, high);
  }
  const cv::Vec3b right_face = flat.image.at<cv::Vec3b>(50, 60);
  for (int c = 0; c < 3; ++c)  // lit by the ambient term only
    EXPECT_EQ(right_face[c], std::lround(options.ambient * layer.colour_bgr[c]));
  EXPECT_TRUE(equalMats(flat.mask, smooth.mask));
}

TEST(Render, ReusesOutputBuffersAndHandlesBackgrounds) {
  const Scene scene;
  const PinholeCamera camera = axisCamera(160, 120, 150);
  Renderer renderer;
  RenderOutput out;
  renderer.render(camera, {&scene.layer, 1}, scene.background, RenderOptions(), out);
  const uchar* image = out.image.data;
  const uchar* mask = out.mask.data;
  const uchar* depth = out.depth.data;
  EXPECT_EQ(out.image.at<cv::Vec3b>(0, 0), scene.background.at<cv::Vec3b>(0, 0));
  // The previous image as the next background, and a background of another size.
  renderer.render(camera, {&scene.layer, 1}, out.image, RenderOptions(), out);
  cv::Mat small(30, 40, CV_8UC3, cv::Scalar(10, 20, 30));
  renderer.render(camera, {&scene.layer, 1}, small, RenderOptions(), out);
  EXPECT_EQ(out.image.data, image);
  EXPECT_EQ(out.mask.data, mask);
  EXPECT_EQ(out.depth.data, depth);
  EXPECT_EQ(out.image.size(), cv::Size(160, 120));
  EXPECT_EQ(out.image.at<cv::Vec3b>(0, 0), cv::Vec3b(10, 20, 30));
  renderer.render(camera, {}, cv::Mat(), RenderOptions(), out);
  EXPECT_EQ(out.image.at<cv::Vec3b>(60, 80), cv::Vec3b(128, 128, 128));
  EXPECT_EQ(cv::countNonZero(out.mask), 0);
}

// Runs render() and returns the embody::Error message ("" if none was thrown).
std::string renderError(const RenderLayer& layer, const cv::Mat& background = cv::Mat(),
                        const RenderOptions& options = RenderOptions(),
                        const PinholeCamera& camera = axisCamera(64, 48, 50)) {
  Renderer renderer;
  RenderOutput out;
  try {
    renderer.render(camera, {&layer, 1}, background, options, out);
  } catch (const Error& error) {
    return error.what();
  }
  return "";
}

TEST(Render, BadInputThrowsWithAClearMessage) {
  const Scene scene;
  RenderLayer layer = scene.layer;
  layer.vertices = nullptr;
  EXPECT_NE(renderError(layer).find("layer 0: vertices is null"), std::string::npos);
  layer = scene.layer;
  layer.triangles = nullptr;
  EXPECT_NE(renderError(layer).find("triangles is null"), std::string::npos);

  Mesh broken = scene.sphere;
  broken.triangles(5, 2) = static_cast<int>(broken.vertices.rows());
  layer = scene.layer;
  layer.vertices = &broken.vertices;
  layer.triangles = &broken.triangles;
  EXPECT_NE(renderError(layer).find("triangle 5 corner 2 has vertex index"), std::string::npos)
      << renderError(layer);
  broken.triangles(5, 2) = -1;
  EXPECT_NE(renderError(layer).find("outside [0, "), std::string::npos);

  const cv::Mat grey(8, 8, CV_8UC1, cv::Scalar(9));
  const cv::Mat floats(8, 8, CV_32FC3, cv::Scalar::all(0.5));
  layer = scene.layer;
  layer.texture = &grey;
  EXPECT_NE(renderError(layer).find("texture must be a non-empty CV_8UC3"), std::string::npos)
      << renderError(layer);
  layer.texture = &floats;
  EXPECT_NE(renderError(layer).find("CV_32FC3"), std::string::npos) << renderError(layer);
  layer = scene.layer;
  layer.corner_uvs = nullptr;
  EXPECT_NE(renderError(layer).find("texture needs corner_uvs"), std::string::npos);
  const Eigen::MatrixX2f too_few = scene.uvs.topRows(6);
  layer.corner_uvs = &too_few;
  EXPECT_NE(renderError(layer).find("corner_uvs has 6 rows"), std::string::npos);

  EXPECT_NE(renderError(scene.layer, grey).find("background must be CV_8UC3"), std::string::npos);
  RenderOptions options;
  options.noise_sigma = -1;
  EXPECT_NE(renderError(scene.layer, cv::Mat(), options).find("noise_sigma"), std::string::npos);
  options = RenderOptions();
  options.light_dir_in_cam.setZero();
  EXPECT_THROW(options.Check(), Error);
  options = RenderOptions();
  options.near_plane_m = 0;
  EXPECT_THROW(options.Check(), Error);
  EXPECT_NO_THROW(RenderOptions().Check());
  PinholeCamera camera = axisCamera(64, 48, 50);
  camera.K(2, 0) = 0.1;
  EXPECT_NE(renderError(scene.layer, cv::Mat(), RenderOptions(), camera).find("last row"),
            std::string::npos);
  camera = axisCamera(0, 48, 50);
  EXPECT_NE(renderError(scene.layer, cv::Mat(), RenderOptions(), camera).find("camera size"),
            std::string::npos);
}

}  // namespace
}  // namespace embody
