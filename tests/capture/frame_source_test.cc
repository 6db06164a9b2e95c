// The plain sources: video files and numbered-image directories.
#include "capture/frame_source.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <opencv2/imgcodecs.hpp>

#include "capture/recording.h"
#include "tests/capture/clip.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

using Code = CaptureStatus::Code;
using testing::ClipSpec;

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(CaptureStatus, ToStringNamesTheCode) {
  CaptureStatus status;
  EXPECT_TRUE(status.ok());
  EXPECT_EQ(status.toString(), "ok");
  status.code = Code::kDeviceLost;
  status.message = "/dev/video0 unplugged";
  EXPECT_FALSE(status.ok());
  EXPECT_EQ(status.toString(), "device lost: /dev/video0 unplugged");
}

TEST(VideoFile, ReadsEveryFrameWithTimestamps) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec{.frames = 25, .fps = 25};
  testing::writeClip(dir / "clip.json", spec);
  const Recording rec = readRecording(dir / "clip.json");

  std::unique_ptr<FrameSource> source;
  const CaptureStatus opened = openVideoFile(dir / rec.video, source);
  ASSERT_TRUE(opened.ok()) << opened.toString();
  EXPECT_EQ(source->info().width, spec.width);
  EXPECT_EQ(source->info().height, spec.height);
  EXPECT_NEAR(source->info().fps, spec.fps, 1e-6);
  EXPECT_EQ(source->info().frame_count, spec.frames);
  EXPECT_EQ(recordingOf(*source), nullptr) << "a plain video carries no truth";
  EXPECT_EQ(maskOf(*source), nullptr);

  Frame frame;
  const uchar* buffer = nullptr;
  for (int i = 0; i < spec.frames; ++i) {
    const CaptureStatus status = source->read(frame);
    ASSERT_TRUE(status.ok()) << "frame " << i << ": " << status.toString();
    EXPECT_EQ(frame.index, i);
    if (i == 0) buffer = frame.image.data;
    EXPECT_EQ(frame.image.data, buffer) << "the buffer is reused, frame " << i;
    // Matroska stores milliseconds.
    EXPECT_NEAR(frame.timestamp_s, i / spec.fps, 1e-3) << "frame " << i;
    EXPECT_LT(testing::meanAbsDiff(frame.image, testing::clipImage(spec, i)), 8.0);
  }
  EXPECT_EQ(source->read(frame).code, Code::kEndOfStream);
}

TEST(VideoFile, MissingFileIsNotFound) {
  const auto file = testing::scratchDir() / "none.mp4";
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openVideoFile(file, source);
  EXPECT_EQ(status.code, Code::kNotFound);
  EXPECT_TRUE(contains(status.message, file.string())) << status.message;
  EXPECT_EQ(source, nullptr);
}

TEST(VideoFile, NotAVideoIsCorrupt) {
  const auto dir = testing::scratchDir();
  testing::writeText(dir / "notes.mp4", "these are not the frames you are looking for\n");
  std::unique_ptr<FrameSource> source;
  CaptureStatus status = openVideoFile(dir / "notes.mp4", source);
  EXPECT_EQ(status.code, Code::kCorrupt) << status.toString();
  EXPECT_TRUE(contains(status.message, "notes.mp4")) << status.message;
  status = openVideoFile(dir, source);
  EXPECT_EQ(status.code, Code::kBadArgument) << status.toString();
}

TEST(VideoFile, TruncatedFileNeverClaimsAllFrames) {
  const auto dir = testing::scratchDir();
  const ClipSpec spec{.frames = 30};
  testing::writeClip(dir / "clip.json", spec);
  const auto video = dir / readRecording(dir / "clip.json").video;
  testing::cutFileInHalf(video);
  std::unique_ptr<FrameSource> source;
  const CaptureStatus opened = openVideoFile(video, source);
  if (!opened.ok()) {
    EXPECT_EQ(opened.code, Code::kCorrupt);
    return;
  }
  // Matroska keeps its duration in the header, so the container still says 30 frames.
  ASSERT_EQ(source->info().frame_count, spec.frames);
  Frame frame;
  int read = 0;
  CaptureStatus status;
  while ((status = source->read(frame)).ok()) ++read;
  EXPECT_LT(read, spec.frames);
  EXPECT_EQ(status.code, Code::kCorrupt) << status.toString();
  EXPECT_TRUE(contains(status.message, "frame " + std::to_string(read))) << status.message;
}

