// Checks a recording's ground truth against its own images, frame by frame: the true 3D
// joints must project onto the stored 2D ones, and the true body, re-rendered from the
// subject's shape parameters and the frame's pose, must lie inside the person mask (the
// dressed person covers the naked body). Needs MakeHuman for the body; without it only the
// joints are checked.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core/mat.hpp>

#include "capture/recording.h"

namespace embody {

struct TruthCheckReport {
  int64_t joints = 0;             // joints compared, over all frames
  double joint_error_px_sum = 0;  // |project(joints_3d) - joints_2d|, pixels
  double joint_error_px_max = 0;
  int64_t body_frames = 0;         // frames whose body was re-rendered
  double inside_fraction_sum = 0;  // of the re-rendered body's pixels inside the mask

  double jointErrorPxMean() const;    // 0 without joints
  double insideFractionMean() const;  // 0 without re-rendered frames
};

class TruthChecker {
 public:
  // Loads the MakeHuman assets from makehumanDir() when `recording` has a subject and the
  // cache holds them. `recording` is borrowed: it must outlive the checker. Throws
  // embody::Error for a subject whose parameters do not parse.
  explicit TruthChecker(const Recording& recording);
  ~TruthChecker();
  TruthChecker(const TruthChecker&) = delete;
  TruthChecker& operator=(const TruthChecker&) = delete;

  // True when the body is re-rendered (a subject and the MakeHuman assets).
  bool rendersBody() const;

  // Checks frame `frame_index` of the recording, whose truth is `truth` (null: nothing to
  // check), against `mask` (CV_8UC1, nonzero = person). Throws embody::Error naming the
  // frame for a pose with an unknown bone.
  void check(int64_t frame_index, const FrameTruth* truth, const cv::Mat& mask);

  // The true body's mask (CV_8UC1) as last re-rendered; empty before the first.
  const cv::Mat& renderedMask() const;
  const TruthCheckReport& report() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
