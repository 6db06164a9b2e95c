// RecordingWriter -> openRecording: what was written is what is replayed, and damaged
// recordings fail with a reason instead of crashing or pretending to be complete.
#include <gtest/gtest.h>

#include <functional>
#include <nlohmann/json.hpp>

#include "capture/frame_source.h"
#include "capture/ply.h"
#include "capture/recording.h"
#include "capture/recording_writer.h"
#include "core/error.h"
#include "tests/capture/clip.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

using Code = CaptureStatus::Code;
using nlohmann::json;
using testing::ClipSpec;

// H.264 at this size and texture measures about 3.5 grey levels; MJPEG/MPEG-4 about 3-5.
constexpr double kMaxMeanAbsDiff = 8.0;

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// Reads until the source stops; returns the number of frames read and the final status.
std::pair<int, CaptureStatus> drain(FrameSource& source) {
  Frame frame;
  int n = 0;
  for (;;) {
    CaptureStatus status = source.read(frame);
    if (!status.ok()) return {n, status};
    ++n;
  }
}

void expectReplaysClip(const std::filesystem::path& sidecar, const ClipSpec& spec, bool lossless) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus opened = openRecording(sidecar, source);
  ASSERT_TRUE(opened.ok()) << opened.toString();
  EXPECT_EQ(source->info().width, spec.width);
  EXPECT_EQ(source->info().height, spec.height);
  EXPECT_EQ(source->info().fps, spec.fps);
  EXPECT_EQ(source->info().frame_count, spec.frames);
  EXPECT_EQ(frameTruthOf(*source), nullptr) << "nothing read yet";
  EXPECT_EQ(maskOf(*source), nullptr) << "nothing read yet";
  const Recording* rec = recordingOf(*source);
  ASSERT_NE(rec, nullptr);
  ASSERT_TRUE(rec->subject.has_value());
  EXPECT_EQ(rec->subject->measurements.height_m, 1.7234);
  EXPECT_EQ(rec->joint_names.size(), 3u);

  Frame frame;
  const uchar* image_buffer = nullptr;
  const uchar* mask_buffer = nullptr;
  double worst_diff = 0;
  for (int i = 0; i < spec.frames; ++i) {
    SCOPED_TRACE("frame " + std::to_string(i));
    const CaptureStatus status = source->read(frame);
    ASSERT_TRUE(status.ok()) << status.toString();
    EXPECT_EQ(frame.index, i);
    const FrameTruth expected = testing::clipTruth(spec, i);
    EXPECT_EQ(frame.timestamp_s, expected.time_s);
    ASSERT_EQ(frame.image.type(), CV_8UC3);
    ASSERT_EQ(frame.image.size(), cv::Size(spec.width, spec.height));
    const double diff = testing::meanAbsDiff(frame.image, testing::clipImage(spec, i));
    worst_diff = std::max(worst_diff, diff);
    if (lossless) {
      EXPECT_EQ(diff, 0);
    }

    const cv::Mat* mask = maskOf(*source);
    ASSERT_NE(mask, nullptr);
    ASSERT_EQ(mask->type(), CV_8UC1);
    ASSERT_EQ(mask->size(), frame.image.size());
    EXPECT_EQ(cv::countNonZero(*mask != testing::clipMask(spec, i)), 0) << "mask not lossless";

    // Buffers are reused after the first frame.
    if (i == 0) {
      image_buffer = frame.image.data;
      mask_buffer = mask->data;
    } else {
      EXPECT_EQ(frame.image.data, image_buffer);
      EXPECT_EQ(mask->data, mask_buffer);
    }

    const FrameTruth* truth = frameTruthOf(*source);
    ASSERT_NE(truth, nullptr);
    EXPECT_EQ(truth->index, i);
    ASSERT_EQ(truth->joints_3d.size(), 3u);
    EXPECT_EQ(truth->joints_3d[2], expected.joints_3d[2]);
    EXPECT_EQ(truth->joints_2d[1], expected.joints_2d[1]);
    EXPECT_EQ(truth->root_position_m, expected.root_position_m);
    EXPECT_EQ(truth->pose.at("spine01").coeffs(), expected.pose.at("spine01").coeffs());
    EXPECT_EQ(truth->cam_from_floor.has_value(), expected.cam_from_floor.has_value());
  }
  EXPECT_LT(worst_diff, kMaxMeanAbsDiff);
  EXPECT_EQ(source->read(frame).code, Code::kEndOfStream);
  EXPECT_EQ(source->read(frame).code, Code::kEndOfStream) << "end of stream is sticky";
  EXPECT_EQ(frameTruthOf(*source), nullptr);
}

