#include "model/topology.h"

#include <meshoptimizer.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <istream>
#include <limits>
#include <numeric>
#include <ostream>
#include <tuple>

#include "core/binary_io.h"
#include "core/error.h"
#include "core/union_find.h"
#include "model/mesh_quality.h"

namespace embody {
namespace {

using Tri = std::array<int, 3>;

// Tuning of the repair (not options: they trade quality margin against fidelity).
constexpr int kRelocateRings = 2;         // candidate positions: full-mesh rings around
constexpr double kRelocateUntil = 1.5;    // first stage: move vertices whose star scores
                                          // below this (a margin over the bounds)
constexpr double kMaxNormalTurnDeg = 45;  // a flip/move/collapse turns no triangle more
constexpr double kReliableNormalDeg = 5;  // slivers' normals do not constrain changes
constexpr double kMinGain = 1e-4;         // score gain that counts as an improvement
constexpr double kTolerated = 0.05;       // score loss tolerated for fewer bad triangles
constexpr size_t kEscapeOptions = 40;     // changes tried per stuck triangle
constexpr double kEscapeFromStage = 8;    // tolerance stages that end with escape()
constexpr int kMaxRounds = 40;
// Surface tolerance of the repair, in units of max_repair_deviation_m: first strict, then
// looser only where triangles still miss the bounds.
constexpr std::array<double, 5> kToleranceStages{1, 2, 4, 8,
                                                 std::numeric_limits<double>::infinity()};

// The full mesh's connectivity: vertex neighbours, and its boundary loops as next/prev.
struct FullMesh {
  std::vector<std::vector<int>> neighbours;       // empty for vertices of no triangle
  std::vector<int> boundary_next, boundary_prev;  // -1 off the boundary
  bool onBoundary(int v) const { return boundary_next[v] >= 0; }
};

FullMesh fullMesh(int vertex_count, const Triangles& triangles) {
  FullMesh full;
  full.neighbours.resize(vertex_count);
  full.boundary_next.assign(vertex_count, -1);
  full.boundary_prev.assign(vertex_count, -1);
  std::vector<std::array<int, 3>> directed;  // (lo, hi, +1 if lo->hi else -1)
  for (int t = 0; t < triangles.rows(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const int a = triangles(t, k), b = triangles(t, (k + 1) % 3);
      full.neighbours[a].push_back(b);
      full.neighbours[b].push_back(a);
      directed.push_back({std::min(a, b), std::max(a, b), a < b ? 1 : -1});
    }
  }
  for (auto& n : full.neighbours) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  std::sort(directed.begin(), directed.end());
  for (size_t s = 0; s < directed.size();) {
    size_t e = s;
    while (e < directed.size() && directed[e][0] == directed[s][0] &&
           directed[e][1] == directed[s][1]) {
      ++e;
    }
    if (e - s == 1) {
      const int a = directed[s][2] > 0 ? directed[s][0] : directed[s][1];
      const int b = directed[s][2] > 0 ? directed[s][1] : directed[s][0];
      full.boundary_next[a] = b;
      full.boundary_prev[b] = a;
    }
    s = e;
  }
  return full;
}

Eigen::Vector3d unitNormal(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           const Eigen::Vector3d& c) {
  const Eigen::Vector3d n = (b - a).cross(c - a);
  const double norm = n.norm();
  return norm > 0 ? Eigen::Vector3d(n / norm) : Eigen::Vector3d::Zero();
}

Triangles toTriangles(const std::vector<Tri>& tris) {
  Triangles out(static_cast<int>(tris.size()), 3);
  for (int t = 0; t < out.rows(); ++t) out.row(t) << tris[t][0], tris[t][1], tris[t][2];
  return out;
}

// The mesh under repair, over full-body vertex ids. Every change keeps the mesh a
// consistently oriented manifold with the same boundary loops and turns no triangle
// normal by more than kMaxNormalTurnDeg. It also keeps the full body near: every full
// vertex belongs to its nearest tracking triangle, and a change is accepted only if the
// full vertices of the changed triangles stay within the current tolerance of the new
// triangles and their neighbours (or no farther than they were).
class Repair {
 public:
  Repair(const Vertices& positions, const std::vector<const Vertices*>& examples,
         const FullMesh& full, const TrackingTopologyOptions& options,
         const std::vector<Tri>& triangles)
      : p_(positions),
        examples_(examples),
        full_(full),
        options_(options),
        cos_turn_(std::cos(kMaxNormalTurnDeg * M_PI / 180)),
        tri_(triangles),
        alive_(triangles.size(), 1),
        vt_(positions.rows()),
        used_(positions.rows(), 0),
        owned_(triangles.size()),
        owner_(positions.rows(), -1),
        distance_(positions.rows(), 0) {
    for (int t = 0; t < static_cast<int>(tri_.size()); ++t) {
      for (const int v : tri_[t]) {
        vt_[v].push_back(t);
        used_[v] = 1;
      }
    }
    for (const Tri& t : tri_) score_.push_back(score(t));
    const SurfaceDistance surface(p_, toTriangles(tri_));
    for (int f = 0; f < p_.rows(); ++f) {
      if (full_.neighbours[f].empty()) continue;  // not on the full surface
      distance_[f] = surface.distance(p_.row(f), 0, &owner_[f]);
      owned_[owner_[f]].push_back(f);
    }
  }

