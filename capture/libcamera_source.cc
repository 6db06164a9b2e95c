// A libcamera camera: one Viewfinder stream in a format we can turn into BGR, buffers
// from a FrameBufferAllocator mapped once, requests recycled with ReuseBuffers. libcamera
// types stay in this file; a build without libcamera keeps only the stubs at the end.
#include <string>
#include <vector>

#include "capture/frame_source.h"
#include "capture/internal.h"

#ifdef EMBODY_HAVE_LIBCAMERA

#include <libcamera/camera.h>
#include <libcamera/camera_manager.h>
#include <libcamera/control_ids.h>
#include <libcamera/controls.h>
#include <libcamera/formats.h>
#include <libcamera/framebuffer.h>
#include <libcamera/framebuffer_allocator.h>
#include <libcamera/property_ids.h>
#include <libcamera/request.h>
#include <libcamera/stream.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <map>
#include <mutex>
#include <opencv2/imgproc.hpp>
#include <optional>

namespace embody {
namespace {

namespace lc = libcamera;
using Code = CaptureStatus::Code;
using capture_internal::makeStatus;

// A camera that completes no request for this long is treated as gone.
constexpr std::chrono::milliseconds kFrameTimeout{2000};

std::string errnoText(int negative_errno) { return std::strerror(-negative_errno); }

// Formats we convert, best first. libcamera names packed RGB after DRM fourccs, which
// list the components from the most significant byte: RGB888 is B,G,R in memory (what
// OpenCV calls BGR) and BGR888 is R,G,B.
const std::vector<lc::PixelFormat>& convertibleFormats() {
  static const std::vector<lc::PixelFormat> formats = {
      lc::formats::RGB888,   lc::formats::BGR888, lc::formats::XRGB8888,
      lc::formats::XBGR8888, lc::formats::YUYV,   lc::formats::UYVY,
      lc::formats::MJPEG,    lc::formats::NV12,   lc::formats::NV21,
  };
  return formats;
}

bool isConvertible(const lc::PixelFormat& format) {
  const auto& all = convertibleFormats();
  return std::find(all.begin(), all.end(), format) != all.end();
}

// libcamera allows one CameraManager per process (a second one is a fatal error, which
// aborts), so every source and listLibcameraCameras() share one, started on first use
// and stopped when the last user lets go. The count is kept under one mutex with the
// creation and the destruction, so a new manager never overlaps a dying one.
class SharedManager {
 public:
  // The started manager, or null with the reason in `error`.
  static std::shared_ptr<lc::CameraManager> acquire(std::string& error) {
    State& s = state();
    std::lock_guard lock(s.mutex);
    if (s.manager == nullptr) {
      quietLogs();
      auto manager = std::make_unique<lc::CameraManager>();
      if (const int r = manager->start(); r < 0) {
        error = "libcamera CameraManager::start failed: " + errnoText(r);
        return nullptr;
      }
      s.manager = manager.release();
    }
    ++s.users;
    return std::shared_ptr<lc::CameraManager>(s.manager, [](lc::CameraManager*) {
      State& st = state();
      std::lock_guard release_lock(st.mutex);
      if (--st.users > 0) return;
      st.manager->stop();  // joins libcamera's thread; no signal is emitted after this
      delete st.manager;
      st.manager = nullptr;
    });
  }

