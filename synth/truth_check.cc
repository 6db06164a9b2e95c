#include "synth/truth_check.h"

#include <algorithm>
#include <filesystem>
#include <opencv2/core.hpp>
#include <optional>
#include <span>
#include <string>

#include "body/body.h"
#include "body/makehuman.h"
#include "body/paths.h"
#include "core/error.h"
#include "synth/render.h"
#include "synth/shape_json.h"

namespace embody {
namespace {

// Everything needed to re-render the recorded subject from its ground truth.
struct TruthBody {
  MakehumanData data;
  ShapedBody body;
};

std::optional<TruthBody> loadTruthBody(const Recording& recording) {
  if (!recording.subject || !std::filesystem::exists(makehumanDir() / "public")) return {};
  TruthBody truth{MakehumanData::load(makehumanDir()), {}};
  truth.body = shapeBody(truth.data, shapeFromJson(recording.subject->parameters,
                                                   recording.sidecar.string() + " subject"));
  return truth;
}

// The recorded pose of a frame as a BodyPose of the skeleton.
BodyPose truthPose(const TruthBody& truth, const FrameTruth& frame, const std::string& what) {
  BodyPose pose = BodyPose::rest(truth.data.skeleton);
  for (const auto& [bone, q] : frame.pose) {
    const int b = truth.data.skeleton.findBone(bone);
    if (b < 0) throw Error(what + ": unknown bone '" + bone + "'");
    pose.bone_rotations[b] = q;
  }
  if (frame.root_position_m) {
    const int root = truth.data.skeleton.bones[0].head_node;
    pose.root_offset_m = *frame.root_position_m - truth.body.joint_rest.row(root).transpose();
  }
  return pose;
}

double fractionInside(const cv::Mat& inner, const cv::Mat& outer) {
  const int inner_px = cv::countNonZero(inner);
  if (inner_px == 0) return 1.0;
  cv::Mat both;
  cv::bitwise_and(inner, outer, both);
  return static_cast<double>(cv::countNonZero(both)) / inner_px;
}

}  // namespace

double TruthCheckReport::jointErrorPxMean() const {
  return joints ? joint_error_px_sum / static_cast<double>(joints) : 0.0;
}

double TruthCheckReport::insideFractionMean() const {
  return body_frames ? inside_fraction_sum / static_cast<double>(body_frames) : 0.0;
}

struct TruthChecker::Impl {
  const Recording& recording;
  std::optional<TruthBody> truth;
  Renderer renderer;
  RenderOutput rendered;
  Vertices posed;  // reused from frame to frame
  TruthCheckReport report;

  void checkJoints(const PinholeCamera& camera, const FrameTruth& frame) {
    for (size_t j = 0; j < frame.joints_3d.size() && j < frame.joints_2d.size(); ++j) {
      const double e = (camera.project(frame.joints_3d[j]) - frame.joints_2d[j]).norm();
      report.joint_error_px_sum += e;
      report.joint_error_px_max = std::max(report.joint_error_px_max, e);
      ++report.joints;
    }
  }

  void checkBody(const PinholeCamera& camera, int64_t frame_index, const FrameTruth& frame,
                 const cv::Mat& mask) {
    const std::string what = recording.sidecar.string() + " frame " + std::to_string(frame_index);
    skinPoints(truth->body.rest_vertices, truth->data.mesh.skin,
               skinningTransforms(truth->data.skeleton, truth->body.joint_rest,
                                  truthPose(*truth, frame, what)),
               posed);
    RenderLayer layer;
    layer.vertices = &posed;
    layer.triangles = &truth->data.mesh.body_triangles;
    renderer.render(camera, std::span<const RenderLayer>(&layer, 1), cv::Mat(), RenderOptions{},
                    rendered);
    report.inside_fraction_sum += fractionInside(rendered.mask, mask);
    ++report.body_frames;
  }
};

TruthChecker::TruthChecker(const Recording& recording)
    : impl_(new Impl{recording, loadTruthBody(recording), {}, {}, {}, {}}) {}

TruthChecker::~TruthChecker() = default;

bool TruthChecker::rendersBody() const { return impl_->truth.has_value(); }

void TruthChecker::check(int64_t frame_index, const FrameTruth* truth, const cv::Mat& mask) {
  if (!truth) return;
  const PinholeCamera camera = cameraAt(impl_->recording, frame_index);
  impl_->checkJoints(camera, *truth);
  if (impl_->truth) impl_->checkBody(camera, frame_index, *truth, mask);
}

const cv::Mat& TruthChecker::renderedMask() const { return impl_->rendered.mask; }

const TruthCheckReport& TruthChecker::report() const { return impl_->report; }

}  // namespace embody
