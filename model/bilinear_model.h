// The bilinear pose/shape model (Hasler et al., CVPR 2010, Sec. 2), learned from a
// registered database (model/database.h) and used to synthesise meshes and to project
// meshes onto it. Per triangle k of subject j in pose i, M_ijk = P_ik S_jk T (Eq. 1):
// T the canonical template triangle (model/triangle_frames.h), S the subject's shape,
// P the pose. Rotations are log-quaternions and deformations 3 parameters, so both
// combine linearly; PCA gives the shape basis (coefficients x) and pose basis (y).
// Metres; body frame y up, facing +z. Global rotation and translation are separate
// parameters of synthesis, not part of y.
//
// Per-triangle representation. A mesh triangle's map A = R D (triangle_frames.h: R a
// rotation canonical -> world, D the 3-parameter in-plane deformation (a, b, c) of the
// canonical frame). Q_k = TriangleTemplate::template_rotation is the template triangle's
// own rotation; rotations are kept relative to it, R_rel = R Q^T (world axes), so their
// logs stay small (the log is ill-conditioned near pi).
//
// Deformations as 3 parameters: a symmetric positive definite in-plane stretch S (2x2,
// the (a, b, c) of triangle_frames.h; the normal's scale sqrt(det S) follows) is stored
// as its matrix logarithm log S, (l_xx, l_xy, l_yy), identity = 0: any linear
// combination the PCA makes is again a valid stretch (the first version stored (a, b, c)
// linearly, and the pose PCA predicted indefinite stretches at crushed joint triangles,
// which made projection diverge).
//
// Shape S = R_s D_s per triangle, 6 parameters: log(R_s Q^T) and log D_s.
//  - kReferencePose (default): the triangles of the subject's reference (rest) mesh,
//    which the prototype found far better conditioned than the mean. A subject
//    without it gets a robust estimate: a model learned from the complete subjects
//    alone projects each of its meshes, and the exact per-triangle shape for that
//    mesh's fitted pose (the projection's x-step below, with its weights) is averaged
//    over its meshes, rotations by weighted quaternion averaging (rotation.h),
//    log-stretches arithmetically. (With fewer than two complete subjects, each mesh's
//    pose is taken as the mean residual of that pose over the complete ones.)
//  - kSeedMean: the seed's: per triangle the quaternion mean of R_rel and the mean of D
//    over all of the subject's meshes (brought to the body frame against the template).
// Pose residual. With M2 = D2 D_s2^-1 (the 2x2 in-plane parts) = U Sym (2-D polar
// decomposition, U an in-plane rotation), the mesh triangle is exactly
//   A = R_p R_s Sym D_s,  R_p = R U R_s^T (world axes),
// i.e. P = R_p (R_s Sym R_s^T): the seed's P S with P's stretch conjugated by the shape
// rotation. The pose parameters per triangle (Eqs. 4-6, by PoseFrame):
//  - kFull (the seed's): the rotation log(R_p) conjugated, expressed in the shape's axes
//    R_srel^T log(R_p) (R_srel = R_s Q^T; the log of R_srel^T R_p R_srel), and log Sym;
//  - kDeformationOnly: log(R_p) in world axes, and log Sym;
//  - kNone (default): log(R_p) in world axes, and the stretch R_s Sym R_s^T
//    unconjugated, in the template triangle's axes Q^T (.) Q: the 6 entries of the log
//    of a symmetric 3x3 (9 parameters; synthesis exponentiates it by Horner's rule
//    applied to the shape's two in-plane columns, no eigen-decomposition).
// The residual is identity (all 0) for a subject's own reference pose.
// Synthesis re-applies it in the same frame: A = exp(r_world) R_s Sym D_s (kNone:
// A = exp(r) Q E Q^T R_s D_s), then the Poisson rebuild (poisson.h), factored once.
//
// Rigid rebuild (rebuild_rigidity). The Poisson rebuild weighs triangle k by its area
// times 1 / (1 + (s_k / (c median s))^2), s_k the mean over the training samples of the
// Frobenius norm of its pose log-stretch, c = 1.5. A pose taken from one body and applied
// to another has maps that do not quite fit together at the joints (the skin's
// deformation there depends on the body, below); with area weights alone the least
// squares spread that misfit over the limbs, which turns them, and the error grows
// towards the hands. The rigid triangles' gradients are right for any body, so they now
// win and the joints take up the misfit. The weights are the model's (stored in the
// file): they depend only on the topology, so the factor is still computed once.
//
// Global rotation. A mesh's body_to_world rotation G is the quaternion mean, weighted by
// template area, of R_rel R_srel^T over the core triangles (template triangles of the
// lower torso: centroid between 48 % and 62 % of the template's height and within 13 cm
// of its vertical mid-plane x = mean x): the torso's rotation relative to the shape.
// Every training mesh is brought to the body frame by G^-1 before its residual is taken,
// so y holds no global rotation (CMU frames turn the whole body, MakeHuman's lying poses
// by 90 degrees); projection estimates G the same way and synthesis takes it back.
//
// PCA (model/pca.h). Parameters are weighted before PCA, so that its least squares are
// approximately squared vertex error: each triangle by sqrt(area_k / mean area),
// rotation logs by 2 (a rotation vector's units: radians), symmetric off-diagonal
// entries by sqrt(2) (Frobenius); the pose's also by the square root of the triangle's
// rebuild weight (above), as the rebuild weighs its error. Shape: the subjects'
// parameters centred on their mean. Pose: all present (subject, pose) pairs' residuals,
// centred on the mean REFERENCE-pose residual (exactly identity for kReferencePose), so
// y = 0 is the rest pose for every variant and the pose space contains it exactly.
// kGlobalPca: one PCA of all triangles (pose_components); kPartPca: triangles clustered
// into parts by their body-frame pose rotations across (up to 256 evenly spaced)
// training samples (model/parts.h), then one PCA of components_per_part per part, parts
// independent; y is the parts' coefficients concatenated in part order. The clustering
// also sees each triangle's template position (part_position_weight), which keeps parts
// compact: with motion alone, k-means spent clusters on fingers that merged away and
// left whole legs as one part.
//
// Projection (Eqs. 9-10). Given x, the pose residual of each triangle is exact (above)
// and y its weighted least-squares fit on the pose basis. Given y, the shape of each
// triangle is exact too: R_p and Sym known, R_s D_s = R_p^T A fixes R_s's plane, and the
// one in-plane angle phi that makes D_s = Sym^-1 R(-phi) B symmetric (B the 2x2 in-plane
// part) solves a linear equation in (cos phi, sin phi) (kFull: the same with A itself
// and R_s = U R(phi) E_c^T, E_c the pose rotation in canonical axes; kNone: the polar
// decomposition of E^-1 R_p^T A, approximate), and x its least-squares fit on the shape
// basis, each triangle weighted by its conditioning (the smallest eigenvalue of the
// pose stretch, squared) times a Cauchy weight of its distance from the current shape,
// so that a few triangles whose pose the PCA misses cannot drag x away. G, y and x are
// updated in turn from x = 0 until the largest change of x and y is below the
// tolerance; a last y-step makes y exact for the final x. The x-step's weighted normal
// matrix (6F x Ks^2 operations, most of the time) is formed at iterations 1, 2, 4, 8,
// ... only; in between it preconditions one refinement step from the current x, which
// has the same fixed point (a kNone model with 40 shape components: 500 -> 220 ms, the
// coefficients equal to 1e-6).
//
// What the formulation cannot do (measured on 5 held-out subjects of a 60-subject
// database, 77 poses each): the pose residual of linear-blend-skinned bodies depends on
// the body at the joints, so even the EXACT residuals of subject A (a lossless model of
// A and B alone) applied to subject B leave 9.7 mm mean vertex error (kDeformationOnly;
// kNone 8.9 mm, kFull 14.3 mm; 12-13 mm for the most different pairs), against 30 mm
// for the vertex-offset baseline. The kDeformationOnly part-wise model came within 0.3
// mm of that floor. Re-aligning the rebuilt core to the body frame did not help, nor
// did a pose basis that depends on the shape, W_p(x) = B_p0 + sum_s x_s B_ps, with B_ps
// learned from the subject x pose grid (the subjects of one pose name sharing its
// code). On 10 held-out subjects of the 60-subject database (6 seen poses each; default
// transfer 9.6 mm): codes shared per pose, alternating least squares (B_p0 refitted), 5
// shape coefficients: transfer 41 / 26 / 16 mm at ridge 0.01 / 0.1 / 1, reconstruction
// 5.0 mm (the shared codes' subspace misses the per-subject variation); per-mesh codes
// tied to their pose's (weight 0.3 / 3): 17 / 20 mm; B_p0 kept as the PCA's and each
// mesh's deviation from its pose's mean code regressed on x kron y: 16-20 mm (1 shape
// coefficient: 15 mm); all worse on training subjects too (8.8 -> 14.7 mm), and pose
// codes no more shape-invariant (|y_A - y_B| / |y_A| 0.15 for A and B in the same bone
// rotations). The poses' per-subject variation (up to 30-40 degrees at single joints)
// swamps the shape-dependent part of the residual in such a regression.
// Later attempts, each measured on the same 10 held-out subjects with 26 seen poses each
// (the default's transfer there is 9.8 mm; `embody eval model` picks 16 poses and reads
// 9.4 mm):
//  - Pose fit weighted towards rigid triangles (1 / (1 + rho_k / median rho), rho_k the
//    triangle's mean squared pose stretch over the training samples), meant to keep y
//    free of the shape-dependent joint residual: 10.2 mm (at weight scale 1), 10.4 mm
//    (0.2). A's own joint residual is closer to B's than the population's is.
//  - What the PCA fit leaves, regressed per part on x (first 6-20 coefficients) kron y,
//    with per-mesh codes: 9.5 mm at best, for a model 3.4 times larger and 0.2 ms more
//    synthesis.
//  - y fitted in vertex space (Gauss-Newton through the Poisson rebuild, x fixed):
//    reconstruction 4.1 -> 0.9 mm, transfer 10.2 -> 10.6 mm (it fits A's own joints).
//  - The lower torso of the rebuilt mesh aligned exactly to the truth's: 12.1 mm. The
//    best rigid alignment of the whole mesh, which no method can know, gives 8.8 mm.
//  - Measured with `embody eval model`: 40 shape components give transfer 9.1 mm (seen)
//    and 10.6 mm (novel), but projection takes 300 ms instead of 117 ms. kNone with 40
//    shape components gives 8.7 and 9.6 mm, with synthesis at 0.94 ms and projection
//    at 410 ms. Coarser parts give 8.4 and 9.1 mm, with synthesis at 1.4 ms; this was
//    kNone, 40 shape components, 30 parts of 32 components.
// The trend is coarser parts, more components per part and kNone. The budget is
// synthesis under 1 ms.
// What reached the 8 mm target (same 10 held-out subjects, `embody eval model`): the
// rigid rebuild above, with the pose PCA weighted alike. Its floor first: A's exact
// deformation-transfer maps (Sumner and Popovic's, the normal as fourth vertex) on B's
// rest triangles, 16 seen poses each, rebuild to 7.86 mm with area weights and 7.29 mm
// with the rigid weights (c = 1 or 2; 7.49 to 7.61 mm with (s_k / c median s) to the
// power 1 instead of 2, 7.37 to 8.70 mm with the 4th power). In the models (transfer,
// seen / novel, area weights -> rigid rebuild):
//  - kDeformationOnly, 20 shape components, 60 parts x 16: 9.4 / 10.9 -> 8.5 / 9.3 mm;
//  - kNone, 40 shape components, 60 x 16: 8.7 / 9.6 -> 7.9 / 8.5 mm, and with the pose
//    PCA and fit weighted by the rebuild weights (the default) 7.7 / 8.5 mm,
//    reconstruction 3.4 / 4.0 mm; over all 77 seen poses (770 meshes) 7.95 mm, against
//    8.2 mm without that weighting;
//  - the same with 30 parts x 32: 7.9 / 8.2 mm unweighted for 0.1 ms more synthesis,
//    and about as much gain from the weighting;
//  - c between 0.7 and 1.5 changes transfer by 0.02 mm; the stretch's spread across
//    subjects within a pose name instead of its mean magnitude (aimed at the
//    body-dependent part) 0.04 mm more; weighting the shape PCA alike, nothing;
//  - B's rebuild rigidly aligned to A's mesh afterwards: 1 mm worse.
// On the database without motion capture (MakeHuman's 37 poses), kNone with 40 shape
// components: 9.3 / 9.9 mm with area weights, 8.4 / 8.7 mm with the rigid rebuild
// (before the weighted pose PCA).
//
// Synthesis (the tracker's case, a known body in a new pose): the pose bases are also
// kept in float and multiplied per part into the maps of that part's triangles while
// they are in cache; rotations and stretches are exponentiated by series without libm
// (closed forms below; kNone's stretch by Horner's rule on the shape's two columns,
// without squaring below |L| = 1); the Poisson solve is 0.17 ms of it. On one core at
// tracking resolution (bench/model_bench.cc, BM_Synthesize): 0.76 ms for the default
// (kNone; 1.10 ms with a full 3x3 exponential per triangle), 0.61 ms with
// kDeformationOnly; results within float precision of the double products.
//
// Thread-safety: synthesize and project keep their scratch buffers inside the model
// (mutable), so a model is NOT safe to use from several threads at once; load one model
// per thread. The per-triangle state of the last TWO shapes used is cached (the least
// recently used replaced; projection's intermediate shapes share one entry), so a known
// body stays cached while another body is synthesised or projected in between. After
// the first call of a given size, synthesize allocates nothing.
//
// Model file "EMBODYMD" version 2 (version 1 had no rebuild weights), little-endian:
//   char[8]   magic "EMBODYMD"
//   uint32    version (2)
//   uint32    header_bytes
//   char[header_bytes]  JSON header (UTF-8): options {shape_definition "seed-mean" |
//             "reference-pose", pose_frame "full" | "deformation-only" | "none",
//             pose_space "global-pca" | "part-pca", shape_components, pose_components,
//             parts, components_per_part, part_position_weight, reference_pose,
//             rebuild_rigidity, seed},
//             resolution,
//             vertex_count, triangle_count, core_triangle_count, pose_dims (6 or 9 per
//             triangle), shape_components (actual), part_count, part_components [K],
//             part_triangles [K] (triangles per part),
//             shape_total_variance, part_total_variance [K], rebuild_weights (bool:
//             whether the array below is present), bone_names, pose_names,
//             training_subjects (database subject ids), markers {head_top, left_hand,
//             right_hand, left_foot, right_foot, pelvis} (vertex ids),
//             measurement_regressor (optional: MeasurementRegressor::toJson, absent or
//             {"input_size": 0} when the model has none)
//   float64   template_vertices [vertex_count x 3]   (metres, the mean rest mesh)
//   int32     triangles [triangle_count x 3]
//   int32     full_vertex [vertex_count]            (tracking -> full-body vertex, -1 none)
//   int32     triangle_part [triangle_count]
//   int32     core_triangles [core_triangle_count]
//   float64   shape_mean [6 triangle_count]          (per triangle: log R_rel (3), log D (3))
//   float64   shape_basis [6 triangle_count x shape_components], column-major, unweighted
//   float64   shape_variances [shape_components]     (weighted units)
//   float64   pose_centre [pose_dims triangle_count] (per triangle: rotation log (3), then
//             the log-stretch (3, or 6 for kNone))
//   per part p = 0..K-1:
//     float64 basis [pose_dims n_p x part_components[p]], column-major, unweighted; rows:
//             the part's triangles in increasing index, pose_dims each
//     float64 variances [part_components[p]]
//   float64   rebuild_weights [triangle_count]      (if rebuild_weights: the Poisson
//             rebuild's multipliers of the triangle areas)
//   uint64    FNV-1a 64-bit hash of every byte before it
// load() throws embody::Error naming the file on a wrong magic, an unknown version, a
// truncated or overlong file, a bad hash (corruption) or inconsistent header fields.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "model/database.h"
#include "core/body_measurements.h"
#include "core/mesh.h"
#include "model/triangle_frames.h"

