#include "model/mesh_quality.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>

#include "core/error.h"
#include "core/mesh_geometry.h"
#include "core/union_find.h"

namespace embody {
namespace {

constexpr double kDegenerateAreaRatio = 1e-6;

void checkIndices(const Vertices& vertices, const Triangles& triangles, const char* what) {
  if (triangles.size() == 0) return;
  if (triangles.minCoeff() < 0 || triangles.maxCoeff() >= vertices.rows()) {
    throw Error(std::string(what) + ": triangle index out of range (" +
                std::to_string(vertices.rows()) + " vertices)");
  }
}

// An undirected edge (lo, hi) used by triangle t in direction lo->hi (forward) or not.
struct EdgeUse {
  int lo, hi, triangle;
  bool forward;
  bool operator<(const EdgeUse& o) const {
    if (lo != o.lo) return lo < o.lo;
    if (hi != o.hi) return hi < o.hi;
    return triangle < o.triangle;
  }
};

std::vector<EdgeUse> sortedEdgeUses(const Triangles& triangles) {
  std::vector<EdgeUse> uses;
  uses.reserve(triangles.rows() * 3);
  for (int t = 0; t < triangles.rows(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int a = triangles(t, k), b = triangles(t, (k + 1) % 3);
      if (a == b) continue;
      uses.push_back({std::min(a, b), std::max(a, b), t, a < b});
    }
  }
  std::sort(uses.begin(), uses.end());
  return uses;
}

}  // namespace

double triangleAspectRatio(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           const Eigen::Vector3d& c) {
  const double area2 = (b - a).cross(c - a).norm();  // twice the area
  const double longest2 =
      std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
  if (!(area2 > 0)) return std::numeric_limits<double>::infinity();
  return std::sqrt(3.0) * longest2 / (2 * area2);
}

double triangleMinAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           const Eigen::Vector3d& c) {
  // The smallest angle is opposite the shortest edge.
  const double ab = (b - a).squaredNorm(), bc = (c - b).squaredNorm(), ca = (a - c).squaredNorm();
  const Eigen::Vector3d& apex = bc <= ab && bc <= ca ? a : ca <= ab ? b : c;
  const Eigen::Vector3d& p = &apex == &a ? b : &apex == &b ? c : a;
  const Eigen::Vector3d& q = &apex == &a ? c : &apex == &b ? a : b;
  const Eigen::Vector3d e1 = p - apex, e2 = q - apex;
  return std::atan2(e1.cross(e2).norm(), e1.dot(e2)) * 180 / M_PI;
}

MeshQuality measureMeshQuality(const Vertices& vertices, const Triangles& triangles) {
  checkIndices(vertices, triangles, "measureMeshQuality");
  MeshQuality q;
  q.triangle_count = static_cast<int>(triangles.rows());
  if (triangles.rows() == 0) {
    q.consistently_oriented = true;
    return q;
  }
  q.min_angle_deg = 180;
  q.min_area_m2 = std::numeric_limits<double>::infinity();
  for (int t = 0; t < triangles.rows(); ++t) {
    const int i = triangles(t, 0), j = triangles(t, 1), k = triangles(t, 2);
    const Eigen::Vector3d a = vertices.row(i), b = vertices.row(j), c = vertices.row(k);
    const double area = 0.5 * (b - a).cross(c - a).norm();
    const double longest2 =
        std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
    if (i == j || j == k || k == i || !(area > kDegenerateAreaRatio * longest2)) {
      ++q.degenerate_triangles;
    }
    q.min_angle_deg = std::min(q.min_angle_deg, triangleMinAngleDeg(a, b, c));
    q.max_aspect_ratio = std::max(q.max_aspect_ratio, triangleAspectRatio(a, b, c));
    q.min_area_m2 = std::min(q.min_area_m2, area);
    q.max_area_m2 = std::max(q.max_area_m2, area);
  }

  // Edges: manifoldness, orientation, boundary.
  const std::vector<EdgeUse> uses = sortedEdgeUses(triangles);
  const int n = static_cast<int>(vertices.rows());
  UnionFind boundary(n), corners(static_cast<int>(triangles.rows()) * 3);
  std::vector<char> on_boundary(n, 0);
  const auto corner = [&](int t, int v) {
    for (int k = 0; k < 3; ++k) {
      if (triangles(t, k) == v) return 3 * t + k;
    }
    return 3 * t;
  };
  q.consistently_oriented = true;
  for (size_t s = 0; s < uses.size();) {
    size_t e = s;
    int forward = 0;
    while (e < uses.size() && uses[e].lo == uses[s].lo && uses[e].hi == uses[s].hi) {
      forward += uses[e].forward;
      ++e;
    }
    const int count = static_cast<int>(e - s);
    ++q.edge_count;
    if (count > 2) ++q.non_manifold_edges;
    if (forward > 1 || count - forward > 1) q.consistently_oriented = false;
    if (count == 1) {
      boundary.unite(uses[s].lo, uses[s].hi);
      on_boundary[uses[s].lo] = on_boundary[uses[s].hi] = 1;
    }
    if (count == 2) {
      const int t1 = uses[s].triangle, t2 = uses[s + 1].triangle;
      for (const int v : {uses[s].lo, uses[s].hi}) corners.unite(corner(t1, v), corner(t2, v));
    }
    s = e;
  }
  for (int v = 0; v < n; ++v) {
    if (on_boundary[v] && boundary.find(v) == v) ++q.boundary_loops;
  }

  // Fans per vertex and connected components.
  std::vector<int> fan_root(n, -1);
  std::vector<char> non_manifold(n, 0);
  UnionFind components(n);
  std::vector<char> used(n, 0);
  for (int t = 0; t < triangles.rows(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int v = triangles(t, k);
      used[v] = 1;
      components.unite(v, triangles(t, (k + 1) % 3));
      const int root = corners.find(3 * t + k);
      if (fan_root[v] < 0) {
        fan_root[v] = root;
      } else if (fan_root[v] != root) {
        non_manifold[v] = 1;
      }
    }
  }
  for (int v = 0; v < n; ++v) {
    q.vertex_count += used[v];
    q.non_manifold_vertices += non_manifold[v];
    if (used[v] && components.find(v) == v) ++q.connected_components;
  }
  return q;
}

