#include "model/poisson.h"

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <string>

#include "core/error.h"
#include "core/union_find.h"

#ifdef EMBODY_HAVE_CHOLMOD
#include <cholmod.h>
#endif

namespace embody {
namespace {

using SparseMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;
using Matrix32 = Eigen::Matrix<double, 3, 2>;
using ColMatrixX3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::ColMajor>;

}  // namespace

// The scratch of one solve (PoissonRebuild::Workspace).
struct PoissonRebuild::WorkspaceImpl {
  uint64_t rebuild_id = 0;  // the rebuild it is sized for (Impl::id; 0: none yet)
  std::vector<Eigen::Vector3d> component_sum;
  ColMatrixX3 eigen_x;  // Eigen backend: the right-hand sides, solved in place
#ifdef EMBODY_HAVE_CHOLMOD
  // Its own cholmod_common: the solve writes into the common it is given (status, and
  // workspace), so threads must not share one. The factor is only read.
  cholmod_common common;
  cholmod_dense* rhs = nullptr;  // n x 3, the right-hand sides, assembled in place
  cholmod_dense* x = nullptr;    // n x 3, the solution; y, e: solve workspace
  cholmod_dense* y = nullptr;
  cholmod_dense* e = nullptr;
  WorkspaceImpl() { cholmod_start(&common); }
  ~WorkspaceImpl() {
    freeDense();
    cholmod_finish(&common);
  }
  void freeDense() {
    cholmod_free_dense(&x, &common);
    cholmod_free_dense(&y, &common);
    cholmod_free_dense(&e, &common);
    cholmod_free_dense(&rhs, &common);
  }
#endif
  WorkspaceImpl(const WorkspaceImpl&) = delete;
  WorkspaceImpl& operator=(const WorkspaceImpl&) = delete;
};

struct PoissonRebuild::Impl {
  int V = 0, F = 0;
  Triangles triangles;
  std::vector<Matrix32> W;       // #F: [[-1, -1], [1, 0], [0, 1]] C_k^-1, 1/m
  std::vector<Matrix32> area_W;  // #F: area_k W_k, m
  std::vector<double> area;      // #F: w_k area_k (the options' triangle weights), m^2
  // Unknown (row of the reduced, possibly permuted system) of each vertex; -1 pinned.
  std::vector<int> unknown;
  int n = 0;                   // unknowns
  std::vector<int> component;  // #V: component id
  std::vector<int> component_size;
  std::vector<Eigen::Vector3d> component_offset;  // template centroid - template mean
  PoissonOptions::Solver solver = PoissonOptions::Solver::kEigen;
  uint64_t id = 0;  // unique per rebuild: a workspace's key

  // Eigen backend: the factor of the permuted matrix.
  Eigen::SimplicialLLT<SparseMatrix, Eigen::Lower, Eigen::NaturalOrdering<int>> eigen_llt;

#ifdef EMBODY_HAVE_CHOLMOD
  // CHOLMOD's factor, freed by its own destructor (also when the constructor throws).
  // After construction it is only read: solves use their workspace's cholmod_common.
  struct Cholmod {
    cholmod_common common;
    bool started = false;
    cholmod_factor* factor = nullptr;
    Cholmod() = default;
    Cholmod(const Cholmod&) = delete;
    Cholmod& operator=(const Cholmod&) = delete;
    ~Cholmod() {
      if (!started) return;
      cholmod_free_factor(&factor, &common);
      cholmod_finish(&common);
    }
  };
  Cholmod cm;
#endif
  // The workspace of the two-argument solve.
  mutable Workspace own_workspace;

  explicit Impl(const TriangleTemplate& tmpl, const PoissonOptions& options);
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  // Steps of the constructor, in order.
  void setGradientOperators(const TriangleTemplate& tmpl, const PoissonOptions& options);
  // Fills component, component_size and n; returns each vertex's unknown before any
  // reordering (-1 for the pinned vertices).
  std::vector<int> findComponents();
  void setComponentOffsets(const TriangleTemplate& tmpl);
  SparseMatrix reducedLaplacian(const std::vector<int>& reduced) const;
  void chooseSolver(const PoissonOptions& options);
  void factorEigen(const SparseMatrix& L, const std::vector<int>& reduced);
  void factorCholmod(const SparseMatrix& L);

