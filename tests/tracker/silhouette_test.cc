#include "tracker/silhouette.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace embody {
namespace {

cv::Mat blankMask(int width = 320, int height = 240) {
  return cv::Mat::zeros(height, width, CV_8UC1);
}

cv::Mat circleMask(cv::Point centre, int radius) {
  cv::Mat mask = blankMask();
  cv::circle(mask, centre, radius, 255, cv::FILLED);
  return mask;
}

// Mean distance between consecutive points, the last to the first included.
float meanSpacing(const std::vector<Eigen::Vector2f>& points) {
  float sum = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    sum += (points[(i + 1) % points.size()] - points[i]).norm();
  }
  return sum / static_cast<float>(points.size());
}

TEST(SilhouetteTest, CircleContourLiesOnTheRadiusWithOutwardNormals) {
  const cv::Point centre(160, 120);
  const int radius = 60;
  const cv::Mat mask = circleMask(centre, radius);
  SilhouetteOptions options;
  Silhouette silhouette;
  ASSERT_EQ(extractSilhouette(mask, options, silhouette), SilhouetteStatus::kOk);

  ASSERT_EQ(silhouette.points_px.size(), silhouette.normals.size());
  const float circumference = 2 * static_cast<float>(M_PI) * radius;
  EXPECT_NEAR(static_cast<float>(silhouette.points_px.size()),
              circumference / options.sample_step_px, 0.1f * circumference / 2);
  const Eigen::Vector2f c(centre.x, centre.y);
  for (size_t i = 0; i < silhouette.points_px.size(); ++i) {
    const Eigen::Vector2f radial = silhouette.points_px[i] - c;
    EXPECT_NEAR(radial.norm(), radius, 1.0f) << "point " << i;
    EXPECT_NEAR(silhouette.normals[i].norm(), 1.0f, 1e-5f) << "point " << i;
    EXPECT_GT(silhouette.normals[i].dot(radial.normalized()), 0.95f) << "point " << i;
  }
  EXPECT_NEAR(meanSpacing(silhouette.points_px), options.sample_step_px,
              0.1f * options.sample_step_px);
  EXPECT_EQ(silhouette.area_px, cv::countNonZero(mask));
  EXPECT_EQ(silhouette.bounding_box, cv::Rect(100, 60, 121, 121));
  EXPECT_FALSE(silhouette.touches_border);
}

TEST(SilhouetteTest, SampleStepSetsThePointSpacing) {
  const cv::Mat mask = circleMask({160, 120}, 80);
  for (int step : {1, 3, 5}) {
    SilhouetteOptions options;
    options.sample_step_px = step;
    Silhouette silhouette;
    ASSERT_EQ(extractSilhouette(mask, options, silhouette), SilhouetteStatus::kOk);
    EXPECT_NEAR(meanSpacing(silhouette.points_px), step, 0.1f * step) << "step " << step;
  }
}

