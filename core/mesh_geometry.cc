#include "core/mesh_geometry.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <unordered_map>

#include "core/error.h"

namespace embody {
namespace {

using Point2 = Eigen::Vector2d;
using Loop = std::vector<Point2>;

uint64_t directedKey(int a, int b) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
}
uint64_t undirectedKey(int a, int b) { return a < b ? directedKey(a, b) : directedKey(b, a); }

// The directed edges of a triangle mesh, grouped by their first vertex (compressed rows):
// the edges leaving vertex a end at to[offset[a] .. offset[a+1]).
struct DirectedEdges {
  std::vector<int> offset, to;
  DirectedEdges(const Triangles& triangles, int vertex_count) : offset(vertex_count + 1, 0) {
    for (int t = 0; t < triangles.rows(); ++t) {
      for (int c = 0; c < 3; ++c) ++offset[triangles(t, c) + 1];
    }
    for (int v = 0; v < vertex_count; ++v) offset[v + 1] += offset[v];
    to.resize(offset.back());
    std::vector<int> fill(offset.begin(), offset.end() - 1);
    for (int t = 0; t < triangles.rows(); ++t) {
      for (int c = 0; c < 3; ++c) to[fill[triangles(t, c)]++] = triangles(t, (c + 1) % 3);
    }
  }
  // How many triangles run a -> b.
  int count(int a, int b) const {
    return static_cast<int>(std::count(to.begin() + offset[a], to.begin() + offset[a + 1], b));
  }
};

}  // namespace

void checkTriangleIndices(const Vertices& vertices, const Triangles& triangles, const char* what) {
  const int n = static_cast<int>(vertices.rows());
  for (int t = 0; t < triangles.rows(); ++t) {
    for (int c = 0; c < 3; ++c) {
      const int v = triangles(t, c);
      if (v < 0 || v >= n) {
        throw Error(std::string(what) + ": triangle " + std::to_string(t) + " uses vertex " +
                    std::to_string(v) + ", outside the " + std::to_string(n) + " vertices");
      }
    }
  }
}

double polygonSignedArea(const Polygon2d& loop) {
  double twice = 0;
  for (size_t i = 0, n = loop.size(); i < n; ++i) {
    const Eigen::Vector2d& a = loop[i];
    const Eigen::Vector2d& b = loop[(i + 1) % n];
    twice += a.x() * b.y() - b.x() * a.y();
  }
  return 0.5 * twice;
}

// Area centroid of a loop, or the mean of its points for a degenerate one.
Eigen::Vector2d polygonCentroid(const Polygon2d& loop) {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& p : loop) mean += p;
  mean /= static_cast<double>(std::max<size_t>(1, loop.size()));
  double twice_area = 0;
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  for (size_t i = 0, n = loop.size(); i < n; ++i) {
    const Eigen::Vector2d a = loop[i] - mean, b = loop[(i + 1) % n] - mean;
    const double cross = a.x() * b.y() - b.x() * a.y();
    twice_area += cross;
    sum += cross * (a + b);
  }
  if (std::abs(twice_area) < 1e-12) return mean;
  return mean + sum / (3.0 * twice_area);
}

