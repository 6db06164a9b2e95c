#include "tracker/silhouette_correspondences.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <set>
#include <utility>
#include <vector>

#include "tests/support/errors.h"
#include "tests/support/primitives.h"
#include "tracker/model_silhouette.h"
#include "tracker/silhouette.h"

namespace embody {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRadius = 0.5;  // metres

// Looking along world +z, 300 px per metre: a 0.5 m sphere at the origin is a 150 px disc
// about (320, 240).
ImageCamera orthographicCamera() {
  return ImageCamera::orthographic(640, 480, Eigen::Matrix3d::Identity(), 300.0, {320.0, 240.0});
}

// At the world origin looking along +z, f = 500 px.
ImageCamera perspectiveCamera() {
  return ImageCamera::perspective(PinholeCamera::fromFocal(640, 480, 500.0));
}

Eigen::Vector3d cameraCentre(const ImageCamera& camera) {
  return camera.cam_from_world.inverse().translation();
}

// Oracle mask: pixels whose viewing ray meets the sphere (independent of the rasteriser).
cv::Mat sphereMask(const ImageCamera& camera, const Eigen::Vector3d& centre, double radius) {
  cv::Mat mask(camera.height, camera.width, CV_8UC1);
  for (int y = 0; y < camera.height; ++y) {
    for (int x = 0; x < camera.width; ++x) {
      const ViewRay ray = camera.ray(Eigen::Vector2d(x, y));
      const Eigen::Vector3d to_centre = centre - ray.origin;
      const double along = to_centre.dot(ray.direction);
      const double miss2 = to_centre.squaredNorm() - along * along;
      mask.at<uint8_t>(y, x) = miss2 <= radius * radius ? 255 : 0;
    }
  }
  return mask;
}

// The sphere's true limb (the circle where viewing rays graze it), sampled at n angles.
std::vector<Eigen::Vector3d> limbPoints(const ImageCamera& camera, const Eigen::Vector3d& centre,
                                        double radius, int n) {
  Eigen::Vector3d u;
  Eigen::Vector3d circle_centre;
  double rho;
  if (camera.isPerspective()) {
    const Eigen::Vector3d to_centre = centre - cameraCentre(camera);
    const double d = to_centre.norm();
    u = to_centre / d;
    circle_centre = centre - (radius * radius / d) * u;
    rho = radius * std::sqrt(1 - radius * radius / (d * d));
  } else {
    u = camera.viewDirection(centre);
    circle_centre = centre;
    rho = radius;
  }
  const Eigen::Vector3d e1 = u.unitOrthogonal(), e2 = u.cross(e1);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < n; ++i) {
    const double t = 2 * kPi * i / n;
    points.push_back(circle_centre + rho * (std::cos(t) * e1 + std::sin(t) * e2));
  }
  return points;
}

// The sphere's exact image silhouette: projected limb points with outward normals from
// the projected curve's tangent (central differences), about 1 px apart.
Silhouette analyticSilhouette(const ImageCamera& camera, const Eigen::Vector3d& centre,
                              double radius, int n = 1000) {
  const std::vector<Eigen::Vector3d> limb = limbPoints(camera, centre, radius, n);
  const Eigen::Vector2d inside = camera.project(centre);
  Silhouette silhouette;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d p = camera.project(limb[i]);
    const Eigen::Vector2d tangent =
        camera.project(limb[(i + 1) % n]) - camera.project(limb[(i + n - 1) % n]);
    Eigen::Vector2d normal = Eigen::Vector2d(tangent.y(), -tangent.x()).normalized();
    if (normal.dot(p - inside) < 0) normal = -normal;
    silhouette.points_px.push_back(p.cast<float>());
    silhouette.normals.push_back(normal.cast<float>());
  }
  return silhouette;
}

// Unit normal of the true sphere at v, and the camera's view direction there.
double cosineToView(const ImageCamera& camera, const Eigen::Vector3d& centre,
                    const Eigen::Vector3d& v) {
  const Eigen::Vector3d view = camera.isPerspective()
                                   ? Eigen::Vector3d((v - cameraCentre(camera)).normalized())
                                   : Eigen::Vector3d::UnitZ();
  return (v - centre).normalized().dot(view);
}

double angleOf(const Eigen::Vector2d& d) { return std::atan2(d.y(), d.x()); }

