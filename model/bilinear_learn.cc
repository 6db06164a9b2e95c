// BilinearModel::learn, one function per stage (docs/bilinear-model.md has the
// formulation): check the inputs, the template, the samples, the subjects' shapes, the
// pose residuals, the robust shapes of subjects without the reference pose, the pose
// centre, the rebuild weights, the parts, the shape PCA and the pose PCA.
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "model/bilinear_model_internal.h"
#include "model/parts.h"
#include "model/pca.h"
#include "model/rotation.h"

namespace embody::bilinear {
namespace {

constexpr int kFeatureSamples = 256;  // samples the part clustering looks at

// The six measurements of a database subject's measurements_json; false when the text
// is not JSON or a field is missing or not a number.
bool parseMeasurements(const std::string& text, BodyMeasurements& b) {
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (!j.is_object()) return false;
  try {
    b = measurementsFromJson(j, "measurements");
  } catch (const Error&) {
    return false;
  }
  return true;
}

// A robust shape estimate's accumulators: per triangle a weighted quaternion mean of the
// rotations and a weighted sum of the log-stretches.
struct ShapeSums {
  std::vector<QuaternionMean> rot_mean;
  std::vector<Vec3> log_sum;
  std::vector<double> weight_sum;
  explicit ShapeSums(int F) : rot_mean(F), log_sum(F, Vec3::Zero()), weight_sum(F, 0.0) {}
};

class Learner {
 public:
  Learner(const Database& db, const BilinearOptions& options, const std::vector<int>& subjects,
          const std::function<void(const char*, int, int)>& progress, ModelState& m)
      : db_(db), h_(db.header), options_(options), progress_(progress), m_(m), train_(subjects) {}

  void run() {
    checkInputs();
    buildTemplate();
    collectSamples();
    subjectShapes();
    poseResiduals();
    if (need_estimate_) robustShapes();
    poseCentre();
    rebuildWeights();
    clusterParts();
    shapePca();
    posePca();
    keypointRegressor();
    X_.resize(0, 0);
    m_.buildDerived();
    if (progress_) progress_("pca", part_count_ + 1, part_count_ + 1);
  }

 private:
  struct Sample {
    int subject;  // index into train_
    int pose;
  };

  bool has(int j, int p) const { return p >= 0 && h_.present[j][p] && db_.meshes[j][p].rows() > 0; }
  void checkInputs();
  void buildTemplate();
  void collectSamples();
  void subjectShapes();
  void seedMeanShape(int j, ShapeState& st);
  void bodyFrames(const ShapeState& st, std::vector<Mat3>& R) const;
  void residualRow(int row, bool accumulate);
  void poseResiduals();
  void robustShapes();
  void addModelEstimates(const ModelState& first, int j, ShapeSums& sums);
  void meanPoseEstimate(int j, ShapeState& guess, ShapeSums& sums);
  void setShapeFromSums(const ShapeSums& sums, ShapeState& st) const;
  void poseCentre();
  void rebuildWeights();
  void clusterParts();
  void shapePca();
  void posePca();
  void keypointRegressor();

