#include "body/measure.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "body/body.h"
#include "body/paths.h"
#include "core/error.h"
#include "tests/support/test_data.h"

namespace embody {
namespace {

// ---- Analytic meshes -----------------------------------------------------------------

// Axis-aligned box [lo, hi], 12 outward triangles.
Mesh box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  Mesh m;
  m.vertices.resize(8, 3);
  for (int i = 0; i < 8; ++i) {
    m.vertices.row(i) << (i & 1 ? hi.x() : lo.x()), (i & 2 ? hi.y() : lo.y()),
        (i & 4 ? hi.z() : lo.z());
  }
  // Faces as quads (outward, counter-clockwise seen from outside), split 0-1-2, 0-2-3.
  const int quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5},   // -x, +x
                           {0, 1, 5, 4}, {2, 6, 7, 3},   // -y, +y
                           {0, 2, 3, 1}, {4, 5, 7, 6}};  // -z, +z
  m.triangles.resize(12, 3);
  for (int f = 0; f < 6; ++f) {
    m.triangles.row(2 * f) << quads[f][0], quads[f][1], quads[f][2];
    m.triangles.row(2 * f + 1) << quads[f][0], quads[f][2], quads[f][3];
  }
  return m;
}

// Icosphere of radius r: an icosahedron subdivided `levels` times, projected on the sphere.
Mesh icosphere(double r, int levels) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                    {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                    {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                    {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                    {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                    {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (auto& p : v) p.normalize();
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    const auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      const auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return mid[key] = static_cast<int>(v.size()) - 1;
    };
    std::vector<Eigen::Vector3i> g;
    for (const auto& tri : f) {
      const int a = midpoint(tri[0], tri[1]), b = midpoint(tri[1], tri[2]),
                c = midpoint(tri[2], tri[0]);
      g.insert(g.end(), {{tri[0], a, c}, {tri[1], b, a}, {tri[2], c, b}, {a, b, c}});
    }
    f = std::move(g);
  }
  Mesh m;
  m.vertices.resize(static_cast<Eigen::Index>(v.size()), 3);
  for (size_t i = 0; i < v.size(); ++i)
    m.vertices.row(static_cast<Eigen::Index>(i)) = r * v[i].transpose();
  m.triangles.resize(static_cast<Eigen::Index>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i)
    m.triangles.row(static_cast<Eigen::Index>(i)) = f[i].transpose();
  return m;
}

// Closed cylinder about the y axis, radius r, from y0 to y1, `sides` sides, `rings` + 1
// rings of vertices (at y0 + k (y1 - y0) / rings) and a centre vertex on each cap.
Mesh cylinder(double r, double y0, double y1, int sides, int rings) {
  Mesh m;
  m.vertices.resize(sides * (rings + 1) + 2, 3);
  for (int k = 0; k <= rings; ++k) {
    for (int i = 0; i < sides; ++i) {
      const double a = 2 * M_PI * i / sides;
      m.vertices.row(k * sides + i) << r * std::cos(a), y0 + (y1 - y0) * k / rings, r * std::sin(a);
    }
  }
  const int bottom = sides * (rings + 1), top = bottom + 1;
  m.vertices.row(bottom) << 0, y0, 0;
  m.vertices.row(top) << 0, y1, 0;
  std::vector<Eigen::Vector3i> f;
  const auto id = [&](int k, int i) { return k * sides + (i % sides); };
  // Angle a runs from +x towards +z: seen from outside (+x), +z is to the left, y up.
  for (int k = 0; k < rings; ++k) {
    for (int i = 0; i < sides; ++i) {
      f.push_back({id(k, i), id(k + 1, i), id(k + 1, i + 1)});
      f.push_back({id(k, i), id(k + 1, i + 1), id(k, i + 1)});
    }
  }
  for (int i = 0; i < sides; ++i) {
    f.push_back({bottom, id(0, i), id(0, i + 1)});
    f.push_back({top, id(rings, i + 1), id(rings, i)});
  }
  m.triangles.resize(static_cast<Eigen::Index>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i)
    m.triangles.row(static_cast<Eigen::Index>(i)) = f[i].transpose();
  return m;
}

Triangles withoutRows(const Triangles& t, int first, int count) {
  Triangles out(t.rows() - count, 3);
  out << t.topRows(first), t.bottomRows(t.rows() - first - count);
  return out;
}

double loopArea(const std::vector<Eigen::Vector2d>& loop) {
  double twice = 0;
  for (size_t i = 0; i < loop.size(); ++i) {
    const auto& a = loop[i];
    const auto& b = loop[(i + 1) % loop.size()];
    twice += a.x() * b.y() - b.x() * a.y();
  }
  return twice / 2;
}

TEST(MeasureGeometryTest, BoxVolumeIsExactEvenFarFromTheOrigin) {
  const Mesh b = box({-0.1, 0.2, 0.3}, {0.4, 1.0, 0.55});
  EXPECT_NEAR(closedMeshVolume(b.vertices, b.triangles), 0.5 * 0.8 * 0.25, 1e-14);
  Mesh far = b;
  far.vertices.rowwise() += Eigen::RowVector3d(1e4, -2e4, 3e4);
  EXPECT_NEAR(closedMeshVolume(far.vertices, far.triangles), 0.1, 1e-9);
  // Inward-facing triangles give the negative volume.
  Triangles flipped = b.triangles;
  flipped.col(1).swap(flipped.col(2));
  EXPECT_NEAR(closedMeshVolume(b.vertices, flipped), -0.1, 1e-14);
}

TEST(MeasureGeometryTest, SphereVolumeConvergesToTheClosedForm) {
  const double r = 0.3, exact = 4.0 / 3.0 * M_PI * r * r * r;
  double previous_error = 1;
  for (int levels = 2; levels <= 5; ++levels) {
    const Mesh s = icosphere(r, levels);
    const double v = closedMeshVolume(s.vertices, s.triangles);
    const double error = (exact - v) / exact;
    EXPECT_GT(error, 0) << "an inscribed polyhedron is smaller than its sphere";
    EXPECT_LT(error, previous_error / 3) << levels << " subdivisions";
    previous_error = error;
  }
  EXPECT_LT(previous_error, 1e-3);  // 20480 triangles
}

TEST(MeasureGeometryTest, CylinderSectionPerimeterIsTheCircumference) {
  const double r = 0.15;
  const Mesh c = cylinder(r, -0.5, 0.7, 256, 6);
  EXPECT_NEAR(closedMeshVolume(c.vertices, c.triangles), M_PI * r * r * 1.2,
              2e-3 * M_PI * r * r * 1.2);
  // Between rings, and exactly at a ring's height (vertices on the plane).
  const double ring_y = -0.5 + (0.7 - -0.5) * 2 / 6;          // as cylinder() computes ring 2
  const double polygon = 2 * 256 * r * std::sin(M_PI / 256);  // the hull: a regular 256-gon
  for (const double y : {0.123, 0.3, ring_y}) {
    const auto loops = horizontalSection(c.vertices, c.triangles, y);
    ASSERT_EQ(loops.size(), 1u) << "y = " << y;
    // One point per crossed edge: each side's vertical edge (on the circle) and diagonal
    // (on a chord; on a ring the two coincide).
    EXPECT_EQ(loops[0].size(), 512u);
    for (const auto& p : loops[0]) {
      EXPECT_LE(p.norm(), r + 1e-12);
      EXPECT_GE(p.norm(), r * std::cos(M_PI / 256) - 1e-12);
    }
    EXPECT_GT(loopArea(loops[0]), 0) << "outer boundaries run counter-clockwise in (x, z)";
    EXPECT_NEAR(convexHullPerimeter(loops[0]), polygon, 1e-12);
    EXPECT_NEAR(convexHullPerimeter(loops[0]), 2 * M_PI * r, 0.005 * 2 * M_PI * r);
  }
  EXPECT_TRUE(horizontalSection(c.vertices, c.triangles, 0.8).empty());
  EXPECT_TRUE(horizontalSection(c.vertices, c.triangles, -0.6).empty());
}

TEST(MeasureGeometryTest, SectionsOfSeparateBodiesAreSeparateLoops) {
  const Mesh a = box({0, 0, 0}, {1, 1, 1}), b = box({2, 0, 0}, {3, 2, 0.5});
  Mesh both;
  both.vertices.resize(16, 3);
  both.vertices << a.vertices, b.vertices;
  both.triangles.resize(24, 3);
  both.triangles << a.triangles, (b.triangles.array() + 8).matrix();
  const auto loops = horizontalSection(both.vertices, both.triangles, 0.5);
  ASSERT_EQ(loops.size(), 2u);
  std::vector<double> perimeters;
  for (const auto& loop : loops) perimeters.push_back(convexHullPerimeter(loop));
  std::sort(perimeters.begin(), perimeters.end());
  EXPECT_NEAR(perimeters[0], 3.0, 1e-12);
  EXPECT_NEAR(perimeters[1], 4.0, 1e-12);
  EXPECT_EQ(horizontalSection(both.vertices, both.triangles, 1.5).size(), 1u);
}

TEST(MeasureGeometryTest, ConvexHullPerimeterBridgesConcavities) {
  // A square with a notch, interior points, duplicates and collinear points.
  const std::vector<Eigen::Vector2d> points = {{0, 0}, {0.5, 0},   {1, 0}, {1, 1},  {0.5, 0.2},
                                               {0, 1}, {0.3, 0.4}, {1, 1}, {0, 0.5}};
  EXPECT_NEAR(convexHullPerimeter(points), 4.0, 1e-12);
  EXPECT_EQ(convexHullPerimeter({}), 0.0);
  EXPECT_EQ(convexHullPerimeter({{1, 2}}), 0.0);
  EXPECT_EQ(convexHullPerimeter({{1, 2}, {1, 2}}), 0.0);
  EXPECT_NEAR(convexHullPerimeter({{0, 0}, {3, 4}}), 10.0, 1e-12);
  EXPECT_NEAR(convexHullPerimeter({{0, 0}, {1, 1}, {2, 2}}), 4 * std::sqrt(2.0), 1e-12);
}

TEST(MeasureGeometryTest, CappingAnOpenBoxGivesBackItsVolume) {
  const Mesh b = box({-0.2, -0.1, 0.0}, {0.3, 0.5, 0.4});
  const double volume = 0.5 * 0.6 * 0.4;
  EXPECT_TRUE(capHoles(b.vertices, b.triangles).triangles.rows() == 0);
  for (int face = 0; face < 6; ++face) {
    const Triangles open = withoutRows(b.triangles, 2 * face, 2);
    EXPECT_THROW(closedMeshVolume(b.vertices, open), Error);
    const HoleCaps caps = capHoles(b.vertices, open);
    ASSERT_EQ(caps.vertices.rows(), 1) << "face " << face;
    ASSERT_EQ(caps.triangles.rows(), 4) << "face " << face;
    const Mesh closed = closeHoles(b.vertices, open);
    EXPECT_EQ(closed.vertices.rows(), 9);
    EXPECT_EQ(closed.triangles.rows(), 14);
    EXPECT_NEAR(closedMeshVolume(closed.vertices, closed.triangles), volume, 1e-14)
        << "face " << face;
  }
  // Two holes in a cylinder (both end caps removed): two fans to the centres.
  const Mesh c = cylinder(0.1, 0, 1, 64, 3);
  const Triangles tube = c.triangles.topRows(64 * 3 * 2);
  const HoleCaps caps = capHoles(c.vertices, tube);
  EXPECT_EQ(caps.vertices.rows(), 2);
  EXPECT_EQ(caps.triangles.rows(), 128);
  const Mesh closed = closeHoles(c.vertices, tube);
  EXPECT_NEAR(closedMeshVolume(closed.vertices, closed.triangles),
              closedMeshVolume(c.vertices, c.triangles), 1e-12);
}

TEST(MeasureGeometryTest, EnclosedVolumeRejectsOpenAndBrokenMeshes) {
  const Mesh b = box({0, 0, 0}, {1, 1, 1});
  const Triangles open = withoutRows(b.triangles, 0, 1);
  try {
    closedMeshVolume(b.vertices, open);
    FAIL() << "an open box has no volume";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not closed"), std::string::npos) << e.what();
  }
  Triangles one_flipped = b.triangles;
  std::swap(one_flipped(3, 1), one_flipped(3, 2));
  EXPECT_THROW(closedMeshVolume(b.vertices, one_flipped), Error);
  Triangles doubled(24, 3);
  doubled << b.triangles, b.triangles;
  EXPECT_THROW(closedMeshVolume(b.vertices, doubled), Error);
}

TEST(MeasureGeometryTest, BadInputThrowsWithAClearMessage) {
  const Mesh b = box({0, 0, 0}, {1, 1, 1});
  const auto message = [](auto&& call) -> std::string {
    try {
      call();
    } catch (const Error& e) {
      return e.what();
    }
    return "(no exception)";
  };
  EXPECT_NE(message([&] { closedMeshVolume(Vertices(0, 3), Triangles(0, 3)); }).find("empty"),
            std::string::npos);
  EXPECT_NE(message([&] { closedMeshVolume(b.vertices, Triangles(0, 3)); }).find("empty"),
            std::string::npos);
  Triangles bad = b.triangles;
  bad(5, 2) = 8;
  for (const std::string& m : {message([&] { closedMeshVolume(b.vertices, bad); }),
                               message([&] { capHoles(b.vertices, bad); }),
                               message([&] { horizontalSection(b.vertices, bad, 0.5); })}) {
    EXPECT_NE(m.find("triangle 5 uses vertex 8, outside the 8 vertices"), std::string::npos) << m;
  }
  bad(5, 2) = -1;
  EXPECT_THROW(closedMeshVolume(b.vertices, bad), Error);
  Triangles degenerate = b.triangles;
  degenerate(0, 1) = degenerate(0, 0);
  EXPECT_THROW(closedMeshVolume(b.vertices, degenerate), Error);
}

// ---- MakeHuman bodies ------------------------------------------------------------

class MeasureBodyTest : public ::testing::Test {
 protected:
  static const MakehumanData& data() { return testing::makehuman(); }

  struct Body {
    std::string name;
    Vertices vertices;  // the body's 13380 vertices
    Vertices joints;
  };
  static Body body(const std::string& name, const ShapeParameters& shape) {
    const ShapedBody shaped = shapeBody(data(), shape);
    return {name, shaped.rest_vertices.topRows(data().mesh.body_vertex_count), shaped.joint_rest};
  }
  static ShapeParameters macro(double gender, double weight, double muscle = 0.5,
                               double breast = 0.5) {
    ShapeParameters s;
    s.macro.gender = gender;
    s.macro.weight = weight;
    s.macro.muscle = muscle;
    s.macro.breast_size = breast;
    return s;
  }
  // default, male, female, heavy, thin, and a heavy big-breasted female whose finger tips
  // hang down to the buttocks' level.
  static std::vector<Body> bodies() {
    return {body("default", ShapeParameters()), body("male", macro(1, 0.5)),
            body("female", macro(0, 0.5)),      body("heavy", macro(0.5, 1)),
            body("thin", macro(0.5, 0)),        body("heavy female", macro(0, 1, 0, 1))};
  }
  BodyMeasurements measure(const Body& b) const {
    return measureBody(b.vertices, data().mesh.body_triangles, data().skeleton, b.joints);
  }
  int node(const std::string& name) const {
    for (size_t i = 0; i < data().skeleton.nodes.size(); ++i) {
      if (data().skeleton.nodes[i].name == name) return static_cast<int>(i);
    }
    ADD_FAILURE() << "no node " << name;
    return 0;
  }
};

// ---- Independent computations of the test ----

// Volume by casting rays along +y through a grid of (x, z) points `pitch` apart and summing,
// on every ray, +y where it leaves the surface and -y where it enters it (the integral of
// the winding number, like the divergence theorem, but by rasterising the triangles).
double rayCastVolume(const Vertices& v, const Triangles& f, double pitch) {
  const Eigen::RowVector3d lo = v.colwise().minCoeff();
  // Irrational offsets keep the grid off vertices and shared edges.
  const double x0 = lo.x() - pitch * (1 - 0.6180339887), z0 = lo.z() - pitch * (1 - 0.4142135623);
  double sum = 0;
  for (int t = 0; t < f.rows(); ++t) {
    const Eigen::Vector3d a = v.row(f(t, 0)), b = v.row(f(t, 1)), c = v.row(f(t, 2));
    const double ny = (b - a).cross(c - a).y();  // the normal's y, x2 area of the projection
    if (ny == 0) continue;
    const double sign = ny > 0 ? 1.0 : -1.0;
    const int i0 = static_cast<int>(std::ceil((std::min({a.x(), b.x(), c.x()}) - x0) / pitch));
    const int i1 = static_cast<int>(std::floor((std::max({a.x(), b.x(), c.x()}) - x0) / pitch));
    const int j0 = static_cast<int>(std::ceil((std::min({a.z(), b.z(), c.z()}) - z0) / pitch));
    const int j1 = static_cast<int>(std::floor((std::max({a.z(), b.z(), c.z()}) - z0) / pitch));
    for (int i = i0; i <= i1; ++i) {
      for (int j = j0; j <= j1; ++j) {
        const double x = x0 + i * pitch, z = z0 + j * pitch;
        // Barycentric coordinates in the (x, z) projection.
        const double d = (b.x() - a.x()) * (c.z() - a.z()) - (c.x() - a.x()) * (b.z() - a.z());
        const double u = ((x - a.x()) * (c.z() - a.z()) - (c.x() - a.x()) * (z - a.z())) / d;
        const double w = ((b.x() - a.x()) * (z - a.z()) - (x - a.x()) * (b.z() - a.z())) / d;
        if (u < 0 || w < 0 || u + w > 1) continue;
        sum += sign * (a.y() + u * (b.y() - a.y()) + w * (c.y() - a.y()));
      }
    }
  }
  return sum * pitch * pitch;
}

// Signed tetrahedra to a far-away apex instead of a central point.
double farApexVolume(const Vertices& v, const Triangles& f) {
  const Eigen::Vector3d apex(7.0, -11.0, 13.0);
  double six = 0;
  for (int t = 0; t < f.rows(); ++t) {
    const Eigen::Vector3d a = v.row(f(t, 0)).transpose() - apex;
    const Eigen::Vector3d b = v.row(f(t, 1)).transpose() - apex;
    const Eigen::Vector3d c = v.row(f(t, 2)).transpose() - apex;
    six += a.cross(b).dot(c);
  }
  return six / 6;
}

// True for triangles of the arms and hands: all three corners skinned more than half to
// the shoulder, arm, wrist, hand and finger bones (the skin weights of the package, which
// measureBody does not see).
std::vector<char> armTriangles(const MakehumanData& data) {
  std::vector<char> arm_node(data.skeleton.nodes.size(), 0);
  for (size_t n = 0; n < data.skeleton.nodes.size(); ++n) {
    const std::string& name = data.skeleton.nodes[n].name;
    for (const char* prefix :
         {"shoulder01", "upperarm", "lowerarm", "wrist", "metacarpal", "finger"}) {
      if (name.rfind(prefix, 0) == 0) arm_node[n] = 1;
    }
  }
  const SkinWeights& skin = data.mesh.skin;
  std::vector<char> arm_vertex(skin.size(), 0);
  for (int v = 0; v < skin.size(); ++v) {
    double w = 0;
    for (int k = skin.offset[v]; k < skin.offset[v + 1]; ++k)
      w += arm_node[skin.node[k]] ? skin.weight[k] : 0;
    arm_vertex[v] = w > 0.5;
  }
  const Triangles& f = data.mesh.body_triangles;
  std::vector<char> arm(f.rows());
  for (int t = 0; t < f.rows(); ++t)
    arm[t] = arm_vertex[f(t, 0)] && arm_vertex[f(t, 1)] && arm_vertex[f(t, 2)];
  return arm;
}

// Points where the plane y = level cuts the edges of the triangles not excluded, triangle
// by triangle (no loops traced).
std::vector<Eigen::Vector2d> sectionPoints(const Vertices& v, const Triangles& f, double level,
                                           const std::vector<char>& exclude) {
  std::vector<Eigen::Vector2d> points;
  for (int t = 0; t < f.rows(); ++t) {
    if (exclude[t]) continue;
    for (int c = 0; c < 3; ++c) {
      const int a = f(t, c), b = f(t, (c + 1) % 3);
      const double ya = v(a, 1) - level, yb = v(b, 1) - level;
      if ((ya < 0) == (yb < 0)) continue;
      const double s = ya / (ya - yb);
      points.emplace_back(v(a, 0) + s * (v(b, 0) - v(a, 0)), v(a, 2) + s * (v(b, 2) - v(a, 2)));
    }
  }
  return points;
}

// Perimeter of the convex hull by Cauchy's formula: the integral over directions u of the
// support function max_p p.u, sampled at `samples` directions.
double cauchyPerimeter(const std::vector<Eigen::Vector2d>& points, int samples = 7200) {
  double sum = 0;
  for (int k = 0; k < samples; ++k) {
    const double phi = 2 * M_PI * (k + 0.5) / samples;
    const Eigen::Vector2d u(std::cos(phi), std::sin(phi));
    double support = -std::numeric_limits<double>::infinity();
    for (const auto& p : points) support = std::max(support, p.dot(u));
    sum += support;
  }
  return sum * 2 * M_PI / samples;
}

double relativeError(double value, double reference) {
  return std::abs(value - reference) / std::abs(reference);
}

TEST_F(MeasureBodyTest, TheMakehumanBodyIsAlreadyClosed) {
  EMBODY_REQUIRE_MAKEHUMAN();
  // The package's body has its eye sockets and mouth modelled through: nothing to cap.
  const HoleCaps caps = capHoles(data().mesh.vertices, data().mesh.body_triangles);
  EXPECT_EQ(caps.triangles.rows(), 0);
  EXPECT_GT(closedMeshVolume(data().mesh.vertices, data().mesh.body_triangles), 0.04);
}

TEST_F(MeasureBodyTest, LandmarkVerticesAreTheNipplesAndTheNavel) {
  EMBODY_REQUIRE_MAKEHUMAN();
  for (const Body& b : bodies()) {
    SCOPED_TRACE(b.name);
    // The rig's breast bones end at the nipples.
    const Eigen::RowVector3d nipple_l = b.joints.row(node("breast.L"));
    const Eigen::RowVector3d nipple_r = b.joints.row(node("breast.R"));
    EXPECT_LT((b.vertices.row(kNippleVertexLeft) - nipple_l).norm(), 1e-9);
    EXPECT_LT((b.vertices.row(kNippleVertexRight) - nipple_r).norm(), 1e-9);
    EXPECT_GT(nipple_l.x(), 0.05);
    // The navel: on the front midline, between the hip joints and the nipples.
    const Eigen::RowVector3d navel = b.vertices.row(kNavelVertex);
    const double hips_y = b.joints(node("upperleg01.L____head"), 1);
    EXPECT_LT(std::abs(navel.x()), 1e-4);
    EXPECT_GT(navel.z(), b.joints(node("spine03____head"), 2) + 0.08);
    const double fraction = (navel.y() - hips_y) / (nipple_l.y() - hips_y);
    EXPECT_GT(fraction, 0.25);
    EXPECT_LT(fraction, 0.65);
  }
}

TEST_F(MeasureBodyTest, MeasurementsMatchAnIndependentComputationWithin1Percent) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const std::vector<char> arm = armTriangles(data());
  const Triangles& f = data().mesh.body_triangles;
  for (const Body& b : bodies()) {
    SCOPED_TRACE(b.name);
    const BodyMeasurements m = measure(b);

    // Height: every body vertex, not only those the triangles use.
    const double height = b.vertices.col(1).maxCoeff() - b.vertices.col(1).minCoeff();
    EXPECT_LT(relativeError(m.height_m, height), 0.01) << m.height_m << " vs " << height;

    // Volume: rays on a 1 mm grid; and tetrahedra to a far apex.
    const double rays = rayCastVolume(b.vertices, f, 0.001);
    EXPECT_LT(relativeError(m.volume_m3, rays), 0.01) << m.volume_m3 << " vs " << rays;
    EXPECT_LT(relativeError(m.volume_m3, farApexVolume(b.vertices, f)), 1e-6);
    EXPECT_NEAR(m.weight_kg, kBodyDensityKgPerM3 * rays, 0.01 * m.weight_kg);

    // Levels from their definitions, found another way.
    const double nipples_y = 0.5 * (b.joints(node("breast.L"), 1) + b.joints(node("breast.R"), 1));
    EXPECT_NEAR(m.chest_level_y_m, nipples_y, 1e-9) << "the nipples are below the armpits";
    EXPECT_NEAR(m.waist_level_y_m, b.vertices(kNavelVertex, 1), 1e-12);
    // Buttocks: the section (1 mm steps, knees to navel) reaching farthest back, within
    // the hip joints' width.
    const double hip_x = b.joints(node("upperleg01.L____head"), 0);
    const double knee_y = b.joints(node("lowerleg01.L____head"), 1);
    double hip_y = 0, back = std::numeric_limits<double>::infinity();
    for (double y = knee_y; y < m.waist_level_y_m; y += 0.001) {
      for (const auto& p : sectionPoints(b.vertices, f, y, arm)) {
        if (std::abs(p.x()) < hip_x && p.y() < back) {
          back = p.y();
          hip_y = y;
        }
      }
    }
    EXPECT_NEAR(m.hip_level_y_m, hip_y, 0.02);

    // Girths: tape around all non-arm triangles' crossings (the package's skin weights
    // tell the arms apart), by Cauchy's formula.
    const double chest = cauchyPerimeter(sectionPoints(b.vertices, f, nipples_y, arm));
    const double waist =
        cauchyPerimeter(sectionPoints(b.vertices, f, b.vertices(kNavelVertex, 1), arm));
    const double hip = cauchyPerimeter(sectionPoints(b.vertices, f, hip_y, arm));
    EXPECT_LT(relativeError(m.chest_girth_m, chest), 0.01) << m.chest_girth_m << " vs " << chest;
    EXPECT_LT(relativeError(m.waist_girth_m, waist), 0.01) << m.waist_girth_m << " vs " << waist;
    EXPECT_LT(relativeError(m.hip_girth_m, hip), 0.01) << m.hip_girth_m << " vs " << hip;
  }
}

TEST_F(MeasureBodyTest, HandsAtTheButtocksLevelAreLeftOut) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Body b = body("heavy female", macro(0, 1, 0, 1));
  const BodyMeasurements m = measure(b);
  const auto loops = horizontalSection(b.vertices, data().mesh.body_triangles, m.hip_level_y_m);
  ASSERT_GT(loops.size(), 1u) << "the finger tips should reach the buttocks' level";
  std::vector<Eigen::Vector2d> all;
  for (const auto& loop : loops) all.insert(all.end(), loop.begin(), loop.end());
  EXPECT_GT(convexHullPerimeter(all), 1.2 * m.hip_girth_m);
}

