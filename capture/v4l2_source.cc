// A V4L2 camera: YUYV or MJPEG through memory-mapped streaming buffers, converted to
// BGR. <linux/videodev2.h> stays in this file.
#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/internal.h"

namespace embody {
namespace {

using Code = CaptureStatus::Code;
using capture_internal::fourccText;
using capture_internal::makeStatus;
using capture_internal::xioctl;

constexpr int kBufferCount = 4;
// A camera that sends nothing for this long is treated as gone.
constexpr int kFrameTimeoutMs = 5000;

std::string errnoText() { return std::strerror(errno); }

bool isDeviceGone(int error) { return error == ENODEV || error == EIO || error == ENXIO; }

struct MappedBuffer {
  void* start = MAP_FAILED;
  size_t length = 0;
};

class V4l2Source : public FrameSource {
 public:
  V4l2Source(int fd, SourceInfo info, uint32_t pixel_format, uint32_t bytes_per_line)
      : fd_(fd),
        info_(std::move(info)),
        pixel_format_(pixel_format),
        bytes_per_line_(bytes_per_line) {}

  ~V4l2Source() override {
    if (streaming_) {
      v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      xioctl(fd_, VIDIOC_STREAMOFF, &type);
    }
    for (const MappedBuffer& b : buffers_)
      if (b.start != MAP_FAILED) munmap(b.start, b.length);
    close(fd_);
  }

  // Maps and queues the buffers and starts streaming.
  CaptureStatus start() {
    v4l2_requestbuffers request{};
    request.count = kBufferCount;
    request.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    request.memory = V4L2_MEMORY_MMAP;
    if (xioctl(fd_, VIDIOC_REQBUFS, &request) == -1)
      return makeStatus(Code::kUnsupported,
                        info_.name + ": VIDIOC_REQBUFS (mmap streaming) failed: " + errnoText());
    if (request.count < 2)
      return makeStatus(Code::kUnsupported, info_.name + ": the driver gave only " +
                                                std::to_string(request.count) + " buffer");
    buffers_.resize(request.count);
    for (uint32_t i = 0; i < request.count; ++i) {
      v4l2_buffer buf{};
      buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      buf.memory = V4L2_MEMORY_MMAP;
      buf.index = i;
      if (xioctl(fd_, VIDIOC_QUERYBUF, &buf) == -1)
        return makeStatus(Code::kUnsupported, info_.name + ": VIDIOC_QUERYBUF: " + errnoText());
      buffers_[i].length = buf.length;
      buffers_[i].start =
          mmap(nullptr, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buf.m.offset);
      if (buffers_[i].start == MAP_FAILED)
        return makeStatus(Code::kUnsupported, info_.name + ": mmap: " + errnoText());
      if (xioctl(fd_, VIDIOC_QBUF, &buf) == -1)
        return makeStatus(Code::kUnsupported, info_.name + ": VIDIOC_QBUF: " + errnoText());
    }
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(fd_, VIDIOC_STREAMON, &type) == -1)
      return makeStatus(isDeviceGone(errno) ? Code::kDeviceLost : Code::kUnsupported,
                        info_.name + ": VIDIOC_STREAMON: " + errnoText());
    streaming_ = true;
    return {};
  }

  const SourceInfo& info() const override { return info_; }

  CaptureStatus read(Frame& frame) override {
    if (!sticky_.ok()) return sticky_;
    for (;;) {
      v4l2_buffer buf{};
      if (CaptureStatus status = dequeue(buf); !status.ok()) return sticky_ = status;
      const bool ok = (buf.flags & V4L2_BUF_FLAG_ERROR) == 0 && convert(buf, frame.image);
      if (ok) frames_.good(buf.timestamp.tv_sec + buf.timestamp.tv_usec * 1e-6, frame);
      // Hand the buffer back before anything else: the driver fills it meanwhile.
      if (xioctl(fd_, VIDIOC_QBUF, &buf) == -1)
        return sticky_ = makeStatus(isDeviceGone(errno) ? Code::kDeviceLost : Code::kCorrupt,
                                    info_.name + ": VIDIOC_QBUF: " + errnoText());
      if (ok) return {};
      if (CaptureStatus status = frames_.broken(info_.name); !status.ok()) return sticky_ = status;
    }
  }

