// The person segmentation (tracker/person_segmentation.h) on drawn scenes with exact truth:
// a figure of ellipses and thick limbs in textured clothes over a room-like backdrop (wall,
// floor, blocks, sensor noise), drawn at twice the resolution and averaged down so that its
// edges are mixed like a camera's. The "fitted model's footprint" is the figure's own mask,
// perturbed the way a fit misses: shrunk, shifted, a forearm missing, no coat. The tests on
// bodies rendered by the synthetic camera are in tests/synth/person_segmentation_test.cc.
#include "tracker/person_segmentation.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <iostream>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "tests/support/errors.h"
#include "tracker/model_silhouette.h"

namespace embody {
namespace {

constexpr int kWidth = 640, kHeight = 480;

struct SceneOptions {
  bool coat = false;    // a long coat, wider than the body: the truth beyond the footprint
  bool akimbo = false;  // the left hand on the hip: a true gap between arm and torso
  bool logo = false;    // a wall-coloured patch on the shirt: a hole GrabCut may cut
  uint64_t seed = 1;
};

struct Scene {
  cv::Mat image;  // CV_8UC3
  cv::Mat truth;  // CV_8UC1 0/255: the person, coat included
  cv::Mat body;   // the person without the coat (what an undressed model would project)
  std::vector<ImageMarker> markers;
  cv::Point left_hand;  // image pixels
};

// Parts of the figure, drawn into a label image.
enum Part : uint8_t { kNone, kSkin, kShirt, kTrousers, kShoes, kCoat, kLogo };

Scene drawScene(const SceneOptions& options) {
  constexpr int k = 2;  // supersampling
  cv::RNG rng(options.seed);
  // Backdrop: a shaded wall, a floor, blocks and frames of random colours, floor boards.
  cv::Mat big(kHeight * k, kWidth * k, CV_8UC3);
  const int horizon = static_cast<int>(big.rows * 0.62);
  const cv::Vec3d wall(rng.uniform(150., 210.), rng.uniform(150., 210.), rng.uniform(150., 210.));
  const cv::Vec3d floor(rng.uniform(70., 130.), rng.uniform(80., 130.), rng.uniform(90., 140.));
  for (int y = 0; y < big.rows; ++y) {
    const bool is_floor = y >= horizon;
    const double shade =
        is_floor ? 0.8 + 0.4 * (y - horizon) / (big.rows - horizon) : 1.05 - 0.25 * y / horizon;
    const cv::Vec3d c = (is_floor ? floor : wall) * shade;
    big.row(y).setTo(cv::Scalar(c[0], c[1], c[2]));
  }
  for (int i = 0; i < 7; ++i) {
    const int w = rng.uniform(kWidth / 20, kWidth / 5) * k;
    const int h = rng.uniform(kHeight / 20, kHeight / 3) * k;
    const cv::Point corner(rng.uniform(0, big.cols - w), rng.uniform(0, horizon - h / 2));
    const cv::Scalar colour(rng.uniform(30, 230), rng.uniform(30, 230), rng.uniform(30, 230));
    cv::rectangle(big, cv::Rect(corner, cv::Size(w, h)), colour, i % 2 ? cv::FILLED : 3 * k);
  }
  for (int x = 0; x < big.cols; x += 50 * k) {
    cv::line(big, {x, horizon}, {x - big.cols / 3 + 2 * x / 3, big.rows}, cv::Scalar(60, 70, 80),
             k);
  }

  // The figure, 640x480 coordinates, about 370 px tall.
  Scene scene;
  cv::Mat parts = cv::Mat::zeros(big.size(), CV_8UC1);
  const auto P = [&](int x, int y) { return cv::Point(x * k, y * k); };
  const auto limb = [&](cv::Point a, cv::Point b, int thickness, Part part) {
    cv::line(parts, P(a.x, a.y), P(b.x, b.y), part, thickness * k);
    cv::circle(parts, P(b.x, b.y), thickness * k / 2, part, cv::FILLED);
  };
  const cv::Point l_shoulder(285, 135), r_shoulder(355, 135), l_hip(300, 265), r_hip(340, 265);
  const cv::Point l_knee(295, 345), r_knee(345, 345), l_ankle(292, 420), r_ankle(350, 420);
  const cv::Point l_elbow = options.akimbo ? cv::Point(235, 200) : cv::Point(262, 215);
  const cv::Point l_wrist = options.akimbo ? cv::Point(290, 250) : cv::Point(255, 292);
  const cv::Point r_elbow(380, 215), r_wrist(392, 290);
  if (options.coat) {
    const std::vector<cv::Point> coat{P(272, 130), P(368, 130), P(392, 360), P(248, 360)};
    cv::fillPoly(parts, std::vector<std::vector<cv::Point>>{coat}, kCoat);
  }
  limb(l_hip, l_knee, 34, kTrousers);
  limb(l_knee, l_ankle, 30, kTrousers);
  limb(r_hip, r_knee, 34, kTrousers);
  limb(r_knee, r_ankle, 30, kTrousers);
  cv::ellipse(parts, P(l_ankle.x - 6, l_ankle.y + 6), cv::Size(20 * k, 9 * k), 0, 0, 360, kShoes,
              cv::FILLED);
  cv::ellipse(parts, P(r_ankle.x + 6, r_ankle.y + 6), cv::Size(20 * k, 9 * k), 0, 0, 360, kShoes,
              cv::FILLED);
  if (options.coat) {  // drawn again: the coat covers the thighs
    const std::vector<cv::Point> coat{P(272, 130), P(368, 130), P(392, 360), P(248, 360)};
    cv::fillPoly(parts, std::vector<std::vector<cv::Point>>{coat}, kCoat);
  }
  cv::ellipse(parts, P(320, 200), cv::Size(44 * k, 78 * k), 0, 0, 360, kShirt, cv::FILLED);
  if (options.logo) cv::circle(parts, P(320, 190), 14 * k, kLogo, cv::FILLED);
  limb({320, 110}, {320, 130}, 22, kSkin);  // neck
  cv::circle(parts, P(320, 82), 27 * k, kSkin, cv::FILLED);
  limb(l_shoulder, l_elbow, 24, kShirt);
  limb(l_elbow, l_wrist, 20, kSkin);
  limb(r_shoulder, r_elbow, 24, kShirt);
  limb(r_elbow, r_wrist, 20, kSkin);
  cv::circle(parts, P(l_wrist.x, l_wrist.y + 10), 12 * k, kSkin, cv::FILLED);
  cv::circle(parts, P(r_wrist.x, r_wrist.y + 10), 12 * k, kSkin, cv::FILLED);

  // Clothes with a weave and folds, skin with a soft shading.
  const cv::Vec3d colour[] = {{0, 0, 0},
                              {120, 150, 205},
                              {170, 90, 40},
                              {120, 80, 50},
                              {30, 30, 35},
                              {60, 110, 150},
                              {wall[0], wall[1], wall[2]}};
  for (int y = 0; y < big.rows; ++y) {
    const uint8_t* p = parts.ptr<uint8_t>(y);
    cv::Vec3b* row = big.ptr<cv::Vec3b>(y);
    for (int x = 0; x < big.cols; ++x) {
      if (!p[x]) continue;
      const double weave = p[x] == kSkin ? 1.0 : 0.9 + 0.1 * std::sin(0.35 * x) * std::cos(0.3 * y);
      const double fold = 0.85 + 0.15 * std::sin(0.021 * x + 0.013 * y);
      const cv::Vec3d c = colour[p[x]] * weave * fold;
      row[x] = cv::Vec3b(cv::saturate_cast<uint8_t>(c[0]), cv::saturate_cast<uint8_t>(c[1]),
                         cv::saturate_cast<uint8_t>(c[2]));
    }
  }
  cv::resize(big, scene.image, cv::Size(kWidth, kHeight), 0, 0, cv::INTER_AREA);
  cv::Mat noise(scene.image.size(), CV_16SC3);
  rng.fill(noise, cv::RNG::NORMAL, 0, 3);
  cv::Mat noisy;
  scene.image.convertTo(noisy, CV_16SC3);
  noisy += noise;
  noisy.convertTo(scene.image, CV_8UC3);

  const auto downMask = [&](const cv::Mat& big_mask) {
    cv::Mat small, binary;
    cv::resize(big_mask, small, cv::Size(kWidth, kHeight), 0, 0, cv::INTER_AREA);
    cv::threshold(small, binary, 127, 255, cv::THRESH_BINARY);
    return binary;
  };
  cv::Mat person;
  cv::compare(parts, kNone, person, cv::CMP_NE);
  scene.truth = downMask(person);
  // The body alone: the figure drawn without the coat (its thighs and torso remain).
  if (options.coat) {
    SceneOptions no_coat = options;
    no_coat.coat = false;
    scene.body = drawScene(no_coat).truth;
  } else {
    scene.body = scene.truth.clone();
  }
  const auto marker = [&](Marker m, cv::Point p) {
    scene.markers.push_back({m, Eigen::Vector2d(p.x, p.y), 1.0});
  };
  marker(Marker::kLeftShoulder, l_shoulder);
  marker(Marker::kRightShoulder, r_shoulder);
  marker(Marker::kLeftElbow, l_elbow);
  marker(Marker::kRightElbow, r_elbow);
  marker(Marker::kLeftWrist, l_wrist);
  marker(Marker::kRightWrist, r_wrist);
  marker(Marker::kLeftHip, l_hip);
  marker(Marker::kRightHip, r_hip);
  marker(Marker::kLeftKnee, l_knee);
  marker(Marker::kRightKnee, r_knee);
  marker(Marker::kLeftAnkle, l_ankle);
  marker(Marker::kRightAnkle, r_ankle);
  scene.left_hand = cv::Point(l_wrist.x, l_wrist.y + 10);
  return scene;
}

// A fit's footprint of `body`: eroded by 3 px, shifted by (4, -3) px, and without the left
// hand and wrist (a limb the fit has not reached).
cv::Mat perturbedFootprint(const Scene& scene) {
  cv::Mat eroded, footprint;
  cv::erode(scene.body, eroded, cv::getStructuringElement(cv::MORPH_ELLIPSE, {7, 7}));
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, 4, 0, 1, -3);
  cv::warpAffine(eroded, footprint, shift, eroded.size(), cv::INTER_NEAREST);
  cv::circle(footprint, scene.left_hand + cv::Point(4, -3), 26, 0, cv::FILLED);
  return footprint;
}

// Pixels of `a` not in `b`.
int countMinus(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat d;
  cv::bitwise_and(a, ~b, d);
  return cv::countNonZero(d);
}

double millisecondsOf(const std::function<void()>& call) {
  const auto t0 = std::chrono::steady_clock::now();
  call();
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// With COCO markers on the limbs (a detector's or a hand-placed skeleton): their segments
// seed the thin limbs the footprint's erosion leaves only probable.
TEST(PersonSegmentationTest, RecoversTheTrueMaskFromAPerturbedFootprint) {
  for (int seed : {1, 2}) {
    SCOPED_TRACE(seed);
    SceneOptions scene_options;
    scene_options.seed = seed;
    const Scene scene = drawScene(scene_options);
    const cv::Mat footprint = perturbedFootprint(scene);
    const double footprint_iou = silhouetteIoU(footprint, scene.truth);
    struct Variant {
      const char* name;
      int work_size_px;
      SegmentationUpsampling upsampling;
    };
    std::vector<Variant> variants{
        {"crop downscaled, local colour", 200, SegmentationUpsampling::kLocalColour},
        {"crop downscaled, GrabCut band", 200, SegmentationUpsampling::kGrabCutBand},
        {"crop downscaled, threshold", 200, SegmentationUpsampling::kThreshold}};
    if (seed == 1) {  // GrabCut on the crop as it is: slower, the same quality
      variants.push_back({"crop, full resolution", 0, SegmentationUpsampling::kThreshold});
    }
    for (const Variant& v : variants) {
      SCOPED_TRACE(v.name);
      PersonSegmentationOptions options;
      options.work_size_px = v.work_size_px;
      options.upsampling = v.upsampling;
      PersonSegmenter segmenter;
      cv::Mat mask;
      const double ms = millisecondsOf([&] {
        segmenter.segment(scene.image, footprint, scene.markers, cv::Mat(), options, mask);
      });
      ASSERT_EQ(mask.type(), CV_8UC1);
      ASSERT_EQ(mask.size(), scene.image.size());
      EXPECT_EQ(cv::countNonZero((mask != 0) & (mask != 255)), 0);
      const double iou = silhouetteIoU(mask, scene.truth);
      std::cout << "seed " << seed << ", " << v.name << ": IoU " << iou << " (footprint "
                << footprint_iou << "), scale " << segmenter.stats().scale << ", " << ms << " ms\n";
      EXPECT_GT(iou, footprint_iou);
      EXPECT_GT(iou, 0.95);
      // The missing hand is found again (it lies within the band).
      const cv::Rect hand(scene.left_hand - cv::Point(8, 8), cv::Size(17, 17));
      EXPECT_GT(cv::countNonZero(mask(hand)), 0.8 * cv::countNonZero(scene.truth(hand)));
      if (v.work_size_px > 0) {
        EXPECT_LT(segmenter.stats().scale, 1.0);
      }
    }
  }
}

// From the footprint alone GrabCut may lose a thin limb whose colour is close to the wall
// behind it (seed 1: skin-coloured forearms before a pink wall), yet it improves on the
// footprint everywhere.
TEST(PersonSegmentationTest, ImprovesOnTheFootprintWithoutMarkers) {
  for (int seed : {1, 2, 3}) {
    SCOPED_TRACE(seed);
    SceneOptions scene_options;
    scene_options.seed = seed;
    const Scene scene = drawScene(scene_options);
    const cv::Mat footprint = perturbedFootprint(scene);
    const double footprint_iou = silhouetteIoU(footprint, scene.truth);
    PersonSegmenter segmenter;
    cv::Mat mask;
    segmenter.segment(scene.image, footprint, {}, mask);
    const double iou = silhouetteIoU(mask, scene.truth);
    std::cout << "seed " << seed << ", no markers: IoU " << iou << " (footprint " << footprint_iou
              << ")\n";
    EXPECT_GT(iou, footprint_iou + 0.05);
  }
}

TEST(PersonSegmentationTest, RecoversACoatOutsideTheFootprint) {
  SceneOptions scene_options;
  scene_options.coat = true;
  const Scene scene = drawScene(scene_options);
  const cv::Mat footprint = perturbedFootprint(scene);
  PersonSegmenter segmenter;
  cv::Mat mask;
  segmenter.segment(scene.image, footprint, {}, mask);
  // The coat beyond the undressed body: how much of it the segmentation finds.
  cv::Mat coat_only;
  cv::bitwise_and(scene.truth, ~scene.body, coat_only);
  const int coat_px = cv::countNonZero(coat_only);
  ASSERT_GT(coat_px, 2000);
  const double found = 1.0 - static_cast<double>(countMinus(coat_only, mask)) / coat_px;
  const double iou = silhouetteIoU(mask, scene.truth);
  const double footprint_iou = silhouetteIoU(footprint, scene.truth);
  std::cout << "coat: " << found * 100 << " % of " << coat_px << " px found, IoU " << iou
            << " (footprint " << footprint_iou << ")\n";
  EXPECT_GT(found, 0.8);
  EXPECT_GT(iou, footprint_iou + 0.05);
  EXPECT_GT(iou, 0.9);
}

TEST(PersonSegmentationTest, StaysWithinTheBandAroundTheFootprint) {
  // A decoy the colour of the shirt far from the person, and one near the arm.
  Scene scene = drawScene({});
  cv::rectangle(scene.image, cv::Rect(30, 40, 60, 120), cv::Scalar(170, 90, 40), cv::FILLED);
  cv::rectangle(scene.image, cv::Rect(440, 180, 40, 60), cv::Scalar(170, 90, 40), cv::FILLED);
  const cv::Mat footprint = perturbedFootprint(scene);
  PersonSegmentationOptions options;
  PersonSegmenter segmenter;
  cv::Mat mask;
  segmenter.segment(scene.image, footprint, scene.markers, cv::Mat(), options, mask);
  // The band by brute force: every pixel outside the footprint within band_margin * extent
  // of a pixel of its outline.
  const cv::Rect box = cv::boundingRect(footprint);
  const double band = options.band_margin * std::max(box.width, box.height);
  std::vector<std::vector<cv::Point>> outlines;
  cv::findContours(footprint.clone(), outlines, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
  std::vector<cv::Point> person;
  cv::findNonZero(mask & ~footprint, person);
  ASSERT_GT(person.size(), 500u);  // the band is used: the forearm, the shift
  int outside_band = 0;
  for (const cv::Point& p : person) {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& outline : outlines) {
      for (const cv::Point& q : outline) best = std::min(best, std::hypot(p.x - q.x, p.y - q.y));
    }
    outside_band += best > band + 1.0;
  }
  EXPECT_EQ(outside_band, 0);
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(30, 40, 60, 120))), 0);
  EXPECT_EQ(cv::countNonZero(mask(cv::Rect(440, 180, 40, 60))), 0);
  EXPECT_GT(silhouetteIoU(mask, scene.truth), 0.95);
}

