// The background segmenter on synthetic frames: a static textured background with a square
// moving across it. What moves is foreground, what stays is not, and degenerate frames
// (nothing moving, everything changed, no image at all) come out clearly.
#include "tracker/background.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "tracker/silhouette.h"

namespace embody {
namespace {

constexpr int kWidth = 160, kHeight = 120, kSquarePx = 30;

// Mid-grey texture with fixed noise: what a static camera sees.
cv::Mat background() {
  cv::Mat image(kHeight, kWidth, CV_8UC3);
  cv::RNG rng(7);
  rng.fill(image, cv::RNG::UNIFORM, cv::Scalar::all(90), cv::Scalar::all(150));
  return image;
}

// The square's place in frame `i`: it moves 8 pixels right per frame (a uniform square that
// lingers over the same pixels fades into the background).
cv::Rect squareAt(int i) { return cv::Rect(10 + 8 * i, 45, kSquarePx, kSquarePx); }

cv::Mat frameWithSquare(const cv::Mat& scene, int i) {
  cv::Mat frame = scene.clone();
  cv::rectangle(frame, squareAt(i), cv::Scalar(20, 200, 240), cv::FILLED);
  return frame;
}

double fractionSet(const cv::Mat& mask) {
  return static_cast<double>(cv::countNonZero(mask)) / static_cast<double>(mask.total());
}

// Feeds `frames` copies of `scene` so the model has learned it.
void learn(BackgroundSegmenter& segmenter, const cv::Mat& scene, int frames, cv::Mat& mask) {
  for (int i = 0; i < frames; ++i) segmenter.apply(scene, mask);
}

TEST(Background, MovingSquareIsForegroundAndTheSceneIsNot) {
  const cv::Mat scene = background();
  auto segmenter = createMixtureSegmenter();
  cv::Mat mask;
  learn(*segmenter, scene, 60, mask);
  for (int i = 0; i < 15; ++i) {
    segmenter->apply(frameWithSquare(scene, i), mask);
    ASSERT_EQ(mask.type(), CV_8UC1);
    ASSERT_EQ(mask.size(), scene.size());
    EXPECT_EQ(cv::countNonZero((mask != 0) & (mask != 255)), 0) << "a 0/255 mask, frame " << i;
    cv::Mat outside = mask.clone();
    outside(squareAt(i)).setTo(0);
    EXPECT_GT(fractionSet(mask(squareAt(i))), 0.95) << "the square is foreground, frame " << i;
    EXPECT_LT(fractionSet(outside), 0.01) << "the scene is background, frame " << i;
  }
}

TEST(Background, SilhouetteOfTheMovingSquareIsTheSquare) {
  const cv::Mat scene = background();
  auto segmenter = createMixtureSegmenter();
  cv::Mat mask;
  learn(*segmenter, scene, 20, mask);
  segmenter->apply(frameWithSquare(scene, 5), mask);
  Silhouette silhouette;
  ASSERT_EQ(extractSilhouette(mask, SilhouetteOptions{}, silhouette), SilhouetteStatus::kOk);
  const cv::Rect expected = squareAt(5);
  EXPECT_LE(std::abs(silhouette.bounding_box.x - expected.x), 2);
  EXPECT_LE(std::abs(silhouette.bounding_box.y - expected.y), 2);
  EXPECT_LE(std::abs(silhouette.bounding_box.width - expected.width), 3);
  EXPECT_LE(std::abs(silhouette.bounding_box.height - expected.height), 3);
  EXPECT_FALSE(silhouette.touches_border);
}

TEST(Background, StaticSceneGivesAnEmptyMask) {
  const cv::Mat scene = background();
  auto segmenter = createMixtureSegmenter();
  cv::Mat mask;
  learn(*segmenter, scene, 20, mask);
  EXPECT_EQ(cv::countNonZero(mask), 0);
  Silhouette silhouette;
  EXPECT_EQ(extractSilhouette(mask, SilhouetteOptions{}, silhouette), SilhouetteStatus::kEmpty);
  EXPECT_TRUE(silhouette.points_px.empty());
}

TEST(Background, EverythingChangedIsAllForeground) {
  const cv::Mat scene = background();
  auto segmenter = createMixtureSegmenter();
  cv::Mat mask;
  learn(*segmenter, scene, 20, mask);
  segmenter->apply(cv::Mat(scene.size(), CV_8UC3, cv::Scalar(250, 10, 250)), mask);
  EXPECT_EQ(cv::countNonZero(mask), static_cast<int>(mask.total()));
  Silhouette silhouette;
  EXPECT_EQ(extractSilhouette(mask, SilhouetteOptions{}, silhouette),
            SilhouetteStatus::kAllForeground);
  EXPECT_TRUE(silhouette.points_px.empty());
  EXPECT_EQ(silhouette.area_px, kWidth * kHeight);
}

TEST(Background, AnotherFrameSizeStartsAFreshModel) {
  auto segmenter = createMixtureSegmenter();
  cv::Mat mask;
  learn(*segmenter, background(), 5, mask);
  cv::Mat larger;
  cv::resize(background(), larger, {2 * kWidth, 2 * kHeight});
  segmenter->apply(larger, mask);
  EXPECT_EQ(mask.size(), larger.size());
}

TEST(Background, FramesThatAreNotBgrThrowNamingTheType) {
  auto segmenter = createMixtureSegmenter();
  cv::Mat mask;
  for (const cv::Mat& bad : {cv::Mat(), cv::Mat(kHeight, kWidth, CV_8UC1, cv::Scalar(0)),
                             cv::Mat(kHeight, kWidth, CV_32FC3, cv::Scalar::all(0))}) {
    try {
      segmenter->apply(bad, mask);
      ADD_FAILURE() << "no error for a frame of type " << bad.type();
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("CV_8UC3"), std::string::npos) << e.what();
    }
  }
  // The segmenter is still usable afterwards.
  segmenter->apply(background(), mask);
  EXPECT_EQ(mask.size(), cv::Size(kWidth, kHeight));
}

TEST(Background, OptionsCheckNamesTheField) {
  const auto expectThrows = [](BackgroundOptions options, const std::string& field) {
    try {
      options.Check();
      ADD_FAILURE() << "no error for a bad " << field;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
    EXPECT_THROW(createMixtureSegmenter(options), Error);
  };
  BackgroundOptions options;
  EXPECT_NO_THROW(options.Check());
  options.history_frames = 0;
  expectThrows(options, "history_frames");
  options = {};
  options.variance_threshold = -1;
  expectThrows(options, "variance_threshold");
  options = {};
  options.open_px = -1;
  expectThrows(options, "morphology");
}

TEST(Background, NoMorphologyKeepsSpeckle) {
  // Without the opening, single changed pixels stay foreground: the clean-up is doing work.
  const cv::Mat scene = background();
  BackgroundOptions raw;
  raw.open_px = 0;
  raw.close_px = 0;
  auto plain = createMixtureSegmenter(raw);
  auto cleaned = createMixtureSegmenter();
  cv::Mat plain_mask, cleaned_mask;
  learn(*plain, scene, 20, plain_mask);
  learn(*cleaned, scene, 20, cleaned_mask);
  cv::Mat speckled = scene.clone();
  for (int i = 0; i < 40; ++i) {
    speckled.at<cv::Vec3b>(5 + 2 * (i % 20), 7 + 3 * i) = cv::Vec3b(255, 0, 255);
  }
  plain->apply(speckled, plain_mask);
  cleaned->apply(speckled, cleaned_mask);
  EXPECT_GE(cv::countNonZero(plain_mask), 30);
  EXPECT_EQ(cv::countNonZero(cleaned_mask), 0);
}

}  // namespace
}  // namespace embody
