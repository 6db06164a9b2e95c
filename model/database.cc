#include "model/database.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/binary_io.h"
#include "core/error.h"

namespace embody {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
constexpr FormatTag kTag{"EMBODYDB", kDatabaseVersion, "embody database", 1};

json parseOrEmpty(const std::string& text) {
  return text.empty() ? json::object() : json::parse(text);
}

json headerJson(const DatabaseHeader& header) {
  json j;
  j["units"] = "metres";
  j["resolution"] = header.resolution;
  j["vertex_count"] = header.vertex_count;
  j["triangle_count"] = header.triangles.rows();
  j["bone_names"] = header.bone_names;
  j["pose_names"] = header.pose_names;
  j["seed"] = header.seed;
  j["generator"] = header.generator;
  j["subjects"] = json::array();
  for (const DatabaseSubject& s : header.subjects) {
    j["subjects"].push_back({{"id", s.id},
                             {"parameters", parseOrEmpty(s.parameters_json)},
                             {"measurements", parseOrEmpty(s.measurements_json)},
                             {"target", parseOrEmpty(s.target_json)}});
  }
  j["present"] = header.present;
  j["keypoint_names"] = header.keypoint_names;
  j["rig"] = header.rig.empty() ? json(nullptr) : rigToJson(header.rig);
  return j;
}

template <typename T>
T get(const json& j, const char* name, const fs::path& file) {
  if (!j.contains(name)) throw Error(file.string() + ": header lacks field '" + name + "'");
  try {
    return j[name].get<T>();
  } catch (const json::exception&) {
    throw Error(file.string() + ": header field '" + name + "' has the wrong type");
  }
}

void readExact(std::ifstream& in, void* data, size_t bytes, const fs::path& file,
               const std::string& what) {
  in.read(static_cast<char*>(data), static_cast<std::streamsize>(bytes));
  if (static_cast<size_t>(in.gcount()) != bytes) {
    throw Error(file.string() + ": truncated while reading " + what);
  }
}

// The keypoint names of a version 2 header: at most kMaxDatabaseKeypoints, unique and
// non-empty.
std::vector<std::string> keypointNames(const json& j, const fs::path& file) {
  const auto names = get<std::vector<std::string>>(j, "keypoint_names", file);
  if (names.size() > static_cast<size_t>(kMaxDatabaseKeypoints)) {
    throw Error(file.string() + ": header field 'keypoint_names' lists " +
                std::to_string(names.size()) + " keypoints, at most " +
                std::to_string(kMaxDatabaseKeypoints) + " are allowed");
  }
  for (size_t k = 0; k < names.size(); ++k) {
    if (names[k].empty()) {
      throw Error(file.string() + ": keypoint " + std::to_string(k) + " has an empty name");
    }
    for (size_t l = 0; l < k; ++l) {
      if (names[l] == names[k]) {
        throw Error(file.string() + ": keypoint name '" + names[k] + "' appears twice");
      }
    }
  }
  return names;
}

// A rig's nodes need their positions: one keypoint per node.
void checkRigKeypoints(const DatabaseHeader& header, const fs::path& file) {
  for (const SkeletonRig::Node& node : header.rig.nodes) {
    const std::string name = nodeKeypointName(node.name);
    if (std::find(header.keypoint_names.begin(), header.keypoint_names.end(), name) ==
        header.keypoint_names.end())
      throw Error(file.string() + ": the rig's node '" + node.name + "' has no keypoint '" + name +
                  "'");
  }
}

// Bytes of the whole file the header implies; the reader compares it with the file's
// size before it allocates anything of the header's counts.
uint64_t impliedBytes(const DatabaseHeader& h, uint64_t header_end) {
  const uint64_t V = static_cast<uint64_t>(h.vertex_count), T = h.triangles.rows();
  const uint64_t pair = 12 * V + 16 * h.bone_names.size() + 12 * h.keypoint_names.size();
  return header_end + 12 * T + 4 * V + pair * static_cast<uint64_t>(h.presentCount());
}

DatabaseHeader readHeader(std::ifstream& in, const fs::path& file) {
  std::error_code ec;
  const uint64_t file_bytes = fs::file_size(file, ec);
  const uint32_t version = readTag(in, kTag, file.string());
  const uint32_t header_bytes = readU32(in, file.string(), kTag.name, "the header size");
  if (!ec && 16ull + header_bytes > file_bytes) {
    throw Error(file.string() + ": truncated (the header needs " + std::to_string(header_bytes) +
                " bytes, the file has " + std::to_string(file_bytes) + ")");
  }
  std::string text(header_bytes, '\0');
  readExact(in, text.data(), header_bytes, file, "the header");
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw Error(file.string() + ": corrupt header: " + e.what());
  }
  DatabaseHeader header;
  header.version = version;
  header.resolution = get<std::string>(j, "resolution", file);
  header.vertex_count = get<int>(j, "vertex_count", file);
  const int triangle_count = get<int>(j, "triangle_count", file);
  header.bone_names = get<std::vector<std::string>>(j, "bone_names", file);
  header.pose_names = get<std::vector<std::string>>(j, "pose_names", file);
  header.seed = get<uint64_t>(j, "seed", file);
  header.generator = get<std::string>(j, "generator", file);
  header.present = get<std::vector<std::vector<uint8_t>>>(j, "present", file);
  for (const json& s : get<json>(j, "subjects", file)) {
    DatabaseSubject subject;
    subject.id = get<int>(s, "id", file);
    subject.parameters_json = get<json>(s, "parameters", file).dump();
    subject.measurements_json = get<json>(s, "measurements", file).dump();
    subject.target_json = s.value("target", json::object()).dump();
    header.subjects.push_back(std::move(subject));
  }
  if (version >= 2) header.keypoint_names = keypointNames(j, file);
  if (header.vertex_count <= 0 || triangle_count <= 0) {
    throw Error(file.string() + ": header has no vertices or triangles");
  }
  if (version >= 3 && j.contains("rig") && !j["rig"].is_null()) {
    header.rig = rigFromJson(j["rig"], header.vertex_count,
                             static_cast<int>(header.bone_names.size()), file.string());
    checkRigKeypoints(header, file);
  }
  if (header.present.size() != header.subjects.size()) {
    throw Error(file.string() + ": 'present' has " + std::to_string(header.present.size()) +
                " rows for " + std::to_string(header.subjects.size()) + " subjects");
  }
  for (size_t s = 0; s < header.present.size(); ++s) {
    if (header.present[s].size() != header.pose_names.size()) {
      throw Error(file.string() + ": 'present' row " + std::to_string(s) + " has the wrong length");
    }
  }
  const uint64_t header_end = 16ull + header_bytes;
  // header.triangles is still empty: its bytes are added here.
  const uint64_t implied =
      impliedBytes(header, header_end) + 12ull * static_cast<uint64_t>(triangle_count);
  if (!ec && file_bytes < implied) {
    throw Error(file.string() + ": truncated (" + std::to_string(file_bytes) +
                " bytes, the header implies " + std::to_string(implied) + ")");
  }
  if (!ec && file_bytes > implied) {
    throw Error(file.string() + ": " + std::to_string(file_bytes - implied) +
                " trailing bytes after the last mesh");
  }
  header.triangles.resize(triangle_count, 3);
  readExact(in, header.triangles.data(), sizeof(int) * triangle_count * 3, file, "the triangles");
  if (header.triangles.minCoeff() < 0 || header.triangles.maxCoeff() >= header.vertex_count) {
    throw Error(file.string() + ": triangle index out of range");
  }
  header.full_vertex.resize(header.vertex_count);
  readExact(in, header.full_vertex.data(), sizeof(int) * header.vertex_count, file,
            "the vertex map");
  return header;
}

}  // namespace

