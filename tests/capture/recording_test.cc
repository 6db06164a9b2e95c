// The sidecar format on its own: round trips and the errors of readRecording.
#include "capture/recording.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "tests/capture/clip.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

using nlohmann::json;
using testing::ClipSpec;

Recording fullRecording(const ClipSpec& spec = {}) {
  Recording rec = testing::clipHeader(spec);
  rec.video = "clip.mkv";
  rec.mask_video = "clip_mask.mkv";
  rec.subject->rest_mesh = "meshes/clip_rest.ply";
  rec.frame_count = spec.frames;
  for (int i = 0; i < spec.frames; ++i) {
    rec.frames.push_back(testing::clipTruth(spec, i));
    rec.frames.back().index = i;
  }
  return rec;
}

void expectSameMatrix(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  ASSERT_EQ(a.rows(), b.rows());
  ASSERT_EQ(a.cols(), b.cols());
  for (int r = 0; r < a.rows(); ++r)
    for (int c = 0; c < a.cols(); ++c) EXPECT_EQ(a(r, c), b(r, c)) << "(" << r << "," << c << ")";
}

// The JSON of a valid sidecar, for tests that break one field.
json validJson(const std::filesystem::path& dir) {
  writeRecording(fullRecording({.frames = 3}), dir / "base.json");
  return json::parse(testing::readText(dir / "base.json"));
}