TEST(SilhouetteTest, RectangleNormalsAreAxisAlignedOnEachSide) {
  cv::Mat mask = blankMask();
  const cv::Rect rect(50, 40, 200, 120);  // pixels x 50..249, y 40..159
  cv::rectangle(mask, rect, 255, cv::FILLED);
  Silhouette silhouette;
  ASSERT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kOk);
  EXPECT_EQ(silhouette.area_px, rect.area());
  EXPECT_EQ(silhouette.bounding_box, rect);

  // The outline is the pixels' boundary, half a pixel outside the edge pixel centres.
  const float left = rect.x - 0.5f, right = rect.br().x - 0.5f;
  const float top = rect.y - 0.5f, bottom = rect.br().y - 0.5f;
  const float corner_margin = 5;  // the smoothed tangent turns within the window
  int sides_seen[4] = {0, 0, 0, 0};
  for (size_t i = 0; i < silhouette.points_px.size(); ++i) {
    const Eigen::Vector2f& p = silhouette.points_px[i];
    const Eigen::Vector2f& n = silhouette.normals[i];
    const bool inside_x = p.x() > left + corner_margin && p.x() < right - corner_margin;
    const bool inside_y = p.y() > top + corner_margin && p.y() < bottom - corner_margin;
    if (inside_x && std::abs(p.y() - top) < 1e-3f) {
      EXPECT_NEAR(n.y(), -1, 1e-5f) << "top side, point " << i;
      ++sides_seen[0];
    } else if (inside_x && std::abs(p.y() - bottom) < 1e-3f) {
      EXPECT_NEAR(n.y(), 1, 1e-5f) << "bottom side, point " << i;
      ++sides_seen[1];
    } else if (inside_y && std::abs(p.x() - left) < 1e-3f) {
      EXPECT_NEAR(n.x(), -1, 1e-5f) << "left side, point " << i;
      ++sides_seen[2];
    } else if (inside_y && std::abs(p.x() - right) < 1e-3f) {
      EXPECT_NEAR(n.x(), 1, 1e-5f) << "right side, point " << i;
      ++sides_seen[3];
    } else {
      // Anything else must be near a corner, not off the outline.
      EXPECT_FALSE(inside_x || inside_y)
          << "point " << i << " (" << p.transpose() << ") is neither on a side nor at a corner";
    }
  }
  // Each side of length L has about L / step points away from the corners.
  EXPECT_GT(sides_seen[0], 90);
  EXPECT_GT(sides_seen[1], 90);
  EXPECT_GT(sides_seen[2], 50);
  EXPECT_GT(sides_seen[3], 50);
}

TEST(SilhouetteTest, LargerOfTwoBlobsIsChosen) {
  cv::Mat mask = blankMask();
  cv::circle(mask, {70, 120}, 30, 255, cv::FILLED);
  cv::circle(mask, {220, 120}, 50, 255, cv::FILLED);
  Silhouette silhouette;
  ASSERT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kOk);
  EXPECT_EQ(silhouette.bounding_box, cv::Rect(170, 70, 101, 101));
  for (const Eigen::Vector2f& p : silhouette.points_px) {
    EXPECT_NEAR((p - Eigen::Vector2f(220, 120)).norm(), 50, 1.0f);
  }
}

TEST(SilhouetteTest, RegionInsideTheHoleOfAnotherDoesNotJoinItsContour) {
  cv::Mat mask = blankMask();
  cv::circle(mask, {160, 120}, 90, 255, cv::FILLED);
  cv::circle(mask, {160, 120}, 40, 0, cv::FILLED);
  cv::circle(mask, {160, 120}, 10, 255, cv::FILLED);
  Silhouette silhouette;
  ASSERT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kOk);
  for (const Eigen::Vector2f& p : silhouette.points_px) {
    EXPECT_NEAR((p - Eigen::Vector2f(160, 120)).norm(), 90, 1.0f);
  }
}

TEST(SilhouetteTest, HoleOfARingIsIgnored) {
  cv::Mat mask = circleMask({160, 120}, 70);
  cv::circle(mask, {160, 120}, 35, 0, cv::FILLED);
  Silhouette silhouette;
  ASSERT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kOk);
  const Eigen::Vector2f c(160, 120);
  for (size_t i = 0; i < silhouette.points_px.size(); ++i) {
    const Eigen::Vector2f radial = silhouette.points_px[i] - c;
    ASSERT_NEAR(radial.norm(), 70, 1.0f) << "point " << i << " is not on the outer rim";
    EXPECT_GT(silhouette.normals[i].dot(radial.normalized()), 0.95f) << "point " << i;
  }
  // The hole is filled for the area too.
  EXPECT_EQ(silhouette.area_px, cv::countNonZero(circleMask({160, 120}, 70)));
}

TEST(SilhouetteTest, EmptyMaskIsReported) {
  Silhouette silhouette;
  silhouette.points_px.assign(10, Eigen::Vector2f::Zero());  // stale from an earlier frame
  EXPECT_EQ(extractSilhouette(blankMask(), {}, silhouette), SilhouetteStatus::kEmpty);
  EXPECT_TRUE(silhouette.points_px.empty());
  EXPECT_TRUE(silhouette.normals.empty());
  EXPECT_EQ(silhouette.area_px, 0);
}

