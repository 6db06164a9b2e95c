// Uses each installed library once: a camera projection (core), the bilinear model's
// options and loader (model), a recording replayed through FrameSource (capture), the
// background segmenter (tracker), the default model paths (synth) and, when installed,
// the image grid (display). Usage: consumer <recording.json>. Exit 0 when all work.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "capture/frame_source.h"
#include "core/camera.h"
#include "core/error.h"
#include "model/bilinear_model.h"
#include "synth/default_models.h"
#include "tracker/background.h"
#ifdef CONSUMER_HAVE_DISPLAY
#include "display/image_grid.h"
#endif

namespace {

int fail(const char* what) {
  std::fprintf(stderr, "consumer: %s\n", what);
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) return fail("usage: consumer <recording.json>");
  std::printf("embody %s\n", EMBODY_VERSION);

  embody::PinholeCamera camera = embody::PinholeCamera::fromFocal(640, 480, 500);
  camera.lookAt(Eigen::Vector3d(0, 0, -3), Eigen::Vector3d::Zero());
  const Eigen::Vector2d centre_px = camera.project(Eigen::Vector3d::Zero());
  if ((centre_px - Eigen::Vector2d(319.5, 239.5)).norm() > 1e-9) return fail("camera: centre");

  embody::BilinearOptions options;
  options.Check();
  try {
    embody::BilinearModel::load("/nonexistent/consumer.embodymd");
    return fail("model: loading a missing file did not throw");
  } catch (const embody::Error& e) {
    std::printf("model: %s, load error: %s\n", embody::poseSpaceName(options.pose_space), e.what());
  }

  std::unique_ptr<embody::FrameSource> source;
  const embody::CaptureStatus status = embody::openRecording(argv[1], source);
  if (!status.ok()) return fail(status.toString().c_str());
  embody::Frame frame;
  if (!source->read(frame).ok() || frame.image.empty()) return fail("capture: no first frame");
  cv::Mat mask;
  embody::createMixtureSegmenter()->apply(frame.image, mask);
  if (mask.size() != frame.image.size()) return fail("tracker: mask size");
  std::printf("capture: %dx%d frame; tracker: mask\n", frame.image.cols, frame.image.rows);

  std::printf("synth: default model %s\n", embody::defaultModelPath().filename().c_str());
#ifdef CONSUMER_HAVE_DISPLAY
  cv::Mat canvas;
  const embody::GridTile tiles[] = {{frame.image, "frame"}, {mask, "mask"}};
  embody::tileImages(tiles, embody::ImageGridOptions{}, canvas);
  if (canvas.empty()) return fail("display: empty grid");
  std::printf("display: %dx%d grid\n", canvas.cols, canvas.rows);
#endif
  return 0;
}