 private:
  CaptureStatus dequeue(v4l2_buffer& buf) {
    for (;;) {
      pollfd p{fd_, POLLIN, 0};
      const int r = poll(&p, 1, kFrameTimeoutMs);
      if (r == -1 && errno == EINTR) continue;
      if (r == -1) return makeStatus(Code::kDeviceLost, info_.name + ": poll: " + errnoText());
      if (r == 0)
        return makeStatus(Code::kDeviceLost, info_.name + ": no frame for " +
                                                 std::to_string(kFrameTimeoutMs / 1000) + " s");
      if (p.revents & (POLLERR | POLLHUP | POLLNVAL))
        return makeStatus(Code::kDeviceLost, info_.name + ": the device went away");
      buf = v4l2_buffer{};
      buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      buf.memory = V4L2_MEMORY_MMAP;
      if (xioctl(fd_, VIDIOC_DQBUF, &buf) == 0) {
        if (buf.index >= buffers_.size())
          return makeStatus(Code::kCorrupt, info_.name + ": the driver returned buffer " +
                                                std::to_string(buf.index));
        return {};
      }
      if (errno == EAGAIN) continue;
      return makeStatus(isDeviceGone(errno) ? Code::kDeviceLost : Code::kCorrupt,
                        info_.name + ": VIDIOC_DQBUF: " + errnoText());
    }
  }

  // The buffer as BGR in `image` (reused). False for a broken frame.
  bool convert(const v4l2_buffer& buf, cv::Mat& image) {
    uchar* data = static_cast<uchar*>(buffers_[buf.index].start);
    const size_t used = std::min<size_t>(buf.bytesused, buffers_[buf.index].length);
    try {
      if (pixel_format_ == V4L2_PIX_FMT_YUYV) {
        if (used < static_cast<size_t>(bytes_per_line_) * info_.height) return false;
        const cv::Mat yuyv(info_.height, info_.width, CV_8UC2, data, bytes_per_line_);
        cv::cvtColor(yuyv, image, cv::COLOR_YUV2BGR_YUYV);
        return true;
      }
      if (used == 0) return false;
      const cv::Mat jpeg(1, static_cast<int>(used), CV_8UC1, data);
      return capture_internal::decodeImage(jpeg, image) && image.cols == info_.width &&
             image.rows == info_.height;
    } catch (const cv::Exception&) {
      return false;
    }
  }