TEST_F(MeasureBodyTest, ChestPlaneMovesBelowTheArmpits) {
  EMBODY_REQUIRE_MAKEHUMAN();
  for (const Body& b : {body("male", macro(1, 0.5)), body("female", macro(0, 1))}) {
    SCOPED_TRACE(b.name);
    const BodyMeasurements normal = measure(b);
    // Nipples moved up to the shoulder joints: a plane there runs through the arms.
    Body moved = b;
    const double shoulder_y = b.joints(node("upperarm01.L____head"), 1);
    moved.vertices(kNippleVertexLeft, 1) = moved.vertices(kNippleVertexRight, 1) = shoulder_y;
    const BodyMeasurements m = measure(moved);
    EXPECT_LT(m.chest_level_y_m, shoulder_y - 0.03);
    EXPECT_GT(m.chest_level_y_m, normal.chest_level_y_m);
    const auto loops =
        horizontalSection(moved.vertices, data().mesh.body_triangles, m.chest_level_y_m);
    EXPECT_GE(loops.size(), 3u) << "torso and two arms";
    EXPECT_NEAR(m.chest_girth_m, normal.chest_girth_m, 0.1 * normal.chest_girth_m);
  }
}

TEST_F(MeasureBodyTest, MeasurementsArePlausible) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const BodyMeasurements def = measure(body("default", ShapeParameters()));
  EXPECT_NEAR(def.height_m, 1.66, 0.02);
  EXPECT_GT(def.weight_kg, 50);
  EXPECT_LT(def.weight_kg, 80);
  const BodyMeasurements male = measure(body("male", macro(1, 0.5)));
  const BodyMeasurements female = measure(body("female", macro(0, 0.5)));
  EXPECT_GT(male.height_m, female.height_m + 0.05);
  EXPECT_GT(male.weight_kg, female.weight_kg);
  EXPECT_GT(female.hip_girth_m, female.waist_girth_m + 0.1);
  EXPECT_GT(male.chest_girth_m, male.waist_girth_m);
  for (const Body& b : bodies()) {
    SCOPED_TRACE(b.name);
    const BodyMeasurements m = measure(b);
    for (const double girth : {m.chest_girth_m, m.waist_girth_m, m.hip_girth_m}) {
      EXPECT_GT(girth, 0.6);
      EXPECT_LT(girth, 1.4);
    }
    EXPECT_GT(m.hip_girth_m, m.waist_girth_m) << "the hips are wider than the waist";
    EXPECT_GT(m.chest_level_y_m, m.waist_level_y_m + 0.1);
    EXPECT_GT(m.waist_level_y_m, m.hip_level_y_m + 0.05);
    EXPECT_NEAR(m.weight_kg, kBodyDensityKgPerM3 * m.volume_m3, 1e-9);
  }
  double previous = 0;
  for (const double weight : {0.0, 0.25, 0.5, 0.75, 1.0}) {
    const BodyMeasurements m = measure(body("w", macro(0.5, weight)));
    EXPECT_GT(m.weight_kg, previous + 1.0) << "weight macro " << weight;
    previous = m.weight_kg;
  }
  // Tall and short adults stay in the ANSUR-like ranges.
  for (const double height : {0.3, 0.7}) {
    ShapeParameters s = macro(0.5, 0.5);
    s.macro.height = height;
    const BodyMeasurements m = measure(body("h", s));
    EXPECT_GT(m.height_m, 1.45);
    EXPECT_LT(m.height_m, 2.05);
    EXPECT_GT(m.weight_kg, 35);
    EXPECT_LT(m.weight_kg, 110);
  }
}