TEST(Replay, VideoRecordingRoundTrips) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec;
  const std::string codec = testing::writeClip(dir / "clip.json", spec);
  // On Debian 12 the first choice works; anything but PNG frames is a video codec.
  EXPECT_NE(codec, "png frames");
  const Recording rec = readRecording(dir / "clip.json");
  EXPECT_TRUE(std::filesystem::exists(dir / rec.video)) << rec.video;
  EXPECT_TRUE(std::filesystem::exists(dir / rec.mask_video)) << rec.mask_video;
  expectReplaysClip(dir / "clip.json", spec, /*lossless=*/false);
}

TEST(Replay, PngFramesAreLossless) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec{.width = 96, .height = 71, .frames = 12};  // odd sizes are fine here
  RecordingWriterOptions options;
  options.storage = RecordingWriterOptions::Storage::kPngFrames;
  EXPECT_EQ(testing::writeClip(dir / "clip.json", spec, options), "png frames");
  EXPECT_TRUE(std::filesystem::exists(dir / "clip_frames/000000.png"));
  EXPECT_TRUE(std::filesystem::exists(dir / "clip_frames/000011_mask.png"));
  const Recording rec = readRecording(dir / "clip.json");
  EXPECT_EQ(rec.video, "clip_frames/%06d.png");
  EXPECT_EQ(rec.mask_video, "clip_frames/%06d_mask.png");
  expectReplaysClip(dir / "clip.json", spec, /*lossless=*/true);
}

// Every codec of the default list that this build has must replay; the ones it lacks
// are skipped with their name (the writer then falls back, tested below).
class ReplayCodec : public ::testing::TestWithParam<VideoCodec> {};

TEST_P(ReplayCodec, RoundTrips) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec{.frames = 20};
  RecordingWriterOptions options;
  options.video_codecs = {GetParam()};
  const std::string chosen = testing::writeClip(dir / "clip.json", spec, options);
  const std::string wanted = GetParam().fourcc + " " + GetParam().extension;
  if (chosen != wanted) GTEST_SKIP() << wanted << " does not open in this OpenCV/FFmpeg build";
  EXPECT_EQ(readRecording(dir / "clip.json").video, "clip" + GetParam().extension);
  expectReplaysClip(dir / "clip.json", spec, /*lossless=*/false);
}

INSTANTIATE_TEST_SUITE_P(Defaults, ReplayCodec, ::testing::ValuesIn(defaultVideoCodecs()),
                         [](const auto& info) {
                           return info.param.fourcc + "_" + info.param.extension.substr(1);
                         });

TEST(Replay, UnavailableCodecsFallBackToPngFrames) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec{.frames = 5};
  RecordingWriterOptions options;
  options.video_codecs = {{"QQQQ", ".mkv"}, {"bad", ".avi"}};
  options.mask_codecs = {{"QQQQ", ".mkv"}};
  options.masks = true;
  RecordingWriter writer(dir / "clip.json", testing::clipHeader(spec), options);
  EXPECT_EQ(writer.videoCodec(), "png frames");
  EXPECT_EQ(writer.maskCodec(), "png frames");
  EXPECT_FALSE(std::filesystem::exists(dir / "clip.mkv")) << "failed attempts leave no file";
  for (int i = 0; i < spec.frames; ++i)
    writer.append(testing::clipImage(spec, i), testing::clipMask(spec, i),
                  testing::clipTruth(spec, i));
  writer.finish();
  expectReplaysClip(dir / "clip.json", spec, /*lossless=*/true);
}