  int fd_;
  SourceInfo info_;
  uint32_t pixel_format_;
  uint32_t bytes_per_line_;
  std::vector<MappedBuffer> buffers_;
  bool streaming_ = false;
  capture_internal::LiveFrameCounter frames_;
  CaptureStatus sticky_;
};

struct Choice {
  v4l2_format format{};
  double fps = 0;
};

// Sets `pixel_format` near the requested size and rate; what the driver really chose.
bool trySetFormat(int fd, uint32_t pixel_format, int width, int height, double fps,
                  Choice& choice) {
  v4l2_format format{};
  format.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  format.fmt.pix.width = static_cast<uint32_t>(width);
  format.fmt.pix.height = static_cast<uint32_t>(height);
  format.fmt.pix.pixelformat = pixel_format;
  format.fmt.pix.field = V4L2_FIELD_NONE;
  if (xioctl(fd, VIDIOC_S_FMT, &format) == -1 || format.fmt.pix.pixelformat != pixel_format)
    return false;
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  parm.parm.capture.timeperframe.numerator = 1000;
  parm.parm.capture.timeperframe.denominator = static_cast<uint32_t>(std::lround(fps * 1000));
  xioctl(fd, VIDIOC_S_PARM, &parm);  // drivers without rate control refuse: not fatal
  choice.format = format;
  choice.fps = 0;
  if (xioctl(fd, VIDIOC_G_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0)
    choice.fps = static_cast<double>(parm.parm.capture.timeperframe.denominator) /
                 parm.parm.capture.timeperframe.numerator;
  return true;
}

}  // namespace

CaptureStatus openV4l2(const std::string& device, int width, int height, double fps,
                       std::unique_ptr<FrameSource>& out) {
  out.reset();
  if (width <= 0 || height <= 0 || !(fps > 0))
    return makeStatus(Code::kBadArgument, device + ": needs a positive width, height and fps");
  struct stat st {};
  if (stat(device.c_str(), &st) == -1)
    return makeStatus(Code::kNotFound, device + ": no such device (" + errnoText() + ")");
  if (!S_ISCHR(st.st_mode))
    return makeStatus(Code::kUnsupported, device + ": not a character device, so not a camera");
  const int fd = open(device.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd == -1)
    return makeStatus(
        errno == ENOENT || errno == ENODEV || errno == ENXIO ? Code::kNotFound : Code::kBadArgument,
        device + ": cannot open: " + errnoText() +
            (errno == EACCES ? " (is the user in group 'video'?)" : ""));
  const auto fail = [fd](Code code, std::string message) {
    close(fd);
    return makeStatus(code, std::move(message));
  };

  v4l2_capability caps{};
  if (xioctl(fd, VIDIOC_QUERYCAP, &caps) == -1)
    return fail(Code::kUnsupported,
                device + ": not a V4L2 device (VIDIOC_QUERYCAP: " + errnoText() + ")");
  const uint32_t device_caps =
      caps.capabilities & V4L2_CAP_DEVICE_CAPS ? caps.device_caps : caps.capabilities;
  if (!(device_caps & V4L2_CAP_VIDEO_CAPTURE))
    return fail(Code::kUnsupported, device +
                                        ": not a video capture device (a metadata or "
                                        "output node?)");
  if (!(device_caps & V4L2_CAP_STREAMING))
    return fail(Code::kUnsupported, device + ": does not support streaming I/O");

  // YUYV needs no decoding, but USB 2 cameras offer large sizes at full rate only as
  // MJPEG: take YUYV when it gives the size and (about) the rate, else the better one.
  Choice chosen;
  bool have = false;
  const auto score = [&](const Choice& c) {
    const bool size_ok = c.format.fmt.pix.width == static_cast<uint32_t>(width) &&
                         c.format.fmt.pix.height == static_cast<uint32_t>(height);
    const bool rate_ok = c.fps == 0 || c.fps >= 0.9 * fps;
    return (size_ok ? 2 : 0) + (rate_ok ? 1 : 0);
  };
  for (uint32_t pixel_format : {V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_MJPEG}) {
    Choice c;
    if (!trySetFormat(fd, pixel_format, width, height, fps, c)) continue;
    if (!have || score(c) > score(chosen)) {
      chosen = c;
      have = true;
    }
    if (score(chosen) == 3) break;
  }
  if (!have)
    return fail(Code::kUnsupported, device + " (" + reinterpret_cast<const char*>(caps.card) +
                                        "): offers neither YUYV nor MJPEG");
  // Set the winner again: the last attempt may have been the other format.
  Choice final_choice;
  if (!trySetFormat(fd, chosen.format.fmt.pix.pixelformat, width, height, fps, final_choice))
    return fail(Code::kUnsupported, device + ": VIDIOC_S_FMT " +
                                        fourccText(chosen.format.fmt.pix.pixelformat) +
                                        " failed the second time: " + errnoText());
  const v4l2_pix_format& pix = final_choice.format.fmt.pix;

  SourceInfo info;
  info.name = device;
  info.width = static_cast<int>(pix.width);
  info.height = static_cast<int>(pix.height);
  info.fps = final_choice.fps > 0 ? final_choice.fps : fps;
  info.frame_count = -1;
  const uint32_t bytes_per_line = pix.bytesperline > 0 ? pix.bytesperline : pix.width * 2;
  auto source = std::make_unique<V4l2Source>(fd, std::move(info), pix.pixelformat, bytes_per_line);
  if (CaptureStatus status = source->start(); !status.ok()) return status;  // closes fd
  out = std::move(source);
  return {};
}

namespace capture_internal {

int xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do {
    r = ioctl(fd, request, arg);
  } while (r == -1 && errno == EINTR);
  return r;
}

std::string fourccText(uint32_t f) {
  std::string text;
  for (int shift = 0; shift < 32; shift += 8)
    text += static_cast<char>((f >> shift) & (shift == 24 ? 0x7f : 0xff));
  while (!text.empty() && (text.back() == ' ' || text.back() == '\0')) text.pop_back();
  if (f & (1u << 31)) text += "-BE";
  return text;
}

}  // namespace capture_internal

}  // namespace embody
