// Quality and topology of a triangle mesh: what the per-triangle model needs (no
// degenerate or sliver triangles, since it divides by triangle areas), whether the mesh
// is a consistently oriented manifold, and how far a simplified mesh lies from another.
// Metres.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <vector>

#include "core/mesh.h"

namespace embody {

// Aspect ratio of a triangle: sqrt(3) * (longest edge)^2 / (4 * area), i.e. the longest
// edge over the shortest altitude, scaled so an equilateral triangle has 1. Infinite for
// a zero-area triangle. With all angles >= a, it is at most sqrt(3) / tan(a) (a cap with
// two angles a), e.g. 6.46 at 15 degrees.
double triangleAspectRatio(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           const Eigen::Vector3d& c);
// Smallest interior angle of a triangle, degrees (0 for a degenerate one).
double triangleMinAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           const Eigen::Vector3d& c);

struct MeshQuality {
  int vertex_count = 0;  // vertices referenced by a triangle
  int triangle_count = 0;
  int edge_count = 0;           // vertex_count - edge_count + triangle_count is the
                                // Euler characteristic (2 - 2 genus - boundary loops)
  double min_angle_deg = 0;     // over all triangles
  double max_aspect_ratio = 0;  // see triangleAspectRatio
  double min_area_m2 = 0;
  double max_area_m2 = 0;
  // A repeated corner index, or area <= 1e-6 * (longest edge)^2 (thinner than a
  // millionth of its length; min angle below about 1e-4 degrees).
  int degenerate_triangles = 0;
  int non_manifold_edges = 0;     // edges of more than two triangles
  int non_manifold_vertices = 0;  // vertices whose triangles form more than one fan
  int boundary_loops = 0;         // connected sets of boundary (one-triangle) edges
  int connected_components = 0;   // of triangles sharing vertices
  // No edge is traversed twice in the same direction (so the normals of neighbouring
  // triangles agree); false on any non-manifold edge.
  bool consistently_oriented = false;
};

MeshQuality measureMeshQuality(const Vertices& vertices, const Triangles& triangles);

// Signed enclosed volume, m^3: each boundary loop is capped by a fan to its centroid.
// Positive when the triangles are counter-clockwise seen from outside.
double enclosedVolume(const Vertices& vertices, const Triangles& triangles);

// Area-weighted unit vertex normals (zero for vertices of no triangle).
Vertices vertexNormals(const Vertices& vertices, const Triangles& triangles);

// Exact distance from points to a triangle surface through a uniform grid of cells
// (by default two mean edge lengths wide). Keeps copies of the mesh.
class SurfaceDistance {
 public:
  SurfaceDistance(const Vertices& vertices, const Triangles& triangles, double cell_size = 0);
  // Metres to the nearest surface point (infinite without triangles). With good_enough > 0
  // the search may stop at any triangle within good_enough and return that distance (an
  // upper bound <= good_enough): enough to test "within good_enough?" quickly. With
  // `nearest`, also the row of the triangle at that distance (-1 without triangles).
  double distance(const Eigen::Vector3d& p, double good_enough = 0, int* nearest = nullptr) const;

 private:
  int cellOf(const Eigen::Vector3d& p, int axis) const;
  int64_t cellId(int x, int y, int z) const;
  Vertices vertices_;
  Triangles triangles_;
  Eigen::Vector3d lo_ = Eigen::Vector3d::Zero();
  double h_ = 1;
  std::array<int, 3> dims_{1, 1, 1};
  std::vector<int> start_, items_;
};

// Distance from every point to the nearest point of the triangle surface, metres.
std::vector<double> distanceToSurface(const Vertices& points, const Vertices& vertices,
                                      const Triangles& triangles);

// Squared distance from p to triangle (a, b, c) (Ericson, Real-Time Collision Detection).
double pointTriangleDistanceSquared(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                    const Eigen::Vector3d& b, const Eigen::Vector3d& c);

}  // namespace embody
