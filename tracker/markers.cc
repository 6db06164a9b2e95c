#include "tracker/markers.h"

#include <string>

namespace embody {
namespace {

constexpr std::array<std::string_view, kMarkerCount> kNames = {
    "head_top",       "left_hand",  "right_hand",  "left_foot",  "right_foot",  "pelvis",
    "nose",           "left_eye",   "right_eye",   "left_ear",   "right_ear",   "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
    "right_hip",      "left_knee",  "right_knee",  "left_ankle", "right_ankle"};

}  // namespace

std::string_view markerName(Marker marker) { return kNames[static_cast<int>(marker)]; }

std::optional<Marker> markerFromName(std::string_view name) {
  for (int i = 0; i < kMarkerCount; ++i) {
    if (kNames[i] == name) return static_cast<Marker>(i);
  }
  return std::nullopt;
}

Marker mirrored(Marker marker) {
  const std::string_view name = markerName(marker);
  std::string other;
  if (name.substr(0, 5) == "left_") {
    other = "right_" + std::string(name.substr(5));
  } else if (name.substr(0, 6) == "right_") {
    other = "left_" + std::string(name.substr(6));
  } else {
    return marker;
  }
  return *markerFromName(other);
}

}  // namespace embody