// readRecording's message for `j`, or "" when it does not throw.
std::string errorFor(const std::filesystem::path& file, const json& j) {
  testing::writeText(file, j.dump());
  try {
    readRecording(file);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Recording, RoundTripsEveryFieldExactly) {
  const auto dir = testing::scratchDir();
  const Recording in = fullRecording();
  writeRecording(in, dir / "clip.json");
  const Recording out = readRecording(dir / "clip.json");

  EXPECT_EQ(out.sidecar, dir / "clip.json");
  EXPECT_EQ(out.video, in.video);
  EXPECT_EQ(out.mask_video, in.mask_video);
  EXPECT_EQ(out.fps, in.fps);
  EXPECT_EQ(out.width, in.width);
  EXPECT_EQ(out.height, in.height);
  EXPECT_EQ(out.frame_count, in.frame_count);
  EXPECT_EQ(out.generator, in.generator);
  expectSameMatrix(out.camera.K, in.camera.K);
  EXPECT_EQ(out.camera.distortion, in.camera.distortion);
  expectSameMatrix(out.camera.cam_from_floor.matrix(), in.camera.cam_from_floor.matrix());

  ASSERT_TRUE(out.subject.has_value());
  EXPECT_EQ(out.subject->parameters, in.subject->parameters);
  EXPECT_EQ(out.subject->parameters["modifiers"]["torso/scale-vert"], -0.125);
  EXPECT_EQ(out.subject->clothes, in.subject->clothes);
  EXPECT_EQ(out.subject->rest_mesh, "meshes/clip_rest.ply");
  const SubjectMeasurements& m = out.subject->measurements;
  EXPECT_EQ(m.height_m, in.subject->measurements.height_m);
  EXPECT_EQ(m.weight_kg, in.subject->measurements.weight_kg);
  EXPECT_EQ(m.chest_girth_m, in.subject->measurements.chest_girth_m);
  EXPECT_EQ(m.waist_girth_m, in.subject->measurements.waist_girth_m);
  EXPECT_EQ(m.hip_girth_m, in.subject->measurements.hip_girth_m);
  EXPECT_EQ(out.joint_names, in.joint_names);

  ASSERT_EQ(out.frames.size(), in.frames.size());
  for (size_t i = 0; i < in.frames.size(); ++i) {
    SCOPED_TRACE("frame " + std::to_string(i));
    const FrameTruth& a = in.frames[i];
    const FrameTruth& b = out.frames[i];
    EXPECT_EQ(b.index, static_cast<int64_t>(i));
    EXPECT_EQ(b.time_s, a.time_s);
    ASSERT_EQ(b.cam_from_floor.has_value(), a.cam_from_floor.has_value());
    if (a.cam_from_floor) expectSameMatrix(b.cam_from_floor->matrix(), a.cam_from_floor->matrix());
    ASSERT_TRUE(b.root_position_m.has_value());
    expectSameMatrix(*b.root_position_m, *a.root_position_m);
    ASSERT_EQ(b.pose.size(), a.pose.size());
    for (const auto& [bone, q] : a.pose) {
      ASSERT_TRUE(b.pose.count(bone)) << bone;
      expectSameMatrix(b.pose.at(bone).coeffs(), q.coeffs());
    }
    ASSERT_EQ(b.joints_3d.size(), 3u);
    ASSERT_EQ(b.joints_2d.size(), 3u);
    for (int j = 0; j < 3; ++j) {
      expectSameMatrix(b.joints_3d[j], a.joints_3d[j]);
      expectSameMatrix(b.joints_2d[j], a.joints_2d[j]);
    }
  }
}

TEST(Recording, LiveRecordingWithoutTruthRoundTrips) {
  const auto dir = testing::scratchDir();
  Recording in;
  in.video = "live.mkv";
  in.fps = 25;
  in.width = 640;
  in.height = 480;
  in.camera.K << 500, 0, 319.5, 0, 500, 239.5, 0, 0, 1;
  in.frame_count = 2;
  in.frames.resize(2);
  in.frames[1].index = 1;
  in.frames[1].time_s = 0.041;
  writeRecording(in, dir / "live.json");

  const std::string text = testing::readText(dir / "live.json");
  EXPECT_EQ(text.find("subject"), std::string::npos) << "no truth was given, none is written";
  EXPECT_EQ(text.find("joints_3d"), std::string::npos);
  const Recording out = readRecording(dir / "live.json");
  EXPECT_FALSE(out.subject.has_value());
  EXPECT_TRUE(out.mask_video.empty());
  EXPECT_TRUE(out.camera.distortion.empty());
  ASSERT_EQ(out.frames.size(), 2u);
  EXPECT_EQ(out.frames[1].time_s, 0.041);
  EXPECT_FALSE(out.frames[1].cam_from_floor.has_value());
  EXPECT_FALSE(out.frames[1].root_position_m.has_value());
  EXPECT_TRUE(out.frames[1].pose.empty());
  EXPECT_TRUE(out.frames[1].joints_3d.empty());
}

TEST(Recording, SidecarIsOneLinePerFrame) {
  const auto dir = testing::scratchDir();
  writeRecording(fullRecording({.frames = 4}), dir / "clip.json");
  const std::string text = testing::readText(dir / "clip.json");
  size_t frame_lines = 0;
  for (size_t pos = 0; (pos = text.find("\n    {\"index\":", pos)) != std::string::npos; ++pos)
    ++frame_lines;
  EXPECT_EQ(frame_lines, 4u);
  EXPECT_EQ(text.rfind("{\n  \"format\": \"embody-recording\",\n  \"version\": 1,", 0), 0u);
}

TEST(Recording, MissingSidecarNamesTheFile) {
  const auto file = testing::scratchDir() / "nothing.json";
  try {
    readRecording(file);
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
  }
}

TEST(Recording, NotJsonIsAnError) {
  const auto file = testing::scratchDir() / "bad.json";
  testing::writeText(file, "{\"format\": \"embody-recording\", ");
  try {
    readRecording(file);
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not valid JSON"), std::string::npos) << e.what();
  }
}

TEST(Recording, WrongFormatOrVersionIsNamed) {
  const auto dir = testing::scratchDir();
  const json valid = validJson(dir);
  const auto file = dir / "broken.json";

  json j = valid;
  j["format"] = "something-else";
  std::string error = errorFor(file, j);
  EXPECT_NE(error.find("'format'"), std::string::npos) << error;
  EXPECT_NE(error.find(file.string()), std::string::npos) << error;

  j = valid;
  j.erase("format");
  error = errorFor(file, j);
  EXPECT_NE(error.find("not an embody recording"), std::string::npos) << error;

  j = valid;
  j["version"] = 2;
  error = errorFor(file, j);
  EXPECT_NE(error.find("'version' is 2"), std::string::npos) << error;

  j = valid;
  j["version"] = "1";
  error = errorFor(file, j);
  EXPECT_NE(error.find("'version' must be an integer"), std::string::npos) << error;

  j = valid;
  j["units"] = "inches";
  error = errorFor(file, j);
  EXPECT_NE(error.find("'units'"), std::string::npos) << error;
}

TEST(Recording, MissingRequiredFieldIsNamed) {
  const auto dir = testing::scratchDir();
  const json valid = validJson(dir);
  const auto file = dir / "broken.json";
  ASSERT_EQ(errorFor(file, valid), "") << "the base sidecar must be valid";
  for (const char* field :
       {"version", "units", "video", "fps", "width", "height", "frame_count", "camera", "frames"}) {
    json j = valid;
    j.erase(field);
    const std::string error = errorFor(file, j);
    EXPECT_NE(error.find(std::string("'") + field + "' is missing"), std::string::npos)
        << field << ": " << error;
    EXPECT_NE(error.find(file.string()), std::string::npos) << error;
  }
  for (const char* field : {"K", "cam_from_floor"}) {
    json j = valid;
    j["camera"].erase(field);
    const std::string error = errorFor(file, j);
    EXPECT_NE(error.find(std::string("'camera.") + field + "' is missing"), std::string::npos)
        << error;
  }
  for (const char* field : {"index", "time_s"}) {
    json j = valid;
    j["frames"][2].erase(field);
    const std::string error = errorFor(file, j);
    EXPECT_NE(error.find(std::string("'frames[2].") + field + "' is missing"), std::string::npos)
        << error;
  }
}

TEST(Recording, MistypedFieldIsNamed) {
  const auto dir = testing::scratchDir();
  const json valid = validJson(dir);
  const auto file = dir / "broken.json";
  struct Case {
    std::function<void(json&)> edit;
    std::string expected;
  };
  const Case cases[] = {
      {[](json& j) { j["fps"] = "30"; }, "'fps' must be a number"},
      {[](json& j) { j["fps"] = 0; }, "'fps' must be positive"},
      {[](json& j) { j["width"] = 160.5; }, "'width' must be an integer"},
      {[](json& j) { j["height"] = -4; }, "'height' must be between"},
      {[](json& j) { j["video"] = 3; }, "'video' must be a string"},
      {[](json& j) { j["video"] = "/abs/clip.mkv"; }, "'video' must be relative"},
      {[](json& j) { j["video"] = "clip_%06d_%d.png"; }, "'video' must contain only one '%'"},
      {[](json& j) { j["mask_video"] = "clip_%s.png"; }, "'mask_video' must contain exactly one"},
      {[](json& j) {
         j["camera"]["K"][1] = {0, 1};
       },
       "'camera.K' must be a 3x3 matrix"},
      {[](json& j) {
         j["camera"]["K"][2] = {0, 0, 2};
       },
       "'camera.K' must have last row"},
      {[](json& j) {
         j["camera"]["distortion"] = {0.1, 0.2, 0.3};
       },
       "'camera.distortion' must have 0, 4, 5, 8, 12 or 14"},
      {[](json& j) { j["camera"]["cam_from_floor"][0][0] = 2.0; },
       "'camera.cam_from_floor' must be rigid"},
      {[](json& j) { j["subject"]["measurements"]["height_m"] = -1.7; },
       "'subject.measurements.height_m' must be positive"},
      {[](json& j) {
         j["subject"]["clothes"] = {"shirt", 3};
       },
       "'subject.clothes[1]' must be a string"},
      {[](json& j) {
         j["subject"]["parameters"] = {1, 2};
       },
       "'subject.parameters' must be an object"},
      {[](json& j) { j["joint_names"] = "head"; }, "'joint_names' must be an array"},
      {[](json& j) {
         j["frames"][2]["joints_3d"][1] = {1, 2};
       },
       "'frames[2].joints_3d[1]' must be an array of 3 numbers"},
      {[](json& j) { j["frames"][1]["joints_2d"].erase(0); },
       "'frames[1].joints_2d' has 2 entries, but joint_names has 3"},
      {[](json& j) {
         j["frames"][0]["pose"]["root"] = {0, 0, 0, 2};
       },
       "'frames[0].pose.root' must be a unit quaternion"},
      {[](json& j) { j["frames"][1]["index"] = 7; }, "'frames[1].index' is 7, must equal"},
      {[](json& j) { j["frames"][2]["time_s"] = -1.0; }, "'frames[2].time_s' goes backwards"},
      {[](json& j) { j["frames"][1]["cam_from_floor"] = "identity"; },
       "'frames[1].cam_from_floor' must be a 3x4 matrix"},
      {[](json& j) { j["frame_count"] = 4; }, "'frames' has 3 entries, but frame_count is 4"},
      {[](json& j) { j["frames"].erase(2); }, "'frames' has 2 entries, but frame_count is 3"},
  };
  for (const Case& c : cases) {
    json j = valid;
    c.edit(j);
    const std::string error = errorFor(file, j);
    EXPECT_NE(error.find(c.expected), std::string::npos)
        << "expected \"" << c.expected << "\" in \"" << error << "\"";
  }
}

TEST(Recording, NullMeansAbsentForOptionalFields) {
  const auto dir = testing::scratchDir();
  json j = validJson(dir);
  j["subject"] = nullptr;
  j["mask_video"] = nullptr;
  testing::writeText(dir / "nulls.json", j.dump());
  const Recording rec = readRecording(dir / "nulls.json");
  EXPECT_FALSE(rec.subject.has_value());
  EXPECT_TRUE(rec.mask_video.empty());
}

TEST(Recording, WriteRefusesWhatWouldNotReadBack) {
  const auto dir = testing::scratchDir();
  Recording rec = fullRecording({.frames = 3});
  rec.frames[1].joints_3d[0].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(writeRecording(rec, dir / "nan.json"), Error);
  EXPECT_FALSE(std::filesystem::exists(dir / "nan.json"));

  rec = fullRecording({.frames = 3});
  rec.frame_count = 5;
  try {
    writeRecording(rec, dir / "count.json");
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("frame_count"), std::string::npos) << e.what();
  }
}

