// Laplace deformation of the body mesh onto image constraints (Hasler et al., CVPR 2010,
// Sec. 3, after Botsch and Sorkine, "On Linear Variational Surface Deformation Methods",
// TVCG 2008): marker points are pulled onto their projection rays (Eq. 7,
// lambda x (m - v) = 0) and rim vertices onto the planes through the silhouette's
// tangent (Eq. 8, nu . (v - o) = 0) while the mesh keeps its Laplacian coordinates.
// Metres throughout; every point, ray and plane in one frame (the world's, say).
//
// Energy over the deformed vertices v (#V x 3), with the reference mesh v0 (same
// topology), L the cotangent Laplacian of v0 ((L x)_i = sum_j (cot a_ij + cot b_ij) / 2
// (x_i - x_j), #V x #V, symmetric) and delta = L v0:
//   E(v) = w_L ||L v - delta||^2
//        + sum_rays   w_ray   w_r || (p_r(v) - c_r) x d_r ||^2   (p_r on the line c_r + s d_r)
//        + sum_planes w_plane w_p (nu_p . (p_p(v) - o_p))^2      (p_p on the plane)
//        + w_anchor ||v - v0||^2                                  (fixes L's null space)
// d_r and nu_p are normalised first, so each term is a squared distance (m^2). A
// constrained point p(v) = sum_a u_a v_{i_a} is one vertex or a weighted sum of a few
// (u_a >= 0, sum 1: e.g. a joint regressor's vertices for a COCO keypoint, which lies
// inside the body). The cross-product form makes perspective rays (through the camera
// centre) and orthographic ones (parallel) equally linear: ImageCamera::ray() gives both.
//
// One-sided planes (clothes: the body may lie inside the silhouette, not outside): give
// each plane its own weight and re-weight between solves (e.g. weight 0 where the point
// is already inside, planeResiduals() says on which side it is); nothing else is needed.
//
// E is quadratic with a positive definite Hessian (w_anchor > 0), so its minimiser solves
// one sparse symmetric system in the 3#V unknowns (x, y, z couple through the
// constraints). For kExact its sparsity is fixed at construction: 3x3 blocks on the pattern of
// L^T L (the 2-ring of each vertex), plus the pairs of vertices of every multi-vertex
// point declared to the constructor. The ordering and symbolic factorisation are done
// once; a solve assembles, factors numerically and back-substitutes, reusing its
// buffers (Eigen's SimplicialLLT still allocates its small per-factorisation scratch).
// Cost of kExact (bench/laplace_bench.cc, one core, Eigen's simplicial LL^T): per solve
// 7 ms CPU at 252 vertices, 0.11 s at 1000, 2 s at 4000 vertices: the 2-ring pattern's
// fill in the 3#V unknowns makes the factor 3.9M nonzeros there. kFast (the default,
// below) iterates on the same system instead: ~25x faster at 4000 vertices.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <memory>
#include <span>
#include <vector>

#include "core/mesh.h"
#include "tracker/image_camera.h"

namespace embody {

// How solve() finds the minimiser of E.
//   kExact: sparse Cholesky of the coupled 3#V system (2-ring pattern, x, y, z coupled by
//     the constraints), factored numerically on every solve: exact, ~2 s at 4000 vertices.
//   kFast: conjugate gradients on the same system (the same minimiser, to a tolerance).
//     Preconditioner: two-level (balancing), the scalar S = w_L L^T L + w_anchor I (#V
//     unknowns, the same for x, y and z) applied through the 1-ring factor of
//     K = L + sqrt(w_anchor / w_L) I (S's own factor if K's fails), factored once per
//     reference or weight change, plus a coarse space of fast_coarse_size smooth
//     functions x 3 whose small dense system includes the constraints (the scalar part
//     ignores them; they are what makes plain S^-1 slow: 45-100 iterations instead of
//     14-17). Stops at a relative residual or an iteration cap; lastSolveStats() says.
//     Bench (4002 vertices, 300-600 planes, 10 rays, one core): 70-90 ms CPU per
//     setReference + solve, 0.14-0.2 mm from kExact at the default tolerance.
enum class LaplaceSolver { kExact, kFast };

// What the last solve() did (kFast; kExact reports 0 iterations, converged).
struct LaplaceSolveStats {
  int iterations = 0;              // conjugate-gradient iterations
  double relative_residual = 0.0;  // |b - A v| / |b - A v0| at the end (2-norms)
  bool converged = true;           // relative_residual <= fast_tolerance
  bool refactored = false;         // the scalar S was factored in this solve
};

struct LaplaceDeformationOptions {
  double laplacian_weight = 1.0;  // w_L, > 0 (dimensionless: L's cotangents are)
  double anchor_weight = 1e-6;    // w_anchor, > 0: small, only fixes the null space
  double ray_weight = 1.0;        // w_ray, >= 0, times each ray's own weight
  double plane_weight = 1.0;      // w_plane, >= 0, times each plane's own weight
  LaplaceSolver solver = LaplaceSolver::kFast;
  // kFast: stop once |b - A v| <= fast_tolerance |b - A v0| (v0 the reference, so the
  // measure does not depend on the start), in (0, 1); at most fast_max_iterations >= 1.
  // On the bench sphere (4002 vertices, 300-600 planes at weight 100) 2e-4 leaves about
  // 0.1-0.3 mm of difference to kExact (bench/laplace_bench.cc reports it).
  double fast_tolerance = 2e-4;
  int fast_max_iterations = 200;
  // kFast: size of the coarse space that deflates the smooth modes the scalar
  // preconditioner misses (it ignores the constraints): this many seed vertices (farthest-
  // point sampling of the reference) with Gaussian partition-of-unity weights, times x, y,
  // z; their 3r x 3r Galerkin system includes the constraints and is factored densely per
  // solve (r = 150: 30 MFlop). Cuts the iterations about 3x on the bench; 0 turns it off.
  int fast_coarse_size = 150;
  // kFast: start from the previous solve's result (same vertex count) instead of v0:
  // fewer iterations when consecutive solves differ little (tracking frame to frame).
  bool warm_start = false;
  // Throws embody::Error naming the field that is not finite or out of range.
  void Check() const;
};

// The constraints of one solve. Owns flat buffers: clear() keeps their capacity, so a
// caller that refills one object every frame allocates nothing in steady state. Adding
// does not validate (the vertex count is not known here): LaplaceDeformation::solve does,
// and its embody::Error names the constraint ("ray 3", "plane 12") and field.
class LaplaceConstraints {
 public:
  void clear();
  // Point = vertex `vertex` on the line ray.origin + s ray.direction.
  void addRay(int vertex, const ViewRay& ray, double weight = 1.0);
  // Point = sum_a point_weights[a] * vertex vertices[a] (same lengths, weights >= 0,
  // summing to 1). A multi-vertex point's vertices must be coupled in the pattern:
  // declared together to the constructor, or each in the others' 2-ring.
  void addRay(std::span<const int> vertices, std::span<const double> point_weights,
              const ViewRay& ray, double weight = 1.0);
  // Point on the plane through `point_on_plane` (m) with normal `normal` (any length > 0;
  // its sign only sets the sign of planeResiduals()).
  void addPlane(int vertex, const Eigen::Vector3d& point_on_plane, const Eigen::Vector3d& normal,
                double weight = 1.0);
  void addPlane(std::span<const int> vertices, std::span<const double> point_weights,
                const Eigen::Vector3d& point_on_plane, const Eigen::Vector3d& normal,
                double weight = 1.0);
  // The weight of plane `plane` (re-weighting between solves, e.g. one-sided planes).
  void setPlaneWeight(int plane, double weight);
  double planeWeight(int plane) const;

