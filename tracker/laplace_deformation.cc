#include "tracker/laplace_deformation.h"

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <sstream>
#include <string>

#include "core/error.h"

namespace embody {
namespace {

using SparseMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

constexpr double kMaxCotangent = 1e4;  // |cot| clamp: degenerate triangles stay finite
constexpr double kMinLength = 1e-12;   // shortest direction or normal accepted
constexpr double kWeightSumTolerance = 1e-6;

// Finite and > 0 (strict) or >= 0.
void checkWeight(double value, bool strict, const char* field) {
  const bool ok = std::isfinite(value) && (strict ? value > 0.0 : value >= 0.0);
  if (!ok) {
    throw Error(std::string("LaplaceDeformationOptions: ") + field + " = " + std::to_string(value) +
                " must be finite and " + (strict ? "> 0" : ">= 0"));
  }
}

bool finite(const Eigen::Vector3d& x) { return x.allFinite(); }

}  // namespace

void LaplaceDeformationOptions::Check() const {
  checkWeight(laplacian_weight, true, "laplacian_weight");
  checkWeight(anchor_weight, true, "anchor_weight");
  checkWeight(ray_weight, false, "ray_weight");
  checkWeight(plane_weight, false, "plane_weight");
  if (solver != LaplaceSolver::kExact && solver != LaplaceSolver::kFast) {
    throw Error("LaplaceDeformationOptions: solver is not kExact or kFast");
  }
  if (!(fast_tolerance > 0.0 && fast_tolerance < 1.0)) {
    throw Error("LaplaceDeformationOptions: fast_tolerance = " + std::to_string(fast_tolerance) +
                " must be in (0, 1)");
  }
  if (fast_coarse_size < 0) {
    throw Error("LaplaceDeformationOptions: fast_coarse_size = " +
                std::to_string(fast_coarse_size) + " must be >= 0");
  }
  if (fast_max_iterations < 1) {
    throw Error("LaplaceDeformationOptions: fast_max_iterations = " +
                std::to_string(fast_max_iterations) + " must be >= 1");
  }
}

// ---------------------------------------------------------------------------------------
// LaplaceConstraints

void LaplaceConstraints::clear() {
  rays_.clear();
  planes_.clear();
  vertices_.clear();
  point_weights_.clear();
}

void LaplaceConstraints::add(std::vector<Item>& items, std::span<const int> vertices,
                             std::span<const double> point_weights, const Eigen::Vector3d& origin,
                             const Eigen::Vector3d& direction, double weight) {
  Item item;
  item.begin = static_cast<int>(vertices_.size());
  vertices_.insert(vertices_.end(), vertices.begin(), vertices.end());
  // A length mismatch is kept visible for solve's check: the shorter list is padded
  // with NaN weights, never read past.
  for (size_t a = 0; a < vertices.size(); ++a) {
    point_weights_.push_back(a < point_weights.size() ? point_weights[a] : std::nan(""));
  }
  item.end = static_cast<int>(vertices_.size());
  if (point_weights.size() != vertices.size()) item.end = -item.end - 1;  // flag mismatch
  item.origin = origin;
  item.direction = direction;
  item.weight = weight;
  items.push_back(item);
}

void LaplaceConstraints::addRay(int vertex, const ViewRay& ray, double weight) {
  const double one = 1.0;
  add(rays_, {&vertex, 1}, {&one, 1}, ray.origin, ray.direction, weight);
}

void LaplaceConstraints::addRay(std::span<const int> vertices,
                                std::span<const double> point_weights, const ViewRay& ray,
                                double weight) {
  add(rays_, vertices, point_weights, ray.origin, ray.direction, weight);
}

void LaplaceConstraints::addPlane(int vertex, const Eigen::Vector3d& point_on_plane,
                                  const Eigen::Vector3d& normal, double weight) {
  const double one = 1.0;
  add(planes_, {&vertex, 1}, {&one, 1}, point_on_plane, normal, weight);
}

void LaplaceConstraints::addPlane(std::span<const int> vertices,
                                  std::span<const double> point_weights,
                                  const Eigen::Vector3d& point_on_plane,
                                  const Eigen::Vector3d& normal, double weight) {
  add(planes_, vertices, point_weights, point_on_plane, normal, weight);
}

void LaplaceConstraints::setPlaneWeight(int plane, double weight) {
  if (plane < 0 || plane >= planeCount()) {
    throw Error("LaplaceConstraints::setPlaneWeight: plane " + std::to_string(plane) +
                " out of range (" + std::to_string(planeCount()) + " planes)");
  }
  planes_[plane].weight = weight;
}

double LaplaceConstraints::planeWeight(int plane) const {
  if (plane < 0 || plane >= planeCount()) {
    throw Error("LaplaceConstraints::planeWeight: plane " + std::to_string(plane) +
                " out of range (" + std::to_string(planeCount()) + " planes)");
  }
  return planes_[plane].weight;
}

// ---------------------------------------------------------------------------------------
// LaplaceDeformation

struct LaplaceDeformation::Impl {
  int V = 0;
  Triangles triangles;
  LaplaceDeformationOptions options;

  // L's pattern: CSR over vertices, each row its 1-ring and itself, sorted.
  std::vector<int> l_start, l_col;
  std::vector<int> l_diag;                      // #V: row i's own entry
  std::vector<std::array<int, 6>> l_tri_slots;  // #F: (i,j), (j,i) of its 3 edges
  std::vector<double> l_val;
  SparseMatrix laplacian;  // the same, as an Eigen matrix (for callers)
  bool have_reference = false;

