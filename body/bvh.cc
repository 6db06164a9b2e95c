#include "body/bvh.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <string_view>
#include <tuple>

#include "core/error.h"

namespace embody {
namespace {

// ---------------------------------------------------------------------------------------
// Reading

// A cursor over the text: whitespace-separated tokens (braces are tokens of their own)
// that remember their line, and whole lines for the MOTION data.
class Cursor {
 public:
  Cursor(const std::string& text, const std::string& source) : source_(source) {
    size_t start = 0;
    while (start <= text.size()) {
      size_t end = text.find('\n', start);
      if (end == std::string::npos) end = text.size();
      std::string_view line(text.data() + start, end - start);
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      lines_.push_back(line);
      if (end == text.size()) break;
      start = end + 1;
    }
  }

  [[noreturn]] void fail(int line, const std::string& message) const {
    throw Error(source_ + ":" + std::to_string(line) + ": " + message);
  }
  [[noreturn]] void fail(const std::string& message) { fail(lineNumber(), message); }

  // 1-based line of the next token (or of the end of the file).
  int lineNumber() {
    skipSpace();
    return std::min(line_, static_cast<int>(lines_.size()) - 1) + 1;
  }
  bool atEnd() {
    skipSpace();
    return line_ >= static_cast<int>(lines_.size());
  }
  std::string_view peek() {
    skipSpace();
    if (line_ >= static_cast<int>(lines_.size())) return {};
    const std::string_view line = lines_[line_];
    if (line[pos_] == '{' || line[pos_] == '}') return line.substr(pos_, 1);
    size_t end = pos_;
    while (end < line.size() && !isSpace(line[end]) && line[end] != '{' && line[end] != '}') ++end;
    return line.substr(pos_, end - pos_);
  }
  // The next token; `what` says what was expected, for the end-of-file message.
  std::string_view next(const char* what) {
    const std::string_view token = peek();
    if (token.empty()) fail(std::string("unexpected end of file, expected ") + what);
    pos_ += token.size();
    return token;
  }
  void expect(std::string_view word) {
    const int line = lineNumber();
    const std::string_view token = next(std::string(word).c_str());
    if (token != word) {
      fail(line, "expected '" + std::string(word) + "', found '" + std::string(token) + "'");
    }
  }
  // True when the next token is on the current token's line.
  bool sameLine(int line) { return !atEnd() && lineNumber() == line; }

  double number(const char* what) {
    const int line = lineNumber();
    return parseNumber(next(what), line, what);
  }
  int integer(const char* what) {
    const int line = lineNumber();
    const double value = number(what);
    if (value != std::floor(value) || value < 0 || value > 1e9) {
      fail(line, std::string(what) + " must be a non-negative integer");
    }
    return static_cast<int>(value);
  }

  double parseNumber(std::string_view token, int line, const char* what) const {
    std::string_view digits = token;
    if (!digits.empty() && digits.front() == '+') digits.remove_prefix(1);
    double value = 0;
    const auto [end, error] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
    if (error != std::errc() || end != digits.data() + digits.size() || digits.empty() ||
        !std::isfinite(value)) {
      fail(line, "'" + std::string(token) + "' is not a number (" + what + ")");
    }
    return value;
  }

  // Moves to the start of the line after the current token's line.
  void nextLine() {
    ++line_;
    pos_ = 0;
  }
  int currentLine() const { return line_; }
  int lineCount() const { return static_cast<int>(lines_.size()); }
  std::string_view line(int i) const { return lines_[i]; }

 private:
  static bool isSpace(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v';
  }
  void skipSpace() {
    while (line_ < static_cast<int>(lines_.size())) {
      const std::string_view line = lines_[line_];
      while (pos_ < line.size() && isSpace(line[pos_])) ++pos_;
      if (pos_ < line.size()) return;
      ++line_;
      pos_ = 0;
    }
  }

