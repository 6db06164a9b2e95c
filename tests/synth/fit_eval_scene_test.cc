// The eval scenes (synth/fit_eval_scene.h): the mask against the projected naked body, the
// markers against their true points (the posed tracking mesh's anchor vertices and COCO's
// keypoints computed here from the body), the floor truth against the posed soles, the
// stature, the occluded region, the real backdrops, determinism and bad options.
#include "synth/fit_eval_scene.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <iostream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "body/body.h"
#include "body/clothes.h"
#include "body/keypoints.h"
#include "core/error.h"
#include "synth/default_models.h"
#include "synth/makehuman_tracking.h"
#include "tests/support/default_model.h"
#include "tests/support/errors.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

class EvalSceneTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!testing::haveMakehuman()) return;
    data_ = &testing::makehuman();
    topology_ = std::make_unique<TrackingTopology>(buildBodyTrackingTopology(*data_));
    renderer_ = std::make_unique<EvalSceneRenderer>(*data_, *topology_);
  }
  static void TearDownTestSuite() {
    renderer_.reset();
    topology_.reset();
  }
  void SetUp() override { EMBODY_REQUIRE_MAKEHUMAN(); }

  static Subject man() {
    Subject s;
    s.shape.macro.gender = 1;
    s.shape.macro.height = 0.6;
    s.shape.macro.weight = 0.6;
    s.shape.macro.caucasian = 0.6;
    s.shape.macro.african = s.shape.macro.asian = 0.2;
    return s;
  }
  static Subject woman() {
    Subject s;
    s.shape.macro.gender = 0;
    s.shape.macro.age = 0.6;
    s.shape.macro.weight = 0.4;
    return s;
  }
  // Noise-free markers, none dropped.
  static EvalSceneOptions exact() {
    EvalSceneOptions o;
    o.marker_noise_px = 0;
    o.marker_drop = 0;
    return o;
  }
  static Eigen::Vector2d pixelOf(const PinholeCamera& camera, const Eigen::Vector3d& in_cam) {
    const Eigen::Vector3d p = camera.K * in_cam;
    return p.head<2>() / p.z();
  }
  static const ImageMarker* find(const EvalScene& scene, Marker marker) {
    for (const ImageMarker& m : scene.image.markers) {
      if (m.marker == marker) return &m;
    }
    return nullptr;
  }

  static const MakehumanData* data_;
  static std::unique_ptr<TrackingTopology> topology_;
  static std::unique_ptr<EvalSceneRenderer> renderer_;
};
const MakehumanData* EvalSceneTest::data_ = nullptr;
std::unique_ptr<TrackingTopology> EvalSceneTest::topology_;
std::unique_ptr<EvalSceneRenderer> EvalSceneTest::renderer_;