 private:
  struct State {
    std::mutex mutex;
    lc::CameraManager* manager = nullptr;
    int users = 0;
  };
  // Never destroyed: a source may outlive static destruction order.
  static State& state() {
    static State* s = new State;
    return *s;
  }
  // libcamera logs INFO lines to stderr by default; keep warnings and errors only, unless
  // the user chose levels. logSetLevel() matches one existing category by exact name, and
  // categories appear lazily, so the only switch that reaches them all is the variable
  // libcamera's logger reads when it is created (before the first manager, normally).
  static void quietLogs() { setenv("LIBCAMERA_LOG_LEVELS", "*:WARN", /*overwrite=*/0); }
};

std::string cameraList(const lc::CameraManager& manager) {
  std::string list;
  for (const std::shared_ptr<lc::Camera>& camera : manager.cameras())
    list += (list.empty() ? "" : ", ") + camera->id();
  return list;
}

// One plane of one buffer, mapped into our address space.
struct PlaneView {
  const uchar* data = nullptr;
  size_t length = 0;
};

// A mapping of [0, length) of one dmabuf fd; the planes of a buffer often share one fd.
struct Mapping {
  void* start = MAP_FAILED;
  size_t length = 0;
};

class LibcameraSource : public FrameSource {
 public:
  LibcameraSource(std::shared_ptr<lc::CameraManager> manager, std::shared_ptr<lc::Camera> camera)
      : manager_(std::move(manager)), camera_(std::move(camera)) {
    info_.name = "libcamera:" + camera_->id();
    info_.frame_count = -1;
  }

  // Teardown runs in reverse order of set-up: stop (completes every pending request as
  // cancelled, synchronously), stop listening, drop the requests and mappings that refer
  // to the buffers, free the buffers, release the camera, and last let go of the manager.
  ~LibcameraSource() override {
    if (started_) camera_->stop();
    camera_->requestCompleted.disconnect(this);
    camera_->disconnected.disconnect(this);
    requests_.clear();
    for (const Mapping& m : mappings_)
      if (m.start != MAP_FAILED) munmap(m.start, m.length);
    if (allocator_ != nullptr && stream_ != nullptr) allocator_->free(stream_);
    allocator_.reset();
    config_.reset();
    if (acquired_) camera_->release();
    camera_.reset();
    manager_.reset();
  }

  // Acquires, configures and starts the camera: ok, or why not (the destructor then
  // undoes whatever part was done).
  CaptureStatus start(int width, int height, double fps) {
    const std::string& name = info_.name;
    if (const int r = camera_->acquire(); r < 0)
      return makeStatus(Code::kUnsupported, name +
                                                ": cannot acquire the camera (in use by "
                                                "another process?): " +
                                                errnoText(r));
    acquired_ = true;
    camera_->disconnected.connect(this, &LibcameraSource::onDisconnected);

    config_ = camera_->generateConfiguration({lc::StreamRole::Viewfinder});
    if (config_ == nullptr || config_->empty())
      return makeStatus(Code::kUnsupported, name + ": offers no Viewfinder stream");
    lc::StreamConfiguration& cfg = config_->at(0);
    const std::vector<lc::PixelFormat> offered = cfg.formats().pixelformats();
    lc::PixelFormat chosen;
    for (const lc::PixelFormat& f : convertibleFormats())
      if (std::find(offered.begin(), offered.end(), f) != offered.end()) {
        chosen = f;
        break;
      }
    if (!chosen.isValid() && isConvertible(cfg.pixelFormat)) chosen = cfg.pixelFormat;
    if (!chosen.isValid()) {
      std::string list;
      for (const lc::PixelFormat& f : offered) list += (list.empty() ? "" : ", ") + f.toString();
      return makeStatus(Code::kUnsupported,
                        name +
                            ": offers none of the formats embody converts (RGB888, BGR888, "
                            "XRGB8888, XBGR8888, YUYV, UYVY, MJPEG, NV12, NV21); it offers " +
                            (list.empty() ? "nothing" : list));
    }
    cfg.pixelFormat = chosen;
    cfg.size = lc::Size(static_cast<unsigned>(width), static_cast<unsigned>(height));
    // Adjusted is fine (the pipeline picked the nearest size it can do); info() says
    // what it picked.
    if (config_->validate() == lc::CameraConfiguration::Invalid)
      return makeStatus(Code::kUnsupported, name + ": rejects " + cfg.toString());
    if (!isConvertible(cfg.pixelFormat))
      return makeStatus(Code::kUnsupported, name + ": changed the format to " +
                                                cfg.pixelFormat.toString() +
                                                ", which embody does not convert");
    if (const int r = camera_->configure(config_.get()); r < 0)
      return makeStatus(Code::kUnsupported,
                        name + ": configure(" + cfg.toString() + ") failed: " + errnoText(r));
    pixel_format_ = cfg.pixelFormat;
    stride_ = cfg.stride;
    stream_ = cfg.stream();
    info_.width = static_cast<int>(cfg.size.width);
    info_.height = static_cast<int>(cfg.size.height);
    if (stride_ == 0) stride_ = minimumStride();

    if (CaptureStatus status = allocateAndMap(); !status.ok()) return status;

    lc::ControlList controls(lc::controls::controls);
    info_.fps = fps;
    const auto limits = camera_->controls().find(&lc::controls::FrameDurationLimits);
    if (limits != camera_->controls().end()) {
      auto frame_us = static_cast<int64_t>(std::llround(1e6 / fps));
      const lc::ControlInfo& range = limits->second;
      if (range.min().type() == lc::ControlTypeInteger64 &&
          range.max().type() == lc::ControlTypeInteger64) {
        frame_us = std::clamp(frame_us, range.min().get<int64_t>(), range.max().get<int64_t>());
        if (frame_us > 0) info_.fps = 1e6 / static_cast<double>(frame_us);
      }
      controls.set(lc::controls::FrameDurationLimits, {frame_us, frame_us});
    }

    camera_->requestCompleted.connect(this, &LibcameraSource::onRequestCompleted);
    if (const int r = camera_->start(&controls); r < 0)
      return makeStatus(r == -ENODEV ? Code::kDeviceLost : Code::kUnsupported,
                        name + ": start failed: " + errnoText(r));
    started_ = true;
    for (const std::unique_ptr<lc::Request>& request : requests_)
      if (const int r = camera_->queueRequest(request.get()); r < 0)
        return makeStatus(r == -ENODEV ? Code::kDeviceLost : Code::kUnsupported,
                          name + ": queueRequest failed: " + errnoText(r));
    return {};
  }

