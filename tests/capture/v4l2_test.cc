// V4L2 without a camera: the error paths. With a camera: a few real frames.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "capture/frame_source.h"
#include "tests/capture/clip.h"
#include "tests/capture/live_frames.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

using Code = CaptureStatus::Code;

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

std::string firstVideoDevice() {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator("/dev", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("video", 0) == 0) return entry.path().string();
  }
  return "";
}

TEST(V4l2, MissingDeviceIsNotFound) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openV4l2("/dev/video-embody-none", 640, 480, 30, source);
  EXPECT_EQ(status.code, Code::kNotFound);
  EXPECT_TRUE(contains(status.message, "/dev/video-embody-none")) << status.message;
  EXPECT_EQ(source, nullptr);
}

TEST(V4l2, NotACameraIsUnsupported) {
  std::unique_ptr<FrameSource> source;
  // A character device that is not V4L2: QUERYCAP fails.
  CaptureStatus status = openV4l2("/dev/null", 640, 480, 30, source);
  EXPECT_EQ(status.code, Code::kUnsupported) << status.toString();
  EXPECT_TRUE(contains(status.message, "/dev/null")) << status.message;
  // A regular file.
  const auto file = testing::scratchDir() / "video0";
  testing::writeText(file, "x");
  status = openV4l2(file.string(), 640, 480, 30, source);
  EXPECT_EQ(status.code, Code::kUnsupported) << status.toString();
  EXPECT_EQ(source, nullptr);
}

TEST(V4l2, BadArguments) {
  std::unique_ptr<FrameSource> source;
  EXPECT_EQ(openV4l2("/dev/video0", 0, 480, 30, source).code, Code::kBadArgument);
  EXPECT_EQ(openV4l2("/dev/video0", 640, 480, 0, source).code, Code::kBadArgument);
}

TEST(V4l2, ReadsFramesFromARealCamera) {
  const std::string device = firstVideoDevice();
  if (device.empty()) GTEST_SKIP() << "no /dev/video* device on this machine";
  std::unique_ptr<FrameSource> source;
  const CaptureStatus opened = openV4l2(device, 640, 480, 30, source);
  if (opened.code == Code::kUnsupported || opened.code == Code::kBadArgument)
    GTEST_SKIP() << device << " is not a usable camera here: " << opened.toString();
  ASSERT_TRUE(opened.ok()) << opened.toString();
  EXPECT_EQ(source->info().frame_count, -1) << "a camera is live";
  EXPECT_GT(source->info().width, 0);
  testing::expectLiveFrames(*source, 5);
}

}  // namespace
}  // namespace embody