TEST_F(EvalSceneTest, MaskHoldsTheNakedBodyAndGrowsWithClothesAndHair) {
  EvalSceneOptions options = exact();
  options.pose = "standing02";
  const EvalScene naked = renderer_->render(woman(), options);
  options.clothes = {"Coat"};
  options.hair = "afro01";  // rises 3 cm over the scalp on the base mesh
  const EvalScene dressed = renderer_->render(woman(), options);
  ASSERT_EQ(naked.image.mask.type(), CV_8UC1);
  ASSERT_EQ(naked.image.mask.size(), cv::Size(640, 480));
  EXPECT_FALSE(naked.image.K);
  EXPECT_FALSE(naked.image.floor);
  EXPECT_TRUE(naked.image.valid_region.empty());

  // Every vertex of the naked posed body projects into the mask (a pixel of slack at the
  // outline, where a vertex may fall between pixel centres).
  for (const EvalScene* scene : {&naked, &dressed}) {
    cv::Mat grown;
    cv::dilate(scene->image.mask, grown, cv::Mat::ones(3, 3, CV_8U));
    int outside = 0;
    for (Eigen::Index v = 0; v < scene->posed_tracking.rows(); ++v) {
      const Eigen::Vector2d px = pixelOf(scene->camera, scene->posed_tracking.row(v).transpose());
      const int x = static_cast<int>(std::lround(px.x())),
                y = static_cast<int>(std::lround(px.y()));
      ASSERT_TRUE(x >= 0 && y >= 0 && x < 640 && y < 480) << "vertex " << v << " off the image";
      outside += grown.at<uchar>(y, x) == 0;
    }
    EXPECT_EQ(outside, 0);
  }
  // The same body under clothes and hair: its pixels stay in the mask, which gains more.
  cv::Mat lost = naked.image.mask & ~dressed.image.mask;
  EXPECT_LT(cv::countNonZero(lost), 0.001 * cv::countNonZero(naked.image.mask));
  EXPECT_GT(cv::countNonZero(dressed.image.mask), 1.1 * cv::countNonZero(naked.image.mask));
  // Hair rises above the scalp: mask pixels above the head-top marker's row.
  const ImageMarker* top = find(naked, Marker::kHeadTop);
  ASSERT_NE(top, nullptr);
  const int row = static_cast<int>(std::floor(top->pixel.y())) - 2;
  ASSERT_GT(row, 0);
  const cv::Rect above(0, 0, 640, row);
  EXPECT_LT(cv::countNonZero(naked.image.mask(above)), 10);
  EXPECT_GT(cv::countNonZero(dressed.image.mask(above)), 60);
  // The truth is of the naked body: hair and coat change nothing of it.
  EXPECT_EQ(dressed.truth.height_m, naked.truth.height_m);
  EXPECT_EQ(dressed.truth.weight_kg, naked.truth.weight_kg);
  EXPECT_TRUE(dressed.rest_tracking == naked.rest_tracking);
}

TEST_F(EvalSceneTest, NoiselessMarkersAreTheTruePointsProjections) {
  EvalSceneOptions options = exact();
  options.pose = "standing05";
  options.azimuth_deg = 25;
  options.roll_deg = -7;
  options.clothes = {"male_casualsuit02"};
  const Subject subject = man();
  const EvalScene scene = renderer_->render(subject, options);
  ASSERT_EQ(scene.image.markers.size(), static_cast<size_t>(kMarkerCount));

  // The anchors: the posed tracking mesh's anchor vertices.
  const ModelMarkers& a = renderer_->anchors();
  const int anchor[6] = {a.head_top,  a.left_hand,  a.right_hand,
                         a.left_foot, a.right_foot, a.pelvis};
  // COCO's keypoints from the body itself, placed like the scene's mesh: the same rigid
  // shift takes the posed body (MakeHuman's placement) to the scene's world.
  const ShapedBody body = shapeBody(*data_, subject.shape);
  const BodyPose pose = data_->pose(options.pose);
  const auto transforms = skinningTransforms(data_->skeleton, body.joint_rest, pose);
  Vertices keypoints;
  CocoKeypoints(*data_).posed(body, transforms, keypoints);
  const Vertices posed = topology_->select(poseBody(*data_, body, pose));
  const Eigen::Isometry3d world_from_cam = scene.camera.cam_from_world.inverse();
  const Vertices world = (scene.posed_tracking * world_from_cam.linear().transpose()).rowwise() +
                         world_from_cam.translation().transpose();
  const Eigen::RowVector3d shift = world.row(0) - posed.row(0);
  EXPECT_LT((world - (posed.rowwise() + shift)).cwiseAbs().maxCoeff(), 1e-9);  // rigid shift

  for (size_t i = 0; i < scene.image.markers.size(); ++i) {
    const ImageMarker& m = scene.image.markers[i];
    const int k = static_cast<int>(m.marker);
    EXPECT_EQ(k, static_cast<int>(i));  // in Marker's order
    EXPECT_EQ(m.confidence, 1.0);
    const Eigen::Vector2d truth =
        k < kFirstCocoMarker
            ? pixelOf(scene.camera, scene.posed_tracking.row(anchor[k]).transpose())
            : scene.camera.project((keypoints.row(k - kFirstCocoMarker) + shift).transpose());
    EXPECT_LT((m.pixel - truth).norm(), 1e-6) << markerName(m.marker);
  }
  // Sanity of the definitions: the head top is the highest marker, the feet the lowest.
  const auto y = [&](Marker mk) { return find(scene, mk)->pixel.y(); };
  EXPECT_LT(y(Marker::kHeadTop), y(Marker::kNose));
  EXPECT_GT(y(Marker::kLeftFoot), y(Marker::kLeftKnee));
  EXPECT_GT(y(Marker::kRightFoot), y(Marker::kRightKnee));
  // The pelvis anchor lies on the body: in the mask.
  const Eigen::Vector2d pelvis = find(scene, Marker::kPelvis)->pixel;
  EXPECT_EQ(scene.image.mask.at<uchar>(static_cast<int>(std::lround(pelvis.y())),
                                       static_cast<int>(std::lround(pelvis.x()))),
            255);
}

