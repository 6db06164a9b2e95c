// The registered database: determinism, missing pairs, per-subject pose variation, and
// the file format's errors.
#include "model/database.h"

#include <gtest/gtest.h>

#include <fstream>

#include "body/keypoints.h"
#include "body/paths.h"
#include "core/error.h"
#include "synth/database_builder.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

namespace fs = std::filesystem;

const MakehumanData& data() { return testing::makehuman(); }

DatabaseOptions smallOptions() {
  DatabaseOptions options;
  options.subjects = 4;
  options.poses = 6;
  options.seed = 5;
  return options;
}

std::string bytesOf(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(Database, RoundTripsAndIsDeterministic) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const fs::path dir = testing::scratchDir();
  const DatabaseReport report = buildDatabase(data(), smallOptions(), dir / "a.embodydb");
  buildDatabase(data(), smallOptions(), dir / "b.embodydb");
  EXPECT_EQ(report.pairs, 24);
  EXPECT_EQ(bytesOf(dir / "a.embodydb"), bytesOf(dir / "b.embodydb"));

  const Database db = readDatabase(dir / "a.embodydb");
  EXPECT_EQ(db.header.subjects.size(), 4u);
  ASSERT_EQ(db.header.pose_names.size(), 6u);
  EXPECT_EQ(db.header.pose_names[0], "rest");
  EXPECT_EQ(db.header.resolution, "tracking");
  EXPECT_EQ(db.header.bone_names.size(), 163u);
  const int n = db.header.vertex_count;
  EXPECT_GT(n, 2000);
  EXPECT_LT(n, 8000);
  EXPECT_EQ(db.header.triangles.maxCoeff(), n - 1);
  // The rest-pose mesh of a subject is its shaped body at the tracking vertices.
  const ShapedBody body = shapeBody(data(), report.subjects[0].shape);
  for (int v = 0; v < n; v += 101) {
    const Eigen::RowVector3d expected = body.rest_vertices.row(db.header.full_vertex[v]);
    EXPECT_LT((db.meshes[0][0].row(v) - expected).norm(), 1e-6);
  }
  // COCO's keypoints of every pair (body/keypoints.h; the model's tests check what they
  // are), in the rest pose within the body's bounding box.
  // Then the rig's nodes (model/skeleton_rig.h): MakeHuman's skeleton and skin.
  ASSERT_FALSE(db.header.rig.empty());
  const size_t K = 17 + db.header.rig.nodes.size();
  ASSERT_EQ(db.header.keypoint_names.size(), K);
  EXPECT_EQ(std::vector<std::string>(db.header.keypoint_names.begin(),
                                     db.header.keypoint_names.begin() + 17),
            cocoKeypointNames());
  EXPECT_EQ(db.header.keypoint_names[17], nodeKeypointName(db.header.rig.nodes[0].name));
  EXPECT_EQ(db.header.rig.nodes.size(), data().skeleton.nodes.size());
  EXPECT_EQ(db.header.rig.vertexCount(), n);
  for (size_t s = 0; s < db.keypoints.size(); ++s) {
    for (size_t p = 0; p < db.keypoints[s].size(); ++p)
      EXPECT_EQ(db.keypoints[s][p].rows(), static_cast<Eigen::Index>(K));
  }
  // A node's rest keypoint is the fitted skeleton's node.
  for (size_t i = 0; i < db.header.rig.nodes.size(); i += 17)
    EXPECT_LT((db.keypoints[0][0].row(17 + i) - body.joint_rest.row(i)).norm(), 1e-6) << i;
  const Vertices& mesh = db.meshes[0][0];
  for (int k = 0; k < 17; ++k) {
    for (int c = 0; c < 3; ++c) {
      EXPECT_GE(db.keypoints[0][0](k, c), mesh.col(c).minCoeff()) << k;
      EXPECT_LE(db.keypoints[0][0](k, c), mesh.col(c).maxCoeff()) << k;
    }
  }
  // A subject's measurements are stored with it.
  EXPECT_NE(db.header.subjects[0].measurements_json.find("height_m"), std::string::npos);
}