void expectOutlineIsTheLimb(const ImageCamera& camera, const Eigen::Vector3d& centre,
                            double projected_radius_px) {
  const Mesh sphere = icosphere(20, kRadius, centre);
  ModelSilhouette model;
  model.compute(sphere.vertices, sphere.triangles, camera);
  const auto& outline = model.outline();
  // A limb about 2 pi r long, vertices about 3 degrees (r / 20 at frequency 20) apart.
  ASSERT_GT(outline.size(), 60u);
  EXPECT_GE(model.rimVertexCount(), static_cast<int>(outline.size()));
  const Eigen::Vector2d projected_centre = camera.project(centre);
  std::vector<double> angles;
  for (const OutlineVertex& o : outline) {
    const Eigen::Vector3d v = sphere.vertices.row(o.vertex);
    // On the limb within the mesh's resolution (an edge spans about 3.5 degrees): the true
    // normal is perpendicular to the view direction; nothing from the visible front.
    EXPECT_LT(std::abs(cosineToView(camera, centre, v)), 0.1) << o.vertex;
    EXPECT_LT((o.pixel - camera.project(v)).norm(), 1e-9);
    EXPECT_NEAR(o.normal.norm(), 1.0, 1e-12);
    const Eigen::Vector2d radial = (o.pixel - projected_centre).normalized();
    EXPECT_GT(o.normal.dot(radial), 0.95) << o.vertex;
    EXPECT_NEAR((o.pixel - projected_centre).norm(), projected_radius_px, 2.0);
    angles.push_back(angleOf(o.pixel - projected_centre));
  }
  // The outline goes all the way round.
  std::sort(angles.begin(), angles.end());
  double gap = angles.front() + 2 * kPi - angles.back();
  for (size_t i = 1; i < angles.size(); ++i) gap = std::max(gap, angles[i] - angles[i - 1]);
  EXPECT_LT(gap, 10 * kPi / 180);

  // The footprint: pi r^2 and the oracle mask of the true sphere.
  const cv::Mat truth = sphereMask(camera, centre, kRadius);
  const double area = cv::countNonZero(model.mask());
  const double disc = kPi * projected_radius_px * projected_radius_px;
  EXPECT_NEAR(area / disc, 1.0, 0.03);
  // The mesh is inscribed in the sphere: its footprint is a little smaller.
  EXPECT_GT(silhouetteIoU(model.mask(), truth), 0.97);

  // Half resolution: each mask pixel is a 2x2 block.
  ModelSilhouetteOptions half;
  half.mask_downscale = 2;
  ModelSilhouette coarse;
  coarse.compute(sphere.vertices, sphere.triangles, camera, half);
  EXPECT_EQ(coarse.mask().cols, 320);
  EXPECT_EQ(coarse.mask().rows, 240);
  EXPECT_NEAR(4.0 * cv::countNonZero(coarse.mask()) / disc, 1.0, 0.04);
  EXPECT_GT(coarse.outline().size(), outline.size() / 2);
  for (const OutlineVertex& o : coarse.outline()) {
    EXPECT_LT(std::abs(cosineToView(camera, centre, sphere.vertices.row(o.vertex))), 0.15);
  }
}

TEST(ModelSilhouetteTest, SphereOutlineIsTheLimbOrthographic) {
  expectOutlineIsTheLimb(orthographicCamera(), Eigen::Vector3d(0, 0, 2), 150.0);
}

TEST(ModelSilhouetteTest, SphereOutlineIsTheLimbPerspective) {
  const double d = 3.0;
  // A sphere on the axis images to a circle of radius f tan(asin(r / d)).
  expectOutlineIsTheLimb(perspectiveCamera(), Eigen::Vector3d(0, 0, d),
                         500.0 * kRadius / std::sqrt(d * d - kRadius * kRadius));
}

