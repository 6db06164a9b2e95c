#include "tracker/fit_input.h"

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/error.h"

namespace embody {
namespace {

using nlohmann::json;

std::string knownMarkerNames() {
  std::string names;
  for (int i = 0; i < kMarkerCount; ++i) {
    names += (i ? ", " : "") + std::string(markerName(static_cast<Marker>(i)));
  }
  return names;
}

double finiteNumber(const json& value, const std::string& what) {
  if (!value.is_number()) throw Error(what + " must be a number");
  const double number = value.get<double>();
  if (!std::isfinite(number)) throw Error(what + " must be finite");
  return number;
}

const json& field(const json& object, const char* name, const std::string& what) {
  const auto it = object.find(name);
  if (it == object.end()) throw Error(what + ": missing field \"" + name + "\"");
  return *it;
}

cv::Mat readImageFile(const std::filesystem::path& file, int flags, const std::string& what) {
  if (!std::filesystem::is_regular_file(file)) {
    throw Error(what + ": " + file.string() + " does not exist");
  }
  cv::Mat image = cv::imread(file.string(), flags);
  if (image.empty()) throw Error(what + ": " + file.string() + " is not a readable image");
  return image;
}

// Nonzero -> 255, so masks saved as 0/1 or 0/255 read the same.
cv::Mat readBinaryMask(const std::filesystem::path& file, const std::string& what) {
  cv::Mat mask = readImageFile(file, cv::IMREAD_GRAYSCALE, what);
  cv::Mat binary;
  cv::compare(mask, 0, binary, cv::CMP_GT);
  return binary;
}

ImageMarker parseMarker(const std::string& name, const json& value, const std::string& what) {
  const std::optional<Marker> marker = markerFromName(name);
  if (!marker) {
    throw Error(what + ": unknown marker \"" + name + "\" (known: " + knownMarkerNames() + ")");
  }
  const std::string where = what + ": marker " + name;
  ImageMarker out;
  out.marker = *marker;
  if (value.is_array()) {  // [x, y] or [x, y, confidence]
    if (value.size() != 2 && value.size() != 3) {
      throw Error(where + " must be [x, y] or [x, y, confidence]");
    }
    out.pixel = {finiteNumber(value[0], where + " x"), finiteNumber(value[1], where + " y")};
    if (value.size() == 3) out.confidence = finiteNumber(value[2], where + " confidence");
  } else if (value.is_object()) {  // {"x": .., "y": .., "confidence": ..}
    out.pixel = {finiteNumber(field(value, "x", where), where + " x"),
                 finiteNumber(field(value, "y", where), where + " y")};
    if (value.contains("confidence")) {
      out.confidence = finiteNumber(value["confidence"], where + " confidence");
    }
  } else {
    throw Error(where + " must be [x, y], [x, y, confidence] or {\"x\", \"y\", \"confidence\"}");
  }
  return out;
}

Eigen::Matrix3d parseIntrinsics(const json& value, const std::string& what) {
  const std::string where = what + ": intrinsics";
  if (!value.is_object()) throw Error(where + " must be an object {fx, fy, cx, cy}");
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  K(0, 0) = finiteNumber(field(value, "fx", where), where + " fx");
  K(1, 1) = finiteNumber(field(value, "fy", where), where + " fy");
  K(0, 2) = finiteNumber(field(value, "cx", where), where + " cx");
  K(1, 2) = finiteNumber(field(value, "cy", where), where + " cy");
  if (value.contains("skew")) K(0, 1) = finiteNumber(value["skew"], where + " skew");
  return K;
}

FloorInCamera parseFloor(const json& value, const std::string& what) {
  const std::string where = what + ": floor";
  if (!value.is_object()) {
    throw Error(where + " must be an object {camera_height_m[, tilt_deg, roll_deg]}");
  }
  FloorInCamera floor;
  floor.camera_height_m =
      finiteNumber(field(value, "camera_height_m", where), where + " camera_height_m");
  const bool tilt = value.contains("tilt_deg"), roll = value.contains("roll_deg");
  if (tilt != roll) throw Error(where + ": give both tilt_deg and roll_deg, or neither");
  if (tilt) {
    constexpr double kRadPerDeg = M_PI / 180.0;
    floor.tilt_rad = kRadPerDeg * finiteNumber(value["tilt_deg"], where + " tilt_deg");
    floor.roll_rad = kRadPerDeg * finiteNumber(value["roll_deg"], where + " roll_deg");
  }
  return floor;
}

FitImage parseImage(const json& entry, const std::filesystem::path& folder,
                    const std::string& what) {
  if (!entry.is_object()) throw Error(what + " must be an object");
  FitImage image;
  const json& image_name = field(entry, "image", what);
  if (!image_name.is_string()) throw Error(what + ": \"image\" must be a file name");
  image.image_file = folder / image_name.get<std::string>();
  image.image = readImageFile(image.image_file, cv::IMREAD_COLOR, what);
  for (const char* name : {"mask", "valid_region"}) {
    if (!entry.contains(name)) continue;
    if (!entry[name].is_string()) throw Error(what + ": \"" + name + "\" must be a file name");
    cv::Mat& target = std::string(name) == "mask" ? image.mask : image.valid_region;
    target = readBinaryMask(folder / entry[name].get<std::string>(), what + " " + name);
  }
  if (entry.contains("markers")) {
    const json& markers = entry["markers"];
    if (!markers.is_object()) throw Error(what + ": \"markers\" must be an object of name: [x, y]");
    for (const auto& [name, value] : markers.items()) {
      image.markers.push_back(parseMarker(name, value, what));
    }
  }
  if (entry.contains("intrinsics")) image.K = parseIntrinsics(entry["intrinsics"], what);
  if (entry.contains("floor")) image.floor = parseFloor(entry["floor"], what);
  return image;
}

void checkMask(const cv::Mat& mask, const FitImage& image, const std::string& what,
               const char* which) {
  if (mask.empty()) return;
  if (mask.type() != CV_8UC1) throw Error(what + ": the " + which + " must be CV_8UC1");
  if (mask.size() != image.image.size()) {
    std::ostringstream message;
    message << what << ": the " << which << " is " << mask.cols << "x" << mask.rows
            << " but the image is " << image.image.cols << "x" << image.image.rows;
    throw Error(message.str());
  }
  const int foreground = cv::countNonZero(mask);
  if (foreground == 0) throw Error(what + ": the " + which + " is empty (no foreground pixel)");
  if (std::string(which) == "mask" && foreground == static_cast<int>(mask.total())) {
    throw Error(what + ": the mask is all foreground (no background pixel to fit a silhouette to)");
  }
}

}  // namespace

Eigen::Vector3d FloorInCamera::downInCamera() const {
  if (!tilt_rad || !roll_rad) throw Error("FloorInCamera: no tilt and roll (camera height only)");
  // Level camera: down is +y. Tilting the optical axis down brings down towards +z;
  // rolling turns the image's x axis towards y (down), so down gains a +x component.
  const Eigen::Vector3d level(0.0, std::cos(*tilt_rad), std::sin(*tilt_rad));
  return Eigen::AngleAxisd(-*roll_rad, Eigen::Vector3d::UnitZ()) * level;
}

const char* scaleReferenceName(ScaleReference reference) {
  switch (reference) {
    case ScaleReference::kNone:
      return "none";
    case ScaleReference::kFloor:
      return "floor";
    case ScaleReference::kCameraHeight:
      return "camera_height";
    case ScaleReference::kPersonHeight:
      return "person_height";
  }
  return "?";
}

std::optional<ScaleReference> scaleReferenceFromName(const std::string& name) {
  for (ScaleReference r : {ScaleReference::kNone, ScaleReference::kFloor,
                           ScaleReference::kCameraHeight, ScaleReference::kPersonHeight}) {
    if (name == scaleReferenceName(r)) return r;
  }
  return std::nullopt;
}

ScaleReference FitInput::resolvedScale() const {
  bool floor = !images.empty(), height = !images.empty();
  for (const FitImage& image : images) {
    floor = floor && image.floor && image.floor->tilt_rad;
    height = height && image.floor;
  }
  if (!scale) {
    if (floor) return ScaleReference::kFloor;
    if (height) return ScaleReference::kCameraHeight;
    if (person_height_m) return ScaleReference::kPersonHeight;
    return ScaleReference::kNone;
  }
  const bool possible = *scale == ScaleReference::kNone ||
                        (*scale == ScaleReference::kFloor && floor) ||
                        (*scale == ScaleReference::kCameraHeight && height) ||
                        (*scale == ScaleReference::kPersonHeight && person_height_m);
  if (!possible) {
    const char* needs =
        *scale == ScaleReference::kPersonHeight
            ? "person_height_m"
            : (*scale == ScaleReference::kFloor
                   ? "a floor with camera_height_m, tilt_deg and roll_deg in every image"
                   : "a floor with camera_height_m in every image");
    throw Error(std::string("scale reference \"") + scaleReferenceName(*scale) + "\" needs " +
                needs);
  }
  return *scale;
}

void checkFitImage(const FitImage& image, const std::string& what) {
  if (image.image.empty()) throw Error(what + ": no image");
  if (image.image.type() != CV_8UC3) throw Error(what + ": the image must be CV_8UC3 (BGR)");
  checkMask(image.mask, image, what, "mask");
  checkMask(image.valid_region, image, what, "valid region");
  std::vector<bool> seen(kMarkerCount, false);
  for (const ImageMarker& m : image.markers) {
    const std::string name(markerName(m.marker));
    if (seen[static_cast<int>(m.marker)]) throw Error(what + ": marker " + name + " given twice");
    seen[static_cast<int>(m.marker)] = true;
    if (!(m.pixel.x() >= -0.5 && m.pixel.y() >= -0.5 && m.pixel.x() <= image.image.cols - 0.5 &&
          m.pixel.y() <= image.image.rows - 0.5)) {
      std::ostringstream message;
      message << what << ": marker " << name << " at (" << m.pixel.x() << ", " << m.pixel.y()
              << ") is outside the " << image.image.cols << "x" << image.image.rows << " image";
      throw Error(message.str());
    }
    if (!(m.confidence > 0 && m.confidence <= 1)) {
      throw Error(what + ": marker " + name + " has confidence " + std::to_string(m.confidence) +
                  ", outside (0, 1]");
    }
  }
  if (image.K) {
    const Eigen::Matrix3d& K = *image.K;
    if (!(K(0, 0) > 0 && K(1, 1) > 0)) throw Error(what + ": intrinsics fx and fy must be > 0");
  }
  if (image.floor && !(image.floor->camera_height_m > 0)) {
    throw Error(what + ": floor camera_height_m must be > 0");
  }
  if (image.floor && image.floor->tilt_rad &&
      !(std::abs(*image.floor->tilt_rad) < M_PI / 2 && std::abs(*image.floor->roll_rad) < M_PI)) {
    throw Error(what + ": floor tilt_deg must be within (-90, 90) and roll_deg within (-180, 180)");
  }
}

FitInput readFitInput(const std::filesystem::path& file) {
  std::ifstream stream(file);
  if (!stream) throw Error(file.string() + ": cannot open the fit file");
  json document;
  try {
    document = json::parse(stream);
  } catch (const json::exception& e) {
    throw Error(file.string() + ": malformed JSON: " + e.what());
  }
  const std::string prefix = file.string();
  try {
    if (!document.is_object()) throw Error("the top level must be an object");
    const json& images = field(document, "images", "the fit file");
    if (!images.is_array() || images.empty()) throw Error("\"images\" must be a non-empty array");
    FitInput input;
    for (size_t i = 0; i < images.size(); ++i) {
      const std::string what = "image " + std::to_string(i);
      input.images.push_back(parseImage(images[i], file.parent_path(), what));
      checkFitImage(input.images.back(),
                    what + " (" + input.images.back().image_file.string() + ")");
    }
    if (document.contains("person_height_m")) {
      input.person_height_m = finiteNumber(document["person_height_m"], "person_height_m");
      if (!(*input.person_height_m > 0.5 && *input.person_height_m < 2.8)) {
        throw Error("person_height_m must be a stature in metres, within (0.5, 2.8)");
      }
    }
    if (document.contains("scale")) {
      const json& scale = document["scale"];
      input.scale =
          scale.is_string() ? scaleReferenceFromName(scale.get<std::string>()) : std::nullopt;
      if (!input.scale) {
        throw Error(
            "\"scale\" must be one of \"floor\", \"camera_height\", \"person_height\", \"none\"");
      }
    }
    input.resolvedScale();  // a reference the input cannot serve is an error now
    return input;
  } catch (const Error& e) {
    throw Error(prefix + ": " + e.what());
  }
}

}  // namespace embody