  // Stages of rising surface tolerance (kToleranceStages); in each, rounds of flips,
  // moves, and collapses/merges/splits of bad triangles until nothing changes, the last
  // stages ending with escape(). Stops once every triangle meets all bounds. Past the
  // finite tolerances only the body's own bounds count. Returns the number of changes.
  int run() {
    int total = 0;
    for (const double stage : kToleranceStages) {
      tolerance_ = options_.max_repair_deviation_m * stage;
      bad_below_ = std::isfinite(stage) ? 1.0 : -0.5;
      relocate_until_ = stage == kToleranceStages[0] ? kRelocateUntil : bad_below_;
      flip_dirty_.assign(tri_.size(), 1);
      collapse_dirty_.assign(tri_.size(), 1);
      move_dirty_.assign(p_.rows(), 1);
      for (int round = 0; round < kMaxRounds; ++round) {
        int changes = flipAll();
        changes += relocateAll();
        changes += flipAll();
        changes += collapseAll();
        total += changes;
        if (changes == 0) break;
      }
      if (stage >= kEscapeFromStage) total += escape();
      if (worstScore() >= 1) break;
    }
    return total;
  }

  double worstScore() const {
    double worst = std::numeric_limits<double>::infinity();
    for (int t = 0; t < static_cast<int>(tri_.size()); ++t) {
      if (alive_[t]) worst = std::min(worst, score_[t]);
    }
    return worst;
  }

  std::vector<Tri> triangles() const {
    std::vector<Tri> out;
    for (int t = 0; t < static_cast<int>(tri_.size()); ++t) {
      if (alive_[t]) out.push_back(tri_[t]);
    }
    return out;
  }

  int vertexCount() const {
    int n = 0;
    for (const char u : used_) n += u;
    return n;
  }

 private:
  // New corners for some triangles; kDead removes one.
  using Change = std::vector<std::pair<int, Tri>>;
  static constexpr Tri kDead{-1, -1, -1};

  Eigen::Vector3d pos(int v) const { return p_.row(v); }

  // A triangle's score against bounds (min angle, max aspect) is the smaller of
  // angle / min angle and max aspect / aspect: >= 1 when it meets them. The body's bounds
  // come first: a triangle missing them scores (its score on the body) - 2 < -1, whatever
  // the examples; one meeting them scores its worst over the body and the examples (each
  // against its own bounds), >= 0. So >= 0 means "meets the body's bounds", >= 1 "and the
  // examples' too", and comparing scores compares lexicographically.
  double score(int a, int b, int c) const {
    const double base =
        shapeScore(pos(a), pos(b), pos(c), options_.min_angle_deg, options_.max_aspect);
    if (base < 1) return base - 2;
    double worst = base;
    for (const Vertices* example : examples_) {
      worst =
          std::min(worst, shapeScore(example->row(a), example->row(b), example->row(c),
                                     options_.example_min_angle_deg, options_.example_max_aspect));
    }
    return worst;
  }
  static double shapeScore(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           const Eigen::Vector3d& c, double min_angle_deg, double max_aspect) {
    const double by_angle = min_angle_deg > 0 ? triangleMinAngleDeg(a, b, c) / min_angle_deg
                                              : std::numeric_limits<double>::infinity();
    return std::min(by_angle, max_aspect / triangleAspectRatio(a, b, c));
  }
  double score(const Tri& t) const { return score(t[0], t[1], t[2]); }
  Eigen::Vector3d normal(const Tri& t) const { return unitNormal(pos(t[0]), pos(t[1]), pos(t[2])); }

  static bool contains(const Tri& t, int v) { return t[0] == v || t[1] == v || t[2] == v; }
  static int cornerOf(const Tri& t, int v) { return t[0] == v ? 0 : t[1] == v ? 1 : 2; }
  static Tri replaced(Tri t, int from, int to) {
    t[cornerOf(t, from)] = to;
    return t;
  }

  // Whether a triangle's normal turns too far from `before` to `after` (zero `before`:
  // no constraint; zero `after`, a degenerate triangle: too far).
  bool turnsTooFar(const Eigen::Vector3d& after, const Eigen::Vector3d& before) const {
    if (after.isZero()) return true;
    return !before.isZero() && after.dot(before) < cos_turn_;
  }
  // A triangle's unit normal, or zero for a sliver (an angle under kReliableNormalDeg),
  // whose normal says little about the surface.
  Eigen::Vector3d reliableNormal(const Tri& t) const {
    if (triangleMinAngleDeg(pos(t[0]), pos(t[1]), pos(t[2])) < kReliableNormalDeg) {
      return Eigen::Vector3d::Zero();
    }
    return normal(t);
  }

  // Whether no changed triangle turns too far from what it replaces: from its own old
  // normal, or where that is unreliable (or it is new) from the area-weighted normal of
  // all the triangles the change replaces.
  bool keepsNormals(const Change& change) const {
    Eigen::Vector3d region = Eigen::Vector3d::Zero();
    for (const auto& [t, corners] : change) {
      if (alive_[t])
        region += (pos(tri_[t][1]) - pos(tri_[t][0])).cross(pos(tri_[t][2]) - pos(tri_[t][0]));
    }
    if (region.norm() > 0) region.normalize();
    for (const auto& [t, corners] : change) {
      if (corners == kDead) continue;
      const Eigen::Vector3d before = alive_[t] ? reliableNormal(tri_[t]) : Eigen::Vector3d::Zero();
      if (turnsTooFar(normal(corners), before.isZero() ? region : before)) return false;
    }
    return true;
  }

  // Applies the change if the full vertices of its triangles stay near (class comment).
  bool apply(const Change& change) {
    std::vector<int> affected;
    for (const auto& [t, corners] : change) {
      affected.insert(affected.end(), owned_[t].begin(), owned_[t].end());
    }
    const std::vector<std::pair<int, double>> owners =
        nearestOwners(affected, candidateOwners(change));
    double before = 0, after = 0;
    for (size_t i = 0; i < affected.size(); ++i) {
      before = std::max(before, distance_[affected[i]]);
      after = std::max(after, owners[i].second);
    }
    if (after > std::max(tolerance_, before)) return false;
    replaceTriangles(change);
    markDirty(change);
    for (size_t i = 0; i < affected.size(); ++i) {
      owner_[affected[i]] = owners[i].first;
      distance_[affected[i]] = owners[i].second;
      owned_[owners[i].first].push_back(affected[i]);
    }
    return true;
  }