  const SourceInfo& info() const override { return info_; }

  CaptureStatus read(Frame& frame) override {
    if (!sticky_.ok()) return sticky_;
    for (;;) {
      lc::Request* request = nullptr;
      {
        std::unique_lock lock(mutex_);
        completed_cv_.wait_for(lock, kFrameTimeout,
                               [this] { return !completed_.empty() || disconnected_; });
        if (disconnected_)
          return sticky_ = makeStatus(Code::kDeviceLost,
                                      info_.name + ": the camera was disconnected (unplugged?)");
        if (completed_.empty())
          return sticky_ = makeStatus(Code::kDeviceLost,
                                      info_.name + ": no frame for " +
                                          std::to_string(kFrameTimeout.count() / 1000) + " s");
        request = completed_.front();
        completed_.erase(completed_.begin());  // capacity stays: no allocation
      }
      if (request->status() == lc::Request::RequestCancelled)
        return sticky_ =
                   makeStatus(Code::kDeviceLost, info_.name +
                                                     ": the camera cancelled a request (stopped or "
                                                     "disconnected)");
      const lc::FrameBuffer* buffer = request->findBuffer(stream_);
      bool ok = buffer != nullptr && buffer->metadata().status == lc::FrameMetadata::FrameSuccess &&
                convert(*buffer, request->cookie(), frame.image);
      if (ok) {
        const uint64_t ns = buffer->metadata().timestamp;
        const double t =
            ns > 0
                ? static_cast<double>(ns) * 1e-9
                : std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
                      .count();
        frames_.good(t, frame);
      }
      // Hand the request back before anything else: the camera fills it meanwhile.
      request->reuse(lc::Request::ReuseBuffers);
      if (const int r = camera_->queueRequest(request); r < 0)
        return sticky_ = makeStatus(r == -ENODEV ? Code::kDeviceLost : Code::kCorrupt,
                                    info_.name + ": queueRequest: " + errnoText(r));
      if (ok) return {};
      if (CaptureStatus status = frames_.broken(info_.name); !status.ok()) return sticky_ = status;
    }
  }

 private:
  // Called on libcamera's thread.
  void onRequestCompleted(lc::Request* request) {
    {
      std::lock_guard lock(mutex_);
      completed_.push_back(request);  // never more than requests_.size(): reserved
    }
    completed_cv_.notify_one();
  }

