#include "body/measure.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <unordered_map>

#include "core/error.h"
#include "core/mesh_geometry.h"

namespace embody {
namespace {

using Point2 = Eigen::Vector2d;
using Loop = std::vector<Point2>;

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
    const auto lowest = std::min_element(
        chain.begin(), chain.end(), [](const auto& a, const auto& b) { return a.y() < b.y(); });
    const auto highest = std::max_element(
        chain.begin(), chain.end(), [](const auto& a, const auto& b) { return a.y() < b.y(); });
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
    const Point2 c = polygonCentroid(loop);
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
                         at("spine05____head"),
                         at("spine04____head"),
                         at("spine03____head"),
                         at("spine02____head"),
                         at("spine01____head"),
                         at("neck01____head"),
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
                         at("lowerarm01." + s + "____head"), at("wrist." + s + "____head"),
                         at("finger3-3." + s)};
  }
  return axes;
}

struct Girth {
  double perimeter = 0;
  bool arm_joined = false;  // the torso's loop also encloses an arm's axis
};

// The loop around the torso's axis (largest if several), else the largest torso loop.
int torsoLoop(const std::vector<Loop>& loops, const std::vector<Part>& parts, const Point2& axis) {
  int best = -1;
  double best_area = -1;
  for (size_t i = 0; i < loops.size(); ++i) {
    const double area = std::abs(polygonSignedArea(loops[i]));
    if (polygonContains(loops[i], axis) && area > best_area) {
      best = static_cast<int>(i);
      best_area = area;
    }
  }
  if (best >= 0) return best;
  for (size_t i = 0; i < loops.size(); ++i) {
    const double area = std::abs(polygonSignedArea(loops[i]));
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
      if (!polygonContains(loops[torso], p)) continue;
      bool elsewhere = false;  // an arm pressed into the torso still has its own loop
      for (size_t i = 0; i < loops.size(); ++i) {
        if (static_cast<int>(i) != torso && polygonContains(loops[i], p)) elsewhere = true;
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

BodyMeasurements measureBody(const Vertices& body_vertices, const Triangles& body_triangles,
                             const Skeleton& skeleton, const Vertices& joint_rest) {
  if (body_vertices.rows() == 0 || body_triangles.rows() == 0) {
    throw Error("measureBody: empty mesh (" + std::to_string(body_vertices.rows()) + " vertices, " +
                std::to_string(body_triangles.rows()) + " triangles)");
  }
  if (body_vertices.rows() < kMakehumanBodyVertexCount) {
    throw Error("measureBody: " + std::to_string(body_vertices.rows()) +
                " vertices, a MakeHuman body has " + std::to_string(kMakehumanBodyVertexCount));
  }
  checkTriangleIndices(body_vertices, body_triangles, "measureBody");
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
  m.chest_girth_m =
      lowerChestPlane(
          nipples_y,
          [&](double y) { return torsoGirth(body_vertices, body_triangles, axes, y, "nipples"); },
          m.chest_level_y_m)
          .perimeter;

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