// Off the axis the sphere images to an ellipse; each outline normal must be the normal of
// the projected true limb (from finite differences along it), not merely roughly radial.
TEST(ModelSilhouetteTest, PerspectiveOutlineNormalsFollowTheProjectedLimb) {
  const ImageCamera camera = perspectiveCamera();
  const Eigen::Vector3d centre(1.2, -0.5, 2.5);
  const Mesh sphere = icosphere(24, kRadius, centre);
  ModelSilhouette model;
  model.compute(sphere.vertices, sphere.triangles, camera);
  const Silhouette limb = analyticSilhouette(camera, centre, kRadius, 7200);
  ASSERT_GT(model.outline().size(), 60u);
  double worst_deg = 0;
  for (const OutlineVertex& o : model.outline()) {
    size_t nearest = 0;
    for (size_t i = 1; i < limb.points_px.size(); ++i) {
      if ((limb.points_px[i].cast<double>() - o.pixel).squaredNorm() <
          (limb.points_px[nearest].cast<double>() - o.pixel).squaredNorm()) {
        nearest = i;
      }
    }
    EXPECT_LT((limb.points_px[nearest].cast<double>() - o.pixel).norm(), 1.0);
    const double cosine = std::clamp(o.normal.dot(limb.normals[nearest].cast<double>()), -1.0, 1.0);
    worst_deg = std::max(worst_deg, std::acos(cosine) * 180 / kPi);
  }
  // The mesh's vertex normals are within about half an edge's angle of the true normal.
  EXPECT_LT(worst_deg, 3.0);
}

// Two overlapping spheres: rim vertices of the far one behind the near one, and the near
// one's limb where it lies inside the far one's footprint, are not on the outline.
TEST(ModelSilhouetteTest, HiddenRimVerticesAreNotOnTheOutline) {
  const ImageCamera camera = orthographicCamera();
  const Eigen::Vector3d near_centre(-0.2, 0, 1), far_centre(0.3, 0.1, 2);
  const Mesh a = icosphere(20, kRadius, near_centre), b = icosphere(20, kRadius, far_centre);
  Mesh both;
  both.vertices.resize(a.vertices.rows() + b.vertices.rows(), 3);
  both.vertices << a.vertices, b.vertices;
  both.triangles.resize(a.triangles.rows() + b.triangles.rows(), 3);
  both.triangles << a.triangles, (b.triangles.array() + static_cast<int>(a.vertices.rows()));
  ModelSilhouette model;
  model.compute(both.vertices, both.triangles, camera);
  const double r_px = 150.0;
  const Eigen::Vector2d pa = camera.project(near_centre), pb = camera.project(far_centre);
  // Depth of a point inside a disc: how far inside (pixels), negative outside.
  const auto inside = [&](const Eigen::Vector2d& p, const Eigen::Vector2d& c) {
    return r_px - (p - c).norm();
  };
  int hidden_candidates = 0;
  for (Eigen::Index v = 0; v < both.vertices.rows(); ++v) {
    const bool in_a = v < a.vertices.rows();
    const Eigen::Vector3d x = both.vertices.row(v);
    const Eigen::Vector2d p = camera.project(x);
    if (std::abs(cosineToView(camera, in_a ? near_centre : far_centre, x)) < 0.03 &&
        inside(p, in_a ? pb : pa) > 5)
      ++hidden_candidates;
  }
  ASSERT_GT(hidden_candidates, 20);  // the test has limb vertices to reject
  int from_a = 0, from_b = 0;
  for (const OutlineVertex& o : model.outline()) {
    const bool in_a = o.vertex < a.vertices.rows();
    (in_a ? from_a : from_b)++;
    EXPECT_LT(inside(o.pixel, in_a ? pb : pa), 2.0) << o.vertex;  // on the union's outline
    EXPECT_LT(std::abs(cosineToView(camera, in_a ? near_centre : far_centre,
                                    both.vertices.row(o.vertex))),
              0.1);
  }
  EXPECT_GT(from_a, 30);
  EXPECT_GT(from_b, 30);
}

// Brute force: the nearest compatible partner within the distance, or -1.
int bruteNearest(const Eigen::Vector2d& p, const Eigen::Vector2d& normal,
                 const std::vector<Eigen::Vector2d>& points,
                 const std::vector<Eigen::Vector2d>& normals, double max_distance, double cos_max) {
  int best = -1;
  double best_d = max_distance;
  for (size_t i = 0; i < points.size(); ++i) {
    const double d = (points[i] - p).norm();
    if (d < best_d && normal.dot(normals[i]) > cos_max) {
      best = static_cast<int>(i);
      best_d = d;
    }
  }
  return best;
}

