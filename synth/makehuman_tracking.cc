#include "synth/makehuman_tracking.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "body/body.h"
#include "body/measure.h"
#include "core/error.h"

namespace embody {

std::vector<Vertices> trackingTopologyExamples(const MakehumanData& data) {
  ShapeParameters tall_thin_man;
  tall_thin_man.macro.gender = 1;
  tall_thin_man.macro.height = 0.65;
  tall_thin_man.macro.weight = 0.15;
  ShapeParameters short_heavy_woman;
  short_heavy_woman.macro.gender = 0;
  short_heavy_woman.macro.height = 0.3;
  short_heavy_woman.macro.weight = 0.9;
  const int rows = data.mesh.body_vertex_count;
  std::vector<Vertices> examples;
  for (const ShapeParameters& shape : {tall_thin_man, short_heavy_woman}) {
    const ShapedBody body = shapeBody(data, shape);
    examples.push_back(body.rest_vertices.topRows(rows));
    for (const char* pose : {"run01", "sit01", "genuflect01", "fight01"}) {
      examples.push_back(poseBody(data, body, data.pose(pose)).topRows(rows));
    }
  }
  return examples;
}

TrackingTopology buildBodyTrackingTopology(const MakehumanData& data,
                                           const TrackingTopologyOptions& options) {
  const Vertices body = data.mesh.vertices.topRows(data.mesh.body_vertex_count);
  return buildTrackingTopology(body, data.mesh.body_triangles, trackingTopologyExamples(data),
                               options);
}

TrackingLandmarks trackingLandmarks(const MakehumanData& data,
                                    const std::vector<int>& full_vertex) {
  const Vertices& base = data.mesh.vertices;
  const int body = std::min<int>(data.mesh.body_vertex_count, static_cast<int>(base.rows()));
  if (full_vertex.empty()) throw Error("trackingLandmarks: no tracking vertices");
  for (size_t v = 0; v < full_vertex.size(); ++v) {
    if (full_vertex[v] < 0 || full_vertex[v] >= body) {
      throw Error("trackingLandmarks: tracking vertex " + std::to_string(v) +
                  " is full-body vertex " + std::to_string(full_vertex[v]) +
                  ", outside the body's " + std::to_string(body));
    }
  }
  if (body <= std::max({kNippleVertexLeft, kNippleVertexRight, kNavelVertex})) {
    throw Error("trackingLandmarks: the base mesh has " + std::to_string(body) +
                " body vertices, not MakeHuman's " + std::to_string(kMakehumanBodyVertexCount));
  }
  // The full-body landmarks, as the struct's comments define them.
  int crotch = -1, hand_left = 0, hand_right = 0, foot_left = -1, foot_right = -1;
  for (int v = 0; v < body; ++v) {
    const double x = base(v, 0), y = base(v, 1);
    if (std::abs(x) < 1e-4 && (crotch < 0 || y < base(crotch, 1))) crotch = v;
    if (x > base(hand_left, 0)) hand_left = v;
    if (x < base(hand_right, 0)) hand_right = v;
    int& foot = x > 0 ? foot_left : foot_right;
    if (x != 0 && (foot < 0 || y < base(foot, 1))) foot = v;
  }
  if (crotch < 0 || foot_left < 0 || foot_right < 0) {
    throw Error(
        "trackingLandmarks: the base mesh has no midline or no side vertices; "
        "is it MakeHuman's?");
  }
  const auto nearest = [&](int full) {
    int best = 0;
    double best_d = std::numeric_limits<double>::infinity();
    for (size_t v = 0; v < full_vertex.size(); ++v) {
      const double d = (base.row(full_vertex[v]) - base.row(full)).squaredNorm();
      if (d < best_d) {
        best_d = d;
        best = static_cast<int>(v);
      }
    }
    return best;
  };
  TrackingLandmarks l;
  l.nipple_left = nearest(kNippleVertexLeft);
  l.nipple_right = nearest(kNippleVertexRight);
  l.navel = nearest(kNavelVertex);
  l.crotch = nearest(crotch);
  l.hand_left = nearest(hand_left);
  l.hand_right = nearest(hand_right);
  l.foot_left = nearest(foot_left);
  l.foot_right = nearest(foot_right);
  return l;
}

}  // namespace embody
