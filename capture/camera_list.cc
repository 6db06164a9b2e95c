// Which cameras there are (V4L2 nodes, then libcamera's), and opening one by the name the
// list gives it. <linux/videodev2.h> stays in this file and in v4l2_source.cc.
#include <fcntl.h>
#include <linux/videodev2.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "capture/frame_source.h"
#include "capture/internal.h"

namespace embody {
namespace {

using Code = CaptureStatus::Code;
using capture_internal::fourccText;
using capture_internal::makeStatus;
using capture_internal::xioctl;

constexpr char kLibcameraPrefix[] = "libcamera:";
constexpr char kNoCamera[] =
    "no camera found (looked for /dev/video* capture nodes and libcamera cameras)";

// The N of "videoN", or -1 for any other name.
long videoNodeNumber(const std::string& name) {
  const std::string prefix = "video";
  if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) return -1;
  long n = 0;
  for (size_t i = prefix.size(); i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9' || n > 100000000) return -1;
    n = n * 10 + (name[i] - '0');
  }
  return n;
}

// The discrete rates the driver lists for one format and size, in its order; empty for a
// stepwise or continuous range, or a driver that lists none.
std::vector<double> frameRates(int fd, uint32_t pixel_format, uint32_t width, uint32_t height) {
  std::vector<double> fps;
  for (uint32_t index = 0;; ++index) {
    v4l2_frmivalenum interval{};
    interval.index = index;
    interval.pixel_format = pixel_format;
    interval.width = width;
    interval.height = height;
    if (xioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &interval) == -1) break;
    if (interval.type != V4L2_FRMIVAL_TYPE_DISCRETE) return {};
    const v4l2_fract& period = interval.discrete;  // seconds per frame
    if (period.numerator > 0 && period.denominator > 0)
      fps.push_back(static_cast<double>(period.denominator) / period.numerator);
  }
  return fps;
}

// Every format and size of an open capture node, with their rates.
std::vector<CameraFormat> v4l2Formats(int fd) {
  std::vector<CameraFormat> formats;
  for (uint32_t format_index = 0;; ++format_index) {
    v4l2_fmtdesc desc{};
    desc.index = format_index;
    desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(fd, VIDIOC_ENUM_FMT, &desc) == -1) break;
    const std::string name = fourccText(desc.pixelformat);
    const auto add = [&](uint32_t width, uint32_t height) {
      formats.push_back({name, static_cast<int>(width), static_cast<int>(height),
                         frameRates(fd, desc.pixelformat, width, height)});
    };
    const size_t before = formats.size();
    for (uint32_t size_index = 0;; ++size_index) {
      v4l2_frmsizeenum size{};
      size.index = size_index;
      size.pixel_format = desc.pixelformat;
      if (xioctl(fd, VIDIOC_ENUM_FRAMESIZES, &size) == -1) break;
      if (size.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
        add(size.discrete.width, size.discrete.height);
        continue;
      }
      // Stepwise or continuous: one range, given at index 0 only.
      const v4l2_frmsize_stepwise& range = size.stepwise;
      add(range.min_width, range.min_height);
      if (range.max_width != range.min_width || range.max_height != range.min_height)
        add(range.max_width, range.max_height);
      break;
    }
    if (formats.size() == before) formats.push_back({name, 0, 0, {}});  // sizes not listed
  }
  return formats;
}

// The description of /dev node `device`, or false when it cannot be opened or is not a
// streaming video-capture node.
bool describeV4l2Node(const std::string& device, CameraDescription& description) {
  const int fd = open(device.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd == -1) return false;
  bool ok = false;
  v4l2_capability caps{};
  if (xioctl(fd, VIDIOC_QUERYCAP, &caps) == 0) {
    const uint32_t device_caps =
        caps.capabilities & V4L2_CAP_DEVICE_CAPS ? caps.device_caps : caps.capabilities;
    // A UVC camera's metadata node has V4L2_CAP_META_CAPTURE only: left out here.
    if ((device_caps & V4L2_CAP_VIDEO_CAPTURE) && (device_caps & V4L2_CAP_STREAMING)) {
      description.name = device;
      description.backend = "v4l2";
      const char* card = reinterpret_cast<const char*>(caps.card);
      description.label.assign(card, strnlen(card, sizeof(caps.card)));
      description.formats = v4l2Formats(fd);
      ok = true;
    }
  }
  close(fd);
  return ok;
}

std::vector<CameraDescription> listV4l2Cameras() {
  std::vector<std::pair<long, std::string>> nodes;
  std::error_code ec;
  for (std::filesystem::directory_iterator it("/dev", ec), end; !ec && it != end;
       it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (const long n = videoNodeNumber(name); n >= 0) nodes.emplace_back(n, it->path().string());
  }
  std::sort(nodes.begin(), nodes.end());
  std::vector<CameraDescription> cameras;
  for (const auto& [number, device] : nodes) {
    CameraDescription description;
    if (describeV4l2Node(device, description)) cameras.push_back(std::move(description));
  }
  return cameras;
}

}  // namespace

std::vector<CameraDescription> listCameras() {
  std::vector<CameraDescription> cameras;
  try {
    cameras = listV4l2Cameras();
  } catch (const std::exception&) {
    cameras.clear();  // out of memory, say: the libcamera cameras may still be listed
  }
  std::vector<CameraDescription> libcamera = capture_internal::describeLibcameraCameras();
  try {
    for (CameraDescription& camera : libcamera) cameras.push_back(std::move(camera));
  } catch (const std::exception&) {
  }
  return cameras;
}

CaptureStatus openCamera(const std::string& spec, int width, int height, double fps,
                         std::unique_ptr<FrameSource>& out) {
  out.reset();
  const std::string prefix = kLibcameraPrefix;
  if (spec.rfind("/dev/", 0) == 0) return openV4l2(spec, width, height, fps, out);
  if (spec.rfind(prefix, 0) == 0)
    return openLibcamera(spec.substr(prefix.size()), width, height, fps, out);
  if (!spec.empty() && spec != "auto")
    return makeStatus(Code::kBadArgument,
                      "camera '" + spec +
                          "': not a camera name; use a V4L2 device (/dev/video0), "
                          "libcamera:<id> (libcamera: alone for its first camera), or auto "
                          "for the first camera there is (`embody devices` lists them)");
  // Checked before looking, so that a bad request is not reported as a missing camera.
  if (width <= 0 || height <= 0 || !(fps > 0) || !std::isfinite(fps))
    return makeStatus(Code::kBadArgument, "camera: needs a positive width, height and fps");
  const std::vector<CameraDescription> cameras = listCameras();
  if (cameras.empty()) return makeStatus(Code::kNotFound, kNoCamera);
  // The first camera that opens: a board's first node may be one embody cannot convert
  // (an ISP's raw Bayer output, say) while a later one streams YUYV.
  std::string refusals;
  for (const CameraDescription& camera : cameras) {
    const CaptureStatus status =
        camera.backend == "libcamera"
            ? openLibcamera(camera.name.substr(prefix.size()), width, height, fps, out)
            : openV4l2(camera.name, width, height, fps, out);
    if (status.ok()) return status;
    refusals += (refusals.empty() ? "" : "; ") + status.message;
  }
  return makeStatus(Code::kUnsupported, "camera auto: no camera opened (" + refusals + ")");
}

}  // namespace embody