  // Called on libcamera's thread when the camera is unplugged.
  void onDisconnected() {
    {
      std::lock_guard lock(mutex_);
      disconnected_ = true;
    }
    completed_cv_.notify_one();
  }

  unsigned minimumStride() const {
    const unsigned w = static_cast<unsigned>(info_.width);
    if (pixel_format_ == lc::formats::RGB888 || pixel_format_ == lc::formats::BGR888) return w * 3;
    if (pixel_format_ == lc::formats::XRGB8888 || pixel_format_ == lc::formats::XBGR8888)
      return w * 4;
    if (pixel_format_ == lc::formats::YUYV || pixel_format_ == lc::formats::UYVY) return w * 2;
    return w;  // NV12 / NV21 luma; MJPEG has none
  }

  // Allocates the stream's buffers, maps each dmabuf once, and makes one request per
  // buffer.
  CaptureStatus allocateAndMap() {
    allocator_ = std::make_unique<lc::FrameBufferAllocator>(camera_);
    if (const int r = allocator_->allocate(stream_); r < 0)
      return makeStatus(Code::kUnsupported,
                        info_.name + ": cannot allocate buffers: " + errnoText(r));
    const std::vector<std::unique_ptr<lc::FrameBuffer>>& buffers = allocator_->buffers(stream_);
    if (buffers.empty())
      return makeStatus(Code::kUnsupported, info_.name + ": the allocator gave no buffer");
    planes_.resize(buffers.size());
    for (size_t i = 0; i < buffers.size(); ++i) {
      lc::FrameBuffer& buffer = *buffers[i];
      // Map [0, end of the last plane) of each distinct fd, as libcamera's own
      // MappedFrameBuffer does.
      std::map<int, size_t> extent;
      for (const lc::FrameBuffer::Plane& p : buffer.planes()) {
        if (p.offset == lc::FrameBuffer::Plane::kInvalidOffset)
          return makeStatus(Code::kUnsupported, info_.name + ": a buffer plane has no offset");
        size_t& end = extent[p.fd.get()];
        end = std::max(end, static_cast<size_t>(p.offset) + p.length);
      }
      std::map<int, const uchar*> base;
      for (const auto& [fd, length] : extent) {
        void* start = mmap(nullptr, length, PROT_READ, MAP_SHARED, fd, 0);
        if (start == MAP_FAILED)
          return makeStatus(Code::kUnsupported,
                            info_.name + ": mmap of a buffer failed: " + std::strerror(errno));
        mappings_.push_back({start, length});
        base[fd] = static_cast<const uchar*>(start);
      }
      for (const lc::FrameBuffer::Plane& p : buffer.planes())
        planes_[i].push_back({base[p.fd.get()] + p.offset, p.length});

      std::unique_ptr<lc::Request> request = camera_->createRequest(i);
      if (request == nullptr)
        return makeStatus(Code::kUnsupported, info_.name + ": createRequest failed");
      if (const int r = request->addBuffer(stream_, &buffer); r < 0)
        return makeStatus(Code::kUnsupported,
                          info_.name + ": Request::addBuffer failed: " + errnoText(r));
      requests_.push_back(std::move(request));
    }
    completed_.reserve(requests_.size());
    return {};
  }