// Even-odd containment of a point in a closed polyline.
bool polygonContains(const Polygon2d& loop, const Eigen::Vector2d& p) {
  bool inside = false;
  for (size_t i = 0, n = loop.size(), j = n - 1; i < n; j = i++) {
    const Eigen::Vector2d& a = loop[i];
    const Eigen::Vector2d& b = loop[j];
    if ((a.y() > p.y()) != (b.y() > p.y())) {
      const double x = a.x() + (p.y() - a.y()) / (b.y() - a.y()) * (b.x() - a.x());
      if (p.x() < x) inside = !inside;
    }
  }
  return inside;
}
HoleCaps capHoles(const Vertices& vertices, const Triangles& triangles) {
  checkTriangleIndices(vertices, triangles, "capHoles");
  const int n = static_cast<int>(vertices.rows());
  const DirectedEdges edges(triangles, n);
  // Boundary edges: a directed edge used more often than its reverse (once per excess use).
  std::unordered_multimap<int, int> outgoing;  // from -> to, unused boundary edges
  size_t boundary_count = 0;
  for (int a = 0; a < n; ++a) {
    for (int k = edges.offset[a]; k < edges.offset[a + 1]; ++k) {
      const int b = edges.to[k];
      // Count each distinct edge a -> b once, at its first occurrence in a's list.
      if (std::find(edges.to.begin() + edges.offset[a], edges.to.begin() + k, b) !=
          edges.to.begin() + k) {
        continue;
      }
      for (int excess = edges.count(a, b) - edges.count(b, a); excess > 0; --excess) {
        outgoing.emplace(a, b);
        ++boundary_count;
      }
    }
  }
  HoleCaps caps;
  caps.vertices.resize(0, 3);
  caps.triangles.resize(static_cast<Eigen::Index>(boundary_count), 3);
  std::vector<Eigen::RowVector3d> centroids;
  int added = 0;
  while (!outgoing.empty()) {
    // Walk one loop, consuming its edges.
    const auto first = outgoing.begin();
    const int start = first->first;
    std::vector<int> loop{start};
    int current = first->second;
    outgoing.erase(first);
    while (current != start) {
      loop.push_back(current);
      const auto next = outgoing.find(current);
      if (next == outgoing.end()) {
        throw Error("capHoles: the boundary edges do not form closed loops (vertex " +
                    std::to_string(current) + "); are the triangles consistently oriented?");
      }
      current = next->second;
      outgoing.erase(next);
    }
    Eigen::RowVector3d centroid = Eigen::RowVector3d::Zero();
    for (int v : loop) centroid += vertices.row(v);
    centroid /= static_cast<double>(loop.size());
    const int c = static_cast<int>(vertices.rows() + centroids.size());
    centroids.push_back(centroid);
    // The mesh runs a -> b along the hole; the cap's triangle runs b -> a.
    for (size_t i = 0; i < loop.size(); ++i) {
      const int a = loop[i], b = loop[(i + 1) % loop.size()];
      caps.triangles.row(added++) << b, a, c;
    }
  }
  caps.vertices.resize(static_cast<Eigen::Index>(centroids.size()), 3);
  for (size_t k = 0; k < centroids.size(); ++k)
    caps.vertices.row(static_cast<Eigen::Index>(k)) = centroids[k];
  return caps;
}

Mesh closeHoles(const Vertices& vertices, const Triangles& triangles) {
  const HoleCaps caps = capHoles(vertices, triangles);
  Mesh mesh;
  mesh.vertices.resize(vertices.rows() + caps.vertices.rows(), 3);
  mesh.vertices << vertices, caps.vertices;
  mesh.triangles.resize(triangles.rows() + caps.triangles.rows(), 3);
  mesh.triangles << triangles, caps.triangles;
  return mesh;
}

double closedMeshVolume(const Vertices& vertices, const Triangles& closed_triangles) {
  if (vertices.rows() == 0 || closed_triangles.rows() == 0) {
    throw Error("closedMeshVolume: empty mesh (" + std::to_string(vertices.rows()) + " vertices, " +
                std::to_string(closed_triangles.rows()) + " triangles)");
  }
  checkTriangleIndices(vertices, closed_triangles, "closedMeshVolume");
  for (int t = 0; t < closed_triangles.rows(); ++t) {
    const auto f = closed_triangles.row(t);
    if (f(0) == f(1) || f(1) == f(2) || f(2) == f(0)) {
      throw Error("closedMeshVolume: triangle " + std::to_string(t) + " repeats a vertex");
    }
  }
  // Closed and consistently oriented: each directed edge exactly once, with its reverse.
  const DirectedEdges edges(closed_triangles, static_cast<int>(vertices.rows()));
  for (int t = 0; t < closed_triangles.rows(); ++t) {
    for (int c = 0; c < 3; ++c) {
      const int a = closed_triangles(t, c), b = closed_triangles(t, (c + 1) % 3);
      const int forward = edges.count(a, b), backward = edges.count(b, a);
      if (forward != 1 || backward != 1) {
        throw Error("closedMeshVolume: the mesh is not closed: edge " + std::to_string(a) + "-" +
                    std::to_string(b) + " is shared by " + std::to_string(forward + backward) +
                    " triangle(s)" + (forward + backward == 2 ? " facing the same way" : "") +
                    " instead of two facing opposite ways (cap holes with capHoles/closeHoles" +
                    " first)");
      }
    }
  }
  // Tetrahedra to the bounding box's centre: smaller terms than to the origin.
  const Eigen::RowVector3d reference =
      0.5 * (vertices.colwise().minCoeff() + vertices.colwise().maxCoeff());
  double six_volume = 0;
  for (int t = 0; t < closed_triangles.rows(); ++t) {
    const Eigen::Vector3d a = (vertices.row(closed_triangles(t, 0)) - reference).transpose();
    const Eigen::Vector3d b = (vertices.row(closed_triangles(t, 1)) - reference).transpose();
    const Eigen::Vector3d c = (vertices.row(closed_triangles(t, 2)) - reference).transpose();
    six_volume += a.dot(b.cross(c));
  }
  return six_volume / 6.0;
}

