// Public header of embody_capture.
// Writes a recording (docs/recording-format.md): the colour video, optionally a lossless
// mask video and a rest mesh, and on finish() the sidecar. The synthetic renderer and a
// live `embody record` both write through this.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "capture/recording.h"
#include "core/mesh.h"

namespace embody {

struct VideoCodec {
  std::string fourcc;     // e.g. "avc1"
  std::string extension;  // the container, e.g. ".mkv"
};

struct RecordingWriterOptions {
  enum class Storage {
    kVideo,      // NAME.mkv (+ NAME_mask.mkv): compact, the colour lossy
    kPngFrames,  // NAME_frames/000000.png (+ 000000_mask.png): lossless, large
  };
  Storage storage = Storage::kVideo;
  bool masks = false;  // every append() then takes a person mask
  // Tried in order, the first one this OpenCV/FFmpeg build opens wins; empty = the
  // defaults below. When none opens, frames go to PNG files instead.
  std::vector<VideoCodec> video_codecs;
  std::vector<VideoCodec> mask_codecs;  // must be lossless
};

// H.264 in Matroska first, then H.264 in mp4, MPEG-4 part 2 in mp4, Motion JPEG in avi.
std::vector<VideoCodec> defaultVideoCodecs();
// FFV1 (lossless) grey in Matroska.
std::vector<VideoCodec> defaultMaskCodecs();

// Throws embody::Error on bad input (wrong image size or type, a mask not 0/255, time
// going backwards) and when files cannot be created.
class RecordingWriter {
 public:
  // `header` holds what does not change per frame: fps, width, height (both even for
  // video storage: the codecs are 4:2:0), camera, subject, joint_names, generator. Its
  // video, mask_video, frame_count and frames are filled in here. Writes next to
  // `sidecar` (NAME.json): NAME.mkv, NAME_mask.mkv or NAME_frames/. An existing
  // NAME.json is deleted at once, so a run that dies leaves no stale sidecar.
  RecordingWriter(const std::filesystem::path& sidecar, Recording header,
                  RecordingWriterOptions options = {});
  // Closes the files; without finish() there is no sidecar, so no recording.
  ~RecordingWriter();
  RecordingWriter(const RecordingWriter&) = delete;
  RecordingWriter& operator=(const RecordingWriter&) = delete;

  // Writes NAME_rest.ply and names it in subject.rest_mesh (creating the subject).
  void writeRestMesh(const Vertices& vertices, const Triangles& triangles);

  // `image` CV_8UC3 BGR of the header's size; `mask` CV_8UC1 with values 0 and 255 when
  // options.masks, else empty. truth.index is set here; truth.time_s is kept.
  void append(const cv::Mat& image, const cv::Mat& mask, FrameTruth truth);
  // Same with no ground truth and time_s = index / fps.
  void append(const cv::Mat& image, const cv::Mat& mask = cv::Mat());

  // Flushes the videos and writes the sidecar. No append() after this.
  void finish();

  int64_t frameCount() const;
  const Recording& recording() const;  // as the sidecar will say / said
  // What was chosen, e.g. "avc1 .mkv", "FFV1 .mkv" or "png frames"; empty for no mask.
  const std::string& videoCodec() const;
  const std::string& maskCodec() const;

 private:
  struct Impl;  // keeps cv::VideoWriter (videoio) out of this header
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