TEST_F(MeasureBodyTest, BadInputThrows) {
  EMBODY_REQUIRE_MAKEHUMAN();
  const Body b = body("default", ShapeParameters());
  const Triangles& f = data().mesh.body_triangles;
  const auto message = [](auto&& call) -> std::string {
    try {
      call();
    } catch (const Error& e) {
      return e.what();
    }
    return "(no exception)";
  };
  EXPECT_NE(
      message([&] { measureBody(Vertices(0, 3), f, data().skeleton, b.joints); }).find("empty"),
      std::string::npos);
  EXPECT_NE(message([&] {
              measureBody(b.vertices, Triangles(0, 3), data().skeleton, b.joints);
            }).find("empty"),
            std::string::npos);
  Triangles bad = f;
  bad(100, 1) = 13380;
  EXPECT_NE(message([&] {
              measureBody(b.vertices, bad, data().skeleton, b.joints);
            }).find("triangle 100 uses vertex 13380, outside the 13380 vertices"),
            std::string::npos);
  EXPECT_NE(message([&] {
              measureBody(b.vertices.topRows(100), f.topRows(10), data().skeleton, b.joints);
            }).find("a MakeHuman body has 13380"),
            std::string::npos);
  EXPECT_NE(message([&] {
              measureBody(b.vertices, f, data().skeleton, b.joints.topRows(5));
            }).find("joint_rest has 5 rows"),
            std::string::npos);
  // A body with a hole is capped before its volume is taken; a flipped triangle is an error.
  const double volume = measure(b).volume_m3;
  EXPECT_NEAR(measureBody(b.vertices, f.topRows(f.rows() - 1), data().skeleton, b.joints).volume_m3,
              volume, 1e-5 * volume);
  Triangles flipped = f;
  std::swap(flipped(7, 0), flipped(7, 1));
  EXPECT_THROW(measureBody(b.vertices, flipped, data().skeleton, b.joints), Error);
}

}  // namespace
}  // namespace embody