  std::string source_;
  std::vector<std::string_view> lines_;
  int line_ = 0;
  size_t pos_ = 0;
};

bool channelFromName(std::string_view name, BvhChannel& channel) {
  static const std::pair<const char*, BvhChannel> names[] = {
      {"Xposition", BvhChannel::Xposition}, {"Yposition", BvhChannel::Yposition},
      {"Zposition", BvhChannel::Zposition}, {"Xrotation", BvhChannel::Xrotation},
      {"Yrotation", BvhChannel::Yrotation}, {"Zrotation", BvhChannel::Zrotation}};
  for (const auto& [text, value] : names) {
    if (name.size() == std::strlen(text)) {
      bool equal = true;
      for (size_t i = 0; i < name.size(); ++i) {
        if (std::tolower(static_cast<unsigned char>(name[i])) !=
            std::tolower(static_cast<unsigned char>(text[i]))) {
          equal = false;
        }
      }
      if (equal) {
        channel = value;
        return true;
      }
    }
  }
  return false;
}

Eigen::Vector3d readOffset(Cursor& in) {
  Eigen::Vector3d offset;
  for (int c = 0; c < 3; ++c) offset[c] = in.number("OFFSET value");
  return offset;
}

// Parses "name { OFFSET .. CHANNELS .. (JOINT ..)* (End Site {..})? }" after ROOT/JOINT.
void parseJoint(Cursor& in, int parent, BvhClip& clip, int& channel_count) {
  const int line = in.lineNumber();
  std::string name(in.next("a joint name"));
  while (in.sameLine(line) && in.peek() != "{") {
    name += ' ';
    name += in.next("{");
  }
  if (name == "{" || name == "}") in.fail(line, "joint without a name");
  const int index = static_cast<int>(clip.joints.size());
  clip.joints.push_back(BvhJoint{});
  clip.joints[index].name = name;
  clip.joints[index].parent = parent;
  clip.joints[index].first_channel = channel_count;
  in.expect("{");
  bool have_offset = false;
  while (true) {
    const int token_line = in.lineNumber();
    const std::string what = "'}' closing joint '" + name + "'";
    const std::string token(in.next(what.c_str()));
    if (token == "}") break;
    if (token == "OFFSET") {
      clip.joints[index].offset = readOffset(in);
      have_offset = true;
    } else if (token == "CHANNELS") {
      const int count = in.integer("channel count");
      std::vector<BvhChannel> channels;
      for (int c = 0; c < count; ++c) {
        const int channel_line = in.lineNumber();
        const std::string_view channel_name = in.next("a channel name");
        BvhChannel channel;
        if (!channelFromName(channel_name, channel)) {
          in.fail(channel_line,
                  "unknown channel '" + std::string(channel_name) + "' of joint '" + name + "'");
        }
        channels.push_back(channel);
      }
      clip.joints[index].channels = channels;
      clip.joints[index].first_channel = channel_count;
      channel_count += count;
    } else if (token == "JOINT") {
      parseJoint(in, index, clip, channel_count);
    } else if (token == "End") {
      if (in.peek() != "site")
        in.expect("Site");
      else
        in.next("Site");
      in.expect("{");
      in.expect("OFFSET");
      clip.joints[index].end_site = readOffset(in);
      clip.joints[index].has_end_site = true;
      in.expect("}");
    } else {
      in.fail(token_line, "unexpected '" + token + "' in joint '" + name + "'");
    }
  }
  if (!have_offset) in.fail(line, "joint '" + name + "' has no OFFSET");
}

// ---------------------------------------------------------------------------------------
// Kinematics

Eigen::Quaterniond channelRotation(BvhChannel channel, double degrees) {
  const double radians = degrees * std::numbers::pi / 180.0;
  switch (channel) {
    case BvhChannel::Xrotation:
      return Eigen::Quaterniond(Eigen::AngleAxisd(radians, Eigen::Vector3d::UnitX()));
    case BvhChannel::Yrotation:
      return Eigen::Quaterniond(Eigen::AngleAxisd(radians, Eigen::Vector3d::UnitY()));
    case BvhChannel::Zrotation:
      return Eigen::Quaterniond(Eigen::AngleAxisd(radians, Eigen::Vector3d::UnitZ()));
    default:
      return Eigen::Quaterniond::Identity();
  }
}

// Local rotation and translation of joint j in frame f (f = -1: rest).
void localTransform(const BvhClip& clip, int j, int f, Eigen::Quaterniond& rotation,
                    Eigen::Vector3d& translation) {
  const BvhJoint& joint = clip.joints[j];
  rotation = Eigen::Quaterniond::Identity();
  translation = joint.offset;
  if (f < 0) return;
  for (size_t c = 0; c < joint.channels.size(); ++c) {
    const double value = clip.motion(f, joint.first_channel + static_cast<int>(c));
    switch (joint.channels[c]) {
      case BvhChannel::Xposition:
        translation.x() = value;
        break;
      case BvhChannel::Yposition:
        translation.y() = value;
        break;
      case BvhChannel::Zposition:
        translation.z() = value;
        break;
      default:
        rotation = rotation * channelRotation(joint.channels[c], value);
        break;
    }
  }
  rotation.normalize();
}

void checkFrame(const BvhClip& clip, int f, bool allow_rest) {
  if (f >= clip.frameCount() || f < (allow_rest ? -1 : 0)) {
    throw Error(clip.source + ": frame " + std::to_string(f) + " out of range (the clip has " +
                std::to_string(clip.frameCount()) + " frames)");
  }
}

}  // namespace

int BvhClip::findJoint(const std::string& name) const {
  for (size_t j = 0; j < joints.size(); ++j) {
    if (joints[j].name == name) return static_cast<int>(j);
  }
  return -1;
}

void BvhClip::frameRotations(int f, std::vector<Eigen::Quaterniond>& local,
                             Eigen::Vector3d& root_position) const {
  checkFrame(*this, f, false);
  local.resize(joints.size());
  root_position.setZero();
  for (size_t j = 0; j < joints.size(); ++j) {
    Eigen::Vector3d translation;
    localTransform(*this, static_cast<int>(j), f, local[j], translation);
    if (j == 0) root_position = translation;
  }
}

BvhPose BvhClip::forwardKinematics(int f) const {
  checkFrame(*this, f, true);
  BvhPose pose;
  const size_t n = joints.size();
  pose.global.resize(n);
  pose.position.resize(n);
  pose.end_site.resize(n);
  for (size_t j = 0; j < n; ++j) {
    Eigen::Quaterniond rotation;
    Eigen::Vector3d translation;
    localTransform(*this, static_cast<int>(j), f, rotation, translation);
    const int p = joints[j].parent;
    if (p < 0) {
      pose.global[j] = rotation;
      pose.position[j] = translation;
    } else {
      pose.global[j] = (pose.global[p] * rotation).normalized();
      pose.position[j] = pose.position[p] + pose.global[p] * translation;
    }
    pose.end_site[j] = joints[j].has_end_site
                           ? Eigen::Vector3d(pose.position[j] + pose.global[j] * joints[j].end_site)
                           : pose.position[j];
  }
  return pose;
}

BvhClip parseBvh(const std::string& text, const std::string& source) {
  Cursor in(text, source);
  BvhClip clip;
  clip.source = source;
  if (in.atEnd()) in.fail("empty file, expected HIERARCHY");
  in.expect("HIERARCHY");
  int channel_count = 0;
  while (!in.atEnd() && in.peek() == "ROOT") {
    in.next("ROOT");
    parseJoint(in, -1, clip, channel_count);
  }
  if (clip.joints.empty()) {
    if (in.atEnd()) in.fail("unexpected end of file, expected ROOT");
    in.fail("expected ROOT, found '" + std::string(in.peek()) + "'");
  }
  if (in.atEnd()) in.fail("no MOTION section (the file ends after the HIERARCHY)");
  if (in.peek() != "MOTION") {
    in.fail("expected MOTION, found '" + std::string(in.peek()) + "'");
  }
  in.next("MOTION");
  // "Frames: N" (or "Frames : N")
  in.expect(in.peek() == "Frames" ? "Frames" : "Frames:");
  if (in.peek() == ":") in.next(":");
  const int frames = in.integer("frame count");
  in.expect("Frame");
  in.expect(in.peek() == "Time" ? "Time" : "Time:");
  if (in.peek() == ":") in.next(":");
  const int time_line = in.lineNumber();
  clip.frame_time_s = in.number("frame time");
  if (!(clip.frame_time_s > 0)) in.fail(time_line, "frame time must be positive");

  // One frame per line from the line after "Frame Time".
  clip.motion.resize(frames, channel_count);
  int line = time_line;  // 1-based number of the last line read
  int frame = 0;
  for (; line < in.lineCount() && frame < frames; ++line) {
    const std::string_view text_line = in.line(line);
    int column = 0;
    size_t pos = 0;
    bool blank = true;
    while (pos < text_line.size()) {
      while (pos < text_line.size() && std::isspace(static_cast<unsigned char>(text_line[pos])))
        ++pos;
      if (pos >= text_line.size()) break;
      size_t end = pos;
      while (end < text_line.size() && !std::isspace(static_cast<unsigned char>(text_line[end])))
        ++end;
      blank = false;
      const double value =
          in.parseNumber(text_line.substr(pos, end - pos), line + 1, "motion value");
      if (column < channel_count) clip.motion(frame, column) = value;
      ++column;
      pos = end;
    }
    if (blank) continue;
    if (column != channel_count) {
      in.fail(line + 1, "frame " + std::to_string(frame) + " has " + std::to_string(column) +
                            " values, the HIERARCHY declares " + std::to_string(channel_count) +
                            " channels");
    }
    ++frame;
  }
  if (frame < frames) {
    in.fail(std::min(line, in.lineCount()), "truncated: the file ends after " +
                                                std::to_string(frame) + " of " +
                                                std::to_string(frames) + " frames");
  }
  for (; line < in.lineCount(); ++line) {
    const std::string_view rest = in.line(line);
    if (rest.find_first_not_of(" \t\r\f\v") != std::string_view::npos) {
      in.fail(line + 1, "more frame lines than 'Frames: " + std::to_string(frames) + "'");
    }
  }
  return clip;
}

BvhClip readBvh(const std::filesystem::path& file) {
  std::error_code error;
  if (!std::filesystem::exists(file, error)) {
    throw Error("BVH file " + file.string() + " does not exist");
  }
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error("cannot open BVH file " + file.string());
  std::stringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) throw Error("cannot read BVH file " + file.string());
  return parseBvh(buffer.str(), file.string());
}