  // The system's vertex-level pattern: CSR, full symmetric, sorted; each entry a block.
  std::vector<int> b_start, b_col, b_block;
  // Unique unordered blocks: value index of entry (row dof a, col dof b) = base[b] + a,
  // rows being the vertex earlier in the ordering (for the diagonal only a <= b exists).
  std::vector<std::array<int, 3>> block_base;
  std::vector<int> diag_block;  // #V
  std::vector<int> new_index;   // #V: vertex -> position in the ordering
  // L^T L: for each product L_ka L_kb of a row k of L (a <= b): its block, and L's slots.
  std::vector<int> ltl_block, ltl_a, ltl_b;
  std::vector<double> ltl_value;  // per block: (L^T L)_ij of the current reference

  SparseMatrix A;  // upper triangle of the permuted 3V system
  Eigen::SimplicialLLT<SparseMatrix, Eigen::Upper, Eigen::NaturalOrdering<int>> llt;
  Eigen::VectorXd rhs, x;
  bool exact_analyzed = false;

  // kFast: the scalar S = w_L L^T L + w_anchor I on the vertex pattern (b_start, b_col:
  // CSR of a symmetric pattern = CSC), its Cholesky factor, and the CG workspace (#V x 3,
  // column-major so that each coordinate is one right-hand side).
  using Block3 = Eigen::Matrix<double, Eigen::Dynamic, 3>;
  SparseMatrix S;
  Eigen::SimplicialLLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<int>> s_llt;
  bool s_analyzed = false, s_factored = false;  // s_factored: for the current v0, weights
  // T^-1 = S^-1 applied as K^-1 K^-1 / w_L with the 1-ring K = L + eps I, eps^2 = w_anchor
  // / w_L: w_L K^2 = S + 2 eps w_L L, within a factor 2 of S (L is positive semi-
  // definite), and K's factor is about 6x cheaper than S's (1-ring, not 2-ring). S's own
  // factor is the fallback when K's fails (L indefinite: clamped degenerate triangles).
  SparseMatrix K;
  Eigen::SimplicialLLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<int>> k_llt;
  bool k_analyzed = false, use_k = false;
  void applyT(const Block3& R, Block3& Z) {
    if (use_k) {
      Z = k_llt.solve(R);
      Z = k_llt.solve(Z) / options.laplacian_weight;
    } else {
      Z = s_llt.solve(R);
    }
  }
  Block3 cg_b, cg_x, cg_r, cg_z, cg_p, cg_q;
  struct FastTerm {
    int begin, end;
    Eigen::Matrix3d M;  // kind weight * weight * (I - d d^T) or nu nu^T
  };
  std::vector<FastTerm> fast_terms;
  bool have_previous = false;  // cg_x holds the last kFast solution
  // The coarse space Z = Phi (x) I3: Phi (#V x r) in CSR over vertices; PSP = Phi^T S Phi;
  // E = Z^T A Z (3r x 3r, unknown 3 s + a), factored per solve.
  int coarse_r = 0;
  std::vector<int> phi_start, phi_seed;
  std::vector<double> phi_val;
  Eigen::MatrixXd psp, coarse_e;
  Eigen::LLT<Eigen::MatrixXd> coarse_llt;
  Eigen::VectorXd coarse_v, seed_distance, coarse_g;
  Block3 cg_t, cg_y, cg_w;
  std::vector<int> touched;
  void buildCoarse();
  void factorCoarse(const LaplaceConstraints& c);
  // Y = Z E^-1 Z^T R.
  void applyQ(const Block3& R, Block3& Y);
  LaplaceSolveStats stats;
  Vertices reference, lap_rhs, delta;  // v0; L^T delta (without w_L); delta = L v0
  std::vector<double> ray_residuals, plane_residuals;