double enclosedVolume(const Vertices& vertices, const Triangles& triangles) {
  checkIndices(vertices, triangles, "enclosedVolume");
  // One implementation of hole capping: body/measure.h's.
  const Mesh closed = closeHoles(vertices, triangles);
  return closedMeshVolume(closed.vertices, closed.triangles);
}

Vertices vertexNormals(const Vertices& vertices, const Triangles& triangles) {
  checkIndices(vertices, triangles, "vertexNormals");
  Vertices normals = Vertices::Zero(vertices.rows(), 3);
  for (int t = 0; t < triangles.rows(); ++t) {
    const Eigen::Vector3d a = vertices.row(triangles(t, 0)), b = vertices.row(triangles(t, 1)),
                          c = vertices.row(triangles(t, 2));
    const Eigen::Vector3d n = (b - a).cross(c - a);  // twice the area
    for (int k = 0; k < 3; ++k) normals.row(triangles(t, k)) += n.transpose();
  }
  for (int v = 0; v < normals.rows(); ++v) {
    const double norm = normals.row(v).norm();
    if (norm > 0) normals.row(v) /= norm;
  }
  return normals;
}

double pointTriangleDistanceSquared(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                    const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ap.squaredNorm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bp.squaredNorm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return (ap - v * ab).squaredNorm();
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return cp.squaredNorm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return (ap - w * ac).squaredNorm();
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return (bp - w * (c - b)).squaredNorm();
  }
  const double denom = 1 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  return (ap - ab * v - ac * w).squaredNorm();
}

