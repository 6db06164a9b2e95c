// Public header of embody_capture: a source read on its own thread, so that a slow
// consumer (the fitter) never holds up a camera. Frames wait in a bounded queue; a live
// source drops the oldest when the queue is full (the newest frame is the one worth
// fitting, and a camera cannot be paused), a file waits for the consumer (every frame is
// fitted, so a replay's output is the same every time).
#pragma once

#include <cstdint>
#include <memory>

#include "capture/frame_source.h"

namespace embody {

struct CaptureThreadOptions {
  enum class WhenFull {
    kDropOldest,  // live sources: the queue keeps the newest frames; dropped() counts the rest
    kWait,        // files: the capture thread waits, nothing is dropped
  };
  WhenFull when_full = WhenFull::kDropOldest;
  int queue_frames = 2;  // frames read ahead at most (>= 1)
};

// Owns `source` and reads it on a thread of its own from construction on. read() hands
// out the queued frames in order, then the status the source ended with (end of stream
// or its error, sticky as FrameSource requires). Frame buffers circulate between the
// queue and the caller (read() swaps images): nothing is allocated per frame once each
// buffer has held one frame. Destruction stops the thread after the read in progress,
// which for a camera can take up to its frame time-out.
class CaptureThread : public FrameSource {
 public:
  // Throws embody::Error when `source` is null or queue_frames < 1.
  CaptureThread(std::unique_ptr<FrameSource> source, const CaptureThreadOptions& options);
  ~CaptureThread() override;
  CaptureThread(const CaptureThread&) = delete;
  CaptureThread& operator=(const CaptureThread&) = delete;

  const SourceInfo& info() const override;
  // Blocks until a frame is queued or the source has ended.
  CaptureStatus read(Frame& frame) override;

  // Frames the source delivered that were dropped unread (kDropOldest only), so far.
  int64_t dropped() const;
  // Frames read() handed out so far.
  int64_t delivered() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// `source` delivering each frame no earlier than its timestamp says, counted from the
// first read, divided by `speed` (1: real time): a recording standing in for a live
// camera. A frame whose time has passed comes at once (nothing is skipped here; a
// CaptureThread in front drops). Throws embody::Error when `source` is null or speed <= 0.
std::unique_ptr<FrameSource> paceInRealTime(std::unique_ptr<FrameSource> source,
                                            double speed = 1.0);

}  // namespace embody
