// Public header of embody_capture.
// The capture layer's one public interface: a FrameSource hands out BGR frames one at a
// time, whatever produces them (a recording being replayed, a video file, a folder of
// images, a V4L2 or libcamera camera). Failures of a device or stream come back as a
// CaptureStatus value with a reason; nothing throws across this boundary.
//
// No OpenCV-videoio, V4L2 or libcamera type appears here: the implementations live in
// their own .cc units behind the factories below.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

namespace embody {

struct Frame {
  // CV_8UC3, BGR. The buffer is reused across reads (no allocation per frame once the
  // first frame is in), so clone() what must outlive the next read.
  cv::Mat image;
  int64_t index = -1;      // 0-based position in the stream
  double timestamp_s = 0;  // seconds since the first frame of the stream (or of the device)
};

struct SourceInfo {
  std::string name;  // a file path or device path, for messages
  int width = 0;     // pixels; 0 when not known before the first frame
  int height = 0;
  double fps = 0;            // nominal rate; 0 when unknown
  int64_t frame_count = -1;  // -1 = live or unknown length
};

struct CaptureStatus {
  enum class Code {
    kOk,
    kEndOfStream,  // no more frames; not an error
    kNotFound,     // the file or device does not exist
    kCorrupt,      // the data is damaged or inconsistent (message names file and frame)
    kDeviceLost,   // a live device went away mid-stream
    kUnsupported,  // valid but not something this build can handle
    kBadArgument,  // the caller asked for something impossible
  };
  Code code = Code::kOk;
  std::string message;  // empty when ok

  bool ok() const { return code == Code::kOk; }
  // "corrupt: <message>", for logs and test failures.
  std::string toString() const;
};

const char* toString(CaptureStatus::Code code);

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual const SourceInfo& info() const = 0;
  // Blocks until the next frame is in `frame`. After any status other than kOk, every
  // later read returns that same status (a source does not recover by itself).
  virtual CaptureStatus read(Frame& frame) = 0;
};

// Replays a recording (docs/recording-format.md) given its JSON sidecar. Timestamps and
// frame count come from the sidecar; the ground truth and mask of the frame last read are
// available through recordingOf(), frameTruthOf() and maskOf() in capture/recording.h.
// A bad sidecar returns kNotFound / kCorrupt / kUnsupported naming the file and field.
CaptureStatus openRecording(const std::filesystem::path& sidecar_json,
                            std::unique_ptr<FrameSource>& out);

// Any video OpenCV's FFmpeg backend decodes (mp4, mkv, avi, ...). frame_count is the
// container's count (-1 when it does not say); a decoder that stops before it reports
// kCorrupt naming the file and frame, not a quiet end of stream. Timestamps are the
// decoder's presentation times.
CaptureStatus openVideoFile(const std::filesystem::path& video, std::unique_ptr<FrameSource>& out);

// A directory of numbered frames: files whose name is digits only (leading zeros
// allowed) with extension .png, .jpg or .jpeg, in numeric order. Other files (such as
// 000000_mask.png) are ignored. A frame numbered n has timestamp (n - first) / fps, so
// gaps in the numbering show as gaps in time.
CaptureStatus openImageSequence(const std::filesystem::path& directory, double fps,
                                std::unique_ptr<FrameSource>& out);

// A V4L2 camera such as "/dev/video0", streaming YUYV or MJPEG at (about) the requested
// size and rate, converted to BGR. info() holds what the driver actually chose. An
// unplugged camera returns kDeviceLost.
CaptureStatus openV4l2(const std::string& device, int width, int height, double fps,
                       std::unique_ptr<FrameSource>& out);

// A libcamera camera by id (as listLibcameraCameras() gives; empty = the first camera),
// one Viewfinder stream at (about) the requested size and rate in a format converted to
// BGR (RGB888/BGR888, XRGB8888/XBGR8888, YUYV/UYVY, MJPEG or NV12/NV21). info() holds the
// size the pipeline actually chose. An unknown id is kNotFound naming the cameras there
// are; an unplugged camera, or none completing a frame for 2 s, returns kDeviceLost; a
// build without libcamera returns kUnsupported.
CaptureStatus openLibcamera(const std::string& camera_id, int width, int height, double fps,
                            std::unique_ptr<FrameSource>& out);

// The ids of the cameras libcamera sees now; empty when there is none or when built
// without libcamera.
std::vector<std::string> listLibcameraCameras();

// One way a camera can stream: a pixel format at one frame size, with the rates offered.
struct CameraFormat {
  // A V4L2 FourCC such as "YUYV" or "MJPG", or libcamera's format name ("YUYV", "NV12",
  // "MJPEG"). Not every listed format is one embody converts (see openV4l2/openLibcamera).
  std::string pixel_format;
  int width = 0;  // pixels; 0 (with height) when the device lists no sizes for the format
  int height = 0;
  // Frames per second, as the device lists them (often highest first). Empty when it does
  // not say, or gives a range instead of discrete rates (libcamera never says here).
  std::vector<double> fps;
};

struct CameraDescription {
  // What openCamera() (and --camera) accepts: "/dev/video0" or "libcamera:<id>".
  std::string name;
  std::string backend;  // "v4l2" or "libcamera"
  std::string label;    // the card (V4L2) or model (libcamera) name, for people
  // Every format at every size the device lists. A V4L2 driver giving a stepwise or
  // continuous size range is listed at its smallest and its largest size.
  std::vector<CameraFormat> formats;
};

// The cameras on this machine now: the V4L2 nodes /dev/video<N> (in the order of N) that
// capture video and stream (metadata and output nodes are left out), then the cameras
// libcamera sees. libcamera's UVC handler sees a USB webcam too, so one webcam can be
// listed twice, once per backend; either name opens it. A node that cannot be opened
// (no permission: not in group video, say) is left out. Never throws; empty when there is none.
std::vector<CameraDescription> listCameras();

// Opens a camera by the name listCameras() gives it: "/dev/..." is openV4l2, "libcamera:ID"
// is openLibcamera(ID) ("libcamera:" alone: libcamera's first camera), and "" or "auto"
// the first camera in listCameras()' order (V4L2 first) that opens: kNotFound when there
// is none, kUnsupported with every camera's refusal when none opens. width, height
// (pixels) and fps are the request, as for those two. Any other spec is kBadArgument
// naming it and the accepted forms.
CaptureStatus openCamera(const std::string& spec, int width, int height, double fps,
                         std::unique_ptr<FrameSource>& out);

}  // namespace embody
