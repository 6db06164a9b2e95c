#include "capture/recording.h"

#include <cmath>
#include <fstream>
#include <system_error>

#include "capture/internal.h"
#include "core/error.h"

namespace embody {
namespace {

using capture_internal::UnsupportedRecordingError;
using nlohmann::json;
using nlohmann::ordered_json;

// Every parse error names the file and the field by its path, e.g. frames[3].joints_3d[2].
class Parser {
 public:
  explicit Parser(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void fail(const std::string& field, const std::string& what) const {
    throw Error(file_ + ": field '" + field + "' " + what);
  }

  // A required member of object `obj` (which lives at `path`).
  const json& require(const json& obj, const char* key, const std::string& path) const {
    const json* member = find(obj, key);
    if (!member) fail(join(path, key), "is missing");
    return *member;
  }
  // An optional member; absent and null both mean "not given".
  const json* find(const json& obj, const char* key) const {
    const auto it = obj.find(key);
    return it == obj.end() || it->is_null() ? nullptr : &*it;
  }

  const json& object(const json& j, const std::string& path) const {
    if (!j.is_object()) fail(path, "must be an object");
    return j;
  }
  const json& array(const json& j, const std::string& path) const {
    if (!j.is_array()) fail(path, "must be an array");
    return j;
  }
  double number(const json& j, const std::string& path) const {
    if (!j.is_number()) fail(path, "must be a number");
    return j.get<double>();
  }
  double positive(const json& j, const std::string& path) const {
    const double value = number(j, path);
    if (!(value > 0)) fail(path, "must be positive");
    return value;
  }
  int64_t integer(const json& j, const std::string& path) const {
    if (j.is_number_unsigned()) {
      if (j.get<uint64_t>() > static_cast<uint64_t>(INT64_MAX)) fail(path, "is too large");
      return static_cast<int64_t>(j.get<uint64_t>());
    }
    if (!j.is_number_integer()) fail(path, "must be an integer");
    return j.get<int64_t>();
  }
  std::string string(const json& j, const std::string& path) const {
    if (!j.is_string()) fail(path, "must be a string");
    return j.get<std::string>();
  }
  // A path relative to the sidecar.
  std::string relativePath(const json& j, const std::string& path) const {
    std::string value = string(j, path);
    if (value.empty()) fail(path, "must not be empty");
    if (std::filesystem::path(value).is_absolute())
      fail(path, "must be relative to the sidecar, not absolute (\"" + value + "\")");
    return value;
  }
  std::vector<std::string> strings(const json& j, const std::string& path) const {
    array(j, path);
    std::vector<std::string> out;
    for (size_t i = 0; i < j.size(); ++i) out.push_back(string(j[i], index(path, i)));
    return out;
  }

  template <int N>
  Eigen::Matrix<double, N, 1> vector(const json& j, const std::string& path) const {
    if (!j.is_array() || j.size() != N || !allNumbers(j))
      fail(path, "must be an array of " + std::to_string(N) + " numbers");
    Eigen::Matrix<double, N, 1> v;
    for (int i = 0; i < N; ++i) v[i] = j[i].get<double>();
    return v;
  }
  template <int R, int C>
  Eigen::Matrix<double, R, C> matrix(const json& j, const std::string& path) const {
    const std::string shape = std::to_string(R) + "x" + std::to_string(C);
    bool ok = j.is_array() && j.size() == R;
    for (size_t r = 0; ok && r < j.size(); ++r)
      ok = j[r].is_array() && j[r].size() == C && allNumbers(j[r]);
    if (!ok) fail(path, "must be a " + shape + " matrix as an array of rows of numbers");
    Eigen::Matrix<double, R, C> m;
    for (int r = 0; r < R; ++r)
      for (int c = 0; c < C; ++c) m(r, c) = j[r][c].get<double>();
    return m;
  }
  Eigen::Isometry3d rigid(const json& j, const std::string& path) const {
    const Eigen::Matrix<double, 3, 4> m = matrix<3, 4>(j, path);
    const Eigen::Matrix3d r = m.leftCols<3>();
    // Loose enough for rotations written in float precision.
    if ((r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-5 ||
        r.determinant() < 0)
      fail(path, "must be rigid: its left 3x3 block is not a rotation");
    Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
    t.matrix().topRows<3>() = m;
    return t;
  }

  static std::string join(const std::string& path, const char* key) {
    return path.empty() ? std::string(key) : path + "." + key;
  }
  static std::string index(const std::string& path, size_t i) {
    return path + "[" + std::to_string(i) + "]";
  }

 private:
  static bool allNumbers(const json& j) {
    for (const json& e : j)
      if (!e.is_number()) return false;
    return true;
  }

  std::string file_;
};

RecordingCamera parseCamera(const Parser& p, const json& j) {
  const std::string path = "camera";
  p.object(j, path);
  RecordingCamera camera;
  camera.K = p.matrix<3, 3>(p.require(j, "K", path), "camera.K");
  if (camera.K.row(2) != Eigen::RowVector3d(0, 0, 1))
    p.fail("camera.K", "must have last row [0, 0, 1]");
  if (!(camera.K(0, 0) > 0 && camera.K(1, 1) > 0))
    p.fail("camera.K", "must have positive focal lengths K[0][0], K[1][1]");
  if (const json* d = p.find(j, "distortion")) {
    p.array(*d, "camera.distortion");
    for (size_t i = 0; i < d->size(); ++i)
      camera.distortion.push_back(p.number((*d)[i], Parser::index("camera.distortion", i)));
    const size_t n = camera.distortion.size();
    if (n != 0 && n != 4 && n != 5 && n != 8 && n != 12 && n != 14)
      p.fail("camera.distortion",
             "must have 0, 4, 5, 8, 12 or 14 coefficients (OpenCV's), not " + std::to_string(n));
  }
  camera.cam_from_floor = p.rigid(p.require(j, "cam_from_floor", path), "camera.cam_from_floor");
  return camera;
}

SubjectTruth parseSubject(const Parser& p, const json& j) {
  const std::string path = "subject";
  p.object(j, path);
  SubjectTruth subject;
  if (const json* params = p.find(j, "parameters"))
    subject.parameters = p.object(*params, "subject.parameters");
  if (const json* m = p.find(j, "measurements")) {
    const std::string mpath = "subject.measurements";
    p.object(*m, mpath);
    const auto read = [&](const char* key, std::optional<double>& out) {
      if (const json* v = p.find(*m, key)) out = p.positive(*v, Parser::join(mpath, key));
    };
    SubjectMeasurements& bm = subject.measurements;
    read("height_m", bm.height_m);
    read("weight_kg", bm.weight_kg);
    read("chest_girth_m", bm.chest_girth_m);
    read("waist_girth_m", bm.waist_girth_m);
    read("hip_girth_m", bm.hip_girth_m);
  }
  if (const json* c = p.find(j, "clothes")) subject.clothes = p.strings(*c, "subject.clothes");
  if (const json* r = p.find(j, "rest_mesh"))
    subject.rest_mesh = p.relativePath(*r, "subject.rest_mesh");
  return subject;
}

FrameTruth parseFrame(const Parser& p, const json& j, size_t i, size_t joint_count) {
  const std::string path = Parser::index("frames", i);
  p.object(j, path);
  FrameTruth frame;
  frame.index = p.integer(p.require(j, "index", path), path + ".index");
  if (frame.index != static_cast<int64_t>(i))
    p.fail(path + ".index",
           "is " + std::to_string(frame.index) + ", must equal its position " + std::to_string(i));
  frame.time_s = p.number(p.require(j, "time_s", path), path + ".time_s");
  if (const json* c = p.find(j, "cam_from_floor"))
    frame.cam_from_floor = p.rigid(*c, path + ".cam_from_floor");
  if (const json* r = p.find(j, "root_position_m"))
    frame.root_position_m = p.vector<3>(*r, path + ".root_position_m");
  if (const json* pose = p.find(j, "pose")) {
    p.object(*pose, path + ".pose");
    for (const auto& [bone, value] : pose->items()) {
      const std::string qpath = path + ".pose." + bone;
      const Eigen::Vector4d xyzw = p.vector<4>(value, qpath);
      if (std::abs(xyzw.norm() - 1) > 1e-3) p.fail(qpath, "must be a unit quaternion [x, y, z, w]");
      frame.pose.emplace(bone, Eigen::Quaterniond(xyzw[3], xyzw[0], xyzw[1], xyzw[2]));
    }
  }
  const auto joints = [&](const char* key, auto& out) {
    const json* js = p.find(j, key);
    if (!js) return;
    const std::string jpath = Parser::join(path, key);
    p.array(*js, jpath);
    if (js->size() != joint_count)
      p.fail(jpath, "has " + std::to_string(js->size()) + " entries, but joint_names has " +
                        std::to_string(joint_count));
    using Vec = typename std::decay_t<decltype(out)>::value_type;
    for (size_t k = 0; k < js->size(); ++k)
      out.push_back(p.vector<Vec::RowsAtCompileTime>((*js)[k], Parser::index(jpath, k)));
  };
  joints("joints_3d", frame.joints_3d);
  joints("joints_2d", frame.joints_2d);
  return frame;
}

Recording parseRecording(const json& j, const std::string& file) {
  const Parser p(file);
  if (!j.is_object()) throw Error(file + ": not an embody recording (not a JSON object)");
  const json* format = p.find(j, "format");
  if (!format)
    throw Error(file + ": not an embody recording: field 'format' is missing (expected \"" +
                kRecordingFormat + "\")");
  if (p.string(*format, "format") != kRecordingFormat)
    p.fail("format",
           "is \"" + format->get<std::string>() + "\", expected \"" + kRecordingFormat + "\"");
  const int64_t version = p.integer(p.require(j, "version", ""), "version");
  if (version != kRecordingVersion)
    throw UnsupportedRecordingError(file + ": field 'version' is " + std::to_string(version) +
                                    "; this build reads version " +
                                    std::to_string(kRecordingVersion) + " only");
  const std::string units = p.string(p.require(j, "units", ""), "units");
  if (units != "metres") p.fail("units", "is \"" + units + "\", must be \"metres\"");

  Recording rec;
  rec.video = p.relativePath(p.require(j, "video", ""), "video");
  if (capture_internal::isFramePattern(rec.video)) {
    const std::string why = capture_internal::checkFramePattern(rec.video);
    if (!why.empty()) p.fail("video", why);
  }
  if (const json* mask = p.find(j, "mask_video")) {
    rec.mask_video = p.relativePath(*mask, "mask_video");
    if (capture_internal::isFramePattern(rec.mask_video)) {
      const std::string why = capture_internal::checkFramePattern(rec.mask_video);
      if (!why.empty()) p.fail("mask_video", why);
    }
  }
  rec.fps = p.positive(p.require(j, "fps", ""), "fps");
  const auto dimension = [&](const char* key) {
    const int64_t value = p.integer(p.require(j, key, ""), key);
    if (value <= 0 || value > 1 << 16) p.fail(key, "must be between 1 and 65536 pixels");
    return static_cast<int>(value);
  };
  rec.width = dimension("width");
  rec.height = dimension("height");
  rec.frame_count = p.integer(p.require(j, "frame_count", ""), "frame_count");
  if (rec.frame_count < 0) p.fail("frame_count", "must not be negative");
  if (const json* g = p.find(j, "generator")) rec.generator = p.string(*g, "generator");

  rec.camera = parseCamera(p, p.require(j, "camera", ""));
  if (const json* s = p.find(j, "subject")) rec.subject = parseSubject(p, *s);
  if (const json* names = p.find(j, "joint_names"))
    rec.joint_names = p.strings(*names, "joint_names");

  const json& frames = p.array(p.require(j, "frames", ""), "frames");
  if (static_cast<int64_t>(frames.size()) != rec.frame_count)
    p.fail("frames", "has " + std::to_string(frames.size()) + " entries, but frame_count is " +
                         std::to_string(rec.frame_count));
  rec.frames.reserve(frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    rec.frames.push_back(parseFrame(p, frames[i], i, rec.joint_names.size()));
    if (i > 0 && rec.frames[i].time_s < rec.frames[i - 1].time_s)
      p.fail(Parser::index("frames", i) + ".time_s", "goes backwards in time");
  }
  return rec;
}

// ---- writing ----

ordered_json toJson(const Eigen::MatrixXd& m) {
  ordered_json rows = ordered_json::array();
  for (int r = 0; r < m.rows(); ++r) {
    ordered_json row = ordered_json::array();
    for (int c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(std::move(row));
  }
  return rows;
}
ordered_json toJson(const Eigen::Isometry3d& t) {
  return toJson(Eigen::MatrixXd(t.matrix().topRows<3>()));
}
template <int N>
ordered_json toJson(const Eigen::Matrix<double, N, 1>& v) {
  ordered_json out = ordered_json::array();
  for (int i = 0; i < N; ++i) out.push_back(v[i]);
  return out;
}

ordered_json frameJson(const FrameTruth& f) {
  ordered_json j;
  j["index"] = f.index;
  j["time_s"] = f.time_s;
  if (f.cam_from_floor) j["cam_from_floor"] = toJson(*f.cam_from_floor);
  if (f.root_position_m) j["root_position_m"] = toJson(*f.root_position_m);
  if (!f.pose.empty()) {
    ordered_json pose = ordered_json::object();
    for (const auto& [bone, q] : f.pose) pose[bone] = {q.x(), q.y(), q.z(), q.w()};
    j["pose"] = std::move(pose);
  }
  if (!f.joints_3d.empty()) {
    ordered_json joints = ordered_json::array();
    for (const Eigen::Vector3d& p : f.joints_3d) joints.push_back(toJson(p));
    j["joints_3d"] = std::move(joints);
  }
  if (!f.joints_2d.empty()) {
    ordered_json joints = ordered_json::array();
    for (const Eigen::Vector2d& p : f.joints_2d) joints.push_back(toJson(p));
    j["joints_2d"] = std::move(joints);
  }
  return j;
}

// Everything but the frames, in the order the documentation lists the fields.
ordered_json headerJson(const Recording& r) {
  ordered_json j;
  j["format"] = kRecordingFormat;
  j["version"] = kRecordingVersion;
  if (!r.generator.empty()) j["generator"] = r.generator;
  j["units"] = "metres";
  j["video"] = r.video;
  if (!r.mask_video.empty()) j["mask_video"] = r.mask_video;
  j["fps"] = r.fps;
  j["width"] = r.width;
  j["height"] = r.height;
  j["frame_count"] = r.frame_count;
  ordered_json camera;
  camera["K"] = toJson(Eigen::MatrixXd(r.camera.K));
  camera["distortion"] = r.camera.distortion;
  camera["cam_from_floor"] = toJson(r.camera.cam_from_floor);
  j["camera"] = std::move(camera);
  if (r.subject) {
    const SubjectTruth& s = *r.subject;
    ordered_json subject;
    subject["parameters"] = ordered_json(s.parameters);
    ordered_json m = ordered_json::object();
    const auto put = [&](const char* key, const std::optional<double>& v) {
      if (v) m[key] = *v;
    };
    put("height_m", s.measurements.height_m);
    put("weight_kg", s.measurements.weight_kg);
    put("chest_girth_m", s.measurements.chest_girth_m);
    put("waist_girth_m", s.measurements.waist_girth_m);
    put("hip_girth_m", s.measurements.hip_girth_m);
    subject["measurements"] = std::move(m);
    subject["clothes"] = s.clothes;
    if (!s.rest_mesh.empty()) subject["rest_mesh"] = s.rest_mesh;
    j["subject"] = std::move(subject);
  }
  j["joint_names"] = r.joint_names;
  return j;
}

// The header pretty-printed, then one compact line per frame: readable and diffable
// without a line per number.
std::string recordingText(const Recording& r) {
  std::string text = headerJson(r).dump(2);
  text.resize(text.size() - 2);  // drop the closing "\n}"
  text += ",\n  \"frames\": [";
  for (size_t i = 0; i < r.frames.size(); ++i) {
    text += i == 0 ? "\n    " : ",\n    ";
    text += frameJson(r.frames[i]).dump();
  }
  text += r.frames.empty() ? "]\n}\n" : "\n  ]\n}\n";
  return text;
}

}  // namespace

std::filesystem::path Recording::resolve(const std::string& relative) const {
  return sidecar.parent_path() / std::filesystem::path(relative);
}

Recording readRecording(const std::filesystem::path& sidecar) {
  const std::string file = sidecar.string();
  std::ifstream in(sidecar, std::ios::binary);
  if (!in) {
    if (!std::filesystem::exists(sidecar)) throw Error(file + ": recording sidecar not found");
    throw Error(file + ": cannot open the recording sidecar");
  }
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    throw Error(file + ": not valid JSON: " + e.what());
  }
  Recording rec = parseRecording(j, file);
  rec.sidecar = sidecar;
  return rec;
}

void writeRecording(const Recording& recording, const std::filesystem::path& sidecar) {
  const std::string text = recordingText(recording);
  // Refuse to write what readRecording would reject (NaN becomes null, sizes disagree...).
  parseRecording(json::parse(text), "writeRecording(" + sidecar.string() + ")");

  std::filesystem::path tmp = sidecar;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(sidecar.string() + ": cannot create " + tmp.string());
    out << text;
    out.flush();
    if (!out) throw Error(sidecar.string() + ": write failed (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, sidecar, ec);
  if (ec) throw Error(sidecar.string() + ": cannot rename " + tmp.string() + ": " + ec.message());
}

PinholeCamera cameraAt(const Recording& recording, int64_t frame) {
  if (frame < 0 || frame >= static_cast<int64_t>(recording.frames.size()))
    throw Error("cameraAt: frame " + std::to_string(frame) + " is out of range (recording has " +
                std::to_string(recording.frames.size()) + " frames)");
  PinholeCamera camera;
  camera.width = recording.width;
  camera.height = recording.height;
  camera.K = recording.camera.K;
  const auto& moving = recording.frames[frame].cam_from_floor;
  camera.cam_from_world = moving ? *moving : recording.camera.cam_from_floor;
  return camera;
}

}  // namespace embody
