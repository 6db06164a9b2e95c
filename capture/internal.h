// Internal header of embody_capture, shared by its .cc units only: not part of the
// public interface, not installed.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "capture/frame_source.h"
#include "core/error.h"

namespace embody::capture_internal {

inline CaptureStatus makeStatus(CaptureStatus::Code code, std::string message) {
  CaptureStatus status;
  status.code = code;
  status.message = std::move(message);
  return status;
}

// A video decoded by OpenCV. stated_frame_count >= 0 is authoritative (a recording's
// sidecar): exactly that many frames are delivered, and a decoder that stops earlier is
// kCorrupt. stated_frame_count < 0 takes the container's count.
CaptureStatus openVideoStream(const std::filesystem::path& video, int64_t stated_frame_count,
                              std::unique_ptr<FrameSource>& out);

// Still images decoded one per read; `timestamps_s` has one entry per file.
CaptureStatus openImageFiles(const std::string& name, std::vector<std::filesystem::path> files,
                             std::vector<double> timestamps_s, double fps,
                             std::unique_ptr<FrameSource>& out);

// Decodes a PNG or JPEG held in `bytes` into `image` as CV_8UC3 BGR, reusing its buffer
// when the size matches. False (never an exception) when it does not decode.
bool decodeImage(const cv::Mat& bytes, cv::Mat& image);

// A numbered-image pattern is a path with exactly one "%d" or "%0Nd" (N = 1..9) and no
// other '%'. Returns an empty string when `pattern` is one, else why not.
std::string checkFramePattern(const std::string& pattern);
bool isFramePattern(const std::string& path);
// `pattern` (already checked) with its conversion replaced by `index`.
std::string formatFramePattern(const std::string& pattern, int64_t index);

// What the live sources (V4L2, libcamera) share: frames numbered from 0, timestamps in
// seconds since the first good frame, and the bad-frame policy. Cheap webcams send the odd
// broken MJPEG frame and pipelines flag one now and then: those are skipped, but
// kMaxBadFramesInARow in a row end the stream as kCorrupt.
class LiveFrameCounter {
 public:
  static constexpr int kMaxBadFramesInARow = 10;

  // A good frame taken at `device_time_s` (seconds, the device's clock): sets the frame's
  // index and timestamp and ends a run of broken frames.
  void good(double device_time_s, Frame& frame) {
    if (first_timestamp_s_ < 0) first_timestamp_s_ = device_time_s;
    frame.timestamp_s = device_time_s - first_timestamp_s_;
    frame.index = next_++;
    bad_in_a_row_ = 0;
  }

  // One more broken frame: ok to read on, or kCorrupt naming `source` once that makes
  // kMaxBadFramesInARow in a row.
  CaptureStatus broken(const std::string& source) {
    if (++bad_in_a_row_ < kMaxBadFramesInARow) return {};
    return makeStatus(CaptureStatus::Code::kCorrupt, source + ": " + std::to_string(bad_in_a_row_) +
                                                         " broken frames in a row (after frame " +
                                                         std::to_string(next_) + ")");
  }

 private:
  int64_t next_ = 0;
  double first_timestamp_s_ = -1;
  int bad_in_a_row_ = 0;
};

// V4L2 helpers of v4l2_source.cc and camera_list.cc (defined in the first): ioctl retried
// on EINTR; a FourCC as text ("YUYV", "MJPG"; trailing blanks dropped, "-BE" for the
// big-endian flag V4L2 sets in bit 31).
int xioctl(int fd, unsigned long request, void* arg);
std::string fourccText(uint32_t fourcc);

// The cameras libcamera sees, for listCameras() (libcamera_source.cc): names
// "libcamera:<id>", the Viewfinder stream's formats and sizes, no rates. Empty when there
// is none or when built without libcamera; never throws.
std::vector<CameraDescription> describeLibcameraCameras();

// A sidecar of a version this build does not read (openRecording maps it to kUnsupported).
class UnsupportedRecordingError : public Error {
 public:
  using Error::Error;
};

}  // namespace embody::capture_internal