// ---------------------------------------------------------------------------------------
// Retargeting

namespace {

struct TableEntry {
  std::string bvh;         // BVH joint name
  std::string bone;        // MakeHuman bone, empty = ignorable
  std::string bvh_toward;  // joint the segment points to when no mapped child does
  std::string mh_toward;   // node the MakeHuman segment points to likewise
  bool no_direction = false;
};
struct Table {
  std::string scheme;
  std::vector<TableEntry> entries;
  const TableEntry* find(const std::string& name) const {
    for (const TableEntry& e : entries) {
      if (e.bvh == name) return &e;
    }
    return nullptr;
  }
};

// Adds an entry, or a left and a right one where a name holds a side placeholder:
// in BVH names '#' = Left/Right, '@' = L/R, '$' = l/r; in MakeHuman names '*' = L/R.
void add(Table& table, const std::string& bvh, const std::string& bone,
         const std::string& bvh_toward = "", const std::string& mh_toward = "",
         bool no_direction = false) {
  const auto sided = [](const std::string& s) {
    return s.find_first_of("#@$*") != std::string::npos;
  };
  if (!sided(bvh) && !sided(bone) && !sided(bvh_toward) && !sided(mh_toward)) {
    table.entries.push_back({bvh, bone, bvh_toward, mh_toward, no_direction});
    return;
  }
  for (int side = 0; side < 2; ++side) {
    const auto expand = [side](std::string s) {
      std::string out;
      for (char c : s) {
        if (c == '#')
          out += side == 0 ? "Left" : "Right";
        else if (c == '@' || c == '*')
          out += side == 0 ? "L" : "R";
        else if (c == '$')
          out += side == 0 ? "l" : "r";
        else
          out += c;
      }
      return out;
    };
    table.entries.push_back(
        {expand(bvh), expand(bone), expand(bvh_toward), expand(mh_toward), no_direction});
  }
}

const std::vector<Table>& builtinTables() {
  static const std::vector<Table> tables = [] {
    std::vector<Table> t(3);
    // Poser / DAZ names (cmu_02_02.bvh): T-pose, cm-like units.
    Table& poser = t[0];
    poser.scheme = "poser";
    add(poser, "hip", "root");
    add(poser, "abdomen", "spine03");
    add(poser, "chest", "spine02");
    add(poser, "neck", "neck01");
    add(poser, "head", "head");  // its children are the eyes: no direction
    add(poser, "leftEye", "");
    add(poser, "rightEye", "");
    add(poser, "$Collar", "clavicle.*");
    add(poser, "$Shldr", "upperarm01.*");
    add(poser, "$ForeArm", "lowerarm01.*");
    add(poser, "$Hand", "wrist.*", "$Mid1", "finger3-1.*____head");
    for (const char* finger : {"Thumb", "Index", "Mid", "Ring", "Pinky"}) {
      for (const char* k : {"1", "2", "3"}) add(poser, std::string("$") + finger + k, "");
    }
    add(poser, "$Buttock", "");  // pass-through between hip and thigh
    add(poser, "$Thigh", "upperleg01.*");
    add(poser, "$Shin", "lowerleg01.*");
    add(poser, "$Foot", "foot.*", "", "toe3-1.*____head");  // End Site at the toes
    add(poser, "$Toe", "");

    // CMU in Biovision style (cmu_10_01.bvh): arms hanging down at rest, inches.
    Table& bvh = t[1];
    bvh.scheme = "cmu-bvh";
    add(bvh, "Hips", "root");
    add(bvh, "#Hip", "upperleg01.*");
    add(bvh, "#Knee", "lowerleg01.*");
    add(bvh, "#Ankle", "foot.*", "", "", /*no_direction=*/true);  // End Site points down
    add(bvh, "Chest", "spine04");
    add(bvh, "CS_BVH", "spine02");
    add(bvh, "Neck", "neck01");
    add(bvh, "Head", "head");
    add(bvh, "#Collar", "clavicle.*");
    add(bvh, "#Shoulder", "upperarm01.*");
    add(bvh, "#Elbow", "lowerarm01.*");
    add(bvh, "#Wrist", "wrist.*", "", "finger3-1.*____head");

    // CMU converted for MotionBuilder (cmu_12_03.bvh): T-pose, CMU units (0.45 inch).
    Table& mb = t[2];
    mb.scheme = "cmu-mb";
    add(mb, "Hips", "root");
    add(mb, "@HipJoint", "");  // pass-through between hips and thigh
    add(mb, "#UpLeg", "upperleg01.*");
    add(mb, "#Leg", "lowerleg01.*");
    add(mb, "#Foot", "foot.*", "#ToeBase", "toe3-1.*____head");
    add(mb, "#ToeBase", "");
    add(mb, "#Toe_End", "");
    add(mb, "LowerBack", "spine05");
    add(mb, "Spine", "spine02");
    add(mb, "Spine1", "spine01");  // zero length to Neck: no direction of its own
    add(mb, "Neck", "neck01");
    add(mb, "Neck1", "neck02");
    add(mb, "Head", "head");
    add(mb, "#Shoulder", "clavicle.*");
    add(mb, "#Arm", "upperarm01.*");
    add(mb, "#ForeArm", "lowerarm01.*");
    add(mb, "#Hand", "wrist.*", "#HandIndex1", "finger3-1.*____head");
    add(mb, "#FingerBase", "");
    add(mb, "#HandIndex1", "");
    add(mb, "@Thumb", "");
    for (const char* finger : {"Thumb", "Index", "Middle", "Ring", "Pinky"}) {
      for (const char* k : {"1", "2", "3"}) add(mb, std::string("#Hand") + finger + k, "");
    }
    return t;
  }();
  return tables;
}

std::string side(const std::string& bone) {
  if (bone.size() > 2 && bone[bone.size() - 2] == '.') return bone.substr(bone.size() - 1);
  return "";
}

bool isDescendant(const BvhClip& clip, int joint, int ancestor) {
  for (int j = clip.joints[joint].parent; j >= 0; j = clip.joints[j].parent) {
    if (j == ancestor) return true;
  }
  return false;
}

int boneDepth(const Skeleton& skeleton, int bone) {
  int depth = 0;
  for (int b = skeleton.bones[bone].parent; b >= 0; b = skeleton.bones[b].parent) ++depth;
  return depth;
}

// Rotation about y taking the horizontal part of `from` onto that of `to`.
Eigen::Quaterniond yawAlignment(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  const Eigen::Vector3d a(from.x(), 0, from.z()), b(to.x(), 0, to.z());
  if (a.norm() < 1e-12 || b.norm() < 1e-12) return Eigen::Quaterniond::Identity();
  const double angle = std::atan2(a.cross(b).y(), a.dot(b));
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()));
}