struct ShiftedSphere {
  ImageCamera camera;
  Mesh mesh;
  ModelSilhouette model;
  Eigen::Vector3d centre, true_centre;
  Silhouette image;
};

// The model sphere at `centre`; the image silhouette of the same sphere moved by
// `shift_px` pixels along image x (at the sphere's depth).
ShiftedSphere shiftedSphere(const ImageCamera& camera, const Eigen::Vector3d& centre,
                            double shift_px) {
  ShiftedSphere s;
  s.camera = camera;
  s.centre = centre;
  s.mesh = icosphere(20, kRadius, centre);
  s.model.compute(s.mesh.vertices, s.mesh.triangles, camera);
  const double metres_per_px =
      camera.isPerspective() ? centre.z() / camera.K(0, 0) : 1.0 / camera.scale_px_per_m;
  s.true_centre = centre + Eigen::Vector3d(shift_px * metres_per_px, 0, 0);
  s.image = analyticSilhouette(camera, s.true_centre, kRadius);
  return s;
}

TEST(SilhouetteCorrespondencesTest, ShiftedSpherePairsAlongTheShiftWithTheRightSign) {
  const double k = 6.0;
  ShiftedSphere s = shiftedSphere(orthographicCamera(), Eigen::Vector3d(0, 0, 2), k);
  CorrespondenceOptions options;
  options.reverse = false;
  const auto pairs =
      findSilhouetteCorrespondences(s.model.outline(), s.image, s.camera, {}, options);
  EXPECT_EQ(pairs.size(), s.model.outline().size());  // every outline vertex finds a partner
  const Eigen::Vector2d c = s.camera.project(s.centre);
  int outside = 0, inside = 0;
  for (const SilhouetteCorrespondence& p : pairs) {
    // The circle moved by k along x: at angle t the model is k cos t inside the image's
    // circle (to first order in k / r), so the signed distance is -k cos t.
    const Eigen::Vector2d radial = (p.model_px - c).normalized();
    const double expected = -k * radial.x();
    EXPECT_NEAR(p.signed_distance_px, expected, 0.5) << p.vertex;
    EXPECT_NEAR(p.signed_distance_px, p.image_normal.dot(p.model_px - p.image_px), 1e-12);
    EXPECT_NEAR((p.image_px - p.model_px).norm(), std::abs(expected), 0.6);
    EXPECT_EQ(p.weight, 1.0);
    EXPECT_EQ(p.image_px, s.image.points_px[p.image_point].cast<double>());
    if (expected > 1) ++outside;
    if (expected < -1) ++inside;
  }
  EXPECT_GT(outside, 20);
  EXPECT_GT(inside, 20);
}

// The grid search against brute force, both directions, and no pair twice.
TEST(SilhouetteCorrespondencesTest, MatchesBruteForceBothWays) {
  ShiftedSphere s = shiftedSphere(orthographicCamera(), Eigen::Vector3d(0.1, -0.05, 2), 9.0);
  CorrespondenceOptions options;
  options.max_distance_px = 7.0;  // some outline vertices are farther than that
  options.max_normal_angle_deg = 25.0;
  options.reverse_weight = 0.5;
  SilhouetteMatcher matcher;
  matcher.setImage(s.image, s.camera, {}, options);
  std::vector<SilhouetteCorrespondence> pairs;
  matcher.match(s.model.outline(), pairs);
  matcher.match(s.model.outline(), pairs);  // a second call gives the same

  std::vector<Eigen::Vector2d> image_px, image_n, model_px, model_n;
  for (size_t i = 0; i < s.image.points_px.size(); ++i) {
    image_px.push_back(s.image.points_px[i].cast<double>());
    image_n.push_back(s.image.normals[i].cast<double>().normalized());
  }
  for (const OutlineVertex& o : s.model.outline()) {
    model_px.push_back(o.pixel);
    model_n.push_back(o.normal);
  }
  const double cos_max = std::cos(options.max_normal_angle_deg * kPi / 180);
  std::set<std::pair<int, int>> expected_forward, expected_all;
  for (size_t j = 0; j < model_px.size(); ++j) {
    const int i = bruteNearest(model_px[j], model_n[j], image_px, image_n, 7.0, cos_max);
    if (i < 0) continue;
    expected_forward.insert({s.model.outline()[j].vertex, i});
    expected_all.insert({s.model.outline()[j].vertex, i});
  }
  for (size_t i = 0; i < image_px.size(); ++i) {
    const int j = bruteNearest(image_px[i], image_n[i], model_px, model_n, 7.0, cos_max);
    if (j >= 0) expected_all.insert({s.model.outline()[j].vertex, static_cast<int>(i)});
  }
  ASSERT_LT(expected_forward.size(), model_px.size());  // the distance limit bites
  ASSERT_GT(expected_all.size(), expected_forward.size() + 50);

  std::set<std::pair<int, int>> got, got_forward;
  for (const SilhouetteCorrespondence& p : pairs) {
    EXPECT_TRUE(got.insert({p.vertex, p.image_point}).second) << "duplicate " << p.vertex;
    if (p.weight == 1.0)
      got_forward.insert({p.vertex, p.image_point});
    else
      EXPECT_EQ(p.weight, 0.5);
    EXPECT_LE((p.model_px - p.image_px).norm(), options.max_distance_px);
  }
  EXPECT_EQ(got_forward, expected_forward);
  EXPECT_EQ(got, expected_all);
}

