// The background segmenter (tracker/background.h) on the bundled walk's frames, at the
// recording's 640x480 and at half that: the mixture model with its morphology. One frame
// per iteration, cycling through the walk's 75 frames (the model keeps learning, as live).
#include <benchmark/benchmark.h>

#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "capture/frame_source.h"
#include "tracker/background.h"

namespace {

using namespace embody;

const std::vector<cv::Mat>& walkFrames() {
  static const std::vector<cv::Mat> frames = [] {
    std::vector<cv::Mat> out;
    std::unique_ptr<FrameSource> source;
    const auto sidecar = std::filesystem::path(EMBODY_SOURCE_DIR) / "recordings/walk_side.json";
    if (!openRecording(sidecar, source).ok()) return out;
    Frame frame;
    while (source->read(frame).ok()) out.push_back(frame.image.clone());
    return out;
  }();
  return frames;
}

// Argument: the frame's width (640 or 320).
void BM_BackgroundSegment(benchmark::State& state) {
  if (walkFrames().empty()) {
    state.SkipWithError("the bundled walk (recordings/walk_side.json) did not open");
    return;
  }
  const int width = static_cast<int>(state.range(0));
  std::vector<cv::Mat> frames;
  for (const cv::Mat& f : walkFrames()) {
    cv::Mat scaled;
    cv::resize(f, scaled, cv::Size(width, width * f.rows / f.cols), 0, 0, cv::INTER_AREA);
    frames.push_back(scaled);
  }
  auto segmenter = createMixtureSegmenter();
  cv::Mat mask;
  size_t i = 0;
  for (auto _ : state) {
    segmenter->apply(frames[i++ % frames.size()], mask);
    benchmark::DoNotOptimize(mask.data);
  }
}
BENCHMARK(BM_BackgroundSegment)
    ->Arg(640)
    ->Arg(320)
    ->ArgName("width")
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
