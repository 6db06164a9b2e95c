// Vertex positions from per-triangle maps by least squares: the Poisson rebuild of the
// bilinear model (Hasler et al., CVPR 2010, Sec. 2: meshes are synthesised as per-triangle
// transformations and the vertices recovered by a least-squares solve), as in deformation
// transfer (Sumner and Popovic, "Deformation Transfer for Triangle Meshes", SIGGRAPH
// 2004). Metres.
//
// Energy. With the template's canonical triangles (triangle_frames.h) and maps A_k, the
// vertices X (#V x 3) minimise
//   E(X) = sum_k area_k || J_k(X) - A_k [I2; 0] ||_F^2,
//   J_k(X) = [x2 - x1, x3 - x1] C_k^-1   (3x2: the deformation gradient of triangle k),
// where C_k = [c2 - c1, c3 - c1] (2x2) are the canonical triangle's edges (the top-left
// 2x2 of T_k) and area_k the template's triangle area. This is
//   sum_k area_k || ([x2 - x1, x3 - x1] - A_k [c2 - c1, c3 - c1]) C_k^-1 ||_F^2,
// the edge residual measured in the template triangle's own metric. Unlike the plain
// edge residual (without C_k^-1) it does not depend on which corner is listed first and
// weighs all three edges, v3 - v2 included; both vanish for the maps of an actual mesh,
// and this one makes L the cotangent Laplacian. Only the in-plane columns of A_k enter:
// the normal column of a map does not constrain the vertices. For maps of an actual mesh
// (triangleMaps) the minimum is zero and the mesh is recovered exactly.
//
// Normal equations L X = B: L = sum_k area_k W_k W_k^T scattered over the triangle's
// corners, W_k = [[-1, -1], [1, 0], [0, 1]] C_k^-1 (3x2), is the cotangent Laplacian of
// the template (#V x #V, symmetric positive semi-definite, its null space the constant
// vectors of each connected component); B = sum_k area_k W_k (A_k [I2; 0])^T (#V x 3).
// L depends only on the topology and the template: it is factored once (sparse
// Cholesky) after pinning one vertex per connected component, and each solve assembles B
// (3 right-hand sides) and back-substitutes.
//
// Translation. The maps fix the mesh only up to a translation of each connected
// component. The output is CENTRED: its mean vertex is the origin. With several
// components (or vertices of no triangle), each keeps its template centroid relative to
// the template's centroid. The caller adds the global translation.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "core/mesh.h"
#include "model/triangle_frames.h"

namespace embody {

struct PoissonOptions {
  enum class Solver {
    kAuto,               // kCholmodSimplicial when built with CHOLMOD, else kEigen
    kCholmodSimplicial,  // CHOLMOD simplicial LL^T (AMD/METIS ordering by CHOLMOD)
    kCholmodSupernodal,  // CHOLMOD supernodal LL^T (uses BLAS)
    kEigen,              // Eigen SimplicialLLT on an AMD-permuted matrix
  };
  // The CHOLMOD solvers fall back to kEigen when embody was built without CHOLMOD
  // (PoissonRebuild::haveCholmod()); solverName() says which one runs. The default is
  // the simplicial one: these meshes' factors are too sparse for the supernodal BLAS
  // kernels to pay off (bench/poisson_bench.cc compares the three).
  Solver solver = Solver::kAuto;
  // Per-triangle multipliers w_k of the energy's area weights (empty: all 1), so that
  // E(X) = sum_k w_k area_k ||J_k(X) - A_k [I2; 0]||_F^2: where the maps disagree with
  // one another, the triangles of larger weight keep their gradients. Positive and
  // finite, one per triangle; the constructor throws embody::Error otherwise.
  std::vector<double> triangle_weights;
};

class PoissonRebuild {
  struct WorkspaceImpl;

 public:
  // Builds and factors L from a template mesh. Throws embody::Error on the template's
  // bad input (see TriangleTemplate: indices out of range, degenerate triangles) or when
  // the factorisation fails.
  PoissonRebuild(const Vertices& template_vertices, const Triangles& triangles,
                 const PoissonOptions& options = {});
  explicit PoissonRebuild(const TriangleTemplate& tmpl, const PoissonOptions& options = {});
  ~PoissonRebuild();
  PoissonRebuild(PoissonRebuild&&) noexcept;
  PoissonRebuild& operator=(PoissonRebuild&&) noexcept;
  PoissonRebuild(const PoissonRebuild&) = delete;
  PoissonRebuild& operator=(const PoissonRebuild&) = delete;

  // The per-solve scratch of solve (right-hand sides, solution, the solver's workspace
  // and, with CHOLMOD, its own cholmod_common), owned by the caller: one per thread. Sized
  // on its first solve with a given PoissonRebuild (again when used with another one);
  // afterwards a solve allocates nothing.
  class Workspace {
   public:
    Workspace();
    ~Workspace();
    Workspace(Workspace&&) noexcept;
    Workspace& operator=(Workspace&&) noexcept;
    Workspace(const Workspace&) = delete;
    Workspace& operator=(const Workspace&) = delete;

   private:
    friend class PoissonRebuild;
    std::unique_ptr<WorkspaceImpl> impl_;
  };

  // The minimiser of E for the maps A (#F, one per template triangle, e.g. from
  // triangleMaps or composeMaps) into out (#V x 3, centred, metres). out is resized only
  // when its size is wrong; once out and the workspace are sized, a call allocates
  // nothing. A PoissonRebuild is immutable after construction (a solve only reads the
  // factor), so threads may share one, each solving with its own workspace. Throws
  // embody::Error when A.size() differs from the triangle count.
  void solve(const std::vector<Eigen::Matrix3d>& A, Workspace& workspace, Vertices& out) const;
  // The same with a workspace inside this object: NOT safe to call concurrently on one
  // object.
  void solve(const std::vector<Eigen::Matrix3d>& A, Vertices& out) const;

  // E(X) of vertices X (#V x 3) for maps A, m^2 (the triangle areas weigh squared
  // dimensionless gradient errors). Throws on wrong sizes.
  double energy(const std::vector<Eigen::Matrix3d>& A, const Vertices& X) const;

  int vertexCount() const;
  int triangleCount() const;
  int componentCount() const;      // connected components, vertices of no triangle included
  const char* solverName() const;  // "cholmod-simplicial", "cholmod-supernodal" or "eigen"
  static bool haveCholmod();       // built with CHOLMOD

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