TEST(SilhouetteTest, AllForegroundIsReported) {
  const cv::Mat mask(240, 320, CV_8UC1, cv::Scalar(1));  // any nonzero value is person
  Silhouette silhouette;
  EXPECT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kAllForeground);
  EXPECT_TRUE(silhouette.points_px.empty());
  EXPECT_EQ(silhouette.area_px, 320 * 240);
  EXPECT_TRUE(silhouette.touches_border);
}

TEST(SilhouetteTest, TinyBlobIsTooSmall) {
  cv::Mat mask = blankMask();
  cv::rectangle(mask, cv::Rect(100, 100, 10, 10), 255, cv::FILLED);  // 100 px < 200
  Silhouette silhouette;
  EXPECT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kTooSmall);
  EXPECT_TRUE(silhouette.points_px.empty());
  EXPECT_EQ(silhouette.area_px, 100);

  SilhouetteOptions options;
  options.min_area_px = 100;
  EXPECT_EQ(extractSilhouette(mask, options, silhouette), SilhouetteStatus::kOk);
}

TEST(SilhouetteTest, SinglePixelAndThinLineStillGiveUnitOutwardNormals) {
  SilhouetteOptions options;
  options.min_area_px = 1;
  Silhouette silhouette;

  cv::Mat pixel = blankMask();
  pixel.at<uint8_t>(50, 60) = 255;
  ASSERT_EQ(extractSilhouette(pixel, options, silhouette), SilhouetteStatus::kOk);
  ASSERT_EQ(silhouette.points_px.size(), 4u);
  for (size_t i = 0; i < 4; ++i) {
    const Eigen::Vector2f offset = silhouette.points_px[i] - Eigen::Vector2f(60, 50);
    EXPECT_NEAR(offset.norm(), 0.5f, 1e-6f);
    EXPECT_NEAR(silhouette.normals[i].dot(offset.normalized()), 1, 1e-6f);
  }

  cv::Mat line = blankMask();
  cv::line(line, {40, 100}, {200, 100}, 255, 1);
  ASSERT_EQ(extractSilhouette(line, options, silhouette), SilhouetteStatus::kOk);
  for (size_t i = 0; i < silhouette.points_px.size(); ++i) {
    const Eigen::Vector2f& p = silhouette.points_px[i];
    const Eigen::Vector2f& n = silhouette.normals[i];
    EXPECT_NEAR(n.norm(), 1, 1e-5f);
    if (p.x() > 50 && p.x() < 190) {
      // Above the line the normal points up, below it down.
      EXPECT_NEAR(n.y(), p.y() < 100 ? -1 : 1, 1e-5f) << "point " << i;
      EXPECT_NEAR(std::abs(p.y() - 100), 0.5f, 1e-4f) << "point " << i;
    }
  }
}

TEST(SilhouetteTest, PersonLeavingTheFrameTouchesTheBorder) {
  Silhouette silhouette;
  ASSERT_EQ(extractSilhouette(circleMask({160, 120}, 50), {}, silhouette), SilhouetteStatus::kOk);
  EXPECT_FALSE(silhouette.touches_border);
  for (const cv::Point centre :
       {cv::Point(20, 120), cv::Point(300, 120), cv::Point(160, 10), cv::Point(160, 230)}) {
    ASSERT_EQ(extractSilhouette(circleMask(centre, 50), {}, silhouette), SilhouetteStatus::kOk);
    EXPECT_TRUE(silhouette.touches_border) << "centre " << centre;
  }
}

