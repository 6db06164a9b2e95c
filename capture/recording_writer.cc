#include "capture/recording_writer.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <opencv2/videoio/registry.hpp>
#include <system_error>

#include "capture/internal.h"
#include "capture/ply.h"
#include "core/error.h"

namespace embody {

std::vector<VideoCodec> defaultVideoCodecs() {
  // Measured on Debian 12's OpenCV 4.6 / FFmpeg 5.1 (docs/recording-format.md): H.264 is
  // ~2.7x smaller than MPEG-4 part 2 and ~20x smaller than MJPEG at similar error, and a
  // Matroska file cut short still decodes up to the cut, while an mp4 loses its index.
  return {{"avc1", ".mkv"}, {"avc1", ".mp4"}, {"mp4v", ".mp4"}, {"MJPG", ".avi"}};
}

std::vector<VideoCodec> defaultMaskCodecs() { return {{"FFV1", ".mkv"}}; }

namespace {

constexpr const char* kPngFrames = "png frames";

// A writer for `codec` at `path` when this build can open one, else closed.
bool openWriter(cv::VideoWriter& writer, const std::filesystem::path& path, const VideoCodec& codec,
                double fps, cv::Size size, bool color) {
  if (codec.fourcc.size() != 4) return false;
  const int fourcc =
      cv::VideoWriter::fourcc(codec.fourcc[0], codec.fourcc[1], codec.fourcc[2], codec.fourcc[3]);
  const int backend =
      cv::videoio_registry::hasBackend(cv::CAP_FFMPEG) ? cv::CAP_FFMPEG : cv::CAP_ANY;
  try {
    writer.open(path.string(), backend, fourcc, fps, size, color);
  } catch (const cv::Exception&) {
    writer.release();
  }
  if (writer.isOpened()) return true;
  std::error_code ec;
  std::filesystem::remove(path, ec);  // a failed open may leave an empty file
  return false;
}

std::string describe(const VideoCodec& codec) { return codec.fourcc + " " + codec.extension; }

}  // namespace

struct RecordingWriter::Impl {
  std::filesystem::path sidecar;
  std::filesystem::path dir;
  std::string stem;
  Recording recording;
  RecordingWriterOptions options;
  cv::VideoWriter video;  // closed when the images go to PNG files
  cv::VideoWriter mask;
  std::string video_codec, mask_codec;
  std::filesystem::path frames_dir;  // NAME_frames, when anything goes to PNG files
  bool finished = false;

  std::string name() const { return sidecar.string(); }

  // Sets up NAME_frames/ and returns the sidecar's pattern for `suffix` ("" or "_mask").
  std::string usePngFrames(const std::string& suffix) {
    frames_dir = dir / (stem + "_frames");
    std::error_code ec;
    std::filesystem::create_directories(frames_dir, ec);
    if (ec) throw Error(name() + ": cannot create " + frames_dir.string() + ": " + ec.message());
    return stem + "_frames/%06d" + suffix + ".png";
  }

  // Opens `writer` on NAME<suffix><extension> with the first of `codecs` (`defaults` when
  // empty) that this build opens, else sets up PNG frames; sets the sidecar's `file` and
  // what was chosen.
  void openOutput(cv::VideoWriter& writer, const std::string& suffix,
                  const std::vector<VideoCodec>& codecs, const std::vector<VideoCodec>& defaults,
                  bool color, std::string& file, std::string& chosen) {
    if (options.storage == RecordingWriterOptions::Storage::kVideo) {
      const cv::Size size(recording.width, recording.height);
      for (const VideoCodec& codec : codecs.empty() ? defaults : codecs) {
        const std::string name = stem + suffix + codec.extension;
        if (openWriter(writer, dir / name, codec, recording.fps, size, color)) {
          file = name;
          chosen = describe(codec);
          return;
        }
      }
    }
    file = usePngFrames(suffix);
    chosen = kPngFrames;
  }

