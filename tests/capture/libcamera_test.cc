// libcamera without a camera: the error paths. With a camera (the vimc virtual driver
// will do): ten real frames.
#include <gtest/gtest.h>

#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "capture/frame_source.h"
#include "tests/capture/live_frames.h"

namespace embody {
namespace {

using Code = CaptureStatus::Code;

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// True (and the status says why) when this build has no libcamera.
bool builtWithoutLibcamera(const CaptureStatus& status) {
  return status.code == Code::kUnsupported && contains(status.message, "built without libcamera");
}

// The first camera's id, or empty with `why` saying why there is none to stream from.
std::string firstCamera(std::string& why) {
  std::unique_ptr<FrameSource> source;
  if (const CaptureStatus probe = openLibcamera("embody-probe-none", 640, 480, 30, source);
      builtWithoutLibcamera(probe)) {
    why = "embody was built without libcamera";
    return "";
  }
  const std::vector<std::string> cameras = listLibcameraCameras();
  if (cameras.empty()) {
    why = "no libcamera camera on this machine (vimc not loaded)";
    return "";
  }
  return cameras.front();
}

TEST(Libcamera, ListingIsStable) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus probe = openLibcamera("embody-probe-none", 640, 480, 30, source);
  const std::vector<std::string> first = listLibcameraCameras();
  if (builtWithoutLibcamera(probe)) {
    EXPECT_TRUE(first.empty()) << "a build without libcamera lists no camera";
    return;
  }
  // The probe's kNotFound names the cameras there are: the listing must agree.
  EXPECT_EQ(probe.code, Code::kNotFound) << probe.toString();
  for (const std::string& id : first) {
    EXPECT_FALSE(id.empty());
    EXPECT_TRUE(contains(probe.message, id)) << probe.message;
  }
  // Again: the shared CameraManager is started and stopped each time, and a second start
  // must see the same cameras.
  EXPECT_EQ(listLibcameraCameras(), first);
}

TEST(Libcamera, UnknownCameraIsNotFound) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openLibcamera("embody-no-such-camera", 640, 480, 30, source);
  if (builtWithoutLibcamera(status)) GTEST_SKIP() << status.message;
  EXPECT_EQ(status.code, Code::kNotFound) << status.toString();
  EXPECT_TRUE(contains(status.message, "embody-no-such-camera")) << status.message;
  for (const std::string& id : listLibcameraCameras())
    EXPECT_TRUE(contains(status.message, id))
        << "the message lists what exists: " << status.message;
  EXPECT_EQ(source, nullptr);
}

TEST(Libcamera, NoCameraAtAllIsNotFound) {
  if (!listLibcameraCameras().empty()) GTEST_SKIP() << "this machine has a libcamera camera";
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openLibcamera("", 640, 480, 30, source);
  if (builtWithoutLibcamera(status)) GTEST_SKIP() << status.message;
  EXPECT_EQ(status.code, Code::kNotFound) << status.toString();
  EXPECT_TRUE(contains(status.message, "no camera")) << status.message;
  EXPECT_EQ(source, nullptr);
}

TEST(Libcamera, BadArguments) {
  std::unique_ptr<FrameSource> source;
  EXPECT_EQ(openLibcamera("", 0, 480, 30, source).code, Code::kBadArgument);
  EXPECT_EQ(openLibcamera("", 640, -1, 30, source).code, Code::kBadArgument);
  EXPECT_EQ(openLibcamera("", 640, 480, -5, source).code, Code::kBadArgument);
  EXPECT_EQ(openLibcamera("", 640, 480, 0, source).code, Code::kBadArgument);
  EXPECT_EQ(source, nullptr);
}

TEST(Libcamera, ReadsFramesFromARealCamera) {
  std::string why;
  if (firstCamera(why).empty()) GTEST_SKIP() << why;
  const std::vector<std::string> cameras = listLibcameraCameras();
  std::unique_ptr<FrameSource> source;
  const CaptureStatus opened = openLibcamera(cameras.front(), 640, 480, 30, source);
  if (opened.code == Code::kUnsupported)
    GTEST_SKIP() << cameras.front() << " is not a usable camera here: " << opened.toString();
  ASSERT_TRUE(opened.ok()) << opened.toString();
  ASSERT_NE(source, nullptr);
  EXPECT_EQ(source->info().frame_count, -1) << "a camera is live";
  EXPECT_GT(source->info().width, 0);
  EXPECT_GT(source->info().height, 0);
  EXPECT_TRUE(contains(source->info().name, cameras.front())) << source->info().name;

  // While a source holds the shared CameraManager, listing must reuse it, not make a
  // second one (libcamera aborts on that).
  EXPECT_EQ(listLibcameraCameras(), cameras);

  EXPECT_TRUE(testing::expectLiveFrames(*source, 10)) << "every frame was one flat colour";
}

TEST(Libcamera, OpeningTwiceInARowShutsDownCleanly) {
  std::string why;
  const std::string camera = firstCamera(why);
  if (camera.empty()) GTEST_SKIP() << why;
  for (int round = 0; round < 2; ++round) {
    std::unique_ptr<FrameSource> source;
    const CaptureStatus opened = openLibcamera(camera, 320, 240, 30, source);
    if (opened.code == Code::kUnsupported) GTEST_SKIP() << opened.toString();
    ASSERT_TRUE(opened.ok()) << opened.toString();
    Frame frame;
    ASSERT_TRUE(source->read(frame).ok());
    // The destructor stops, frees and releases; the next round must acquire again.
  }
}

}  // namespace
}  // namespace embody