  const Database& db_;
  const DatabaseHeader& h_;
  const BilinearOptions& options_;
  const std::function<void(const char*, int, int)>& progress_;
  ModelState& m_;
  std::vector<int> train_;
  int N_ = 0, P_ = 0, F_ = 0, pd_ = 0, T_ = 0, n_ = 0;
  int ref_ = -1, with_ref_ = 0;
  bool reference_ = false;
  std::vector<Sample> samples_;
  Scratch ws_;  // meshFrames' buffers
  std::vector<Mat3> Rw_;
  TriangleParameters def_;
  ShapeState template_shape_;
  std::vector<ShapeState> shapes_;
  std::vector<bool> shape_known_;
  // Pose residuals (n x pd F, unweighted, float), with per-pose sums and counts of the
  // world-axis residuals of the subjects whose shapes are known (need_estimate_ only).
  Eigen::MatrixXf X_;
  Eigen::MatrixXd pose_sum_;
  std::vector<int> pose_count_;
  bool need_estimate_ = false;
  int poses_done_ = 0;
  int part_count_ = 1;
};

void Learner::checkInputs() {
  options_.Check();
  N_ = static_cast<int>(h_.subjects.size());
  P_ = static_cast<int>(h_.pose_names.size());
  if (static_cast<int>(db_.meshes.size()) != N_ || static_cast<int>(h_.present.size()) != N_) {
    throw Error("bilinear model: the database's meshes do not match its header's subjects");
  }
  if (train_.empty()) {
    for (int j = 0; j < N_; ++j) train_.push_back(j);
  }
  if (train_.empty()) throw Error("bilinear model: the database has no subjects");
  for (int j : train_) {
    if (j < 0 || j >= N_) {
      throw Error("bilinear model: subject index " + std::to_string(j) + " out of range (" +
                  std::to_string(N_) + " subjects)");
    }
    int present = 0;
    for (int p = 0; p < P_; ++p) present += h_.present[j][p] && db_.meshes[j][p].rows() > 0;
    if (present == 0) {
      throw Error("bilinear model: subject " + std::to_string(h_.subjects[j].id) + " (index " +
                  std::to_string(j) + ") has no meshes");
    }
  }
  for (int p = 0; p < P_; ++p) {
    if (h_.pose_names[p] == options_.reference_pose) ref_ = p;
  }
  reference_ = options_.shape_definition == ShapeDefinition::kReferencePose;
  if (reference_ && ref_ < 0) {
    throw Error("bilinear model: the reference pose '" + options_.reference_pose +
                "' is not among the database's " + std::to_string(P_) + " poses");
  }
  for (int j : train_) with_ref_ += has(j, ref_);
  if (reference_ && with_ref_ == 0) {
    throw Error("bilinear model: no training subject has the reference pose '" +
                options_.reference_pose + "'");
  }
}

// The header's fields, the template (the mean reference mesh, or the first subject's
// first mesh), its core triangles and markers, weights and the Poisson factor (parts
// are not known yet; buildDerived runs again at the end).
void Learner::buildTemplate() {
  m_.options = options_;
  m_.resolution = h_.resolution;
  m_.triangles = h_.triangles;
  m_.full_vertex = h_.full_vertex;
  m_.bone_names = h_.bone_names;
  m_.pose_names = h_.pose_names;
  m_.pose_dims = poseDims(options_.pose_frame);
  for (int j : train_) m_.training_subjects.push_back(h_.subjects[j].id);
  F_ = static_cast<int>(h_.triangles.rows());
  pd_ = m_.pose_dims;
  if (with_ref_ > 0) {
    m_.template_vertices = Vertices::Zero(h_.vertex_count, 3);
    for (int j : train_) {
      if (has(j, ref_)) m_.template_vertices += db_.meshes[j][ref_];
    }
    m_.template_vertices /= with_ref_;
  } else {
    for (int p = 0; p < P_ && m_.template_vertices.rows() == 0; ++p) {
      if (has(train_[0], p)) m_.template_vertices = db_.meshes[train_[0]][p];
    }
  }
  m_.template_vertices.rowwise() -= m_.template_vertices.colwise().mean();
  m_.tmpl = std::make_unique<TriangleTemplate>(m_.template_vertices, m_.triangles);
  m_.chooseCoreAndMarkers();
  m_.buildDerived();
  template_shape_.resize(F_);
  for (int k = 0; k < F_; ++k) {
    template_shape_.rel[k].setIdentity();
    template_shape_.rot[k] = m_.Q(k);
    template_shape_.def[k].setIdentity();
  }
}

// Samples: every present pair of the training subjects, subject-major.
void Learner::collectSamples() {
  for (int t = 0; t < static_cast<int>(train_.size()); ++t) {
    for (int p = 0; p < P_; ++p) {
      if (has(train_[t], p)) samples_.push_back({t, p});
    }
  }
  n_ = static_cast<int>(samples_.size());
  T_ = static_cast<int>(train_.size());
  if (n_ < 2) throw Error("bilinear model: at least two meshes are needed to learn");
}

// R (world) -> the body frame of shape st, in place.
void Learner::bodyFrames(const ShapeState& st, std::vector<Mat3>& R) const {
  const Mat3 G = m_.globalRotation(R, st.rot);
  for (int k = 0; k < F_; ++k) R[k] = G.transpose() * R[k];
}

// The subjects' shapes: the reference mesh's triangles (kReferencePose; subjects without
// it wait for robustShapes), or the seed's mean (kSeedMean).
void Learner::subjectShapes() {
  shapes_.resize(T_);
  shape_known_.assign(T_, false);
  int done = 0;
  for (int t = 0; t < T_; ++t) {
    const int j = train_[t];
    ShapeState& st = shapes_[t];
    st.resize(F_);
    if (reference_) {
      if (!has(j, ref_)) continue;
      m_.meshFrames(ws_, db_.meshes[j][ref_], Rw_, def_);
      for (int k = 0; k < F_; ++k) {
        st.rel[k] = Rw_[k] * m_.Q(k).transpose();
        st.rot[k] = Rw_[k];
        st.def[k] = sym2(def_.row(k));
      }
    } else {
      seedMeanShape(j, st);
    }
    shape_known_[t] = true;
    if (progress_) progress_("shapes", ++done, T_);
  }
}

// The seed's mean over the subject's body-frame meshes (brought to the body frame
// against the template, the shape being what is sought).
void Learner::seedMeanShape(int j, ShapeState& st) {
  std::vector<QuaternionMean> rot_mean(F_);
  std::vector<Mat2> def_sum(F_, Mat2::Zero());
  int count = 0;
  for (int p = 0; p < P_; ++p) {
    if (!has(j, p)) continue;
    m_.meshFrames(ws_, db_.meshes[j][p], Rw_, def_);
    bodyFrames(template_shape_, Rw_);
    for (int k = 0; k < F_; ++k) {
      rot_mean[k].add(Eigen::Quaterniond(Mat3(Rw_[k] * m_.Q(k).transpose())));
      def_sum[k] += sym2(def_.row(k));
    }
    ++count;
  }
  for (int k = 0; k < F_; ++k) {
    st.rel[k] = rot_mean[k].mean().toRotationMatrix();
    st.rot[k] = st.rel[k] * m_.Q(k);
    st.def[k] = def_sum[k] / count;
  }
}

// Row `row` of X_: the sample's pose residual against its subject's shape; with
// `accumulate` also into the per-pose world-axis sums.
void Learner::residualRow(int row, bool accumulate) {
  const Sample& s = samples_[row];
  const ShapeState& st = shapes_[s.subject];
  m_.meshFrames(ws_, db_.meshes[train_[s.subject]][s.pose], Rw_, def_);
  bodyFrames(st, Rw_);
  double p[9];
  for (int k = 0; k < F_; ++k) {
    Vec3 wr;
    Mat2 sym;
    m_.extractPose(st, k, Rw_[k], def_.row(k).transpose(), p, &wr, &sym);
    for (int c = 0; c < pd_; ++c) X_(row, pd_ * k + c) = static_cast<float>(p[c]);
    if (accumulate) {
      pose_sum_(s.pose, 6 * k + 0) += wr(0);
      pose_sum_(s.pose, 6 * k + 1) += wr(1);
      pose_sum_(s.pose, 6 * k + 2) += wr(2);
      double l[3];
      logSym2(sym, l);
      pose_sum_(s.pose, 6 * k + 3) += l[0];
      pose_sum_(s.pose, 6 * k + 4) += l[1];
      pose_sum_(s.pose, 6 * k + 5) += l[2];
    }
  }
  if (accumulate) ++pose_count_[s.pose];
}

// The residuals of the samples whose subject's shape is known.
void Learner::poseResiduals() {
  X_.resize(n_, static_cast<Eigen::Index>(pd_) * F_);
  pose_count_.assign(P_, 0);
  need_estimate_ = std::find(shape_known_.begin(), shape_known_.end(), false) != shape_known_.end();
  if (need_estimate_) pose_sum_ = Eigen::MatrixXd::Zero(P_, 6 * F_);
  for (int row = 0; row < n_; ++row) {
    if (!shape_known_[samples_[row].subject]) continue;
    residualRow(row, need_estimate_);
    if (progress_) progress_("poses", ++poses_done_, n_);
  }
}

// Robust shape estimate for subjects without the reference pose. With at least two
// complete subjects: a model learned from them alone (same options) projects each of
// the subject's meshes; the exact per-triangle shape for that mesh's own fitted pose
// (the x-step's estimate, with its weights) is averaged over the subject's meshes,
// rotations by weighted quaternion averaging, log-stretches arithmetically. Otherwise
// each mesh's pose is taken as the mean residual of that pose over the complete
// subjects (identity when none has it), undone by the same exact inverse. Then the
// residuals of those subjects' samples.
void Learner::robustShapes() {
  const std::vector<bool> had_reference = shape_known_;
  std::vector<int> complete;
  for (int t = 0; t < T_; ++t) {
    if (had_reference[t]) complete.push_back(train_[t]);
  }
  std::unique_ptr<ModelState> first;
  if (complete.size() >= 2) {
    first = std::make_unique<ModelState>();
    learnModel(db_, options_, complete, {}, *first);  // every subject complete: no recursion
  }
  for (int t = 0; t < T_; ++t) {
    if (shape_known_[t]) continue;
    ShapeState guess = template_shape_;
    ShapeSums sums(F_);
    if (first) {
      addModelEstimates(*first, train_[t], sums);
    } else {
      meanPoseEstimate(train_[t], guess, sums);
    }
    setShapeFromSums(sums, guess);
    shapes_[t] = guess;
    shape_known_[t] = true;
  }
  for (int row = 0; row < n_; ++row) {
    if (!had_reference[samples_[row].subject]) {
      residualRow(row, false);
      if (progress_) progress_("poses", ++poses_done_, n_);
    }
  }
}

// Each of subject j's meshes projected on `first`, and the x-step's per-triangle shape
// estimates for the fitted pose added to `sums` with their weights.
void Learner::addModelEstimates(const ModelState& first, int j, ShapeSums& sums) {
  Scratch ws;
  Eigen::VectorXd x, y, s_est, omega;
  Mat3 G;
  for (int pz = 0; pz < P_; ++pz) {
    if (!has(j, pz)) continue;
    first.project(ws, db_.meshes[j][pz], ProjectionOptions{}, x, y, G);
    first.shapeEstimate(ws, y, s_est, omega);
    for (int k = 0; k < F_; ++k) {
      const double* se = s_est.data() + kShapeDims * k;
      const double w =
          omega(kShapeDims * k + 3) / std::max(1e-300, first.shape_w2(kShapeDims * k + 3));
      sums.rot_mean[k].addLog(Vec3(se[0], se[1], se[2]), w);
      sums.log_sum[k] += w * Vec3(se[3], se[4], se[5]);
      sums.weight_sum[k] += w;
    }
  }
}

// Two rounds of: each of subject j's meshes in the body frame of `guess`, its shape
// under the pose's mean world-axis residual (conditioning-weighted), `guess` updated.
void Learner::meanPoseEstimate(int j, ShapeState& guess, ShapeSums& sums) {
  for (int round = 0; round < 2; ++round) {
    sums = ShapeSums(F_);
    for (int pz = 0; pz < P_; ++pz) {
      if (!has(j, pz)) continue;
      m_.meshFrames(ws_, db_.meshes[j][pz], Rw_, def_);
      bodyFrames(guess, Rw_);
      for (int k = 0; k < F_; ++k) {
        double mp[6] = {0, 0, 0, 0, 0, 0};
        if (pose_count_[pz] > 0) {
          for (int c = 0; c < 6; ++c) mp[c] = pose_sum_(pz, 6 * k + c) / pose_count_[pz];
        }
        Mat3 rel;
        Mat2 d;
        const double cond = m_.invertShape(k, Rw_[k], def_.row(k).transpose(), mp,
                                           PoseFrame::kDeformationOnly, rel, d);
        double l[3];
        logSym2(d, l);
        sums.rot_mean[k].add(Eigen::Quaterniond(rel), cond * cond);
        sums.log_sum[k] += cond * cond * Vec3(l[0], l[1], l[2]);
        sums.weight_sum[k] += cond * cond;
      }
    }
    setShapeFromSums(sums, guess);
  }
}

void Learner::setShapeFromSums(const ShapeSums& sums, ShapeState& st) const {
  for (int k = 0; k < F_; ++k) {
    st.rel[k] = sums.rot_mean[k].mean().toRotationMatrix();
    st.rot[k] = st.rel[k] * m_.Q(k);
    const Vec3 l = sums.log_sum[k] / std::max(1e-300, sums.weight_sum[k]);
    st.def[k] = expSym2(l.data());
  }
}

// Pose centre: the mean reference-pose residual; exactly the identity residual for
// kReferencePose, the mean of all samples when the database has no reference pose.
void Learner::poseCentre() {
  m_.pose_centre = Eigen::VectorXd::Zero(pd_ * F_);
  int count = 0;
  for (int row = 0; row < n_; ++row) {
    if (samples_[row].pose != ref_) continue;
    m_.pose_centre += X_.row(row).transpose().cast<double>();
    ++count;
  }
  if (reference_ || count == 0) {
    if (reference_) {
      m_.pose_centre.setZero();  // log R = 0, log-stretch 0
    } else {
      m_.pose_centre = X_.colwise().sum().transpose().cast<double>() / n_;
    }
  } else {
    m_.pose_centre /= count;
  }
}

// Rebuild weights (BilinearOptions::rebuild_rigidity): s_k, the mean over the samples
// of the Frobenius norm of triangle k's pose log-stretch (off-diagonals twice).
void Learner::rebuildWeights() {
  m_.rebuild_weight.clear();
  if (!(options_.rebuild_rigidity > 0)) return;
  std::vector<double> stretch(F_);
  Eigen::ArrayXf square(n_);
  const int stretch_dims = pd_ - 3;
  for (int k = 0; k < F_; ++k) {
    square.setZero();
    for (int c = 0; c < stretch_dims; ++c) {
      const int col = pd_ * k + 3 + c;
      // 2x2: xx, xy, yy; 3x3: xx, xy, yy, xz, yz, zz.
      const bool off_diagonal = c == 1 || c == 3 || c == 4;
      square += (off_diagonal ? 2.0f : 1.0f) *
                (X_.col(col).array() - static_cast<float>(m_.pose_centre(col))).square();
    }
    stretch[k] = square.sqrt().cast<double>().mean();
  }
  std::vector<double> sorted = stretch;
  std::nth_element(sorted.begin(), sorted.begin() + F_ / 2, sorted.end());
  const double scale = options_.rebuild_rigidity * sorted[F_ / 2];
  if (scale > 0) {
    m_.rebuild_weight.resize(F_);
    for (int k = 0; k < F_; ++k) {
      const double r = stretch[k] / scale;
      m_.rebuild_weight[k] = 1 / (1 + r * r);
    }
    m_.poisson.reset();
    m_.buildDerived();  // the Poisson factor and the pose PCA's weights with them
  }
}

// Parts (kPartPca): triangles clustered by their body-frame pose rotations over up to
// kFeatureSamples evenly spaced samples and their template position.
void Learner::clusterParts() {
  m_.triangle_part.assign(F_, 0);
  part_count_ = 1;
  if (options_.pose_space == PoseSpace::kPartPca) {
    if (progress_) progress_("parts", 0, 1);
    const int ns = std::min(n_, kFeatureSamples);
    Eigen::MatrixXf features(F_, 3 * ns + 3);
    for (int i = 0; i < ns; ++i) {
      const int row = static_cast<int>((static_cast<int64_t>(i) * n_) / ns);
      for (int k = 0; k < F_; ++k) {
        for (int c = 0; c < 3; ++c) features(k, 3 * i + c) = X_(row, pd_ * k + c);
      }
    }
    // Template position, so that parts are compact: squared feature distances are ns
    // times (mean squared log-rotation difference + (position_weight * metres)^2).
    const double posw = options_.part_position_weight;
    const Vertices& V = m_.template_vertices;
    for (int k = 0; k < F_; ++k) {
      const Eigen::RowVector3d c =
          (V.row(m_.triangles(k, 0)) + V.row(m_.triangles(k, 1)) + V.row(m_.triangles(k, 2))) / 3.0;
      for (int j = 0; j < 3; ++j)
        features(k, 3 * ns + j) = static_cast<float>(c(j) * posw * std::sqrt(ns));
    }
    PartOptions po;
    po.parts = std::min(options_.parts, F_);
    po.seed = options_.seed;
    m_.triangle_part = clusterTriangles(features, m_.triangles, po);
    part_count_ = *std::max_element(m_.triangle_part.begin(), m_.triangle_part.end()) + 1;
    if (progress_) progress_("parts", 1, 1);
  }
  m_.parts.assign(part_count_, {});
  for (int k = 0; k < F_; ++k) m_.parts[m_.triangle_part[k]].triangles.push_back(k);
}

// Shape PCA over the subjects, centred on their mean, and the measurement regressor on
// the subjects' exact coefficients.
void Learner::shapePca() {
  PcaOptions pca;
  pca.seed = options_.seed;
  Eigen::MatrixXd S(T_, kShapeDims * F_);
  Eigen::VectorXd row(kShapeDims * F_);
  for (int t = 0; t < T_; ++t) {
    for (int k = 0; k < F_; ++k) {
      ModelState::shapeParams(shapes_[t].rel[k], shapes_[t].def[k], row.data() + kShapeDims * k);
    }
    S.row(t) = row.transpose();
  }
  m_.shape_mean = S.colwise().mean().transpose();
  const Eigen::VectorXd w = m_.shape_w2.cwiseSqrt();
  const Eigen::MatrixXd Sw = (S.rowwise() - m_.shape_mean.transpose()) * w.asDiagonal();
  pca.components = options_.shape_components;
  const PcaResult r = principalComponents(Sw, pca);
  m_.shape_basis = w.cwiseInverse().asDiagonal() * r.basis;
  m_.shape_variances = r.variances;
  m_.shape_total_variance = r.total_variance;
  const Eigen::MatrixXd coefficients = Sw * r.basis;
  std::vector<int> rows;
  std::vector<BodyMeasurements> truth;
  for (int t = 0; t < T_; ++t) {
    BodyMeasurements b;
    if (parseMeasurements(h_.subjects[train_[t]].measurements_json, b)) {
      rows.push_back(t);
      truth.push_back(b);
    }
  }
  if (rows.size() >= 2 && r.components() > 0) {
    Eigen::MatrixXd Xm(rows.size(), r.components());
    for (size_t i = 0; i < rows.size(); ++i) Xm.row(i) = coefficients.row(rows[i]);
    m_.measurements = MeasurementRegressor::fit(Xm, truth);
  }
}

// Pose PCA, per part (global: the one part of all triangles).
void Learner::posePca() {
  PcaOptions pca;
  pca.seed = options_.seed;
  for (int q = 0; q < part_count_; ++q) {
    ModelState::Part& part = m_.parts[q];
    const int d = pd_ * static_cast<int>(part.triangles.size());
    pca.components = options_.pose_space == PoseSpace::kGlobalPca ? options_.pose_components
                                                                  : options_.components_per_part;
    Eigen::VectorXd w(d);  // weights of the part's parameters
    for (size_t i = 0; i < part.triangles.size(); ++i) {
      for (int c = 0; c < pd_; ++c)
        w(pd_ * i + c) = std::sqrt(m_.pose_w2(pd_ * part.triangles[i] + c));
    }
    PcaResult fit;
    if (part_count_ == 1) {
      // All triangles in order: weigh and centre X in place, in float.
      for (int col = 0; col < d; ++col) {
        const float c = static_cast<float>(m_.pose_centre(col)), wc = static_cast<float>(w(col));
        X_.col(col) = (X_.col(col).array() - c) * wc;
      }
      fit = principalComponents(X_, pca);
    } else {
      Eigen::MatrixXd Xp(n_, d);
      for (size_t i = 0; i < part.triangles.size(); ++i) {
        for (int c = 0; c < pd_; ++c) {
          const int col = pd_ * part.triangles[i] + c;
          Xp.col(pd_ * i + c) =
              (X_.col(col).cast<double>().array() - m_.pose_centre(col)) * w(pd_ * i + c);
        }
      }
      fit = principalComponents(Xp, pca);
    }
    part.basis = w.cwiseInverse().asDiagonal() * fit.basis;
    part.variances = fit.variances;
    part.total_variance = fit.total_variance;
    if (progress_) progress_("pca", q + 1, part_count_ + 1);
  }
}

// The keypoint regressor (model/keypoint_regressor.h) over every training pair, when the
// database has keypoint truth for them.
void Learner::keypointRegressor() {
  m_.keypoints = {};
  if (!db_.hasKeypoints()) return;
  const int K = static_cast<int>(h_.keypoint_names.size());
  std::vector<const Vertices*> meshes, truth_all;
  for (const Sample& sample : samples_) {
    const int j = train_[sample.subject];
    if (j >= static_cast<int>(db_.keypoints.size()) ||
        sample.pose >= static_cast<int>(db_.keypoints[j].size()) ||
        db_.keypoints[j][sample.pose].rows() != K) {
      throw Error("bilinear model: the database names " + std::to_string(K) +
                  " keypoints, subject " + std::to_string(h_.subjects[j].id) + " pose '" +
                  h_.pose_names[sample.pose] + "' lacks them");
    }
    meshes.push_back(&db_.meshes[j][sample.pose]);
    truth_all.push_back(&db_.keypoints[j][sample.pose]);
  }
  // The rig's nodes ("node:NAME") get a regressor of their own, in the rig's order; the
  // rest are the keypoints a fitter's markers name.
  std::vector<int> rows, node_rows;
  std::vector<std::string> names, node_names;
  for (int k = 0; k < K; ++k) {
    if (h_.keypoint_names[k].rfind(nodeKeypointName(""), 0) == 0) continue;
    rows.push_back(k);
    names.push_back(h_.keypoint_names[k]);
  }
  for (const SkeletonRig::Node& node : h_.rig.nodes) {
    const std::string name = nodeKeypointName(node.name);
    const auto it = std::find(h_.keypoint_names.begin(), h_.keypoint_names.end(), name);
    if (it == h_.keypoint_names.end())
      throw Error("bilinear model: the database's rig node '" + node.name + "' has no keypoint");
    node_rows.push_back(static_cast<int>(it - h_.keypoint_names.begin()));
    node_names.push_back(name);
  }
  // rest_only: the rest-pose pairs only (when there are any), for what is regressed from
  // rest meshes alone.
  const auto fitRows = [&](const std::vector<std::string>& which, const std::vector<int>& at,
                           bool rest_only, const KeypointRegressorOptions& options) {
    const bool any_rest = std::any_of(samples_.begin(), samples_.end(), [&](const Sample& s) {
      return h_.pose_names[s.pose] == "rest";
    });
    std::vector<Vertices> picked(truth_all.size());
    std::vector<const Vertices*> truth, used_meshes;
    for (size_t i = 0; i < truth_all.size(); ++i) {
      if (rest_only && any_rest && h_.pose_names[samples_[i].pose] != "rest") continue;
      picked[i].resize(static_cast<Eigen::Index>(at.size()), 3);
      for (size_t r = 0; r < at.size(); ++r) picked[i].row(r) = truth_all[i]->row(at[r]);
      truth.push_back(&picked[i]);
      used_meshes.push_back(meshes[i]);
    }
    return fitKeypointRegressor(which, used_meshes, truth, options);
  };
  if (!names.empty()) m_.keypoints = fitRows(names, rows, false, {});
  m_.rig_nodes = {};
  m_.rig = h_.rig;
  // The rig's nodes come from rest meshes only, and many lie deep inside the body (the
  // hips, the spine), where the 96 vertices nearest do not surround them. Measured on the
  // tests' 7 training subjects, a held-out subject's poses skinned with the regressed
  // nodes: 8.7 mm mean vertex error from all poses with 96 candidates, 7.4 from the rest
  // poses, 4.3 with 384 candidates (4.1 with 512, 3.8 with 768, at twice the time).
  KeypointRegressorOptions node_options;
  node_options.candidates = 384;
  if (!m_.rig.empty()) m_.rig_nodes = fitRows(node_names, node_rows, true, node_options);
}

}  // namespace

void learnModel(const Database& db, const BilinearOptions& options,
                const std::vector<int>& subjects,
                const std::function<void(const char*, int, int)>& progress, ModelState& m) {
  Learner(db, options, subjects, progress, m).run();
}

}  // namespace embody::bilinear
