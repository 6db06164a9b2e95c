// The capture thread's queue: order, drops, end and error statuses, buffer reuse; and the
// real-time pacing that stands in for a camera.
#include "capture/capture_thread.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <set>
#include <thread>

#include "capture/frame_source.h"
#include "core/error.h"

namespace embody {
namespace {

using Code = CaptureStatus::Code;
using Clock = std::chrono::steady_clock;

// Frames numbered 0..count-1 whose first pixel holds the number, at `fps`; each read
// takes `read_time`. With fail_at >= 0 that read returns kCorrupt instead.
class NumberedSource : public FrameSource {
 public:
  NumberedSource(int count, double fps, std::chrono::microseconds read_time = {}, int fail_at = -1)
      : count_(count), fps_(fps), read_time_(read_time), fail_at_(fail_at) {
    info_.name = "numbered";
    info_.width = 32;
    info_.height = 24;
    info_.fps = fps;
    info_.frame_count = count;
  }
  const SourceInfo& info() const override { return info_; }
  CaptureStatus read(Frame& frame) override {
    if (!sticky_.ok()) return sticky_;
    if (read_time_.count() > 0) std::this_thread::sleep_for(read_time_);
    if (next_ == fail_at_) {
      sticky_.code = Code::kCorrupt;
      sticky_.message = "numbered: frame " + std::to_string(next_) + " is broken";
      return sticky_;
    }
    if (next_ == count_) {
      sticky_.code = Code::kEndOfStream;
      return sticky_;
    }
    frame.image.create(info_.height, info_.width, CV_8UC3);
    frame.image.setTo(cv::Scalar::all(0));
    frame.image.at<cv::Vec3b>(0, 0) = cv::Vec3b(next_ % 256, next_ / 256, 0);
    frame.index = next_;
    frame.timestamp_s = next_ / fps_;
    ++next_;
    reads_.fetch_add(1);
    return {};
  }
  std::atomic<int>& reads() { return reads_; }

 private:
  SourceInfo info_;
  int count_;
  double fps_;
  std::chrono::microseconds read_time_;
  int fail_at_;
  int next_ = 0;
  std::atomic<int> reads_{0};
  CaptureStatus sticky_;
};

int numberIn(const Frame& frame) {
  const cv::Vec3b p = frame.image.at<cv::Vec3b>(0, 0);
  return p[0] + 256 * p[1];
}

CaptureThreadOptions waiting(int queue) {
  CaptureThreadOptions options;
  options.when_full = CaptureThreadOptions::WhenFull::kWait;
  options.queue_frames = queue;
  return options;
}

TEST(CaptureThread, WaitingDeliversEveryFrameInOrderThenTheEnd) {
  CaptureThread thread(std::make_unique<NumberedSource>(200, 30), waiting(3));
  EXPECT_EQ(thread.info().name, "numbered");
  EXPECT_EQ(thread.info().frame_count, 200);
  Frame frame;
  for (int i = 0; i < 200; ++i) {
    if (i % 50 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));  // queue fills
    ASSERT_TRUE(thread.read(frame).ok()) << "frame " << i;
    EXPECT_EQ(frame.index, i);
    EXPECT_EQ(numberIn(frame), i);
    EXPECT_DOUBLE_EQ(frame.timestamp_s, i / 30.0);
  }
  EXPECT_EQ(thread.read(frame).code, Code::kEndOfStream);
  EXPECT_EQ(thread.read(frame).code, Code::kEndOfStream) << "the end is sticky";
  EXPECT_EQ(thread.dropped(), 0);
  EXPECT_EQ(thread.delivered(), 200);
}

TEST(CaptureThread, DroppingKeepsTheNewestFramesAndCountsTheRest) {
  auto source = std::make_unique<NumberedSource>(120, 1000, std::chrono::microseconds(200));
  CaptureThreadOptions options;
  options.queue_frames = 2;
  CaptureThread thread(std::move(source), options);
  Frame frame;
  int last = -1, got = 0;
  while (thread.read(frame).ok()) {
    EXPECT_GT(frame.index, last) << "frames come in order";
    EXPECT_EQ(numberIn(frame), frame.index) << "a frame's image and number stay together";
    last = static_cast<int>(frame.index);
    ++got;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));  // a slow fitter
  }
  EXPECT_EQ(last, 119) << "the last frame is never the one dropped";
  EXPECT_GT(thread.dropped(), 0);
  EXPECT_EQ(got + thread.dropped(), 120) << "every frame was delivered or counted as dropped";
  EXPECT_EQ(thread.delivered(), got);
}

