// drawOverlays(): the viewer's overlays drawn into an image, on the pixels the viewer uses.
#include "display/overlay.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/display/overlay_scene.h"

namespace embody {
namespace {

using namespace embody::testing;

TEST(DrawOverlays, SameSceneAsTheViewer) {
  cv::Mat image = greyFrame();
  const std::vector<Overlay> scene = overlayScene();
  drawOverlays(scene, image);
  expectOverlayScene(image);
}

TEST(DrawOverlays, WidthsAndRounding) {
  cv::Mat image(60, 60, CV_8UC3, cv::Scalar::all(0));
  Overlay dot{{{30.4f, 29.6f}}, cv::Scalar(kWhite), 5, false, true};  // rounds to (30, 30)
  drawOverlays(std::span(&dot, 1), image);
  expectColours(
      image,
      {{30, 30, kWhite}, {33, 30, kWhite}, {34, 30, kBlack}, {30, 27, kWhite}, {30, 26, kBlack}});
  image.setTo(cv::Scalar::all(0));
  Overlay hairline{{{5, 10}, {50, 10}}, cv::Scalar(kWhite), 0.2f, false, false};
  drawOverlays(std::span(&hairline, 1), image);
  expectColours(image, {{25, 10, kWhite}, {25, 9, kBlack}, {25, 11, kBlack}});
}

TEST(DrawOverlays, NoOverlaysLeaveTheImageAlone) {
  cv::Mat image = greyFrame();
  drawOverlays({}, image);
  EXPECT_EQ(cv::countNonZero(image.reshape(1) != 128), 0);
}

TEST(DrawOverlays, ImageOfAnotherTypeThrows) {
  cv::Mat grey(10, 10, CV_8UC1, cv::Scalar(0)), empty;
  EXPECT_THROW(drawOverlays({}, grey), Error);
  EXPECT_THROW(drawOverlays({}, empty), Error);
}

}  // namespace
}  // namespace embody