class ImageSequence : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::scratchDir();
    for (int n : {1, 2, 3, 5, 6}) {  // 4 was dropped
      char name[16];
      std::snprintf(name, sizeof name, "%04d.png", n);
      ASSERT_TRUE(cv::imwrite((dir_ / name).string(), testing::clipImage(spec_, n)));
    }
    // Ignored: not digits only, or not an image.
    ASSERT_TRUE(cv::imwrite((dir_ / "0001_mask.png").string(), testing::clipMask(spec_, 1)));
    testing::writeText(dir_ / "0007.txt", "x");
    testing::writeText(dir_ / "README", "x");
  }
  ClipSpec spec_;
  std::filesystem::path dir_;
};

TEST_F(ImageSequence, ReadsNumberedFramesInOrder) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus opened = openImageSequence(dir_, 10.0, source);
  ASSERT_TRUE(opened.ok()) << opened.toString();
  EXPECT_EQ(source->info().frame_count, 5);
  EXPECT_EQ(source->info().fps, 10.0);
  Frame frame;
  const int numbers[] = {1, 2, 3, 5, 6};
  const uchar* buffer = nullptr;
  for (int i = 0; i < 5; ++i) {
    const CaptureStatus status = source->read(frame);
    ASSERT_TRUE(status.ok()) << status.toString();
    EXPECT_EQ(frame.index, i);
    EXPECT_DOUBLE_EQ(frame.timestamp_s, (numbers[i] - 1) / 10.0) << "gaps show in time";
    EXPECT_EQ(testing::meanAbsDiff(frame.image, testing::clipImage(spec_, numbers[i])), 0);
    if (i == 0) buffer = frame.image.data;
    EXPECT_EQ(frame.image.data, buffer) << "the buffer is reused";
  }
  EXPECT_EQ(source->info().width, spec_.width);
  EXPECT_EQ(source->read(frame).code, Code::kEndOfStream);
}

TEST_F(ImageSequence, FrameOfAnotherSizeIsCorrupt) {
  cv::Mat big;
  cv::resize(testing::clipImage(spec_, 3), big, cv::Size(), 2, 2);
  ASSERT_TRUE(cv::imwrite((dir_ / "0003.png").string(), big));
  std::unique_ptr<FrameSource> source;
  ASSERT_TRUE(openImageSequence(dir_, 10.0, source).ok());
  Frame frame;
  ASSERT_TRUE(source->read(frame).ok());
  ASSERT_TRUE(source->read(frame).ok());
  const CaptureStatus status = source->read(frame);
  EXPECT_EQ(status.code, Code::kCorrupt);
  EXPECT_TRUE(contains(status.message, "0003.png (frame 2) is 320x240")) << status.message;
  EXPECT_EQ(source->read(frame).code, Code::kCorrupt) << "errors are sticky";
}

TEST_F(ImageSequence, UndecodableFrameIsCorrupt) {
  testing::writeText(dir_ / "0002.png", "not a png");
  std::unique_ptr<FrameSource> source;
  ASSERT_TRUE(openImageSequence(dir_, 10.0, source).ok());
  Frame frame;
  ASSERT_TRUE(source->read(frame).ok());
  const CaptureStatus status = source->read(frame);
  EXPECT_EQ(status.code, Code::kCorrupt);
  EXPECT_TRUE(contains(status.message, "0002.png (frame 1)")) << status.message;
}

TEST_F(ImageSequence, BadArguments) {
  std::unique_ptr<FrameSource> source;
  EXPECT_EQ(openImageSequence(dir_, 0, source).code, Code::kBadArgument);
  EXPECT_EQ(openImageSequence(dir_ / "nope", 10, source).code, Code::kNotFound);
  const auto empty = testing::scratchDir();
  const CaptureStatus status = openImageSequence(empty, 10, source);
  EXPECT_EQ(status.code, Code::kNotFound);
  EXPECT_TRUE(contains(status.message, "no numbered")) << status.message;
  ASSERT_TRUE(cv::imwrite((dir_ / "1.jpg").string(), testing::clipImage(spec_, 1)));
  EXPECT_EQ(openImageSequence(dir_, 10, source).code, Code::kBadArgument)
      << "0001.png and 1.jpg are both frame 1";
  EXPECT_EQ(source, nullptr);
}

}  // namespace
}  // namespace embody
