#include "synth/model_evaluation.h"

#include <algorithm>
#include <chrono>
#include <nlohmann/json.hpp>
#include <set>

#include "body/body.h"
#include "body/bvh.h"
#include "core/error.h"
#include "model/biometrics.h"
#include "synth/database_builder.h"
#include "synth/makehuman_tracking.h"
#include "synth/shape_json.h"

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
    for (double* v : {&e.height_cm, &e.weight_kg, &e.chest_cm, &e.waist_cm, &e.hip_cm})
      *v /= e.subjects;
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

namespace {

// The evaluation's steps over shared state: the held-out subjects, their fitted shapes,
// one workspace for every projection and synthesis (a single thread).
class Evaluator {
 public:
  Evaluator(const MakehumanData& data, const Database& db, const BilinearModel& model,
            const EvaluationOptions& options,
            const std::function<void(const char*, int, int)>& progress)
      : data_(data),
        db_(db),
        h_(db.header),
        model_(model),
        options_(options),
        progress_(progress) {}

  ModelEvaluation run() {
    const auto start = Clock::now();
    checkTopology();
    pickHeldOut();
    loadSubjects();
    fitShapes();
    seenPoses();
    keypointErrors();
    novelPoses();
    result_.reconstruction_seen = recon_seen_.stats();
    result_.transfer_seen = transfer_seen_.stats();
    result_.offset_transfer_seen = offset_seen_.stats();
    result_.reconstruction_novel = recon_novel_.stats();
    result_.transfer_novel = transfer_novel_.stats();
    result_.offset_transfer_novel = offset_novel_.stats();
    result_.projection_ms = median(projection_ms_);
    timeSynthesis();
    result_.seconds = msSince(start) / 1000;
    return result_;
  }

 private:
  void checkTopology() const;
  void pickHeldOut();
  void loadSubjects();
  void skinned(const HeldOutSubject& s, const std::vector<Eigen::Quaterniond>& rotations,
               Vertices& out);
  void fitShapes();
  void measure(int a, const Vertices& mesh, const std::vector<Eigen::Quaterniond>& rotations,
               ErrorSet& recon, ErrorSet& transfer, ErrorSet& offsets);
  void seenPoses();
  void keypointErrors();
  void novelPoses();
  void timeSynthesis();

