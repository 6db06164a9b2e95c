#include "display/viewer.h"

#include <dlfcn.h>
#include <gtest/gtest.h>
#include <link.h>

#include <cstdlib>
#include <iostream>
#include <optional>
#include <string>

#include "core/error.h"
#include "tests/display/overlay_scene.h"

namespace embody {
namespace {

using namespace embody::testing;

// Red, green / blue, white quadrants.
cv::Mat quadrants(int width, int height) {
  cv::Mat frame(height, width, CV_8UC3);
  const int half_w = width / 2, half_h = height / 2;
  frame(cv::Rect(0, 0, half_w, half_h)).setTo(cv::Scalar(kRed));
  frame(cv::Rect(half_w, 0, width - half_w, half_h)).setTo(cv::Scalar(kGreen));
  frame(cv::Rect(0, half_h, half_w, height - half_h)).setTo(cv::Scalar(kBlue));
  frame(cv::Rect(half_w, half_h, width - half_w, height - half_h)).setTo(cv::Scalar(kWhite));
  return frame;
}

// Quadrant centres of a window-sized read-back.
void expectQuadrants(const cv::Mat& shown) {
  const int w = shown.cols, h = shown.rows;
  EXPECT_TRUE(colourNear(shown, w / 4, h / 4, kRed));
  EXPECT_TRUE(colourNear(shown, 3 * w / 4, h / 4, kGreen));
  EXPECT_TRUE(colourNear(shown, w / 4, 3 * h / 4, kBlue));
  EXPECT_TRUE(colourNear(shown, 3 * w / 4, 3 * h / 4, kWhite));
}

// Mesa's GL driver (swrast_dri.so) and the X extension libraries are dlopen'ed by GLFW
// and unloaded again when the last window closes. LeakSanitizer reports at exit, when
// their code is gone: their one-time allocations then have no frame it can name, and
// tests/lsan.supp cannot suppress them. Marking every library loaded so far as
// never-to-be-unloaded keeps them named (and embody's own leaks still reported).
void keepLoadedLibrariesMapped() {
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void*) {
        if (info->dlpi_name && info->dlpi_name[0] != '\0') {
          dlopen(info->dlpi_name, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
        }
        return 0;
      },
      nullptr);
}

ViewerOptions hiddenWindow(int width = 320, int height = 240) {
  ViewerOptions options;
  options.title = "embody viewer test";
  options.width = width;
  options.height = height;
  options.visible = false;
  return options;
}

// Tests that need a window skip without an X display.
class ViewerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::getenv("DISPLAY")) {
      GTEST_SKIP() << "no X display: run under xvfb-run (xvfb-run -a -s \"-screen 0 "
                      "1280x1024x24\" ctest ...)";
    }
  }

  std::unique_ptr<Viewer> open(const ViewerOptions& options) {
    std::string error;
    auto viewer = Viewer::open(options, &error);
    EXPECT_TRUE(viewer) << error;
    if (viewer) {
      EXPECT_TRUE(error.empty()) << error;
      keepLoadedLibrariesMapped();
    }
    return viewer;
  }
};

TEST_F(ViewerTest, QuadrantColoursComeBackPixelExact) {
  auto viewer = open(hiddenWindow());
  ASSERT_TRUE(viewer);
  std::cout << "OpenGL " << viewer->glVersion() << "\n";
  viewer->show(quadrants(320, 240));
  const cv::Mat shown = viewer->readBack();
  ASSERT_EQ(shown.type(), CV_8UC3);
  ASSERT_EQ(shown.size(), cv::Size(320, 240));
  expectQuadrants(shown);
  // At 1:1 the quadrant edges fall exactly between pixels 159 | 160 and 119 | 120: no
  // flip, shift or blur.
  expectColours(shown, {{0, 0, kRed},
                        {159, 119, kRed},
                        {160, 119, kGreen},
                        {159, 120, kBlue},
                        {160, 120, kWhite},
                        {319, 239, kWhite}});
}

TEST_F(ViewerTest, VisibleWindowShowsTheSame) {
  ViewerOptions options = hiddenWindow();
  options.visible = true;
  auto viewer = open(options);
  ASSERT_TRUE(viewer);
  viewer->show(quadrants(320, 240));
  expectQuadrants(viewer->readBack());
}

TEST_F(ViewerTest, OverlaysAreDrawnWhereTheirPixelsAre) {
  auto viewer = open(hiddenWindow());
  ASSERT_TRUE(viewer);
  const std::vector<Overlay> scene = overlayScene();
  viewer->show(greyFrame(), scene);
  // Dots are squares on screen, discs in drawOverlays(): the probes are inside both.
  expectOverlayScene(viewer->readBack());
}

TEST_F(ViewerTest, FramesOfChangingSizeAreScaledToTheWindow) {
  auto viewer = open(hiddenWindow());
  ASSERT_TRUE(viewer);
  for (const cv::Size size : {cv::Size(320, 240), cv::Size(640, 480), cv::Size(160, 120),
                              cv::Size(1280, 960), cv::Size(320, 240)}) {
    viewer->show(quadrants(size.width, size.height));
    const cv::Mat shown = viewer->readBack();
    ASSERT_EQ(shown.size(), cv::Size(320, 240)) << "frame " << size;
    SCOPED_TRACE(::testing::Message() << "frame " << size);
    expectQuadrants(shown);
  }

  // Overlays follow the frame's scale: image pixel (200, 100) of a 640x480 frame lands
  // at window pixel (99.75, 49.75).
  Overlay dot;
  dot.points_px = {{200, 100}};
  dot.colour_bgr = cv::Scalar(kYellow);
  dot.width = 3;
  dot.as_points = true;
  viewer->show(quadrants(640, 480), std::span(&dot, 1));
  const cv::Mat shown = viewer->readBack();
  EXPECT_TRUE(colourNear(shown, 100, 50, kYellow));
  EXPECT_TRUE(colourNear(shown, 103, 50, kRed));
}