  int findBlock(int i, int j) const {
    const auto begin = b_col.begin() + b_start[i], end = b_col.begin() + b_start[i + 1];
    const auto it = std::lower_bound(begin, end, j);
    if (it == end || *it != j) return -1;
    return b_block[it - b_col.begin()];
  }
  // Adds the symmetric 3x3 M to block (i, j) (and (j, i)).
  void addBlock(int block, bool diagonal, const Eigen::Matrix3d& M) {
    double* v = A.valuePtr();
    const auto& base = block_base[block];
    for (int b = 0; b < 3; ++b) {
      for (int a = 0; a < (diagonal ? b + 1 : 3); ++a) v[base[b] + a] += M(a, b);
    }
  }
  void build(const std::vector<std::vector<int>>& groups);
  void analyzeExact() {
    if (exact_analyzed) return;
    llt.analyzePattern(A);
    exact_analyzed = true;
  }
  bool solveExact(const LaplaceConstraints& constraints);
  bool solveFast(const LaplaceConstraints& constraints);
  void factorS();
  // Y = A X (the system of E, constraints as in addConstraints).
  void applyA(const LaplaceConstraints& c, const Block3& X, Block3& Y) const;
  void checkConstraints(const std::vector<LaplaceConstraints::Item>& items,
                        const LaplaceConstraints& c, bool is_ray) const;
  void addConstraints(const std::vector<LaplaceConstraints::Item>& items,
                      const LaplaceConstraints& c, bool is_ray, double kind_weight);
};

void LaplaceDeformation::Impl::build(const std::vector<std::vector<int>>& groups) {
  const int F = static_cast<int>(triangles.rows());
  // 1-ring pattern of L.
  std::vector<std::vector<int>> ring(V);
  for (int i = 0; i < V; ++i) ring[i].push_back(i);
  for (int f = 0; f < F; ++f) {
    for (int k = 0; k < 3; ++k) {
      const int i = triangles(f, k), j = triangles(f, (k + 1) % 3);
      ring[i].push_back(j);
      ring[j].push_back(i);
    }
  }
  l_start.assign(V + 1, 0);
  for (int i = 0; i < V; ++i) {
    std::sort(ring[i].begin(), ring[i].end());
    ring[i].erase(std::unique(ring[i].begin(), ring[i].end()), ring[i].end());
    l_start[i + 1] = l_start[i] + static_cast<int>(ring[i].size());
  }
  l_col.resize(l_start[V]);
  l_diag.resize(V);
  for (int i = 0; i < V; ++i) {
    std::copy(ring[i].begin(), ring[i].end(), l_col.begin() + l_start[i]);
    l_diag[i] = l_start[i] + static_cast<int>(std::lower_bound(ring[i].begin(), ring[i].end(), i) -
                                              ring[i].begin());
  }
  auto lslot = [&](int i, int j) {
    return static_cast<int>(
        std::lower_bound(l_col.begin() + l_start[i], l_col.begin() + l_start[i + 1], j) -
        l_col.begin());
  };
  l_tri_slots.resize(F);
  for (int f = 0; f < F; ++f) {
    for (int k = 0; k < 3; ++k) {  // edge opposite corner k
      const int i = triangles(f, (k + 1) % 3), j = triangles(f, (k + 2) % 3);
      l_tri_slots[f][2 * k] = lslot(i, j);
      l_tri_slots[f][2 * k + 1] = lslot(j, i);
    }
  }
  l_val.assign(l_col.size(), 0.0);

  // Vertex-level system pattern: pairs within each row of L (L^T L), pairs of each group.
  std::vector<std::vector<int>> adj(V);
  for (int k = 0; k < V; ++k) {
    for (int a = l_start[k]; a < l_start[k + 1]; ++a) {
      for (int b = l_start[k]; b < l_start[k + 1]; ++b) adj[l_col[a]].push_back(l_col[b]);
    }
  }
  for (const auto& g : groups) {
    for (int i : g) {
      for (int j : g) adj[i].push_back(j);
    }
  }
  b_start.assign(V + 1, 0);
  for (int i = 0; i < V; ++i) {
    std::sort(adj[i].begin(), adj[i].end());
    adj[i].erase(std::unique(adj[i].begin(), adj[i].end()), adj[i].end());
    b_start[i + 1] = b_start[i] + static_cast<int>(adj[i].size());
  }
  b_col.resize(b_start[V]);
  for (int i = 0; i < V; ++i) std::copy(adj[i].begin(), adj[i].end(), b_col.begin() + b_start[i]);
  // kFast's scalar S on the same pattern (full symmetric; the factor reads its lower part).
  S = SparseMatrix(V, V);
  S.resizeNonZeros(b_start[V]);
  std::copy(b_start.begin(), b_start.end(), S.outerIndexPtr());
  std::copy(b_col.begin(), b_col.end(), S.innerIndexPtr());
  std::fill(S.valuePtr(), S.valuePtr() + S.nonZeros(), 0.0);
  cg_b.resize(V, 3);
  cg_x.resize(V, 3);
  cg_r.resize(V, 3);
  cg_z.resize(V, 3);
  cg_p.resize(V, 3);
  cg_q.resize(V, 3);

  // Fill-reducing ordering of the vertices (AMD), each vertex's x, y, z kept together.
  {
    SparseMatrix pattern(V, V);
    std::vector<Eigen::Triplet<double, int>> t;
    t.reserve(b_col.size());
    for (int i = 0; i < V; ++i) {
      for (int e = b_start[i]; e < b_start[i + 1]; ++e) t.emplace_back(b_col[e], i, 1.0);
    }
    pattern.setFromTriplets(t.begin(), t.end());
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> p;
    Eigen::AMDOrdering<int> amd;
    amd(pattern, p);  // p maps positions to vertices: its inverse gives each vertex's place
    new_index.resize(V);
    for (int pos = 0; pos < V; ++pos) new_index[p.indices()[pos]] = pos;
  }

  // Upper triangle of the permuted 3V matrix, column by column. Column of vertex j
  // (position q) holds the blocks of its neighbours i at positions p <= q, sorted by p.
  const int n = 3 * V;
  std::vector<int> vertex_at(V);
  for (int i = 0; i < V; ++i) vertex_at[new_index[i]] = i;
  std::vector<int> col_start(n + 1, 0);
  std::vector<std::vector<int>> upper(V);  // by vertex j: neighbours i with p <= q
  for (int j = 0; j < V; ++j) {
    for (int e = b_start[j]; e < b_start[j + 1]; ++e) {
      if (new_index[b_col[e]] <= new_index[j]) upper[j].push_back(b_col[e]);
    }
    std::sort(upper[j].begin(), upper[j].end(),
              [&](int a, int b) { return new_index[a] < new_index[b]; });
  }
  for (int q = 0; q < V; ++q) {
    const int j = vertex_at[q];
    const int off_diagonal = static_cast<int>(upper[j].size()) - 1;
    for (int b = 0; b < 3; ++b)
      col_start[3 * q + b + 1] = col_start[3 * q + b] + 3 * off_diagonal + b + 1;
  }
  std::vector<int> rows(col_start[n]);
  b_block.assign(b_col.size(), -1);
  diag_block.assign(V, -1);
  block_base.clear();
  for (int q = 0; q < V; ++q) {
    const int j = vertex_at[q];
    for (int pos = 0; pos < static_cast<int>(upper[j].size()); ++pos) {
      const int i = upper[j][pos];
      const int p = new_index[i];
      std::array<int, 3> base;
      for (int b = 0; b < 3; ++b) {
        base[b] = col_start[3 * q + b] + 3 * pos;
        for (int a = 0; a < (i == j ? b + 1 : 3); ++a) rows[base[b] + a] = 3 * p + a;
      }
      const int block = static_cast<int>(block_base.size());
      block_base.push_back(base);
      // Both directions of the vertex CSR point to this block.
      b_block[std::lower_bound(b_col.begin() + b_start[i], b_col.begin() + b_start[i + 1], j) -
              b_col.begin()] = block;
      b_block[std::lower_bound(b_col.begin() + b_start[j], b_col.begin() + b_start[j + 1], i) -
              b_col.begin()] = block;
      if (i == j) diag_block[i] = block;
    }
  }
  A = SparseMatrix(n, n);
  A.resizeNonZeros(col_start[n]);
  std::copy(col_start.begin(), col_start.end(), A.outerIndexPtr());
  std::copy(rows.begin(), rows.end(), A.innerIndexPtr());
  std::fill(A.valuePtr(), A.valuePtr() + A.nonZeros(), 0.0);
  // The pattern only: the values are assembled by each solve.
  for (int i = 0; i < V; ++i) {
    const auto& base = block_base[diag_block[i]];
    for (int b = 0; b < 3; ++b) A.valuePtr()[base[b] + b] = 1.0;
  }
  if (options.solver == LaplaceSolver::kExact) analyzeExact();

  // The products of L^T L: (L^T L)_ij = sum_k L_ki L_kj over the rows k holding both.
  ltl_block.clear();
  ltl_a.clear();
  ltl_b.clear();
  for (int k = 0; k < V; ++k) {
    for (int a = l_start[k]; a < l_start[k + 1]; ++a) {
      for (int b = a; b < l_start[k + 1]; ++b) {
        ltl_block.push_back(findBlock(l_col[a], l_col[b]));
        ltl_a.push_back(a);
        ltl_b.push_back(b);
      }
    }
  }
  ltl_value.assign(block_base.size(), 0.0);
  rhs.resize(n);
  x.resize(n);
  lap_rhs.resize(V, 3);
  delta.resize(V, 3);
}

// Builds the message only when throwing: a valid solve allocates nothing here.
[[noreturn]] static void failConstraint(bool is_ray, size_t index, const std::string& what) {
  std::string message = "LaplaceDeformation: ";
  message += is_ray ? "ray " : "plane ";
  message += std::to_string(index);
  message += ": ";
  message += what;
  throw Error(message);
}

void LaplaceDeformation::Impl::checkConstraints(const std::vector<LaplaceConstraints::Item>& items,
                                                const LaplaceConstraints& c, bool is_ray) const {
  for (size_t r = 0; r < items.size(); ++r) {
    const auto& item = items[r];
    if (item.end < 0) failConstraint(is_ray, r, "vertices and point_weights differ in length");
    if (item.end == item.begin) failConstraint(is_ray, r, "vertices is empty");
    double sum = 0.0;
    for (int e = item.begin; e < item.end; ++e) {
      const int v = c.vertices_[e];
      const double u = c.point_weights_[e];
      const int a = e - item.begin;
      if (v < 0 || v >= V) {
        failConstraint(is_ray, r,
                       "vertices[" + std::to_string(a) + "] = " + std::to_string(v) +
                           " out of range (" + std::to_string(V) + " vertices)");
      }
      if (!std::isfinite(u) || u < 0.0) {
        std::ostringstream what;
        what << "point_weights[" << a << "] = " << u << " must be finite and >= 0";
        failConstraint(is_ray, r, what.str());
      }
      sum += u;
      for (int f = item.begin; f < e; ++f) {
        if (c.vertices_[f] != v && findBlock(c.vertices_[f], v) < 0) {
          failConstraint(is_ray, r,
                         "vertices " + std::to_string(c.vertices_[f]) + " and " +
                             std::to_string(v) +
                             " are not coupled in the pattern (declare the multi-vertex point "
                             "to the constructor)");
        }
      }
    }
    if (std::abs(sum - 1.0) > kWeightSumTolerance) {
      std::ostringstream what;
      what << "point_weights sum to " << sum << ", not 1";
      failConstraint(is_ray, r, what.str());
    }
    if (!std::isfinite(item.weight) || item.weight < 0.0) {
      std::ostringstream what;
      what << "weight = " << item.weight << " must be finite and >= 0";
      failConstraint(is_ray, r, what.str());
    }
    const char* origin = is_ray ? "origin" : "point_on_plane";
    const char* direction = is_ray ? "direction" : "normal";
    if (!finite(item.origin)) failConstraint(is_ray, r, std::string(origin) + " is not finite");
    if (!finite(item.direction)) {
      failConstraint(is_ray, r, std::string(direction) + " is not finite");
    }
    if (item.direction.norm() < kMinLength) {
      failConstraint(is_ray, r, std::string(direction) + " has zero length");
    }
  }
}

void LaplaceDeformation::Impl::addConstraints(const std::vector<LaplaceConstraints::Item>& items,
                                              const LaplaceConstraints& c, bool is_ray,
                                              double kind_weight) {
  for (const auto& item : items) {
    const double w = kind_weight * item.weight;
    if (w == 0.0) continue;
    const Eigen::Vector3d d = item.direction.normalized();
    // Ray: |(p - c) x d|^2 = (p - c)^T (I - d d^T) (p - c); plane: (p - o)^T nu nu^T (p - o).
    const Eigen::Matrix3d M = is_ray
                                  ? Eigen::Matrix3d(Eigen::Matrix3d::Identity() - d * d.transpose())
                                  : Eigen::Matrix3d(d * d.transpose());
    const Eigen::Vector3d Mc = M * item.origin;
    for (int e = item.begin; e < item.end; ++e) {
      const int i = c.vertices_[e];
      const double ui = c.point_weights_[e];
      for (int a = 0; a < 3; ++a) rhs[3 * new_index[i] + a] += w * ui * Mc[a];
      addBlock(diag_block[i], true, (w * ui * ui) * M);
      for (int f = item.begin; f < e; ++f) {
        const int j = c.vertices_[f];
        const double uj = c.point_weights_[f];
        if (j == i) {
          addBlock(diag_block[i], true, (2.0 * w * ui * uj) * M);
        } else {
          addBlock(findBlock(i, j), false, (w * ui * uj) * M);
        }
      }
    }
  }
}

LaplaceDeformation::LaplaceDeformation(int vertex_count, const Triangles& triangles,
                                       const std::vector<std::vector<int>>& multi_vertex_points,
                                       const LaplaceDeformationOptions& options)
    : impl_(std::make_unique<Impl>()) {
  options.Check();
  if (vertex_count < 1) {
    throw Error("LaplaceDeformation: vertex_count = " + std::to_string(vertex_count) +
                " must be >= 1");
  }
  for (int f = 0; f < triangles.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      if (triangles(f, k) < 0 || triangles(f, k) >= vertex_count) {
        throw Error("LaplaceDeformation: triangle " + std::to_string(f) + " corner " +
                    std::to_string(k) + " = " + std::to_string(triangles(f, k)) +
                    " out of range (" + std::to_string(vertex_count) + " vertices)");
      }
    }
  }
  for (size_t g = 0; g < multi_vertex_points.size(); ++g) {
    for (size_t a = 0; a < multi_vertex_points[g].size(); ++a) {
      const int v = multi_vertex_points[g][a];
      if (v < 0 || v >= vertex_count) {
        throw Error("LaplaceDeformation: multi_vertex_points[" + std::to_string(g) + "][" +
                    std::to_string(a) + "] = " + std::to_string(v) + " out of range (" +
                    std::to_string(vertex_count) + " vertices)");
      }
    }
  }
  impl_->V = vertex_count;
  impl_->triangles = triangles;
  impl_->options = options;
  impl_->build(multi_vertex_points);
}

