#include "model/topology.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <iostream>
#include <numeric>
#include <random>
#include <sstream>
#include <string>

#include "core/error.h"
#include "model/mesh_quality.h"
#include "tests/support/primitives.h"

namespace embody {
namespace {

// --- Synthetic meshes (the cube: model/primitives.h).

double euler(const MeshQuality& q) { return q.vertex_count - q.edge_count + q.triangle_count; }

// --- Mesh quality.

TEST(MeshQualityTest, TriangleMeasures) {
  const Eigen::Vector3d a(0, 0, 0), b(1, 0, 0), c(0.5, std::sqrt(3.0) / 2, 0);
  EXPECT_NEAR(triangleAspectRatio(a, b, c), 1, 1e-12);
  EXPECT_NEAR(triangleMinAngleDeg(a, b, c), 60, 1e-9);
  const Eigen::Vector3d d(0, 1, 0);  // right isosceles
  EXPECT_NEAR(triangleMinAngleDeg(a, b, d), 45, 1e-9);
  EXPECT_NEAR(triangleAspectRatio(a, b, d), std::sqrt(3.0) * 2 / (4 * 0.5), 1e-12);
  // A cap with two 15-degree angles: the largest aspect ratio at min angle 15.
  const Eigen::Vector3d e(0.5, 0.5 * std::tan(15 * M_PI / 180), 0);
  EXPECT_NEAR(triangleMinAngleDeg(a, b, e), 15, 1e-9);
  EXPECT_NEAR(triangleAspectRatio(a, b, e), std::sqrt(3.0) / std::tan(15 * M_PI / 180), 1e-9);
  EXPECT_TRUE(std::isinf(triangleAspectRatio(a, b, Eigen::Vector3d(2, 0, 0))));
  EXPECT_EQ(triangleMinAngleDeg(a, b, Eigen::Vector3d(2, 0, 0)), 0);
}

TEST(MeshQualityTest, ClosedCube) {
  const Mesh cube = subdividedCube(4, 1);
  const MeshQuality q = measureMeshQuality(cube.vertices, cube.triangles);
  EXPECT_EQ(q.vertex_count, 6 * 16 + 2);
  EXPECT_EQ(q.triangle_count, 6 * 32);
  EXPECT_EQ(euler(q), 2);
  EXPECT_NEAR(q.min_angle_deg, 45, 1e-9);
  EXPECT_NEAR(q.max_aspect_ratio, std::sqrt(3.0), 1e-9);
  EXPECT_NEAR(q.min_area_m2, 1.0 / 32, 1e-12);
  EXPECT_NEAR(q.max_area_m2, 1.0 / 32, 1e-12);
  EXPECT_EQ(q.degenerate_triangles, 0);
  EXPECT_EQ(q.non_manifold_edges, 0);
  EXPECT_EQ(q.non_manifold_vertices, 0);
  EXPECT_EQ(q.boundary_loops, 0);
  EXPECT_EQ(q.connected_components, 1);
  EXPECT_TRUE(q.consistently_oriented);
  EXPECT_NEAR(enclosedVolume(cube.vertices, cube.triangles), 1, 1e-12);

  // Normals point outward: at the cube's centre of face x = 1, +x.
  const Vertices normals = vertexNormals(cube.vertices, cube.triangles);
  for (int v = 0; v < cube.vertices.rows(); ++v) {
    const Eigen::Vector3d p = cube.vertices.row(v);
    EXPECT_GT(normals.row(v).dot(p - Eigen::Vector3d::Constant(0.5)), 0) << v;
    EXPECT_NEAR(normals.row(v).norm(), 1, 1e-12);
  }
}

TEST(MeshQualityTest, DetectsDefects) {
  const Mesh cube = subdividedCube(3, 1);
  // Open top: one boundary loop; its capped volume is still the cube's.
  const Mesh open = subdividedCube(3, 1, true);
  MeshQuality q = measureMeshQuality(open.vertices, open.triangles);
  EXPECT_EQ(q.boundary_loops, 1);
  EXPECT_TRUE(q.consistently_oriented);
  EXPECT_EQ(euler(q), 1);
  EXPECT_NEAR(enclosedVolume(open.vertices, open.triangles), 1, 1e-12);

  // A flipped triangle.
  Triangles flipped = cube.triangles;
  std::swap(flipped(5, 1), flipped(5, 2));
  q = measureMeshQuality(cube.vertices, flipped);
  EXPECT_FALSE(q.consistently_oriented);
  EXPECT_EQ(q.non_manifold_edges, 0);

  // All flipped: consistent, negative volume.
  Triangles inside_out = cube.triangles;
  inside_out.col(1).swap(inside_out.col(2));
  EXPECT_TRUE(measureMeshQuality(cube.vertices, inside_out).consistently_oriented);
  EXPECT_NEAR(enclosedVolume(cube.vertices, inside_out), -1, 1e-12);

  // A fin: a third triangle on an edge.
  Vertices with_apex(cube.vertices.rows() + 1, 3);
  with_apex << cube.vertices, Eigen::RowVector3d(0.5, 0.5, 0.5);
  Triangles fin(cube.triangles.rows() + 1, 3);
  fin << cube.triangles, Eigen::RowVector3i(cube.triangles(0, 0), cube.triangles(0, 1),
                                            static_cast<int>(cube.vertices.rows()));
  q = measureMeshQuality(with_apex, fin);
  EXPECT_EQ(q.non_manifold_edges, 1);
  EXPECT_FALSE(q.consistently_oriented);

  // Two cubes touching at a corner: two components would be one through a shared
  // vertex, which is a non-manifold vertex.
  Vertices two(2 * cube.vertices.rows(), 3);
  two << cube.vertices, (cube.vertices.rowwise() + Eigen::RowVector3d(3, 0, 0));
  Triangles two_t(2 * cube.triangles.rows(), 3);
  two_t << cube.triangles, (cube.triangles.array() + static_cast<int>(cube.vertices.rows()));
  q = measureMeshQuality(two, two_t);
  EXPECT_EQ(q.connected_components, 2);
  EXPECT_EQ(q.non_manifold_vertices, 0);
  Triangles touching = two_t;
  // Re-index the second cube's vertex at (3, 0, 0) to the first cube's (1, 0, 0): the
  // geometry is off, the topology is a bow-tie vertex.
  int first = -1, second = -1;
  for (int v = 0; v < cube.vertices.rows(); ++v) {
    if ((cube.vertices.row(v) - Eigen::RowVector3d(1, 0, 0)).norm() < 1e-12) first = v;
    if ((cube.vertices.row(v) - Eigen::RowVector3d(0, 0, 0)).norm() < 1e-12) {
      second = v + static_cast<int>(cube.vertices.rows());
    }
  }
  ASSERT_GE(first, 0);
  ASSERT_GE(second, 0);
  for (int i = 0; i < touching.size(); ++i) {
    if (touching.data()[i] == second) touching.data()[i] = first;
  }
  q = measureMeshQuality(two, touching);
  EXPECT_EQ(q.connected_components, 1);
  EXPECT_EQ(q.non_manifold_vertices, 1);

  // Degenerate: a repeated corner and a zero-area triangle.
  Triangles degenerate = cube.triangles;
  degenerate(0, 2) = degenerate(0, 1);
  EXPECT_EQ(measureMeshQuality(cube.vertices, degenerate).degenerate_triangles, 1);
  Vertices collinear = cube.vertices;
  collinear.row(cube.triangles(7, 2)) =
      0.5 * (collinear.row(cube.triangles(7, 0)) + collinear.row(cube.triangles(7, 1)));
  EXPECT_GE(measureMeshQuality(collinear, cube.triangles).degenerate_triangles, 1);

  Triangles bad_index = cube.triangles;
  bad_index(0, 0) = 1000;
  EXPECT_THROW(measureMeshQuality(cube.vertices, bad_index), Error);
}

TEST(MeshQualityTest, SurfaceDistanceMatchesBruteForce) {
  const Mesh cube = subdividedCube(5, 1);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> coordinate(-0.5, 1.5);
  Vertices points(300, 3);
  for (int i = 0; i < points.size(); ++i) points.data()[i] = coordinate(rng);
  const std::vector<double> d = distanceToSurface(points, cube.vertices, cube.triangles);
  for (int i = 0; i < points.rows(); ++i) {
    double brute = std::numeric_limits<double>::infinity();
    for (int t = 0; t < cube.triangles.rows(); ++t) {
      brute = std::min(brute, pointTriangleDistanceSquared(
                                  points.row(i), cube.vertices.row(cube.triangles(t, 0)),
                                  cube.vertices.row(cube.triangles(t, 1)),
                                  cube.vertices.row(cube.triangles(t, 2))));
    }
    EXPECT_NEAR(d[i], std::sqrt(brute), 1e-12) << i;
    // The cube's surface distance in closed form.
    const Eigen::Vector3d p = points.row(i);
    const Eigen::Vector3d outside = (p.cwiseMax(0).cwiseMin(1) - p);
    const double inside = std::min({p.x(), p.y(), p.z(), 1 - p.x(), 1 - p.y(), 1 - p.z()});
    const double exact = outside.norm() > 0 ? outside.norm() : inside;
    EXPECT_NEAR(d[i], exact, 1e-12) << i;
  }
}

// --- Options and serialisation (no data needed).

TEST(TrackingTopologyTest, OptionsCheck) {
  TrackingTopologyOptions options;
  EXPECT_NO_THROW(options.Check());
  for (const auto& change : std::vector<std::function<void(TrackingTopologyOptions&)>>{
           [](auto& o) { o.target_vertices = 3; },
           [](auto& o) { o.max_error = 0; },
           [](auto& o) { o.max_error = 2; },
           [](auto& o) { o.min_angle_deg = -1; },
           [](auto& o) { o.min_angle_deg = 40; },
           [](auto& o) { o.max_aspect = 1; },
           [](auto& o) { o.example_min_angle_deg = 35; },
           [](auto& o) { o.example_max_aspect = std::nan(""); },
           [](auto& o) { o.max_repair_deviation_m = 0; },
       }) {
    TrackingTopologyOptions bad;
    change(bad);
    EXPECT_THROW(bad.Check(), Error);
  }
}

TrackingTopology smallTopology() {
  TrackingTopology topology;
  topology.full_vertex_count = 10;
  topology.full_vertex = {0, 2, 3, 7, 9};
  topology.triangles.resize(4, 3);
  topology.triangles << 0, 1, 2, 0, 2, 3, 0, 3, 4, 1, 4, 3;
  return topology;
}

TEST(TrackingTopologyTest, SelectPicksRows) {
  const TrackingTopology topology = smallTopology();
  Vertices full(12, 3);  // more rows than the topology's full mesh: allowed
  for (int i = 0; i < full.rows(); ++i) full.row(i) << i, 10 * i, 100 * i;
  const Vertices selected = topology.select(full);
  ASSERT_EQ(selected.rows(), 5);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(selected.row(i), full.row(topology.full_vertex[i]));
  Vertices out;
  topology.select(full, out);
  const double* data = out.data();
  full *= 2;
  topology.select(full, out);
  EXPECT_EQ(out.data(), data);  // no reallocation once sized
  EXPECT_EQ(out.row(4), full.row(9));
  EXPECT_THROW(topology.select(Vertices::Zero(9, 3)), Error);
}

TEST(TrackingTopologyTest, WriteReadRoundTrip) {
  const TrackingTopology topology = smallTopology();
  std::stringstream stream;
  writeTopology(stream, topology);
  writeTopology(stream, topology);
  stream << "tail";
  EXPECT_EQ(readTopology(stream, "a.model"), topology);
  EXPECT_EQ(readTopology(stream, "a.model"), topology);  // consumed exactly one
  std::string tail;
  stream >> tail;
  EXPECT_EQ(tail, "tail");
}

// Expects readTopology of `bytes` to throw an embody::Error naming the file and saying
// `words` (when given).
void expectReadError(const std::string& bytes, const std::string& words = "") {
  std::istringstream in(bytes);
  try {
    readTopology(in, "body.model");
    ADD_FAILURE() << "no error for " << bytes.size() << " bytes";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("body.model"), std::string::npos) << e.what();
    if (!words.empty()) {
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    }
  }
}

TEST(TrackingTopologyTest, ReadRejectsTruncatedAndWrongStreams) {
  std::stringstream stream;
  writeTopology(stream, smallTopology());
  const std::string bytes = stream.str();
  ASSERT_EQ(bytes.size(), 8 + 4 * 4 + 4 * 5 + 4 * 12u);
  for (size_t length : {size_t{0}, size_t{3}, size_t{8}, size_t{11}, size_t{20}, size_t{30},
                        bytes.size() / 2, bytes.size() - 1}) {
    expectReadError(bytes.substr(0, length), "truncated");
  }
  std::string version = bytes;
  version[8] = 2;  // version 2
  expectReadError(version, "version 2");
  std::string magic = bytes;
  magic[0] = 'X';
  expectReadError(magic, "magic");
  std::string corner = bytes;
  corner[bytes.size() - 4] = 5;  // a corner index past the 5 vertices
  expectReadError(corner, "triangle corner");
  std::string order = bytes;
  order[8 + 16 + 4] = 0;  // full_vertex {0, 0, ...}: not increasing
  expectReadError(order, "increasing");
}

// --- Decimating a synthetic mesh.

TEST(TrackingTopologyTest, SubdividedCubeDecimatesSensibly) {
  const Mesh cube = subdividedCube(12, 0.5);  // 866 vertices, a 0.5 m box
  TrackingTopologyOptions options;
  options.target_vertices = 150;
  const TrackingTopology topology = buildTrackingTopology(cube.vertices, cube.triangles, options);
  EXPECT_EQ(topology.full_vertex_count, cube.vertices.rows());
  EXPECT_NEAR(topology.vertexCount(), 150, 0.05 * 150);
  const Vertices v = topology.select(cube.vertices);
  const MeshQuality q = measureMeshQuality(v, topology.triangles);
  EXPECT_EQ(q.vertex_count, topology.vertexCount());
  EXPECT_EQ(q.connected_components, 1);
  EXPECT_EQ(q.boundary_loops, 0);
  EXPECT_EQ(euler(q), 2);
  EXPECT_EQ(q.non_manifold_edges, 0);
  EXPECT_EQ(q.non_manifold_vertices, 0);
  EXPECT_TRUE(q.consistently_oriented);
  EXPECT_EQ(q.degenerate_triangles, 0);
  EXPECT_GE(q.min_angle_deg, options.min_angle_deg);
  EXPECT_LE(q.max_aspect_ratio, options.max_aspect);
  // Flat faces, sharp edges: the box keeps its shape and volume.
  EXPECT_NEAR(enclosedVolume(v, topology.triangles), 0.125, 0.125 * 0.01);
  const std::vector<double> d = distanceToSurface(cube.vertices, v, topology.triangles);
  EXPECT_LT(*std::max_element(d.begin(), d.end()), 0.005);
  // All eight corners are kept.
  for (int i = 0; i < cube.vertices.rows(); ++i) {
    const Eigen::Vector3d p = cube.vertices.row(i) / 0.5;
    const bool corner = (p.array() * (1 - p.array())).abs().maxCoeff() < 1e-9;
    if (corner) {
      EXPECT_TRUE(std::binary_search(topology.full_vertex.begin(), topology.full_vertex.end(), i))
          << "corner " << i;
    }
  }
}

TEST(TrackingTopologyTest, OpenBoxKeepsItsBoundary) {
  const Mesh box = subdividedCube(12, 0.5, true);
  const MeshQuality full_quality = measureMeshQuality(box.vertices, box.triangles);
  for (const bool lock : {false, true}) {
    TrackingTopologyOptions options;
    options.target_vertices = 150;
    options.lock_border = lock;
    const TrackingTopology topology = buildTrackingTopology(box.vertices, box.triangles, options);
    const Vertices v = topology.select(box.vertices);
    const MeshQuality q = measureMeshQuality(v, topology.triangles);
    EXPECT_NEAR(topology.vertexCount(), 150, 0.05 * 150) << lock;
    EXPECT_EQ(q.boundary_loops, 1) << lock;
    EXPECT_EQ(euler(q), euler(full_quality)) << lock;
    EXPECT_TRUE(q.consistently_oriented) << lock;
    EXPECT_EQ(q.non_manifold_vertices, 0) << lock;
    EXPECT_GE(q.min_angle_deg, options.min_angle_deg) << lock;
    EXPECT_LE(q.max_aspect_ratio, options.max_aspect) << lock;
    // The rim stays at y = 0.5; locked, every rim vertex stays.
    int rim = 0, kept = 0;
    for (int i = 0; i < box.vertices.rows(); ++i) {
      if (std::abs(box.vertices(i, 1) - 0.5) > 1e-12) continue;
      ++rim;
      kept += std::binary_search(topology.full_vertex.begin(), topology.full_vertex.end(), i);
    }
    if (lock) {
      EXPECT_EQ(kept, rim);
    }
    EXPECT_GE(kept, 4) << lock;
    EXPECT_NEAR(enclosedVolume(v, topology.triangles), 0.125, 0.125 * 0.01) << lock;
  }
}

TEST(TrackingTopologyTest, RejectsBadInput) {
  const Mesh cube = subdividedCube(4, 1);
  Triangles bad = cube.triangles;
  bad(0, 0) = -1;
  EXPECT_THROW(buildTrackingTopology(cube.vertices, bad), Error);
  Triangles fin(cube.triangles.rows() + 1, 3);
  fin << cube.triangles, cube.triangles.row(0);
  EXPECT_THROW(buildTrackingTopology(cube.vertices, fin), Error);  // not a manifold
  TrackingTopologyOptions options;
  options.min_angle_deg = 45;
  EXPECT_THROW(buildTrackingTopology(cube.vertices, cube.triangles, options), Error);
  EXPECT_THROW(buildTrackingTopology(cube.vertices, cube.triangles,
                                     std::vector<Vertices>{Vertices::Zero(3, 3)}),
               Error);
}

}  // namespace
}  // namespace embody