TEST_F(ViewerTest, OtherAspectRatiosGetBlackBars) {
  auto viewer = open(hiddenWindow());
  ASSERT_TRUE(viewer);
  viewer->show(quadrants(120, 240));  // tall: 120 px wide in the middle of 320
  const cv::Mat shown = viewer->readBack();
  expectColours(shown, {{50, 120, kBlack},
                        {270, 120, kBlack},
                        {130, 60, kRed},
                        {190, 60, kGreen},
                        {130, 180, kBlue},
                        {190, 180, kWhite}});

  viewer->show(quadrants(640, 120));  // wide: 320x60 in the middle of 240
  const cv::Mat wide = viewer->readBack();
  expectColours(wide, {{160, 40, kBlack}, {160, 200, kBlack}, {80, 110, kRed}, {240, 130, kWhite}});
}

TEST_F(ViewerTest, RegionOfALargerImageIsShown) {
  auto viewer = open(hiddenWindow());
  ASSERT_TRUE(viewer);
  cv::Mat big(480, 700, CV_8UC3, cv::Scalar(kMagenta));
  quadrants(320, 240).copyTo(big(cv::Rect(33, 17, 320, 240)));
  const cv::Mat region = big(cv::Rect(33, 17, 320, 240));
  ASSERT_FALSE(region.isContinuous());
  viewer->show(region);
  const cv::Mat shown = viewer->readBack();
  expectQuadrants(shown);
  EXPECT_TRUE(colourNear(shown, 0, 0, kRed));
  EXPECT_TRUE(colourNear(shown, 319, 239, kWhite));
}

TEST_F(ViewerTest, StateBeforeAndAfterShowing) {
  auto viewer = open(hiddenWindow());
  ASSERT_TRUE(viewer);
  EXPECT_FALSE(viewer->closeRequested());
  EXPECT_TRUE(colourNear(viewer->readBack(), 160, 120, kBlack));
  EXPECT_EQ(viewer->lastFrameMs(), 0);
  const cv::Mat frame = quadrants(320, 240);
  for (int i = 0; i < 20; ++i) viewer->show(frame);
  EXPECT_GT(viewer->lastFrameMs(), 0);
  EXPECT_LT(viewer->lastFrameMs(), 1000);
  EXPECT_FALSE(viewer->closeRequested());
  std::cout << "show() of 320x240 into 320x240: " << viewer->lastFrameMs() << " ms\n";
}

TEST_F(ViewerTest, TwoViewersAtOnce) {
  auto first = open(hiddenWindow());
  auto second = open(hiddenWindow(200, 100));
  ASSERT_TRUE(first && second);
  first->show(quadrants(320, 240));
  second->show(cv::Mat(100, 200, CV_8UC3, cv::Scalar(kGreen)));
  EXPECT_TRUE(colourNear(first->readBack(), 80, 60, kRed));
  EXPECT_TRUE(colourNear(second->readBack(), 100, 50, kGreen));
  first.reset();
  second->show(cv::Mat(100, 200, CV_8UC3, cv::Scalar(kBlue)));
  EXPECT_TRUE(colourNear(second->readBack(), 100, 50, kBlue));
}

TEST_F(ViewerTest, WrongFrameTypeThrows) {
  auto viewer = open(hiddenWindow());
  ASSERT_TRUE(viewer);
  EXPECT_THROW(viewer->show(cv::Mat()), Error);
  try {
    viewer->show(cv::Mat(240, 320, CV_8UC1, cv::Scalar(0)));
    FAIL() << "expected embody::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("CV_8UC3"), std::string::npos) << e.what();
  }
}

// Restores an environment variable when the test ends.
class ScopedUnsetEnv {
 public:
  explicit ScopedUnsetEnv(const char* name) : name_(name) {
    if (const char* value = std::getenv(name)) saved_ = value;
    ::unsetenv(name);
  }
  ~ScopedUnsetEnv() {
    if (saved_) ::setenv(name_, saved_->c_str(), 1);
  }

 private:
  const char* name_;
  std::optional<std::string> saved_;
};

TEST(ViewerOpenTest, ZeroWidthGivesNoWindowAndAnError) {
  ViewerOptions options = hiddenWindow();
  options.width = 0;
  std::string error;
  EXPECT_EQ(Viewer::open(options, &error), nullptr);
  EXPECT_NE(error.find("0x240"), std::string::npos) << error;
  EXPECT_EQ(Viewer::open(options, nullptr), nullptr);  // the error may be ignored
}

TEST(ViewerOpenTest, NoDisplayGivesNoWindowAndAnError) {
  const ScopedUnsetEnv display("DISPLAY"), wayland("WAYLAND_DISPLAY");
  std::string error;
  EXPECT_EQ(Viewer::open(hiddenWindow(), &error), nullptr);
  EXPECT_NE(error.find("DISPLAY is not set"), std::string::npos) << error;
}

}  // namespace
}  // namespace embody