namespace embody {

void writeFitInput(const FitInput& input, const std::filesystem::path& file) {
  const std::filesystem::path dir = file.parent_path().empty() ? "." : file.parent_path();
  std::filesystem::create_directories(dir);
  auto writePng = [&](const cv::Mat& image, const std::string& name) {
    if (!cv::imwrite((dir / name).string(), image)) {
      throw Error(file.string() + ": cannot write " + (dir / name).string());
    }
    return name;
  };
  json document;
  for (size_t i = 0; i < input.images.size(); ++i) {
    const FitImage& image = input.images[i];
    checkFitImage(image, file.string() + ": image " + std::to_string(i));
    const std::string stem = "image" + std::to_string(i);
    json j;
    j["image"] = writePng(image.image, stem + ".png");
    if (!image.mask.empty()) j["mask"] = writePng(image.mask, stem + "_mask.png");
    if (!image.valid_region.empty()) {
      j["valid_region"] = writePng(image.valid_region, stem + "_valid.png");
    }
    j["markers"] = json::object();
    for (const ImageMarker& m : image.markers) {
      j["markers"][std::string(markerName(m.marker))] = {m.pixel.x(), m.pixel.y(), m.confidence};
    }
    if (image.K) {
      const Eigen::Matrix3d& K = *image.K;
      j["intrinsics"] = {
          {"fx", K(0, 0)}, {"fy", K(1, 1)}, {"cx", K(0, 2)}, {"cy", K(1, 2)}, {"skew", K(0, 1)}};
    }
    if (image.floor) {
      j["floor"]["camera_height_m"] = image.floor->camera_height_m;
      if (image.floor->tilt_rad) {
        j["floor"]["tilt_deg"] = *image.floor->tilt_rad * 180.0 / M_PI;
        j["floor"]["roll_deg"] = *image.floor->roll_rad * 180.0 / M_PI;
      }
    }
    document["images"].push_back(j);
  }
  if (input.person_height_m) document["person_height_m"] = *input.person_height_m;
  if (input.scale) document["scale"] = scaleReferenceName(*input.scale);
  std::ofstream out(file);
  out << document.dump(2) << '\n';
  if (!out) throw Error(file.string() + ": cannot write the fit file");
}

}  // namespace embody
