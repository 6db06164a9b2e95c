// Small synthetic meshes for tests and benchmarks: a geodesic sphere, a subdivided cube
// (optionally open at the top) and a bumped grid. Units: metres. Every triangle is
// counter-clockwise seen from outside (outward normals; for the open grid, from +z).
// Vertex and triangle order are fixed (tests index into them), deterministic, and the
// same on every call with the same arguments.
#pragma once

#include <Eigen/Core>

#include "core/mesh.h"

namespace embody {

// Geodesic sphere of radius `radius_m` metres about `centre` (metres): each of the 20
// faces of an icosahedron cut into frequency^2 triangles, the vertices pushed onto the
// sphere and shared vertices merged. 20 * frequency^2 triangles, 10 * frequency^2 + 2
// vertices, in the order first met walking the icosahedron's faces. frequency >= 1.
Mesh icosphere(int frequency, double radius_m,
               const Eigen::Vector3d& centre = Eigen::Vector3d::Zero());

// The surface of the axis-aligned cube [0, size_m]^3 (metres), each face an n x n grid
// of quads split into two triangles. Faces in the order z = 0, z = size, y = 0, x = 0,
// x = size, y = size; shared vertices merged, in the order first met. Closed: 6 n^2 + 2
// vertices, 12 n^2 triangles. With `open_top` the face y = size is left out, leaving
// one boundary loop (the first 5 faces' vertices and triangles are unchanged). n >= 1.
Mesh subdividedCube(int n, double size_m, bool open_top = false);

// An nx x ny grid of quads over [0, 1]^2 (metres) in x, y, at height
// z = bump_m * sin(pi x) sin(pi y): an open surface with one boundary loop.
// Vertex (i, j), i in [0, nx], j in [0, ny], is row j * (nx + 1) + i; each quad, row by
// row, is two triangles (a, b, c), (a, c, d) with a its corner at (i, j), b at (i + 1, j),
// c at (i + 1, j + 1), d at (i, j + 1): counter-clockwise seen from +z.
// (nx + 1) (ny + 1) vertices, 2 nx ny triangles. nx, ny >= 1.
Mesh bumpedGrid(int nx, int ny, double bump_m);

}  // namespace embody