  const MakehumanData& data_;
  const Database& db_;
  const DatabaseHeader& h_;
  const BilinearModel& model_;
  const EvaluationOptions& options_;
  const std::function<void(const char*, int, int)>& progress_;
  ModelEvaluation result_;
  int rest_ = 0;
  std::vector<HeldOutSubject> subjects_;
  int H_ = 0;
  SkinWeights skin_;
  Vertices rest_tracking_;
  std::vector<ShapeCoefficients> shapes_;
  std::vector<PoseCoefficients> rest_poses_;  // their fitted rest poses, for the timing
  BilinearModel::Workspace workspace_;
  ErrorSet recon_seen_, transfer_seen_, offset_seen_, recon_novel_, transfer_novel_, offset_novel_;
  ShapeCoefficients x_;
  PoseCoefficients y_;
  Eigen::Isometry3d world_from_body_;
  Vertices rebuilt_, truth_, offset_;
  std::vector<double> projection_ms_;
};

void Evaluator::checkTopology() const {
  if (h_.vertex_count != model_.vertexCount() || h_.triangles.rows() != model_.triangleCount() ||
      h_.triangles != model_.triangles()) {
    throw Error("evaluation: the database's mesh (" + std::to_string(h_.vertex_count) +
                " vertices, " + std::to_string(h_.triangles.rows()) +
                " triangles) is not the model's topology (" + std::to_string(model_.vertexCount()) +
                " vertices, " + std::to_string(model_.triangleCount()) + " triangles)");
  }
  if (h_.full_vertex != model_.fullVertex()) {
    throw Error(
        "evaluation: the database's vertices map to other full-body vertices than the model's");
  }
}

// The held-out subjects (the options', or those the model was not trained on) and the
// rest pose.
void Evaluator::pickHeldOut() {
  const int N = static_cast<int>(h_.subjects.size());
  if (options_.held_out.empty()) {
    const std::set<int> trained(model_.trainingSubjects().begin(), model_.trainingSubjects().end());
    for (int j = 0; j < N; ++j) {
      if (!trained.count(h_.subjects[j].id)) result_.held_out.push_back(j);
    }
  } else {
    result_.held_out = options_.held_out;
  }
  if (result_.held_out.size() < 2) {
    throw Error(
        "evaluation: needs at least two held-out subjects (transfer goes between two); the "
        "database has " +
        std::to_string(result_.held_out.size()) + " subjects the model was not trained on");
  }
  const auto rest_it = std::find(h_.pose_names.begin(), h_.pose_names.end(), "rest");
  if (rest_it == h_.pose_names.end()) throw Error("evaluation: the database has no 'rest' pose");
  rest_ = static_cast<int>(rest_it - h_.pose_names.begin());
}

void Evaluator::loadSubjects() {
  const int N = static_cast<int>(h_.subjects.size());
  for (int j : result_.held_out) {
    if (j < 0 || j >= N)
      throw Error("evaluation: held-out subject " + std::to_string(j) + " is not in the database");
    if (!h_.present[j][rest_]) {
      throw Error("evaluation: held-out subject " + std::to_string(h_.subjects[j].id) +
                  " lacks its rest mesh");
    }
    HeldOutSubject s;
    s.index = j;
    s.id = h_.subjects[j].id;
    s.body = shapeBody(data_, shapeFromJson(nlohmann::json::parse(h_.subjects[j].parameters_json),
                                            "database subject " + std::to_string(s.id)));
    s.rest = db_.meshes[j][rest_];
    subjects_.push_back(std::move(s));
  }
  H_ = static_cast<int>(subjects_.size());
  skin_ = selectSkin(data_.mesh.skin, h_.full_vertex);
  rest_tracking_.resize(h_.vertex_count, 3);
}

// Subject s's rest body (tracking vertices) skinned with the MakeHuman skeleton.
void Evaluator::skinned(const HeldOutSubject& s, const std::vector<Eigen::Quaterniond>& rotations,
                        Vertices& out) {
  for (int v = 0; v < h_.vertex_count; ++v)
    rest_tracking_.row(v) = s.body.rest_vertices.row(h_.full_vertex[v]);
  BodyPose pose = BodyPose::rest(data_.skeleton);
  if (rotations.size() != pose.bone_rotations.size()) {
    throw Error("evaluation: the database's poses have " + std::to_string(rotations.size()) +
                " bone rotations, the MakeHuman skeleton " +
                std::to_string(pose.bone_rotations.size()));
  }
  pose.bone_rotations = rotations;
  skinPoints(rest_tracking_, skin_, skinningTransforms(data_.skeleton, s.body.joint_rest, pose),
             out);
}

// Each held-out subject's shape, from its rest mesh, and its measurements.
void Evaluator::fitShapes() {
  shapes_.resize(H_);
  rest_poses_.resize(H_);
  for (int i = 0; i < H_; ++i)
    model_.project(subjects_[i].rest, workspace_, shapes_[i], rest_poses_[i]);
  const TrackingLandmarks landmarks = trackingLandmarks(data_, h_.full_vertex);
  BiometricSum measured, regressed;
  Vertices rest_mesh;
  for (int i = 0; i < H_; ++i) {
    const BodyMeasurements truth = measurementsFromJson(
        nlohmann::json::parse(h_.subjects[subjects_[i].index].measurements_json),
        "database subject " + std::to_string(subjects_[i].id));
    model_.synthesize(shapes_[i], model_.restPose(), workspace_, rest_mesh);
    measured.add(measureTrackingBody(rest_mesh, model_.triangles(), landmarks), truth);
    if (model_.hasMeasurementRegressor())
      regressed.add(model_.predictMeasurements(shapes_[i]), truth);
  }
  result_.measured_biometrics = measured.mean();
  result_.regressed_biometrics = regressed.mean();
}

// Mesh `mesh` of held-out subject a (exact bone rotations `rotations`): reconstruction,
// and transfer onto the next held-out subject.
void Evaluator::measure(int a, const Vertices& mesh,
                        const std::vector<Eigen::Quaterniond>& rotations, ErrorSet& recon,
                        ErrorSet& transfer, ErrorSet& offsets) {
  const auto t0 = Clock::now();
  model_.project(mesh, workspace_, x_, y_, &world_from_body_);
  projection_ms_.push_back(msSince(t0));
  model_.synthesize(x_, y_, world_from_body_, workspace_, rebuilt_);
  recon.add(rebuilt_, mesh);
  const int b = (a + 1) % H_;
  model_.synthesize(shapes_[b], y_, world_from_body_, workspace_, rebuilt_);
  skinned(subjects_[b], rotations, truth_);
  transfer.add(rebuilt_, truth_);
  offset_ = subjects_[b].rest + (mesh - subjects_[a].rest);
  offsets.add(offset_, truth_);
}

// The keypoint regressor on every database mesh of the held-out subjects, against the
// database's truth of the keypoints both name.
void Evaluator::keypointErrors() {
  if (!model_.hasKeypointRegressor() || !db_.hasKeypoints()) return;
  KeypointErrors& e = result_.keypoints;
  std::vector<std::pair<int, int>> pairs;  // (model keypoint, database keypoint)
  for (size_t d = 0; d < h_.keypoint_names.size(); ++d) {
    const int k = model_.keypointIndex(h_.keypoint_names[d]);
    if (k < 0) continue;
    pairs.emplace_back(k, static_cast<int>(d));
    e.names.push_back(h_.keypoint_names[d]);
  }
  if (pairs.empty()) return;
  e.mean_mm.assign(pairs.size(), 0);
  e.max_mm.assign(pairs.size(), 0);
  for (int a = 0; a < H_; ++a) {
    const int j = subjects_[a].index;
    for (size_t p = 0; p < h_.pose_names.size(); ++p) {
      if (!h_.present[j][p] || db_.keypoints[j][p].rows() == 0) continue;
      ++e.meshes;
      for (size_t i = 0; i < pairs.size(); ++i) {
        const double mm = 1000 * (model_.keypoint(db_.meshes[j][p], pairs[i].first) -
                                  db_.keypoints[j][p].row(pairs[i].second).transpose())
                                     .norm();
        e.mean_mm[i] += mm;
        e.max_mm[i] = std::max(e.max_mm[i], mm);
      }
    }
  }
  if (e.meshes == 0) return;
  for (double& m : e.mean_mm) {
    m /= e.meshes;
    e.mean_mm_all += m / static_cast<double>(pairs.size());
  }
}

// Seen: the database's meshes of the held-out subjects.
void Evaluator::seenPoses() {
  std::vector<int> candidates;
  for (int p = 0; p < static_cast<int>(h_.pose_names.size()); ++p) {
    if (p != rest_) candidates.push_back(p);
  }
  const std::vector<int> picks =
      evenlySpaced(static_cast<int>(candidates.size()), options_.seen_poses_per_subject);
  int done = 0;
  for (int a = 0; a < H_; ++a) {
    const int j = subjects_[a].index;
    for (int pick : picks) {
      const int p = candidates[pick];
      if (!h_.present[j][p]) continue;
      measure(a, db_.meshes[j][p], db_.poses[j][p], recon_seen_, transfer_seen_, offset_seen_);
    }
    if (progress_) progress_("seen", ++done, H_);
  }
}

// Novel: the held-out clip's frames and MakeHuman's poses with fresh variation.
void Evaluator::novelPoses() {
  DatabaseOptions world;
  world.seed = options_.novel_seed;
  world.pose_jitter_deg = options_.pose_jitter_deg;
  world.mocap_dir = options_.mocap_dir;
  const std::filesystem::path clip_file = options_.mocap_dir / (options_.held_out_clip + ".bvh");
  if (!options_.mocap_dir.empty() && options_.novel_clip_frames > 0 &&
      std::filesystem::exists(clip_file)) {
    const BvhClip clip = readBvh(clip_file);
    for (int f : evenlySpaced(clip.frameCount(), options_.novel_clip_frames)) {
      result_.novel_poses.push_back(options_.held_out_clip + "@" + std::to_string(f));
    }
  }
  std::vector<std::string> makehuman_poses;
  for (const auto& [name, pose] : data_.poses) makehuman_poses.push_back(name);
  for (int i :
       evenlySpaced(static_cast<int>(makehuman_poses.size()), options_.novel_jitter_poses)) {
    result_.novel_poses.push_back(makehuman_poses[i]);
  }
  Vertices mesh;
  int done = 0;
  for (int a = 0; a < H_; ++a) {
    for (const std::string& name : result_.novel_poses) {
      const BodyPose pose =
          subjectPose(data_, world, name, subjects_[a].id, subjects_[a].body.joint_rest);
      skinned(subjects_[a], pose.bone_rotations, mesh);
      measure(a, mesh, pose.bone_rotations, recon_novel_, transfer_novel_, offset_novel_);
    }
    if (progress_) progress_("novel", ++done, H_);
  }
}

// Synthesis: the tracker's case (a known body, a new pose every frame), and a new body.
void Evaluator::timeSynthesis() {
  std::vector<PoseCoefficients> poses = rest_poses_;
  PoseCoefficients py;
  if (!db_.meshes[subjects_[0].index].empty()) {
    for (int p = 0; p < static_cast<int>(h_.pose_names.size()) && poses.size() < 16; ++p) {
      if (h_.present[subjects_[0].index][p]) {
        model_.projectPose(db_.meshes[subjects_[0].index][p], shapes_[0], workspace_, py);
        poses.push_back(py);
      }
    }
  }
  std::vector<double> same_shape, new_shape;
  model_.synthesize(shapes_[0], poses[0], workspace_, rebuilt_);  // sizes the buffers
  for (int r = 0; r < options_.synthesis_repeats; ++r) {
    const PoseCoefficients& pose = poses[r % poses.size()];
    auto t0 = Clock::now();
    model_.synthesize(shapes_[0], pose, workspace_, rebuilt_);
    same_shape.push_back(msSince(t0));
    t0 = Clock::now();
    model_.synthesize(shapes_[1 + r % (H_ - 1)], pose, workspace_,
                      rebuilt_);  // never shapes_[0]: a new body
    new_shape.push_back(msSince(t0));
  }
  result_.synthesis_ms = median(same_shape);
  result_.synthesis_new_shape_ms = median(new_shape);
}

}  // namespace

ModelEvaluation evaluateModel(const MakehumanData& data, const Database& db,
                              const BilinearModel& model, const EvaluationOptions& options,
                              const std::function<void(const char*, int, int)>& progress) {
  options.Check();
  return Evaluator(data, db, model, options, progress).run();
}

}  // namespace embody
