#include "synth/model_evaluation.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <set>

#include "model/biometrics.h"
#include "body/body.h"
#include "body/bvh.h"
#include "core/error.h"
#include "synth/database_builder.h"
#include "synth/shape_json.h"
#include "synth/makehuman_tracking.h"

namespace embody {
namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Per-vertex errors of one mesh against the truth (both centred), collected per set.
class ErrorSet {
 public:
  void add(const Vertices& mesh, const Vertices& truth) {
    const Eigen::RowVector3d cm = mesh.colwise().mean(), ct = truth.colwise().mean();
    double sum = 0;
    for (Eigen::Index v = 0; v < mesh.rows(); ++v) {
      const double e = 1000 * ((mesh.row(v) - cm) - (truth.row(v) - ct)).norm();
      errors_.push_back(static_cast<float>(e));
      sum += e;
    }
    mesh_means_.push_back(sum / mesh.rows());
  }
  ErrorStats stats() {
    ErrorStats s;
    s.meshes = static_cast<int>(mesh_means_.size());
    if (s.meshes == 0) return s;
    double total = 0;
    for (double m : mesh_means_) total += m;
    s.mean_mm = total / s.meshes;
    const size_t k = static_cast<size_t>(0.95 * (errors_.size() - 1));
    std::nth_element(errors_.begin(), errors_.begin() + k, errors_.end());
    s.p95_mm = errors_[k];
    return s;
  }

 private:
  std::vector<float> errors_;
  std::vector<double> mesh_means_;
};

// k evenly spaced items of 0..n-1 (all when k >= n).
std::vector<int> evenlySpaced(int n, int k) {
  std::vector<int> out;
  if (n <= 0 || k <= 0) return out;
  if (k >= n) {
    for (int i = 0; i < n; ++i) out.push_back(i);
    return out;
  }
  for (int i = 0; i < k; ++i) out.push_back(static_cast<int>((i + 0.5) * n / k));
  return out;
}

class BiometricSum {
 public:
  void add(const BodyMeasurements& m, const BodyMeasurements& truth) {
    e_.height_cm += 100 * std::abs(m.height_m - truth.height_m);
    e_.weight_kg += std::abs(m.weight_kg - truth.weight_kg);
    e_.chest_cm += 100 * std::abs(m.chest_girth_m - truth.chest_girth_m);
    e_.waist_cm += 100 * std::abs(m.waist_girth_m - truth.waist_girth_m);
    e_.hip_cm += 100 * std::abs(m.hip_girth_m - truth.hip_girth_m);
    ++e_.subjects;
  }
  BiometricErrors mean() const {
    BiometricErrors e = e_;
    if (e.subjects == 0) return e;
    for (double* v : {&e.height_cm, &e.weight_kg, &e.chest_cm, &e.waist_cm, &e.hip_cm}) *v /= e.subjects;
    return e;
  }

 private:
  BiometricErrors e_;
};

// A held-out subject of the synthetic world: its body, and meshes in any pose.
struct HeldOutSubject {
  int index = 0;  // in the database
  int id = 0;
  ShapedBody body;
  Vertices rest;  // tracking resolution, the database's rest mesh
};

}  // namespace

void EvaluationOptions::Check() const {
  if (seen_poses_per_subject < 0 || novel_clip_frames < 0 || novel_jitter_poses < 0) {
    throw Error("evaluation: pose counts must not be negative");
  }
  if (synthesis_repeats < 1) throw Error("evaluation: synthesis_repeats must be at least 1");
  if (pose_jitter_deg < 0) throw Error("evaluation: pose_jitter_deg must not be negative");
}