TEST(Replay, RestMeshIsWrittenBesideTheSidecar) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec{.frames = 2};
  Vertices vertices(4, 3);
  vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1.5;
  Triangles triangles(4, 3);
  triangles << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  {
    RecordingWriter writer(dir / "clip.json", testing::clipHeader(spec));
    writer.writeRestMesh(vertices, triangles);
    for (int i = 0; i < spec.frames; ++i) writer.append(testing::clipImage(spec, i));
    writer.finish();
  }
  const Recording rec = readRecording(dir / "clip.json");
  ASSERT_TRUE(rec.subject.has_value());
  EXPECT_EQ(rec.subject->rest_mesh, "clip_rest.ply");
  const Mesh mesh = readPly(rec.resolve(rec.subject->rest_mesh));
  EXPECT_EQ(mesh.vertices, vertices);
  EXPECT_EQ(mesh.triangles, triangles);
  EXPECT_TRUE(rec.mask_video.empty());
  EXPECT_EQ(rec.frames[1].time_s, 1 / spec.fps);
  EXPECT_TRUE(rec.frames[1].joints_3d.empty()) << "append() without truth writes none";
}

TEST(Replay, RecordingWithoutMaskHasNoMask) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec{.frames = 3};
  {
    RecordingWriter writer(dir / "clip.json", testing::clipHeader(spec));
    for (int i = 0; i < spec.frames; ++i) writer.append(testing::clipImage(spec, i));
    writer.finish();
  }
  std::unique_ptr<FrameSource> source;
  ASSERT_TRUE(openRecording(dir / "clip.json", source).ok());
  Frame frame;
  ASSERT_TRUE(source->read(frame).ok());
  EXPECT_EQ(maskOf(*source), nullptr);
  EXPECT_NE(frameTruthOf(*source), nullptr);
}

TEST(Replay, EmptyRecordingEndsAtOnce) {
  const auto dir = testing::scratchDir();
  {
    RecordingWriter writer(dir / "empty.json", testing::clipHeader({}));
    writer.finish();
  }
  std::unique_ptr<FrameSource> source;
  const CaptureStatus opened = openRecording(dir / "empty.json", source);
  ASSERT_TRUE(opened.ok()) << opened.toString();
  EXPECT_EQ(source->info().frame_count, 0);
  Frame frame;
  EXPECT_EQ(source->read(frame).code, Code::kEndOfStream);
}

TEST(Replay, NoSidecarWithoutFinish) {
  const auto dir = testing::scratchDir();
  testing::writeText(dir / "clip.json", "stale");
  {
    RecordingWriter writer(dir / "clip.json", testing::clipHeader({}));
    EXPECT_FALSE(std::filesystem::exists(dir / "clip.json")) << "a stale sidecar is removed";
    writer.append(testing::clipImage({}, 0));
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "clip.json"));
}

TEST(RecordingWriter, RejectsBadInput) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec;
  Recording odd = testing::clipHeader(spec);
  odd.width = 161;
  EXPECT_THROW(RecordingWriter(dir / "odd.json", odd), Error) << "4:2:0 video needs even sizes";

  RecordingWriterOptions options;
  options.masks = true;
  RecordingWriter writer(dir / "clip.json", testing::clipHeader(spec), options);
  const cv::Mat image = testing::clipImage(spec, 0);
  const cv::Mat mask = testing::clipMask(spec, 0);
  EXPECT_THROW(writer.append(image, cv::Mat()), Error) << "mask required";
  cv::Mat soft = mask.clone();
  soft.at<uchar>(3, 3) = 128;
  EXPECT_THROW(writer.append(image, soft), Error) << "mask must be 0/255";
  cv::Mat small;
  cv::resize(image, small, cv::Size(80, 60));
  EXPECT_THROW(writer.append(small, mask), Error) << "wrong size";
  cv::Mat grey(spec.height, spec.width, CV_8UC1, cv::Scalar(0));
  EXPECT_THROW(writer.append(grey, mask), Error) << "wrong type";
  FrameTruth truth;
  truth.joints_3d.resize(2);
  EXPECT_THROW(writer.append(image, mask, truth), Error) << "2 joints, 3 names";

  FrameTruth later;
  later.time_s = 1.0;
  writer.append(image, mask, later);
  FrameTruth earlier;
  earlier.time_s = 0.5;
  EXPECT_THROW(writer.append(image, mask, earlier), Error) << "time going backwards";
  EXPECT_EQ(writer.frameCount(), 1);
  writer.finish();
  EXPECT_THROW(writer.append(image, mask, later), Error) << "append after finish";
  EXPECT_EQ(readRecording(dir / "clip.json").frame_count, 1);
}

