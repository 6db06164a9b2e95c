// One overlay scene for the display tests: the Viewer (on screen) and drawOverlays() (into
// an image) must put the same overlays on the same pixels.
#pragma once

#include <gtest/gtest.h>

#include <initializer_list>
#include <opencv2/core.hpp>
#include <vector>

#include "display/overlay.h"

namespace embody::testing {

inline const cv::Vec3b kRed(0, 0, 255), kGreen(0, 255, 0), kBlue(255, 0, 0), kWhite(255, 255, 255);
inline const cv::Vec3b kBlack(0, 0, 0), kGrey(128, 128, 128), kYellow(0, 255, 255),
    kMagenta(255, 0, 255);

inline ::testing::AssertionResult colourNear(const cv::Mat& image, int x, int y, cv::Vec3b expected,
                                             int tolerance = 2) {
  const cv::Vec3b actual = image.at<cv::Vec3b>(y, x);
  for (int c = 0; c < 3; ++c) {
    if (std::abs(actual[c] - expected[c]) > tolerance) {
      return ::testing::AssertionFailure()
             << "pixel (" << x << ", " << y << ") is BGR " << actual << ", expected " << expected;
    }
  }
  return ::testing::AssertionSuccess();
}

// A pixel and the colour it must have.
struct Probe {
  int x, y;
  cv::Vec3b colour;
};

inline void expectColours(const cv::Mat& image, std::initializer_list<Probe> probes) {
  for (const Probe& p : probes) EXPECT_TRUE(colourNear(image, p.x, p.y, p.colour));
}

// On a grey 320x240 frame: a yellow line 3 px wide along row 100 from x = 20 to 300,
// magenta dots 5 px wide at (50, 50) and (250, 200), a blue closed triangle 1 px wide.
inline std::vector<Overlay> overlayScene() {
  Overlay line;
  line.points_px = {{20, 100}, {300, 100}};
  line.colour_bgr = cv::Scalar(kYellow);
  line.width = 3;  // rows 99..101
  Overlay dots;
  dots.points_px = {{50, 50}, {250, 200}};
  dots.colour_bgr = cv::Scalar(kMagenta);
  dots.width = 5;
  dots.as_points = true;
  Overlay triangle;  // closed: its last side runs from (200, 180) back to (200, 140)
  triangle.points_px = {{200, 140}, {260, 180}, {200, 180}};
  triangle.colour_bgr = cv::Scalar(kBlue);
  triangle.width = 1;
  triangle.closed = true;
  return {line, dots, triangle};
}

inline cv::Mat greyFrame() { return cv::Mat(240, 320, CV_8UC3, cv::Scalar(kGrey)); }

// Where overlayScene() must and must not have drawn.
inline void expectOverlayScene(const cv::Mat& shown) {
  expectColours(shown, {{160, 99, kYellow},
                        {160, 100, kYellow},
                        {160, 101, kYellow},
                        {160, 97, kGrey},
                        {160, 103, kGrey},
                        {20, 100, kYellow},
                        {310, 100, kGrey}});
  expectColours(shown,
                {{50, 50, kMagenta}, {52, 48, kMagenta}, {55, 50, kGrey}, {250, 200, kMagenta}});
  expectColours(shown, {{200, 160, kBlue},  // the closing side
                        {230, 180, kBlue},
                        {215, 170, kGrey}});  // inside: outlines are not filled
}

}  // namespace embody::testing
