#include "tracker/pipeline.h"

#include <algorithm>
#include <chrono>

#include "capture/recording.h"
#include "core/error.h"

namespace embody {
namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// Frames the run will take: the source's length, cut at max_frames; -1 when neither is
// known.
int64_t framesToTake(const FrameSource& source, int64_t max_frames) {
  const int64_t length = source.info().frame_count;
  if (max_frames <= 0) return length;
  return length < 0 ? max_frames : std::min(max_frames, length);
}

}  // namespace

void PipelineOptions::Check() const {
  if (max_frames < 0) throw Error("PipelineOptions.max_frames must be >= 0 (0: all)");
  background.Check();
  silhouette.Check();
}

double PipelineReport::meanContourPoints() const {
  return frames ? static_cast<double>(contour_points) / static_cast<double>(frames) : 0.0;
}

PipelineReport runPipeline(FrameSource& source, const PipelineOptions& options,
                           const PipelineObserver& observer) {
  options.Check();
  const auto segmenter = createMixtureSegmenter(options.background);
  const int64_t total = framesToTake(source, options.max_frames);
  PipelineReport report;
  Frame frame;
  cv::Mat segmented;
  Silhouette silhouette;
  while (total < 0 || report.frames < total) {
    auto start = Clock::now();
    const CaptureStatus status = source.read(frame);
    report.read_ms += msSince(start);
    if (status.code == CaptureStatus::Code::kEndOfStream) break;
    if (!status.ok()) throw Error(status.message);

    start = Clock::now();
    const cv::Mat* mask = maskOf(source);
    const bool recorded =
        mask && !mask->empty() && options.masks == PipelineOptions::Masks::kRecordedFirst;
    if (!recorded) {
      segmenter->apply(frame.image, segmented);
      mask = &segmented;
      ++report.segmented_frames;
    }
    report.segment_ms += msSince(start);

    start = Clock::now();
    const SilhouetteStatus s = extractSilhouette(*mask, options.silhouette, silhouette);
    report.silhouette_ms += msSince(start);
    ++report.silhouette_status[toString(s)];
    if (s == SilhouetteStatus::kOk) {
      report.contour_points += static_cast<int64_t>(silhouette.points_px.size());
    }

    if (observer) {
      start = Clock::now();
      const bool go_on = observer({frame, *mask, recorded, s, silhouette, report.frames, total});
      report.observer_ms += msSince(start);
      if (!go_on) break;
    }
    ++report.frames;
  }
  return report;
}

}  // namespace embody