TEST(SilhouetteTest, OutputBuffersAreReused) {
  const cv::Mat mask = circleMask({160, 120}, 60);
  Silhouette silhouette;
  ASSERT_EQ(extractSilhouette(mask, {}, silhouette), SilhouetteStatus::kOk);
  const Eigen::Vector2f* points = silhouette.points_px.data();
  const Eigen::Vector2f* normals = silhouette.normals.data();
  ASSERT_EQ(extractSilhouette(circleMask({150, 110}, 55), {}, silhouette), SilhouetteStatus::kOk);
  EXPECT_EQ(silhouette.points_px.data(), points);
  EXPECT_EQ(silhouette.normals.data(), normals);
}

TEST(SilhouetteTest, WrongMaskTypeThrowsNamingTheExpectedType) {
  Silhouette silhouette;
  const cv::Mat colour(240, 320, CV_8UC3, cv::Scalar::all(255));
  try {
    extractSilhouette(colour, {}, silhouette);
    FAIL() << "expected embody::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("CV_8UC1"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("CV_8UC3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(extractSilhouette(cv::Mat(), {}, silhouette), Error);
  EXPECT_THROW(extractSilhouette(cv::Mat(240, 320, CV_32FC1, 1.0f), {}, silhouette), Error);
  cv::Mat distance;
  EXPECT_THROW(silhouetteDistance(colour, distance), Error);
}

TEST(SilhouetteTest, BadOptionsThrow) {
  SilhouetteOptions options;
  options.sample_step_px = 0;
  EXPECT_THROW(options.Check(), Error);
  Silhouette silhouette;
  EXPECT_THROW(extractSilhouette(circleMask({160, 120}, 50), options, silhouette), Error);
  options = {};
  options.normal_window_px = -1;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  EXPECT_NO_THROW(options.Check());
}

TEST(SilhouetteTest, StatusNames) {
  EXPECT_STREQ(toString(SilhouetteStatus::kOk), "ok");
  EXPECT_STREQ(toString(SilhouetteStatus::kEmpty), "empty mask");
  EXPECT_STREQ(toString(SilhouetteStatus::kAllForeground), "all foreground");
  EXPECT_STREQ(toString(SilhouetteStatus::kTooSmall), "region too small");
}

TEST(SilhouetteDistanceTest, DistanceToACircleGrowsOutsideAndIsZeroInside) {
  const cv::Mat mask = circleMask({160, 120}, 40);
  cv::Mat distance;
  silhouetteDistance(mask, distance);
  ASSERT_EQ(distance.type(), CV_32FC1);
  ASSERT_EQ(distance.size(), mask.size());
  EXPECT_FLOAT_EQ(distance.at<float>(120, 160), 0);
  EXPECT_FLOAT_EQ(distance.at<float>(120, 199), 0);   // inside, near the rim
  EXPECT_FLOAT_EQ(distance.at<float>(120, 210), 10);  // straight right of the rim
  EXPECT_NEAR(distance.at<float>(0, 0), std::hypot(160, 120) - 40, 1.0f);
  for (int y = 0; y < mask.rows; y += 7) {
    for (int x = 0; x < mask.cols; x += 7) {
      if (mask.at<uint8_t>(y, x)) {
        EXPECT_EQ(distance.at<float>(y, x), 0);
      } else {
        EXPECT_NEAR(distance.at<float>(y, x), std::hypot(x - 160, y - 120) - 40, 1.0f);
      }
    }
  }
}

TEST(SilhouetteDistanceTest, OutputBufferIsReused) {
  cv::Mat distance;
  silhouetteDistance(circleMask({160, 120}, 40), distance);
  const uint8_t* data = distance.data;
  silhouetteDistance(circleMask({100, 100}, 30), distance);
  EXPECT_EQ(distance.data, data);
  EXPECT_FLOAT_EQ(distance.at<float>(100, 140), 10);
}

TEST(SilhouetteDistanceTest, MaskWithoutForegroundIsInfinitelyFar) {
  cv::Mat distance;
  silhouetteDistance(blankMask(), distance);
  EXPECT_EQ(distance.at<float>(0, 0), std::numeric_limits<float>::infinity());
  EXPECT_EQ(distance.at<float>(239, 319), std::numeric_limits<float>::infinity());
}

}  // namespace
}  // namespace embody
