// The bilinear pose/shape model (Hasler et al., CVPR 2010, Sec. 2), learned from a
// registered database (model/database.h) and used to synthesise meshes and to project
// meshes onto it. Per triangle k of subject j in pose i, M_ijk = P_ik S_jk T (Eq. 1): T
// the template triangle (model/triangle_frames.h), S the subject's shape (coefficients
// x), P its pose (coefficients y). Metres; the body frame has y up and faces +z; the
// global rotation and translation are separate parameters, not part of y. Transforms
// are named target_from_source: point_in_world = world_from_body * point_in_body.
// The formulation, the variants below and the file format ("EMBODYMD" version 3) are in
// docs/bilinear-model.md; what was measured along the way in docs/experiments.md.
//
// Thread-safety: a model is immutable after learn() or load() and may be shared by
// threads; synthesis and projection write only into a BilinearModel::Workspace, which
// the caller owns (one per thread). No locks are taken: the Poisson rebuild's solve uses
// the workspace's own PoissonRebuild::Workspace.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/body_measurements.h"
#include "core/mesh.h"
#include "model/database.h"
#include "model/keypoint_regressor.h"
#include "model/skeleton_rig.h"
#include "model/triangle_frames.h"

namespace embody {

namespace bilinear {
struct Scratch;
}  // namespace bilinear

inline constexpr uint32_t kModelVersion = 4;  // reads 2 (no keypoint regressor), 3 (no rig), 4

// How a subject's shape S_jk is defined from its meshes.
enum class ShapeDefinition {
  kSeedMean,       // the seed's: mean rotation x mean deformation over the subject's poses
  kReferencePose,  // the rest pose's triangles (robust estimate when the rest is missing)
};
// Which parts of the pose residual are conjugated by the shape rotation (Eqs. 4-6).
enum class PoseFrame {
  kFull,             // the seed's: D' = R^-1 D R and R' = R^-1 R_pose R
  kDeformationOnly,  // rotation residual in world axes, deformation conjugated
  kNone,
};
// The pose space.
enum class PoseSpace {
  kGlobalPca,  // the seed's: one PCA over all triangles
  kPartPca,    // one PCA per body part, parts found by clustering triangles by how they
               // rotate across the database (no skeleton, no labels)
};

const char* shapeDefinitionName(ShapeDefinition d);  // "seed-mean", "reference-pose"
const char* poseFrameName(PoseFrame f);              // "full", "deformation-only", "none"
const char* poseSpaceName(PoseSpace s);              // "global-pca", "part-pca"

struct BilinearOptions {
  ShapeDefinition shape_definition = ShapeDefinition::kReferencePose;
  PoseFrame pose_frame = PoseFrame::kNone;
  PoseSpace pose_space = PoseSpace::kPartPca;
  int shape_components = 40;
  int pose_components = 40;  // global PCA
  int parts = 60;            // part-wise PCA (k of the clustering)
  int components_per_part = 16;
  // The clustering's features: one metre of template centroid weighs like this many
  // radians of mean log-quaternion difference per sample (compact parts).
  double part_position_weight = 1.0;
  std::string reference_pose = "rest";
  // Poisson rebuild weights: triangle k's area times 1 / (1 + (s_k / (c median s))^2),
  // s_k its mean pose log-stretch over the training samples and c this scale (the rigid
  // triangles keep their gradients, the joints take up the misfit). 0: area weights only.
  double rebuild_rigidity = 1.5;
  uint64_t seed = 1;   // clustering initialisation, randomised PCA
  void Check() const;  // throws embody::Error on a value out of range
};
// The seed's formulation with `like`'s component counts: mean shape, full conjugation,
// global PCA, the rebuild weighted by area alone.
BilinearOptions seedFormulation(BilinearOptions like = {});

struct ShapeCoefficients {
  Eigen::VectorXd x;  // #shape components
};
struct PoseCoefficients {
  Eigen::VectorXd y;  // #pose components (all parts' concatenated for kPartPca)
};

// Template vertices the fitter anchors on, chosen by geometry on the rest (A-pose)
// template, y up, facing +z, the person's left +x: head_top the highest vertex;
// left_hand / right_hand the vertex of largest / smallest x (the fingertips, the arms
// hang out to the sides); left_foot / right_foot the most forward (+z) vertex within 3 cm
// of the lowest one on that side of x = mean x (the toe tips); pelvis the most forward
// vertex within 2 cm of x = mean x at 55 % of the height (+-2 cm): the lower abdomen's
// midline.
struct ModelMarkers {
  int head_top = -1, left_hand = -1, right_hand = -1, left_foot = -1, right_foot = -1, pelvis = -1;
};

// Projection's alternation (Eqs. 9-10): G, y and x in turn until the largest change of
// a coefficient is below `tolerance`, at most `max_iterations` rounds.
struct ProjectionOptions {
  int max_iterations = 30;
  double tolerance = 1e-6;  // coefficients (dimensionless)
  void Check() const;       // throws embody::Error on a value out of range
};
// projectShape's defaults: a tighter tolerance for the x-step alone.
inline constexpr ProjectionOptions kShapeProjectionDefaults{30, 1e-7};

// The x-step's normal equations for meshes of one person (information form, Sec. 4.4):
// each mesh in its own pose adds B^T Omega B and B^T Omega (s - mean), B the shape basis,
// s the mesh's per-triangle shape estimates given its pose, Omega their robust weights.
// Summed over several images or video frames and solved, they give the one shape that
// explains all of them; the information matrix is also the estimate's inverse covariance
// (up to the weights' scale).
struct ShapeEvidence {
  Eigen::MatrixXd information;  // Ks x Ks, symmetric positive semi-definite
  Eigen::VectorXd vector;       // Ks
  int meshes = 0;               // meshes added
  void reset(int shape_components);
  // Adds `other` times `weight` (>= 0); throws embody::Error on a size mismatch.
  void add(const ShapeEvidence& other, double weight = 1.0);
};

struct ProjectionResult {
  int iterations = 0;      // rounds run, 1..max_iterations
  double last_change = 0;  // the largest coefficient change of the last round
  bool converged = false;  // last_change < tolerance
};

class BilinearModel {
 public:
  // The scratch of synthesis and projection, owned by the caller: one per thread. Sized
  // on the first call with a model; afterwards synthesis of a known shape allocates
  // nothing. It also caches the per-triangle state of the last two shapes used (the
  // least recently used replaced; projection's intermediate shapes share one entry),
  // so a known body stays cached while another is synthesised or projected in between.
  // Results never depend on what a workspace was used for before.
  class Workspace {
   public:
    Workspace();
    ~Workspace();
    Workspace(Workspace&&) noexcept;
    Workspace& operator=(Workspace&&) noexcept;