SurfaceDistance::SurfaceDistance(const Vertices& vertices, const Triangles& triangles,
                                 double cell_size)
    : vertices_(vertices), triangles_(triangles) {
  checkIndices(vertices, triangles, "SurfaceDistance");
  const int nt = static_cast<int>(triangles.rows());
  if (nt == 0) return;
  // Grid over the triangles' bounding box, by default two mean edge lengths wide.
  lo_ = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo_;
  double edge_sum = 0;
  for (int t = 0; t < nt; ++t) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d p = vertices.row(triangles(t, k));
      lo_ = lo_.cwiseMin(p);
      hi = hi.cwiseMax(p);
      edge_sum += (vertices.row(triangles(t, (k + 1) % 3)).transpose() - p).norm();
    }
  }
  const double extent = (hi - lo_).maxCoeff();
  h_ = cell_size > 0 ? cell_size : 2 * edge_sum / (3 * nt);
  h_ = std::max(h_, 1e-9 + extent / 256);  // at most 256 cells along an axis
  if (!(h_ > 0)) h_ = 1;
  for (int a = 0; a < 3; ++a) {
    dims_[a] = std::max(1, static_cast<int>(std::ceil((hi[a] - lo_[a]) / h_)));
  }
  const int64_t cell_count = static_cast<int64_t>(dims_[0]) * dims_[1] * dims_[2];
  start_.assign(cell_count + 1, 0);
  std::vector<std::array<int, 6>> boxes(nt);
  for (int t = 0; t < nt; ++t) {
    Eigen::Vector3d tlo = vertices.row(triangles(t, 0)), thi = tlo;
    for (int k = 1; k < 3; ++k) {
      tlo = tlo.cwiseMin(vertices.row(triangles(t, k)).transpose());
      thi = thi.cwiseMax(vertices.row(triangles(t, k)).transpose());
    }
    for (int a = 0; a < 3; ++a) {
      boxes[t][a] = cellOf(tlo, a);
      boxes[t][3 + a] = cellOf(thi, a);
    }
  }
  // Compressed rows: the triangles overlapping cell c are items_[start_[c] .. start_[c+1]).
  std::vector<int> fill;
  for (int pass = 0; pass < 2; ++pass) {
    if (pass == 1) {
      for (int64_t c = 0; c < cell_count; ++c) start_[c + 1] += start_[c];
      fill.assign(start_.begin(), start_.end() - 1);
      items_.resize(start_[cell_count]);
    }
    for (int t = 0; t < nt; ++t) {
      const auto& b = boxes[t];
      for (int z = b[2]; z <= b[5]; ++z)
        for (int y = b[1]; y <= b[4]; ++y)
          for (int x = b[0]; x <= b[3]; ++x) {
            const int64_t c = cellId(x, y, z);
            if (pass == 0) {
              ++start_[c + 1];
            } else {
              items_[fill[c]++] = t;
            }
          }
    }
  }
}

int SurfaceDistance::cellOf(const Eigen::Vector3d& p, int axis) const {
  const double x = std::floor((p[axis] - lo_[axis]) / h_);
  return static_cast<int>(std::clamp(x, 0.0, static_cast<double>(dims_[axis] - 1)));
}

int64_t SurfaceDistance::cellId(int x, int y, int z) const {
  return (static_cast<int64_t>(z) * dims_[1] + y) * dims_[0] + x;
}

double SurfaceDistance::distance(const Eigen::Vector3d& p, double good_enough, int* nearest) const {
  if (nearest) *nearest = -1;
  if (items_.empty()) return std::numeric_limits<double>::infinity();
  const std::array<int, 3> c{cellOf(p, 0), cellOf(p, 1), cellOf(p, 2)};
  const double enough2 = good_enough > 0 ? good_enough * good_enough : -1;
  double best = std::numeric_limits<double>::infinity();
  for (int r = 0;; ++r) {
    std::array<int, 3> blo, bhi;
    for (int a = 0; a < 3; ++a) {
      blo[a] = std::max(0, c[a] - r);
      bhi[a] = std::min(dims_[a] - 1, c[a] + r);
    }
    for (int z = blo[2]; z <= bhi[2]; ++z)
      for (int y = blo[1]; y <= bhi[1]; ++y)
        for (int x = blo[0]; x <= bhi[0]; ++x) {
          if (std::max({std::abs(x - c[0]), std::abs(y - c[1]), std::abs(z - c[2])}) != r) {
            continue;  // an inner ring, already searched
          }
          const int64_t id = cellId(x, y, z);
          for (int s = start_[id]; s < start_[id + 1]; ++s) {
            const int t = items_[s];
            const double d = pointTriangleDistanceSquared(p, vertices_.row(triangles_(t, 0)),
                                                          vertices_.row(triangles_(t, 1)),
                                                          vertices_.row(triangles_(t, 2)));
            if (d < best || (d == best && nearest && t < *nearest)) {
              best = d;
              if (nearest) *nearest = t;
            }
          }
        }
    if (best <= enough2) break;
    // Unsearched triangles lie wholly outside the searched block of cells.
    double bound = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) {
      if (blo[a] > 0) bound = std::min(bound, p[a] - (lo_[a] + blo[a] * h_));
      if (bhi[a] < dims_[a] - 1) bound = std::min(bound, lo_[a] + (bhi[a] + 1) * h_ - p[a]);
    }
    if (bound == std::numeric_limits<double>::infinity()) break;  // all searched
    if (bound > 0 && best <= bound * bound) break;
  }
  return std::sqrt(best);
}

std::vector<double> distanceToSurface(const Vertices& points, const Vertices& vertices,
                                      const Triangles& triangles) {
  const SurfaceDistance surface(vertices, triangles);
  std::vector<double> result(points.rows());
  for (int q = 0; q < points.rows(); ++q) result[q] = surface.distance(points.row(q));
  return result;
}

}  // namespace embody