int DatabaseHeader::presentCount() const {
  int count = 0;
  for (const auto& row : present) {
    for (uint8_t p : row) count += p != 0;
  }
  return count;
}

struct DatabaseWriter::Impl {
  fs::path file;
  std::ofstream out;
  int expected = 0, written = 0, vertex_count = 0, bone_count = 0, keypoint_count = 0;
  std::vector<float> buffer;
};

DatabaseWriter::DatabaseWriter(const fs::path& file, const DatabaseHeader& header)
    : impl_(std::make_unique<Impl>()) {
  impl_->file = file;
  impl_->out.open(file, std::ios::binary | std::ios::trunc);
  if (!impl_->out) throw Error("cannot write " + file.string());
  if (header.triangles.rows() == 0 || header.vertex_count <= 0) {
    throw Error("database " + file.string() + ": no topology");
  }
  if (header.keypoint_names.size() > static_cast<size_t>(kMaxDatabaseKeypoints)) {
    throw Error("database " + file.string() + ": too many keypoints");
  }
  if (!header.rig.empty()) {
    header.rig.check(header.vertex_count, static_cast<int>(header.bone_names.size()),
                     "database " + file.string());
    checkRigKeypoints(header, file);
  }
  const std::string text = headerJson(header).dump();
  writeTag(impl_->out, kTag);
  writeU32(impl_->out, static_cast<uint32_t>(text.size()));
  impl_->out.write(text.data(), static_cast<std::streamsize>(text.size()));
  const Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor> triangles = header.triangles;
  impl_->out.write(reinterpret_cast<const char*>(triangles.data()), sizeof(int) * triangles.size());
  std::vector<int> full_vertex = header.full_vertex;
  full_vertex.resize(header.vertex_count, -1);
  impl_->out.write(reinterpret_cast<const char*>(full_vertex.data()),
                   sizeof(int) * full_vertex.size());
  impl_->expected = header.presentCount();
  impl_->vertex_count = header.vertex_count;
  impl_->bone_count = static_cast<int>(header.bone_names.size());
  impl_->keypoint_count = static_cast<int>(header.keypoint_names.size());
}