// What the steps of BvhRetargeter's constructor share: its inputs, the BVH rest pose, and
// the map between the clip's joints and the skeleton's bones.
struct RetargetInput {
  const BvhClip& clip;
  const Skeleton& skeleton;
  const Vertices& joint_rest;
  const Eigen::Matrix3d& axes;  // bvh_to_makehuman
  BvhPose rest;
  std::map<std::string, int> node_index;
  std::vector<const TableEntry*> entry_of_joint;  // per joint: its table entry, or null
  std::vector<int> joint_of_bone;                 // per bone: the joint mapped onto it, or -1

  Eigen::Vector3d mhRest(int node) const { return joint_rest.row(node).transpose(); }
  int mappedJoint(const std::string& bone) const {
    const int b = skeleton.findBone(bone);
    return b >= 0 ? joint_of_bone[b] : -1;
  }
};

void checkRetargetInputs(const BvhClip& clip, const Skeleton& skeleton, const Vertices& joint_rest,
                         const Eigen::Matrix3d& axes) {
  const std::string& source = clip.source;
  if (clip.joints.empty()) throw Error(source + ": the BVH clip has no joints");
  if (clip.frameCount() == 0) throw Error(source + ": the BVH clip has no frames");
  if (joint_rest.rows() != static_cast<int>(skeleton.nodes.size())) {
    throw Error("BVH retarget of " + source + ": joint_rest has " +
                std::to_string(joint_rest.rows()) + " rows, the skeleton " +
                std::to_string(skeleton.nodes.size()) + " nodes");
  }
  if ((axes * axes.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
      axes.determinant() < 0) {
    throw Error("BVH retarget of " + source + ": bvh_to_makehuman is not a rotation");
  }
}

// The naming scheme: the table knowing most of the clip's joints, or null.
const Table* namingScheme(const BvhClip& clip) {
  const Table* table = nullptr;
  int best = 0;
  for (const Table& t : builtinTables()) {
    int known = 0;
    for (const BvhJoint& joint : clip.joints) known += t.find(joint.name) != nullptr;
    if (known > best) {
      best = known;
      table = &t;
    }
  }
  return table;
}

// Joint -> bone, through options.extra_joint_map first, then the table. Throws on a joint
// mapped to no bone or to one already taken, and on unknown joints unless ignored.
void mapJoints(RetargetInput& in, const Table* table, const RetargetOptions& options,
               const std::string& scheme) {
  const int joint_count = static_cast<int>(in.clip.joints.size());
  in.entry_of_joint.assign(joint_count, nullptr);
  in.joint_of_bone.assign(in.skeleton.bones.size(), -1);
  std::vector<std::string> unknown;
  for (int j = 0; j < joint_count; ++j) {
    const std::string& name = in.clip.joints[j].name;
    std::string bone_name;
    if (const auto it = options.extra_joint_map.find(name); it != options.extra_joint_map.end()) {
      bone_name = it->second;
    } else if (const TableEntry* entry = table ? table->find(name) : nullptr) {
      in.entry_of_joint[j] = entry;
      bone_name = entry->bone;
    } else {
      unknown.push_back(name);
      continue;
    }
    if (bone_name.empty()) continue;  // ignorable
    const int b = in.skeleton.findBone(bone_name);
    if (b < 0) {
      throw Error(in.clip.source + ": joint '" + name + "' is mapped to '" + bone_name +
                  "', which is not a bone of the MakeHuman skeleton");
    }
    if (in.joint_of_bone[b] >= 0) {
      throw Error(in.clip.source + ": joints '" + in.clip.joints[in.joint_of_bone[b]].name +
                  "' and '" + name + "' are both mapped to MakeHuman bone '" + bone_name + "'");
    }
    in.joint_of_bone[b] = j;
  }
  if (!unknown.empty() && !options.ignore_unknown_joints) {
    std::string message = in.clip.source + ": joint '" + unknown.front() +
                          "' is neither mapped to a MakeHuman bone nor ignorable (naming scheme " +
                          scheme + ")";
    if (unknown.size() > 1) {
      message += "; also unknown:";
      for (size_t i = 1; i < unknown.size(); ++i) message += " '" + unknown[i] + "'";
    }
    message +=
        ". Map unknown joints with RetargetOptions::extra_joint_map (an empty bone ignores a "
        "joint) "
        "or set ignore_unknown_joints";
    throw Error(message);
  }
}

// Root alignment: a rotation about the vertical taking the MakeHuman body's left-right
// axis onto the BVH rest skeleton's (both rest upright).
Eigen::Quaterniond restYaw(const RetargetInput& in) {
  Eigen::Quaterniond yaw = Eigen::Quaterniond::Identity();
  for (const char* pair : {"upperleg01", "upperarm01", "clavicle"}) {
    const std::string left = std::string(pair) + ".L", right = std::string(pair) + ".R";
    const int jl = in.mappedJoint(left), jr = in.mappedJoint(right);
    if (jl < 0 || jr < 0) continue;
    const Eigen::Vector3d bvh_lateral = in.axes * (in.rest.position[jl] - in.rest.position[jr]);
    const Eigen::Vector3d mh_lateral =
        in.mhRest(in.skeleton.bones[in.skeleton.findBone(left)].head_node) -
        in.mhRest(in.skeleton.bones[in.skeleton.findBone(right)].head_node);
    yaw = yawAlignment(mh_lateral, bvh_lateral);
    break;
  }
  return yaw;
}

// Where mapping m's segments point: the nearest mapped MakeHuman descendant on the same
// side whose joint descends from m's pairs the two segments' ends; else the table's
// override, the end site or the only child joint, and the bone's tail.
void pairSegmentEnds(const RetargetInput& in, const std::vector<BvhBoneMapping>& mappings,
                     const std::vector<int>& mapped_ancestor, BvhBoneMapping& m) {
  const TableEntry* entry = in.entry_of_joint[m.joint];
  const std::string bone_side = side(in.skeleton.bones[m.bone].name);
  // The nearest mapped MakeHuman descendant on the same side whose joint descends from
  // this one pairs the two segments' ends.
  const BvhBoneMapping* child = nullptr;
  std::tuple<bool, int, int> child_key;
  for (const BvhBoneMapping& c : mappings) {
    if (mapped_ancestor[c.bone] != m.bone || !isDescendant(in.clip, c.joint, m.joint)) continue;
    const std::tuple<bool, int, int> key{side(in.skeleton.bones[c.bone].name) != bone_side,
                                         boneDepth(in.skeleton, c.bone), c.bone};
    if (!child || key < child_key) {
      child = &c;
      child_key = key;
    }
  }
  if (child) {
    m.toward_joint = child->joint;
    m.mh_toward_node = child->mh_from_node;
  } else {
    const int override_joint =
        entry && !entry->bvh_toward.empty() ? in.clip.findJoint(entry->bvh_toward) : -1;
    std::vector<int> children;
    for (int j = 0; j < static_cast<int>(in.clip.joints.size()); ++j) {
      if (in.clip.joints[j].parent == m.joint) children.push_back(j);
    }
    if (override_joint >= 0 && isDescendant(in.clip, override_joint, m.joint)) {
      m.toward_joint = override_joint;
    } else if (in.clip.joints[m.joint].has_end_site) {
      m.toward_end_site = true;
    } else if (children.size() == 1) {
      m.toward_joint = children.front();
    }
    const auto node = entry && !entry->mh_toward.empty() ? in.node_index.find(entry->mh_toward)
                                                         : in.node_index.end();
    m.mh_toward_node =
        node != in.node_index.end() ? node->second : in.skeleton.bones[m.bone].tail_node;
  }
}

// Metres per BVH unit: the legs' length (hip -> knee -> ankle) ratio, or the rest hip
// height's.
double legScale(const RetargetInput& in, const std::vector<BvhBoneMapping>& mappings) {
  double mh_length = 0, bvh_length = 0;
  for (const char* s : {".L", ".R"}) {
    const int hip = in.mappedJoint(std::string("upperleg01") + s);
    const int knee = in.mappedJoint(std::string("lowerleg01") + s);
    const int ankle = in.mappedJoint(std::string("foot") + s);
    if (hip < 0 || knee < 0 || ankle < 0) continue;
    bvh_length += (in.rest.position[knee] - in.rest.position[hip]).norm() +
                  (in.rest.position[ankle] - in.rest.position[knee]).norm();
    const auto head = [&](const std::string& bone) {
      return in.mhRest(in.skeleton.bones[in.skeleton.findBone(bone)].head_node);
    };
    mh_length +=
        (head(std::string("lowerleg01") + s) - head(std::string("upperleg01") + s)).norm() +
        (head(std::string("foot") + s) - head(std::string("lowerleg01") + s)).norm();
  }
  if (bvh_length <= 0) {  // no legs: the root's height over the rest skeleton's lowest point
    double bvh_low = in.rest.position[0].y(), mh_low = in.joint_rest.col(1).minCoeff();
    for (int j = 0; j < static_cast<int>(in.clip.joints.size()); ++j) {
      bvh_low = std::min(
          {bvh_low, (in.axes * in.rest.position[j]).y(), (in.axes * in.rest.end_site[j]).y()});
    }
    bvh_length = (in.axes * in.rest.position[0]).y() - bvh_low;
    mh_length = in.mhRest(in.skeleton.bones[mappings.front().bone].head_node).y() - mh_low;
  }
  if (!(bvh_length > 0) || !(mh_length > 0)) {
    throw Error(in.clip.source +
                ": cannot work out the BVH's scale (no legs, no height); set "
                "RetargetOptions::scale_to_metres");
  }
  return mh_length / bvh_length;
}

// The lowest point the clip's skeleton reaches (MakeHuman axes, BVH units), and the hip
// centre at frame 0.
std::pair<double, Eigen::Vector3d> clipFloorAndHipStart(const BvhClip& clip,
                                                        const Eigen::Matrix3d& axes,
                                                        const std::vector<int>& hips) {
  double floor = std::numeric_limits<double>::infinity();
  Eigen::Vector3d hip_start = Eigen::Vector3d::Zero();
  for (int f = 0; f < clip.frameCount(); ++f) {
    const BvhPose pose = clip.forwardKinematics(f);
    for (int j = 0; j < static_cast<int>(clip.joints.size()); ++j) {
      floor = std::min({floor, (axes * pose.position[j]).y(), (axes * pose.end_site[j]).y()});
    }
    if (f == 0) {
      for (int j : hips) {
        hip_start += axes * pose.position[j] / static_cast<double>(hips.size());
      }
    }
  }
  return {floor, hip_start};
}

// Mappings in bone order (parents first), and each bone's nearest mapped ancestor.
void setMappings(const Skeleton& skeleton, const std::vector<int>& joint_of_bone,
                 const std::string& source, std::vector<BvhBoneMapping>& mappings,
                 std::vector<int>& mapping_of_bone, std::vector<int>& mapped_ancestor) {
  const int bone_count = static_cast<int>(skeleton.bones.size());
  mapping_of_bone.assign(bone_count, -1);
  for (int b = 0; b < bone_count; ++b) {
    if (joint_of_bone[b] < 0) continue;
    BvhBoneMapping m;
    m.joint = joint_of_bone[b];
    m.bone = b;
    m.mh_from_node = skeleton.bones[b].head_node;
    mapping_of_bone[b] = static_cast<int>(mappings.size());
    mappings.push_back(m);
  }
  if (mappings.empty()) throw Error(source + ": no joint maps onto the MakeHuman skeleton");
  mapped_ancestor.assign(bone_count, -1);
  for (int b = 0; b < bone_count; ++b) {
    int p = skeleton.bones[b].parent;
    while (p >= 0 && mapping_of_bone[p] < 0) p = skeleton.bones[p].parent;
    mapped_ancestor[b] = p;
  }
}

// The rest segments and each mapping's rest alignment C: first the mapped parent's
// alignment (`yaw` at the root), then the least rotation taking the MakeHuman segment onto
// the BVH's.
std::vector<Eigen::Vector3d> alignRest(const RetargetInput& in, const Eigen::Quaterniond& yaw,
                                       const std::vector<int>& mapping_of_bone,
                                       const std::vector<int>& mapped_ancestor,
                                       std::vector<BvhBoneMapping>& mappings) {
  double bvh_size = 1e-12;  // the rest skeleton's size, for telling zero-length segments
  for (const auto& p : in.rest.position) {
    bvh_size = std::max(bvh_size, (p - in.rest.position[0]).norm());
  }
  std::vector<Eigen::Vector3d> rest_segment(mappings.size(), Eigen::Vector3d::Zero());
  for (size_t i = 0; i < mappings.size(); ++i) {
    BvhBoneMapping& m = mappings[i];
    const TableEntry* entry = in.entry_of_joint[m.joint];
    pairSegmentEnds(in, mappings, mapped_ancestor, m);
    const Eigen::Vector3d bvh_segment =
        m.toward_end_site ? Eigen::Vector3d(in.rest.end_site[m.joint] - in.rest.position[m.joint])
        : m.toward_joint >= 0
            ? Eigen::Vector3d(in.rest.position[m.toward_joint] - in.rest.position[m.joint])
            : Eigen::Vector3d::Zero();
    const Eigen::Vector3d mh_segment = in.mhRest(m.mh_toward_node) - in.mhRest(m.mh_from_node);
    rest_segment[i] = bvh_segment;
    const double bvh_length = bvh_segment.norm();
    m.has_direction = !(entry && entry->no_direction) && in.skeleton.bones[m.bone].parent >= 0 &&
                      bvh_length > 1e-6 * bvh_size && mh_segment.norm() > 1e-6;
    // C: first the mapped parent's alignment, then the least rotation taking the
    // MakeHuman segment onto the BVH's. Bones without a direction keep their rest angle
    // to the mapped parent.
    const int parent = mapped_ancestor[m.bone];
    const Eigen::Quaterniond base =
        parent >= 0 ? mappings[mapping_of_bone[parent]].rest_alignment : yaw;
    if (m.has_direction) {
      m.rest_alignment =
          Eigen::Quaterniond::FromTwoVectors(base * mh_segment, in.axes * bvh_segment) * base;
    } else {
      m.rest_alignment = base;
    }
    m.rest_alignment.normalize();
  }
  return rest_segment;
}

}  // namespace