LaplaceDeformation::~LaplaceDeformation() = default;
LaplaceDeformation::LaplaceDeformation(LaplaceDeformation&&) noexcept = default;
LaplaceDeformation& LaplaceDeformation::operator=(LaplaceDeformation&&) noexcept = default;

void LaplaceDeformation::setReference(const Vertices& reference) {
  Impl& m = *impl_;
  if (reference.rows() != m.V) {
    throw Error("LaplaceDeformation::setReference: reference has " +
                std::to_string(reference.rows()) + " vertices, the topology " +
                std::to_string(m.V));
  }
  for (int i = 0; i < m.V; ++i) {
    if (!reference.row(i).allFinite()) {
      throw Error("LaplaceDeformation::setReference: reference vertex " + std::to_string(i) +
                  " is not finite");
    }
  }
  m.have_reference = false;
  m.reference = reference;
  // Cotangent Laplacian: the edge opposite corner k gets half the cotangent of k's angle.
  std::fill(m.l_val.begin(), m.l_val.end(), 0.0);
  for (int f = 0; f < m.triangles.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int c0 = m.triangles(f, k), c1 = m.triangles(f, (k + 1) % 3),
                c2 = m.triangles(f, (k + 2) % 3);
      const Eigen::Vector3d e1 = (reference.row(c1) - reference.row(c0)).transpose();
      const Eigen::Vector3d e2 = (reference.row(c2) - reference.row(c0)).transpose();
      const double sine = e1.cross(e2).norm(), cosine = e1.dot(e2);
      double cot = sine > 0.0 ? cosine / sine : 0.0;
      cot = std::clamp(cot, -kMaxCotangent, kMaxCotangent);
      if (sine == 0.0 && cosine != 0.0) cot = std::copysign(kMaxCotangent, cosine);
      const double w = 0.5 * cot;
      m.l_val[m.l_tri_slots[f][2 * k]] -= w;
      m.l_val[m.l_tri_slots[f][2 * k + 1]] -= w;
      m.l_val[m.l_diag[c1]] += w;
      m.l_val[m.l_diag[c2]] += w;
    }
  }
  // L^T L per block, and L^T delta = L^T L v0.
  std::fill(m.ltl_value.begin(), m.ltl_value.end(), 0.0);
  for (size_t e = 0; e < m.ltl_block.size(); ++e) {
    m.ltl_value[m.ltl_block[e]] += m.l_val[m.ltl_a[e]] * m.l_val[m.ltl_b[e]];
  }
  Vertices& lv = m.lap_rhs;  // first delta = L v0, then L^T delta (L is symmetric)
  Vertices& delta = m.delta;
  for (int i = 0; i < m.V; ++i) {
    Eigen::RowVector3d s = Eigen::RowVector3d::Zero();
    for (int e = m.l_start[i]; e < m.l_start[i + 1]; ++e)
      s += m.l_val[e] * reference.row(m.l_col[e]);
    delta.row(i) = s;
  }
  for (int i = 0; i < m.V; ++i) {
    Eigen::RowVector3d s = Eigen::RowVector3d::Zero();
    for (int e = m.l_start[i]; e < m.l_start[i + 1]; ++e) s += m.l_val[e] * delta.row(m.l_col[e]);
    lv.row(i) = s;
  }
  // The Eigen copy of L for callers.
  if (m.laplacian.nonZeros() == 0) {
    std::vector<Eigen::Triplet<double, int>> t;
    t.reserve(m.l_col.size());
    for (int i = 0; i < m.V; ++i) {
      for (int e = m.l_start[i]; e < m.l_start[i + 1]; ++e) t.emplace_back(i, m.l_col[e], 1.0);
    }
    m.laplacian.resize(m.V, m.V);
    m.laplacian.setFromTriplets(t.begin(), t.end());
    m.laplacian.makeCompressed();
  }
  // Row-major CSR and column-major CSC of a symmetric pattern agree entry for entry.
  for (int i = 0; i < m.V; ++i) {
    Eigen::Map<Eigen::VectorXd>(m.laplacian.valuePtr() + m.laplacian.outerIndexPtr()[i],
                                m.l_start[i + 1] - m.l_start[i]) =
        Eigen::Map<const Eigen::VectorXd>(m.l_val.data() + m.l_start[i],
                                          m.l_start[i + 1] - m.l_start[i]);
  }
  m.have_reference = true;
  m.s_factored = false;  // kFast factors S lazily, in the next solve
}

