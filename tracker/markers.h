// 2D markers: image positions of named body points, placed by hand or by a 2D keypoint
// detector. Names are the model's anchors (model/bilinear_model.h ModelMarkers: points
// on the surface) and the 17 COCO keypoints (joints inside the body, and face points),
// so that any common keypoint detector's output can be fed in. Left and right are the
// person's. Pixels in OpenCV's convention: x right, y down, (0,0) the top-left pixel's
// centre.
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string_view>
#include <vector>

namespace embody {

enum class Marker : int {
  // The model's anchors.
  kHeadTop,
  kLeftHand,
  kRightHand,
  kLeftFoot,
  kRightFoot,
  kPelvis,
  // COCO's 17 keypoints, in COCO's order.
  kNose,
  kLeftEye,
  kRightEye,
  kLeftEar,
  kRightEar,
  kLeftShoulder,
  kRightShoulder,
  kLeftElbow,
  kRightElbow,
  kLeftWrist,
  kRightWrist,
  kLeftHip,
  kRightHip,
  kLeftKnee,
  kRightKnee,
  kLeftAnkle,
  kRightAnkle,
};
inline constexpr int kMarkerCount = 23;
inline constexpr int kFirstCocoMarker = static_cast<int>(Marker::kNose);

// "head_top", "left_hand", ..., "nose", "left_eye", ..., "right_ankle" (COCO's names).
std::string_view markerName(Marker marker);
std::optional<Marker> markerFromName(std::string_view name);
// The same marker on the other side ("left_wrist" <-> "right_wrist"; the midline ones
// are their own mirror).
Marker mirrored(Marker marker);

struct ImageMarker {
  Marker marker = Marker::kHeadTop;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double confidence = 1.0;  // in (0, 1]; a detector's score, 1 for a hand-placed marker
};

}  // namespace embody
