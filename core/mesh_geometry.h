// Geometry of triangle meshes and planar polygons that the measurements are built from:
// hole capping, enclosed volume, horizontal sections, convex-hull perimeter, polygon area,
// centroid and containment. Free functions over plain Eigen matrices, metres. Axes as in
// core/mesh.h.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/mesh.h"

namespace embody {

// Throws embody::Error naming `what` when a triangle uses a vertex outside [0, #V).
void checkTriangleIndices(const Vertices& vertices, const Triangles& triangles, const char* what);

// A closed polyline in a plane; the last point connects back to the first.
using Polygon2d = std::vector<Eigen::Vector2d>;
// Signed area (shoelace), positive for counter-clockwise points.
double polygonSignedArea(const Polygon2d& polygon);
// Twice the signed area (shoelace) of a closed polyline of integer points with members x
// and y (cv::Point, ...), exact in int64; positive for counter-clockwise points.
template <typename IntPoint>
int64_t twiceSignedAreaExact(const std::vector<IntPoint>& polygon) {
  int64_t twice = 0;
  for (size_t i = 0, n = polygon.size(); i < n; ++i) {
    const IntPoint& a = polygon[i];
    const IntPoint& b = polygon[(i + 1) % n];
    twice += int64_t{a.x} * b.y - int64_t{b.x} * a.y;
  }
  return twice;
}
// Area centroid, or the mean of the points for a degenerate polygon.
Eigen::Vector2d polygonCentroid(const Polygon2d& polygon);
// Even-odd containment of a point.
bool polygonContains(const Polygon2d& polygon, const Eigen::Vector2d& point);

// The caps that close the holes of an open triangle mesh: each boundary loop (edges used
// by one triangle only) gets a new vertex at the loop's centroid and a fan of triangles
// from it to the loop's edges, oriented like the mesh. Appending `vertices` to the mesh's
// vertices (loop k's centroid becomes vertex #V + k) and `triangles` to its triangles
// gives a closed mesh. A closed mesh gets empty caps. (The MakeHuman body as exported in
// the package is already closed: its eye sockets and mouth are modelled through.)
struct HoleCaps {
  Vertices vertices;    // #loops x 3, metres: loop centroids
  Triangles triangles;  // #added x 3, indexing the input vertices and #V + k
};
// `vertices`: #V x 3; `triangles`: #F x 3 with indices in [0, #V). Throws embody::Error on
// an index out of range.
HoleCaps capHoles(const Vertices& vertices, const Triangles& triangles);
// The mesh with its holes capped: the input followed by capHoles()'s vertices and triangles.
Mesh closeHoles(const Vertices& vertices, const Triangles& triangles);

// (Named closedMeshVolume, not enclosedVolume: model/mesh_quality.h has an enclosedVolume
// that caps holes itself and never throws.)
// Volume inside a closed, consistently oriented triangle mesh (divergence theorem: the sum
// of signed tetrahedra from a reference point to each triangle), m^3. Positive for outward
// (counter-clockwise seen from outside) triangles, negative for inward ones; where the
// surface passes through itself the overlap counts once per layer (the integral of the
// winding number). Throws embody::Error on an empty mesh, an index out of range, or a
// mesh that is not closed (an edge not shared by exactly two triangles, one in each
// direction).
double closedMeshVolume(const Vertices& vertices, const Triangles& closed_triangles);

// Closed polylines where the plane y = `y` cuts the mesh. Each loop is the list of points
// (x, z), metres, where consecutive loop edges cross the plane, in order around the loop;
// the last point connects back to the first. For a closed outward-oriented mesh, outer
// boundaries run counter-clockwise in the (x, z) plane (positive signed area
// 1/2 sum x_i z_i+1 - x_i+1 z_i) and holes clockwise. Vertices exactly on the plane count
// as above it, so every crossing is well defined. Chains that do not close (where the
// plane meets a hole of an open mesh) are left out. Throws embody::Error on an index out
// of range.
std::vector<std::vector<Eigen::Vector2d>> horizontalSection(const Vertices& vertices,
                                                            const Triangles& triangles, double y);

// Stature of a rest-pose body: highest minus lowest y of the vertices the triangles use
// (crown to sole; helper geometry outside the triangles is ignored). 0 for no triangles.
double usedHeight(const Vertices& vertices, const Triangles& triangles);

// Perimeter of the convex hull of 2-D points, metres: the length of a tape measure pulled
// tight around a section (it bridges concavities such as the cleavage or the small of the
// back). 0 for fewer than two distinct points; twice the distance for two.
double convexHullPerimeter(const std::vector<Eigen::Vector2d>& points);

// The chest plane of both measurement paths: from the nipples' height down in 5 mm steps
// (at most 20) while the section there still joins an arm to the torso (the plane runs
// through an armpit). `section_at(y)` returns the section at height y, a type with a bool
// `arm_joined`; returns the last section tried and its height in `level_y`.
template <typename SectionAt>
auto lowerChestPlane(double nipples_y, SectionAt&& section_at, double& level_y) {
  constexpr double kStepM = 0.005;
  constexpr int kMaxSteps = 20;
  decltype(section_at(nipples_y)) section{};
  for (int step = 0; step <= kMaxSteps; ++step) {
    level_y = nipples_y - step * kStepM;
    section = section_at(level_y);
    if (!section.arm_joined) break;
  }
  return section;
}

}  // namespace embody