TEST_F(EvalSceneTest, MarkerNoiseAndDropsAreAsAsked) {
  EvalSceneOptions options;
  options.width = 320;
  options.height = 240;
  options.marker_noise_px = 3.0;
  options.marker_drop = 0.3;
  EvalSceneOptions exact_options = exact();
  exact_options.width = 320;
  exact_options.height = 240;
  const EvalScene truth = renderer_->render(man(), exact_options);
  ASSERT_EQ(truth.image.markers.size(), static_cast<size_t>(kMarkerCount));
  double error_sum = 0, error_sq = 0;
  int given = 0;
  const int seeds = 12;
  for (int seed = 1; seed <= seeds; ++seed) {
    options.seed = seed;
    const EvalScene scene = renderer_->render(man(), options);
    for (const ImageMarker& m : scene.image.markers) {
      const Eigen::Vector2d d = m.pixel - truth.image.markers[static_cast<int>(m.marker)].pixel;
      error_sum += d.norm();
      error_sq += d.squaredNorm();
      ++given;
      EXPECT_TRUE(m.pixel.x() >= -0.5 && m.pixel.y() >= -0.5 && m.pixel.x() <= 319.5 &&
                  m.pixel.y() <= 239.5);
    }
    EXPECT_NO_THROW(checkFitImage(scene.image, "eval scene"));
  }
  // Radial error of 2-D Gaussian noise of s.d. 3: mean 3 sqrt(pi / 2) = 3.76 px, RMS 3 sqrt(2).
  EXPECT_NEAR(error_sum / given, 3.0 * std::sqrt(M_PI / 2), 0.6);
  EXPECT_NEAR(std::sqrt(error_sq / given), 3.0 * std::sqrt(2.0), 0.7);
  const double kept = static_cast<double>(given) / (seeds * kMarkerCount);
  EXPECT_NEAR(kept, 0.7, 0.1);  // 276 draws: s.d. of the fraction 0.028

  // Dropping everything still leaves the minimum.
  options.marker_drop = 1.0;
  EXPECT_EQ(renderer_->render(man(), options).image.markers.size(),
            static_cast<size_t>(kMinEvalMarkers));
  // A close camera sees only part of the body: only markers inside the image are given.
  options.marker_drop = 0;
  options.marker_noise_px = 0;
  options.distance_m = 1.0;
  options.look_at_height_m = 1.6;  // at the shoulders, the face in view
  options.camera_height_m = 1.6;
  const EvalScene close = renderer_->render(man(), options);
  EXPECT_LT(close.image.markers.size(), static_cast<size_t>(kMarkerCount));
  EXPECT_EQ(find(close, Marker::kLeftAnkle), nullptr);
  EXPECT_NE(find(close, Marker::kNose), nullptr);
}

