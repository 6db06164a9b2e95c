// A registered database: N subjects x M poses of meshes sharing one topology, what the
// bilinear model learns from. Some (subject, pose) pairs may be missing.
//
// File format "EMBODYDB" version 3 (little-endian; version 2, still read, has no rig;
// version 1 no keypoint_names and no keypoint blocks either):
//   char[8]  magic "EMBODYDB"
//   uint32   version (3)
//   uint32   header_bytes
//   char[header_bytes]  JSON header (UTF-8):
//     units "metres", resolution ("tracking" | "full" | a user's name), vertex_count,
//     triangle_count, bone_names [#bones], pose_names [M], subjects [N] of
//     {id, parameters {...}, measurements {height_m, weight_kg, volume_m3, chest_girth_m,
//     waist_girth_m, hip_girth_m}, target {...} (what the population asked for)},
//     present [N][M] of 0/1, seed, generator (free text), keypoint_names [K] (K may be 0:
//     unique, non-empty names, e.g. COCO's 17 body keypoints, synth/database_builder.h),
//     rig (null or absent: none; else model/skeleton_rig.h's rigToJson: the skeleton
//     that posed the meshes and its skin weights over the stored vertices; each node's
//     position is then the keypoint named nodeKeypointName(node), so K covers the nodes)
//   int32    triangles [triangle_count x 3]
//   int32    full_vertex [vertex_count] (tracking vertex -> full-body vertex; -1 if none)
//   then for every present pair, subject-major (s = 0..N-1, p = 0..M-1):
//     float32 vertices [vertex_count x 3]   (metres, y up, body faces +z)
//     float32 bone_rotations [#bones x 4]   (x, y, z, w; the exact pose, for ground truth)
//     float32 keypoints [K x 3]             (metres, the mesh's frame; skeleton truth)
// The reader checks the file's size against the header's counts before it allocates.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "core/mesh.h"
#include "model/skeleton_rig.h"

namespace embody {

inline constexpr uint32_t kDatabaseVersion = 3;
inline constexpr int kMaxDatabaseKeypoints = 4096;  // a sanity bound on K

struct DatabaseSubject {
  int id = 0;
  std::string parameters_json = "{}";    // shape parameters, JSON text
  std::string measurements_json = "{}";  // measured on the rest-pose body, JSON text
  std::string target_json = "{}";        // the sampled anthropometry it was made to match
};

struct DatabaseHeader {
  std::string resolution = "tracking";
  int vertex_count = 0;
  std::vector<std::string> bone_names;
  std::vector<std::string> pose_names;
  std::vector<DatabaseSubject> subjects;
  std::vector<std::vector<uint8_t>> present;  // [subject][pose]
  uint64_t seed = 0;
  std::string generator;
  Triangles triangles;
  std::vector<int> full_vertex;
  std::vector<std::string> keypoint_names;  // K; empty: no keypoints (always so in version 1)
  // Empty: none (always so before version 3). Else every node's keypoint is named.
  SkeletonRig rig;
  uint32_t version = kDatabaseVersion;  // the file's (readers set it; writers write 3)
  int presentCount() const;
};

// Streams a database to disk pair by pair, so a large one never sits in memory.
class DatabaseWriter {
 public:
  DatabaseWriter(const std::filesystem::path& file, const DatabaseHeader& header);
  ~DatabaseWriter();
  // Pairs must come in the order of the format: subject-major, present pairs only.
  // `keypoints` is K x 3 (metres, the mesh's frame), K = header.keypoint_names.size();
  // throws embody::Error on a wrong vertex, bone or keypoint count.
  void append(const Vertices& vertices, const std::vector<Eigen::Quaterniond>& bone_rotations,
              const Vertices& keypoints = Vertices());
  void finish();  // throws if fewer pairs than present were appended

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct Database {
  DatabaseHeader header;
  // meshes[subject][pose]: vertex_count x 3, empty where the pair is missing.
  std::vector<std::vector<Vertices>> meshes;
  std::vector<std::vector<std::vector<Eigen::Quaterniond>>> poses;
  // keypoints[subject][pose]: K x 3 (metres, the mesh's frame), empty where the pair is
  // missing or the database has no keypoints.
  std::vector<std::vector<Vertices>> keypoints;
  bool hasKeypoints() const { return !header.keypoint_names.empty(); }
};

// Reads a whole database; throws embody::Error naming the file and what is wrong
// (magic, version, header field, size, keypoint names).
Database readDatabase(const std::filesystem::path& file);
DatabaseHeader readDatabaseHeader(const std::filesystem::path& file);

}  // namespace embody
