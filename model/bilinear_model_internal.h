// The state behind BilinearModel (model/bilinear_model.h), shared by its units:
// bilinear_model.cc (derived state, per-triangle steps, synthesis, projection),
// bilinear_learn.cc (the learning stages) and bilinear_io.cc (the file format).
// Not part of the public API. docs/bilinear-model.md has the formulation.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "model/bilinear_kernels.h"
#include "model/bilinear_model.h"
#include "model/biometrics.h"
#include "model/keypoint_regressor.h"
#include "model/poisson.h"
#include "model/triangle_frames.h"

namespace embody::bilinear {

inline constexpr int kShapeDims = 6;            // log R_rel (3), log-stretch (3)
inline constexpr double kRotationWeight = 2.0;  // log-quaternion -> rotation-vector units
inline constexpr double kOffDiagonalWeight = M_SQRT2;

inline int poseDims(PoseFrame frame) { return frame == PoseFrame::kNone ? 9 : 6; }

// Per-triangle shape state, for one x.
struct ShapeState {
  std::vector<Mat3> rel;  // R_srel = R_s Q^T, world axes
  std::vector<Mat3> rot;  // R_s, canonical -> world
  std::vector<Mat2> def;  // D_s (in-plane)
  // kNone only: Q^T R_s[:, :2] D_s, the shape's side of A = R_p Q E (Q^T R_s D_s).
  std::vector<Mat32> none_cols;
  void resize(int F) {
    if (static_cast<int>(rel.size()) != F) {
      rel.resize(F);
      rot.resize(F);
      def.resize(F);
      none_cols.resize(F);
    }
  }
};

// The scratch of synthesis and projection (BilinearModel::Workspace): sized on first use
// with a model, then reused without allocation.
struct Scratch {
  // The model whose shapes are cached (ModelState::id; 0: none yet).
  uint64_t model_id = 0;
  // The per-triangle state of the last two shapes used (least recently used replaced), so
  // that a known body stays cached while another is synthesised or projected in between.
  struct CachedShape {
    Eigen::VectorXd x, s;  // coefficients, shape parameters (6F)
    ShapeState state;
    bool valid = false;
  };
  CachedShape cache[2];
  int current = 0;  // the entry updateShape chose last
  Eigen::VectorXd p_vec, part_tmp;
  Eigen::VectorXf y_f, part_tmp_f;
  std::vector<Mat3> maps;
  PoissonRebuild::Workspace poisson;  // the rebuild's solve (sized per model)
  // Projection.
  std::vector<Mat3> mesh_maps, R_world, R_body;
  TriangleParameters mesh_rot, mesh_def;
  Eigen::VectorXd s_est, p_est, x_prev, y_prev, resid, omega;
  Eigen::MatrixXd weighted_basis;
  Eigen::LDLT<Eigen::MatrixXd> normal_ldlt;  // shapeStep's last normal matrix
  bool normal_ready = false;
  // vertexJacobian's: the shapes either side of a shape coefficient, the maps' central
  // differences (zero outside the triangles a column moves) and the solve of each.
  ShapeState jacobian_plus, jacobian_minus;
  std::vector<Mat3> map_differences;
  std::vector<Mat3> pose_sides;  // kNone: each triangle's R_p Q exp(L_p)
  Eigen::VectorXd shape_plus, shape_minus;
  Vertices jacobian_column, zero_solution;
};

// A learned or loaded model: immutable once buildDerived() has run (every method below
// that takes a Scratch is const and writes only there).
struct ModelState {
  struct Part {
    std::vector<int> triangles;  // increasing
    Eigen::MatrixXd basis;       // pose_dims * #triangles x k, unweighted
    Eigen::MatrixXf basis_f;     // basis in float, for synthesis (half the memory traffic)
    Eigen::VectorXd variances;   // k, of the PCA, weighted units
    double total_variance = 0;   // weighted units
    int offset = 0;              // of its coefficients in y
  };

  BilinearOptions options;
  std::string resolution = "tracking";
  Vertices template_vertices;
  Triangles triangles;
  std::vector<int> full_vertex;
  std::vector<std::string> bone_names, pose_names;
  std::vector<int> training_subjects;
  ModelMarkers markers;
  std::vector<int> core;
  int pose_dims = 6;