  // Sizes w for this rebuild, unless it already is.
  void prepare(WorkspaceImpl& w) const;
  // Right-hand side of the maps into b (n x 3, column-major, stride n).
  void assemble(const std::vector<Eigen::Matrix3d>& A, double* b) const;
  void checkMaps(const std::vector<Eigen::Matrix3d>& A) const {
    if (static_cast<int>(A.size()) != F) {
      throw Error("PoissonRebuild: " + std::to_string(A.size()) + " maps for " + std::to_string(F) +
                  " triangles");
    }
  }
};

PoissonRebuild::Impl::Impl(const TriangleTemplate& tmpl, const PoissonOptions& options)
    : V(tmpl.vertexCount()), F(tmpl.triangleCount()), triangles(tmpl.triangles) {
  static std::atomic<uint64_t> next_id{1};
  id = next_id++;
  setGradientOperators(tmpl, options);
  // Connected components (union-find over triangle corners); vertices of no triangle
  // are components of their own. One pinned vertex per component: its lowest index.
  const std::vector<int> reduced = findComponents();
  setComponentOffsets(tmpl);
  // L on the unknowns (pinned rows and columns dropped: pinned vertices sit at 0).
  const SparseMatrix L = reducedLaplacian(reduced);
  chooseSolver(options);
  unknown = reduced;
  if (solver == PoissonOptions::Solver::kEigen) {
    factorEigen(L, reduced);
  } else {
    factorCholmod(L);
  }
}

// Per-triangle gradient operators, and the triangle weights (checked) times the areas.
void PoissonRebuild::Impl::setGradientOperators(const TriangleTemplate& tmpl,
                                                const PoissonOptions& options) {
  W.resize(F);
  area_W.resize(F);
  area = tmpl.area;
  if (!options.triangle_weights.empty()) {
    if (static_cast<int>(options.triangle_weights.size()) != F) {
      throw Error("PoissonRebuild: " + std::to_string(options.triangle_weights.size()) +
                  " triangle weights for " + std::to_string(F) + " triangles");
    }
    for (int k = 0; k < F; ++k) {
      const double w = options.triangle_weights[k];
      if (!(w > 0) || !std::isfinite(w)) {
        throw Error("PoissonRebuild: triangle " + std::to_string(k) + " has weight " +
                    std::to_string(w) + " (must be positive and finite)");
      }
      area[k] *= w;
    }
  }
  Matrix32 G;
  G << -1, -1, 1, 0, 0, 1;
  for (int k = 0; k < F; ++k) {
    W[k] = G * tmpl.frame_inverse[k].topLeftCorner<2, 2>();
    area_W[k] = area[k] * W[k];
  }
}

std::vector<int> PoissonRebuild::Impl::findComponents() {
  UnionFind sets(V);  // each set's representative is its lowest vertex
  for (int k = 0; k < F; ++k) {
    for (int c = 1; c < 3; ++c) sets.unite(triangles(k, 0), triangles(k, c));
  }
  component.assign(V, -1);
  std::vector<int> root_component(V, -1);
  std::vector<int> reduced(V, -1);
  n = 0;
  for (int v = 0; v < V; ++v) {
    const int r = sets.find(v);
    if (root_component[r] < 0) {  // v is the lowest vertex of a new component: pinned
      root_component[r] = static_cast<int>(component_size.size());
      component_size.push_back(0);
    } else {
      reduced[v] = n++;
    }
    component[v] = root_component[r];
    ++component_size[component[v]];
  }
  return reduced;
}

void PoissonRebuild::Impl::setComponentOffsets(const TriangleTemplate& tmpl) {
  const int C = static_cast<int>(component_size.size());
  // Where each component's centroid goes: its template centroid relative to the
  // template's (zero for a single component).
  component_offset.assign(C, Eigen::Vector3d::Zero());
  if (C > 1) {
    const Eigen::Vector3d mean = tmpl.vertices.colwise().mean().transpose();
    for (int v = 0; v < V; ++v) component_offset[component[v]] += tmpl.vertices.row(v).transpose();
    for (int c = 0; c < C; ++c)
      component_offset[c] = component_offset[c] / component_size[c] - mean;
  }
}

SparseMatrix PoissonRebuild::Impl::reducedLaplacian(const std::vector<int>& reduced) const {
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(static_cast<size_t>(F) * 9);
  for (int k = 0; k < F; ++k) {
    const Eigen::Matrix3d block = area_W[k] * W[k].transpose();
    for (int i = 0; i < 3; ++i) {
      const int ri = reduced[triangles(k, i)];
      if (ri < 0) continue;
      for (int j = 0; j < 3; ++j) {
        const int rj = reduced[triangles(k, j)];
        if (rj >= 0) entries.emplace_back(ri, rj, block(i, j));
      }
    }
  }
  SparseMatrix L(n, n);
  L.setFromTriplets(entries.begin(), entries.end());
  L.makeCompressed();
  return L;
}

void PoissonRebuild::Impl::chooseSolver(const PoissonOptions& options) {
  solver = options.solver;
  if (solver == PoissonOptions::Solver::kAuto) solver = PoissonOptions::Solver::kCholmodSimplicial;
#ifndef EMBODY_HAVE_CHOLMOD
  solver = PoissonOptions::Solver::kEigen;
#endif
  if (n == 0) solver = PoissonOptions::Solver::kEigen;  // nothing to factor
}

void PoissonRebuild::Impl::factorEigen(const SparseMatrix& L, const std::vector<int>& reduced) {
  // Fill-reducing ordering applied up front, so the solve needs no permutation (Eigen's
  // in-place permutation allocates): unknown r becomes row q[r].
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> pinv;
  Eigen::AMDOrdering<int> amd;
  amd(L, pinv);
  const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> p = pinv.inverse();
  SparseMatrix Lp(n, n);
  Lp = L.twistedBy(p);  // Lp(p[i], p[j]) = L(i, j)
  for (int v = 0; v < V; ++v) {
    if (reduced[v] >= 0) unknown[v] = p.indices()[reduced[v]];
  }
  if (n > 0) eigen_llt.compute(Lp);
  if (n > 0 && eigen_llt.info() != Eigen::Success) {
    throw Error(
        "PoissonRebuild: the Laplacian of the template is not positive definite "
        "(Eigen SimplicialLLT failed)");
  }
}

// CHOLMOD's factor of L.
void PoissonRebuild::Impl::factorCholmod([[maybe_unused]] const SparseMatrix& L) {
#ifdef EMBODY_HAVE_CHOLMOD
  cholmod_common& common = cm.common;
  cholmod_start(&common);
  cm.started = true;
  common.supernodal = solver == PoissonOptions::Solver::kCholmodSupernodal ? CHOLMOD_SUPERNODAL
                                                                           : CHOLMOD_SIMPLICIAL;
  common.final_ll = 1;  // LL^T in the simplicial case too
  // The lower triangle of L as a CHOLMOD matrix (stype -1: only the lower part is used).
  const SparseMatrix lower = L.triangularView<Eigen::Lower>();
  cholmod_sparse* Lc = cholmod_allocate_sparse(n, n, lower.nonZeros(), /*sorted=*/1,
                                               /*packed=*/1, /*stype=*/-1, CHOLMOD_REAL, &common);
  if (!Lc) throw Error("PoissonRebuild: CHOLMOD could not allocate the Laplacian");
  std::copy(lower.outerIndexPtr(), lower.outerIndexPtr() + n + 1, static_cast<int*>(Lc->p));
  std::copy(lower.innerIndexPtr(), lower.innerIndexPtr() + lower.nonZeros(),
            static_cast<int*>(Lc->i));
  std::copy(lower.valuePtr(), lower.valuePtr() + lower.nonZeros(), static_cast<double*>(Lc->x));
  cm.factor = cholmod_analyze(Lc, &common);
  const bool ok =
      cm.factor && cholmod_factorize(Lc, cm.factor, &common) && common.status == CHOLMOD_OK;
  cholmod_free_sparse(&Lc, &common);
  if (!ok) {
    throw Error(
        "PoissonRebuild: CHOLMOD could not factor the Laplacian of the template "
        "(status " +
        std::to_string(common.status) + ")");
  }
#endif
}

void PoissonRebuild::Impl::prepare(WorkspaceImpl& w) const {
  if (w.rebuild_id == id) return;
  w.rebuild_id = 0;  // until sized
  w.component_sum.assign(component_size.size(), Eigen::Vector3d::Zero());
  if (solver == PoissonOptions::Solver::kEigen) {
    w.eigen_x.resize(n, 3);
  } else {
#ifdef EMBODY_HAVE_CHOLMOD
    w.freeDense();
    w.rhs = cholmod_zeros(n, 3, CHOLMOD_REAL, &w.common);
    if (!w.rhs) throw Error("PoissonRebuild: CHOLMOD could not allocate the right-hand side");
    // One solve now, so that the solution and workspace are allocated here, not per call.
    if (!cholmod_solve2(CHOLMOD_A, cm.factor, w.rhs, nullptr, &w.x, nullptr, &w.y, &w.e,
                        &w.common)) {
      throw Error("PoissonRebuild: CHOLMOD solve failed");
    }
#endif
  }
  w.rebuild_id = id;
}

void PoissonRebuild::Impl::assemble(const std::vector<Eigen::Matrix3d>& A, double* b) const {
  std::fill(b, b + static_cast<size_t>(n) * 3, 0.0);
  for (int k = 0; k < F; ++k) {
    // Rows: corners; columns: coordinates. area_k W_k (A_k [I2; 0])^T.
    const Eigen::Matrix3d g = area_W[k] * A[k].leftCols<2>().transpose();
    for (int i = 0; i < 3; ++i) {
      const int r = unknown[triangles(k, i)];
      if (r < 0) continue;
      b[r] += g(i, 0);
      b[r + n] += g(i, 1);
      b[r + 2 * n] += g(i, 2);
    }
  }
}

PoissonRebuild::PoissonRebuild(const Vertices& template_vertices, const Triangles& triangles,
                               const PoissonOptions& options)
    : PoissonRebuild(TriangleTemplate(template_vertices, triangles), options) {}

PoissonRebuild::PoissonRebuild(const TriangleTemplate& tmpl, const PoissonOptions& options)
    : impl_(std::make_unique<Impl>(tmpl, options)) {}

PoissonRebuild::~PoissonRebuild() = default;
PoissonRebuild::Workspace::Workspace() : impl_(std::make_unique<WorkspaceImpl>()) {}
PoissonRebuild::Workspace::~Workspace() = default;
PoissonRebuild::Workspace::Workspace(Workspace&&) noexcept = default;
PoissonRebuild::Workspace& PoissonRebuild::Workspace::operator=(Workspace&&) noexcept = default;
PoissonRebuild::PoissonRebuild(PoissonRebuild&&) noexcept = default;
PoissonRebuild& PoissonRebuild::operator=(PoissonRebuild&&) noexcept = default;

void PoissonRebuild::solve(const std::vector<Eigen::Matrix3d>& A, Vertices& out) const {
  solve(A, impl_->own_workspace, out);
}

void PoissonRebuild::solve(const std::vector<Eigen::Matrix3d>& A, Workspace& workspace,
                           Vertices& out) const {
  const Impl& m = *impl_;
  m.checkMaps(A);
  if (!workspace.impl_) workspace.impl_ = std::make_unique<WorkspaceImpl>();  // moved from
  WorkspaceImpl& w = *workspace.impl_;
  m.prepare(w);
  const double* x = nullptr;
  if (m.solver == PoissonOptions::Solver::kEigen) {
    m.assemble(A, w.eigen_x.data());
    if (m.n > 0) {
      m.eigen_llt.matrixL().solveInPlace(w.eigen_x);
      m.eigen_llt.matrixU().solveInPlace(w.eigen_x);
    }
    x = w.eigen_x.data();
  } else {
#ifdef EMBODY_HAVE_CHOLMOD
    m.assemble(A, static_cast<double*>(w.rhs->x));
    // The simplicial solve asks for a 4 x n workspace Y (it solves 4 columns at a time)
    // but leaves Y shaped 3 x n for our 3 right-hand sides (CHOLMOD 3.0), so the next call
    // would free and reallocate it: restore the shape it was allocated with.
    if (!m.cm.factor->is_super && w.y && w.y->ncol == static_cast<size_t>(m.n) &&
        w.y->nzmax >= 4 * static_cast<size_t>(m.n)) {
      w.y->nrow = w.y->d = 4;
    }
    // The factor is only read (the solve writes into X, Y, E and w.common), so threads
    // with their own workspaces may solve with it at once.
    if (!cholmod_solve2(CHOLMOD_A, m.cm.factor, w.rhs, nullptr, &w.x, nullptr, &w.y, &w.e,
                        &w.common)) {
      throw Error("PoissonRebuild: CHOLMOD solve failed");
    }
    x = static_cast<const double*>(w.x->x);
#endif
  }
  if (out.rows() != m.V) out.resize(m.V, 3);
  // Pinned vertices at 0; then each component moved to its centroid offset.
  for (auto& s : w.component_sum) s.setZero();
  for (int v = 0; v < m.V; ++v) {
    const int r = m.unknown[v];
    if (r < 0) {
      out.row(v).setZero();
    } else {
      out(v, 0) = x[r];
      out(v, 1) = x[r + m.n];
      out(v, 2) = x[r + 2 * m.n];
      w.component_sum[m.component[v]] += out.row(v).transpose();
    }
  }
  for (int v = 0; v < m.V; ++v) {
    const int c = m.component[v];
    out.row(v) += (m.component_offset[c] - w.component_sum[c] / m.component_size[c]).transpose();
  }
}

double PoissonRebuild::energy(const std::vector<Eigen::Matrix3d>& A, const Vertices& X) const {
  const Impl& m = *impl_;
  m.checkMaps(A);
  if (X.rows() != m.V) {
    throw Error("PoissonRebuild::energy: " + std::to_string(X.rows()) + " vertices for " +
                std::to_string(m.V));
  }
  double e = 0;
  for (int k = 0; k < m.F; ++k) {
    Eigen::Matrix3d corners;  // columns: corner positions
    for (int i = 0; i < 3; ++i) corners.col(i) = X.row(m.triangles(k, i)).transpose();
    const Matrix32 J = corners * m.W[k];
    e += m.area[k] * (J - A[k].leftCols<2>()).squaredNorm();
  }
  return e;
}

int PoissonRebuild::vertexCount() const { return impl_->V; }
int PoissonRebuild::triangleCount() const { return impl_->F; }
int PoissonRebuild::componentCount() const {
  return static_cast<int>(impl_->component_size.size());
}

const char* PoissonRebuild::solverName() const {
  switch (impl_->solver) {
    case PoissonOptions::Solver::kCholmodSupernodal:
      return "cholmod-supernodal";
    case PoissonOptions::Solver::kCholmodSimplicial:
      return "cholmod-simplicial";
    default:
      return "eigen";
  }
}

bool PoissonRebuild::haveCholmod() {
#ifdef EMBODY_HAVE_CHOLMOD
  return true;
#else
  return false;
#endif
}

}  // namespace embody