namespace embody {

inline constexpr uint32_t kModelVersion = 2;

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
  // The clustering's features: each triangle's body-frame pose rotations over the
  // training samples and its template centroid, one metre of which weighs like a mean
  // log-quaternion difference of this many radians per sample (compact parts).
  double part_position_weight = 1.0;
  std::string reference_pose = "rest";
  // Poisson rebuild weights: triangle k's area times 1 / (1 + (s_k / (c median s))^2),
  // s_k its mean pose log-stretch over the training samples and c this scale, so that
  // the rigid triangles (limbs, most of the torso) keep their gradients where a pose's
  // maps disagree, and the stretching ones at the joints take up the difference. 0:
  // area weights only. See "Rigid rebuild" above.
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

class BilinearModel {
 public:
  // Learns from the database's present meshes of `subjects` (indices into the header;
  // empty = all). `progress(stage, done, total)` for long stages ("shapes", "poses",
  // "parts", "pca"). Throws embody::Error on bad options, a subject index out of range,
  // a subject with no meshes, a missing reference pose (kReferencePose: no such pose
  // name, or no training subject has it), or too few samples.
  static BilinearModel learn(const Database& database, const BilinearOptions& options,
                             const std::vector<int>& subjects = {},
                             const std::function<void(const char*, int, int)>& progress = {});

