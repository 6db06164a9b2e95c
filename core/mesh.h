// Plain mesh types shared by every layer. Units: metres. World frame of bodies:
// y up, the person faces +z, the person's left is +x (MakeHuman's axes).
#pragma once

#include <Eigen/Core>

namespace embody {

// #V by 3 vertex positions, metres, one row per vertex.
using Vertices = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
// #F by 3 vertex indices, counter-clockwise seen from outside (outward normals).
using Triangles = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;

struct Mesh {
  Vertices vertices;
  Triangles triangles;
};

}  // namespace embody