TEST(SilhouetteCorrespondencesTest, InwardImageNormalsGiveNoPairs) {
  ShiftedSphere s = shiftedSphere(orthographicCamera(), Eigen::Vector3d(0, 0, 2), 4.0);
  for (Eigen::Vector2f& n : s.image.normals) n = -n;  // a mirrored silhouette
  EXPECT_TRUE(findSilhouetteCorrespondences(s.model.outline(), s.image, s.camera).empty());
}

TEST(SilhouetteCorrespondencesTest, MaxDistanceIsRespected) {
  const double k = 12.0;
  ShiftedSphere s = shiftedSphere(orthographicCamera(), Eigen::Vector3d(0, 0, 2), k);
  CorrespondenceOptions options;
  options.max_distance_px = 5.0;
  const auto pairs =
      findSilhouetteCorrespondences(s.model.outline(), s.image, s.camera, {}, options);
  ASSERT_FALSE(pairs.empty());
  const Eigen::Vector2d c = s.camera.project(s.centre);
  for (const SilhouetteCorrespondence& p : pairs) {
    EXPECT_LE((p.model_px - p.image_px).norm(), 5.0);
    // Only where the circles are closer than the limit: top and bottom.
    EXPECT_LT(k * std::abs((p.model_px - c).normalized().x()), 5.0 + 0.6);
  }
  options.max_distance_px = 30.0;
  EXPECT_GT(findSilhouetteCorrespondences(s.model.outline(), s.image, s.camera, {}, options).size(),
            2 * pairs.size());
}

void expectPlanesAreTangentToTheTrueSphere(const ImageCamera& camera,
                                           const Eigen::Vector3d& centre) {
  ShiftedSphere s = shiftedSphere(camera, centre, 5.0);
  const auto pairs = findSilhouetteCorrespondences(s.model.outline(), s.image, camera);
  ASSERT_GT(pairs.size(), 100u);
  int signs_checked = 0;
  for (const SilhouetteCorrespondence& p : pairs) {
    const Eigen::Vector3d v = s.mesh.vertices.row(p.vertex);
    const SilhouettePlane plane = silhouettePlane(camera, p, v);
    EXPECT_NEAR(plane.normal.norm(), 1.0, 1e-12);
    // o is on the image point's viewing ray, at the vertex's depth.
    EXPECT_LT((camera.project(plane.point) - p.image_px).norm(), 1e-6);
    EXPECT_NEAR((camera.cam_from_world * plane.point).z(), (camera.cam_from_world * v).z(), 1e-9);
    // The plane contains the viewing ray of the image point.
    const ViewRay ray = camera.ray(p.image_px);
    EXPECT_NEAR(plane.normal.dot(ray.direction), 0.0, 1e-9);
    // The back-projected tangent line of the true sphere's outline is tangent to it: the
    // true limb point on the plane's outward normal has nu . (x - o) ~ 0, a point beyond
    // it is positive and the centre is a radius inside.
    const double to_centre = plane.normal.dot(s.true_centre - plane.point);
    EXPECT_NEAR(to_centre, -kRadius, 1e-3 * kRadius);
    const Eigen::Vector3d limb = s.true_centre + kRadius * plane.normal;
    EXPECT_NEAR(plane.normal.dot(limb - plane.point), 0.0, 1e-3 * kRadius);
    EXPECT_GT(plane.normal.dot(limb + 0.01 * plane.normal - plane.point), 0.009);
    // The vertex's side of the plane matches the sign of its pixel distance.
    if (std::abs(p.signed_distance_px) > 1.0) {
      ++signs_checked;
      EXPECT_EQ(plane.normal.dot(v - plane.point) > 0, p.signed_distance_px > 0) << p.vertex;
    }
  }
  EXPECT_GT(signs_checked, 50);
}