TEST(Recording, CameraAtUsesTheFramesOwnCameraWhenItHasOne) {
  const ClipSpec spec;
  const Recording rec = fullRecording(spec);
  ASSERT_TRUE(rec.frames[5].cam_from_floor.has_value());
  ASSERT_FALSE(rec.frames[4].cam_from_floor.has_value());

  const PinholeCamera still = cameraAt(rec, 4);
  EXPECT_EQ(still.width, spec.width);
  EXPECT_EQ(still.height, spec.height);
  expectSameMatrix(still.K, rec.camera.K);
  expectSameMatrix(still.cam_from_world.matrix(), rec.camera.cam_from_floor.matrix());
  const PinholeCamera moved = cameraAt(rec, 5);
  expectSameMatrix(moved.cam_from_world.matrix(), rec.frames[5].cam_from_floor->matrix());
  EXPECT_GT((moved.center_in_world() - still.center_in_world()).norm(), 0.01);

  // The floor is y = 0 and the camera is 1.45 m above it.
  EXPECT_NEAR(still.center_in_world().y(), 1.45, 1e-12);
  // joints_2d of the test clip are projections with the static camera.
  EXPECT_LT((still.project(rec.frames[4].joints_3d[1]) - rec.frames[4].joints_2d[1]).norm(), 1e-9);
  EXPECT_THROW(cameraAt(rec, spec.frames), Error);
  EXPECT_THROW(cameraAt(rec, -1), Error);
}