DatabaseWriter::~DatabaseWriter() = default;

void DatabaseWriter::append(const Vertices& vertices,
                            const std::vector<Eigen::Quaterniond>& bone_rotations,
                            const Vertices& keypoints) {
  if (vertices.rows() != impl_->vertex_count) {
    throw Error("database " + impl_->file.string() + ": mesh with " +
                std::to_string(vertices.rows()) + " vertices, header says " +
                std::to_string(impl_->vertex_count));
  }
  if (static_cast<int>(bone_rotations.size()) != impl_->bone_count) {
    throw Error("database " + impl_->file.string() + ": pose with the wrong bone count");
  }
  if (keypoints.rows() != impl_->keypoint_count) {
    throw Error("database " + impl_->file.string() + ": " + std::to_string(keypoints.rows()) +
                " keypoints, the header names " + std::to_string(impl_->keypoint_count));
  }
  if (impl_->written >= impl_->expected) {
    throw Error("database " + impl_->file.string() + ": more pairs than the header lists");
  }
  auto& buffer = impl_->buffer;
  buffer.resize(vertices.size());
  for (Eigen::Index i = 0; i < vertices.size(); ++i)
    buffer[i] = static_cast<float>(vertices.data()[i]);
  impl_->out.write(reinterpret_cast<const char*>(buffer.data()), sizeof(float) * buffer.size());
  buffer.clear();
  for (const auto& q : bone_rotations) {
    for (double c : {q.x(), q.y(), q.z(), q.w()}) buffer.push_back(static_cast<float>(c));
  }
  impl_->out.write(reinterpret_cast<const char*>(buffer.data()), sizeof(float) * buffer.size());
  buffer.resize(keypoints.size());
  for (Eigen::Index i = 0; i < keypoints.size(); ++i)
    buffer[i] = static_cast<float>(keypoints.data()[i]);
  impl_->out.write(reinterpret_cast<const char*>(buffer.data()), sizeof(float) * buffer.size());
  ++impl_->written;
}

void DatabaseWriter::finish() {
  if (impl_->written != impl_->expected) {
    throw Error("database " + impl_->file.string() + ": " + std::to_string(impl_->written) +
                " pairs written, header lists " + std::to_string(impl_->expected));
  }
  impl_->out.flush();
  if (!impl_->out) throw Error("write failed: " + impl_->file.string());
  impl_->out.close();
}

DatabaseHeader readDatabaseHeader(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error("cannot open database " + file.string());
  return readHeader(in, file);
}

Database readDatabase(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error("cannot open database " + file.string());
  Database db;
  db.header = readHeader(in, file);
  const auto& h = db.header;
  const size_t bones = h.bone_names.size();
  std::vector<float> buffer(static_cast<size_t>(h.vertex_count) * 3);
  std::vector<float> pose_buffer(bones * 4);
  const size_t K = h.keypoint_names.size();
  std::vector<float> keypoint_buffer(K * 3);
  db.meshes.resize(h.subjects.size());
  db.poses.resize(h.subjects.size());
  db.keypoints.resize(h.subjects.size());
  for (size_t s = 0; s < h.subjects.size(); ++s) {
    db.meshes[s].resize(h.pose_names.size());
    db.poses[s].resize(h.pose_names.size());
    db.keypoints[s].resize(h.pose_names.size());
    for (size_t p = 0; p < h.pose_names.size(); ++p) {
      if (!h.present[s][p]) continue;
      const std::string what = "subject " + std::to_string(s) + " pose '" + h.pose_names[p] + "'";
      readExact(in, buffer.data(), sizeof(float) * buffer.size(), file, what);
      Vertices& v = db.meshes[s][p];
      v.resize(h.vertex_count, 3);
      for (size_t i = 0; i < buffer.size(); ++i) v.data()[i] = buffer[i];
      readExact(in, pose_buffer.data(), sizeof(float) * pose_buffer.size(), file, what);
      auto& q = db.poses[s][p];
      q.resize(bones);
      for (size_t b = 0; b < bones; ++b) {
        q[b] = Eigen::Quaterniond(pose_buffer[4 * b + 3], pose_buffer[4 * b],
                                  pose_buffer[4 * b + 1], pose_buffer[4 * b + 2]);
      }
      if (K == 0) continue;
      readExact(in, keypoint_buffer.data(), sizeof(float) * keypoint_buffer.size(), file,
                what + " keypoints");
      Vertices& kp = db.keypoints[s][p];
      kp.resize(static_cast<Eigen::Index>(K), 3);
      for (size_t i = 0; i < keypoint_buffer.size(); ++i) {
        if (!std::isfinite(keypoint_buffer[i])) {
          throw Error(file.string() + ": " + what + " has a keypoint that is not finite");
        }
        kp.data()[i] = keypoint_buffer[i];
      }
    }
  }
  if (in.peek() != std::char_traits<char>::eof()) {
    throw Error(file.string() + ": trailing bytes after the last mesh");
  }
  return db;
}

}  // namespace embody