  Eigen::VectorXd shape_mean;       // 6F
  Eigen::MatrixXd shape_basis;      // 6F x Ks, unweighted
  Eigen::VectorXd shape_variances;  // Ks
  double shape_total_variance = 0;
  Eigen::VectorXd pose_centre;  // pose_dims F
  std::vector<int> triangle_part;
  std::vector<Part> parts;
  int pose_components = 0;
  MeasurementRegressor measurements;   // empty: none
  std::vector<double> rebuild_weight;  // #F: multipliers of the Poisson areas (empty: 1)
  KeypointRegressor keypoints;         // empty: none
  SkeletonRig rig;                     // empty: none
  KeypointRegressor rig_nodes;         // the rig's node positions, one per node, in order

  // Derived from the above (at learn and load).
  std::unique_ptr<TriangleTemplate> tmpl;
  std::unique_ptr<PoissonRebuild> poisson;
  Eigen::VectorXd shape_w2, pose_w2;  // squared PCA weights per parameter
  uint64_t id = 0;                    // unique per buildDerived(): a Scratch's cache key
  Eigen::Index max_part_rows = 0;
  Eigen::VectorXd pose_variances;  // all parts' PCA variances, in y's order

  int F() const { return static_cast<int>(triangles.rows()); }
  const Mat3& Q(int k) const { return tmpl->template_rotation[k]; }

  // Derived state (bilinear_model.cc).
  void buildDerived();
  void chooseCoreAndMarkers();  // core triangles and markers from the template's geometry

  // Per-triangle steps.
  void setShape(ShapeState& st, int k, const double* s) const;
  static void shapeParams(const Mat3& rel, const Mat2& def, double* s);
  void extractPose(const ShapeState& st, int k, const Mat3& R, const Vec3& abc, double* p,
                   Vec3* world_r = nullptr, Mat2* sym_out = nullptr) const;
  void composeMap(const ShapeState& st, int k, const double* p, Mat3& A) const;
  double invertShape(int k, const Mat3& R, const Vec3& abc, const double* p, PoseFrame frame,
                     Mat3& rel, Mat2& def) const;
  Mat3 globalRotation(const std::vector<Mat3>& Rw, const std::vector<Mat3>& Rs) const;

  // Whole-mesh steps on a Scratch.
  void prepare(Scratch& ws) const;  // binds ws to this model (drops another model's cache)
  void meshFrames(Scratch& ws, const Vertices& mesh, std::vector<Mat3>& R,
                  TriangleParameters& def) const;
  bool updateShape(Scratch& ws, const Eigen::VectorXd& x, bool replace_current = false) const;
  void poseVector(Scratch& ws, const Eigen::VectorXd& y) const;
  void fitPose(Scratch& ws, const Eigen::VectorXd& p, Eigen::VectorXd& y) const;
  void synthesizeBody(Scratch& ws, const Eigen::VectorXd& x, const Eigen::VectorXd& y,
                      Vertices& out) const;
  void vertexJacobian(Scratch& ws, const Eigen::VectorXd& x, const Eigen::VectorXd& y,
                      const std::vector<int>& shape_columns, const std::vector<int>& pose_columns,
                      const std::vector<int>& rows, Eigen::MatrixXd& J) const;
  Mat3 toBody(Scratch& ws) const;
  void poseStep(Scratch& ws, Eigen::VectorXd& y) const;
  void shapeEstimate(Scratch& ws, const Eigen::VectorXd& y, Eigen::VectorXd& s_est,
                     Eigen::VectorXd& omega) const;
  void shapeStep(Scratch& ws, const Eigen::VectorXd& y, Eigen::VectorXd& x,
                 bool exact = true) const;
  void checkMesh(const Vertices& mesh, const char* who) const;

  // Projection (the public API's, on explicit state).
  ProjectionResult project(Scratch& ws, const Vertices& mesh, const ProjectionOptions& options,
                           Eigen::VectorXd& x, Eigen::VectorXd& y, Mat3& G) const;
  ProjectionResult projectShape(Scratch& ws, const Vertices& mesh, const Eigen::VectorXd& y,
                                const ProjectionOptions& options, Eigen::VectorXd& x,
                                Mat3& G) const;
};

// Learns `m` from the database (bilinear_learn.cc); BilinearModel::learn's contract.
void learnModel(const Database& db, const BilinearOptions& options,
                const std::vector<int>& subjects,
                const std::function<void(const char*, int, int)>& progress, ModelState& m);

}  // namespace embody::bilinear

namespace embody {
struct BilinearModel::Impl : bilinear::ModelState {};
}  // namespace embody
