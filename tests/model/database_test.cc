// The database format (model/database.h) without MakeHuman: a tiny synthetic database
// (a tetrahedron, 2 subjects x 2 poses, one pair missing) written and read back in
// version 3 with keypoints and a rig, a version 1 file written byte by byte from the
// format's description, and the errors of bad keypoint and rig headers and sizes.
#include "model/database.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "tests/support/data_dirs.h"
#include "tests/support/errors.h"

namespace embody {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

DatabaseHeader tinyHeader() {
  DatabaseHeader h;
  h.vertex_count = 4;
  h.triangles.resize(4, 3);
  h.triangles << 0, 1, 2, 0, 3, 1, 1, 3, 2, 2, 3, 0;
  h.full_vertex = {10, 11, 12, 13};
  h.bone_names = {"root", "arm"};
  h.pose_names = {"rest", "wave"};
  h.subjects = {{3, "{}", R"({"height_m": 1.7})", "{}"}, {9, "{}", "{}", "{}"}};
  h.present = {{1, 1}, {0, 1}};
  h.seed = 42;
  h.generator = "test";
  h.keypoint_names = {"nose", "left_knee"};
  return h;
}

// A mesh and keypoints that differ per pair (exact in float).
Vertices tinyMesh(int pair) {
  Vertices v(4, 3);
  for (int i = 0; i < 12; ++i) v.data()[i] = 0.25 * i + pair;
  return v;
}
Vertices tinyKeypoints(int pair) {
  Vertices k(2, 3);
  k << 0.5, 1.0 + pair, -0.25, 0.125 * pair, 2, 3;
  return k;
}
std::vector<Eigen::Quaterniond> tinyPose(int pair) {
  return {Eigen::Quaterniond::Identity(),
          Eigen::Quaterniond(Eigen::AngleAxisd(0.5 * pair, Eigen::Vector3d::UnitY()))};
}

fs::path writeTiny(const fs::path& file, const DatabaseHeader& h) {
  DatabaseWriter writer(file, h);
  for (int pair = 0; pair < 3; ++pair) {
    writer.append(tinyMesh(pair), tinyPose(pair),
                  h.keypoint_names.empty() ? Vertices() : tinyKeypoints(pair));
  }
  writer.finish();
  return file;
}

std::string bytesOf(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}
fs::path writeBytes(const fs::path& file, const std::string& bytes) {
  std::ofstream(file, std::ios::binary) << bytes;
  return file;
}

// Two nodes (root, arm) skinning the tetrahedron; their positions are keypoints.
DatabaseHeader riggedHeader() {
  DatabaseHeader h = tinyHeader();
  h.keypoint_names = {nodeKeypointName("hips"), nodeKeypointName("arm")};
  h.rig.nodes = {{"hips", -1, 0}, {"arm", 0, 1}};
  h.rig.bone_count = 2;
  h.rig.skin_offset = {0, 1, 2, 4, 5};
  h.rig.skin_node = {0, 0, 0, 1, 1};
  h.rig.skin_weight = {1, 1, 0.25f, 0.75f, 1};
  return h;
}

TEST(DatabaseFormat, Version3RoundTripsKeypointsAndTheRig) {
  const fs::path file = writeTiny(testing::scratchDir() / "tiny.embodydb", tinyHeader());
  const Database db = readDatabase(file);
  EXPECT_EQ(db.header.version, 3u);
  EXPECT_TRUE(db.header.rig.empty());
  EXPECT_EQ(db.header.keypoint_names, tinyHeader().keypoint_names);
  ASSERT_TRUE(db.hasKeypoints());
  const int pairs[2][2] = {{0, 1}, {-1, 2}};
  for (int s = 0; s < 2; ++s) {
    for (int p = 0; p < 2; ++p) {
      if (pairs[s][p] < 0) {
        EXPECT_EQ(db.meshes[s][p].rows(), 0);
        EXPECT_EQ(db.keypoints[s][p].rows(), 0);
        continue;
      }
      EXPECT_EQ(db.meshes[s][p], tinyMesh(pairs[s][p]));
      EXPECT_EQ(db.keypoints[s][p], tinyKeypoints(pairs[s][p]));
      EXPECT_NEAR(db.poses[s][p][1].angularDistance(tinyPose(pairs[s][p])[1]), 0, 1e-6);
    }
  }
  // The names are in the JSON header, as the format says.
  const std::string bytes = bytesOf(file);
  uint32_t header_bytes;
  std::memcpy(&header_bytes, bytes.data() + 12, 4);
  const json j = json::parse(bytes.substr(16, header_bytes));
  EXPECT_EQ(j.at("keypoint_names"), json({"nose", "left_knee"}));
  EXPECT_TRUE(j.at("rig").is_null());

  DatabaseHeader rigged = riggedHeader();
  const Database with_rig = readDatabase(writeTiny(testing::scratchDir() / "rig.embodydb", rigged));
  const SkeletonRig& rig = with_rig.header.rig;
  ASSERT_EQ(rig.nodes.size(), 2u);
  EXPECT_EQ(rig.nodes[1].name, "arm");
  EXPECT_EQ(rig.nodes[1].parent, 0);
  EXPECT_EQ(rig.nodes[1].bone, 1);
  EXPECT_EQ(rig.bone_count, 2);
  EXPECT_EQ(rig.skin_offset, rigged.rig.skin_offset);
  EXPECT_EQ(rig.skin_node, rigged.rig.skin_node);
  EXPECT_EQ(rig.skin_weight, rigged.rig.skin_weight);
}

TEST(DatabaseFormat, NoKeypointsIsAnEmptyList) {
  DatabaseHeader h = tinyHeader();
  h.keypoint_names.clear();
  const Database db = readDatabase(writeTiny(testing::scratchDir() / "none.embodydb", h));
  EXPECT_FALSE(db.hasKeypoints());
  EXPECT_EQ(db.keypoints[0][1].rows(), 0);
  EXPECT_EQ(db.meshes[1][1], tinyMesh(2));
}

// A version 1 file as its format describes it: no keypoint_names, no keypoint blocks.
TEST(DatabaseFormat, Version1StillReads) {
  json j;
  j["units"] = "metres";
  j["resolution"] = "tracking";
  j["vertex_count"] = 4;
  j["triangle_count"] = 4;
  j["bone_names"] = {"root", "arm"};
  j["pose_names"] = {"rest", "wave"};
  j["seed"] = 42;
  j["generator"] = "v1 writer";
  j["subjects"] =
      json::array({{{"id", 3}, {"parameters", json::object()}, {"measurements", json::object()}},
                   {{"id", 9}, {"parameters", json::object()}, {"measurements", json::object()}}});
  j["present"] = {{1, 1}, {0, 1}};
  const std::string text = j.dump();
  std::string bytes = "EMBODYDB";
  const auto put = [&](const void* data, size_t n) {
    bytes.append(static_cast<const char*>(data), n);
  };
  const uint32_t version = 1, size = static_cast<uint32_t>(text.size());
  put(&version, 4);
  put(&size, 4);
  bytes += text;
  const int32_t triangles[12] = {0, 1, 2, 0, 3, 1, 1, 3, 2, 2, 3, 0}, full[4] = {10, 11, 12, 13};
  put(triangles, sizeof(triangles));
  put(full, sizeof(full));
  for (int pair = 0; pair < 3; ++pair) {
    const Vertices mesh = tinyMesh(pair);
    for (int i = 0; i < 12; ++i) {
      const float f = static_cast<float>(mesh.data()[i]);
      put(&f, 4);
    }
    for (const auto& q : tinyPose(pair)) {
      for (double c : {q.x(), q.y(), q.z(), q.w()}) {
        const float f = static_cast<float>(c);
        put(&f, 4);
      }
    }
  }
  const fs::path file = writeBytes(testing::scratchDir() / "v1.embodydb", bytes);
  const Database db = readDatabase(file);
  EXPECT_EQ(db.header.version, 1u);
  EXPECT_FALSE(db.hasKeypoints());
  EXPECT_EQ(db.header.generator, "v1 writer");
  EXPECT_EQ(db.meshes[0][1], tinyMesh(1));
  EXPECT_EQ(db.meshes[1][1], tinyMesh(2));
  EXPECT_EQ(db.keypoints[1][1].rows(), 0);
  EXPECT_EQ(readDatabaseHeader(file).full_vertex, std::vector<int>({10, 11, 12, 13}));
  // The same bytes with version 4 are refused with the versions this build reads.
  bytes[8] = 4;
  EXPECT_ERROR_HAS(readDatabase(writeBytes(testing::scratchDir() / "v4.embodydb", bytes)),
                   "versions 1 to 3");
}

// Replaces the JSON header of a database file (the rest unchanged).
std::string withHeader(const std::string& bytes, const std::function<void(json&)>& edit) {
  uint32_t header_bytes;
  std::memcpy(&header_bytes, bytes.data() + 12, 4);
  json j = json::parse(bytes.substr(16, header_bytes));
  edit(j);
  const std::string text = j.dump();
  const uint32_t size = static_cast<uint32_t>(text.size());
  std::string out = bytes.substr(0, 12);
  out.append(reinterpret_cast<const char*>(&size), 4);
  return out + text + bytes.substr(16 + header_bytes);
}

TEST(DatabaseFormat, BadKeypointsAndSizesAreClearErrors) {
  const fs::path dir = testing::scratchDir();
  const std::string good = bytesOf(writeTiny(dir / "good.embodydb", tinyHeader()));
  const auto expectError = [&](const std::string& bytes, const std::string& needle) {
    const fs::path file = writeBytes(dir / "bad.embodydb", bytes);
    const std::string message = testing::errorOf([&] { readDatabase(file); });
    EXPECT_NE(message.find(needle), std::string::npos) << needle << ": " << message;
    EXPECT_NE(message.find("bad.embodydb"), std::string::npos) << message;
  };
  expectError(withHeader(good,
                         [](json& j) {
                           j["keypoint_names"] = {"nose", "nose"};
                         }),
              "'nose' appears twice");
  expectError(withHeader(good,
                         [](json& j) {
                           j["keypoint_names"] = {"nose", ""};
                         }),
              "keypoint 1 has an empty name");
  expectError(withHeader(good,
                         [](json& j) {
                           j["keypoint_names"] = {1, 2};
                         }),
              "'keypoint_names' has the wrong type");
  expectError(withHeader(good, [](json& j) { j.erase("keypoint_names"); }),
              "lacks field 'keypoint_names'");
  expectError(withHeader(good,
                         [](json& j) {
                           j["keypoint_names"] = json::array();
                           for (int k = 0; k <= kMaxDatabaseKeypoints; ++k)
                             j["keypoint_names"].push_back(std::to_string(k));
                         }),
              "at most 4096");
  // One keypoint more than the blocks hold: the size no longer matches, found before
  // any pair is read.
  expectError(withHeader(good, [](json& j) { j["keypoint_names"].push_back("left_ankle"); }),
              "truncated");
  expectError(withHeader(good, [](json& j) { j["keypoint_names"].erase(1); }), "trailing bytes");
  // A huge vertex count in a small file is refused before allocation.
  expectError(withHeader(good, [](json& j) { j["vertex_count"] = 2000000000; }), "truncated");
  expectError(good.substr(0, good.size() - 4), "truncated");
  // A keypoint that is not finite.
  std::string nan = good;
  const float bad = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(nan.data() + nan.size() - 4, &bad, 4);
  expectError(nan, "not finite");
  // The writer checks the keypoint count of every pair.
  DatabaseWriter writer(dir / "w.embodydb", tinyHeader());
  EXPECT_ERROR_HAS(writer.append(tinyMesh(0), tinyPose(0), Vertices::Zero(3, 3)),
                   "3 keypoints, the header names 2");
  EXPECT_ERROR_HAS(writer.append(tinyMesh(0), tinyPose(0)), "0 keypoints, the header names 2");
}

TEST(DatabaseFormat, ABadRigIsRefusedNamingTheFileAndWhat) {
  const fs::path dir = testing::scratchDir();
  DatabaseHeader h = riggedHeader();
  h.rig.skin_weight[2] = 0.5f;  // vertex 2's weights sum to 1.25
  EXPECT_ERROR_HAS(DatabaseWriter(dir / "w.embodydb", h), "vertex 2");
  h = riggedHeader();
  h.keypoint_names = {nodeKeypointName("hips"), "left_knee"};
  EXPECT_ERROR_HAS(DatabaseWriter(dir / "w.embodydb", h), "node 'arm' has no keypoint 'node:arm'");
  const std::string good = bytesOf(writeTiny(dir / "rig_good.embodydb", riggedHeader()));
  const auto expectError = [&](const std::function<void(json&)>& edit, const std::string& needle) {
    const fs::path file = writeBytes(dir / "bad_rig.embodydb", withHeader(good, edit));
    const std::string message = testing::errorOf([&] { readDatabase(file); });
    EXPECT_NE(message.find(needle), std::string::npos) << needle << ": " << message;
    EXPECT_NE(message.find("bad_rig.embodydb"), std::string::npos) << message;
  };
  expectError([](json& j) { j["rig"]["nodes"][1]["parent"] = 1; }, "parents come before");
  expectError([](json& j) { j["rig"]["nodes"][0]["bone"] = 5; }, "has bone 5 of 2");
  expectError([](json& j) { j["rig"]["skin"]["node"][0] = 7; }, "vertex 0");
  expectError([](json& j) { j["rig"]["skin"]["offset"] = {0, 1}; }, "rows for 4 vertices");
  expectError([](json& j) { j["rig"]["bone_count"] = 3; }, "3 bones, bone_names 2");
  expectError([](json& j) { j["rig"].erase("skin"); }, "field 'rig' is malformed");
}

}  // namespace
}  // namespace embody