  int rayCount() const { return static_cast<int>(rays_.size()); }
  int planeCount() const { return static_cast<int>(planes_.size()); }

 private:
  friend class LaplaceDeformation;
  struct Item {
    int begin = 0, end = 0;             // its point's entries in vertices_ / point_weights_
    Eigen::Vector3d origin, direction;  // ray: c, d; plane: o, nu (as given)
    double weight = 1.0;
  };
  void add(std::vector<Item>& items, std::span<const int> vertices,
           std::span<const double> point_weights, const Eigen::Vector3d& origin,
           const Eigen::Vector3d& direction, double weight);
  std::vector<Item> rays_, planes_;
  std::vector<int> vertices_;
  std::vector<double> point_weights_;
};

class LaplaceDeformation {
 public:
  // Built once per topology: `vertex_count` vertices, `triangles` (#F x 3) into them, and
  // the vertex sets of the multi-vertex points the solves will use (each set's vertices
  // are coupled pairwise in the fixed pattern; single-vertex points need nothing). Does
  // the fill-reducing ordering and the symbolic factorisation. Throws embody::Error on an
  // index out of range, a bad option or a vertex count < 1.
  LaplaceDeformation(int vertex_count, const Triangles& triangles,
                     const std::vector<std::vector<int>>& multi_vertex_points = {},
                     const LaplaceDeformationOptions& options = {});
  ~LaplaceDeformation();
  LaplaceDeformation(LaplaceDeformation&&) noexcept;
  LaplaceDeformation& operator=(LaplaceDeformation&&) noexcept;
  LaplaceDeformation(const LaplaceDeformation&) = delete;
  LaplaceDeformation& operator=(const LaplaceDeformation&) = delete;

  // The reference mesh v0 (#V x 3, m): computes its cotangent Laplacian L, delta = L v0
  // and L^T L once, for every following solve(constraints, out). Degenerate triangles'
  // cotangents are clamped to +-1e4 (L^T L + w_anchor I stays positive definite whatever
  // the angles). Throws embody::Error on a wrong row count or a non-finite coordinate.
  void setReference(const Vertices& reference);
  // The minimiser of E for the current reference (setReference first) into out (#V x 3,
  // m; resized only when its size is wrong). Returns false (out untouched) when the
  // numerical factorisation fails. Throws embody::Error on a bad constraint (vertex out
  // of range, weight negative or not finite, point weights not summing to 1, zero-length
  // or non-finite direction or normal, a multi-vertex point not declared), naming it.
  // Not safe to call concurrently on one object (it holds the solve's buffers).
  bool solve(const LaplaceConstraints& constraints, Vertices& out);
  // setReference(reference) then solve(constraints, out).
  bool solve(const Vertices& reference, const LaplaceConstraints& constraints, Vertices& out);

  // After a successful solve, per constraint in insertion order, metres: each ray's
  // point's distance to its line (>= 0), each plane's point's signed distance
  // nu . (p - o) / |nu| (> 0 on the side the normal points to).
  const std::vector<double>& rayResiduals() const;
  const std::vector<double>& planeResiduals() const;

  // The cotangent Laplacian of the current reference (#V x #V, symmetric; empty before
  // setReference).
  const Eigen::SparseMatrix<double>& laplacian() const;
  const LaplaceDeformationOptions& options() const;
  // New weights or solver for the next solves (the pattern does not depend on them; a
  // switch to kExact does its symbolic factorisation here). Check()s.
  void setOptions(const LaplaceDeformationOptions& options);
  int vertexCount() const;
  // Nonzeros of the factor of the current solver: kExact the 3#V system's (symbolic,
  // fixed at construction), kFast the scalar S's (0 before its first factorisation).
  long factorNonZeros() const;
  const LaplaceSolveStats& lastSolveStats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace embody
