// Public header of embody_capture.
// Recording format v1 (the reference is docs/recording-format.md): a JSON sidecar
// NAME.json naming a video, optionally a lossless person-mask video and a rest mesh, with
// the camera and, when known, per-frame ground truth. The synthetic renderer writes it
// with ground truth, a live `embody record` without: every ground-truth field is optional.
//
// World frame = floor frame: y up, the floor is the plane y = 0, metres. Camera frame:
// OpenCV's (x right, y down, z forward); point_in_cam = cam_from_floor * point_in_floor.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <vector>

#include "capture/frame_source.h"
#include "core/camera.h"

namespace embody {

inline constexpr const char* kRecordingFormat = "embody-recording";
inline constexpr int kRecordingVersion = 1;

struct RecordingCamera {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();  // intrinsics, pixels; last row 0 0 1
  // OpenCV's order (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tx ty]]]]); empty = none.
  std::vector<double> distortion;
  // Rigid. Static camera; a frame's FrameTruth::cam_from_floor overrides it.
  Eigen::Isometry3d cam_from_floor = Eigen::Isometry3d::Identity();
};

// Each one optional: a live recording may know only the height the user typed in.
struct SubjectMeasurements {
  std::optional<double> height_m;
  std::optional<double> weight_kg;
  std::optional<double> chest_girth_m;
  std::optional<double> waist_girth_m;
  std::optional<double> hip_girth_m;
};

struct SubjectTruth {
  // Free-form body shape parameters, e.g. MakeHuman macro and modifier values. Always a
  // JSON object; the format does not interpret it.
  nlohmann::json parameters = nlohmann::json::object();
  SubjectMeasurements measurements;
  std::vector<std::string> clothes;  // names, e.g. MakeHuman proxy names
  // Path of a PLY rest mesh (capture/ply.h) relative to the sidecar; empty = none.
  std::string rest_mesh;
};

// One frame of the recording: index and time always, the rest only when known.
struct FrameTruth {
  int64_t index = 0;  // == its position in Recording::frames and in the video
  double time_s = 0;  // seconds since the first frame; non-decreasing
  std::optional<Eigen::Isometry3d> cam_from_floor;  // moving camera; else the static one
  // Bone name -> rotation relative to the bone's rest orientation, in the bone's local
  // (parent-relative) rest frame; the root bone's is relative to the floor frame.
  // Empty = no pose truth.
  std::map<std::string, Eigen::Quaterniond> pose;
  std::optional<Eigen::Vector3d> root_position_m;  // root bone origin, floor frame
  std::vector<Eigen::Vector3d> joints_3d;          // floor frame, one per joint name, or empty
  // Pixels in the recorded (distorted) image, one per joint name, or empty. Not clipped:
  // a joint may lie outside the image.
  std::vector<Eigen::Vector2d> joints_2d;
};

struct Recording {
  // Paths relative to the sidecar's directory (forward slashes). Either a video file or
  // a numbered-image pattern with one %d / %0Nd conversion, e.g. "clip_frames/%06d.png".
  std::string video;
  std::string mask_video;  // empty = no mask; lossless, CV_8UC1 person mask 0/255
  double fps = 0;
  int width = 0;  // pixels
  int height = 0;
  int64_t frame_count = 0;  // == frames.size()
  RecordingCamera camera;
  std::optional<SubjectTruth> subject;
  std::vector<std::string> joint_names;
  std::vector<FrameTruth> frames;
  std::string generator;  // optional: what wrote it, e.g. "embody-synth 0.1.0"

  // Not serialised: the sidecar this was read from (empty when built in memory).
  std::filesystem::path sidecar;
  // `relative` (a field of this recording) resolved against the sidecar's directory.
  std::filesystem::path resolve(const std::string& relative) const;
};

// Reads and validates a sidecar. Throws embody::Error naming the file and the field on
// a missing or mistyped field, a wrong format or version, or frames disagreeing with
// frame_count. Does not open the videos (openRecording does).
Recording readRecording(const std::filesystem::path& sidecar);

// Writes `recording` as a sidecar (atomically: to a temporary file, then renamed).
// Throws embody::Error if it would not read back (e.g. non-finite numbers).
void writeRecording(const Recording& recording, const std::filesystem::path& sidecar);

// The camera of frame `frame` (its own cam_from_floor if it has one) as a PinholeCamera
// whose world frame is the floor frame. Distortion is not part of PinholeCamera: see
// recording.camera.distortion. Throws embody::Error if `frame` is out of range.
PinholeCamera cameraAt(const Recording& recording, int64_t frame);

// Replay accessors for a source made by openRecording(); null for any other source.
const Recording* recordingOf(const FrameSource& source);
// Truth of the frame last read; null before the first successful read.
const FrameTruth* frameTruthOf(const FrameSource& source);
// CV_8UC1 person mask (0/255) of the frame last read; null when the recording has no
// mask or nothing was read yet. The buffer is reused across reads.
const cv::Mat* maskOf(const FrameSource& source);

}  // namespace embody
