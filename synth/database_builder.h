// `embody database`: a registered database of N subjects x M poses from the synthetic
// world, deterministic from a seed. Subjects come from synth/population.h; poses are the
// rest pose, MakeHuman's 37 poses and frames of CMU motion, each done a little
// differently by every subject (a random rotation of every major joint), as real people
// do when asked for the same pose. Written in the format of model/database.h, with
// COCO's 17 keypoints of every pair (body/keypoints.h) as skeleton truth, and the rig that
// posed them (MakeHuman's skeleton and skin weights, model/skeleton_rig.h) with every
// node's posed position as a keypoint.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "body/body.h"
#include "model/topology.h"
#include "synth/population.h"

namespace embody {

struct DatabaseOptions {
  int subjects = 100;
  int poses = 38;  // the first `poses` of databasePoseNames()
  uint64_t seed = 1;
  double drop_fraction = 0.0;    // share of (subject, pose) pairs left out (missing scans)
  double pose_jitter_deg = 5.0;  // s.d. of each axis of the per-subject joint rotation
  bool full_resolution = false;  // the 13380-vertex body instead of the tracking mesh
  TrackingTopologyOptions topology;
  PopulationOptions population;  // subjects and seed are taken from above
  // CMU clips (BVH) to sample frames from, and how many frames per clip; the held-out
  // clip is never used here (it tests novel poses).
  std::filesystem::path mocap_dir;
  std::string held_out_clip = "cmu_12_03";
  int frames_per_clip = 20;
  void Check() const;
};

// The pose list: "rest", the package's poses in name order, then "<clip>@<frame>" for
// the sampled mocap frames (when mocap_dir holds clips).
std::vector<std::string> databasePoseNames(const MakehumanData& data,
                                           const DatabaseOptions& options);

// The bones that get per-subject variation (spine, neck, head, clavicles, arms, legs, feet).
std::vector<int> variedBones(const Skeleton& skeleton);

// The pose `name` of the list, done by one subject: exact for "rest", otherwise with the
// subject's own random variation. `joint_rest` is the subject's fitted skeleton.
BodyPose subjectPose(const MakehumanData& data, const DatabaseOptions& options,
                     const std::string& name, int subject_id, const Vertices& joint_rest);

struct DatabaseReport {
  std::vector<Subject> subjects;
  int pairs = 0;
  double population_seconds = 0, meshes_seconds = 0;
};

// Builds and writes the database. `progress(stage, done, total)` reports both stages.
DatabaseReport buildDatabase(const MakehumanData& data, const DatabaseOptions& options,
                             const std::filesystem::path& out,
                             const std::function<void(const char*, int, int)>& progress = {});

}  // namespace embody
