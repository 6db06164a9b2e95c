// The tracker's per-frame pipeline, so far: pull frames from a FrameSource, segment each
// into a person mask (the recording's own mask, or the background model), extract the
// silhouette the fitter will match, and count what happened. An observer sees every frame
// as it passes, which is how the command line attaches ground-truth checks and display.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <opencv2/core/mat.hpp>
#include <string>

#include "capture/frame_source.h"
#include "tracker/background.h"
#include "tracker/silhouette.h"

namespace embody {

struct PipelineOptions {
  enum class Masks {
    kRecordedFirst,    // the recording's mask where the source has one, else segmented
    kBackgroundModel,  // always segmented, even when the recording has masks
  };
  Masks masks = Masks::kRecordedFirst;
  int64_t max_frames = 0;  // stop after this many frames; 0: the whole source
  BackgroundOptions background;
  SilhouetteOptions silhouette;

  // Throws embody::Error naming the first field out of range.
  void Check() const;
};

// One frame as it passes through the pipeline. Everything is borrowed for the call only.
struct PipelineFrame {
  const Frame& frame;
  const cv::Mat& mask;  // CV_8UC1 person mask, 0/255, the frame's size
  bool mask_recorded;   // true: the recording's mask; false: the background model's
  SilhouetteStatus status;
  const Silhouette& silhouette;  // has points only when status is kOk
  int64_t number;                // frames of this run before this one
  int64_t total;                 // frames the run will take; -1 for a live source
};

// Returns false to stop the run: that frame then counts in silhouette_status and
// contour_points, but not in `frames`.
using PipelineObserver = std::function<bool(const PipelineFrame&)>;

struct PipelineReport {
  int64_t frames = 0;            // frames that went through the pipeline (and the observer)
  int64_t segmented_frames = 0;  // of those seen, masks from the background model
  std::map<std::string, int> silhouette_status;  // toString(SilhouetteStatus) -> frames
  int64_t contour_points = 0;                    // silhouette points summed over the kOk frames
  // Wall time summed over the frames, milliseconds.
  double read_ms = 0, segment_ms = 0, silhouette_ms = 0, observer_ms = 0;

  // contour_points / frames; 0 without frames.
  double meanContourPoints() const;
};

// Runs `source` to its end (or options.max_frames, or until `observer` says stop). A
// source status other than kOk or kEndOfStream throws embody::Error with the source's
// message, as do bad options.
PipelineReport runPipeline(FrameSource& source, const PipelineOptions& options,
                           const PipelineObserver& observer = {});

}  // namespace embody
