#include "tracker/fit_input.h"

#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "tests/support/data_dirs.h"
#include "tests/support/errors.h"

namespace embody {
namespace {

TEST(MarkersTest, NamesRoundTripAndMirror) {
  for (int i = 0; i < kMarkerCount; ++i) {
    const Marker marker = static_cast<Marker>(i);
    EXPECT_EQ(markerFromName(markerName(marker)), marker);
    EXPECT_EQ(mirrored(mirrored(marker)), marker);
  }
  EXPECT_EQ(markerName(Marker::kRightAnkle), "right_ankle");
  EXPECT_EQ(mirrored(Marker::kLeftWrist), Marker::kRightWrist);
  EXPECT_EQ(mirrored(Marker::kNose), Marker::kNose);
  EXPECT_EQ(static_cast<int>(Marker::kNose), kFirstCocoMarker);
  EXPECT_FALSE(markerFromName("left_thumb"));
}

TEST(FloorTest, DownVectorFollowsTiltAndRoll) {
  FloorInCamera floor{1.3, 0.0, 0.0};
  EXPECT_LT((floor.downInCamera() - Eigen::Vector3d::UnitY()).norm(), 1e-12);
  floor.tilt_rad = M_PI / 2 - 1e-9;  // looking straight down: down is forward
  EXPECT_GT(floor.downInCamera().z(), 0.999);
  floor.tilt_rad = 0.0;
  floor.roll_rad = 0.1;  // x turned towards y (down): down leans to +x
  EXPECT_NEAR(floor.downInCamera().x(), std::sin(0.1), 1e-12);
  EXPECT_NEAR(floor.downInCamera().norm(), 1.0, 1e-12);
  FloorInCamera height_only;
  height_only.camera_height_m = 1.3;
  EXPECT_ERROR_HAS(height_only.downInCamera(), "camera height only");
}

class FitInputFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::scratchDir();
    cv::Mat image(120, 80, CV_8UC3, cv::Scalar(40, 90, 160));
    cv::imwrite((dir_ / "photo.png").string(), image);
    cv::Mat mask(120, 80, CV_8UC1, cv::Scalar(0));
    cv::rectangle(mask, cv::Rect(30, 10, 20, 100), cv::Scalar(1), cv::FILLED);  // 0/1 mask
    cv::imwrite((dir_ / "mask.png").string(), mask);
    cv::imwrite((dir_ / "small.png").string(), mask(cv::Rect(0, 0, 40, 60)));
    cv::imwrite((dir_ / "empty.png").string(), cv::Mat(120, 80, CV_8UC1, cv::Scalar(0)));
    cv::imwrite((dir_ / "full.png").string(), cv::Mat(120, 80, CV_8UC1, cv::Scalar(255)));
  }

  std::filesystem::path write(const std::string& text) {
    const std::filesystem::path file = dir_ / "fit.json";
    std::ofstream(file) << text;
    return file;
  }

  std::filesystem::path dir_;
};

TEST_F(FitInputFile, ReadsImagesMasksMarkersAndReferences) {
  const FitInput input = readFitInput(write(R"({
    "images": [{"image": "photo.png", "mask": "mask.png",
                "markers": {"head_top": [40, 10], "left_ankle": [35, 108, 0.5],
                            "right_wrist": {"x": 55, "y": 60, "confidence": 0.9}},
                "intrinsics": {"fx": 100, "fy": 101, "cx": 39.5, "cy": 59.5},
                "floor": {"camera_height_m": 1.3, "tilt_deg": 10, "roll_deg": -2}},
               {"image": "photo.png"}],
    "person_height_m": 1.72})"));
  ASSERT_EQ(input.images.size(), 2u);
  const FitImage& first = input.images[0];
  EXPECT_EQ(first.image.size(), cv::Size(80, 120));
  EXPECT_EQ(first.image.type(), CV_8UC3);
  ASSERT_EQ(first.mask.type(), CV_8UC1);
  EXPECT_EQ(cv::countNonZero(first.mask), 20 * 100);
  EXPECT_EQ(first.mask.at<uint8_t>(50, 40), 255);  // 0/1 on disk reads as 0/255
  ASSERT_EQ(first.markers.size(), 3u);
  bool found_ankle = false;
  for (const ImageMarker& m : first.markers) {
    if (m.marker != Marker::kLeftAnkle) continue;
    found_ankle = true;
    EXPECT_EQ(m.pixel, Eigen::Vector2d(35, 108));
    EXPECT_EQ(m.confidence, 0.5);
  }
  EXPECT_TRUE(found_ankle);
  ASSERT_TRUE(first.K);
  EXPECT_EQ((*first.K)(1, 1), 101);
  EXPECT_EQ((*first.K)(0, 2), 39.5);
  ASSERT_TRUE(first.floor && first.floor->tilt_rad);
  EXPECT_NEAR(*first.floor->tilt_rad, 10 * M_PI / 180, 1e-12);
  EXPECT_TRUE(input.images[1].mask.empty());  // automatic segmentation
  EXPECT_TRUE(input.images[1].markers.empty());
  EXPECT_EQ(input.person_height_m, 1.72);
  // The second image has no floor: the strongest reference all images share is the height.
  EXPECT_EQ(input.resolvedScale(), ScaleReference::kPersonHeight);
}