  // The triangles that may own a full vertex after the change: its new triangles and
  // every unchanged one touching it.
  std::vector<std::pair<int, Tri>> candidateOwners(const Change& change) const {
    std::vector<int> ids;
    for (const auto& [t, corners] : change) ids.push_back(t);
    std::vector<std::pair<int, Tri>> candidates;
    for (const auto& [t, corners] : change) {
      if (corners != kDead) candidates.emplace_back(t, corners);
    }
    std::vector<int> ring;
    for (const auto& [t, corners] : change) {
      if (!alive_[t]) continue;  // a new triangle
      for (const int v : tri_[t]) ring.insert(ring.end(), vt_[v].begin(), vt_[v].end());
    }
    std::sort(ring.begin(), ring.end());
    ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
    for (const int t : ring) {
      if (std::find(ids.begin(), ids.end(), t) == ids.end()) candidates.emplace_back(t, tri_[t]);
    }
    return candidates;
  }

  // Each full vertex's nearest candidate triangle and its distance to it, metres.
  std::vector<std::pair<int, double>> nearestOwners(
      const std::vector<int>& full_vertices,
      const std::vector<std::pair<int, Tri>>& candidates) const {
    std::vector<std::pair<int, double>> owners(full_vertices.size());
    for (size_t i = 0; i < full_vertices.size(); ++i) {
      const Eigen::Vector3d q = pos(full_vertices[i]);
      double best = std::numeric_limits<double>::infinity();
      int best_t = -1;
      for (const auto& [t, c] : candidates) {
        const double d = pointTriangleDistanceSquared(q, pos(c[0]), pos(c[1]), pos(c[2]));
        if (d < best) {
          best = d;
          best_t = t;
        }
      }
      owners[i] = {best_t, std::sqrt(best)};
    }
    return owners;
  }

  // The change's corners into the mesh: vertex stars, liveness and used vertices.
  void replaceTriangles(const Change& change) {
    for (const auto& [t, corners] : change) {
      const Tri old = tri_[t];
      if (alive_[t]) {
        for (const int v : old) std::erase(vt_[v], t);
      }
      owned_[t].clear();
      if (corners == kDead) {
        alive_[t] = 0;
      } else {
        alive_[t] = 1;
        tri_[t] = corners;
        for (const int v : corners) vt_[v].push_back(t);
        for (const int v : corners) used_[v] = 1;
      }
      if (old != kDead) {
        for (const int v : old) used_[v] = !vt_[v].empty();
      }
    }
  }

  // New scores for the changed triangles; flips, moves and collapses around them to retry.
  void markDirty(const Change& change) {
    for (const auto& [t, corners] : change) {
      if (corners == kDead) continue;
      score_[t] = score(corners);
      for (const int v : corners) {
        move_dirty_[v] = 1;
        for (const int s : vt_[v]) {
          flip_dirty_[s] = collapse_dirty_[s] = 1;
          for (const int w : tri_[s]) move_dirty_[w] = 1;
        }
      }
    }
  }

  // A dead triangle to fill by a change.
  int newTriangle() {
    tri_.push_back(kDead);
    alive_.push_back(0);
    owned_.emplace_back();
    score_.push_back(0);
    flip_dirty_.push_back(0);
    collapse_dirty_.push_back(0);
    return static_cast<int>(tri_.size()) - 1;
  }