TEST_F(EvalSceneTest, FloorTruthCarriesTheSolesForATiltedRolledCamera) {
  EvalSceneOptions options = exact();
  options.camera_height_m = 2.1;
  options.look_at_height_m = 0.4;
  options.distance_m = 3.0;
  options.roll_deg = 11;
  options.azimuth_deg = -40;
  for (const char* pose : {"rest", "standing02"}) {
    options.pose = pose;
    const EvalScene scene = renderer_->render(woman(), options);
    ASSERT_TRUE(scene.floor.tilt_rad && scene.floor.roll_rad);
    EXPECT_NEAR(*scene.floor.tilt_rad, std::atan2(1.7, 3.0), 1e-12);
    EXPECT_NEAR(*scene.floor.roll_rad, 11 * M_PI / 180, 1e-12);
    EXPECT_EQ(scene.floor.camera_height_m, 2.1);
    // The floor convention against the camera itself: world down in camera coordinates.
    const Eigen::Vector3d down = scene.floor.downInCamera();
    EXPECT_LT((down - scene.camera.cam_from_world.linear() * Eigen::Vector3d(0, -1, 0)).norm(),
              1e-12);
    // The camera's centre: 2.1 m above the floor, 3 m from the root (at the origin).
    const Eigen::Vector3d centre = scene.camera.center_in_world();
    EXPECT_NEAR(centre.y(), 2.1, 1e-12);
    EXPECT_NEAR(std::hypot(centre.x(), centre.z()), 3.0, 1e-12);
    // The soles on the floor plane {p : p . down = camera height}, nothing below it.
    const Eigen::VectorXd depth_below = scene.posed_tracking * down;
    EXPECT_NEAR(depth_below.maxCoeff(), 2.1, 0.004) << pose;
    // The highest point of the head: stature above the floor (the rest pose stands upright).
    if (std::string(pose) == "rest") {
      EXPECT_NEAR(2.1 - depth_below.minCoeff(), scene.truth.height_m, 0.01);
    }
  }
}

TEST_F(EvalSceneTest, RestTrackingStatureIsTheTruth) {
  for (const Subject& subject : {man(), woman()}) {
    EvalSceneOptions options = exact();
    options.hair = "afro01";
    const EvalScene scene = renderer_->render(subject, options);
    ASSERT_EQ(scene.rest_tracking.rows(), topology_->vertexCount());
    ASSERT_EQ(scene.posed_tracking.rows(), topology_->vertexCount());
    const double stature =
        scene.rest_tracking.col(1).maxCoeff() - scene.rest_tracking.col(1).minCoeff();
    EXPECT_NEAR(stature, scene.truth.height_m, 0.01);
    EXPECT_GT(scene.truth.height_m, 1.4);
    EXPECT_LT(scene.truth.height_m, 2.1);
    EXPECT_GT(scene.truth.weight_kg, 35);
    EXPECT_GT(scene.truth.hip_girth_m, 0.7);
  }
}

TEST_F(EvalSceneTest, OccludedLowerBodyLeavesOnlyTheImageAboveTheHips) {
  EvalSceneOptions options = exact();
  const EvalScene full = renderer_->render(man(), options);
  options.occlude_lower_body = true;
  const EvalScene occluded = renderer_->render(man(), options);
  const cv::Mat& valid = occluded.image.valid_region;
  ASSERT_EQ(valid.type(), CV_8UC1);
  ASSERT_EQ(valid.size(), cv::Size(640, 480));
  const double hips_y =
      0.5 * (find(full, Marker::kLeftHip)->pixel.y() + find(full, Marker::kRightHip)->pixel.y());
  for (int y = 0; y < 480; ++y) {
    if (std::abs(y - hips_y) < 1.5) continue;
    const int expected = y < hips_y ? 640 : 0;
    EXPECT_EQ(cv::countNonZero(valid.row(y)), expected) << "row " << y;
  }
  // The occluded part's markers are not given.
  for (Marker m : {Marker::kLeftKnee, Marker::kRightAnkle, Marker::kLeftFoot}) {
    EXPECT_EQ(find(occluded, m), nullptr) << markerName(m);
  }
  EXPECT_NE(find(occluded, Marker::kHeadTop), nullptr);
  EXPECT_TRUE(cv::norm(full.image.mask, occluded.image.mask, cv::NORM_INF) == 0);

  // A rolled, side-on camera: the line follows the body, not the image rows.
  options.roll_deg = 20;
  options.azimuth_deg = 90;
  const EvalScene rolled = renderer_->render(man(), options);
  options.occlude_lower_body = false;
  const EvalScene rolled_full = renderer_->render(man(), options);
  auto at = [&](const EvalScene& s, Marker m) {
    const Eigen::Vector2d p = find(rolled_full, m)->pixel;
    return s.image.valid_region.at<uchar>(static_cast<int>(std::lround(p.y())),
                                          static_cast<int>(std::lround(p.x())));
  };
  EXPECT_EQ(at(rolled, Marker::kHeadTop), 255);
  EXPECT_EQ(at(rolled, Marker::kLeftShoulder), 255);
  EXPECT_EQ(at(rolled, Marker::kLeftKnee), 0);
  EXPECT_EQ(at(rolled, Marker::kRightAnkle), 0);
}