TEST(PersonSegmentationTest, IsDeterministicAndLeavesTheGlobalRngAlone) {
  const Scene scene = drawScene({});
  const cv::Mat footprint = perturbedFootprint(scene);
  PersonSegmenter a, b;
  cv::Mat first, second, third;
  cv::theRNG().state = 12345;
  a.segment(scene.image, footprint, {}, first);
  EXPECT_EQ(cv::theRNG().state, 12345u);
  cv::theRNG().state = 987654321;  // another global state: the same mask
  a.segment(scene.image, footprint, {}, second);
  b.segment(scene.image, footprint, {}, third);
  EXPECT_EQ(cv::countNonZero(first != second), 0);
  EXPECT_EQ(cv::countNonZero(first != third), 0);
  EXPECT_GT(cv::countNonZero(first), 10000);
}

TEST(PersonSegmentationTest, SeedsFollowTheirDefinition) {
  const Scene scene = drawScene({});
  const cv::Mat footprint = perturbedFootprint(scene);
  PersonSegmentationOptions options;
  options.work_size_px = 0;  // seeds at the image's scale: compare pixel by pixel
  PersonSegmenter segmenter;
  cv::Mat mask;
  segmenter.segment(scene.image, footprint, options, mask);
  const PersonSegmentationStats& stats = segmenter.stats();
  const cv::Mat& seeds = segmenter.seeds();
  ASSERT_EQ(seeds.size(), stats.crop.size());
  EXPECT_DOUBLE_EQ(stats.scale, 1.0);
  EXPECT_EQ(stats.footprint_px, cv::countNonZero(footprint));
  const cv::Rect box = cv::boundingRect(footprint);
  const double extent = std::max(box.width, box.height);
  EXPECT_TRUE((box & stats.crop) == box);
  // Seeds against erosions and dilations by discs (an independent morphology).
  const auto disc = [](double r) {
    const int n = 2 * static_cast<int>(std::floor(r)) + 1;
    return cv::getStructuringElement(cv::MORPH_ELLIPSE, {n, n});
  };
  cv::Mat deep, core, band;
  cv::erode(footprint, deep, disc(options.sure_foreground_erosion * extent + 2));
  cv::erode(footprint, core, disc(options.probable_foreground_erosion * extent + 2));
  cv::dilate(footprint, band, disc(options.band_margin * extent - 2));
  int wrong = 0, checked = 0;
  for (int y = 0; y < seeds.rows; ++y) {
    for (int x = 0; x < seeds.cols; ++x) {
      const cv::Point p(x + stats.crop.x, y + stats.crop.y);
      const uint8_t s = seeds.at<uint8_t>(y, x);
      if (deep.at<uint8_t>(p)) {
        ++checked, wrong += s != cv::GC_FGD;
      } else if (core.at<uint8_t>(p)) {
        ++checked, wrong += s != cv::GC_FGD && s != cv::GC_PR_FGD;
      } else if (!footprint.at<uint8_t>(p) && band.at<uint8_t>(p)) {
        ++checked, wrong += s != cv::GC_PR_BGD;
      }
    }
  }
  EXPECT_GT(checked, 50000);
  EXPECT_LT(wrong, checked / 200);  // only the discs' discretisation differs
  EXPECT_EQ(stats.sure_foreground_px + stats.probable_foreground_px + stats.probable_background_px +
                stats.sure_background_px,
            seeds.rows * seeds.cols);
  EXPECT_GT(stats.sure_background_px, 0);
  EXPECT_EQ(stats.mask_px, cv::countNonZero(mask));
}