// What writeFitInput writes, readFitInput reads back: images, masks, valid regions,
// markers, intrinsics, floors, the person's height and the scale reference.
TEST_F(FitInputFile, WrittenInputReadsBack) {
  FitInput input = readFitInput(write(R"({
    "images": [{"image": "photo.png", "mask": "mask.png",
                "markers": {"head_top": [40, 10], "left_ankle": [35, 108, 0.5]},
                "intrinsics": {"fx": 100, "fy": 101, "cx": 39.5, "cy": 59.5},
                "floor": {"camera_height_m": 1.3, "tilt_deg": 10, "roll_deg": -2}},
               {"image": "photo.png", "valid_region": "mask.png",
                "floor": {"camera_height_m": 1.1}}],
    "person_height_m": 1.72, "scale": "camera_height"})"));
  const std::filesystem::path copy = dir_ / "copy" / "fit.json";
  writeFitInput(input, copy);
  const FitInput back = readFitInput(copy);
  ASSERT_EQ(back.images.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    const FitImage &a = input.images[i], &b = back.images[i];
    EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0);
    EXPECT_EQ(a.mask.empty(), b.mask.empty());
    if (!a.mask.empty()) {
      EXPECT_EQ(cv::norm(a.mask, b.mask, cv::NORM_INF), 0);
    }
    EXPECT_EQ(a.valid_region.empty(), b.valid_region.empty());
    ASSERT_EQ(a.markers.size(), b.markers.size());
    for (size_t k = 0; k < a.markers.size(); ++k) {
      EXPECT_EQ(a.markers[k].marker, b.markers[k].marker);
      EXPECT_EQ(a.markers[k].pixel, b.markers[k].pixel);
      EXPECT_EQ(a.markers[k].confidence, b.markers[k].confidence);
    }
    ASSERT_EQ(a.floor.has_value(), b.floor.has_value());
    EXPECT_EQ(a.floor->camera_height_m, b.floor->camera_height_m);
    EXPECT_EQ(a.floor->tilt_rad.has_value(), b.floor->tilt_rad.has_value());
  }
  ASSERT_TRUE(back.images[0].K);
  EXPECT_NEAR((*back.images[0].K)(1, 1), 101, 1e-12);
  EXPECT_NEAR(*back.images[0].floor->roll_rad, -2 * M_PI / 180, 1e-12);
  EXPECT_EQ(back.person_height_m, 1.72);
  EXPECT_EQ(back.scale, ScaleReference::kCameraHeight);
  input.images[0].markers.push_back(input.images[0].markers[0]);  // a repeated marker
  EXPECT_ERROR_HAS(writeFitInput(input, copy), "given twice");
}

TEST_F(FitInputFile, ScaleReferenceIsResolvedAndChecked) {
  const char* floor = R"({"images": [{"image": "photo.png", "mask": "mask.png",
      "floor": {"camera_height_m": 1.3, "tilt_deg": 3, "roll_deg": 0}}]%s})";
  char text[512];
  std::snprintf(text, sizeof text, floor, "");
  EXPECT_EQ(readFitInput(write(text)).resolvedScale(), ScaleReference::kFloor);
  std::snprintf(text, sizeof text, floor, R"(, "scale": "camera_height")");
  EXPECT_EQ(readFitInput(write(text)).resolvedScale(), ScaleReference::kCameraHeight);
  std::snprintf(text, sizeof text, floor, R"(, "scale": "none")");
  EXPECT_EQ(readFitInput(write(text)).resolvedScale(), ScaleReference::kNone);
  std::snprintf(text, sizeof text, floor, R"(, "scale": "person_height")");
  EXPECT_ERROR_HAS(readFitInput(write(text)), "needs person_height_m");
  std::snprintf(text, sizeof text, floor, R"(, "scale": "metric")");
  EXPECT_ERROR_HAS(readFitInput(write(text)), "\"scale\" must be one of");
  EXPECT_EQ(readFitInput(write(R"({"images": [{"image": "photo.png"}]})")).resolvedScale(),
            ScaleReference::kNone);
}

