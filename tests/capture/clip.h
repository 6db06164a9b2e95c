// A small synthetic clip for the capture tests: two discs moving over a blurred-noise
// background (texture gives a lossy codec something realistic to do), the first disc
// being "the person" of the mask, and made-up ground truth with awkward doubles so
// that a lossy round trip would show.
#pragma once

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "capture/recording.h"
#include "capture/recording_writer.h"
#include "core/camera.h"

namespace embody::testing {

struct ClipSpec {
  int width = 160;
  int height = 120;
  int frames = 30;
  double fps = 30;
};

inline cv::Mat clipBackground(const ClipSpec& spec) {
  cv::Mat background(spec.height, spec.width, CV_8UC3);
  cv::RNG rng(7);
  rng.fill(background, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(background, background, cv::Size(0, 0), 2.5);
  return background;
}

inline cv::Point personCentre(const ClipSpec& spec, int i) {
  return {spec.width / 4 + i * spec.width / (2 * spec.frames), spec.height / 2};
}

inline cv::Mat clipImage(const ClipSpec& spec, int i) {
  cv::Mat image = clipBackground(spec);
  cv::circle(image, personCentre(spec, i), spec.height / 5, cv::Scalar(40, 200, 90), cv::FILLED);
  cv::circle(image, {spec.width - 20 - i, spec.height / 4}, spec.height / 8,
             cv::Scalar(230, 30, 30), cv::FILLED);
  return image;
}

inline cv::Mat clipMask(const ClipSpec& spec, int i) {
  cv::Mat mask = cv::Mat::zeros(spec.height, spec.width, CV_8UC1);
  cv::circle(mask, personCentre(spec, i), spec.height / 5, cv::Scalar(255), cv::FILLED);
  return mask;
}

inline PinholeCamera clipCamera(const ClipSpec& spec) {
  PinholeCamera camera = PinholeCamera::fromFocal(spec.width, spec.height, 1.1 * spec.width);
  camera.lookAt({0.3, 1.45, -3.2}, {0, 1.0, 0});
  return camera;
}

// Everything but the frames, with every optional field filled in.
inline Recording clipHeader(const ClipSpec& spec) {
  Recording header;
  header.fps = spec.fps;
  header.width = spec.width;
  header.height = spec.height;
  header.generator = "embody capture tests";
  const PinholeCamera camera = clipCamera(spec);
  header.camera.K = camera.K;
  header.camera.distortion = {-0.1, 0.01, 1e-4, -2e-4, 0.001};
  header.camera.cam_from_floor = camera.cam_from_world;
  SubjectTruth subject;
  subject.parameters = {{"macrodetails/Gender", 0.3},
                        {"macrodetails/Age", 0.5},
                        {"skeleton", "default"},
                        {"modifiers", {{"torso/scale-vert", -0.125}}}};
  subject.measurements.height_m = 1.7234;
  subject.measurements.weight_kg = 64.5;
  subject.measurements.chest_girth_m = 0.93;
  subject.measurements.waist_girth_m = 0.781;
  subject.measurements.hip_girth_m = 1.0 / 3.0 + 0.6;
  subject.clothes = {"female_casualsuit01", "shoes02"};
  header.subject = subject;
  header.joint_names = {"head", "pelvis", "left_wrist"};
  return header;
}

inline FrameTruth clipTruth(const ClipSpec& spec, int i) {
  FrameTruth truth;
  truth.time_s = i / spec.fps + (i % 3) * 1e-4;  // jitter, as a live camera has
  const double a = 0.1 * i + 1.0 / 7.0;
  truth.pose["root"] = Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()));
  truth.pose["spine01"] =
      Eigen::Quaterniond(Eigen::AngleAxisd(a / 3, Eigen::Vector3d(1, 2, 3).normalized()));
  truth.root_position_m = Eigen::Vector3d(0.01 * i, 0.97 + 1e-9 * i, std::sqrt(2.0) / 10);
  const PinholeCamera camera = clipCamera(spec);
  for (int j = 0; j < 3; ++j) {
    const Eigen::Vector3d p(0.2 * j - 0.2 + 0.01 * i, 1.7 - 0.5 * j, 0.05 * std::sin(a + j));
    truth.joints_3d.push_back(p);
    truth.joints_2d.push_back(camera.project(p));
  }
  if (i % 10 == 5) {  // a moving camera on some frames
    PinholeCamera moved = camera;
    moved.lookAt({0.3 + 0.01 * i, 1.45, -3.2}, {0, 1.0, 0});
    truth.cam_from_floor = moved.cam_from_world;
  }
  return truth;
}

// Writes the clip with masks and truth; returns the writer's codec choice.
inline std::string writeClip(const std::filesystem::path& sidecar, const ClipSpec& spec,
                             RecordingWriterOptions options = {}) {
  options.masks = true;
  RecordingWriter writer(sidecar, clipHeader(spec), options);
  for (int i = 0; i < spec.frames; ++i)
    writer.append(clipImage(spec, i), clipMask(spec, i), clipTruth(spec, i));
  writer.finish();
  return writer.videoCodec();
}

inline double meanAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  const cv::Scalar m = cv::mean(diff);
  return (m[0] + m[1] + m[2]) / 3;
}

inline void cutFileInHalf(const std::filesystem::path& file) {
  std::filesystem::resize_file(file, std::filesystem::file_size(file) / 2);
}

inline std::string readText(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

inline void writeText(const std::filesystem::path& file, const std::string& text) {
  std::ofstream(file, std::ios::binary | std::ios::trunc) << text;
}

}  // namespace embody::testing