  // Triangles holding both a and b.
  std::vector<int> edgeTriangles(int a, int b) const {
    std::vector<int> out;
    for (const int t : vt_[a]) {
      if (contains(tri_[t], b)) out.push_back(t);
    }
    return out;
  }
  std::vector<int> neighbours(int v) const {
    std::vector<int> out;
    for (const int t : vt_[v]) {
      for (const int w : tri_[t]) {
        if (w != v) out.push_back(w);
      }
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }
  bool isBoundaryVertex(int v) const {
    for (const int w : neighbours(v)) {
      if (edgeTriangles(v, w).size() == 1) return true;
    }
    return false;
  }

  // --- Edge flips: maximise the worse score of the two triangles of an edge.
  int flipAll() {
    int flips = 0;
    for (int pass = 0; pass < 10; ++pass) {
      int n = 0;
      for (int t = 0; t < static_cast<int>(tri_.size()); ++t) {
        if (!flip_dirty_[t]) continue;
        flip_dirty_[t] = 0;
        for (int k = 0; k < 3 && alive_[t]; ++k) {
          if (tryFlip(t, k)) {
            ++n;
            break;
          }
        }
      }
      flips += n;
      if (n == 0) break;
    }
    return flips;
  }

  bool tryFlip(int t1, int k) {
    const int a = tri_[t1][k], b = tri_[t1][(k + 1) % 3], c = tri_[t1][(k + 2) % 3];
    const std::vector<int> across = edgeTriangles(a, b);
    if (across.size() != 2) return false;
    const int t2 = across[0] == t1 ? across[1] : across[0];
    const Tri o = tri_[t2];
    const int kb = cornerOf(o, b);
    if (o[(kb + 1) % 3] != a) return false;  // inconsistent orientation: leave it
    const int d = o[(kb + 2) % 3];
    if (c == d || !edgeTriangles(c, d).empty()) return false;
    const Tri n1{c, a, d}, n2{d, b, c};
    const double before = std::min(score_[t1], score_[t2]);
    const double after = std::min(score(n1), score(n2));
    if (!(after > before + kMinGain)) return false;
    // Both new triangles must face the way both old ones did (no cutting of ridges).
    const Eigen::Vector3d m1 = normal(n1), m2 = normal(n2);
    Eigen::Vector3d o1 = reliableNormal(tri_[t1]), o2 = reliableNormal(o);
    if (o1.isZero() && o2.isZero()) o1 = (normal(tri_[t1]) + normal(o)).normalized();
    if (turnsTooFar(m1, o1) || turnsTooFar(m1, o2) || turnsTooFar(m2, o1) || turnsTooFar(m2, o2) ||
        turnsTooFar(m1, m2)) {
      return false;
    }
    return apply({{t1, n1}, {t2, n2}});
  }

  // --- Moving a vertex to another full-body vertex near it (keeps the subset property).
  int relocateAll() {
    int moves = 0;
    for (int pass = 0; pass < 4; ++pass) {
      int n = 0;
      for (int v = 0; v < static_cast<int>(vt_.size()); ++v) {
        if (!move_dirty_[v]) continue;
        move_dirty_[v] = 0;
        if (used_[v] && tryRelocate(v)) ++n;
      }
      moves += n;
      if (n == 0) break;
    }
    return moves;
  }

  double starScore(int v, int replacement) const {
    double worst = std::numeric_limits<double>::infinity();
    for (const int t : vt_[v]) worst = std::min(worst, score(replaced(tri_[t], v, replacement)));
    return worst;
  }

  std::vector<int> relocationCandidates(int v) const {
    std::vector<int> out;
    if (full_.onBoundary(v)) {
      if (options_.lock_border) return out;
      for (const auto* step : {&full_.boundary_next, &full_.boundary_prev}) {
        int w = (*step)[v];
        for (int i = 0; i < kRelocateRings && w >= 0 && w != v && !used_[w]; ++i) {
          out.push_back(w);
          w = (*step)[w];
        }
      }
      return out;
    }
    std::vector<int> frontier{v}, seen{v};
    for (int ring = 0; ring < kRelocateRings; ++ring) {
      std::vector<int> next;
      for (const int u : frontier) {
        for (const int w : full_.neighbours[u]) {
          if (std::find(seen.begin(), seen.end(), w) != seen.end()) continue;
          seen.push_back(w);
          next.push_back(w);
          if (!used_[w] && !full_.onBoundary(w)) out.push_back(w);
        }
      }
      frontier.swap(next);
    }
    std::sort(out.begin(), out.end());
    return out;
  }

  bool tryRelocate(int v) {
    const double current = starScore(v, v);
    if (current >= relocate_until_) return false;
    std::vector<std::pair<double, int>> options;  // (-score, candidate): best first
    for (const int w : relocationCandidates(v)) {
      const double s = starScore(v, w);
      if (s > current + kMinGain) options.emplace_back(-s, w);
    }
    std::sort(options.begin(), options.end());
    for (const auto& [negative_score, w] : options) {
      Change change;
      for (const int t : vt_[v]) change.emplace_back(t, replaced(tri_[t], v, w));
      if (keepsNormals(change) && apply(change)) return true;
    }
    return false;
  }

  // --- Collapsing an edge of a bad triangle onto one of its ends.
  int collapseAll() {
    int collapses = 0;
    const int count = static_cast<int>(tri_.size());  // not the triangles added meanwhile
    for (int t = 0; t < count; ++t) {
      if (!collapse_dirty_[t]) continue;
      collapse_dirty_[t] = 0;
      if (alive_[t] && score_[t] < bad_below_ && tryCollapseTriangle(t)) ++collapses;
    }
    return collapses;
  }

  static constexpr double kNotAllowed = -std::numeric_limits<double>::infinity();

  // Whether edge u-v may collapse onto v: it keeps the boundary on the boundary, and the
  // link condition holds (the common neighbours are exactly the opposite corners), so
  // the mesh stays a manifold of the same topology.
  bool collapsible(int u, int v) const {
    if (options_.lock_border && full_.onBoundary(u)) return false;
    const std::vector<int> shared = edgeTriangles(u, v);
    if (shared.empty() || shared.size() > 2) return false;
    const bool boundary_edge = shared.size() == 1;
    if (!boundary_edge && isBoundaryVertex(u)) return false;  // would pull the boundary in
    std::vector<int> opposite;
    for (const int t : shared) {
      for (const int w : tri_[t]) {
        if (w != u && w != v) opposite.push_back(w);
      }
    }
    std::sort(opposite.begin(), opposite.end());
    const std::vector<int> nu = neighbours(u), nv = neighbours(v);
    std::vector<int> common;
    std::set_intersection(nu.begin(), nu.end(), nv.begin(), nv.end(), std::back_inserter(common));
    if (common != opposite) return false;
    return nu.size() + nv.size() - common.size() - 2 >= 3;  // no tetrahedron left
  }

  // Edge u-v merged into vertex w (u, v or an unused full vertex): the triangles of both
  // stars with u and v replaced by w, those holding both removed.
  Change mergeChange(int u, int v, int w) const {
    Change change;
    for (const int s : vt_[u]) {
      change.emplace_back(s, contains(tri_[s], v) ? kDead : replaced(tri_[s], u, w));
    }
    if (w != v) {
      for (const int s : vt_[v]) {
        if (!contains(tri_[s], u)) change.emplace_back(s, replaced(tri_[s], v, w));
      }
    }
    return change;
  }

  // Worst score around u and v after the merge, kNotAllowed if a triangle turns too far.
  double mergeScore(int u, int v, int w) const {
    const Change change = mergeChange(u, v, w);
    if (!keepsNormals(change)) return kNotAllowed;
    double worst = std::numeric_limits<double>::infinity();
    for (const auto& [t, corners] : change) {
      if (corners != kDead) worst = std::min(worst, score(corners));
    }
    if (w == v) {
      for (const int t : vt_[v]) {
        if (!contains(tri_[t], u)) worst = std::min(worst, score_[t]);
      }
    }
    return worst;
  }

  // Bad triangles among a change's new triangles (after) or those it replaces.
  int badCount(const Change& change, bool after) const {
    int n = 0;
    for (const auto& [t, corners] : change) {
      if (after) {
        n += corners != kDead && score(corners) < bad_below_;
      } else {
        n += alive_[t] && score_[t] < bad_below_;
      }
    }
    return n;
  }

  // Collapses an edge of a bad triangle (onto an end, or merged into a full vertex near
  // both ends), or splits its longest edge at a full vertex near it: whichever leaves the
  // best worst score around, if that beats the worst score there now, or nearly does
  // (by kTolerated) while leaving fewer bad triangles (to get out of local optima).
  struct Option {
    double score;
    int u, v, w;  // merge u-v into w; a split of edge v of the triangle at w when u < 0
    bool operator<(const Option& o) const {
      return std::tie(o.score, u, v, w) < std::tie(score, o.u, o.v, o.w);  // best first
    }
  };

  // The collapses, merges and splits around bad triangle t scoring above `floor`, best
  // first.
  std::vector<Option> changeOptions(int t, double floor) const {
    std::vector<Option> options;
    for (int k = 0; k < 3; ++k) {
      const int a = tri_[t][k], b = tri_[t][(k + 1) % 3];
      for (const auto& [u, v] : {std::pair{a, b}, std::pair{b, a}}) {
        if (!collapsible(u, v)) continue;
        const double s = mergeScore(u, v, v);
        if (s > floor) options.push_back({s, u, v, v});
      }
      if (a < b && !full_.onBoundary(a) && !full_.onBoundary(b) && collapsible(a, b)) {
        std::vector<int> targets = relocationCandidates(a);
        const std::vector<int> more = relocationCandidates(b);
        targets.insert(targets.end(), more.begin(), more.end());
        std::sort(targets.begin(), targets.end());
        targets.erase(std::unique(targets.begin(), targets.end()), targets.end());
        for (const int w : targets) {
          const double s = mergeScore(a, b, w);
          if (s > floor) options.push_back({s, a, b, w});
        }
      }
    }
    // Splits of the longest edge.
    const Tri& c = tri_[t];
    int k = 0;
    for (int i = 1; i < 3; ++i) {
      if ((pos(c[(i + 1) % 3]) - pos(c[i])).squaredNorm() >
          (pos(c[(k + 1) % 3]) - pos(c[k])).squaredNorm()) {
        k = i;
      }
    }
    const std::vector<int> across = edgeTriangles(c[k], c[(k + 1) % 3]);
    if (across.size() == 2) {
      const int t2 = across[0] == t ? across[1] : across[0];
      for (const int s : {t, t2}) {
        for (const int m : owned_[s]) {
          if (used_[m] || full_.onBoundary(m)) continue;
          const double score = splitScore(t, k, t2, m);
          if (score > floor) options.push_back({score, -1, k, m});
        }
      }
    }
    std::sort(options.begin(), options.end());
    return options;
  }

  Change optionChange(int t, const Option& o) {
    return o.u < 0 ? splitChange(t, o.v, o.w) : mergeChange(o.u, o.v, o.w);
  }

  void dropNewTriangles() {
    while (!tri_.empty() && !alive_.back() && tri_.back() == kDead) {
      tri_.pop_back();
      alive_.pop_back();
      owned_.pop_back();
      score_.pop_back();
      flip_dirty_.pop_back();
      collapse_dirty_.pop_back();
    }
  }

  bool tryCollapseTriangle(int t) {
    double before = std::numeric_limits<double>::infinity();
    for (const int v : tri_[t]) {
      for (const int s : vt_[v]) before = std::min(before, score_[s]);
    }
    for (const Option& o : changeOptions(t, before - kTolerated)) {
      const Change change = optionChange(t, o);
      const bool tolerated = o.score <= before + kMinGain;
      if ((!tolerated || badCount(change, true) < badCount(change, false)) &&
          keepsNormals(change) && apply(change)) {
        return true;
      }
      dropNewTriangles();
    }
    return false;
  }

  // The state, to undo trials.
  struct State {
    std::vector<Tri> tri;
    std::vector<char> alive, used, flip_dirty, collapse_dirty, move_dirty;
    std::vector<std::vector<int>> vt, owned;
    std::vector<int> owner;
    std::vector<double> distance, score;
  };
  State save() const {
    return {tri_, alive_, used_,  flip_dirty_, collapse_dirty_, move_dirty_,
            vt_,  owned_, owner_, distance_,   score_};
  }
  void restore(State&& s) {
    tri_ = std::move(s.tri);
    alive_ = std::move(s.alive);
    used_ = std::move(s.used);
    flip_dirty_ = std::move(s.flip_dirty);
    collapse_dirty_ = std::move(s.collapse_dirty);
    move_dirty_ = std::move(s.move_dirty);
    vt_ = std::move(s.vt);
    owned_ = std::move(s.owned);
    owner_ = std::move(s.owner);
    distance_ = std::move(s.distance);
    score_ = std::move(s.score);
  }
  int badTotal() const {
    int n = 0;
    for (size_t t = 0; t < tri_.size(); ++t) n += alive_[t] && score_[t] < bad_below_;
    return n;
  }

  // Last resort for bad triangles no single improving change fixes: each collapse, merge
  // or split around one, even a worse one, followed by local rounds of the others; kept
  // only if fewer triangles are bad and the worst score is no lower.
  int escape() {
    int kept = 0;
    for (int t = 0; t < static_cast<int>(tri_.size()); ++t) {
      if (!alive_[t] || score_[t] >= bad_below_) continue;
      const int bad = badTotal();
      const double worst = worstScore();
      std::vector<Option> options = changeOptions(t, kNotAllowed);
      if (options.size() > kEscapeOptions) options.resize(kEscapeOptions);
      for (const Option& o : options) {
        State saved = save();
        const Change change = optionChange(t, o);
        bool ok = keepsNormals(change) && apply(change);
        for (int round = 0; ok && round < 4; ++round) {
          if (flipAll() + relocateAll() + flipAll() + collapseAll() == 0) break;
        }
        if (ok && badTotal() < bad && worstScore() >= worst) {
          ++kept;
          break;
        }
        restore(std::move(saved));
      }
    }
    return kept;
  }

  // Edge k of t1 (a -> b, apex c; across it t2 with apex d) split at m: (a, m, c),
  // (m, b, c), (b, m, d), (m, a, d).
  std::array<Tri, 4> splitTriangles(int t1, int k, int t2, int m) const {
    const Tri& c1 = tri_[t1];
    const int a = c1[k], b = c1[(k + 1) % 3], c = c1[(k + 2) % 3];
    const Tri& c2 = tri_[t2];
    const int d = c2[(cornerOf(c2, b) + 2) % 3];
    return {Tri{a, m, c}, Tri{b, m, d}, Tri{m, b, c}, Tri{m, a, d}};
  }
  double splitScore(int t1, int k, int t2, int m) const {
    double worst = std::numeric_limits<double>::infinity();
    for (const Tri& n : splitTriangles(t1, k, t2, m)) worst = std::min(worst, score(n));
    return worst;
  }
  Change splitChange(int t1, int k, int m) {
    const Tri& c1 = tri_[t1];
    const std::vector<int> across = edgeTriangles(c1[k], c1[(k + 1) % 3]);
    const int t2 = across[0] == t1 ? across[1] : across[0];
    const std::array<Tri, 4> n = splitTriangles(t1, k, t2, m);  // before adding: may move tri_
    const int t3 = newTriangle(), t4 = newTriangle();
    return {{t1, n[0]}, {t2, n[1]}, {t3, n[2]}, {t4, n[3]}};
  }

  const Vertices& p_;
  const std::vector<const Vertices*>& examples_;
  const FullMesh& full_;
  const TrackingTopologyOptions& options_;
  const double cos_turn_;
  double tolerance_ = 0;
  double relocate_until_ = kRelocateUntil;
  double bad_below_ = 1;
  std::vector<Tri> tri_;
  std::vector<char> alive_;
  std::vector<std::vector<int>> vt_;     // full vertex -> alive triangles
  std::vector<char> used_;               // full vertex is a tracking vertex
  std::vector<std::vector<int>> owned_;  // triangle -> full vertices nearest to it
  std::vector<int> owner_;               // full vertex -> its triangle
  std::vector<double> distance_;         // full vertex -> distance to its triangle
  std::vector<double> score_;            // triangle -> score
  // What to (re)consider: triangles for flips and for collapses/splits, vertices for moves.
  std::vector<char> flip_dirty_, collapse_dirty_, move_dirty_;
};

// Same topology: a consistently oriented manifold with the same components, boundary
// loops and Euler characteristic (so the same genus).
bool sameTopology(const MeshQuality& a, const MeshQuality& b) {
  const auto euler = [](const MeshQuality& q) {
    return q.vertex_count - q.edge_count + q.triangle_count;
  };
  return a.non_manifold_edges == 0 && a.non_manifold_vertices == 0 && a.consistently_oriented &&
         a.connected_components == b.connected_components && a.boundary_loops == b.boundary_loops &&
         euler(a) == euler(b);
}

// meshoptimizer 0.18 can collapse an edge whose ends have a third common neighbour,
// which pinches the surface: a small closed part then hangs on the rest by one edge (or
// vertex), shared by four triangles. Keeps the `components` largest parts (by area) of
// triangles joined across two-triangle edges, which drops such pinched-off parts.
std::vector<Tri> dropPinchedParts(const Vertices& vertices, const std::vector<Tri>& tris,
                                  int components) {
  const int n = static_cast<int>(tris.size());
  std::vector<std::array<int, 3>> uses;  // (lo, hi, triangle)
  uses.reserve(3 * n);
  for (int t = 0; t < n; ++t) {
    for (int k = 0; k < 3; ++k) {
      const int a = tris[t][k], b = tris[t][(k + 1) % 3];
      uses.push_back({std::min(a, b), std::max(a, b), t});
    }
  }
  std::sort(uses.begin(), uses.end());
  UnionFind parts_of(n);  // each part's representative is its lowest triangle
  for (size_t s = 0; s < uses.size();) {
    size_t e = s;
    while (e < uses.size() && uses[e][0] == uses[s][0] && uses[e][1] == uses[s][1]) ++e;
    if (e - s == 2) parts_of.unite(uses[s][2], uses[s + 1][2]);
    s = e;
  }
  const auto find = [&](int t) { return parts_of.find(t); };
  std::vector<double> area(n, 0);
  for (int t = 0; t < n; ++t) {
    const Eigen::Vector3d a = vertices.row(tris[t][0]), b = vertices.row(tris[t][1]),
                          c = vertices.row(tris[t][2]);
    area[find(t)] += (b - a).cross(c - a).norm();
  }
  std::vector<std::pair<double, int>> parts;  // (-area, root)
  for (int t = 0; t < n; ++t) {
    if (find(t) == t) parts.emplace_back(-area[t], t);
  }
  if (static_cast<int>(parts.size()) <= components) return tris;
  std::sort(parts.begin(), parts.end());
  std::vector<char> keep(n, 0);
  for (int i = 0; i < components; ++i) keep[parts[i].second] = 1;
  std::vector<Tri> out;
  for (int t = 0; t < n; ++t) {
    if (keep[find(t)]) out.push_back(tris[t]);
  }
  return out;
}

// meshopt_simplify to about target_indices indices, pinched parts dropped. Nearby targets
// are tried until the result has the input's topology; empty if none has.
std::vector<Tri> simplify(const Vertices& vertices, const std::vector<float>& positions,
                          const std::vector<unsigned>& indices, size_t target_indices,
                          const MeshQuality& input, const TrackingTopologyOptions& options) {
  std::vector<unsigned> out(indices.size());
  const unsigned flags = options.lock_border ? meshopt_SimplifyLockBorder : 0;
  for (int attempt = 0; attempt < 21; ++attempt) {
    const int step = (attempt + 1) / 2 * (attempt % 2 ? 1 : -1);  // 0, +1, -1, +2, ...
    const size_t target = std::clamp<int64_t>(static_cast<int64_t>(target_indices) + 6 * step, 3,
                                              static_cast<int64_t>(indices.size()));
    float error = 0;
    const size_t n = meshopt_simplify(out.data(), indices.data(), indices.size(), positions.data(),
                                      vertices.rows(), 3 * sizeof(float), target,
                                      static_cast<float>(options.max_error), flags, &error);
    std::vector<Tri> tris;
    tris.reserve(n / 3);
    for (size_t i = 0; i + 2 < n; i += 3) {
      tris.push_back(
          {static_cast<int>(out[i]), static_cast<int>(out[i + 1]), static_cast<int>(out[i + 2])});
    }
    tris = dropPinchedParts(vertices, tris, input.connected_components);
    if (sameTopology(measureMeshQuality(vertices, toTriangles(tris)), input)) return tris;
  }
  return {};
}

// --- Little-endian serialisation.
constexpr FormatTag kTag{"EMBDTOPO", 1, "tracking topology"};

uint32_t getU32(std::istream& in, const std::string& what, const char* field) {
  return readU32(in, what, kTag.name, field);
}

int getCount(std::istream& in, const std::string& what, const char* field, int limit) {
  const int32_t v = static_cast<int32_t>(getU32(in, what, field));
  if (v < 0 || v > limit) {
    throw Error(what + ": tracking topology " + field + " " + std::to_string(v) +
                " out of range [0, " + std::to_string(limit) + "]");
  }
  return v;
}

// Simplify, repair (collapses remove vertices), and aim again until the count is right:
// the best of the attempts (meeting the body's bounds first, then nearest the target).
std::vector<Tri> simplifyAndRepair(const Vertices& body_vertices,
                                   const std::vector<const Vertices*>& example_ptrs,
                                   const FullMesh& full, const std::vector<float>& positions,
                                   const std::vector<unsigned>& indices, const MeshQuality& input,
                                   const TrackingTopologyOptions& options) {
  const int target = options.target_vertices;
  int aim = target;
  std::vector<Tri> best;
  int best_count = -1;
  bool best_meets = false;
  for (int attempt = 0; attempt < 6; ++attempt) {
    const size_t target_indices =
        std::min(indices.size(), static_cast<size_t>(std::max(aim, 4)) * 6);
    std::vector<Tri> simplified =
        simplify(body_vertices, positions, indices, target_indices, input, options);
    if (simplified.empty()) {
      aim += 1 + target / 100;  // no manifold result near this target: try another
      continue;
    }
    Repair repair(body_vertices, example_ptrs, full, options, simplified);
    repair.run();
    const int count = repair.vertexCount();
    const bool meets = repair.worstScore() >= 0;  // the body's bounds hold
    if (best_count < 0 || (meets && !best_meets) ||
        (meets == best_meets && std::abs(count - target) < std::abs(best_count - target))) {
      best = repair.triangles();
      best_count = count;
      best_meets = meets;
    }
    if (meets && std::abs(count - target) <= std::max(2, target / 100)) break;
    aim += target - count;
    if (!meets) aim += (attempt % 2 ? -1 : 1) * (1 + target / 200);  // another simplification
  }
  return best;
}

// Tracking vertices in increasing full-vertex order, triangles reindexed onto them.
TrackingTopology compactTopology(const std::vector<Tri>& best, int nv) {
  TrackingTopology topology;
  topology.full_vertex_count = nv;
  std::vector<int> index(nv, -1);
  for (const Tri& t : best) {
    for (const int v : t) index[v] = 0;
  }
  for (int v = 0; v < nv; ++v) {
    if (index[v] == 0) {
      index[v] = static_cast<int>(topology.full_vertex.size());
      topology.full_vertex.push_back(v);
    }
  }
  topology.triangles.resize(static_cast<int>(best.size()), 3);
  for (int t = 0; t < static_cast<int>(best.size()); ++t) {
    for (int k = 0; k < 3; ++k) topology.triangles(t, k) = index[best[t][k]];
  }
  return topology;
}

}  // namespace

void TrackingTopologyOptions::Check() const {
  if (target_vertices < 4) {
    throw Error("TrackingTopologyOptions: target_vertices " + std::to_string(target_vertices) +
                " < 4");
  }
  if (!(max_error > 0 && max_error <= 1)) {
    throw Error("TrackingTopologyOptions: max_error " + std::to_string(max_error) +
                " not in (0, 1]");
  }
  if (!(min_angle_deg >= 0 && min_angle_deg <= 30)) {
    throw Error("TrackingTopologyOptions: min_angle_deg " + std::to_string(min_angle_deg) +
                " not in [0, 30]");
  }
  if (!(max_aspect >= 1.5 && std::isfinite(max_aspect))) {
    throw Error("TrackingTopologyOptions: max_aspect " + std::to_string(max_aspect) +
                " not in [1.5, inf)");
  }
  if (!(example_min_angle_deg >= 0 && example_min_angle_deg <= 30)) {
    throw Error("TrackingTopologyOptions: example_min_angle_deg " +
                std::to_string(example_min_angle_deg) + " not in [0, 30]");
  }
  if (!(example_max_aspect >= 1.5 && std::isfinite(example_max_aspect))) {
    throw Error("TrackingTopologyOptions: example_max_aspect " +
                std::to_string(example_max_aspect) + " not in [1.5, inf)");
  }
  if (!(max_repair_deviation_m > 0 && std::isfinite(max_repair_deviation_m))) {
    throw Error("TrackingTopologyOptions: max_repair_deviation_m " +
                std::to_string(max_repair_deviation_m) + " not positive");
  }
}

Vertices TrackingTopology::select(const Vertices& full_vertices) const {
  Vertices out;
  select(full_vertices, out);
  return out;
}

void TrackingTopology::select(const Vertices& full_vertices, Vertices& out) const {
  if (full_vertices.rows() < full_vertex_count) {
    throw Error("TrackingTopology::select: mesh of " + std::to_string(full_vertices.rows()) +
                " vertices, the topology needs " + std::to_string(full_vertex_count));
  }
  const int n = static_cast<int>(full_vertex.size());
  if (out.rows() != n) out.resize(n, 3);
  for (int i = 0; i < n; ++i) out.row(i) = full_vertices.row(full_vertex[i]);
}

TrackingTopology buildTrackingTopology(const Vertices& body_vertices,
                                       const Triangles& body_triangles,
                                       const TrackingTopologyOptions& options) {
  return buildTrackingTopology(body_vertices, body_triangles, {}, options);
}

TrackingTopology buildTrackingTopology(const Vertices& body_vertices,
                                       const Triangles& body_triangles,
                                       const std::vector<Vertices>& examples,
                                       const TrackingTopologyOptions& options) {
  options.Check();
  std::vector<const Vertices*> example_ptrs;
  for (size_t i = 0; i < examples.size(); ++i) {
    if (examples[i].rows() < body_vertices.rows() || !examples[i].allFinite()) {
      throw Error("buildTrackingTopology: example " + std::to_string(i) + " has " +
                  std::to_string(examples[i].rows()) + " rows or non-finite ones, the body " +
                  std::to_string(body_vertices.rows()));
    }
    example_ptrs.push_back(&examples[i]);
  }
  const int nv = static_cast<int>(body_vertices.rows());
  if (nv == 0 || body_triangles.rows() == 0) {
    throw Error("buildTrackingTopology: empty mesh");
  }
  if (body_triangles.minCoeff() < 0 || body_triangles.maxCoeff() >= nv) {
    throw Error("buildTrackingTopology: triangle index out of range (" + std::to_string(nv) +
                " vertices)");
  }
  if (!body_vertices.allFinite()) throw Error("buildTrackingTopology: non-finite vertex");

  const FullMesh full = fullMesh(nv, body_triangles);
  std::vector<float> positions(static_cast<size_t>(nv) * 3);
  for (int i = 0; i < nv * 3; ++i) positions[i] = static_cast<float>(body_vertices.data()[i]);
  std::vector<unsigned> indices(body_triangles.size());
  for (int i = 0; i < body_triangles.size(); ++i) {
    indices[i] = static_cast<unsigned>(body_triangles.data()[i]);
  }

  const MeshQuality input = measureMeshQuality(body_vertices, body_triangles);
  if (!sameTopology(input, input)) {
    throw Error("buildTrackingTopology: the mesh is not a consistently oriented manifold (" +
                std::to_string(input.non_manifold_edges) + " non-manifold edges, " +
                std::to_string(input.non_manifold_vertices) + " non-manifold vertices)");
  }

  const std::vector<Tri> best =
      simplifyAndRepair(body_vertices, example_ptrs, full, positions, indices, input, options);
  if (best.empty()) {
    throw Error("buildTrackingTopology: meshoptimizer gave no manifold mesh near " +
                std::to_string(options.target_vertices) + " vertices");
  }

  return compactTopology(best, nv);
}

void writeTopology(std::ostream& out, const TrackingTopology& topology) {
  writeTag(out, kTag);
  writeU32(out, static_cast<uint32_t>(topology.full_vertex_count));
  writeU32(out, static_cast<uint32_t>(topology.full_vertex.size()));
  writeU32(out, static_cast<uint32_t>(topology.triangles.rows()));
  for (const int v : topology.full_vertex) writeU32(out, static_cast<uint32_t>(v));
  for (int t = 0; t < topology.triangles.rows(); ++t) {
    for (int k = 0; k < 3; ++k) writeU32(out, static_cast<uint32_t>(topology.triangles(t, k)));
  }
  if (!out) throw Error("writeTopology: write failed");
}

TrackingTopology readTopology(std::istream& in, const std::string& what) {
  readTag(in, kTag, what);
  constexpr int kLimit = 1 << 26;
  TrackingTopology topology;
  topology.full_vertex_count = getCount(in, what, "full vertex count", kLimit);
  const int vertices = getCount(in, what, "vertex count", topology.full_vertex_count);
  // A triangle mesh over V vertices has fewer than 4 V triangles.
  const int triangles = getCount(in, what, "triangle count", vertices > 0 ? 4 * vertices + 16 : 0);
  topology.full_vertex.reserve(std::min(vertices, 1 << 20));
  for (int i = 0; i < vertices; ++i) {
    topology.full_vertex.push_back(
        getCount(in, what, "full vertex", topology.full_vertex_count - 1));
    if (i > 0 && topology.full_vertex[i] <= topology.full_vertex[i - 1]) {
      throw Error(what + ": tracking topology full vertices not increasing at " +
                  std::to_string(i));
    }
  }
  std::vector<int> corners;
  corners.reserve(std::min(3 * triangles, 1 << 20));
  for (int i = 0; i < 3 * triangles; ++i) {
    corners.push_back(getCount(in, what, "triangle corner", std::max(0, vertices - 1)));
  }
  topology.triangles = Eigen::Map<const Triangles>(corners.data(), triangles, 3);
  return topology;
}

}  // namespace embody