TEST_F(EvalSceneTest, SameSeedSameSceneAndBadOptionsNameTheirField) {
  EvalSceneOptions options;
  options.width = 320;
  options.height = 240;
  options.clothes = {"Tightjeans"};
  options.hair = "short02";
  const EvalScene a = renderer_->render(man(), options);
  const EvalScene b = renderer_->render(man(), options);
  EXPECT_EQ(cv::norm(a.image.image, b.image.image, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(a.image.mask, b.image.mask, cv::NORM_INF), 0);
  ASSERT_EQ(a.image.markers.size(), b.image.markers.size());
  for (size_t i = 0; i < a.image.markers.size(); ++i) {
    EXPECT_EQ(a.image.markers[i].marker, b.image.markers[i].marker);
    EXPECT_EQ(a.image.markers[i].pixel, b.image.markers[i].pixel);
  }
  options.seed = 2;
  const EvalScene c = renderer_->render(man(), options);
  EXPECT_NE(a.image.markers[0].pixel, c.image.markers[0].pixel);

  // Given backdrops are used: a flat one shows in the corner (no sensor noise by default).
  const std::vector<cv::Mat> backdrops = {cv::Mat(240, 320, CV_8UC3, cv::Scalar(10, 200, 30))};
  const EvalScene over = renderer_->render(man(), options, backdrops);
  EXPECT_EQ(over.image.image.at<cv::Vec3b>(0, 0), cv::Vec3b(10, 200, 30));

  auto bad = [&](auto change) {
    EvalSceneOptions o;
    change(o);
    return o;
  };
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.width = 8; })), "width");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.focal_35mm = 0; })), "focal_35mm");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.distance_m = -1; })), "distance_m");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.camera_height_m = 0; })),
                   "camera_height_m");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.marker_drop = 1.5; })),
                   "marker_drop");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.marker_noise_px = -1; })),
                   "marker_noise_px");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.roll_deg = NAN; })), "roll_deg");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.backdrop = -1; })), "backdrop");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.backdrop = 1; }), backdrops),
                   "backdrop 1 outside the 1 backdrops");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.pose = "nope"; })),
                   "unknown pose 'nope'");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.hair = "nope"; })),
                   "unknown hair 'nope'");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.clothes = {"nope"}; })),
                   "unknown clothes 'nope'");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.skin = "nope"; })),
                   "unknown skin 'nope'");
  EXPECT_ERROR_HAS(renderer_->render(man(), bad([](auto& o) { o.render.noise_sigma = -1; })),
                   "noise_sigma");
  TrackingTopology other = *topology_;
  other.full_vertex_count = 100;
  EXPECT_ERROR_HAS((EvalSceneRenderer(*data_, other)), "not of this MakeHuman body");
  ModelMarkers anchors;
  anchors.head_top = topology_->vertexCount();
  EXPECT_ERROR_HAS((EvalSceneRenderer(*data_, *topology_, anchors)), "anchor vertex");
}