std::vector<std::vector<Eigen::Vector2d>> horizontalSection(const Vertices& vertices,
                                                            const Triangles& triangles, double y) {
  checkTriangleIndices(vertices, triangles, "horizontalSection");
  struct Segment {
    uint64_t from_edge, to_edge;
    Point2 from;
  };
  std::vector<Segment> segments;
  std::unordered_map<uint64_t, int> by_start;          // crossing edge -> segment starting there
  const auto crossing = [&](int a, int b) -> Point2 {  // a below, b above (or the reverse)
    const double ya = vertices(a, 1), yb = vertices(b, 1);
    const double t = (y - ya) / (yb - ya);
    return {vertices(a, 0) + t * (vertices(b, 0) - vertices(a, 0)),
            vertices(a, 2) + t * (vertices(b, 2) - vertices(a, 2))};
  };
  for (int t = 0; t < triangles.rows(); ++t) {
    const int v[3] = {triangles(t, 0), triangles(t, 1), triangles(t, 2)};
    const bool above[3] = {vertices(v[0], 1) >= y, vertices(v[1], 1) >= y, vertices(v[2], 1) >= y};
    if (above[0] == above[1] && above[1] == above[2]) continue;
    // Walking the triangle counter-clockwise (seen from outside), the section runs from the
    // edge where the boundary goes up through the plane to the edge where it comes down.
    int up = -1, down = -1;
    for (int c = 0; c < 3; ++c) {
      const int d = (c + 1) % 3;
      if (!above[c] && above[d]) up = c;
      if (above[c] && !above[d]) down = c;
    }
    Segment s;
    s.from_edge = undirectedKey(v[up], v[(up + 1) % 3]);
    s.to_edge = undirectedKey(v[down], v[(down + 1) % 3]);
    s.from = crossing(v[up], v[(up + 1) % 3]);
    by_start.emplace(s.from_edge, static_cast<int>(segments.size()));
    segments.push_back(s);
  }
  std::vector<std::vector<Eigen::Vector2d>> loops;
  std::vector<char> used(segments.size(), 0);
  for (size_t first = 0; first < segments.size(); ++first) {
    if (used[first]) continue;
    Loop loop;
    int s = static_cast<int>(first);
    bool closed = false;
    while (true) {
      used[s] = 1;
      loop.push_back(segments[s].from);
      const auto next = by_start.find(segments[s].to_edge);
      if (next == by_start.end()) break;  // the chain runs into a hole
      s = next->second;
      if (s == static_cast<int>(first)) {
        closed = true;
        break;
      }
      if (used[s]) break;  // joins a chain already walked (non-manifold edge)
    }
    if (closed) loops.push_back(std::move(loop));
  }
  return loops;
}

double convexHullPerimeter(const std::vector<Eigen::Vector2d>& points) {
  std::vector<Point2> p(points.begin(), points.end());
  std::sort(p.begin(), p.end(), [](const Point2& a, const Point2& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  p.erase(std::unique(p.begin(), p.end()), p.end());
  if (p.size() < 2) return 0.0;
  // Andrew's monotone chain.
  const auto cross = [](const Point2& o, const Point2& a, const Point2& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
  };
  std::vector<Point2> hull(2 * p.size());
  size_t k = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(hull[k - 2], hull[k - 1], p[i]) <= 0) --k;
    hull[k++] = p[i];
  }
  for (size_t i = p.size() - 1, lower = k + 1; i > 0; --i) {
    while (k >= lower && cross(hull[k - 2], hull[k - 1], p[i - 1]) <= 0) --k;
    hull[k++] = p[i - 1];
  }
  hull.resize(k - 1);  // the last point repeats the first
  double perimeter = 0;
  for (size_t i = 0; i < hull.size(); ++i)
    perimeter += (hull[(i + 1) % hull.size()] - hull[i]).norm();
  return perimeter;
}

double usedHeight(const Vertices& vertices, const Triangles& triangles) {
  if (triangles.size() == 0) return 0;
  double lowest = std::numeric_limits<double>::infinity(), highest = -lowest;
  for (Eigen::Index i = 0; i < triangles.size(); ++i) {
    const double y = vertices(triangles.data()[i], 1);
    lowest = std::min(lowest, y);
    highest = std::max(highest, y);
  }
  return highest - lowest;
}

}  // namespace embody
