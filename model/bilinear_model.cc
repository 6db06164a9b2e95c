#include "model/bilinear_model.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "model/anchor_markers.h"
#include "model/bilinear_model_internal.h"
#include "model/rotation.h"

namespace embody {
namespace bilinear {

// ------------------------------------------------------------------------------------
// Derived state.

void ModelState::buildDerived() {
  if (!tmpl) tmpl = std::make_unique<TriangleTemplate>(template_vertices, triangles);
  if (!poisson) {
    PoissonOptions po;
    po.triangle_weights = rebuild_weight;
    poisson = std::make_unique<PoissonRebuild>(*tmpl, po);
  }
  const int n = F();
  double mean_area = 0;
  for (double a : tmpl->area) mean_area += a;
  mean_area /= std::max(1, n);
  shape_w2.resize(kShapeDims * n);
  pose_w2.resize(pose_dims * n);
  for (int k = 0; k < n; ++k) {
    const double w2 = tmpl->area[k] / mean_area;
    const double r2 = kRotationWeight * kRotationWeight,
                 o2 = kOffDiagonalWeight * kOffDiagonalWeight;
    double* s = shape_w2.data() + kShapeDims * k;
    s[0] = s[1] = s[2] = r2 * w2;
    s[3] = w2, s[4] = o2 * w2, s[5] = w2;
    double* p = pose_w2.data() + pose_dims * k;
    // The pose PCA and fit weigh triangles as the rebuild does (rebuild_weight): their
    // least squares then approximate the rebuilt mesh's error.
    const double pw2 = rebuild_weight.empty() ? w2 : w2 * rebuild_weight[k];
    p[0] = p[1] = p[2] = r2 * pw2;
    if (pose_dims == 6) {
      p[3] = pw2, p[4] = o2 * pw2, p[5] = pw2;
    } else {  // xx, xy, yy, xz, yz, zz
      p[3] = pw2, p[4] = o2 * pw2, p[5] = pw2, p[6] = o2 * pw2, p[7] = o2 * pw2, p[8] = pw2;
    }
  }
  int offset = 0;
  for (Part& part : parts) {
    part.offset = offset;
    offset += static_cast<int>(part.basis.cols());
  }
  pose_components = offset;
  pose_variances.resize(pose_components);
  for (const Part& part : parts) {
    pose_variances.segment(part.offset, part.basis.cols()) = part.variances;
  }
  max_part_rows = 0;
  for (Part& part : parts) {
    part.basis_f = part.basis.cast<float>();
    max_part_rows = std::max(max_part_rows, part.basis.rows());
  }
  if (rig_nodes.size() != static_cast<int>(rig.nodes.size()))
    throw Error("the rig has " + std::to_string(rig.nodes.size()) + " nodes and " +
                std::to_string(rig_nodes.size()) + " node regressors");
  // A new identity: workspaces drop the shapes they cached for the model as it was.
  static std::atomic<uint64_t> next_id{0};
  id = ++next_id;
}

// ------------------------------------------------------------------------------------
// Per-triangle steps.

// Core triangles and markers from the template's geometry (see the header).
void ModelState::chooseCoreAndMarkers() {
  const Vertices& V = template_vertices;
  const double ymin = V.col(1).minCoeff(), ymax = V.col(1).maxCoeff(), H = ymax - ymin;
  const double cx = V.col(0).mean();
  core.clear();
  for (int k = 0; k < F(); ++k) {
    const Eigen::RowVector3d c =
        (V.row(triangles(k, 0)) + V.row(triangles(k, 1)) + V.row(triangles(k, 2))) / 3.0;
    if (c(1) >= ymin + 0.48 * H && c(1) <= ymin + 0.62 * H && std::abs(c(0) - cx) < 0.13) {
      core.push_back(k);
    }
  }
  if (core.empty()) {  // not a body: every triangle
    for (int k = 0; k < F(); ++k) core.push_back(k);
  }
  markers = anchorMarkersOf(V);
}

// Shape of triangle k from 6 parameters.
void ModelState::setShape(ShapeState& st, int k, const double* s) const {
  st.rel[k] = fastRotationExp(Vec3(s[0], s[1], s[2]));
  st.rot[k] = st.rel[k] * Q(k);
  st.def[k] = expSym2(s + 3);
  if (pose_dims == 9)
    st.none_cols[k].noalias() = Q(k).transpose() * st.rot[k].leftCols<2>() * st.def[k];
}
void ModelState::shapeParams(const Mat3& rel, const Mat2& def, double* s) {
  const Vec3 r = rotationLog(rel);
  s[0] = r(0), s[1] = r(1), s[2] = r(2);
  logSym2(def, s + 3);
}
// Pose residual of a body-frame triangle (R canonical -> body, deformation abc) against
// shape k of `st`, into p (pose_dims). world_r / sym (optional) receive log R_p in
// world axes and the conjugated stretch, whatever the frame.
void ModelState::extractPose(const ShapeState& st, int k, const Mat3& R, const Vec3& abc, double* p,
                             Vec3* world_r, Mat2* sym_out) const {
  const Mat2 M2 = sym2(abc) * safeInverse(st.def[k]);
  double c, s;
  Mat2 sym;
  polar2(M2, c, s, sym);
  const Mat3 Rp = R * rotZ(c, s) * st.rot[k].transpose();
  Vec3 r = rotationLog(Rp);
  if (world_r) *world_r = r;
  if (sym_out) *sym_out = sym;
  if (options.pose_frame == PoseFrame::kFull) r = st.rel[k].transpose() * r;
  p[0] = r(0), p[1] = r(1), p[2] = r(2);
  if (pose_dims == 6) {
    logSym2(sym, p + 3);
  } else {
    const Mat3 Qs = Q(k).transpose() * st.rel[k] * Q(k);
    logSym3(Qs * withNormal(sym) * Qs.transpose(), p + 3);
  }
}
// The in-plane columns of triangle k's map for pose parameters p on shape k.
void ModelState::composeMap(const ShapeState& st, int k, const double* p, Mat3& A) const {
  const Vec3 r(p[0], p[1], p[2]);
  Eigen::Matrix<double, 3, 2> cols;
  if (pose_dims == 6) {
    const Mat3 Rp =
        fastRotationExp(options.pose_frame == PoseFrame::kFull ? Vec3(st.rel[k] * r) : r);
    const Mat2 SD = expSym2(p + 3) * st.def[k];
    cols.noalias() = (Rp * st.rot[k].leftCols<2>()) * SD;
  } else {
    const Eigen::Matrix<double, 3, 2> ES = expSym3Times(p + 3, st.none_cols[k]);
    cols.noalias() = fastRotationExp(r) * (Q(k) * ES);
  }
  A.leftCols<2>() = cols;
  A.col(2).setZero();  // the rebuild reads the in-plane columns only
}

// The shape of a body-frame triangle given pose parameters p: rel (R_s Q^T), def.
// `frame` is the model's, or kDeformationOnly for world-axis residuals (6 parameters).
// Returns the estimate's conditioning: the smallest eigenvalue of the pose stretch
// (errors of the estimate grow as its inverse), at most 1.
double ModelState::invertShape(int k, const Mat3& R, const Vec3& abc, const double* p,
                               PoseFrame frame, Mat3& rel, Mat2& def) const {
  double conditioning = 1;
  const Eigen::Matrix<double, 3, 2> A = R.leftCols<2>() * sym2(abc);
  const Vec3 r(p[0], p[1], p[2]);
  Mat3 Rs;
  if (frame != PoseFrame::kNone) {
    const Mat2 sym = expSym2(p + 3);
    conditioning = std::min(1.0, minStretch2(p + 3));
    if (frame == PoseFrame::kFull) {
      // A = R_s E_c Sym D_s, E_c = Q^T exp(r) Q (the pose rotation in canonical axes).
      const Mat3 Ec = Q(k).transpose() * fastRotationExp(r) * Q(k);
      Mat3 W;
      solveShapeInPlane(A.col(0), A.col(1), sym, W, def);
      Rs = W * Ec.transpose();
    } else {
      const Mat3 RpT = fastRotationExp(r).transpose();
      const Eigen::Matrix<double, 3, 2> M = RpT * A;
      solveShapeInPlane(M.col(0), M.col(1), sym, Rs, def);
    }
  } else {
    // A = R_p Q E Q^T R_s D_s: R_s D_s ~ Q E^-1 Q^T R_p^T A (E is symmetric but not in
    // general of the in-plane form, so this is the polar decomposition of an estimate).
    double neg[6];
    for (int c = 0; c < 6; ++c) neg[c] = -p[3 + c];
    const Mat3 Einv = expSym3(neg);
    // exp's smallest eigenvalue, exp(min eig L): L's eigenvalues in closed form.
    Mat3 L;
    L << p[3], p[4], p[6], p[4], p[5], p[7], p[6], p[7], p[8];
    Eigen::SelfAdjointEigenSolver<Mat3> eig;
    eig.computeDirect(L, Eigen::EigenvaluesOnly);
    conditioning = std::min(1.0, std::exp(eig.eigenvalues()(0)));
    const Eigen::Matrix<double, 3, 2> M =
        Q(k) * Einv * Q(k).transpose() * fastRotationExp(r).transpose() * A;
    Mat3 U;
    Mat2 B;
    if (!planeFrame(M.col(0), M.col(1), U, B)) {
      Rs = Q(k);
      def.setIdentity();
    } else {
      double c, s;
      polar2(B, c, s, def);
      Rs = U * rotZ(c, s);
    }
  }
  rel = Rs * Q(k).transpose();
  return conditioning;
}

// Body-to-world rotation: area-weighted quaternion mean over the core triangles of the
// world rotation relative to the shape, R_world R_s^T.
Mat3 ModelState::globalRotation(const std::vector<Mat3>& Rw, const std::vector<Mat3>& Rs) const {
  QuaternionMean mean;
  for (int k : core) {
    mean.add(Eigen::Quaterniond(Mat3(Rw[k] * Rs[k].transpose())), tmpl->area[k]);
  }
  return mean.mean().toRotationMatrix();
}

// ------------------------------------------------------------------------------------
// Whole-mesh steps.

void ModelState::prepare(Scratch& ws) const {
  if (ws.model_id == id) return;
  ws.model_id = id;
  for (Scratch::CachedShape& c : ws.cache) c.valid = false;
  ws.current = 0;
  ws.normal_ready = false;
  ws.part_tmp_f.resize(max_part_rows);
  ws.y_f.resize(pose_components);
}

// Per-triangle rotation matrices and deformations of a mesh into R, def.
void ModelState::meshFrames(Scratch& ws, const Vertices& mesh, std::vector<Mat3>& R,
                            TriangleParameters& def) const {
  triangleMaps(*tmpl, mesh, ws.mesh_maps);
  decompose(ws.mesh_maps, ws.mesh_rot, def);
  if (static_cast<int>(R.size()) != F()) R.resize(F());
  for (int k = 0; k < F(); ++k) R[k] = fastRotationExp(ws.mesh_rot.row(k).transpose());
}

// Makes x the current shape. A miss replaces the least recently used entry, or with
// `replace_current` the current one (projection's intermediate shapes must not evict
// a body that stays in use). Returns whether it computed the shape (a miss).
bool ModelState::updateShape(Scratch& ws, const Eigen::VectorXd& x, bool replace_current) const {
  for (int e = 0; e < 2; ++e) {
    const Scratch::CachedShape& c = ws.cache[e];
    if (c.valid && c.x.size() == x.size() && (c.x.array() == x.array()).all()) {
      ws.current = e;
      return false;
    }
  }
  if (!replace_current && ws.cache[ws.current].valid) ws.current = 1 - ws.current;
  for (Scratch::CachedShape& c : ws.cache) {  // both sized at once: the second allocates nothing
    if (c.s.size() != shape_mean.size()) c.s.resize(shape_mean.size());
    if (c.x.size() != x.size()) c.x.resize(x.size());
    c.state.resize(F());
  }
  Scratch::CachedShape& c = ws.cache[ws.current];
  c.s.noalias() = shape_basis * x;
  c.s += shape_mean;
  for (int k = 0; k < F(); ++k) setShape(c.state, k, c.s.data() + kShapeDims * k);
  c.x = x;
  c.valid = true;
  return true;
}

// ws.p_vec = pose_centre + the parts' bases times y.
void ModelState::poseVector(Scratch& ws, const Eigen::VectorXd& y) const {
  if (ws.p_vec.size() != pose_centre.size()) ws.p_vec.resize(pose_centre.size());
  ws.p_vec = pose_centre;
  for (const Part& part : parts) {
    const int n = static_cast<int>(part.basis.rows()), kc = static_cast<int>(part.basis.cols());
    if (ws.part_tmp.size() < n) ws.part_tmp.resize(n);
    ws.part_tmp.head(n).noalias() = part.basis * y.segment(part.offset, kc);
    for (size_t i = 0; i < part.triangles.size(); ++i) {
      double* dst = ws.p_vec.data() + pose_dims * part.triangles[i];
      const double* src = ws.part_tmp.data() + pose_dims * i;
      for (int j = 0; j < pose_dims; ++j) dst[j] += src[j];
    }
  }
}

// y = the weighted least-squares fit of p on every part's basis.
void ModelState::fitPose(Scratch& ws, const Eigen::VectorXd& p, Eigen::VectorXd& y) const {
  if (y.size() != pose_components) y.resize(pose_components);
  for (const Part& part : parts) {
    const int n = static_cast<int>(part.basis.rows()), kc = static_cast<int>(part.basis.cols());
    if (ws.part_tmp.size() < n) ws.part_tmp.resize(n);
    for (size_t i = 0; i < part.triangles.size(); ++i) {
      const int base = pose_dims * part.triangles[i];
      for (int j = 0; j < pose_dims; ++j) {
        ws.part_tmp(pose_dims * i + j) = (p(base + j) - pose_centre(base + j)) * pose_w2(base + j);
      }
    }
    // The basis is orthonormal in the weighted space: the fit is a projection.
    y.segment(part.offset, kc).noalias() = part.basis.transpose() * ws.part_tmp.head(n);
  }
}

void ModelState::synthesizeBody(Scratch& ws, const Eigen::VectorXd& x, const Eigen::VectorXd& y,
                                Vertices& out) const {
  if (x.size() != shape_basis.cols()) {
    throw Error("BilinearModel::synthesize: " + std::to_string(x.size()) +
                " shape coefficients, the model has " + std::to_string(shape_basis.cols()));
  }
  if (y.size() != pose_components) {
    throw Error("BilinearModel::synthesize: " + std::to_string(y.size()) +
                " pose coefficients, the model has " + std::to_string(pose_components));
  }
  prepare(ws);
  updateShape(ws, x);
  const ShapeState& st = ws.cache[ws.current].state;
  if (static_cast<int>(ws.maps.size()) != F()) ws.maps.resize(F());
  // Per part: its pose parameters (float product), then its triangles' maps while they
  // are in cache.
  ws.y_f = y.cast<float>();
  double p[9];
  for (const Part& part : parts) {
    const Eigen::MatrixXf& basis = part.basis_f;
    const int n = static_cast<int>(basis.rows()), kc = static_cast<int>(basis.cols());
    ws.part_tmp_f.head(n).noalias() = basis * ws.y_f.segment(part.offset, kc);
    for (size_t i = 0; i < part.triangles.size(); ++i) {
      const int k = part.triangles[i];
      const double* centre = pose_centre.data() + pose_dims * k;
      const float* d = ws.part_tmp_f.data() + pose_dims * i;
      for (int j = 0; j < pose_dims; ++j) p[j] = centre[j] + d[j];
      composeMap(st, k, p, ws.maps[k]);
    }
  }
  poisson->solve(ws.maps, ws.poisson, out);
}

// Central differences of the per-triangle maps, one Poisson solve per column: the solve
// is affine in the maps (its constant part, the solve of zero maps, is that of
// disconnected components' fixed centroids), so the solve of a difference of maps less
// the solve of none is the difference of the meshes. A pose column moves only its part's
// triangles; a shape column moves all of them.
void ModelState::vertexJacobian(Scratch& ws, const Eigen::VectorXd& x, const Eigen::VectorXd& y,
                                const std::vector<int>& shape_columns,
                                const std::vector<int>& pose_columns, const std::vector<int>& rows,
                                Eigen::MatrixXd& J) const {
  const char* who = "BilinearModel::vertexJacobian: ";
  if (x.size() != shape_basis.cols() || y.size() != pose_components) {
    throw Error(std::string(who) + std::to_string(x.size()) + " shape and " +
                std::to_string(y.size()) + " pose coefficients, the model has " +
                std::to_string(shape_basis.cols()) + " and " + std::to_string(pose_components));
  }
  for (int c : shape_columns) {
    if (c < 0 || c >= shape_basis.cols()) {
      throw Error(std::string(who) + "shape coefficient " + std::to_string(c) + " out of range");
    }
  }
  for (int c : pose_columns) {
    if (c < 0 || c >= pose_components) {
      throw Error(std::string(who) + "pose coefficient " + std::to_string(c) + " out of range");
    }
  }
  const int V = static_cast<int>(template_vertices.rows());
  for (int r : rows) {
    if (r < 0 || r >= V)
      throw Error(std::string(who) + "vertex " + std::to_string(r) + " out of range");
  }
  prepare(ws);
  updateShape(ws, x);
  const Scratch::CachedShape& shape = ws.cache[ws.current];
  poseVector(ws, y);
  const int n = F();
  if (static_cast<int>(ws.map_differences.size()) != n) ws.map_differences.assign(n, Mat3::Zero());
  poisson->solve(ws.map_differences, ws.poisson, ws.zero_solution);
  J.resize(3 * static_cast<Eigen::Index>(rows.size()),
           static_cast<Eigen::Index>(shape_columns.size() + pose_columns.size()));
  // Column `column` of J: the solve of the maps' differences, times `scale` (one over the
  // coefficient's difference).
  auto store = [&](Eigen::Index column, double scale) {
    poisson->solve(ws.map_differences, ws.poisson, ws.jacobian_column);
    for (size_t r = 0; r < rows.size(); ++r) {
      for (int d = 0; d < 3; ++d) {
        J(3 * r + d, column) =
            scale * (ws.jacobian_column(rows[r], d) - ws.zero_solution(rows[r], d));
      }
    }
  };
  // Steps of a hundredth of each coefficient's prior deviation: the maps are smooth on that
  // scale, and the differences stay far above the exponentials' rounding.
  Mat3 plus, minus;
  ws.jacobian_plus.resize(n);
  ws.jacobian_minus.resize(n);
  if (pose_dims == 9 && !shape_columns.empty()) {
    if (static_cast<int>(ws.pose_sides.size()) != n) ws.pose_sides.resize(n);
    for (int k = 0; k < n; ++k) {
      const double* p = ws.p_vec.data() + pose_dims * k;
      ws.pose_sides[k].noalias() = fastRotationExp(p[0], p[1], p[2]) * Q(k) * expSym3(p + 3);
    }
  }
  for (size_t j = 0; j < shape_columns.size(); ++j) {
    const int c = shape_columns[j];
    const double deviation = std::sqrt(std::max(shape_variances(c), 1e-12));
    if (pose_dims == 9) {
      // A = (R_p Q exp L_p) (the shape's columns): the pose side once, and a forward
      // difference, the shape's exponentials being closed forms exact to rounding.
      const double step = 1e-3 * deviation;
      ws.shape_plus = shape.s + step * shape_basis.col(c);
      for (int k = 0; k < n; ++k) {
        setShape(ws.jacobian_plus, k, ws.shape_plus.data() + kShapeDims * k);
        ws.map_differences[k].leftCols<2>().noalias() =
            ws.pose_sides[k] * (ws.jacobian_plus.none_cols[k] - shape.state.none_cols[k]);
      }
      store(static_cast<Eigen::Index>(j), 1.0 / step);
      continue;
    }
    const double step = 1e-2 * deviation;
    ws.shape_plus = shape.s + step * shape_basis.col(c);
    ws.shape_minus = shape.s - step * shape_basis.col(c);
    for (int k = 0; k < n; ++k) {
      setShape(ws.jacobian_plus, k, ws.shape_plus.data() + kShapeDims * k);
      setShape(ws.jacobian_minus, k, ws.shape_minus.data() + kShapeDims * k);
      const double* p = ws.p_vec.data() + pose_dims * k;
      composeMap(ws.jacobian_plus, k, p, plus);
      composeMap(ws.jacobian_minus, k, p, minus);
      ws.map_differences[k] = plus - minus;
    }
    store(static_cast<Eigen::Index>(j), 0.5 / step);
  }
  std::fill(ws.map_differences.begin(), ws.map_differences.end(), Mat3::Zero());
  double p_plus[9], p_minus[9];
  for (size_t j = 0; j < pose_columns.size(); ++j) {
    const int c = pose_columns[j];
    const auto part_it = std::upper_bound(parts.begin(), parts.end(), c,
                                          [](int v, const Part& part) { return v < part.offset; });
    const Part& part = *(part_it - 1);
    const int local = c - part.offset;
    const double step = 1e-2 * std::sqrt(std::max(pose_variances(c), 1e-12));
    for (size_t i = 0; i < part.triangles.size(); ++i) {
      const int k = part.triangles[i];
      const double* p = ws.p_vec.data() + pose_dims * k;
      for (int d = 0; d < pose_dims; ++d) {
        const double delta = step * part.basis(pose_dims * static_cast<Eigen::Index>(i) + d, local);
        p_plus[d] = p[d] + delta;
        p_minus[d] = p[d] - delta;
      }
      composeMap(shape.state, k, p_plus, plus);
      composeMap(shape.state, k, p_minus, minus);
      ws.map_differences[k] = plus - minus;
    }
    store(static_cast<Eigen::Index>(shape_columns.size() + j), 0.5 / step);
    for (int k : part.triangles) ws.map_differences[k].setZero();
  }
}

// The body frame of the mesh in ws.R_world for the current shape: G, ws.R_body.
Mat3 ModelState::toBody(Scratch& ws) const {
  const Mat3 G = globalRotation(ws.R_world, ws.cache[ws.current].state.rot);
  if (static_cast<int>(ws.R_body.size()) != F()) ws.R_body.resize(F());
  for (int k = 0; k < F(); ++k) ws.R_body[k] = G.transpose() * ws.R_world[k];
  return G;
}

void ModelState::poseStep(Scratch& ws, Eigen::VectorXd& y) const {
  if (ws.p_est.size() != pose_dims * F()) ws.p_est.resize(pose_dims * F());
  const ShapeState& st = ws.cache[ws.current].state;
  for (int k = 0; k < F(); ++k) {
    extractPose(st, k, ws.R_body[k], ws.mesh_def.row(k).transpose(),
                ws.p_est.data() + pose_dims * k);
  }
  fitPose(ws, ws.p_est, y);
}

// The per-triangle shape estimates s_est (6F) of the mesh in ws.R_body / ws.mesh_def for
// pose y, and their least-squares weights omega (6F, weighted units). A triangle's
// weight is its conditioning squared (the estimate divides by the pose stretch, so a
// crushed triangle's is unreliable) times a Cauchy weight of its distance from the
// current shape (kRobustScale, weighted units): a few triangles whose pose the PCA
// misses badly cannot drag x away.
void ModelState::shapeEstimate(Scratch& ws, const Eigen::VectorXd& y, Eigen::VectorXd& s_est,
                               Eigen::VectorXd& omega) const {
  constexpr double kRobustScale = 0.25;
  poseVector(ws, y);
  const Eigen::VectorXd& s_now = ws.cache[ws.current].s;
  const int n = F();
  if (s_est.size() != kShapeDims * n) s_est.resize(kShapeDims * n);
  if (omega.size() != kShapeDims * n) omega.resize(kShapeDims * n);
  for (int k = 0; k < n; ++k) {
    Mat3 rel;
    Mat2 def;
    const double cond = invertShape(k, ws.R_body[k], ws.mesh_def.row(k).transpose(),
                                    ws.p_vec.data() + pose_dims * k, options.pose_frame, rel, def);
    double* se = s_est.data() + kShapeDims * k;
    shapeParams(rel, def, se);
    double dev2 = 0;
    for (int c = 0; c < kShapeDims; ++c) {
      const double d = se[c] - s_now(kShapeDims * k + c);
      dev2 += shape_w2(kShapeDims * k + c) * d * d;
    }
    const double w = cond * cond / (1 + dev2 / (kRobustScale * kRobustScale));
    for (int c = 0; c < kShapeDims; ++c)
      omega(kShapeDims * k + c) = w * shape_w2(kShapeDims * k + c);
  }
}

// x given y: the shape estimates fitted on the shape basis by weighted least squares.
void ModelState::shapeStep(Scratch& ws, const Eigen::VectorXd& y, Eigen::VectorXd& x,
                           bool exact) const {
  shapeEstimate(ws, y, ws.s_est, ws.omega);
  const Eigen::VectorXd& s_now = ws.cache[ws.current].s;
  const int ks = static_cast<int>(shape_basis.cols());
  if (ks == 0) {
    x.resize(0);
    return;
  }
  // (B^T Omega B + eps I) x = B^T Omega (s - mean). The normal matrix (6F x Ks^2, most
  // of a projection's time) is formed only when `exact`; otherwise the last one
  // preconditions one refinement step from the current shape x,
  //   x += N^-1 B^T Omega (s - (mean + B x)),
  // whose fixed point is the same weighted solution (the weights settle in a few
  // iterations, so the projection loop converges to it as before).
  if (!exact && ws.normal_ready && x.size() == ks) {
    ws.resid = (ws.s_est - s_now).cwiseProduct(ws.omega);
    x.noalias() += ws.normal_ldlt.solve(shape_basis.transpose() * ws.resid);
    return;
  }
  if (ws.weighted_basis.rows() != shape_basis.rows() || ws.weighted_basis.cols() != ks) {
    ws.weighted_basis.resize(shape_basis.rows(), ks);
  }
  ws.weighted_basis = ws.omega.asDiagonal() * shape_basis;
  Eigen::MatrixXd normal = shape_basis.transpose() * ws.weighted_basis;
  normal.diagonal().array() += 1e-9 * std::max(1.0, normal.diagonal().maxCoeff());
  ws.normal_ldlt.compute(normal);
  ws.normal_ready = true;
  const Eigen::VectorXd rhs = ws.weighted_basis.transpose() * (ws.s_est - shape_mean);
  x = ws.normal_ldlt.solve(rhs);
}

void ModelState::checkMesh(const Vertices& mesh, const char* who) const {
  if (mesh.rows() != template_vertices.rows()) {
    throw Error(std::string("BilinearModel::") + who + ": mesh has " + std::to_string(mesh.rows()) +
                " vertices, the model's topology " + std::to_string(template_vertices.rows()));
  }
  if (!mesh.allFinite()) throw Error(std::string("BilinearModel::") + who + ": mesh is not finite");
}

// ------------------------------------------------------------------------------------
// Projection.

namespace {
// The largest absolute change between two coefficient vectors (0 for empty ones).
double largestChange(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return a.size() ? (a - b).cwiseAbs().maxCoeff() : 0.0;
}
}  // namespace

ProjectionResult ModelState::project(Scratch& ws, const Vertices& mesh, const ProjectionOptions& po,
                                     Eigen::VectorXd& x, Eigen::VectorXd& y, Mat3& G) const {
  prepare(ws);
  meshFrames(ws, mesh, ws.R_world, ws.mesh_def);
  x = Eigen::VectorXd::Zero(shape_basis.cols());
  y = Eigen::VectorXd::Zero(pose_components);
  bool scratch = updateShape(ws, x);  // the intermediate shapes then share one entry
  ProjectionResult result;
  int it = 0;
  for (it = 1; it <= po.max_iterations; ++it) {
    ws.x_prev = x;
    ws.y_prev = y;
    G = toBody(ws);
    poseStep(ws, y);
    shapeStep(ws, y, x, /*exact=*/(it & (it - 1)) == 0);  // iterations 1, 2, 4, 8, ...
    scratch = updateShape(ws, x, scratch) || scratch;
    double change = 0;  // std::max keeps 0 over a NaN, as the loop always has
    change = std::max(change, largestChange(x, ws.x_prev));
    change = std::max(change, largestChange(y, ws.y_prev));
    result.last_change = change;
    if (result.last_change < po.tolerance) {
      result.converged = true;
      break;
    }
  }
  result.iterations = std::min(it, po.max_iterations);
  // y and G exactly for the final x.
  G = toBody(ws);
  poseStep(ws, y);
  return result;
}

ProjectionResult ModelState::projectShape(Scratch& ws, const Vertices& mesh,
                                          const Eigen::VectorXd& y, const ProjectionOptions& po,
                                          Eigen::VectorXd& x, Mat3& G) const {
  prepare(ws);
  meshFrames(ws, mesh, ws.R_world, ws.mesh_def);
  x = Eigen::VectorXd::Zero(shape_basis.cols());
  bool scratch = updateShape(ws, x);
  ProjectionResult result;
  for (int it = 0; it < po.max_iterations; ++it) {
    ws.x_prev = x;
    G = toBody(ws);
    shapeStep(ws, y, x, /*exact=*/((it + 1) & it) == 0);  // iterations 1, 2, 4, 8, ...
    scratch = updateShape(ws, x, scratch) || scratch;
    result.iterations = it + 1;
    result.last_change = largestChange(x, ws.x_prev);
    if (x.size() == 0 || result.last_change < po.tolerance) {
      result.converged = true;
      break;
    }
  }
  G = toBody(ws);
  return result;
}

}  // namespace bilinear

const char* shapeDefinitionName(ShapeDefinition d) {
  return d == ShapeDefinition::kSeedMean ? "seed-mean" : "reference-pose";
}
const char* poseFrameName(PoseFrame f) {
  switch (f) {
    case PoseFrame::kFull:
      return "full";
    case PoseFrame::kDeformationOnly:
      return "deformation-only";
    case PoseFrame::kNone:
      return "none";
  }
  return "?";
}
const char* poseSpaceName(PoseSpace s) {
  return s == PoseSpace::kGlobalPca ? "global-pca" : "part-pca";
}

BilinearOptions seedFormulation(BilinearOptions like) {
  like.shape_definition = ShapeDefinition::kSeedMean;
  like.pose_frame = PoseFrame::kFull;
  like.pose_space = PoseSpace::kGlobalPca;
  like.rebuild_rigidity = 0;
  return like;
}

void BilinearOptions::Check() const {
  if (shape_components < 1) throw Error("bilinear model: shape_components must be positive");
  if (pose_components < 1) throw Error("bilinear model: pose_components must be positive");
  if (parts < 1) throw Error("bilinear model: parts must be positive");
  if (!(part_position_weight >= 0)) throw Error("bilinear model: negative part_position_weight");
  if (components_per_part < 1) throw Error("bilinear model: components_per_part must be positive");
  if (!(rebuild_rigidity >= 0) || !std::isfinite(rebuild_rigidity)) {
    throw Error("bilinear model: rebuild_rigidity must be finite and non-negative");
  }
  if (shape_definition == ShapeDefinition::kReferencePose && reference_pose.empty()) {
    throw Error("bilinear model: empty reference_pose");
  }
}

// ------------------------------------------------------------------------------------
// The public API.

using bilinear::Mat3;
using bilinear::Vec3;

void ProjectionOptions::Check() const {
  if (max_iterations < 1) throw Error("projection: max_iterations must be at least 1");
  if (!(tolerance >= 0) || !std::isfinite(tolerance)) {
    throw Error("projection: tolerance must be finite and non-negative");
  }
}

BilinearModel::Workspace::Workspace() : scratch_(std::make_unique<bilinear::Scratch>()) {}
BilinearModel::Workspace::~Workspace() = default;
BilinearModel::Workspace::Workspace(Workspace&&) noexcept = default;
BilinearModel::Workspace& BilinearModel::Workspace::operator=(Workspace&&) noexcept = default;

BilinearModel BilinearModel::learn(const Database& database, const BilinearOptions& options,
                                   const std::vector<int>& subjects,
                                   const std::function<void(const char*, int, int)>& progress) {
  BilinearModel model;
  bilinear::learnModel(database, options, subjects, progress, *model.impl_);
  return model;
}

void BilinearModel::synthesize(const ShapeCoefficients& x, const PoseCoefficients& y,
                               Workspace& workspace, Vertices& out) const {
  impl_->synthesizeBody(*workspace.scratch_, x.x, y.y, out);
}

void BilinearModel::synthesize(const ShapeCoefficients& x, const PoseCoefficients& y,
                               const Eigen::Isometry3d& world_from_body, Workspace& workspace,
                               Vertices& out) const {
  impl_->synthesizeBody(*workspace.scratch_, x.x, y.y, out);
  const Mat3 R = world_from_body.linear();
  const Vec3 t = world_from_body.translation();
  for (Eigen::Index i = 0; i < out.rows(); ++i) {
    const Vec3 v = out.row(i).transpose();
    out.row(i) = (R * v + t).transpose();
  }
}

namespace {
// The pose that puts a body-frame mesh where `mesh` is: rotation G, its mean vertex.
void setWorldFromBody(const Mat3& G, const Vertices& mesh, Eigen::Isometry3d* world_from_body) {
  if (!world_from_body) return;
  world_from_body->setIdentity();
  world_from_body->linear() = G;
  world_from_body->translation() = mesh.colwise().mean().transpose();
}
}  // namespace

ProjectionResult BilinearModel::project(const Vertices& mesh, Workspace& workspace,
                                        ShapeCoefficients& x, PoseCoefficients& y,
                                        Eigen::Isometry3d* world_from_body,
                                        const ProjectionOptions& options) const {
  options.Check();
  impl_->checkMesh(mesh, "project");
  Mat3 G = Mat3::Identity();
  const ProjectionResult result = impl_->project(*workspace.scratch_, mesh, options, x.x, y.y, G);
  setWorldFromBody(G, mesh, world_from_body);
  return result;
}

void BilinearModel::projectPose(const Vertices& mesh, const ShapeCoefficients& x,
                                Workspace& workspace, PoseCoefficients& y,
                                Eigen::Isometry3d* world_from_body) const {
  const bilinear::ModelState& m = *impl_;
  m.checkMesh(mesh, "projectPose");
  if (x.x.size() != m.shape_basis.cols()) {
    throw Error("BilinearModel::projectPose: " + std::to_string(x.x.size()) +
                " shape coefficients, the model has " + std::to_string(m.shape_basis.cols()));
  }
  bilinear::Scratch& ws = *workspace.scratch_;
  m.prepare(ws);
  m.meshFrames(ws, mesh, ws.R_world, ws.mesh_def);
  m.updateShape(ws, x.x);
  const Mat3 G = m.toBody(ws);
  m.poseStep(ws, y.y);
  setWorldFromBody(G, mesh, world_from_body);
}

ProjectionResult BilinearModel::projectShape(const Vertices& mesh, const PoseCoefficients& y,
                                             Workspace& workspace, ShapeCoefficients& x,
                                             Eigen::Isometry3d* world_from_body,
                                             const ProjectionOptions& options) const {
  options.Check();
  const bilinear::ModelState& m = *impl_;
  m.checkMesh(mesh, "projectShape");
  if (y.y.size() != m.pose_components) {
    throw Error("BilinearModel::projectShape: " + std::to_string(y.y.size()) +
                " pose coefficients, the model has " + std::to_string(m.pose_components));
  }
  Mat3 G = Mat3::Identity();
  const ProjectionResult result = m.projectShape(*workspace.scratch_, mesh, y.y, options, x.x, G);
  setWorldFromBody(G, mesh, world_from_body);
  return result;
}

void ShapeEvidence::reset(int shape_components) {
  information.setZero(shape_components, shape_components);
  vector.setZero(shape_components);
  meshes = 0;
}

void ShapeEvidence::add(const ShapeEvidence& other, double weight) {
  if (!(weight >= 0)) throw Error("ShapeEvidence::add: weight must be >= 0");
  if (other.vector.size() != vector.size() || other.information.rows() != information.rows()) {
    throw Error("ShapeEvidence::add: evidence of " + std::to_string(other.vector.size()) +
                " shape components added to " + std::to_string(vector.size()));
  }
  information += weight * other.information;
  vector += weight * other.vector;
  meshes += other.meshes;
}

void BilinearModel::addShapeEvidence(const Vertices& mesh, const PoseCoefficients& y,
                                     const ShapeCoefficients& x_now, Workspace& workspace,
                                     ShapeEvidence& evidence) const {
  const bilinear::ModelState& m = *impl_;
  m.checkMesh(mesh, "addShapeEvidence");
  const int ks = static_cast<int>(m.shape_basis.cols());
  if (x_now.x.size() != ks || y.y.size() != m.pose_components) {
    throw Error("BilinearModel::addShapeEvidence: " + std::to_string(x_now.x.size()) +
                " shape and " + std::to_string(y.y.size()) + " pose coefficients, the model has " +
                std::to_string(ks) + " and " + std::to_string(m.pose_components));
  }
  if (evidence.vector.size() == 0 && evidence.meshes == 0) evidence.reset(ks);
  if (evidence.vector.size() != ks || evidence.information.rows() != ks) {
    throw Error("BilinearModel::addShapeEvidence: evidence of " +
                std::to_string(evidence.vector.size()) + " shape components, the model has " +
                std::to_string(ks));
  }
  bilinear::Scratch& ws = *workspace.scratch_;
  m.prepare(ws);
  m.meshFrames(ws, mesh, ws.R_world, ws.mesh_def);
  m.updateShape(ws, x_now.x);
  m.toBody(ws);
  m.shapeEstimate(ws, y.y, ws.s_est, ws.omega);
  if (ws.weighted_basis.rows() != m.shape_basis.rows() || ws.weighted_basis.cols() != ks) {
    ws.weighted_basis.resize(m.shape_basis.rows(), ks);
  }
  ws.weighted_basis = ws.omega.asDiagonal() * m.shape_basis;
  evidence.information.noalias() += m.shape_basis.transpose() * ws.weighted_basis;
  evidence.vector.noalias() += ws.weighted_basis.transpose() * (ws.s_est - m.shape_mean);
  ++evidence.meshes;
}

ShapeCoefficients BilinearModel::solveShape(const ShapeEvidence& evidence,
                                            double prior_weight) const {
  const bilinear::ModelState& m = *impl_;
  const int ks = static_cast<int>(m.shape_basis.cols());
  if (evidence.vector.size() != ks || evidence.information.rows() != ks) {
    throw Error("BilinearModel::solveShape: evidence of " + std::to_string(evidence.vector.size()) +
                " shape components, the model has " + std::to_string(ks));
  }
  if (evidence.meshes == 0) throw Error("BilinearModel::solveShape: no mesh in the evidence");
  if (!(prior_weight >= 0)) throw Error("BilinearModel::solveShape: prior_weight must be >= 0");
  Eigen::MatrixXd normal = evidence.information;
  if (prior_weight > 0) {
    normal.diagonal() += prior_weight * m.shape_variances.cwiseMax(1e-12).cwiseInverse();
  }
  // The same tiny ridge as the x-step, so that a flat direction stays at the mean.
  normal.diagonal().array() += 1e-9 * std::max(1.0, normal.diagonal().maxCoeff());
  return {normal.ldlt().solve(evidence.vector)};
}

PoseCoefficients BilinearModel::restPose() const {
  return {Eigen::VectorXd::Zero(impl_->pose_components)};
}
ShapeCoefficients BilinearModel::meanShape() const {
  return {Eigen::VectorXd::Zero(impl_->shape_basis.cols())};
}

const BilinearOptions& BilinearModel::options() const { return impl_->options; }
const Triangles& BilinearModel::triangles() const { return impl_->triangles; }
const Eigen::VectorXd& BilinearModel::shapeVariances() const { return impl_->shape_variances; }
const Eigen::VectorXd& BilinearModel::poseVariances() const { return impl_->pose_variances; }

std::vector<int> BilinearModel::leadingPoseComponents(int per_part) const {
  std::vector<int> columns;
  for (const bilinear::ModelState::Part& part : impl_->parts) {
    const int count = std::min(per_part, static_cast<int>(part.basis.cols()));
    for (int c = 0; c < count; ++c) columns.push_back(part.offset + c);
  }
  return columns;
}

void BilinearModel::vertexJacobian(const ShapeCoefficients& x, const PoseCoefficients& y,
                                   const std::vector<int>& shape_columns,
                                   const std::vector<int>& pose_columns,
                                   const std::vector<int>& rows, Workspace& workspace,
                                   Eigen::MatrixXd& J) const {
  impl_->vertexJacobian(*workspace.scratch_, x.x, y.y, shape_columns, pose_columns, rows, J);
}
int BilinearModel::vertexCount() const { return static_cast<int>(impl_->template_vertices.rows()); }
int BilinearModel::triangleCount() const { return impl_->F(); }
const Vertices& BilinearModel::templateVertices() const { return impl_->template_vertices; }
const std::vector<int>& BilinearModel::fullVertex() const { return impl_->full_vertex; }
const std::vector<int>& BilinearModel::triangleParts() const { return impl_->triangle_part; }
const std::vector<double>& BilinearModel::rebuildWeights() const { return impl_->rebuild_weight; }
int BilinearModel::partCount() const { return static_cast<int>(impl_->parts.size()); }
int BilinearModel::shapeComponentCount() const {
  return static_cast<int>(impl_->shape_basis.cols());
}
int BilinearModel::poseComponentCount() const { return impl_->pose_components; }
const std::vector<int>& BilinearModel::coreTriangles() const { return impl_->core; }
const ModelMarkers& BilinearModel::markers() const { return impl_->markers; }
const std::vector<std::string>& BilinearModel::boneNames() const { return impl_->bone_names; }
const std::vector<std::string>& BilinearModel::poseNames() const { return impl_->pose_names; }
const std::vector<int>& BilinearModel::trainingSubjects() const { return impl_->training_subjects; }

double BilinearModel::shapeExplainedVariance() const {
  const Impl& m = *impl_;
  return m.shape_total_variance > 0 ? m.shape_variances.sum() / m.shape_total_variance : 1.0;
}
bool BilinearModel::hasMeasurementRegressor() const { return !impl_->measurements.empty(); }
BodyMeasurements BilinearModel::predictMeasurements(const ShapeCoefficients& x) const {
  if (impl_->measurements.empty()) {
    throw Error("BilinearModel::predictMeasurements: the model has no measurement regressor");
  }
  if (x.x.size() != impl_->measurements.inputSize()) {
    throw Error("BilinearModel::predictMeasurements: " + std::to_string(x.x.size()) +
                " shape coefficients, the model has " +
                std::to_string(impl_->measurements.inputSize()));
  }
  return impl_->measurements.predict(x.x);
}

BilinearModel::AffineHeight BilinearModel::heightRegression() const {
  if (impl_->measurements.empty()) {
    throw Error("BilinearModel::heightRegression: the model has no measurement regressor");
  }
  return {impl_->measurements.heightIntercept(), impl_->measurements.heightWeights()};
}

bool BilinearModel::hasKeypointRegressor() const { return !impl_->keypoints.empty(); }
bool BilinearModel::hasRig() const { return !impl_->rig.empty(); }
const SkeletonRig& BilinearModel::rig() const { return impl_->rig; }

void BilinearModel::rigNodeRest(const Vertices& rest_mesh, Vertices& node_rest) const {
  const bilinear::ModelState& m = *impl_;
  if (m.rig.empty()) throw Error("BilinearModel::rigNodeRest: the model has no rig");
  if (rest_mesh.rows() != m.template_vertices.rows())
    throw Error("BilinearModel::rigNodeRest: a mesh of " + std::to_string(rest_mesh.rows()) +
                " vertices, the model has " + std::to_string(m.template_vertices.rows()));
  const Eigen::Index N = static_cast<Eigen::Index>(m.rig.nodes.size());
  if (node_rest.rows() != N) node_rest.resize(N, 3);
  for (Eigen::Index n = 0; n < N; ++n)
    node_rest.row(n) = m.rig_nodes.apply(rest_mesh, static_cast<int>(n)).transpose();
}
const std::vector<std::string>& BilinearModel::keypointNames() const {
  return impl_->keypoints.names;
}
int BilinearModel::keypointIndex(const std::string& name) const {
  const auto& names = impl_->keypoints.names;
  const auto it = std::find(names.begin(), names.end(), name);
  return it == names.end() ? -1 : static_cast<int>(it - names.begin());
}
const std::vector<std::pair<int, double>>& BilinearModel::keypointWeights(int k) const {
  if (k < 0 || k >= impl_->keypoints.size()) {
    throw Error("BilinearModel::keypointWeights: keypoint " + std::to_string(k) +
                " out of range (" + std::to_string(impl_->keypoints.size()) + " keypoints)");
  }
  return impl_->keypoints.weights[k];
}
const KeypointRegressor& BilinearModel::keypointRegressor() const { return impl_->keypoints; }
Eigen::Vector3d BilinearModel::keypoint(const Vertices& mesh, int k) const {
  if (mesh.rows() != impl_->template_vertices.rows()) impl_->checkMesh(mesh, "keypoint");
  if (k < 0 || k >= impl_->keypoints.size()) {
    throw Error("BilinearModel::keypoint: keypoint " + std::to_string(k) + " out of range (" +
                std::to_string(impl_->keypoints.size()) + " keypoints)");
  }
  return impl_->keypoints.apply(mesh, k);
}

double BilinearModel::poseExplainedVariance() const {
  double held = 0, total = 0;
  for (const auto& part : impl_->parts) {
    held += part.variances.sum();
    total += part.total_variance;
  }
  return total > 0 ? held / total : 1.0;
}

BilinearModel::BilinearModel() : impl_(std::make_unique<Impl>()) {}
BilinearModel::~BilinearModel() = default;
BilinearModel::BilinearModel(BilinearModel&&) noexcept = default;
BilinearModel& BilinearModel::operator=(BilinearModel&&) noexcept = default;

}  // namespace embody
