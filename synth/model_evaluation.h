// `embody eval model`: how well a bilinear model (model/bilinear_model.h) reconstructs and
// transfers poses of subjects it was not trained on, measured against the synthetic
// world's exact ground truth. Errors are mean vertex distances in millimetres after
// removing each mesh's mean vertex (the model's meshes are rebuilt up to a translation),
// and the 95th percentile over all vertices of all meshes of a set.
//
// The sets, for the held-out subjects H (database subjects the model was not trained on):
//  - seen: database poses (the poses the model was trained on, done by H with their own
//    per-subject variation: the database's meshes of H);
//  - novel: poses no training mesh has: frames of the held-out CMU clip (when the mocap
//    directory holds it) and MakeHuman's poses with fresh per-subject variation (a
//    jitter seed the database never used), made here for H from their shape parameters.
// Reconstruction: project a mesh of H onto the model and rebuild it. Transfer: the pose
// of subject A (projected from A's mesh) on the shape of subject B (projected from B's
// rest mesh), for A, B in H, against B's exact mesh in exactly A's bone rotations; the
// vertex-offset baseline B_rest + (A_posed - A_rest) is measured on the same pairs.
// Biometrics: each held-out subject's shape from its rest mesh, measured two ways (below).
// Keypoints: the model's keypoint regressor (BilinearModel::keypoint) on every database
// mesh of H, against the database's skeleton truth (when both exist).
// Units: millimetres for errors, centimetres / kilograms for biometrics.
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "body/makehuman.h"
#include "model/bilinear_model.h"
#include "model/database.h"

namespace embody {

struct EvaluationOptions {
  std::vector<int> held_out;        // database subject indices; empty: those not trained on
  int seen_poses_per_subject = 16;  // database poses per held-out subject, evenly spaced
  int novel_clip_frames = 8;        // frames of the held-out clip, evenly spaced
  int novel_jitter_poses = 8;       // MakeHuman poses with fresh variation, evenly spaced
  std::filesystem::path mocap_dir;  // holds <held_out_clip>.bvh; empty: no clip frames
  std::string held_out_clip = "cmu_12_03";
  double pose_jitter_deg = 5.0;      // the database's per-subject variation
  uint64_t novel_seed = 0x9e3779b9;  // the fresh variation's seed (not the database's)
  int synthesis_repeats = 200;       // for the median synthesis time
  void Check() const;
};

struct ErrorStats {
  double mean_mm = 0, p95_mm = 0;
  int meshes = 0;
};

// Mean absolute errors of body measurements over the held-out subjects, against what the
// database recorded of their rest-pose full-resolution bodies (body/measure.h).
struct BiometricErrors {
  double height_cm = 0, weight_kg = 0, chest_cm = 0, waist_cm = 0, hip_cm = 0;
  int subjects = 0;  // 0: not measured (no regressor in the model)
};

// Distances of the regressed keypoints from the database's truth, per keypoint.
struct KeypointErrors {
  std::vector<std::string> names;
  std::vector<double> mean_mm, max_mm;  // per keypoint
  double mean_mm_all = 0;               // the mean over keypoints and meshes
  int meshes = 0;  // 0: not measured (no regressor in the model, or no truth in the database)
};

struct ModelEvaluation {
  ErrorStats reconstruction_seen, transfer_seen, offset_transfer_seen;
  ErrorStats reconstruction_novel, transfer_novel, offset_transfer_novel;
  // Biometrics of each held-out subject's shape x (projected from its rest mesh): measured
  // on synthesize(x, rest) (model/biometrics.h measureTrackingBody), and predicted from x
  // by the model's linear regressor.
  BiometricErrors measured_biometrics, regressed_biometrics;
  KeypointErrors keypoints;
  std::vector<int> held_out;             // database subject indices
  std::vector<std::string> novel_poses;  // names of the novel poses used
  double synthesis_ms = 0;               // median, a new pose of a known body
  double synthesis_new_shape_ms = 0;     // median, a new shape and pose
  double projection_ms = 0;              // median, project (x and y) one mesh
  double seconds = 0;                    // the whole evaluation
};

// Throws embody::Error when the database does not match the model (topology), when no
// subject is held out, or a held-out subject lacks its rest mesh.
// `progress(stage, done, total)` for the stages "seen", "novel".
ModelEvaluation evaluateModel(const MakehumanData& data, const Database& database,
                              const BilinearModel& model, const EvaluationOptions& options,
                              const std::function<void(const char*, int, int)>& progress = {});

}  // namespace embody