  void writePng(const cv::Mat& image, const std::string& pattern) {
    const std::filesystem::path file =
        dir / capture_internal::formatFramePattern(pattern, recording.frame_count);
    bool ok = false;
    try {
      ok = cv::imwrite(file.string(), image);
    } catch (const cv::Exception&) {
    }
    if (!ok) throw Error(name() + ": cannot write " + file.string());
  }
};

RecordingWriter::RecordingWriter(const std::filesystem::path& sidecar, Recording header,
                                 RecordingWriterOptions options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.sidecar = sidecar;
  m.dir = sidecar.parent_path();
  m.stem = sidecar.stem().string();
  m.options = std::move(options);
  m.recording = std::move(header);
  Recording& r = m.recording;
  r.frames.clear();
  r.frame_count = 0;
  r.video.clear();
  r.mask_video.clear();
  if (m.stem.empty()) throw Error(m.name() + ": RecordingWriter needs a NAME.json path");
  if (r.width <= 0 || r.height <= 0 || !(r.fps > 0))
    throw Error(m.name() + ": RecordingWriter needs a positive width, height and fps, got " +
                std::to_string(r.width) + "x" + std::to_string(r.height) + " at " +
                std::to_string(r.fps) + " fps");
  const bool png = m.options.storage == RecordingWriterOptions::Storage::kPngFrames;
  // 4:2:0 codecs silently crop an odd size to even (measured): refuse instead.
  if (!png && (r.width % 2 != 0 || r.height % 2 != 0))
    throw Error(m.name() + ": video storage needs an even width and height (4:2:0 chroma), got " +
                std::to_string(r.width) + "x" + std::to_string(r.height) +
                "; use Storage::kPngFrames");

  std::error_code ec;
  if (!m.dir.empty()) std::filesystem::create_directories(m.dir, ec);
  if (ec) throw Error(m.name() + ": cannot create " + m.dir.string() + ": " + ec.message());
  std::filesystem::remove(sidecar, ec);

  m.openOutput(m.video, "", m.options.video_codecs, defaultVideoCodecs(), true, r.video,
               m.video_codec);
  if (m.options.masks) {
    m.openOutput(m.mask, "_mask", m.options.mask_codecs, defaultMaskCodecs(), false, r.mask_video,
                 m.mask_codec);
  }
}

RecordingWriter::~RecordingWriter() = default;  // cv::VideoWriter closes its file

void RecordingWriter::writeRestMesh(const Vertices& vertices, const Triangles& triangles) {
  Impl& m = *impl_;
  const std::string file = m.stem + "_rest.ply";
  writePly(m.dir / file, vertices, triangles);
  if (!m.recording.subject) m.recording.subject.emplace();
  m.recording.subject->rest_mesh = file;
}

void RecordingWriter::append(const cv::Mat& image, const cv::Mat& mask, FrameTruth truth) {
  Impl& m = *impl_;
  Recording& r = m.recording;
  const std::string where = m.name() + ": frame " + std::to_string(r.frame_count);
  if (m.finished) throw Error(where + ": append() after finish()");
  if (image.type() != CV_8UC3 || image.cols != r.width || image.rows != r.height)
    throw Error(where + ": the image must be CV_8UC3 " + std::to_string(r.width) + "x" +
                std::to_string(r.height) + ", got type " + std::to_string(image.type()) + " " +
                std::to_string(image.cols) + "x" + std::to_string(image.rows));
  if (m.options.masks) {
    if (mask.type() != CV_8UC1 || mask.cols != r.width || mask.rows != r.height)
      throw Error(where + ": the mask must be CV_8UC1 " + std::to_string(r.width) + "x" +
                  std::to_string(r.height));
    // Anything but 0/255 means a blurred or resampled mask: not a person mask.
    if (cv::countNonZero((mask != 0) & (mask != 255)) > 0)
      throw Error(where + ": the mask has values other than 0 and 255");
  } else if (!mask.empty()) {
    throw Error(where + ": a mask was given, but the writer was made without masks");
  }
  if (!r.frames.empty() && truth.time_s < r.frames.back().time_s)
    throw Error(where + ": time_s " + std::to_string(truth.time_s) + " goes backwards");
  const size_t joints = r.joint_names.size();
  if ((!truth.joints_3d.empty() && truth.joints_3d.size() != joints) ||
      (!truth.joints_2d.empty() && truth.joints_2d.size() != joints))
    throw Error(where + ": joints_3d / joints_2d must have one entry per joint name (" +
                std::to_string(joints) + ")");

  if (m.video.isOpened())
    m.video.write(image);
  else
    m.writePng(image, r.video);
  if (m.options.masks) {
    if (m.mask.isOpened())
      m.mask.write(mask);
    else
      m.writePng(mask, r.mask_video);
  }
  truth.index = r.frame_count++;
  r.frames.push_back(std::move(truth));
}

void RecordingWriter::append(const cv::Mat& image, const cv::Mat& mask) {
  FrameTruth truth;
  truth.time_s = static_cast<double>(impl_->recording.frame_count) / impl_->recording.fps;
  append(image, mask, std::move(truth));
}

void RecordingWriter::finish() {
  Impl& m = *impl_;
  if (m.finished) return;
  m.video.release();  // flushes the encoder's delayed frames
  m.mask.release();
  m.finished = true;
  writeRecording(m.recording, m.sidecar);
  m.recording.sidecar = m.sidecar;
}

int64_t RecordingWriter::frameCount() const { return impl_->recording.frame_count; }
const Recording& RecordingWriter::recording() const { return impl_->recording; }
const std::string& RecordingWriter::videoCodec() const { return impl_->video_codec; }
const std::string& RecordingWriter::maskCodec() const { return impl_->mask_codec; }

}  // namespace embody