// ---- damaged recordings ----

class DamagedRecording : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::scratchDir();
    sidecar_ = dir_ / "clip.json";
    testing::writeClip(sidecar_, spec_);
    rec_ = readRecording(sidecar_);
  }
  CaptureStatus open() { return openRecording(sidecar_, source_); }
  void editSidecar(const std::function<void(json&)>& edit) {
    json j = json::parse(testing::readText(sidecar_));
    edit(j);
    testing::writeText(sidecar_, j.dump(1));
  }

  ClipSpec spec_{.frames = 30};
  std::filesystem::path dir_, sidecar_;
  Recording rec_;
  std::unique_ptr<FrameSource> source_;
};

TEST_F(DamagedRecording, MissingSidecarIsNotFound) {
  const auto missing = dir_ / "other.json";
  const CaptureStatus status = openRecording(missing, source_);
  EXPECT_EQ(status.code, Code::kNotFound);
  EXPECT_TRUE(contains(status.message, missing.string())) << status.message;
  EXPECT_EQ(source_, nullptr);
}

TEST_F(DamagedRecording, MissingVideoIsNotFoundAndNamed) {
  std::filesystem::remove(dir_ / rec_.video);
  const CaptureStatus status = open();
  EXPECT_EQ(status.code, Code::kNotFound) << status.toString();
  EXPECT_TRUE(contains(status.message, rec_.video)) << status.message;
  EXPECT_TRUE(contains(status.message, "'video'")) << status.message;
  EXPECT_TRUE(contains(status.message, sidecar_.string())) << status.message;
}

TEST_F(DamagedRecording, MissingMaskVideoIsNotFoundAndNamed) {
  std::filesystem::remove(dir_ / rec_.mask_video);
  const CaptureStatus status = open();
  EXPECT_EQ(status.code, Code::kNotFound) << status.toString();
  EXPECT_TRUE(contains(status.message, "'mask_video'")) << status.message;
}

TEST_F(DamagedRecording, WrongFormatIsCorrupt) {
  editSidecar([](json& j) { j["format"] = "mp4"; });
  const CaptureStatus status = open();
  EXPECT_EQ(status.code, Code::kCorrupt);
  EXPECT_TRUE(contains(status.message, "'format'")) << status.message;
}

TEST_F(DamagedRecording, NewerVersionIsUnsupported) {
  editSidecar([](json& j) { j["version"] = 2; });
  const CaptureStatus status = open();
  EXPECT_EQ(status.code, Code::kUnsupported);
  EXPECT_TRUE(contains(status.message, "'version'")) << status.message;
  EXPECT_TRUE(contains(status.message, sidecar_.string())) << status.message;
}

TEST_F(DamagedRecording, MissingFieldIsNamed) {
  editSidecar([](json& j) { j["camera"].erase("K"); });
  const CaptureStatus status = open();
  EXPECT_EQ(status.code, Code::kCorrupt);
  EXPECT_TRUE(contains(status.message, "'camera.K' is missing")) << status.message;
}

TEST_F(DamagedRecording, SizeDisagreeingWithTheVideoIsCorrupt) {
  editSidecar([](json& j) { j["width"] = 320; });
  const CaptureStatus status = open();
  EXPECT_EQ(status.code, Code::kCorrupt) << status.toString();
  EXPECT_TRUE(contains(status.message, "160x120")) << status.message;
}

