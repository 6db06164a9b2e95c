#include "model/measure.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <unordered_map>

#include "model/error.h"

namespace embody {
namespace {

using Point2 = Eigen::Vector2d;
using Loop = std::vector<Point2>;

uint64_t directedKey(int a, int b) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
}
uint64_t undirectedKey(int a, int b) { return a < b ? directedKey(a, b) : directedKey(b, a); }

void checkIndices(const Vertices& vertices, const Triangles& triangles, const char* what) {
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

double signedArea(const Loop& loop) {
  double twice = 0;
  for (size_t i = 0, n = loop.size(); i < n; ++i) {
    const Point2& a = loop[i];
    const Point2& b = loop[(i + 1) % n];
    twice += a.x() * b.y() - b.x() * a.y();
  }
  return 0.5 * twice;
}

// Area centroid of a loop, or the mean of its points for a degenerate one.
Point2 loopCentroid(const Loop& loop) {
  Point2 mean = Point2::Zero();
  for (const Point2& p : loop) mean += p;
  mean /= static_cast<double>(std::max<size_t>(1, loop.size()));
  double twice_area = 0;
  Point2 sum = Point2::Zero();
  for (size_t i = 0, n = loop.size(); i < n; ++i) {
    const Point2 a = loop[i] - mean, b = loop[(i + 1) % n] - mean;
    const double cross = a.x() * b.y() - b.x() * a.y();
    twice_area += cross;
    sum += cross * (a + b);
  }
  if (std::abs(twice_area) < 1e-12) return mean;
  return mean + sum / (3.0 * twice_area);
}

// Even-odd containment of a point in a closed polyline.
bool loopContains(const Loop& loop, const Point2& p) {
  bool inside = false;
  for (size_t i = 0, n = loop.size(), j = n - 1; i < n; j = i++) {
    const Point2& a = loop[i];
    const Point2& b = loop[j];
    if ((a.y() > p.y()) != (b.y() > p.y())) {
      const double x = a.x() + (p.y() - a.y()) / (b.y() - a.y()) * (b.x() - a.x());
      if (p.x() < x) inside = !inside;
    }
  }
  return inside;
}

// ---- The skeleton chains that tell the torso, legs and arms apart -------------------

enum Part { kTorso, kLegLeft, kLegRight, kArmLeft, kArmRight, kPartCount };

struct BodyAxes {
  std::array<std::vector<Eigen::Vector3d>, kPartCount> chains;  // 3-D polylines

  // Points (x, z) where chain `part` crosses the plane y (one per crossing segment).
  std::vector<Point2> crossings(Part part, double y) const {
    std::vector<Point2> points;
    const auto& chain = chains[part];
    for (size_t i = 0; i + 1 < chain.size(); ++i) {
      const Eigen::Vector3d& a = chain[i];
      const Eigen::Vector3d& b = chain[i + 1];
      if ((a.y() <= y) == (b.y() <= y)) continue;
      const double t = (y - a.y()) / (b.y() - a.y());
      const Eigen::Vector3d p = a + t * (b - a);
      points.emplace_back(p.x(), p.z());
    }
    return points;
  }

  // The torso's axis at height y: where the spine chain crosses it, or its nearest end.
  Point2 torsoAxis(double y) const {
    const auto points = crossings(kTorso, y);
    if (!points.empty()) return points.front();
    const auto& chain = chains[kTorso];
    const auto lowest = std::min_element(chain.begin(), chain.end(),
                                         [](const auto& a, const auto& b) { return a.y() < b.y(); });
    const auto highest = std::max_element(chain.begin(), chain.end(),
                                          [](const auto& a, const auto& b) { return a.y() < b.y(); });
    const Eigen::Vector3d& end = y < lowest->y() ? *lowest : *highest;
    return {end.x(), end.z()};
  }

  double distance(Part part, const Eigen::Vector3d& p) const {
    double best = std::numeric_limits<double>::infinity();
    const auto& chain = chains[part];
    for (size_t i = 0; i + 1 < chain.size(); ++i) {
      const Eigen::Vector3d d = chain[i + 1] - chain[i];
      const double len2 = d.squaredNorm();
      const double t = len2 > 0 ? std::clamp((p - chain[i]).dot(d) / len2, 0.0, 1.0) : 0.0;
      best = std::min(best, (chain[i] + t * d - p).norm());
    }
    return best;
  }

  // The part whose chain passes nearest the loop's centroid (in the plane y).
  Part classify(const Loop& loop, double y) const {
    const Point2 c = loopCentroid(loop);
    const Eigen::Vector3d p(c.x(), y, c.y());
    Part best = kTorso;
    double best_distance = std::numeric_limits<double>::infinity();
    for (int part = 0; part < kPartCount; ++part) {
      const double d = distance(static_cast<Part>(part), p);
      if (d < best_distance) {
        best_distance = d;
        best = static_cast<Part>(part);
      }
    }
    return best;
  }
};

int findNode(const Skeleton& skeleton, const std::string& name) {
  for (size_t i = 0; i < skeleton.nodes.size(); ++i) {
    if (skeleton.nodes[i].name == name) return static_cast<int>(i);
  }
  throw Error("measureBody: the skeleton has no node '" + name +
              "' (expected MakeHuman's default rig)");
}

BodyAxes bodyAxes(const Skeleton& skeleton, const Vertices& joint_rest) {
  const auto at = [&](const std::string& name) -> Eigen::Vector3d {
    return joint_rest.row(findNode(skeleton, name)).transpose();
  };
  BodyAxes axes;
  // Spine from between the hip joints up through the head.
  axes.chains[kTorso] = {0.5 * (at("upperleg01.L____head") + at("upperleg01.R____head")),
                         at("spine05____head"), at("spine04____head"), at("spine03____head"),
                         at("spine02____head"), at("spine01____head"), at("neck01____head"),
                         at("head____head")};
  for (const auto& [part, side] : {std::pair{kLegLeft, "L"}, std::pair{kLegRight, "R"}}) {
    const std::string s = side;
    axes.chains[part] = {at("upperleg01." + s + "____head"), at("lowerleg01." + s + "____head"),
                         at("foot." + s + "____head"), at("foot." + s)};
  }
  // From the top of the shoulder (the shoulder bone's head, at the clavicle's outer end)
  // through the shoulder joint, elbow and wrist to the middle fingertip (finger3-3's tail).
  for (const auto& [part, side] : {std::pair{kArmLeft, "L"}, std::pair{kArmRight, "R"}}) {
    const std::string s = side;
    axes.chains[part] = {at("shoulder01." + s + "____head"), at("upperarm01." + s + "____head"),
                         at("lowerarm01." + s + "____head"),
                         at("wrist." + s + "____head"), at("finger3-3." + s)};
  }
  return axes;
}

struct Girth {
  double perimeter = 0;
  bool arm_joined = false;  // the torso's loop also encloses an arm's axis
};

// The loop around the torso's axis (largest if several), else the largest torso loop.
int torsoLoop(const std::vector<Loop>& loops, const std::vector<Part>& parts,
              const Point2& axis) {
  int best = -1;
  double best_area = -1;
  for (size_t i = 0; i < loops.size(); ++i) {
    const double area = std::abs(signedArea(loops[i]));
    if (loopContains(loops[i], axis) && area > best_area) {
      best = static_cast<int>(i);
      best_area = area;
    }
  }
  if (best >= 0) return best;
  for (size_t i = 0; i < loops.size(); ++i) {
    const double area = std::abs(signedArea(loops[i]));
    if (parts[i] == kTorso && area > best_area) {
      best = static_cast<int>(i);
      best_area = area;
    }
  }
  return best;
}

Girth torsoGirth(const Vertices& vertices, const Triangles& triangles, const BodyAxes& axes,
                 double y, const char* what) {
  const auto loops = horizontalSection(vertices, triangles, y);
  std::vector<Part> parts;
  for (const Loop& loop : loops) parts.push_back(axes.classify(loop, y));
  const int torso = torsoLoop(loops, parts, axes.torsoAxis(y));
  if (torso < 0) {
    throw Error(std::string("measureBody: no section of the torso at the ") + what +
                " (y = " + std::to_string(y) + " m); is this a MakeHuman body in its rest pose?");
  }
  Girth girth;
  girth.perimeter = convexHullPerimeter(loops[torso]);
  for (Part arm : {kArmLeft, kArmRight}) {
    for (const Point2& p : axes.crossings(arm, y)) {
      if (!loopContains(loops[torso], p)) continue;
      bool elsewhere = false;  // an arm pressed into the torso still has its own loop
      for (size_t i = 0; i < loops.size(); ++i) {
        if (static_cast<int>(i) != torso && loopContains(loops[i], p)) elsewhere = true;
      }
      if (!elsewhere) girth.arm_joined = true;
    }
  }
  return girth;
}

double hipGirth(const Vertices& vertices, const Triangles& triangles, const BodyAxes& axes,
                double y) {
  const auto loops = horizontalSection(vertices, triangles, y);
  std::vector<Point2> points;
  for (const Loop& loop : loops) {
    const Part part = axes.classify(loop, y);
    if (part == kArmLeft || part == kArmRight) continue;  // the hands hang beside the thighs
    points.insert(points.end(), loop.begin(), loop.end());
  }
  if (points.empty()) {
    throw Error("measureBody: no section of the hips at y = " + std::to_string(y) +
                " m; is this a MakeHuman body in its rest pose?");
  }
  return convexHullPerimeter(points);
}

}  // namespace

HoleCaps capHoles(const Vertices& vertices, const Triangles& triangles) {
  checkIndices(vertices, triangles, "capHoles");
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
  for (size_t k = 0; k < centroids.size(); ++k) caps.vertices.row(static_cast<Eigen::Index>(k)) = centroids[k];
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
    throw Error("closedMeshVolume: empty mesh (" + std::to_string(vertices.rows()) +
                " vertices, " + std::to_string(closed_triangles.rows()) + " triangles)");
  }
  checkIndices(vertices, closed_triangles, "closedMeshVolume");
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
                                                            const Triangles& triangles,
                                                            double y) {
  checkIndices(vertices, triangles, "horizontalSection");
  struct Segment {
    uint64_t from_edge, to_edge;
    Point2 from;
  };
  std::vector<Segment> segments;
  std::unordered_map<uint64_t, int> by_start;  // crossing edge -> segment starting there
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
  for (size_t i = 0; i < hull.size(); ++i) perimeter += (hull[(i + 1) % hull.size()] - hull[i]).norm();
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

BodyMeasurements measureBody(const Vertices& body_vertices, const Triangles& body_triangles,
                             const Skeleton& skeleton, const Vertices& joint_rest) {
  if (body_vertices.rows() == 0 || body_triangles.rows() == 0) {
    throw Error("measureBody: empty mesh (" + std::to_string(body_vertices.rows()) +
                " vertices, " + std::to_string(body_triangles.rows()) + " triangles)");
  }
  if (body_vertices.rows() < kMakehumanBodyVertexCount) {
    throw Error("measureBody: " + std::to_string(body_vertices.rows()) +
                " vertices, a MakeHuman body has " + std::to_string(kMakehumanBodyVertexCount));
  }
  checkIndices(body_vertices, body_triangles, "measureBody");
  if (joint_rest.rows() != static_cast<Eigen::Index>(skeleton.nodes.size())) {
    throw Error("measureBody: joint_rest has " + std::to_string(joint_rest.rows()) +
                " rows, the skeleton " + std::to_string(skeleton.nodes.size()) + " nodes");
  }
  const BodyAxes axes = bodyAxes(skeleton, joint_rest);
  BodyMeasurements m;

  m.height_m = usedHeight(body_vertices, body_triangles);

  const Mesh closed = closeHoles(body_vertices, body_triangles);
  m.volume_m3 = closedMeshVolume(closed.vertices, closed.triangles);
  m.weight_kg = kBodyDensityKgPerM3 * m.volume_m3;

  // Chest at the nipples, moved down while the plane would cut through an armpit.
  const double nipples_y =
      0.5 * (body_vertices(kNippleVertexLeft, 1) + body_vertices(kNippleVertexRight, 1));
  constexpr double kStepM = 0.005;
  constexpr int kMaxSteps = 20;
  Girth chest;
  for (int step = 0; step <= kMaxSteps; ++step) {
    m.chest_level_y_m = nipples_y - step * kStepM;
    chest = torsoGirth(body_vertices, body_triangles, axes, m.chest_level_y_m, "nipples");
    if (!chest.arm_joined) break;
  }
  m.chest_girth_m = chest.perimeter;

  m.waist_level_y_m = body_vertices(kNavelVertex, 1);
  m.waist_girth_m =
      torsoGirth(body_vertices, body_triangles, axes, m.waist_level_y_m, "navel").perimeter;

  // Buttocks: the most posterior point between the knees and the navel, no farther from
  // the midline than the hip joints (which keeps the hands out of the search).
  const Eigen::Vector3d hip_l = axes.chains[kLegLeft][0], hip_r = axes.chains[kLegRight][0];
  const double mid_x = 0.5 * (hip_l.x() + hip_r.x());
  const double half_width = 0.5 * std::abs(hip_l.x() - hip_r.x());
  const double knee_y = 0.5 * (axes.chains[kLegLeft][1].y() + axes.chains[kLegRight][1].y());
  double back_z = std::numeric_limits<double>::infinity();
  m.hip_level_y_m = 0.5 * (hip_l.y() + hip_r.y());
  for (Eigen::Index i = 0; i < body_triangles.size(); ++i) {
    const int v = body_triangles.data()[i];
    const double y = body_vertices(v, 1);
    if (y < knee_y || y > m.waist_level_y_m) continue;
    if (std::abs(body_vertices(v, 0) - mid_x) > half_width) continue;
    if (body_vertices(v, 2) < back_z) {
      back_z = body_vertices(v, 2);
      m.hip_level_y_m = y;
    }
  }
  m.hip_girth_m = hipGirth(body_vertices, body_triangles, axes, m.hip_level_y_m);
  return m;
}

}  // namespace embody