bool LaplaceDeformation::Impl::solveExact(const LaplaceConstraints& constraints) {
  analyzeExact();
  const double wl = options.laplacian_weight, wa = options.anchor_weight;
  // Laplacian and anchor terms.
  std::fill(A.valuePtr(), A.valuePtr() + A.nonZeros(), 0.0);
  double* v = A.valuePtr();
  for (size_t b = 0; b < block_base.size(); ++b) {
    for (int a = 0; a < 3; ++a) v[block_base[b][a] + a] = wl * ltl_value[b];
  }
  for (int i = 0; i < V; ++i) {
    const auto& base = block_base[diag_block[i]];
    const int p = 3 * new_index[i];
    for (int a = 0; a < 3; ++a) {
      v[base[a] + a] += wa;
      rhs[p + a] = wl * lap_rhs(i, a) + wa * reference(i, a);
    }
  }
  addConstraints(constraints.rays_, constraints, true, options.ray_weight);
  addConstraints(constraints.planes_, constraints, false, options.plane_weight);

  llt.factorize(A);
  if (llt.info() != Eigen::Success) return false;
  x = llt.solve(rhs);
  if (!x.allFinite()) return false;
  stats = LaplaceSolveStats();
  return true;
}

void LaplaceDeformation::Impl::factorS() {
  const double wl = options.laplacian_weight, wa = options.anchor_weight;
  double* s = S.valuePtr();
  // S's values are needed for A either way.
  for (int i = 0; i < V; ++i) {
    for (int e = b_start[i]; e < b_start[i + 1]; ++e) {
      s[e] = wl * ltl_value[b_block[e]] + (b_col[e] == i ? wa : 0.0);
    }
  }
  if (K.nonZeros() == 0) {
    K = SparseMatrix(V, V);
    K.resizeNonZeros(l_start[V]);
    std::copy(l_start.begin(), l_start.end(), K.outerIndexPtr());
    std::copy(l_col.begin(), l_col.end(), K.innerIndexPtr());
  }
  std::copy(l_val.begin(), l_val.end(), K.valuePtr());
  const double eps = std::sqrt(wa / wl);
  for (int i = 0; i < V; ++i) K.valuePtr()[l_diag[i]] += eps;
  if (!k_analyzed) {
    k_llt.analyzePattern(K);
    k_analyzed = true;
  }
  k_llt.factorize(K);
  use_k = k_llt.info() == Eigen::Success;
  if (use_k) {
    s_factored = true;
  } else {
    if (!s_analyzed) {
      s_llt.analyzePattern(S);
      s_analyzed = true;
    }
    s_llt.factorize(S);
    s_factored = s_llt.info() == Eigen::Success;
  }
  buildCoarse();
}