   private:
    friend class BilinearModel;
    std::unique_ptr<bilinear::Scratch> scratch_;
  };

  // Learns from the database's present meshes of `subjects` (indices into the header;
  // empty = all). `progress(stage, done, total)` for long stages ("shapes", "poses",
  // "parts", "pca"). Throws embody::Error on bad options, a subject index out of range,
  // a subject with no meshes, a missing reference pose (kReferencePose: no such pose
  // name, or no training subject has it), or too few samples.
  static BilinearModel learn(const Database& database, const BilinearOptions& options,
                             const std::vector<int>& subjects = {},
                             const std::function<void(const char*, int, int)>& progress = {});

  // Mesh of shape x in pose y (#V x 3, metres, centred: mean vertex at the origin; body
  // frame), rebuilt by a Poisson solve factored once. `out` is reused (no allocation
  // once sized). Throws embody::Error on coefficient vectors of the wrong size.
  void synthesize(const ShapeCoefficients& x, const PoseCoefficients& y, Workspace& workspace,
                  Vertices& out) const;
  // The same in the world frame: out = world_from_body * (the body-frame mesh).
  void synthesize(const ShapeCoefficients& x, const PoseCoefficients& y,
                  const Eigen::Isometry3d& world_from_body, Workspace& workspace,
                  Vertices& out) const;

