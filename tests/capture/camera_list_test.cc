// listCameras() and openCamera(): what the list holds on any machine, and how each form
// of camera name is routed. Without a camera only the routing and the error paths run;
// with one, every V4L2 camera listed must open.
#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "capture/frame_source.h"

namespace embody {
namespace {

using Code = CaptureStatus::Code;

constexpr char kNoCameraMessage[] =
    "no camera found (looked for /dev/video* capture nodes and libcamera cameras)";

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

bool startsWith(const std::string& text, const std::string& prefix) {
  return text.rfind(prefix, 0) == 0;
}

bool listsFormat(const CameraDescription& camera, const std::string& pixel_format) {
  return std::any_of(camera.formats.begin(), camera.formats.end(),
                     [&](const CameraFormat& f) { return f.pixel_format == pixel_format; });
}

TEST(CameraList, EntriesAreWellFormed) {
  const std::vector<CameraDescription> cameras = listCameras();
  bool seen_libcamera = false;
  long last_node = -1;
  for (const CameraDescription& camera : cameras) {
    SCOPED_TRACE(camera.name);
    if (startsWith(camera.name, "/dev/")) {
      EXPECT_EQ(camera.backend, "v4l2");
      EXPECT_FALSE(seen_libcamera) << "V4L2 nodes come before libcamera cameras";
      // /dev/videoN, in the order of N (video10 after video2).
      ASSERT_TRUE(startsWith(camera.name, "/dev/video"));
      const long node = std::stol(camera.name.substr(std::string("/dev/video").size()));
      EXPECT_GT(node, last_node);
      last_node = node;
    } else {
      EXPECT_TRUE(startsWith(camera.name, "libcamera:")) << "a name is /dev/... or libcamera:<id>";
      EXPECT_EQ(camera.backend, "libcamera");
      seen_libcamera = true;
    }
    EXPECT_FALSE(camera.backend.empty());
    for (const CameraFormat& format : camera.formats) {
      EXPECT_FALSE(format.pixel_format.empty());
      EXPECT_GE(format.width, 0);
      EXPECT_GE(format.height, 0);
      EXPECT_EQ(format.width == 0, format.height == 0) << format.pixel_format;
      for (double fps : format.fps) EXPECT_GT(fps, 0) << format.pixel_format;
      if (camera.backend == "libcamera") {
        EXPECT_TRUE(format.fps.empty());
      }
    }
  }
}

TEST(CameraList, LibcameraEntriesAreLibcamerasCameras) {
  std::vector<std::string> listed;
  for (const CameraDescription& camera : listCameras())
    if (camera.backend == "libcamera")
      listed.push_back(camera.name.substr(std::string("libcamera:").size()));
  EXPECT_EQ(listed, listLibcameraCameras());
}

TEST(CameraList, EveryListedV4l2CameraOpens) {
  std::vector<CameraDescription> v4l2;
  for (const CameraDescription& camera : listCameras())
    if (camera.backend == "v4l2") v4l2.push_back(camera);
  if (v4l2.empty()) GTEST_SKIP() << "no V4L2 capture node on this machine";
  for (const CameraDescription& camera : v4l2) {
    SCOPED_TRACE(camera.name + " (" + camera.label + ")");
    std::unique_ptr<FrameSource> source;
    const CaptureStatus status = openV4l2(camera.name, 640, 480, 30, source);
    if (listsFormat(camera, "YUYV") || listsFormat(camera, "MJPG")) {
      ASSERT_TRUE(status.ok()) << status.toString();
      EXPECT_EQ(source->info().name, camera.name);
      EXPECT_GT(source->info().width, 0);
      // The same node by openCamera.
      source.reset();
      EXPECT_TRUE(openCamera(camera.name, 640, 480, 30, source).ok());
    } else {
      // A node embody does not convert (a raw Bayer sensor, say): refused with a reason.
      EXPECT_EQ(status.code, Code::kUnsupported) << status.toString();
      EXPECT_TRUE(contains(status.message, camera.name)) << status.message;
    }
  }
}

TEST(CameraList, UnknownSpecIsBadArgument) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openCamera("bogus", 640, 480, 30, source);
  EXPECT_EQ(status.code, Code::kBadArgument) << status.toString();
  EXPECT_TRUE(contains(status.message, "bogus")) << status.message;
  // It names the forms that are accepted.
  EXPECT_TRUE(contains(status.message, "/dev/video0")) << status.message;
  EXPECT_TRUE(contains(status.message, "libcamera:")) << status.message;
  EXPECT_TRUE(contains(status.message, "auto")) << status.message;
  EXPECT_EQ(source, nullptr);
  // A relative path is not a device name either.
  EXPECT_EQ(openCamera("video0", 640, 480, 30, source).code, Code::kBadArgument);
}

TEST(CameraList, MissingDeviceIsNotFound) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openCamera("/dev/video-embody-none", 640, 480, 30, source);
  EXPECT_EQ(status.code, Code::kNotFound) << status.toString();
  EXPECT_TRUE(contains(status.message, "/dev/video-embody-none")) << status.message;
  EXPECT_EQ(source, nullptr);
}

TEST(CameraList, DevicePathGoesToV4l2) {
  // /dev/null exists but is no camera: openV4l2's own refusal comes back.
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openCamera("/dev/null", 640, 480, 30, source);
  EXPECT_EQ(status.code, Code::kUnsupported) << status.toString();
  EXPECT_TRUE(contains(status.message, "not a V4L2 device")) << status.message;
}

TEST(CameraList, UnknownLibcameraIdIsNotFound) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openCamera("libcamera:no-such-camera", 640, 480, 30, source);
  // kUnsupported: a build without libcamera.
  EXPECT_TRUE(status.code == Code::kNotFound || status.code == Code::kUnsupported)
      << status.toString();
  EXPECT_TRUE(contains(status.message, "no-such-camera")) << status.message;
  EXPECT_FALSE(contains(status.message, "libcamera:no-such-camera"))
      << "the prefix is not part of the id: " << status.message;
  EXPECT_EQ(source, nullptr);
}

TEST(CameraList, BareLibcameraPrefixIsTheFirstLibcameraCamera) {
  if (!listLibcameraCameras().empty()) GTEST_SKIP() << "this machine has a libcamera camera";
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openCamera("libcamera:", 640, 480, 30, source);
  EXPECT_TRUE(status.code == Code::kNotFound || status.code == Code::kUnsupported)
      << status.toString();
  EXPECT_EQ(source, nullptr);
}

TEST(CameraList, AutoWithNoCameraIsNotFound) {
  if (!listCameras().empty()) GTEST_SKIP() << "this machine has a camera";
  for (const std::string spec : {"", "auto"}) {
    SCOPED_TRACE("spec '" + spec + "'");
    std::unique_ptr<FrameSource> source;
    const CaptureStatus status = openCamera(spec, 640, 480, 30, source);
    EXPECT_EQ(status.code, Code::kNotFound) << status.toString();
    EXPECT_EQ(status.message, kNoCameraMessage);
    EXPECT_EQ(source, nullptr);
  }
}

TEST(CameraList, AutoChecksTheRequestFirst) {
  std::unique_ptr<FrameSource> source;
  EXPECT_EQ(openCamera("auto", 0, 480, 30, source).code, Code::kBadArgument);
  EXPECT_EQ(openCamera("", 640, 480, -1, source).code, Code::kBadArgument);
  EXPECT_EQ(source, nullptr);
}

}  // namespace
}  // namespace embody
