// `embody render`: a dressed subject following a BVH clip or an interpolated chain of
// poses, seen by a static or orbiting pinhole camera, written as a recording
// (docs/recording-format.md) with exact ground truth: per-frame pose, 2D/3D joints,
// the camera relative to the floor, the subject's measurements and rest-pose mesh.
// World = floor frame: metres, y up, floor at y = 0. Cameras: OpenCV convention.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "body/body.h"
#include "capture/recording_writer.h"
#include "synth/render.h"

namespace embody {

struct SequenceOptions {
  ShapeParameters shape;
  std::vector<std::string> clothes;           // MakeHuman proxy names, drawn in this order
  std::string skin = "young_caucasian_male";  // skin texture ("" = flat colour)

  // Motion: a BVH clip if `bvh` is set, else the pose chain (MakeHuman pose names or
  // "rest"), interpolated by slerp with `frames_per_pose` frames from one to the next.
  std::filesystem::path bvh;
  int bvh_first_frame = 0;
  int bvh_frame_step = 4;  // 120 fps CMU clips at step 4 play at 30 fps
  std::vector<std::string> pose_chain{"rest", "standing02", "tpose", "standing05", "rest"};
  int frames_per_pose = 20;
  int max_frames = 0;  // 0 = the whole motion
  double fps = 30;

  // Camera: looks at the subject from `camera_distance_m` (horizontal) at
  // `camera_height_m` above the floor, `azimuth_deg` around the vertical (0 = in front
  // of the subject, who faces +z). A moving camera orbits `orbit_deg` over the sequence.
  int width = 640;
  int height = 480;
  double focal_px = 520;
  double camera_distance_m = 3.6;
  double camera_height_m = 1.3;
  double look_at_height_m = 0.9;
  double azimuth_deg = 0;
  double orbit_deg = 0;

  // Scene.
  std::filesystem::path background;  // image file; empty = a procedural room
  RenderOptions render;              // light, sensor noise (noise_seed is per frame)
  uint64_t seed = 1;
  RecordingWriterOptions writer;  // video or PNG pairs; masks are always written
  void Check() const;
};

struct SequenceReport {
  int frames = 0;
  double seconds = 0;
  double render_ms_mean = 0;
  std::string video_codec;
};

// The named skeleton nodes stored as joints of a recording, in order.
const std::vector<std::pair<std::string, std::string>>& recordedJoints();  // {name, node}

SequenceReport renderSequence(const MakehumanData& data, const SequenceOptions& options,
                              const std::filesystem::path& sidecar,
                              const std::function<void(int, int)>& progress = {});

// A procedural background (wall, floor, some furniture-like blocks), deterministic.
cv::Mat proceduralBackground(int width, int height, uint64_t seed);

}  // namespace embody