void LaplaceDeformation::Impl::buildCoarse() {
  const int r = std::min(options.fast_coarse_size, V);
  coarse_r = r;
  if (r == 0) return;
  // Farthest-point seeds on the reference; h = the largest distance to the nearest seed.
  std::vector<int> seeds;
  seeds.reserve(r);
  seeds.push_back(0);
  seed_distance = (reference.rowwise() - reference.row(0)).rowwise().norm();
  while (static_cast<int>(seeds.size()) < r) {
    int next = 0;
    seed_distance.maxCoeff(&next);
    seeds.push_back(next);
    seed_distance =
        seed_distance.cwiseMin((reference.rowwise() - reference.row(next)).rowwise().norm());
  }
  const double h = std::max(seed_distance.maxCoeff(), 1e-12);
  // Gaussian weights exp(-d^2 / h^2), cut at d = 2h, normalised per vertex (each vertex is
  // within h of a seed, so its row is never empty).
  phi_start.assign(V + 1, 0);
  phi_seed.clear();
  phi_val.clear();
  for (int i = 0; i < V; ++i) {
    const size_t begin = phi_val.size();
    double sum = 0.0;
    for (int s = 0; s < r; ++s) {
      const double d2 = (reference.row(i) - reference.row(seeds[s])).squaredNorm() / (h * h);
      if (d2 >= 4.0) continue;
      phi_seed.push_back(s);
      phi_val.push_back(std::exp(-d2));
      sum += phi_val.back();
    }
    for (size_t e = begin; e < phi_val.size(); ++e) phi_val[e] /= sum;
    phi_start[i + 1] = static_cast<int>(phi_val.size());
  }
  // Phi^T S Phi.
  psp.setZero(r, r);
  const double* s = S.valuePtr();
  for (int i = 0; i < V; ++i) {
    for (int e = b_start[i]; e < b_start[i + 1]; ++e) {
      const int j = b_col[e];
      for (int a = phi_start[i]; a < phi_start[i + 1]; ++a) {
        const double f = phi_val[a] * s[e];
        for (int b = phi_start[j]; b < phi_start[j + 1]; ++b) {
          psp(phi_seed[a], phi_seed[b]) += f * phi_val[b];
        }
      }
    }
  }
  coarse_e.resize(3 * r, 3 * r);
  coarse_v.resize(3 * r);
  coarse_g.setZero(r);
  cg_t.resize(V, 3);
  cg_y.resize(V, 3);
  cg_w.resize(V, 3);
}

