#include "capture/capture_thread.h"

#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#include "capture/internal.h"
#include "core/error.h"

namespace embody {

// Buffers: queue_frames + 1 slots. At any time one slot is being filled by the capture
// thread and the others are queued or free; read() swaps the caller's image into the slot
// it takes, so the caller's old buffer rejoins the pool.
struct CaptureThread::Impl {
  std::unique_ptr<FrameSource> source;
  CaptureThreadOptions options;
  SourceInfo info;

  std::mutex mutex;
  std::condition_variable queued_or_ended;  // the reader waits on this
  std::condition_variable room_or_stop;     // the capture thread waits on this (kWait)
  std::vector<Frame> slots;
  std::vector<int> ready;  // slot indices, oldest first
  std::vector<int> free;
  bool stop = false;
  bool ended = false;
  CaptureStatus end_status;  // valid once ended
  int64_t dropped = 0, delivered = 0;
  std::thread thread;

  void run() {
    int filling;
    {
      std::lock_guard lock(mutex);
      filling = free.back();
      free.pop_back();
    }
    for (;;) {
      CaptureStatus status;
      try {
        status = source->read(slots[filling]);
      } catch (const std::exception& e) {  // a source must not throw; end cleanly if it does
        status = capture_internal::makeStatus(CaptureStatus::Code::kCorrupt,
                                              info.name + ": " + e.what());
      }
      std::unique_lock lock(mutex);
      if (!status.ok()) {
        ended = true;
        end_status = status;
        queued_or_ended.notify_all();
        return;
      }
      if (static_cast<int>(ready.size()) == options.queue_frames) {
        if (options.when_full == CaptureThreadOptions::WhenFull::kDropOldest) {
          free.push_back(ready.front());
          ready.erase(ready.begin());
          ++dropped;
        } else {
          room_or_stop.wait(
              lock, [&] { return stop || static_cast<int>(ready.size()) < options.queue_frames; });
        }
      }
      if (stop) return;
      ready.push_back(filling);
      queued_or_ended.notify_one();
      filling = free.back();
      free.pop_back();
    }
  }
};

CaptureThread::CaptureThread(std::unique_ptr<FrameSource> source,
                             const CaptureThreadOptions& options)
    : impl_(std::make_unique<Impl>()) {
  if (source == nullptr) throw Error("CaptureThread: no source");
  if (options.queue_frames < 1)
    throw Error("CaptureThread: queue_frames must be at least 1, not " +
                std::to_string(options.queue_frames));
  impl_->source = std::move(source);
  impl_->options = options;
  impl_->info = impl_->source->info();
  const int slot_count = options.queue_frames + 1;
  impl_->slots.resize(slot_count);
  impl_->ready.reserve(slot_count);
  impl_->free.reserve(slot_count);
  for (int i = 0; i < slot_count; ++i) impl_->free.push_back(i);
  impl_->thread = std::thread([impl = impl_.get()] { impl->run(); });
}

CaptureThread::~CaptureThread() {
  {
    std::lock_guard lock(impl_->mutex);
    impl_->stop = true;
  }
  impl_->room_or_stop.notify_all();
  impl_->thread.join();
}

const SourceInfo& CaptureThread::info() const { return impl_->info; }

CaptureStatus CaptureThread::read(Frame& frame) {
  Impl& s = *impl_;
  std::unique_lock lock(s.mutex);
  s.queued_or_ended.wait(lock, [&] { return !s.ready.empty() || s.ended; });
  if (s.ready.empty()) return s.end_status;
  const int slot = s.ready.front();
  s.ready.erase(s.ready.begin());
  Frame& queued = s.slots[slot];
  std::swap(frame.image, queued.image);
  frame.index = queued.index;
  frame.timestamp_s = queued.timestamp_s;
  s.free.push_back(slot);
  ++s.delivered;
  lock.unlock();
  s.room_or_stop.notify_one();
  return {};
}

int64_t CaptureThread::dropped() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->dropped;
}

int64_t CaptureThread::delivered() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->delivered;
}

namespace {

class PacedSource : public FrameSource {
 public:
  PacedSource(std::unique_ptr<FrameSource> source, double speed)
      : source_(std::move(source)), speed_(speed) {}

  const SourceInfo& info() const override { return source_->info(); }

  CaptureStatus read(Frame& frame) override {
    CaptureStatus status = source_->read(frame);
    if (!status.ok()) return status;
    // The frame's time on the stream's clock, scaled to the wall's.
    const auto due = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(frame.timestamp_s / speed_));
    if (!started_) {  // the first frame comes at once, whatever its timestamp
      started_ = true;
      start_ = std::chrono::steady_clock::now() - due;
    }
    std::this_thread::sleep_until(start_ + due);
    return status;
  }

 private:
  std::unique_ptr<FrameSource> source_;
  double speed_;
  bool started_ = false;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace

std::unique_ptr<FrameSource> paceInRealTime(std::unique_ptr<FrameSource> source, double speed) {
  if (source == nullptr) throw Error("paceInRealTime: no source");
  if (!(speed > 0)) throw Error("paceInRealTime: speed must be positive");
  return std::make_unique<PacedSource>(std::move(source), speed);
}

}  // namespace embody