TEST(PersonSegmentationTest, MarkersSeedTheirLimbsWithinTheBand) {
  const Scene scene = drawScene({});
  const cv::Mat footprint = perturbedFootprint(scene);
  const PersonSegmentationOptions options;
  PersonSegmenter segmenter;
  cv::Mat mask;
  // The left forearm, missing from the footprint: its elbow-wrist segment is seeded.
  const ImageMarker elbow = scene.markers[2], wrist = scene.markers[4];
  ASSERT_EQ(elbow.marker, Marker::kLeftElbow);
  ASSERT_EQ(wrist.marker, Marker::kLeftWrist);
  const auto toWork = [&](const Eigen::Vector2d& pixel) {
    const PersonSegmentationStats& stats = segmenter.stats();
    return cv::Point(
        static_cast<int>(std::lround((pixel.x() - stats.crop.x + 0.5) * stats.scale - 0.5)),
        static_cast<int>(std::lround((pixel.y() - stats.crop.y + 0.5) * stats.scale - 0.5)));
  };
  const auto seedAt = [&](const Eigen::Vector2d& pixel) {
    return segmenter.seeds().at<uint8_t>(toWork(pixel));
  };
  const Eigen::Vector2d on_forearm = 0.2 * elbow.pixel + 0.8 * wrist.pixel;
  const cv::Point forearm_px(static_cast<int>(on_forearm.x()), static_cast<int>(on_forearm.y()));
  ASSERT_EQ(footprint.at<uint8_t>(forearm_px), 0);
  segmenter.segment(scene.image, footprint, {}, cv::Mat(), options, mask);
  EXPECT_NE(seedAt(on_forearm), cv::GC_FGD);
  segmenter.segment(scene.image, footprint, scene.markers, cv::Mat(), options, mask);
  EXPECT_EQ(seedAt(on_forearm), cv::GC_FGD);
  EXPECT_EQ(mask.at<uint8_t>(forearm_px), 255);
  // Unconfident markers are ignored.
  std::vector<ImageMarker> doubtful{elbow, wrist};
  doubtful[1].confidence = 0.2;
  segmenter.segment(scene.image, footprint, doubtful, cv::Mat(), options, mask);
  EXPECT_NE(seedAt(on_forearm), cv::GC_FGD);
  // A wrist far away: its segment seeds only within the band (distances by OpenCV's exact
  // Euclidean transform at full resolution).
  std::vector<ImageMarker> far{elbow, wrist};
  far[1].pixel = Eigen::Vector2d(60, 40);
  segmenter.segment(scene.image, footprint, far, cv::Mat(), options, mask);
  cv::Mat distance;
  cv::distanceTransform(footprint == 0, distance, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  const PersonSegmentationStats& stats = segmenter.stats();
  const cv::Rect box = cv::boundingRect(footprint);
  const double band = options.band_margin * std::max(box.width, box.height);
  int seeded = 0, beyond = 0;
  for (double t = 0; t <= 1; t += 0.002) {
    const Eigen::Vector2d p = (1 - t) * elbow.pixel + t * far[1].pixel;
    if (!stats.crop.contains(cv::Point(static_cast<int>(p.x()), static_cast<int>(p.y())))) continue;
    if (seedAt(p) != cv::GC_FGD) continue;
    ++seeded;
    beyond += distance.at<float>(static_cast<int>(p.y()), static_cast<int>(p.x())) >
              band + 2 / stats.scale;
  }
  EXPECT_GT(seeded, 20);
  EXPECT_EQ(beyond, 0);
}

TEST(PersonSegmentationTest, NothingOutsideTheValidRegion) {
  const Scene scene = drawScene({});
  const cv::Mat footprint = perturbedFootprint(scene);
  cv::Mat valid = cv::Mat::zeros(scene.image.size(), CV_8UC1);
  valid.rowRange(0, 300).setTo(255);  // an occluder hides the legs
  PersonSegmenter segmenter;
  cv::Mat mask;
  // The markers below the occluder's edge (knees, ankles) seed nothing there.
  segmenter.segment(scene.image, footprint, scene.markers, valid, {}, mask);
  EXPECT_EQ(cv::countNonZero(mask.rowRange(300, mask.rows)), 0);
  EXPECT_GT(silhouetteIoU(mask, scene.truth, valid), 0.95);
  const cv::Mat& seeds = segmenter.seeds();
  const int below =
      static_cast<int>(std::ceil((300 - segmenter.stats().crop.y) * segmenter.stats().scale));
  cv::Mat seeds_below = seeds.rowRange(below, seeds.rows);
  EXPECT_EQ(cv::countNonZero(seeds_below != cv::GC_BGD), 0);
}

TEST(PersonSegmentationTest, FillsHolesTheModelDoesNotHaveButNotTrueGaps) {
  // A wall-coloured logo on the shirt (inside the footprint): filled.
  {
    SceneOptions scene_options;
    scene_options.logo = true;
    const Scene scene = drawScene(scene_options);
    PersonSegmenter segmenter;
    cv::Mat mask;
    segmenter.segment(scene.image, perturbedFootprint(scene), scene.markers, cv::Mat(), {}, mask);
    const cv::Rect logo(310, 180, 20, 20);
    EXPECT_EQ(cv::countNonZero(mask(logo)), logo.area());
  }
  // The left hand on the hip: the true gap between arm and torso (a hole of the truth,
  // found by flood fill from the border) stays background.
  {
    SceneOptions scene_options;
    scene_options.akimbo = true;
    const Scene scene = drawScene(scene_options);
    cv::Mat gap = scene.truth.clone();
    cv::floodFill(gap, cv::Point(0, 0), 255);
    gap = ~gap;  // the truth's holes
    const int gap_px = cv::countNonZero(gap);
    ASSERT_GT(gap_px, 500);
    cv::Mat footprint;
    cv::erode(scene.truth, footprint, cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
    PersonSegmenter segmenter;
    cv::Mat mask;
    segmenter.segment(scene.image, footprint, scene.markers, cv::Mat(), {}, mask);
    EXPECT_LT(cv::countNonZero(mask & gap), gap_px / 10);
    EXPECT_GT(silhouetteIoU(mask, scene.truth), 0.95);
  }
}

TEST(PersonSegmentationTest, ReusesTheMaskBuffer) {
  const Scene scene = drawScene({});
  const cv::Mat footprint = perturbedFootprint(scene);
  PersonSegmenter segmenter;
  cv::Mat mask(scene.image.size(), CV_8UC1, cv::Scalar(7));
  const uint8_t* data = mask.data;
  segmenter.segment(scene.image, footprint, {}, mask);
  EXPECT_EQ(mask.data, data);
  EXPECT_EQ(cv::countNonZero((mask != 0) & (mask != 255)), 0);  // old values overwritten
}

TEST(PersonSegmentationTest, BadInputIsANamedError) {
  const Scene scene = drawScene({});
  const cv::Mat footprint = perturbedFootprint(scene);
  PersonSegmenter s;
  cv::Mat mask;
  const PersonSegmentationOptions o;
  EXPECT_ERROR_HAS(s.segment(cv::Mat(), footprint, o, mask), "image");
  cv::Mat grey;
  cv::cvtColor(scene.image, grey, cv::COLOR_BGR2GRAY);
  EXPECT_ERROR_HAS(s.segment(grey, footprint, o, mask), "CV_8UC3");
  EXPECT_ERROR_HAS(s.segment(scene.image, cv::Mat(), o, mask), "footprint is empty");
  cv::Mat small;
  cv::resize(footprint, small, {320, 240});
  EXPECT_ERROR_HAS(s.segment(scene.image, small, o, mask), "footprint must be CV_8UC1");
  EXPECT_ERROR_HAS(s.segment(scene.image, small, o, mask), "320x240");
  cv::Mat wide;
  footprint.convertTo(wide, CV_16U);
  EXPECT_ERROR_HAS(s.segment(scene.image, wide, o, mask), "footprint");
  const cv::Mat none = cv::Mat::zeros(footprint.size(), CV_8UC1);
  EXPECT_ERROR_HAS(s.segment(scene.image, none, o, mask), "footprint has no pixels");
  cv::Mat valid = cv::Mat::zeros(footprint.size(), CV_8UC1);
  EXPECT_ERROR_HAS(s.segment(scene.image, footprint, {}, valid, o, mask), "no pixels in the valid");
  EXPECT_ERROR_HAS(s.segment(scene.image, footprint, {}, small, o, mask), "valid region");
  cv::Mat speck = none.clone();
  speck.at<uint8_t>(100, 100) = 255;
  EXPECT_ERROR_HAS(s.segment(scene.image, speck, o, mask), "foreground seed pixels");
  const cv::Mat all(footprint.size(), CV_8UC1, cv::Scalar(255));
  EXPECT_ERROR_HAS(s.segment(scene.image, all, o, mask), "background pixels");
  std::vector<ImageMarker> markers{scene.markers[0]};
  markers[0].pixel.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_ERROR_HAS(s.segment(scene.image, footprint, markers, cv::Mat(), o, mask), "left_shoulder");
  // Options: each field by name.
  const auto bad = [&](auto change) {
    PersonSegmentationOptions options;
    change(options);
    return ::embody::testing::errorOf([&] { s.segment(scene.image, footprint, options, mask); });
  };
  const auto has = [](const std::string& message, const char* field) {
    return message.find(field) != std::string::npos;
  };
  EXPECT_TRUE(
      has(bad([](auto& o) { o.sure_foreground_erosion = 0.001; }), "sure_foreground_erosion"));
  EXPECT_TRUE(
      has(bad([](auto& o) { o.probable_foreground_erosion = -1; }), "probable_foreground_erosion"));
  EXPECT_TRUE(has(bad([](auto& o) { o.band_margin = 0; }), "band_margin"));
  EXPECT_TRUE(has(bad([](auto& o) { o.context_margin = NAN; }), "context_margin"));
  EXPECT_TRUE(has(bad([](auto& o) { o.marker_line_px = 0; }), "marker_line_px"));
  EXPECT_TRUE(has(bad([](auto& o) { o.min_marker_confidence = 2; }), "min_marker_confidence"));
  EXPECT_TRUE(has(bad([](auto& o) { o.iterations = 0; }), "iterations"));
  EXPECT_TRUE(has(bad([](auto& o) { o.work_size_px = 8; }), "work_size_px"));
  EXPECT_TRUE(has(bad([](auto& o) { o.refine_band_px = 0; }), "refine_band_px"));
  EXPECT_TRUE(has(bad([](auto& o) { o.min_component_overlap = 1.5; }), "min_component_overlap"));
  EXPECT_TRUE(has(bad([](auto& o) { o.max_hole_fraction = -0.1; }), "max_hole_fraction"));
}

}  // namespace
}  // namespace embody