  // Projects a mesh (#V x 3, metres, any frame) of the model's topology onto the model:
  // per-triangle rotations and deformations, then the global rotation, y given x and x
  // given y alternately (Eqs. 9-10), from x = 0. world_from_body (if given) receives the
  // mesh's global rotation and its mean vertex, so synthesize(x, y, *world_from_body, ..)
  // rebuilds the mesh where it is. Throws embody::Error naming both vertex counts for a
  // mesh of another size, and on bad options.
  ProjectionResult project(const Vertices& mesh, Workspace& workspace, ShapeCoefficients& x,
                           PoseCoefficients& y, Eigen::Isometry3d* world_from_body = nullptr,
                           const ProjectionOptions& options = {}) const;
  // Pose only, with x fixed (a known body): the global rotation and the y-step (exact
  // given x, so one pass). Same errors.
  void projectPose(const Vertices& mesh, const ShapeCoefficients& x, Workspace& workspace,
                   PoseCoefficients& y, Eigen::Isometry3d* world_from_body = nullptr) const;
  // Shape only, with y fixed (e.g. the rest pose): the x-step iterated with the global
  // rotation. Same errors.
  ProjectionResult projectShape(const Vertices& mesh, const PoseCoefficients& y,
                                Workspace& workspace, ShapeCoefficients& x,
                                Eigen::Isometry3d* world_from_body = nullptr,
                                const ProjectionOptions& options = kShapeProjectionDefaults) const;

  // The derivative of synthesize's body-frame mesh with respect to chosen coefficients at
  // (x, y), for chosen vertices: J is 3 #rows x (#shape_columns + #pose_columns), row
  // 3 r + d the coordinate d of vertex rows[r] (metres per coefficient), the shape
  // coefficients' columns first. For Gauss-Newton fits in the model's coefficients
  // (tracker/model_refinement.h). Central differences of the per-triangle maps (a
  // hundredth of each coefficient's prior deviation) and one Poisson solve per column.
  // Throws embody::Error on coefficient vectors of the wrong size or an index out of range.
  void vertexJacobian(const ShapeCoefficients& x, const PoseCoefficients& y,
                      const std::vector<int>& shape_columns, const std::vector<int>& pose_columns,
                      const std::vector<int>& rows, Workspace& workspace, Eigen::MatrixXd& J) const;
  // The indices in y of every part's first `per_part` components (the most varied; all of
  // a part's when it has fewer): a reduced pose space.
  std::vector<int> leadingPoseComponents(int per_part) const;

  // Adds the shape evidence of `mesh` (any frame: its global rotation is found as in
  // project) in pose y to `evidence` (sized by reset() if empty). The robust weights are
  // taken about shape `x_now` (the current estimate). Same errors as project, and on
  // coefficient vectors of the wrong size.
  void addShapeEvidence(const Vertices& mesh, const PoseCoefficients& y,
                        const ShapeCoefficients& x_now, Workspace& workspace,
                        ShapeEvidence& evidence) const;
  // The shape that best explains the summed evidence, shrunk towards the mean shape by
  // a Gaussian prior of the shape PCA's variances scaled by 1 / prior_weight (0: none).
  // Throws embody::Error on evidence of the wrong size or without any mesh.
  ShapeCoefficients solveShape(const ShapeEvidence& evidence, double prior_weight = 0.0) const;

  // The coefficients of the rest (reference) pose (zero, by the centring above) and of
  // the mean shape (zero).
  PoseCoefficients restPose() const;
  ShapeCoefficients meanShape() const;

