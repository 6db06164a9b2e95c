// The tracker's per-frame pipeline on the bundled recordings (640x480) with the background
// segmenter running, against the masks the recordings store; the recorded-mask path; and
// a synthetic live source, a short run and a failing source.
#include "tracker/pipeline.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "capture/recording.h"
#include "core/error.h"

namespace embody {
namespace {

using Masks = PipelineOptions::Masks;

std::filesystem::path bundled(const std::string& name) {
  return std::filesystem::path(EMBODY_SOURCE_DIR) / "recordings" / name;
}

std::unique_ptr<FrameSource> openBundled(const std::string& name) {
  std::unique_ptr<FrameSource> source;
  const CaptureStatus status = openRecording(bundled(name), source);
  EXPECT_TRUE(status.ok()) << status.toString();
  return source;
}

double iou(const cv::Mat& a, const cv::Mat& b) {
  const int both = cv::countNonZero(a & b);
  const int either = cv::countNonZero(a | b);
  return either ? static_cast<double>(both) / either : 1.0;
}

int statusSum(const PipelineReport& report) {
  int sum = 0;
  for (const auto& [name, count] : report.silhouette_status) sum += count;
  return sum;
}

// Per frame: the segmented mask's IoU against the recording's stored mask.
struct SegmentedRun {
  PipelineReport report;
  std::vector<double> iou;
  std::vector<SilhouetteStatus> status;
};

// Checks that every one of the recording's `frames` frames was segmented and counted.
SegmentedRun segmentBundled(const std::string& name, int frames) {
  SegmentedRun run;
  std::unique_ptr<FrameSource> source = openBundled(name);
  if (!source) return run;
  PipelineOptions options;
  options.masks = Masks::kBackgroundModel;
  run.report = runPipeline(*source, options, [&](const PipelineFrame& f) {
    const cv::Mat* stored = maskOf(*source);
    EXPECT_FALSE(f.mask_recorded);
    EXPECT_NE(stored, nullptr);
    EXPECT_NE(&f.mask, stored) << "segmented, not the stored mask";
    EXPECT_EQ(f.mask.size(), f.frame.image.size());
    run.iou.push_back(stored ? iou(f.mask, *stored) : 0.0);
    run.status.push_back(f.status);
    return true;
  });
  EXPECT_EQ(run.report.frames, frames);
  EXPECT_EQ(run.report.segmented_frames, frames);
  EXPECT_EQ(statusSum(run.report), frames);
  return run;
}

// Frames from `first` on whose IoU reaches `threshold`, as a fraction of those frames.
double fractionAbove(const std::vector<double>& values, size_t first, double threshold) {
  if (values.size() <= first) return 0;
  const auto n =
      std::count_if(values.begin() + first, values.end(), [&](double v) { return v >= threshold; });
  return static_cast<double>(n) / static_cast<double>(values.size() - first);
}

// The static camera of walk_side: the person is there from the first frame, so the model
// needs a second or so to tell them from the room; from then on the segmented person
// matches the stored mask.
TEST(Pipeline, BackgroundModelFindsTheWalkingPerson) {
  const SegmentedRun run = segmentBundled("walk_side.json", 75);
  ASSERT_EQ(run.iou.size(), 75u);
  constexpr size_t kLearned = 35;  // frames
  EXPECT_GE(fractionAbove(run.iou, kLearned, 0.75), 0.95);
  EXPECT_LT(fractionAbove(run.iou, 0, 0.75), 0.7) << "the first frames are still learning";
  const auto ok =
      std::count(run.status.begin() + kLearned, run.status.end(), SilhouetteStatus::kOk);
  EXPECT_EQ(ok, 75 - static_cast<int>(kLearned)) << "a silhouette on every learned frame";
  EXPECT_EQ(run.report.silhouette_status.at("ok"),
            std::count(run.status.begin(), run.status.end(), SilhouetteStatus::kOk));
  EXPECT_GT(run.report.meanContourPoints(), 50);
}

// poses_orbit's camera moves around the person: a background model of a static camera
// cannot follow, and the pipeline must not quietly fall back on the stored masks.
TEST(Pipeline, BackgroundModelFailsOnTheOrbitingCamera) {
  const SegmentedRun run = segmentBundled("poses_orbit.json", 61);
  ASSERT_EQ(run.iou.size(), 61u);
  EXPECT_EQ(fractionAbove(run.iou, 0, 0.5), 0.0);
}

// Without --segment, the stored masks are used as they are.
TEST(Pipeline, RecordedMasksAreUsedAsStored) {
  for (const auto& [name, frames] : {std::pair{"walk_side.json", 75}, {"poses_orbit.json", 61}}) {
    SCOPED_TRACE(name);
    std::unique_ptr<FrameSource> source = openBundled(name);
    ASSERT_NE(source, nullptr);
    int64_t seen = 0;
    const PipelineReport report = runPipeline(*source, {}, [&](const PipelineFrame& f) {
      EXPECT_TRUE(f.mask_recorded);
      EXPECT_EQ(&f.mask, maskOf(*source));
      EXPECT_EQ(f.number, seen++);
      EXPECT_EQ(f.total, frames);
      EXPECT_EQ(f.status, SilhouetteStatus::kOk);
      EXPECT_FALSE(f.silhouette.points_px.empty());
      return true;
    });
    EXPECT_EQ(report.frames, frames);
    EXPECT_EQ(seen, frames);
    EXPECT_EQ(report.segmented_frames, 0);
    EXPECT_EQ(report.silhouette_status, (std::map<std::string, int>{{"ok", frames}}));
    EXPECT_GT(report.meanContourPoints(), 100);
  }
}

// A live-like source: a static textured scene, a square moving across it, `frames` frames
// (then end of stream), or a failure after them.
class MovingSquareSource final : public FrameSource {
 public:
  MovingSquareSource(int frames, CaptureStatus last) : frames_(frames), last_(std::move(last)) {
    info_.name = "moving square";
    info_.width = 160;
    info_.height = 120;
    scene_.create(info_.height, info_.width, CV_8UC3);
    cv::RNG rng(3);
    rng.fill(scene_, cv::RNG::UNIFORM, cv::Scalar::all(90), cv::Scalar::all(150));
  }
  const SourceInfo& info() const override { return info_; }
  CaptureStatus read(Frame& frame) override {
    if (next_ >= frames_) return last_;
    scene_.copyTo(frame.image);
    // Still for the first kStill frames (the model learns the scene), then moving.
    if (next_ >= kStill) cv::rectangle(frame.image, square(next_), cv::Scalar(20, 200, 240), -1);
    frame.index = next_++;
    return {};
  }
  static constexpr int kStill = 30;
  // 10 pixels a frame: slower, a uniform square would fade into the background.
  static cv::Rect square(int64_t i) {
    return cv::Rect(static_cast<int>(10 * (i - kStill)) + 5, 40, 30, 40);
  }