ModelEvaluation evaluateModel(const MakehumanData& data, const Database& db,
                              const BilinearModel& model, const EvaluationOptions& options,
                              const std::function<void(const char*, int, int)>& progress) {
  options.Check();
  const auto start = Clock::now();
  const DatabaseHeader& h = db.header;
  if (h.vertex_count != model.vertexCount() || h.triangles.rows() != model.triangleCount() ||
      h.triangles != model.triangles()) {
    throw Error("evaluation: the database's mesh (" + std::to_string(h.vertex_count) +
                " vertices, " + std::to_string(h.triangles.rows()) +
                " triangles) is not the model's topology (" + std::to_string(model.vertexCount()) +
                " vertices, " + std::to_string(model.triangleCount()) + " triangles)");
  }
  if (h.full_vertex != model.fullVertex()) {
    throw Error("evaluation: the database's vertices map to other full-body vertices than the model's");
  }
  const int N = static_cast<int>(h.subjects.size());
  ModelEvaluation result;
  if (options.held_out.empty()) {
    const std::set<int> trained(model.trainingSubjects().begin(), model.trainingSubjects().end());
    for (int j = 0; j < N; ++j) {
      if (!trained.count(h.subjects[j].id)) result.held_out.push_back(j);
    }
  } else {
    result.held_out = options.held_out;
  }
  if (result.held_out.size() < 2) {
    throw Error("evaluation: needs at least two held-out subjects (transfer goes between two); the database has " +
                std::to_string(result.held_out.size()) + " subjects the model was not trained on");
  }
  const auto rest_it = std::find(h.pose_names.begin(), h.pose_names.end(), "rest");
  if (rest_it == h.pose_names.end()) throw Error("evaluation: the database has no 'rest' pose");
  const int rest = static_cast<int>(rest_it - h.pose_names.begin());

  std::vector<HeldOutSubject> subjects;
  for (int j : result.held_out) {
    if (j < 0 || j >= N) throw Error("evaluation: held-out subject " + std::to_string(j) + " is not in the database");
    if (!h.present[j][rest]) {
      throw Error("evaluation: held-out subject " + std::to_string(h.subjects[j].id) + " lacks its rest mesh");
    }
    HeldOutSubject s;
    s.index = j;
    s.id = h.subjects[j].id;
    s.body = shapeBody(data, shapeFromJson(nlohmann::json::parse(h.subjects[j].parameters_json),
                                           "database subject " + std::to_string(s.id)));
    s.rest = db.meshes[j][rest];
    subjects.push_back(std::move(s));
  }
  const int H = static_cast<int>(subjects.size());
  const SkinWeights skin = selectSkin(data.mesh.skin, h.full_vertex);
  Vertices rest_tracking(h.vertex_count, 3);
  const auto skinned = [&](const HeldOutSubject& s, const std::vector<Eigen::Quaterniond>& rotations,
                           Vertices& out) {
    for (int v = 0; v < h.vertex_count; ++v) rest_tracking.row(v) = s.body.rest_vertices.row(h.full_vertex[v]);
    BodyPose pose = BodyPose::rest(data.skeleton);
    if (rotations.size() != pose.bone_rotations.size()) {
      throw Error("evaluation: the database's poses have " + std::to_string(rotations.size()) +
                  " bone rotations, the MakeHuman skeleton " + std::to_string(pose.bone_rotations.size()));
    }
    pose.bone_rotations = rotations;
    skinPoints(rest_tracking, skin, skinningTransforms(data.skeleton, s.body.joint_rest, pose), out);
  };

  // Each held-out subject's shape, from its rest mesh, and its measurements.
  std::vector<ShapeCoefficients> shapes(H);
  std::vector<PoseCoefficients> rest_poses(H);  // their fitted rest poses, for the timing below
  {
    for (int i = 0; i < H; ++i) model.project(subjects[i].rest, shapes[i], rest_poses[i]);
    const TrackingLandmarks landmarks = trackingLandmarks(data, h.full_vertex);
    BiometricSum measured, regressed;
    Vertices rest_mesh;
    for (int i = 0; i < H; ++i) {
      const BodyMeasurements truth = measurementsFromJson(
          nlohmann::json::parse(h.subjects[subjects[i].index].measurements_json),
          "database subject " + std::to_string(subjects[i].id));
      model.synthesize(shapes[i], model.restPose(), rest_mesh);
      measured.add(measureTrackingBody(rest_mesh, model.triangles(), landmarks), truth);
      if (model.hasMeasurementRegressor()) regressed.add(model.predictMeasurements(shapes[i]), truth);
    }
    result.measured_biometrics = measured.mean();
    result.regressed_biometrics = regressed.mean();
  }

  ErrorSet recon_seen, transfer_seen, offset_seen, recon_novel, transfer_novel, offset_novel;
  ShapeCoefficients x;
  PoseCoefficients y;
  Eigen::Isometry3d G;
  Vertices rebuilt, truth, offset;
  std::vector<double> projection_ms;
  // Mesh `mesh` of held-out subject a (exact bone rotations `rotations`): reconstruction,
  // and transfer onto the next held-out subject.
  const auto measure = [&](int a, const Vertices& mesh, const std::vector<Eigen::Quaterniond>& rotations,
                           ErrorSet& recon, ErrorSet& transfer, ErrorSet& offsets) {
    const auto t0 = Clock::now();
    model.project(mesh, x, y, &G);
    projection_ms.push_back(msSince(t0));
    model.synthesize(x, y, G, rebuilt);
    recon.add(rebuilt, mesh);
    const int b = (a + 1) % H;
    model.synthesize(shapes[b], y, G, rebuilt);
    skinned(subjects[b], rotations, truth);
    transfer.add(rebuilt, truth);
    offset = subjects[b].rest + (mesh - subjects[a].rest);
    offsets.add(offset, truth);
  };

  // Seen: the database's meshes of the held-out subjects.
  {
    std::vector<int> candidates;
    for (int p = 0; p < static_cast<int>(h.pose_names.size()); ++p) {
      if (p != rest) candidates.push_back(p);
    }
    const std::vector<int> picks = evenlySpaced(static_cast<int>(candidates.size()), options.seen_poses_per_subject);
    int done = 0;
    for (int a = 0; a < H; ++a) {
      const int j = subjects[a].index;
      for (int pick : picks) {
        const int p = candidates[pick];
        if (!h.present[j][p]) continue;
        measure(a, db.meshes[j][p], db.poses[j][p], recon_seen, transfer_seen, offset_seen);
      }
      if (progress) progress("seen", ++done, H);
    }
  }

  // Novel: the held-out clip's frames and MakeHuman's poses with fresh variation.
  {
    DatabaseOptions world;
    world.seed = options.novel_seed;
    world.pose_jitter_deg = options.pose_jitter_deg;
    world.mocap_dir = options.mocap_dir;
    const std::filesystem::path clip_file = options.mocap_dir / (options.held_out_clip + ".bvh");
    if (!options.mocap_dir.empty() && options.novel_clip_frames > 0 && std::filesystem::exists(clip_file)) {
      const BvhClip clip = readBvh(clip_file);
      for (int f : evenlySpaced(clip.frameCount(), options.novel_clip_frames)) {
        result.novel_poses.push_back(options.held_out_clip + "@" + std::to_string(f));
      }
    }
    std::vector<std::string> makehuman_poses;
    for (const auto& [name, pose] : data.poses) makehuman_poses.push_back(name);
    for (int i : evenlySpaced(static_cast<int>(makehuman_poses.size()), options.novel_jitter_poses)) {
      result.novel_poses.push_back(makehuman_poses[i]);
    }
    Vertices mesh;
    int done = 0;
    for (int a = 0; a < H; ++a) {
      for (const std::string& name : result.novel_poses) {
        const BodyPose pose = subjectPose(data, world, name, subjects[a].id, subjects[a].body.joint_rest);
        skinned(subjects[a], pose.bone_rotations, mesh);
        measure(a, mesh, pose.bone_rotations, recon_novel, transfer_novel, offset_novel);
      }
      if (progress) progress("novel", ++done, H);
    }
  }
  result.reconstruction_seen = recon_seen.stats();
  result.transfer_seen = transfer_seen.stats();
  result.offset_transfer_seen = offset_seen.stats();
  result.reconstruction_novel = recon_novel.stats();
  result.transfer_novel = transfer_novel.stats();
  result.offset_transfer_novel = offset_novel.stats();
  result.projection_ms = median(projection_ms);

  // Synthesis: the tracker's case (a known body, a new pose every frame), and a new body.
  {
    std::vector<PoseCoefficients> poses = rest_poses;
    PoseCoefficients py;
    if (!db.meshes[subjects[0].index].empty()) {
      for (int p = 0; p < static_cast<int>(h.pose_names.size()) && poses.size() < 16; ++p) {
        if (h.present[subjects[0].index][p]) {
          model.projectPose(db.meshes[subjects[0].index][p], shapes[0], py);
          poses.push_back(py);
        }
      }
    }
    std::vector<double> same_shape, new_shape;
    model.synthesize(shapes[0], poses[0], rebuilt);  // sizes the buffers
    for (int r = 0; r < options.synthesis_repeats; ++r) {
      const PoseCoefficients& pose = poses[r % poses.size()];
      auto t0 = Clock::now();
      model.synthesize(shapes[0], pose, rebuilt);
      same_shape.push_back(msSince(t0));
      t0 = Clock::now();
      model.synthesize(shapes[1 + r % (H - 1)], pose, rebuilt);  // never shapes[0]: a new body
      new_shape.push_back(msSince(t0));
    }
    result.synthesis_ms = median(same_shape);
    result.synthesis_new_shape_ms = median(new_shape);
  }
  result.seconds = msSince(start) / 1000;
  return result;
}

}  // namespace embody