  const BilinearOptions& options() const;
  const Triangles& triangles() const;
  int vertexCount() const;
  int triangleCount() const;
  const Vertices& templateVertices() const;       // #V x 3, the mean rest mesh, metres
  const std::vector<int>& fullVertex() const;     // tracking vertex -> full-body vertex
  const std::vector<int>& triangleParts() const;  // part of each triangle (all 0: global)
  int partCount() const;                          // 1 for kGlobalPca
  int shapeComponentCount() const;
  int poseComponentCount() const;                 // all parts'
  const std::vector<int>& coreTriangles() const;  // what the global rotation is read from
  // The Poisson rebuild's multipliers of the triangle areas, in (0, 1] (empty: area
  // weights alone; BilinearOptions::rebuild_rigidity).
  const std::vector<double>& rebuildWeights() const;
  const ModelMarkers& markers() const;
  const std::vector<std::string>& boneNames() const;  // the database's
  const std::vector<std::string>& poseNames() const;  // the database's
  const std::vector<int>& trainingSubjects() const;   // database subject ids learned from
  // Explained variance of the shape and pose bases (fractions, cumulative at the count;
  // the pose's over all parts, about the rest-pose centre).
  double shapeExplainedVariance() const;
  // The training subjects' variance of each shape coefficient (Ks; the shape prior's).
  const Eigen::VectorXd& shapeVariances() const;
  // The training poses' variance of each pose coefficient (y's order; the pose prior's).
  const Eigen::VectorXd& poseVariances() const;
  double poseExplainedVariance() const;

  // Body measurements from the shape coefficients: an affine ridge regressor
  // (model/biometrics.h, MeasurementRegressor) fitted at learning on the training
  // subjects' exact coefficients and their database measurements (measurements_json:
  // height_m, weight_kg, volume_m3, chest_girth_m, waist_girth_m, hip_girth_m; a subject
  // lacking one is skipped). Absent when fewer than two training subjects have them.
  bool hasMeasurementRegressor() const;
  // The plane levels are 0. Throws embody::Error when the model has no regressor or x
  // has the wrong size.
  BodyMeasurements predictMeasurements(const ShapeCoefficients& x) const;
  // The regressed stature as the affine function it is: predictMeasurements(x).height_m
  // equals offset + gradient.dot(x.x) (metres), read from the regressor. For fits that
  // hold a given stature. Throws embody::Error when the model has no regressor.
  struct AffineHeight {
    double offset = 0;
    Eigen::VectorXd gradient;
  };
  AffineHeight heightRegression() const;

  // Keypoints (e.g. COCO's 17 body joints) as fixed weighted means of mesh vertices,
  // learned at training when the database has keypoint truth (model/keypoint_regressor.h,
  // over all training pairs, so the weights hold in every pose). Absent otherwise and in
  // version 2 files. Weights are >= 0 and sum to 1, so keypoint(mesh, k) is in the
  // mesh's frame, whatever that is (body or world).
  bool hasKeypointRegressor() const;
  const std::vector<std::string>& keypointNames() const;  // empty without a regressor
  int keypointIndex(const std::string& name) const;       // -1 if absent
  // Keypoint k as sparse (vertex, weight) pairs, vertices increasing. Throws
  // embody::Error when k is out of range.
  const std::vector<std::pair<int, double>>& keypointWeights(int k) const;
  const KeypointRegressor& keypointRegressor() const;
  // sum_i w_i mesh(i), metres. Throws embody::Error when k is out of range or the mesh
  // is not of the model's topology.
  Eigen::Vector3d keypoint(const Vertices& mesh, int k) const;

  // The skeleton rig that posed the training bodies (model/skeleton_rig.h), when the
  // database had one (version 3, synth's builder): poses a body of this model's topology
  // by skinning. Absent in older files. rigNodeRest regresses each node's position from
  // a rest-pose mesh (synthesize(x, restPose())) into `node_rest` (#nodes x 3, resized
  // only when its size differs); throws embody::Error without a rig or on a mesh not of
  // the model's topology.
  bool hasRig() const;
  const SkeletonRig& rig() const;  // empty without one
  void rigNodeRest(const Vertices& rest_mesh, Vertices& node_rest) const;

  // The file format is docs/bilinear-model.md's. save throws embody::Error naming the
  // file when it cannot be written; load on a wrong magic, an unknown version, a
  // truncated or overlong file, a bad hash (corruption), stored options that fail
  // BilinearOptions::Check() or inconsistent counts, naming the file.
  void save(const std::filesystem::path& file) const;
  static BilinearModel load(const std::filesystem::path& file);

  BilinearModel();
  ~BilinearModel();
  BilinearModel(BilinearModel&&) noexcept;
  BilinearModel& operator=(BilinearModel&&) noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