TEST(SilhouettePlaneTest, TangentToTheTrueSphereOrthographic) {
  ImageCamera camera = orthographicCamera();
  // Any rotation and depth origin.
  camera.cam_from_world.linear() =
      Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 0.5).normalized()).toRotationMatrix();
  camera.cam_from_world.translation() = Eigen::Vector3d(0.3, -0.1, 4.0);
  const Eigen::Vector3d centre = camera.cam_from_world.inverse() * Eigen::Vector3d(0, 0, 2);
  expectPlanesAreTangentToTheTrueSphere(camera, centre);
}

TEST(SilhouettePlaneTest, TangentToTheTrueSpherePerspective) {
  expectPlanesAreTangentToTheTrueSphere(perspectiveCamera(), Eigen::Vector3d(0.4, -0.2, 3.0));
}

// Only the upper part of the person is known (an occluder hides the rest): the image
// mask is cut along the valid region's border, and that cut is no silhouette edge.
TEST(SilhouetteCorrespondencesTest, ValidRegionExcludesTheOccludedPartAndItsBorder) {
  const ImageCamera camera = orthographicCamera();
  const Eigen::Vector3d centre(0, 0, 2);
  const Mesh sphere = icosphere(20, kRadius, centre);
  ModelSilhouette model;
  model.compute(sphere.vertices, sphere.triangles, camera);
  cv::Mat image_mask = sphereMask(camera, centre + Eigen::Vector3d(4.0 / 300, 0, 0), kRadius);
  // Cut where the outline's normals are within 60 degrees of the cut's (downward) normal.
  const int cut_row = 240 + 120;
  image_mask.rowRange(cut_row, 480).setTo(0);
  Silhouette image;
  ASSERT_EQ(extractSilhouette(image_mask, {}, image), SilhouetteStatus::kOk);
  cv::Mat valid = cv::Mat::zeros(480, 640, CV_8UC1);
  valid.rowRange(0, cut_row).setTo(255);

  // Without the valid region the cut attracts pairs: the test can fail.
  int on_cut = 0;
  for (const auto& p : findSilhouetteCorrespondences(model.outline(), image, camera)) {
    if (p.image_px.y() > cut_row - 1.5) ++on_cut;
  }
  ASSERT_GT(on_cut, 5);

  SilhouetteMatcher matcher;
  matcher.setImage(image, camera, valid);
  std::vector<SilhouetteCorrespondence> pairs;
  matcher.match(model.outline(), pairs);
  ASSERT_GT(pairs.size(), 100u);
  for (const SilhouetteCorrespondence& p : pairs) {
    EXPECT_LT(p.image_px.y(), cut_row - 2.0);  // not along the cut, nor below it
    EXPECT_LT(p.model_px.y(), cut_row - 0.5);  // nothing from the unknown part
  }
  for (int i : matcher.keptImagePoints()) EXPECT_LT(image.points_px[i].y(), cut_row - 2.0f);
  // The image border is not a valid-region border: an all-known region drops nothing.
  matcher.setImage(image, camera, cv::Mat(480, 640, CV_8UC1, cv::Scalar(255)));
  EXPECT_EQ(matcher.keptImagePoints().size(), image.points_px.size());
}

