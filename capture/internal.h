// Shared by the capture layer's .cc units only; not part of the public interface.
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

// A sidecar of a version this build does not read (openRecording maps it to kUnsupported).
class UnsupportedRecordingError : public Error {
 public:
  using Error::Error;
};

}  // namespace embody::capture_internal
