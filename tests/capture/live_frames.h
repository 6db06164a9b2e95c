// What every live camera source must deliver, for the V4L2 and libcamera tests.
#pragma once

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "capture/frame_source.h"

namespace embody::testing {

// Reads `frames` frames from `source` and checks each: numbered from 0, CV_8UC3 of the
// size info() reports, timestamps increasing. Returns whether any frame was not one flat
// colour (false also when a read failed).
inline bool expectLiveFrames(FrameSource& source, int frames) {
  Frame frame;
  double last = -1;
  bool varies = false;
  for (int i = 0; i < frames; ++i) {
    const CaptureStatus status = source.read(frame);
    EXPECT_TRUE(status.ok()) << status.toString();
    if (!status.ok()) return false;
    EXPECT_EQ(frame.index, i);
    EXPECT_EQ(frame.image.type(), CV_8UC3);
    EXPECT_EQ(frame.image.cols, source.info().width);
    EXPECT_EQ(frame.image.rows, source.info().height);
    EXPECT_GT(frame.timestamp_s, last);
    last = frame.timestamp_s;
    cv::Scalar mean, stddev;
    cv::meanStdDev(frame.image, mean, stddev);
    if (stddev[0] + stddev[1] + stddev[2] > 1.0) varies = true;
  }
  return varies;
}

}  // namespace embody::testing