BvhRetargeter::BvhRetargeter(const BvhClip& clip, const Skeleton& skeleton,
                             const Vertices& joint_rest, const RetargetOptions& options)
    : clip_(clip), axes_(options.bvh_to_makehuman), joint_rest_(joint_rest) {
  checkRetargetInputs(clip, skeleton, joint_rest, axes_);
  RetargetInput in{clip, skeleton, joint_rest, axes_, {}, {}, {}, {}};
  bone_count_ = static_cast<int>(skeleton.bones.size());
  node_parent_.resize(skeleton.nodes.size());
  node_bone_.resize(skeleton.nodes.size());
  for (size_t n = 0; n < skeleton.nodes.size(); ++n) {
    node_parent_[n] = skeleton.nodes[n].parent;
    node_bone_[n] = skeleton.nodes[n].bone;
    in.node_index[skeleton.nodes[n].name] = static_cast<int>(n);
  }
  const Table* table = namingScheme(clip);
  scheme_ = table ? table->scheme : "custom";
  mapJoints(in, table, options, scheme_);
  setMappings(skeleton, in.joint_of_bone, clip.source, mappings_, mapping_of_bone_,
              mapped_ancestor_);
  in.rest = clip.forwardKinematics(-1);
  bvh_rest_segment_ = alignRest(in, restYaw(in), mapping_of_bone_, mapped_ancestor_, mappings_);

  scale_ = options.scale_to_metres;
  if (!(scale_ >= 0)) throw Error(clip.source + ": scale_to_metres must not be negative");
  if (scale_ == 0) scale_ = legScale(in, mappings_);

  // Hip centres, the clip's floor and start.
  const int left_hip = in.mappedJoint("upperleg01.L"), right_hip = in.mappedJoint("upperleg01.R");
  if (left_hip >= 0 && right_hip >= 0) {
    bvh_hips_ = {left_hip, right_hip};
    mh_hips_ = {skeleton.bones[skeleton.findBone("upperleg01.L")].head_node,
                skeleton.bones[skeleton.findBone("upperleg01.R")].head_node};
  } else {
    bvh_hips_ = {mappings_.front().joint};
    mh_hips_ = {mappings_.front().mh_from_node};
  }
  for (int n : mh_hips_) mh_hip_rest_ += in.mhRest(n) / static_cast<double>(mh_hips_.size());
  mh_floor_ = joint_rest.col(1).minCoeff();
  std::tie(bvh_floor_, bvh_hip_start_) = clipFloorAndHipStart(clip, axes_, bvh_hips_);
}