 private:
  SourceInfo info_;
  cv::Mat scene_;
  int frames_;
  int64_t next_ = 0;
  CaptureStatus last_;
};

CaptureStatus endOfStream() { return {CaptureStatus::Code::kEndOfStream, ""}; }

TEST(Pipeline, SourceWithoutMasksIsSegmented) {
  constexpr int kStill = MovingSquareSource::kStill, kFrames = kStill + 12;
  MovingSquareSource source(kFrames, endOfStream());
  int squares_found = 0;
  const PipelineReport report = runPipeline(source, {}, [&](const PipelineFrame& f) {
    EXPECT_FALSE(f.mask_recorded);
    EXPECT_EQ(f.total, -1) << "the source does not know its length";
    if (f.number < kStill) {
      if (f.number > 0) {
        EXPECT_EQ(f.status, SilhouetteStatus::kEmpty) << f.number;
      }
    } else if (f.status == SilhouetteStatus::kOk) {
      const cv::Rect found = f.silhouette.bounding_box;
      const cv::Rect truth = MovingSquareSource::square(f.frame.index);
      if (std::abs(found.x - truth.x) <= 2 && std::abs(found.width - truth.width) <= 3 &&
          std::abs(found.height - truth.height) <= 3) {
        ++squares_found;
      }
    }
    return true;
  });
  EXPECT_EQ(report.frames, kFrames);
  EXPECT_EQ(report.segmented_frames, kFrames);
  EXPECT_EQ(squares_found, 12) << "the square, on every frame it moves";
  EXPECT_GE(report.silhouette_status.at("empty mask"), kStill - 1);
}

TEST(Pipeline, MaxFramesAndAStoppingObserverEndTheRun) {
  MovingSquareSource source(40, endOfStream());
  PipelineOptions options;
  options.max_frames = 12;
  const PipelineReport cut = runPipeline(source, options, [](const PipelineFrame& f) {
    EXPECT_EQ(f.total, 12);
    return true;
  });
  EXPECT_EQ(cut.frames, 12);
  EXPECT_EQ(statusSum(cut), 12);

  MovingSquareSource again(40, endOfStream());
  const PipelineReport stopped = runPipeline(again, {}, [](const PipelineFrame& f) {
    return f.number < 4;  // stops on the fifth frame
  });
  EXPECT_EQ(stopped.frames, 4);
  EXPECT_EQ(statusSum(stopped), 5) << "the frame it stopped on was segmented and counted";
}

TEST(Pipeline, SourceFailureThrowsWithItsMessage) {
  MovingSquareSource source(3, {CaptureStatus::Code::kDeviceLost, "camera unplugged"});
  int seen = 0;
  try {
    runPipeline(source, {}, [&](const PipelineFrame&) { return ++seen, true; });
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("camera unplugged"), std::string::npos) << e.what();
  }
  EXPECT_EQ(seen, 3);
}

TEST(Pipeline, BadOptionsThrow) {
  MovingSquareSource source(3, endOfStream());
  PipelineOptions options;
  options.max_frames = -1;
  EXPECT_THROW(runPipeline(source, options), Error);
  options = {};
  options.silhouette.min_area_px = 0;
  EXPECT_THROW(runPipeline(source, options), Error);
  options = {};
  options.background.history_frames = 0;
  EXPECT_THROW(runPipeline(source, options), Error);
}

}  // namespace
}  // namespace embody
