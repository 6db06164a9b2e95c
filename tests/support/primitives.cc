#include "tests/support/primitives.h"

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <map>
#include <numbers>
#include <utility>
#include <vector>

namespace embody {
namespace {

Mesh toMesh(const std::vector<Eigen::Vector3d>& points,
            const std::vector<Eigen::Vector3i>& triangles) {
  Mesh mesh;
  mesh.vertices.resize(static_cast<int>(points.size()), 3);
  for (size_t v = 0; v < points.size(); ++v)
    mesh.vertices.row(static_cast<int>(v)) = points[v].transpose();
  mesh.triangles.resize(static_cast<int>(triangles.size()), 3);
  for (size_t f = 0; f < triangles.size(); ++f)
    mesh.triangles.row(static_cast<int>(f)) = triangles[f].transpose();
  return mesh;
}

}  // namespace

Mesh icosphere(int frequency, double radius_m, const Eigen::Vector3d& centre) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  const std::array<Eigen::Vector3d, 12> corners = {{{-1, t, 0},
                                                    {1, t, 0},
                                                    {-1, -t, 0},
                                                    {1, -t, 0},
                                                    {0, -1, t},
                                                    {0, 1, t},
                                                    {0, -1, -t},
                                                    {0, 1, -t},
                                                    {t, 0, -1},
                                                    {t, 0, 1},
                                                    {-t, 0, -1},
                                                    {-t, 0, 1}}};
  const int faces[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                            {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                            {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                            {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  std::vector<Eigen::Vector3d> points;  // on the unit sphere
  std::vector<Eigen::Vector3i> triangles;
  // Shared vertices merged by their unit position rounded to 1e-9.
  std::map<std::array<long long, 3>, int> index_of;
  auto vertexIndex = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d unit = p.normalized();
    const std::array<long long, 3> key = {
        std::llround(unit.x() * 1e9), std::llround(unit.y() * 1e9), std::llround(unit.z() * 1e9)};
    const auto [it, inserted] = index_of.emplace(key, static_cast<int>(points.size()));
    if (inserted) points.push_back(unit);
    return it->second;
  };
  for (const auto& face : faces) {
    Eigen::Vector3d a = corners[face[0]], b = corners[face[1]], c = corners[face[2]];
    if ((b - a).cross(c - a).dot(a + b + c) < 0) std::swap(b, c);  // outward winding
    std::vector<std::vector<int>> grid(frequency + 1);
    for (int i = 0; i <= frequency; ++i)
      for (int j = 0; i + j <= frequency; ++j)
        grid[i].push_back(vertexIndex(a + (b - a) * i / frequency + (c - a) * j / frequency));
    for (int i = 0; i < frequency; ++i)
      for (int j = 0; i + j < frequency; ++j) {
        triangles.emplace_back(grid[i][j], grid[i + 1][j], grid[i][j + 1]);
        if (i + j + 1 < frequency)
          triangles.emplace_back(grid[i + 1][j], grid[i + 1][j + 1], grid[i][j + 1]);
      }
  }
  for (Eigen::Vector3d& p : points) p = centre + radius_m * p;
  return toMesh(points, triangles);
}

Mesh subdividedCube(int n, double size_m, bool open_top) {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3i> tris;
  const auto index = [&](const Eigen::Vector3d& p) {
    for (size_t i = 0; i < points.size(); ++i) {
      if ((points[i] - p).norm() < 1e-9) return static_cast<int>(i);
    }
    points.push_back(p);
    return static_cast<int>(points.size()) - 1;
  };
  // Each face: origin, two in-face axes u, v with u x v pointing outward.
  struct Face {
    Eigen::Vector3d origin, u, v;
  };
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(),
                        z = Eigen::Vector3d::UnitZ(), o = Eigen::Vector3d::Zero();
  std::vector<Face> faces = {
      {o, y, x},  // z = 0, normal -z
      {z, x, y},  // z = 1, normal +z
      {o, x, z},  // y = 0, normal -y
      {o, z, y},  // x = 0, normal -x
      {x, y, z},  // x = 1, normal +x
  };
  if (!open_top) faces.push_back({y, z, x});  // y = 1, normal +y
  for (const Face& f : faces) {
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        const auto p = [&](int a, int b) {
          return index(size_m * (f.origin + f.u * (static_cast<double>(a) / n) +
                                 f.v * (static_cast<double>(b) / n)));
        };
        const int a = p(i, j), b = p(i + 1, j), c = p(i + 1, j + 1), d = p(i, j + 1);
        tris.emplace_back(a, b, c);
        tris.emplace_back(a, c, d);
      }
    }
  }
  return toMesh(points, tris);
}

Mesh bumpedGrid(int nx, int ny, double bump_m) {
  Mesh m;
  m.vertices.resize((nx + 1) * (ny + 1), 3);
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      const double x = static_cast<double>(i) / nx, y = static_cast<double>(j) / ny;
      m.vertices.row(j * (nx + 1) + i) << x, y,
          bump_m * std::sin(std::numbers::pi * x) * std::sin(std::numbers::pi * y);
    }
  }
  m.triangles.resize(2 * nx * ny, 3);
  int t = 0;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 2, d = a + nx + 1;
      m.triangles.row(t++) << a, b, c;
      m.triangles.row(t++) << a, c, d;
    }
  }
  return m;
}

}  // namespace embody
