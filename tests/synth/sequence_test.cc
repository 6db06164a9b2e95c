// Synthetic recordings: what `embody render` writes replays through the capture layer
// with ground truth that agrees with its own images.
#include "synth/sequence.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "body/paths.h"
#include "capture/frame_source.h"
#include "capture/ply.h"
#include "capture/recording.h"
#include "core/error.h"
#include "tests/support/test_data.h"
#include "tracker/silhouette.h"

namespace embody {
namespace {

namespace fs = std::filesystem;

const MakehumanData& data() { return testing::makehuman(); }

SequenceOptions smallSequence() {
  SequenceOptions options;
  options.width = 320;
  options.height = 240;
  options.focal_px = 260;
  options.pose_chain = {"rest", "tpose"};
  options.frames_per_pose = 4;
  options.clothes = {"male_casualsuit01"};
  return options;
}

TEST(Sequence, RecordingReplaysWithConsistentTruth) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const fs::path sidecar = testing::scratchDir() / "clip.json";
  const SequenceReport report = renderSequence(data(), smallSequence(), sidecar);
  EXPECT_EQ(report.frames, 5);  // 4 interpolated frames + the last key

  const Recording recording = readRecording(sidecar);
  EXPECT_EQ(recording.frame_count, 5);
  ASSERT_TRUE(recording.subject.has_value());
  EXPECT_NEAR(*recording.subject->measurements.height_m, 1.659, 0.01);
  EXPECT_EQ(recording.joint_names.size(), recordedJoints().size());
  // The camera is 1.3 m above the floor, 3.6 m in front of the subject.
  const Eigen::Vector3d eye = recording.camera.cam_from_floor.inverse().translation();
  EXPECT_NEAR(eye.y(), 1.3, 1e-9);
  EXPECT_NEAR(eye.z(), 3.6, 1e-9);
  // The rest mesh stands on the floor.
  const Mesh rest = readPly(recording.resolve(recording.subject->rest_mesh));
  EXPECT_EQ(rest.vertices.rows(), 13380);
  EXPECT_NEAR(rest.vertices.col(1).minCoeff(), 0.0, 1e-5);

  std::unique_ptr<FrameSource> source;
  ASSERT_TRUE(openRecording(sidecar, source).ok());
  Frame frame;
  Silhouette silhouette;
  int frames = 0;
  while (source->read(frame).ok()) {
    const FrameTruth* truth = frameTruthOf(*source);
    const cv::Mat* mask = maskOf(*source);
    ASSERT_TRUE(truth && mask);
    ASSERT_EQ(extractSilhouette(*mask, {}, silhouette), SilhouetteStatus::kOk);
    EXPECT_FALSE(silhouette.touches_border);
    const PinholeCamera camera = cameraAt(recording, frame.index);
    for (size_t j = 0; j < truth->joints_3d.size(); ++j) {
      const Eigen::Vector2d px = camera.project(truth->joints_3d[j]);
      EXPECT_LT((px - truth->joints_2d[j]).norm(), 1e-6);
      // Every joint but the toes projects inside the person's silhouette.
      if (recording.joint_names[j].find("toe") != std::string::npos) continue;
      cv::Mat grown;
      cv::dilate(*mask, grown, cv::Mat(), {-1, -1}, 3);
      EXPECT_GT(grown.at<uint8_t>(cvRound(px.y()), cvRound(px.x())), 0)
          << recording.joint_names[j] << " frame " << frame.index;
    }
    ++frames;
  }
  EXPECT_EQ(frames, 5);
  // The T-pose at the end is wider than the A-pose at the start.
  const auto& first = recording.frames.front().joints_2d;
  const auto& last = recording.frames.back().joints_2d;
  const int lw = 7, rw = 10;  // left and right wrists in recordedJoints()
  EXPECT_EQ(recording.joint_names[lw], "left_wrist");
  EXPECT_GT(std::abs(last[lw].x() - last[rw].x()), 1.3 * std::abs(first[lw].x() - first[rw].x()));
}

TEST(Sequence, IsDeterministic) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const fs::path dir = testing::scratchDir();
  SequenceOptions options = smallSequence();
  options.writer.storage = RecordingWriterOptions::Storage::kPngFrames;
  options.render.noise_sigma = 3;
  renderSequence(data(), options, dir / "a.json");
  renderSequence(data(), options, dir / "b.json");
  std::unique_ptr<FrameSource> a, b;
  ASSERT_TRUE(openRecording(dir / "a.json", a).ok());
  ASSERT_TRUE(openRecording(dir / "b.json", b).ok());
  Frame fa, fb;
  while (a->read(fa).ok()) {
    ASSERT_TRUE(b->read(fb).ok());
    EXPECT_EQ(cv::norm(fa.image, fb.image, cv::NORM_INF), 0.0) << "frame " << fa.index;
  }
}