TEST(Database, SubjectsDoTheSamePoseDifferently) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const fs::path file = testing::scratchDir() / "db.embodydb";
  buildDatabase(data(), smallOptions(), file);
  const Database db = readDatabase(file);
  const int upperarm = data().skeleton.findBone("upperarm01.L");
  for (size_t p = 1; p < db.header.pose_names.size(); ++p) {
    const auto& a = db.poses[0][p][upperarm];
    const auto& b = db.poses[1][p][upperarm];
    const double degrees = a.angularDistance(b) * 180 / M_PI;
    EXPECT_GT(degrees, 0.5) << db.header.pose_names[p];
    EXPECT_LT(degrees, 30) << db.header.pose_names[p];
  }
  // The rest pose is the exact reference for everyone.
  for (const auto& q : db.poses[2][0]) EXPECT_NEAR(q.w(), 1.0, 1e-6);
}

TEST(Database, DropsPairsButNoSubject) {
  EMBODY_REQUIRE_MAKEHUMAN();
  DatabaseOptions options = smallOptions();
  options.subjects = 10;
  options.poses = 10;
  options.drop_fraction = 0.3;
  const fs::path file = testing::scratchDir() / "db.embodydb";
  const DatabaseReport report = buildDatabase(data(), options, file);
  const Database db = readDatabase(file);
  EXPECT_EQ(db.header.presentCount(), report.pairs);
  EXPECT_GT(report.pairs, 50);
  EXPECT_LT(report.pairs, 90);
  for (size_t s = 0; s < db.meshes.size(); ++s) {
    int present = 0;
    for (size_t p = 0; p < db.meshes[s].size(); ++p) {
      EXPECT_EQ(db.meshes[s][p].rows() > 0, db.header.present[s][p] != 0);
      present += db.header.present[s][p];
    }
    EXPECT_GT(present, 0) << "subject " << s;
  }
}

TEST(Database, TooManyPosesIsAClearError) {
  EMBODY_REQUIRE_MAKEHUMAN();
  DatabaseOptions options = smallOptions();
  options.poses = 500;
  try {
    buildDatabase(data(), options, testing::scratchDir() / "db.embodydb");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--poses 500"), std::string::npos) << e.what();
  }
}

TEST(Database, CorruptFilesAreClearErrors) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const fs::path dir = testing::scratchDir();
  buildDatabase(data(), smallOptions(), dir / "good.embodydb");
  const std::string good = bytesOf(dir / "good.embodydb");
  auto expectError = [&](const std::string& bytes, const std::string& needle) {
    const fs::path file = dir / "bad.embodydb";
    std::ofstream(file, std::ios::binary) << bytes;
    try {
      readDatabase(file);
      ADD_FAILURE() << "accepted a database with " << needle;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bad.embodydb"), std::string::npos) << e.what();
    }
  };
  expectError("NOTADB" + good.substr(6), "not an embody database");
  std::string version = good;
  version[8] = 9;
  expectError(version, "version 9");
  expectError(good.substr(0, good.size() - 100), "truncated");
  expectError(good + "x", "trailing bytes");
  EXPECT_THROW(readDatabase(dir / "missing.embodydb"), Error);
}

TEST(Database, MocapFramesArePoses) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_SHARED_DATA();
  DatabaseOptions options = smallOptions();
  options.mocap_dir = testing::sharedDataDir() / "mocap";
  options.frames_per_clip = 3;
  const auto names = databasePoseNames(data(), options);
  // rest + 37 MakeHuman poses + 3 frames from each clip but the held-out one.
  ASSERT_EQ(names.size(), 1u + 37u + 2u * 3u);
  for (const auto& name : names) EXPECT_EQ(name.find("cmu_12_03"), std::string::npos);
  const ShapedBody body = shapeBody(data(), {});
  const BodyPose pose = subjectPose(data(), options, names.back(), 0, body.joint_rest);
  EXPECT_GT(pose.bone_rotations[data().skeleton.findBone("upperleg01.L")].angularDistance(
                Eigen::Quaterniond::Identity()),
            0.05);
}

}  // namespace
}  // namespace embody
