// What an image fit reads (`embody fit`): one person seen in one or several images, each
// with a silhouette mask (or none: automatic segmentation), 2D markers, an optional valid
// region (where the silhouette is known: occlusion), optional intrinsics and an optional
// floor; and the scale reference the fit may use. The file format is docs/fit-input.md's.
// Metres and pixels (OpenCV's convention: x right, y down, (0,0) the top-left pixel's
// centre); cameras x right, y down, z forward.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "tracker/markers.h"

namespace embody {

// The floor in the camera's coordinates: the camera `camera_height_m` above it, its optical
// axis `tilt_rad` below the horizon (looking down is positive) and rolled by `roll_rad`
// about the optical axis (positive turns the image's x axis towards its y axis). Without a
// tilt and roll (`camera_height` reference) only the height is known.
struct FloorInCamera {
  double camera_height_m = 0;
  std::optional<double> tilt_rad, roll_rad;  // both or neither
  // Gravity ("down", unit) in camera coordinates; requires tilt and roll.
  Eigen::Vector3d downInCamera() const;
};

enum class ScaleReference {
  kNone,          // size from the model's prior alone (reported as unscaled)
  kFloor,         // the feet stand on the known floor plane
  kCameraHeight,  // the floor's distance from the camera known, its tilt estimated
  kPersonHeight,  // the person's stature known
};
const char* scaleReferenceName(ScaleReference reference);  // "none", "floor", ...
std::optional<ScaleReference> scaleReferenceFromName(const std::string& name);

struct FitImage {
  std::filesystem::path image_file;  // for messages and reports
  cv::Mat image;                     // CV_8UC3, BGR
  cv::Mat mask;                      // CV_8UC1, 255 = person; empty: segment automatically
  cv::Mat valid_region;              // CV_8UC1, 255 = silhouette known; empty: everywhere
  std::vector<ImageMarker> markers;  // at most one per marker name
  std::optional<Eigen::Matrix3d> K;  // known intrinsics (pixels)
  std::optional<FloorInCamera> floor;
};

struct FitInput {
  std::vector<FitImage> images;  // one person, shared shape
  std::optional<double> person_height_m;
  // The reference the file asks for; absent: the strongest one given (floor, then
  // camera height, then the person's height, else none).
  std::optional<ScaleReference> scale;
  // The reference to use: `scale` if given and possible, else the strongest given.
  // Throws embody::Error when `scale` asks for what the input lacks (naming what).
  ScaleReference resolvedScale() const;
};

// Reads a fit file and the images, masks and valid regions it names (paths relative to
// the file). Throws embody::Error naming the file (and the image, marker or field) for:
// malformed JSON, a missing or unreadable image, a mask or valid region of another size
// than its image, an empty or all-foreground mask, an unknown marker name (the known
// ones are listed), a marker outside its image, a repeated marker, a confidence outside
// (0, 1], bad intrinsics or floor values, an unknown scale reference.
FitInput readFitInput(const std::filesystem::path& file);

// Writes `input` as a fit file that readFitInput reads back: the images, masks and valid
// regions as PNG files beside it (image<i>.png, image<i>_mask.png, image<i>_valid.png).
// Throws embody::Error naming the file it cannot write or the image that fails the checks.
void writeFitInput(const FitInput& input, const std::filesystem::path& file);

// The same checks on an input built in memory (`what` names it in messages).
void checkFitImage(const FitImage& image, const std::string& what);

}  // namespace embody