TEST_F(FitInputFile, BadInputNamesTheFileAndWhatIsWrong) {
  const std::string file = (dir_ / "fit.json").string();
  EXPECT_ERROR_HAS(readFitInput(write("{\"images\": [")), file + ": malformed JSON");
  EXPECT_ERROR_HAS(readFitInput(dir_ / "absent.json"), "absent.json: cannot open");
  EXPECT_ERROR_HAS(readFitInput(write(R"({"images": []})")), "non-empty array");
  EXPECT_ERROR_HAS(readFitInput(write(R"({"images": [{"mask": "mask.png"}]})")),
                   "image 0: missing field \"image\"");
  EXPECT_ERROR_HAS(readFitInput(write(R"({"images": [{"image": "nope.png"}]})")),
                   "nope.png does not exist");
  std::ofstream(dir_ / "garbage.png") << "not a png";
  EXPECT_ERROR_HAS(readFitInput(write(R"({"images": [{"image": "garbage.png"}]})")),
                   "garbage.png is not a readable image");
  EXPECT_ERROR_HAS(
      readFitInput(write(R"({"images": [{"image": "photo.png", "mask": "small.png"}]})")),
      "the mask is 40x60 but the image is 80x120");
  EXPECT_ERROR_HAS(
      readFitInput(write(R"({"images": [{"image": "photo.png", "mask": "empty.png"}]})")),
      "the mask is empty");
  EXPECT_ERROR_HAS(
      readFitInput(write(R"({"images": [{"image": "photo.png", "mask": "full.png"}]})")),
      "the mask is all foreground");
  EXPECT_ERROR_HAS(
      readFitInput(write(R"({"images": [{"image": "photo.png", "valid_region": "small.png"}]})")),
      "the valid region is 40x60");
  EXPECT_ERROR_HAS(
      readFitInput(
          write(R"({"images": [{"image": "photo.png", "markers": {"left_thumb": [1, 2]}}]})")),
      "unknown marker \"left_thumb\" (known: head_top, left_hand");
  EXPECT_ERROR_HAS(
      readFitInput(write(R"({"images": [{"image": "photo.png", "markers": {"nose": [80, 2]}}]})")),
      "marker nose at (80, 2) is outside the 80x120 image");
  EXPECT_ERROR_HAS(
      readFitInput(
          write(R"({"images": [{"image": "photo.png", "markers": {"nose": [8, 2, 1.5]}}]})")),
      "marker nose has confidence 1.5");
  EXPECT_ERROR_HAS(
      readFitInput(write(R"({"images": [{"image": "photo.png", "markers": {"nose": [8, "a"]}}]})")),
      "marker nose y must be a number");
  EXPECT_ERROR_HAS(
      readFitInput(write(R"({"images": [{"image": "photo.png", "intrinsics": {"fx": 100}}]})")),
      "intrinsics: missing field \"fy\"");
  EXPECT_ERROR_HAS(readFitInput(write(R"({"images": [{"image": "photo.png",
      "intrinsics": {"fx": -1, "fy": 1, "cx": 0, "cy": 0}}]})")),
                   "fx and fy must be > 0");
  EXPECT_ERROR_HAS(readFitInput(write(R"({"images": [{"image": "photo.png",
      "floor": {"camera_height_m": 1.3, "tilt_deg": 3}}]})")),
                   "both tilt_deg and roll_deg");
  EXPECT_ERROR_HAS(readFitInput(write(R"({"images": [{"image": "photo.png",
      "floor": {"camera_height_m": 0}}]})")),
                   "camera_height_m must be > 0");
  EXPECT_ERROR_HAS(
      readFitInput(write(R"({"images": [{"image": "photo.png"}], "person_height_m": 175})")),
      "person_height_m must be a stature in metres");
}

TEST(FitImageTest, RepeatedMarkerIsAnError) {
  FitImage image;
  image.image = cv::Mat(10, 10, CV_8UC3, cv::Scalar(0));
  image.markers = {{Marker::kNose, {1, 1}, 1.0}, {Marker::kNose, {2, 2}, 1.0}};
  EXPECT_ERROR_HAS(checkFitImage(image, "frame 7"), "frame 7: marker nose given twice");
  image.markers.pop_back();
  EXPECT_NO_THROW(checkFitImage(image, "frame 7"));
}

}  // namespace
}  // namespace embody