  // Mesh of shape x in pose y (#V x 3, centred: mean vertex at the origin; body frame),
  // rebuilt by a Poisson solve factored once. `out` is reused (no allocation once sized;
  // the per-triangle part of the last two shapes is cached, so a new y with a recent x
  // costs less).
  // Throws embody::Error on coefficient vectors of the wrong size.
  void synthesize(const ShapeCoefficients& x, const PoseCoefficients& y, Vertices& out) const;
  // The same with a global rotation and translation applied after the rebuild.
  void synthesize(const ShapeCoefficients& x, const PoseCoefficients& y,
                  const Eigen::Isometry3d& body_to_world, Vertices& out) const;

  // Projects a mesh of the model's topology onto the model: per-triangle rotations and
  // deformations, then the global rotation, y given x and x given y alternately
  // (Eqs. 9-10) until the largest change of a coefficient is below `tolerance`. Returns
  // the number of iterations. body_to_world (if given) receives the mesh's global
  // rotation and its mean vertex, so synthesize(x, y, *body_to_world) rebuilds the mesh
  // where it is. Throws embody::Error naming both vertex counts for a mesh of another
  // size.
  int project(const Vertices& mesh, ShapeCoefficients& x, PoseCoefficients& y,
              Eigen::Isometry3d* body_to_world = nullptr, int max_iterations = 30,
              double tolerance = 1e-6) const;
  // Pose only, with x fixed (a known body): the global rotation and the y-step (exact
  // given x, so one pass). Same errors.
  void projectPose(const Vertices& mesh, const ShapeCoefficients& x, PoseCoefficients& y,
                   Eigen::Isometry3d* body_to_world = nullptr) const;
  // Shape only, with y fixed (e.g. the rest pose): the x-step iterated with the global
  // rotation. Same errors.
  void projectShape(const Vertices& mesh, const PoseCoefficients& y, ShapeCoefficients& x,
                    Eigen::Isometry3d* body_to_world = nullptr) const;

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
  double poseExplainedVariance() const;

  // Body measurements from the shape coefficients: an affine ridge regressor
  // (model/biometrics.h, MeasurementRegressor) fitted at learning on the training
  // subjects' exact coefficients and their database measurements (measurements_json:
  // height_m, weight_kg, volume_m3, chest_girth_m, waist_girth_m, hip_girth_m; a subject
  // lacking one is skipped). Absent when fewer than two training subjects have them.
  // From the projected rest meshes of the 10 subjects the 60-subject database's default
  // model was not trained on (20 coefficients): mean absolute error height 0.4 cm,
  // weight 1.3 kg, chest 0.8 cm, waist 0.5 cm, hip 0.5 cm.
  bool hasMeasurementRegressor() const;
  // The plane levels are 0. Throws embody::Error when the model has no regressor or x
  // has the wrong size.
  BodyMeasurements predictMeasurements(const ShapeCoefficients& x) const;

  // Throws embody::Error naming the file when it cannot be written.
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