void LaplaceDeformation::Impl::factorCoarse(const LaplaceConstraints& c) {
  const int r = coarse_r;
  coarse_e.setZero();
  for (int t = 0; t < r; ++t) {
    for (int s = 0; s < r; ++s) {
      for (int a = 0; a < 3; ++a) coarse_e(3 * s + a, 3 * t + a) = psp(s, t);
    }
  }
  // A constrained point p = sum_a u_a x_a = sum_s g_s Y_s adds g g^T (x) M.
  for (const FastTerm& term : fast_terms) {
    touched.clear();
    for (int e = term.begin; e < term.end; ++e) {
      const int i = c.vertices_[e];
      for (int k = phi_start[i]; k < phi_start[i + 1]; ++k) {
        if (coarse_g[phi_seed[k]] == 0.0) touched.push_back(phi_seed[k]);
        coarse_g[phi_seed[k]] += c.point_weights_[e] * phi_val[k];
      }
    }
    for (int s : touched) {
      for (int t : touched) {
        coarse_e.block<3, 3>(3 * s, 3 * t) += (coarse_g[s] * coarse_g[t]) * term.M;
      }
    }
    for (int s : touched) coarse_g[s] = 0.0;
  }
  coarse_llt.compute(coarse_e);
}

void LaplaceDeformation::Impl::applyQ(const Block3& R, Block3& Y) {
  coarse_v.setZero();
  for (int i = 0; i < V; ++i) {
    for (int k = phi_start[i]; k < phi_start[i + 1]; ++k) {
      coarse_v.segment<3>(3 * phi_seed[k]) += phi_val[k] * R.row(i).transpose();
    }
  }
  coarse_llt.solveInPlace(coarse_v);
  for (int i = 0; i < V; ++i) {
    Eigen::RowVector3d y = Eigen::RowVector3d::Zero();
    for (int k = phi_start[i]; k < phi_start[i + 1]; ++k) {
      y += phi_val[k] * coarse_v.segment<3>(3 * phi_seed[k]).transpose();
    }
    Y.row(i) = y;
  }
}

void LaplaceDeformation::Impl::applyA(const LaplaceConstraints& c, const Block3& X,
                                      Block3& Y) const {
  Y.noalias() = S * X;  // S (x) I3: the same S on each coordinate
  for (const FastTerm& t : fast_terms) {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int e = t.begin; e < t.end; ++e)
      p += c.point_weights_[e] * X.row(c.vertices_[e]).transpose();
    const Eigen::Vector3d q = t.M * p;
    for (int e = t.begin; e < t.end; ++e)
      Y.row(c.vertices_[e]) += c.point_weights_[e] * q.transpose();
  }
}