// The sidecar promises more frames than the video has: the read after the last real
// frame is kCorrupt naming the file and frame, not an end of stream.
TEST_F(DamagedRecording, VideoShorterThanSidecarIsCorruptAtThatFrame) {
  Recording longer = rec_;
  for (int i = 0; i < 5; ++i) {
    FrameTruth extra = longer.frames.back();
    extra.index = longer.frame_count++;
    longer.frames.push_back(extra);
  }
  writeRecording(longer, sidecar_);
  ASSERT_TRUE(open().ok());
  const auto [frames, status] = drain(*source_);
  EXPECT_EQ(frames, spec_.frames);
  EXPECT_EQ(status.code, Code::kCorrupt) << status.toString();
  EXPECT_TRUE(contains(status.message, "frame " + std::to_string(spec_.frames))) << status.message;
  EXPECT_TRUE(contains(status.message, rec_.video)) << status.message;
  Frame frame;
  EXPECT_EQ(source_->read(frame).code, Code::kCorrupt) << "errors are sticky";
}

// Cutting a file in half either fails at open with a reason or ends in kCorrupt naming
// the frame: never all frames, never a quiet end of stream.
void expectTruncationIsReported(const std::filesystem::path& sidecar, const std::string& file,
                                int frames) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus opened = openRecording(sidecar, source);
  if (!opened.ok()) {
    EXPECT_EQ(opened.code, Code::kCorrupt) << opened.toString();
    EXPECT_TRUE(contains(opened.message, file)) << opened.message;
    return;
  }
  const auto [read, status] = drain(*source);
  EXPECT_LT(read, frames);
  EXPECT_EQ(status.code, Code::kCorrupt) << status.toString();
  EXPECT_TRUE(contains(status.message, "frame " + std::to_string(read))) << status.message;
  EXPECT_TRUE(contains(status.message, file)) << status.message;
}

TEST_F(DamagedRecording, TruncatedVideo) {
  testing::cutFileInHalf(dir_ / rec_.video);
  expectTruncationIsReported(sidecar_, rec_.video, spec_.frames);
}

TEST_F(DamagedRecording, TruncatedMaskVideo) {
  testing::cutFileInHalf(dir_ / rec_.mask_video);
  expectTruncationIsReported(sidecar_, rec_.mask_video, spec_.frames);
}

TEST(Replay, TruncatedVideoOfEveryCodec) {
  for (const VideoCodec& codec : defaultVideoCodecs()) {
    SCOPED_TRACE(codec.fourcc + " " + codec.extension);
    const auto dir = testing::scratchDir();
    const ClipSpec spec{.frames = 30};
    RecordingWriterOptions options;
    options.video_codecs = {codec};
    if (testing::writeClip(dir / "clip.json", spec, options) == "png frames") continue;
    const std::string video = readRecording(dir / "clip.json").video;
    testing::cutFileInHalf(dir / video);
    expectTruncationIsReported(dir / "clip.json", video, spec.frames);
  }
}

TEST(Replay, MissingPngFrameIsNamed) {
  const auto dir = testing::scratchDir();
  RecordingWriterOptions options;
  options.storage = RecordingWriterOptions::Storage::kPngFrames;
  testing::writeClip(dir / "clip.json", {.frames = 8}, options);
  std::filesystem::remove(dir / "clip_frames/000005.png");
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openRecording(dir / "clip.json", source);
  EXPECT_EQ(status.code, Code::kNotFound);
  EXPECT_TRUE(contains(status.message, "000005.png (frame 5)")) << status.message;
}

TEST(Replay, GarbledPngFrameIsCorruptAtThatFrame) {
  const auto dir = testing::scratchDir();
  RecordingWriterOptions options;
  options.storage = RecordingWriterOptions::Storage::kPngFrames;
  testing::writeClip(dir / "clip.json", {.frames = 8}, options);
  testing::cutFileInHalf(dir / "clip_frames/000004_mask.png");
  std::unique_ptr<FrameSource> source;
  ASSERT_TRUE(openRecording(dir / "clip.json", source).ok());
  const auto [read, status] = drain(*source);
  EXPECT_EQ(read, 4);
  EXPECT_EQ(status.code, Code::kCorrupt) << status.toString();
  EXPECT_TRUE(contains(status.message, "000004_mask.png (frame 4)")) << status.message;
}

}  // namespace
}  // namespace embody