// A rolled camera sees the backdrop turned with the world: a backdrop's horizontal edge
// stays parallel to the image of the horizon (far points at the camera's height).
TEST_F(EvalSceneTest, RolledCameraTurnsTheBackdropWithTheWorld) {
  cv::Mat halves(240, 320, CV_8UC3, cv::Scalar(0, 0, 0));
  halves.rowRange(120, 240).setTo(cv::Scalar(255, 255, 255));
  EvalSceneOptions options = exact();
  options.width = 320;
  options.height = 240;
  options.roll_deg = 12;
  options.distance_m = 8;  // the body small, the edge clear at the sides
  const EvalScene scene = renderer_->render(man(), options, {halves});
  // The edge's row in columns 20 and 60 (left of the body): the first bright pixel.
  auto edge = [&](int x) {
    for (int y = 0; y < 240; ++y) {
      if (scene.image.image.at<cv::Vec3b>(y, x)[0] > 127) return y;
    }
    return -1;
  };
  const int x0 = 10, x1 = 70;
  ASSERT_GT(edge(x0), 0);
  ASSERT_GT(edge(x1), 0);
  const double slope = static_cast<double>(edge(x1) - edge(x0)) / (x1 - x0);
  const Eigen::Vector3d eye = scene.camera.center_in_world();
  const Eigen::Vector2d a = scene.camera.project(eye + Eigen::Vector3d(-1000, 0, -1000));
  const Eigen::Vector2d b = scene.camera.project(eye + Eigen::Vector3d(1000, 0, -1000));
  const double horizon = (b.y() - a.y()) / (b.x() - a.x());
  EXPECT_NEAR(std::atan(slope), std::atan(horizon), 0.03);
  EXPECT_GT(std::abs(horizon), 0.15);  // tan 12 degrees = 0.21: it does turn
}

TEST_F(EvalSceneTest, EveryHairProxyLoadsAndSitsOnTheHead) {
  ASSERT_EQ(data_->hair_names.size(), 22u);
  const ShapedBody body = shapeBody(*data_, man().shape);
  const Vertices joints = body.joint_rest;
  double neck_y = 0;
  for (size_t n = 0; n < data_->skeleton.nodes.size(); ++n) {
    if (data_->skeleton.nodes[n].name == "neck01____head") neck_y = joints(n, 1);
  }
  ASSERT_GT(neck_y, 0.5);  // MakeHuman's placement: the body's middle at y = 0
  for (const std::string& name : data_->hair_names) {
    const ClothesProxy hair = data_->loadHair(name);
    ASSERT_GT(hair.triangles.rows(), 0) << name;
    const DressedGarment fitted = fitGarment(*data_, hair, body.rest_vertices);
    ASSERT_TRUE(fitted.rest_vertices.allFinite()) << name;
    // Hair (and beards) hang at most to the chest and rise well above the neck.
    EXPECT_GT(fitted.rest_vertices.col(1).maxCoeff(), neck_y + 0.05) << name;
    EXPECT_GT(fitted.rest_vertices.col(1).mean(), neck_y - 0.3) << name;
  }
  EXPECT_ERROR_HAS(data_->loadHair("Coat"), "unknown hair 'Coat'");
}

// The stand-in anchors (ModelMarkers' rule on the unshaped base mesh) against the default
// model's own (its template is the mean training subject), when the set-up made one.
TEST_F(EvalSceneTest, AnchorsMatchTheDefaultModelsWhenPresent) {
  EMBODY_REQUIRE_DEFAULT_MODEL();
  const BilinearModel& model = *loadedDefaultModel();
  if (model.vertexCount() != topology_->vertexCount()) {
    GTEST_SKIP() << "the default model has another topology";
  }
  const Vertices base = topology_->select(data_->mesh.vertices);
  const ModelMarkers mine = renderer_->anchors(), theirs = model.markers();
  const int a[6] = {mine.head_top,  mine.left_hand,  mine.right_hand,
                    mine.left_foot, mine.right_foot, mine.pelvis};
  const int b[6] = {theirs.head_top,  theirs.left_hand,  theirs.right_hand,
                    theirs.left_foot, theirs.right_foot, theirs.pelvis};
  for (int i = 0; i < 6; ++i) {
    // Measured: the head top, hands and pelvis the same vertices, the toe tips 2.9 cm apart
    // (the mean subject's feet are longer than the base mesh's).
    EXPECT_LT((base.row(a[i]) - base.row(b[i])).norm(), 0.04) << "anchor " << i;
  }
}