TEST(Sequence, OrbitingCameraMovesAndPersonLeavingTheFrameIsSeen) {
  EMBODY_REQUIRE_MAKEHUMAN();
  SequenceOptions options = smallSequence();
  options.orbit_deg = 90;
  options.camera_distance_m = 1.2;  // so close that the person is cut by the image border
  const fs::path sidecar = testing::scratchDir() / "orbit.json";
  renderSequence(data(), options, sidecar);
  const Recording recording = readRecording(sidecar);
  ASSERT_TRUE(recording.frames.front().cam_from_floor && recording.frames.back().cam_from_floor);
  const Eigen::Vector3d first = recording.frames.front().cam_from_floor->inverse().translation();
  const Eigen::Vector3d last = recording.frames.back().cam_from_floor->inverse().translation();
  EXPECT_NEAR(first.z(), 1.2, 1e-9);  // in front...
  EXPECT_NEAR(last.x(), 1.2, 1e-9);   // ...then at the subject's left
  std::unique_ptr<FrameSource> source;
  ASSERT_TRUE(openRecording(sidecar, source).ok());
  Frame frame;
  Silhouette silhouette;
  ASSERT_TRUE(source->read(frame).ok());
  extractSilhouette(*maskOf(*source), {}, silhouette);
  EXPECT_TRUE(silhouette.touches_border);
}

TEST(Sequence, FollowsABvhClip) {
  EMBODY_REQUIRE_MAKEHUMAN();
  EMBODY_REQUIRE_SHARED_DATA();
  SequenceOptions options = smallSequence();
  options.bvh = testing::sharedDataDir() / "mocap/cmu_02_02.bvh";
  options.bvh_frame_step = 20;
  options.azimuth_deg = 90;
  options.camera_distance_m = 5;
  const fs::path sidecar = testing::scratchDir() / "walk.json";
  EXPECT_EQ(renderSequence(data(), options, sidecar).frames, 15);  // 299 frames, every 20th
  const Recording recording = readRecording(sidecar);
  // The walker's pelvis travels along z (towards +z), centred on the origin.
  const double z0 = recording.frames.front().root_position_m->z();
  const double z1 = recording.frames.back().root_position_m->z();
  EXPECT_GT(z1 - z0, 2.0);
  EXPECT_NEAR(z0 + z1, 0.0, 0.8);
}

TEST(Sequence, BadOptionsAreClearErrors) {
  EMBODY_REQUIRE_MAKEHUMAN();
  SequenceOptions options = smallSequence();
  options.pose_chain = {"rest", "moonwalk"};
  EXPECT_THROW(renderSequence(data(), options, testing::scratchDir() / "x.json"), Error);
  options = smallSequence();
  options.clothes = {"spacesuit"};
  EXPECT_THROW(renderSequence(data(), options, testing::scratchDir() / "x.json"), Error);
  options = smallSequence();
  options.bvh = "/nonexistent/clip.bvh";
  try {
    renderSequence(data(), options, testing::scratchDir() / "x.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/clip.bvh"), std::string::npos);
  }
  options = smallSequence();
  options.width = 0;
  EXPECT_THROW(options.Check(), Error);
}

}  // namespace
}  // namespace embody