TEST(SilhouetteIoUTest, SelfDisjointAndKnownOverlap) {
  cv::Mat a = cv::Mat::zeros(100, 200, CV_8UC1), b = a.clone(), c = a.clone();
  a(cv::Rect(10, 10, 40, 50)).setTo(255);
  b(cv::Rect(30, 10, 40, 50)).setTo(1);  // any nonzero value counts
  c(cv::Rect(120, 20, 30, 30)).setTo(255);
  EXPECT_DOUBLE_EQ(silhouetteIoU(a, a), 1.0);
  EXPECT_DOUBLE_EQ(silhouetteIoU(a, c), 0.0);
  // Overlap 20 x 50, union 60 x 50.
  EXPECT_DOUBLE_EQ(silhouetteIoU(a, b), 1.0 / 3.0);
  // Only x < 50 known: a has 40 x 50 there, b 20 x 50, all of b inside a.
  cv::Mat valid = cv::Mat::zeros(100, 200, CV_8UC1);
  valid.colRange(0, 50).setTo(255);
  EXPECT_DOUBLE_EQ(silhouetteIoU(a, b, valid), 0.5);
  const cv::Mat empty = cv::Mat::zeros(100, 200, CV_8UC1);
  EXPECT_DOUBLE_EQ(silhouetteIoU(empty, empty), 1.0);
  EXPECT_DOUBLE_EQ(silhouetteIoU(a, empty), 0.0);
}

// Brute force: the mask is exactly the pixel centres inside the triangles (up to centres
// within a hair of an edge), for triangles of all shapes, partly or wholly off the image.
TEST(ModelSilhouetteTest, MaskIsThePixelCentresInsideTheTriangles) {
  // Pixel = world (x, y): scale 1, principal point 0.
  const ImageCamera camera =
      ImageCamera::orthographic(64, 48, Eigen::Matrix3d::Identity(), 1.0, {0.0, 0.0});
  cv::RNG rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    Vertices v(3, 3);
    for (int i = 0; i < 3; ++i) {
      v.row(i) << rng.uniform(-20.0, 84.0), rng.uniform(-20.0, 68.0), 1.0;
    }
    if (trial % 4 == 0) v(1, 1) = v(0, 1);  // a horizontal edge
    Triangles t(1, 3);
    t << 0, 1, 2;
    if (trial % 2) t << 0, 2, 1;  // either orientation fills
    cv::Mat mask;
    renderModelMask(v, t, camera, {}, mask);
    const Eigen::Vector2d a = v.row(0).head<2>(), b = v.row(1).head<2>(), c = v.row(2).head<2>();
    const auto cross = [](const Eigen::Vector2d& p, const Eigen::Vector2d& q,
                          const Eigen::Vector2d& x) {
      return (q - p).x() * (x - p).y() - (q - p).y() * (x - p).x();
    };
    const double area2 = cross(a, b, c);
    for (int y = 0; y < 48; ++y) {
      for (int x = 0; x < 64; ++x) {
        const Eigen::Vector2d p(x, y);
        // Signed distances (pixels) to the three edge lines, positive inside.
        const double d0 = cross(a, b, p) / area2 * std::abs(area2) / (b - a).norm();
        const double d1 = cross(b, c, p) / area2 * std::abs(area2) / (c - b).norm();
        const double d2 = cross(c, a, p) / area2 * std::abs(area2) / (a - c).norm();
        const double inside = std::min({d0, d1, d2});
        if (std::abs(inside) < 1e-6) continue;  // on an edge: either way
        EXPECT_EQ(mask.at<uint8_t>(y, x) != 0, inside > 0) << trial << " " << x << "," << y;
      }
    }
  }
}

// A closed mesh's front faces cover its whole footprint; an open one's do not.
TEST(ModelSilhouetteTest, FrontFacesOnlyKeepsAClosedMeshsFootprint) {
  const ImageCamera camera = orthographicCamera();
  const Mesh sphere = icosphere(12, kRadius, Eigen::Vector3d(0.1, 0, 2));
  ModelSilhouetteOptions front;
  front.front_faces_only = true;
  cv::Mat all, front_only;
  renderModelMask(sphere.vertices, sphere.triangles, camera, {}, all);
  renderModelMask(sphere.vertices, sphere.triangles, camera, front, front_only);
  EXPECT_GT(cv::countNonZero(all), 50000);
  EXPECT_EQ(cv::countNonZero(all != front_only), 0);
  // The grid faces +z, away from this camera (it looks along +z): all back faces.
  const Mesh grid = bumpedGrid(8, 8, 0.1);
  renderModelMask(grid.vertices, grid.triangles, camera, {}, all);
  renderModelMask(grid.vertices, grid.triangles, camera, front, front_only);
  EXPECT_GT(cv::countNonZero(all), 50000);
  EXPECT_EQ(cv::countNonZero(front_only), 0);
}