TEST_F(EvalSceneTest, RealBackdropsWhenTheSharedDataHasThem) {
  const std::filesystem::path dir = testing::sharedDataDir();
  if (dir.empty() || !std::filesystem::exists(dir / "real/walk_hall.mp4")) {
    GTEST_SKIP() << "no ../shared/data/real";
  }
  const std::vector<cv::Mat> backdrops = realBackdrops(dir, 320, 240);
  ASSERT_EQ(backdrops.size(), 2u);
  for (const cv::Mat& b : backdrops) {
    EXPECT_EQ(b.type(), CV_8UC3);
    EXPECT_EQ(b.size(), cv::Size(320, 240));
  }
  // The hall: like its frames where nobody is (frame 0: the walker has not come in yet),
  // unlike frame 60 where the walker is (mid-hall).
  cv::VideoCapture capture((dir / "real/walk_hall.mp4").string());
  auto changedFrom = [&](int index, double& mean_difference) {
    cv::Mat frame;
    for (int f = 0; f <= index; ++f) EXPECT_TRUE(capture.read(frame));
    const double scale = std::max(320.0 / frame.cols, 240.0 / frame.rows);
    cv::Mat scaled, diff, grey;
    cv::resize(frame, scaled, cv::Size(), scale, scale, cv::INTER_AREA);
    cv::absdiff(backdrops[0],
                scaled(cv::Rect((scaled.cols - 320) / 2, (scaled.rows - 240) / 2, 320, 240)), diff);
    cv::cvtColor(diff, grey, cv::COLOR_BGR2GRAY);
    mean_difference = cv::mean(grey)[0];
    return cv::countNonZero(grey > 40) / (320.0 * 240.0);
  };
  double mean0 = 0, mean60 = 0;
  const double changed0 = changedFrom(0, mean0);
  const double changed60 = changedFrom(59, mean60);  // frames 1..60 read
  EXPECT_LT(changed0, 0.002);
  EXPECT_LT(mean0, 6);
  EXPECT_GT(changed60, 0.003);  // the walker, about 1/10 of the frame's height
  EXPECT_LT(changed60, 0.1);    // the hall itself is the same
  // The photo: the person gone (the source's background is black).
  const cv::Mat photo = cv::imread((dir / "real/ryota.png").string(), cv::IMREAD_COLOR);
  const cv::Mat mask = cv::imread((dir / "real/ryota_mask.png").string(), cv::IMREAD_GRAYSCALE);
  cv::Mat photo_small, mask_small;
  const double s = std::max(320.0 / photo.cols, 240.0 / photo.rows);
  cv::resize(photo, photo_small, cv::Size(), s, s, cv::INTER_AREA);
  cv::resize(mask, mask_small, cv::Size(), s, s, cv::INTER_NEAREST);
  const cv::Rect crop((photo_small.cols - 320) / 2, (photo_small.rows - 240) / 2, 320, 240);
  const cv::Mat person = mask_small(crop) > 127;
  ASSERT_GT(cv::countNonZero(person), 1000);
  EXPECT_GT(cv::mean(photo_small(crop), person)[1], 40);
  EXPECT_LT(cv::mean(backdrops[1], person)[1], 15);
  EXPECT_TRUE(realBackdrops(testing::scratchDir(), 320, 240).empty());
}

// Not a check: the time of one scene, for the report (the eval renders ~100).
TEST_F(EvalSceneTest, TimePerScene) {
  EvalSceneOptions options;
  options.pose = "standing02";
  options.clothes = {"male_casualsuit01", "shoes01"};
  options.hair = "short02";
  renderer_->render(man(), options);  // proxies and textures cached
  const int n = 3;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i) {
    options.seed = i + 1;
    renderer_->render(man(), options);
  }
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / n;
  std::cout << "[ timing ] eval scene 640x480, suit + shoes + hair: " << ms << " ms\n";
  SUCCEED();
}

}  // namespace
}  // namespace embody
