// The tracking-resolution topology: a decimated body mesh whose vertices are a subset of
// the full body's, so every full-resolution mesh (any shape, any pose) maps to it by
// selecting rows. Built once from the unshaped rest-pose body: meshoptimizer's
// simplifier (pinched parts it may leave, a 0.18 bug, are dropped), then a repair for the
// per-triangle model, which divides by triangle areas: edge flips, moves of vertices to
// nearby full-body vertices, and collapses, merges and splits of bad triangles' edges,
// until every triangle meets angle and aspect-ratio bounds on the rest body and, more
// loosely, on example shapes and poses, while the full body stays near the surface.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "core/mesh.h"

namespace embody {

struct TrackingTopologyOptions {
  // Tracking vertices; the result has this many within 1 % (unless max_error stops the
  // simplifier first). 4000 by speed against accuracy: the fitter's per-triangle work and
  // the Poisson rebuild grow with it (bench/topology_bench.cc measures both), while the
  // full body's distance from the tracking surface shrinks with it.
  int target_vertices = 4000;
  // meshoptimizer's error bound, relative to the mesh extent (0.01 of 1.7 m = 17 mm); the
  // simplifier stops early rather than exceed it.
  double max_error = 0.01;
  // Every triangle of the result has, on the input body, all angles >= min_angle_deg and
  // aspect ratio (model/mesh_quality.h) <= max_aspect. 15 degrees and 5 (a cap with two
  // 15-degree angles has 6.5): conditioning with a margin for shapes and poses.
  double min_angle_deg = 15;
  double max_aspect = 5;
  // The same, met as far as the repair can, on the examples (other shapes and poses) of
  // buildTrackingTopology: looser, since shaping and skinning stretch triangles.
  double example_min_angle_deg = 8;
  double example_max_aspect = 10;
  // The repair keeps every full-body vertex within this distance of the tracking
  // triangle nearest to it (or no farther than it was). Where bad triangles remain the
  // tolerance doubles up to 8 times, and past that only the rest body's bounds count.
  double max_repair_deviation_m = 0.001;
  // Keep every boundary vertex (meshopt_SimplifyLockBorder, and no repair moves them)
  // instead of simplifying boundary loops along with the rest. The MakeHuman body has no
  // boundary (its eye sockets and mouth are closed pockets), so this matters only for
  // open meshes; either way loops keep their number.
  bool lock_border = false;
  void Check() const;  // throws embody::Error on a value out of range
};

struct TrackingTopology {
  // #F x 3 over the tracking vertices, counter-clockwise seen from outside (as the body's).
  Triangles triangles;
  // Tracking vertex i is full-body vertex full_vertex[i], increasing.
  std::vector<int> full_vertex;
  int full_vertex_count = 0;  // vertices of the mesh it was built from (13380 for the body)

  int vertexCount() const { return static_cast<int>(full_vertex.size()); }
  // Rows full_vertex of a full-resolution mesh (the body, or the whole 19158-vertex mesh
  // with helpers: any mesh whose first full_vertex_count rows are the body). Throws
  // embody::Error when it has fewer rows.
  Vertices select(const Vertices& full_vertices) const;
  // The same into `out`, resized only when its size is wrong (no allocation once sized).
  void select(const Vertices& full_vertices, Vertices& out) const;

  bool operator==(const TrackingTopology& o) const {
    return full_vertex_count == o.full_vertex_count && full_vertex == o.full_vertex &&
           triangles == o.triangles;
  }
};

// Decimates (body_vertices, body_triangles), which must be a consistently oriented
// manifold, to the tracking topology: a manifold of the same topology (components,
// boundary loops, genus), oriented as the input. Deterministic. The bounds of `options`
// hold on body_vertices unless the repair gets stuck, when the result is the best found
// (measureMeshQuality tells). Throws embody::Error on bad input (indices or options out
// of range, a non-manifold mesh).
TrackingTopology buildTrackingTopology(const Vertices& body_vertices,
                                       const Triangles& body_triangles,
                                       const TrackingTopologyOptions& options = {});
// The same, also keeping the triangles within the example bounds on `examples`: other
// shapes or poses of the same mesh (each with at least the body's rows, e.g. shaped or
// posed whole meshes). The decimation and the surface tolerance use body_vertices only.
TrackingTopology buildTrackingTopology(const Vertices& body_vertices,
                                       const Triangles& body_triangles,
                                       const std::vector<Vertices>& examples,
                                       const TrackingTopologyOptions& options = {});

// Binary form, little-endian: magic "EMBDTOPO", uint32 version (1), int32
// full_vertex_count, int32 vertex count V, int32 triangle count F, int32[V] full_vertex,
// int32[3F] triangles. readTopology consumes exactly what writeTopology wrote, so the
// topology can sit inside a larger file; it throws embody::Error naming `what` on a
// truncated stream, a wrong magic or version, or inconsistent contents.
void writeTopology(std::ostream& out, const TrackingTopology& topology);
TrackingTopology readTopology(std::istream& in, const std::string& what);

}  // namespace embody