BodyPose BvhRetargeter::pose(int frame) const {
  checkFrame(clip_, frame, false);
  const BvhPose fk = clip_.forwardKinematics(frame);
  const Eigen::Quaterniond axes(axes_);
  BodyPose pose;
  pose.bone_rotations.assign(bone_count_, Eigen::Quaterniond::Identity());
  std::vector<Eigen::Quaterniond> global(mappings_.size());
  for (size_t i = 0; i < mappings_.size(); ++i) {
    const BvhBoneMapping& m = mappings_[i];
    Eigen::Quaterniond g = fk.global[m.joint];
    if (m.has_direction) {
      // Joints passed through inside the segment (a finger base, ...) bend it: turn the
      // joint's rotation on by the least rotation that makes it point where it does.
      const Eigen::Vector3d toward =
          m.toward_end_site ? fk.end_site[m.joint] : fk.position[m.toward_joint];
      const Eigen::Vector3d actual = toward - fk.position[m.joint];
      const Eigen::Vector3d rigid = g * bvh_rest_segment_[i];
      if (actual.norm() > 1e-9 * rigid.norm() &&
          (actual.normalized() - rigid.normalized()).norm() > 1e-9) {
        g = Eigen::Quaterniond::FromTwoVectors(rigid, actual) * g;
      }
    }
    global[i] = (axes * g * axes.conjugate() * m.rest_alignment).normalized();
    const int parent = mapped_ancestor_[m.bone];
    pose.bone_rotations[m.bone] =
        parent >= 0 ? (global[mapping_of_bone_[parent]].conjugate() * global[i]).normalized()
                    : global[i];
  }

  // Place the body: forward kinematics of the hip nodes without a root offset.
  const size_t n = node_parent_.size();
  std::vector<Eigen::Quaterniond> rotation(n);
  std::vector<Eigen::Vector3d> position(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d rest = joint_rest_.row(i).transpose();
    const Eigen::Quaterniond local =
        node_bone_[i] >= 0 ? pose.bone_rotations[node_bone_[i]] : Eigen::Quaterniond::Identity();
    const int p = node_parent_[i];
    if (p < 0) {
      rotation[i] = local;
      position[i] = rest;
    } else {
      rotation[i] = rotation[p] * local;
      position[i] =
          position[p] + rotation[p] * (rest - Eigen::Vector3d(joint_rest_.row(p).transpose()));
    }
  }
  Eigen::Vector3d mh_hip = Eigen::Vector3d::Zero(), bvh_hip = Eigen::Vector3d::Zero();
  for (int i : mh_hips_) mh_hip += position[i] / static_cast<double>(mh_hips_.size());
  for (int j : bvh_hips_) bvh_hip += axes_ * fk.position[j] / static_cast<double>(bvh_hips_.size());
  const Eigen::Vector3d target(mh_hip_rest_.x() + scale_ * (bvh_hip.x() - bvh_hip_start_.x()),
                               mh_floor_ + scale_ * (bvh_hip.y() - bvh_floor_),
                               mh_hip_rest_.z() + scale_ * (bvh_hip.z() - bvh_hip_start_.z()));
  pose.root_offset_m = target - mh_hip;
  return pose;
}

}  // namespace embody