  // The buffer as BGR in `image` (reused). False for a broken frame.
  // `index` is the request's cookie, the buffer's position in planes_ (the buffer's own
  // cookie may be the pipeline's).
  bool convert(const lc::FrameBuffer& buffer, uint64_t index, cv::Mat& image) const {
    if (index >= planes_.size() || planes_[index].empty()) return false;
    const std::vector<PlaneView>& planes = planes_[index];
    const auto& used = buffer.metadata().planes();
    const int w = info_.width;
    const int h = info_.height;
    const size_t stride = stride_;
    uchar* data = const_cast<uchar*>(planes[0].data);  // read-only; cv::Mat wants non-const
    const size_t packed_bytes = stride * static_cast<size_t>(h);
    try {
      if (pixel_format_ == lc::formats::MJPEG) {
        const size_t n = used.empty() ? 0 : std::min<size_t>(used[0].bytesused, planes[0].length);
        if (n == 0) return false;
        const cv::Mat jpeg(1, static_cast<int>(n), CV_8UC1, data);
        return capture_internal::decodeImage(jpeg, image) && image.cols == w && image.rows == h;
      }
      if (pixel_format_ == lc::formats::NV12 || pixel_format_ == lc::formats::NV21) {
        // One plane holding luma then chroma, or two planes.
        const uchar* chroma = planes.size() > 1 ? planes[1].data : planes[0].data + packed_bytes;
        const size_t chroma_room =
            planes.size() > 1 ? planes[1].length
                              : planes[0].length - std::min(planes[0].length, packed_bytes);
        if (planes[0].length < packed_bytes || chroma_room < stride * (h / 2)) return false;
        const cv::Mat y(h, w, CV_8UC1, data, stride);
        const cv::Mat uv(h / 2, w / 2, CV_8UC2, const_cast<uchar*>(chroma), stride);
        cv::cvtColorTwoPlane(
            y, uv, image,
            pixel_format_ == lc::formats::NV12 ? cv::COLOR_YUV2BGR_NV12 : cv::COLOR_YUV2BGR_NV21);
        return true;
      }
      if (planes[0].length < packed_bytes) return false;
      if (pixel_format_ == lc::formats::RGB888) {
        cv::Mat(h, w, CV_8UC3, data, stride).copyTo(image);
      } else if (pixel_format_ == lc::formats::BGR888) {
        cv::cvtColor(cv::Mat(h, w, CV_8UC3, data, stride), image, cv::COLOR_RGB2BGR);
      } else if (pixel_format_ == lc::formats::XRGB8888) {
        cv::cvtColor(cv::Mat(h, w, CV_8UC4, data, stride), image, cv::COLOR_BGRA2BGR);
      } else if (pixel_format_ == lc::formats::XBGR8888) {
        cv::cvtColor(cv::Mat(h, w, CV_8UC4, data, stride), image, cv::COLOR_RGBA2BGR);
      } else if (pixel_format_ == lc::formats::YUYV) {
        cv::cvtColor(cv::Mat(h, w, CV_8UC2, data, stride), image, cv::COLOR_YUV2BGR_YUYV);
      } else if (pixel_format_ == lc::formats::UYVY) {
        cv::cvtColor(cv::Mat(h, w, CV_8UC2, data, stride), image, cv::COLOR_YUV2BGR_UYVY);
      } else {
        return false;
      }
      return true;
    } catch (const cv::Exception&) {
      return false;
    }
  }

  std::shared_ptr<lc::CameraManager> manager_;  // outlives everything below
  std::shared_ptr<lc::Camera> camera_;
  std::unique_ptr<lc::CameraConfiguration> config_;
  std::unique_ptr<lc::FrameBufferAllocator> allocator_;
  lc::Stream* stream_ = nullptr;
  std::vector<Mapping> mappings_;
  std::vector<std::vector<PlaneView>> planes_;  // [request cookie][plane]
  std::vector<std::unique_ptr<lc::Request>> requests_;
  bool acquired_ = false;
  bool started_ = false;

  SourceInfo info_;
  lc::PixelFormat pixel_format_;
  unsigned stride_ = 0;

  std::mutex mutex_;  // guards completed_ and disconnected_ (written on libcamera's thread)
  std::condition_variable completed_cv_;
  std::vector<lc::Request*> completed_;
  bool disconnected_ = false;