bool LaplaceDeformation::Impl::solveFast(const LaplaceConstraints& c) {
  stats = LaplaceSolveStats();
  if (!s_factored) {
    factorS();
    stats.refactored = true;
    if (!s_factored) return false;
  }
  const double wl = options.laplacian_weight, wa = options.anchor_weight;
  // b = w_L L^T delta + w_anchor v0 + sum w u_a M c.
  cg_b = wl * lap_rhs + wa * reference;
  fast_terms.clear();
  auto gather = [&](const std::vector<LaplaceConstraints::Item>& items, bool is_ray,
                    double kind_weight) {
    for (const auto& item : items) {
      const double w = kind_weight * item.weight;
      if (w == 0.0) continue;
      const Eigen::Vector3d d = item.direction.normalized();
      const Eigen::Matrix3d M =
          w * (is_ray ? Eigen::Matrix3d(Eigen::Matrix3d::Identity() - d * d.transpose())
                      : Eigen::Matrix3d(d * d.transpose()));
      const Eigen::Vector3d Mc = M * item.origin;
      for (int e = item.begin; e < item.end; ++e) {
        cg_b.row(c.vertices_[e]) += c.point_weights_[e] * Mc.transpose();
      }
      fast_terms.push_back({item.begin, item.end, M});
    }
  };
  gather(c.rays_, true, options.ray_weight);
  gather(c.planes_, false, options.plane_weight);
  if (coarse_r != std::min(options.fast_coarse_size, V)) buildCoarse();
  const bool coarse = coarse_r > 0;
  if (coarse) {
    factorCoarse(c);
    if (coarse_llt.info() != Eigen::Success) return false;
  }
  // z = M^-1 r: the balancing (two-level) preconditioner with Q = Z E^-1 Z^T and the
  // scalar T = S (x) I3, M^-1 = Q + (I - Q A) T^-1 (I - A Q): symmetric positive definite,
  // exact on the coarse space; without it plain T^-1.
  auto precondition = [&]() {
    if (!coarse) {
      applyT(cg_r, cg_z);
      return;
    }
    applyQ(cg_r, cg_w);  // q
    applyA(c, cg_w, cg_t);
    cg_t = cg_r - cg_t;
    applyT(cg_t, cg_y);
    applyA(c, cg_y, cg_t);
    applyQ(cg_t, cg_z);
    cg_z = cg_w + cg_y - cg_z;
  };

  // The tolerance's scale: the residual at the reference (v0 solves E without constraints).
  cg_x = reference;
  applyA(c, cg_x, cg_q);
  cg_r = cg_b - cg_q;
  const double scale = cg_r.norm();
  if (options.warm_start && have_previous) {
    // cg_x was overwritten above: the previous solution is kept in cg_p meanwhile.
    cg_x = cg_p;
    applyA(c, cg_x, cg_q);
    cg_r = cg_b - cg_q;
  }
  double r_norm = cg_r.norm();
  const double target = options.fast_tolerance * scale;
  int it = 0;
  if (r_norm > target) {
    precondition();
    cg_p = cg_z;
    double rz = (cg_r.array() * cg_z.array()).sum();
    for (it = 1; it <= options.fast_max_iterations; ++it) {
      applyA(c, cg_p, cg_q);
      const double pq = (cg_p.array() * cg_q.array()).sum();
      if (!(pq > 0.0)) return false;  // A is positive definite: only a numerical failure
      const double alpha = rz / pq;
      cg_x += alpha * cg_p;
      cg_r -= alpha * cg_q;
      r_norm = cg_r.norm();
      if (r_norm <= target || it == options.fast_max_iterations) break;
      precondition();
      const double rz_next = (cg_r.array() * cg_z.array()).sum();
      cg_p = cg_z + (rz_next / rz) * cg_p;
      rz = rz_next;
    }
    it = std::min(it, options.fast_max_iterations);
  }
  stats.iterations = it;
  stats.relative_residual = scale > 0.0 ? r_norm / scale : 0.0;
  stats.converged = r_norm <= target || scale == 0.0;
  if (!cg_x.allFinite()) return false;
  cg_p = cg_x;  // kept for the next warm start
  have_previous = true;
  return true;
}

bool LaplaceDeformation::solve(const LaplaceConstraints& constraints, Vertices& out) {
  Impl& m = *impl_;
  if (!m.have_reference)
    throw Error("LaplaceDeformation::solve: no reference (setReference first)");
  m.checkConstraints(constraints.rays_, constraints, true);
  m.checkConstraints(constraints.planes_, constraints, false);
  if (m.options.solver == LaplaceSolver::kExact) {
    if (!m.solveExact(constraints)) return false;
    if (out.rows() != m.V) out.resize(m.V, 3);
    for (int i = 0; i < m.V; ++i) {
      out.row(i) = m.x.segment<3>(3 * m.new_index[i]).transpose();
    }
  } else {
    if (!m.solveFast(constraints)) return false;
    if (out.rows() != m.V) out.resize(m.V, 3);
    out = m.cg_x;
  }
  // Residuals.
  auto point = [&](const LaplaceConstraints::Item& item) {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int e = item.begin; e < item.end; ++e) {
      p += constraints.point_weights_[e] * out.row(constraints.vertices_[e]).transpose();
    }
    return p;
  };
  m.ray_residuals.resize(constraints.rays_.size());
  for (size_t r = 0; r < constraints.rays_.size(); ++r) {
    const auto& item = constraints.rays_[r];
    m.ray_residuals[r] = (point(item) - item.origin).cross(item.direction.normalized()).norm();
  }
  m.plane_residuals.resize(constraints.planes_.size());
  for (size_t r = 0; r < constraints.planes_.size(); ++r) {
    const auto& item = constraints.planes_[r];
    m.plane_residuals[r] = item.direction.normalized().dot(point(item) - item.origin);
  }
  return true;
}

bool LaplaceDeformation::solve(const Vertices& reference, const LaplaceConstraints& constraints,
                               Vertices& out) {
  setReference(reference);
  return solve(constraints, out);
}

const std::vector<double>& LaplaceDeformation::rayResiduals() const { return impl_->ray_residuals; }
const std::vector<double>& LaplaceDeformation::planeResiduals() const {
  return impl_->plane_residuals;
}
const Eigen::SparseMatrix<double>& LaplaceDeformation::laplacian() const {
  return impl_->laplacian;
}
const LaplaceDeformationOptions& LaplaceDeformation::options() const { return impl_->options; }
void LaplaceDeformation::setOptions(const LaplaceDeformationOptions& options) {
  options.Check();
  const LaplaceDeformationOptions old = impl_->options;
  if (options.solver == LaplaceSolver::kExact) impl_->analyzeExact();
  impl_->options = options;
  if (options.laplacian_weight != old.laplacian_weight ||
      options.anchor_weight != old.anchor_weight) {
    impl_->s_factored = false;
  }
}
int LaplaceDeformation::vertexCount() const { return impl_->V; }
long LaplaceDeformation::factorNonZeros() const {
  const Impl& m = *impl_;
  if (m.options.solver == LaplaceSolver::kExact) {
    return static_cast<long>(m.llt.matrixU().nestedExpression().nonZeros());
  }
  if (!m.s_factored) return 0;
  return static_cast<long>(m.use_k ? m.k_llt.matrixL().nestedExpression().nonZeros()
                                   : m.s_llt.matrixL().nestedExpression().nonZeros());
}
const LaplaceSolveStats& LaplaceDeformation::lastSolveStats() const { return impl_->stats; }

}  // namespace embody