TEST(ModelSilhouetteTest, PerspectiveSkipsTrianglesBehindTheCamera) {
  const ImageCamera camera = perspectiveCamera();
  // A sphere around the camera: only the half in front can be drawn.
  const Mesh around = icosphere(10, 2.0, Eigen::Vector3d(0, 0, 0));
  ModelSilhouette model;
  model.compute(around.vertices, around.triangles, camera);
  // The front half fills the view; seen from inside every triangle faces away: no rim.
  EXPECT_EQ(cv::countNonZero(model.mask()), 640 * 480);
  EXPECT_TRUE(model.outline().empty());
  // A sphere wholly behind: nothing.
  const Mesh behind = icosphere(10, 0.5, Eigen::Vector3d(0, 0, -3));
  model.compute(behind.vertices, behind.triangles, camera);
  EXPECT_EQ(cv::countNonZero(model.mask()), 0);
  EXPECT_TRUE(model.outline().empty());
  EXPECT_EQ(model.rimVertexCount(), 0);
}

TEST(SilhouetteCorrespondencesTest, BadInputIsAnError) {
  const ImageCamera camera = orthographicCamera();
  const Mesh sphere = icosphere(4, kRadius, Eigen::Vector3d(0, 0, 2));
  ModelSilhouette model;
  EXPECT_ERROR_HAS(model.compute(Vertices(0, 3), sphere.triangles, camera), "empty mesh");
  EXPECT_ERROR_HAS(model.compute(sphere.vertices, Triangles(0, 3), camera), "empty mesh");
  Triangles bad = sphere.triangles;
  bad(3, 1) = static_cast<int>(sphere.vertices.rows());
  EXPECT_ERROR_HAS(model.compute(sphere.vertices, bad, camera), "ModelSilhouette::compute");
  cv::Mat mask;
  EXPECT_ERROR_HAS(renderModelMask(sphere.vertices, bad, camera, {}, mask), "renderModelMask");
  ModelSilhouetteOptions options;
  options.mask_downscale = 0;
  EXPECT_ERROR_HAS(renderModelMask(sphere.vertices, sphere.triangles, camera, options, mask),
                   "mask_downscale");
  options = {};
  options.outline_tolerance_px = 0;
  EXPECT_ERROR_HAS(model.compute(sphere.vertices, sphere.triangles, camera, options),
                   "outline_tolerance_px");

  const cv::Mat a = cv::Mat::zeros(480, 640, CV_8UC1);
  EXPECT_ERROR_HAS(silhouetteIoU(a, cv::Mat::zeros(480, 320, CV_8UC1)), "mask_b's size");
  EXPECT_ERROR_HAS(silhouetteIoU(a, cv::Mat::zeros(480, 640, CV_32FC1)), "mask_b must be");
  EXPECT_ERROR_HAS(silhouetteIoU(a, a, cv::Mat::zeros(10, 10, CV_8UC1)), "valid_region's size");

  Silhouette image = analyticSilhouette(camera, Eigen::Vector3d(0, 0, 2), kRadius, 100);
  SilhouetteMatcher matcher;
  std::vector<SilhouetteCorrespondence> pairs;
  EXPECT_ERROR_HAS(matcher.match({}, pairs), "setImage first");
  EXPECT_ERROR_HAS(matcher.setImage(image, camera, cv::Mat::zeros(240, 320, CV_8UC1)),
                   "valid_region's size 320x240 differs from the camera's 640x480");
  EXPECT_ERROR_HAS(matcher.setImage(image, camera, cv::Mat::zeros(480, 640, CV_16UC1)),
                   "valid_region must be CV_8UC1");
  CorrespondenceOptions bad_options;
  bad_options.max_normal_angle_deg = 0;
  EXPECT_ERROR_HAS(matcher.setImage(image, camera, {}, bad_options), "max_normal_angle_deg");
  bad_options = {};
  bad_options.max_distance_px = -1;
  EXPECT_ERROR_HAS(matcher.setImage(image, camera, {}, bad_options), "max_distance_px");
  image.normals.pop_back();
  EXPECT_ERROR_HAS(matcher.setImage(image, camera), "100 points but 99 normals");
}

}  // namespace
}  // namespace embody