  capture_internal::LiveFrameCounter frames_;
  CaptureStatus sticky_;
};

}  // namespace

std::vector<std::string> listLibcameraCameras() {
  try {
    std::string error;
    const std::shared_ptr<lc::CameraManager> manager = SharedManager::acquire(error);
    if (manager == nullptr) return {};
    std::vector<std::string> ids;
    for (const std::shared_ptr<lc::Camera>& camera : manager->cameras())
      ids.push_back(camera->id());
    return ids;
  } catch (const std::exception&) {
    return {};
  }
}

std::vector<CameraDescription> capture_internal::describeLibcameraCameras() {
  std::vector<CameraDescription> cameras;
  try {
    std::string error;
    const std::shared_ptr<lc::CameraManager> manager = SharedManager::acquire(error);
    if (manager == nullptr) return {};
    for (const std::shared_ptr<lc::Camera>& camera : manager->cameras()) {
      CameraDescription description;
      description.name = "libcamera:" + camera->id();
      description.backend = "libcamera";
      const std::optional<std::string> model = camera->properties().get(lc::properties::Model);
      description.label = model && !model->empty() ? *model : camera->id();
      // Needs no acquire(): a camera in use elsewhere is described all the same.
      const std::unique_ptr<lc::CameraConfiguration> config =
          camera->generateConfiguration({lc::StreamRole::Viewfinder});
      if (config != nullptr && !config->empty()) {
        const lc::StreamFormats& formats = config->at(0).formats();
        for (const lc::PixelFormat& format : formats.pixelformats())
          for (const lc::Size& size : formats.sizes(format))
            description.formats.push_back({format.toString(),
                                           static_cast<int>(size.width),
                                           static_cast<int>(size.height),
                                           {}});
      }
      cameras.push_back(std::move(description));
    }
  } catch (const std::exception&) {
    // What was described before the failure stands.
  }
  return cameras;
}

CaptureStatus openLibcamera(const std::string& camera_id, int width, int height, double fps,
                            std::unique_ptr<FrameSource>& out) {
  out.reset();
  const std::string shown =
      camera_id.empty() ? "the first libcamera camera" : "libcamera camera '" + camera_id + "'";
  if (width <= 0 || height <= 0 || !(fps > 0) || !std::isfinite(fps))
    return makeStatus(Code::kBadArgument, shown + ": needs a positive width, height and fps");
  try {
    std::string error;
    std::shared_ptr<lc::CameraManager> manager = SharedManager::acquire(error);
    if (manager == nullptr) return makeStatus(Code::kUnsupported, shown + ": " + error);
    std::shared_ptr<lc::Camera> camera;
    if (camera_id.empty()) {
      const std::vector<std::shared_ptr<lc::Camera>> cameras = manager->cameras();
      if (!cameras.empty()) camera = cameras.front();
    } else {
      camera = manager->get(camera_id);
    }
    if (camera == nullptr) {
      const std::string list = cameraList(*manager);
      if (list.empty())
        return makeStatus(Code::kNotFound,
                          (camera_id.empty() ? std::string("libcamera") : shown + " not found") +
                              ": libcamera sees no camera on this machine (for a virtual one, "
                              "load the vimc driver: modprobe vimc)");
      return makeStatus(Code::kNotFound, shown + " not found; libcamera has: " + list);
    }
    auto source = std::make_unique<LibcameraSource>(std::move(manager), std::move(camera));
    if (CaptureStatus status = source->start(width, height, fps); !status.ok()) return status;
    out = std::move(source);
    return {};
  } catch (const std::exception& e) {
    return makeStatus(Code::kUnsupported, shown + ": " + e.what());
  }
}

}  // namespace embody

#else  // !EMBODY_HAVE_LIBCAMERA

namespace embody {

std::vector<std::string> listLibcameraCameras() { return {}; }

std::vector<CameraDescription> capture_internal::describeLibcameraCameras() { return {}; }

CaptureStatus openLibcamera(const std::string& camera_id, int width, int height, double fps,
                            std::unique_ptr<FrameSource>& out) {
  out.reset();
  const std::string shown =
      camera_id.empty() ? "libcamera" : "libcamera camera '" + camera_id + "'";
  if (width <= 0 || height <= 0 || !(fps > 0))
    return capture_internal::makeStatus(CaptureStatus::Code::kBadArgument,
                                        shown + ": needs a positive width, height and fps");
  return capture_internal::makeStatus(CaptureStatus::Code::kUnsupported,
                                      shown + ": embody was built without libcamera");
}

}  // namespace embody

#endif  // EMBODY_HAVE_LIBCAMERA