TEST(CaptureThread, AnErrorComesAfterTheQueuedFramesAndStays) {
  CaptureThread thread(std::make_unique<NumberedSource>(50, 30, std::chrono::microseconds(0), 7),
                       waiting(4));
  Frame frame;
  for (int i = 0; i < 7; ++i) {
    ASSERT_TRUE(thread.read(frame).ok());
    EXPECT_EQ(frame.index, i);
  }
  CaptureStatus status = thread.read(frame);
  EXPECT_EQ(status.code, Code::kCorrupt);
  EXPECT_NE(status.message.find("frame 7"), std::string::npos) << status.message;
  EXPECT_EQ(thread.read(frame).code, Code::kCorrupt);
}

TEST(CaptureThread, FrameBuffersCirculateWithoutNewAllocations) {
  const int queue = 2;
  CaptureThread thread(std::make_unique<NumberedSource>(100, 30), waiting(queue));
  Frame frame;
  std::set<const uchar*> buffers;
  while (thread.read(frame).ok()) buffers.insert(frame.image.data);
  // The queue's slots, plus the caller's own buffer once it joined the pool.
  EXPECT_LE(buffers.size(), static_cast<size_t>(queue + 2));
  EXPECT_GE(buffers.size(), 2u);
}

TEST(CaptureThread, StopsWhileTheQueueIsFull) {
  auto source = std::make_unique<NumberedSource>(1000000, 30);
  std::atomic<int>& reads = source->reads();
  {
    CaptureThread thread(std::move(source), waiting(2));
    Frame frame;
    ASSERT_TRUE(thread.read(frame).ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    EXPECT_LE(reads.load(), 4) << "a waiting thread reads no further than its queue";
  }  // joins, or this test hangs
  SUCCEED();
}

TEST(CaptureThread, RejectsBadArguments) {
  EXPECT_THROW(CaptureThread(nullptr, {}), Error);
  CaptureThreadOptions options;
  options.queue_frames = 0;
  EXPECT_THROW(CaptureThread(std::make_unique<NumberedSource>(1, 30), options), Error);
  EXPECT_THROW(paceInRealTime(nullptr), Error);
  EXPECT_THROW(paceInRealTime(std::make_unique<NumberedSource>(1, 30), 0), Error);
}

TEST(PacedSource, DeliversFramesAtTheirTimestamps) {
  auto paced = paceInRealTime(std::make_unique<NumberedSource>(11, 100), 1.0);
  Frame frame;
  const Clock::time_point start = Clock::now();
  ASSERT_TRUE(paced->read(frame).ok());
  const double first_s = std::chrono::duration<double>(Clock::now() - start).count();
  EXPECT_LT(first_s, 0.05) << "the first frame comes at once";
  while (paced->read(frame).ok()) {
    const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    EXPECT_GE(elapsed + 1e-3, frame.timestamp_s) << "frame " << frame.index << " came early";
  }
  const double total = std::chrono::duration<double>(Clock::now() - start).count();
  EXPECT_GE(total, 0.099);  // frame 10 at 0.1 s
  EXPECT_EQ(frame.index, 10);
}

TEST(PacedSource, TwiceTheSpeedTakesHalfTheTime) {
  auto paced = paceInRealTime(std::make_unique<NumberedSource>(21, 100), 2.0);
  Frame frame;
  const Clock::time_point start = Clock::now();
  while (paced->read(frame).ok()) {
  }
  const double total = std::chrono::duration<double>(Clock::now() - start).count();
  EXPECT_GE(total, 0.099);  // frame 20 at 0.2 s of stream time
  EXPECT_LT(total, 0.19);
}

TEST(CaptureThread, AConsumerThatKeepsUpWithALiveRateDropsNothing) {
  // 60 frames at 100 fps, paced: a consumer taking 1 ms per frame keeps up.
  CaptureThread thread(paceInRealTime(std::make_unique<NumberedSource>(60, 100)), {});
  Frame frame;
  int got = 0;
  while (thread.read(frame).ok()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    ++got;
  }
  EXPECT_EQ(got, 60);
  EXPECT_EQ(thread.dropped(), 0);
}

}  // namespace
}  // namespace embody