TEST(Recording, ResolveIsRelativeToTheSidecar) {
  Recording rec;
  rec.sidecar = "/data/clips/walk.json";
  EXPECT_EQ(rec.resolve("walk.mkv"), std::filesystem::path("/data/clips/walk.mkv"));
  EXPECT_EQ(rec.resolve("meshes/walk.ply"), std::filesystem::path("/data/clips/meshes/walk.ply"));
}

}  // namespace
}  // namespace embody

namespace embody {
namespace {

// The example of docs/recording-format.md is a valid sidecar, and its numbers agree.
TEST(RecordingFormatDoc, ExampleParses) {
  const std::string doc =
      testing::readText(std::filesystem::path(EMBODY_SOURCE_DIR) / "docs/recording-format.md");
  ASSERT_FALSE(doc.empty()) << "docs/recording-format.md is missing";
  EXPECT_NE(doc.find("version 1"), std::string::npos);
  const size_t begin = doc.find("```json\n");
  ASSERT_NE(begin, std::string::npos) << "no ```json example";
  const size_t end = doc.find("```", begin + 8);
  ASSERT_NE(end, std::string::npos);
  const auto file = testing::scratchDir() / "example.json";
  testing::writeText(file, doc.substr(begin + 8, end - begin - 8));

  const Recording rec = readRecording(file);
  EXPECT_EQ(rec.frame_count, 2);
  ASSERT_TRUE(rec.subject.has_value());
  EXPECT_EQ(rec.subject->measurements.height_m, 1.72);
  const PinholeCamera camera = cameraAt(rec, 0);
  EXPECT_NEAR((camera.center_in_world() - Eigen::Vector3d(0, 1.3, 3.6)).norm(), 0, 1e-12);
  for (int j = 0; j < 2; ++j)
    EXPECT_LT((camera.project(rec.frames[0].joints_3d[j]) - rec.frames[0].joints_2d[j]).norm(),
              1e-3)
        << rec.joint_names[j];
  EXPECT_NEAR(cameraAt(rec, 1).center_in_world().x(), 0.05, 1e-12);
}

}  // namespace
}  // namespace embody
