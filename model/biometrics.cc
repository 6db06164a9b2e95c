#include "model/biometrics.h"

#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>
#include <string>

#include "core/error.h"
#include "core/mesh_geometry.h"
#include "core/union_find.h"

namespace embody {
namespace {

using json = nlohmann::json;
using Point2 = Eigen::Vector2d;
using Loop = std::vector<Point2>;

// ---- Landmarks ------------------------------------------------------------------------

struct LandmarkField {
  const char* name;
  int TrackingLandmarks::*member;
};
constexpr std::array<LandmarkField, 8> kLandmarkFields = {{
    {"nipple_left", &TrackingLandmarks::nipple_left},
    {"nipple_right", &TrackingLandmarks::nipple_right},
    {"navel", &TrackingLandmarks::navel},
    {"crotch", &TrackingLandmarks::crotch},
    {"hand_left", &TrackingLandmarks::hand_left},
    {"hand_right", &TrackingLandmarks::hand_right},
    {"foot_left", &TrackingLandmarks::foot_left},
    {"foot_right", &TrackingLandmarks::foot_right},
}};

// ---- Pieces of a mesh below a plane ---------------------------------------------------

// Connected components of the vertices strictly below y (as horizontalSection, a vertex on
// the plane counts as above), joined by the triangles' edges.
class BelowPlane {
 public:
  BelowPlane(const Vertices& vertices, const Triangles& triangles, double y)
      : vertices_(vertices), y_(y), pieces_(static_cast<int>(vertices.rows())) {
    for (int t = 0; t < triangles.rows(); ++t) {
      for (int c = 0; c < 3; ++c) {
        const int a = triangles(t, c), b = triangles(t, (c + 1) % 3);
        const bool below_a = vertices(a, 1) < y, below_b = vertices(b, 1) < y;
        if (below_a && below_b) {
          // attach, not unite: the majority vote in piece(loop) breaks ties by label.
          pieces_.attach(a, b);
        } else if (below_a != below_b) {
          // Where the plane crosses the edge, computed from the lower end as
          // horizontalSection does, and which piece that lower end is in.
          const int lo = below_a ? a : b, hi = below_a ? b : a;
          const double s = (y - vertices(lo, 1)) / (vertices(hi, 1) - vertices(lo, 1));
          crossings_.push_back({{vertices(lo, 0) + s * (vertices(hi, 0) - vertices(lo, 0)),
                                 vertices(lo, 2) + s * (vertices(hi, 2) - vertices(lo, 2))},
                                lo});
        }
      }
    }
  }

  // The piece of vertex v, or -1 when v is not below the plane.
  int piece(int v) { return vertices_(v, 1) < y_ ? find(v) : -1; }

  // The piece a section loop bounds: the majority over its points of the piece of the
  // crossed edge's lower end.
  int piece(const Loop& loop) {
    std::vector<int> votes;
    votes.reserve(loop.size());
    for (const Point2& p : loop) {
      double best = std::numeric_limits<double>::infinity();
      int best_vertex = -1;
      for (const Crossing& c : crossings_) {
        const double d = (c.point - p).squaredNorm();
        if (d < best) {
          best = d;
          best_vertex = c.lower;
        }
      }
      if (best_vertex >= 0) votes.push_back(find(best_vertex));
    }
    if (votes.empty()) return -1;
    std::sort(votes.begin(), votes.end());
    int winner = votes[0], winner_count = 0;
    for (size_t i = 0; i < votes.size();) {
      size_t j = i;
      while (j < votes.size() && votes[j] == votes[i]) ++j;
      if (static_cast<int>(j - i) > winner_count) {
        winner = votes[i];
        winner_count = static_cast<int>(j - i);
      }
      i = j;
    }
    return winner;
  }

 private:
  struct Crossing {
    Point2 point;
    int lower;
  };
  int find(int v) { return pieces_.find(v); }
  const Vertices& vertices_;
  double y_;
  UnionFind pieces_;
  std::vector<Crossing> crossings_;
};

struct TorsoSection {
  double perimeter = 0;
  bool arm_joined = false;  // a hand's piece below the plane is the torso's
};

TorsoSection torsoSection(const Vertices& vertices, const Triangles& triangles,
                          const TrackingLandmarks& landmarks, double y, const char* what) {
  const auto loops = horizontalSection(vertices, triangles, y);
  BelowPlane below(vertices, triangles, y);
  const int torso = below.piece(landmarks.crotch);
  int best = -1;
  double best_area = -1;
  for (size_t i = 0; i < loops.size(); ++i) {
    if (torso < 0 || below.piece(loops[i]) != torso) continue;
    const double area = std::abs(polygonSignedArea(loops[i]));
    if (area > best_area) {
      best = static_cast<int>(i);
      best_area = area;
    }
  }
  if (best < 0) {
    throw Error(std::string("measureTrackingBody: no section of the torso at the ") + what +
                " (y = " + std::to_string(y) +
                " m); is this a rest-pose mesh of the landmarks' topology?");
  }
  TorsoSection section;
  section.perimeter = convexHullPerimeter(loops[best]);
  section.arm_joined =
      below.piece(landmarks.hand_left) == torso || below.piece(landmarks.hand_right) == torso;
  return section;
}

double hipGirth(const Vertices& vertices, const Triangles& triangles,
                const TrackingLandmarks& landmarks, double y) {
  const auto loops = horizontalSection(vertices, triangles, y);
  BelowPlane below(vertices, triangles, y);
  std::vector<int> keep;
  for (int v : {landmarks.crotch, landmarks.foot_left, landmarks.foot_right}) {
    if (const int p = below.piece(v); p >= 0) keep.push_back(p);
  }
  std::vector<Point2> points;
  for (const Loop& loop : loops) {
    const int p = below.piece(loop);
    if (std::find(keep.begin(), keep.end(), p) == keep.end()) continue;  // a hand
    points.insert(points.end(), loop.begin(), loop.end());
  }
  if (points.empty()) {
    throw Error("measureTrackingBody: no section of the hips at y = " + std::to_string(y) +
                " m; is this a rest-pose mesh of the landmarks' topology?");
  }
  return convexHullPerimeter(points);
}

// ---- Regressor ------------------------------------------------------------------------

constexpr int kOutputs = 6;
constexpr std::array<const char*, kOutputs> kOutputNames = {
    "height_m", "weight_kg", "volume_m3", "chest_girth_m", "waist_girth_m", "hip_girth_m"};

std::array<double, kOutputs> outputsOf(const BodyMeasurements& m) {
  return {m.height_m, m.weight_kg, m.volume_m3, m.chest_girth_m, m.waist_girth_m, m.hip_girth_m};
}

BodyMeasurements measurementsOf(const Eigen::VectorXd& y) {
  BodyMeasurements m;
  m.height_m = y(0);
  m.weight_kg = y(1);
  m.volume_m3 = y(2);
  m.chest_girth_m = y(3);
  m.waist_girth_m = y(4);
  m.hip_girth_m = y(5);
  return m;
}

// A JSON integer in [0, INT_MAX], or -1.
int nonNegativeInt(const json& j) {
  if (j.is_number_unsigned()) {
    const auto v = j.get<uint64_t>();
    return v <= static_cast<uint64_t>(std::numeric_limits<int>::max()) ? static_cast<int>(v) : -1;
  }
  if (j.is_number_integer()) {  // signed storage (what an int is stored as)
    const auto v = j.get<int64_t>();
    return v >= 0 && v <= std::numeric_limits<int>::max() ? static_cast<int>(v) : -1;
  }
  return -1;
}

double finiteNumber(const json& j, const std::string& where) {
  if (!j.is_number()) throw Error("MeasurementRegressor JSON: " + where + " is not a number");
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw Error("MeasurementRegressor JSON: " + where + " is not finite");
  return v;
}

}  // namespace

// ---- Landmarks ------------------------------------------------------------------------

json TrackingLandmarks::toJson() const {
  json j = json::object();
  for (const LandmarkField& f : kLandmarkFields) j[f.name] = this->*f.member;
  return j;
}

TrackingLandmarks TrackingLandmarks::fromJson(const json& j) {
  if (!j.is_object()) throw Error("TrackingLandmarks JSON: not an object");
  TrackingLandmarks l;
  for (const LandmarkField& f : kLandmarkFields) {
    const auto it = j.find(f.name);
    if (it == j.end())
      throw Error(std::string("TrackingLandmarks JSON: no field '") + f.name + "'");
    const int id = nonNegativeInt(*it);
    if (id < 0) {
      throw Error(std::string("TrackingLandmarks JSON: '") + f.name + "' is " + it->dump() +
                  ", not a vertex id (a non-negative integer)");
    }
    l.*f.member = id;
  }
  return l;
}

// ---- Measurement ------------------------------------------------------------------------

BodyMeasurements measureTrackingBody(const Vertices& vertices, const Triangles& triangles,
                                     const TrackingLandmarks& landmarks) {
  const int n = static_cast<int>(vertices.rows());
  if (n == 0 || triangles.rows() == 0) {
    throw Error("measureTrackingBody: empty mesh (" + std::to_string(n) + " vertices, " +
                std::to_string(triangles.rows()) + " triangles)");
  }
  for (int t = 0; t < triangles.rows(); ++t) {
    for (int c = 0; c < 3; ++c) {
      if (triangles(t, c) < 0 || triangles(t, c) >= n) {
        throw Error("measureTrackingBody: triangle " + std::to_string(t) + " uses vertex " +
                    std::to_string(triangles(t, c)) + ", outside the " + std::to_string(n) +
                    " vertices");
      }
    }
  }
  for (int v = 0; v < n; ++v) {
    if (!vertices.row(v).allFinite()) {
      throw Error("measureTrackingBody: vertex " + std::to_string(v) + " is not finite");
    }
  }
  for (const LandmarkField& f : kLandmarkFields) {
    const int id = landmarks.*f.member;
    if (id < 0 || id >= n) {
      throw Error(std::string("measureTrackingBody: landmark ") + f.name + " = " +
                  std::to_string(id) + " is outside the " + std::to_string(n) + " vertices");
    }
  }
  const double nipples_y =
      0.5 * (vertices(landmarks.nipple_left, 1) + vertices(landmarks.nipple_right, 1));
  const double navel_y = vertices(landmarks.navel, 1);
  const double crotch_y = vertices(landmarks.crotch, 1);
  if (!(nipples_y > navel_y && navel_y > crotch_y)) {
    throw Error("measureTrackingBody: the landmarks do not fit this mesh (nipples at y = " +
                std::to_string(nipples_y) + ", navel " + std::to_string(navel_y) + ", crotch " +
                std::to_string(crotch_y) +
                " m; expected that order from the top): landmarks of another topology, or not "
                "a standing rest pose?");
  }

  BodyMeasurements m;
  m.height_m = usedHeight(vertices, triangles);

  // Sections are cut from the capped mesh too: a loop through an uncapped hole would not
  // close and horizontalSection would drop it. The caps' vertices come after the mesh's,
  // so the landmarks keep their ids.
  const Mesh closed = closeHoles(vertices, triangles);
  try {
    m.volume_m3 = closedMeshVolume(closed.vertices, closed.triangles);
  } catch (const Error& e) {
    throw Error(std::string("measureTrackingBody: ") + e.what());
  }
  m.weight_kg = kBodyDensityKgPerM3 * m.volume_m3;
  const Vertices& cv = closed.vertices;
  const Triangles& ct = closed.triangles;

  // Chest at the nipples, moved down while the plane would run through an armpit.
  m.chest_girth_m =
      lowerChestPlane(
          nipples_y, [&](double y) { return torsoSection(cv, ct, landmarks, y, "nipples"); },
          m.chest_level_y_m)
          .perimeter;

  m.waist_level_y_m = navel_y;
  m.waist_girth_m = torsoSection(cv, ct, landmarks, navel_y, "navel").perimeter;

  // Buttocks: the most posterior vertex of the torso and legs between crotch and navel.
  {
    BelowPlane below(cv, ct, navel_y);
    const int lower_body = below.piece(landmarks.crotch);
    double back_z = std::numeric_limits<double>::infinity();
    m.hip_level_y_m = crotch_y;
    for (int v = 0; v < n; ++v) {
      const double y = vertices(v, 1);
      if (y < crotch_y || y >= navel_y || vertices(v, 2) >= back_z) continue;
      if (below.piece(v) != lower_body) continue;  // a hand or a forearm
      back_z = vertices(v, 2);
      m.hip_level_y_m = y;
    }
  }
  m.hip_girth_m = hipGirth(cv, ct, landmarks, m.hip_level_y_m);
  return m;
}

// ---- Regressor ------------------------------------------------------------------------

MeasurementRegressor MeasurementRegressor::fit(const Eigen::MatrixXd& X,
                                               const std::vector<BodyMeasurements>& truth,
                                               double ridge) {
  const Eigen::Index n = X.rows(), k = X.cols();
  if (n < 2) {
    throw Error("MeasurementRegressor::fit: " + std::to_string(n) +
                " samples; an affine fit needs at least 2");
  }
  if (k < 1) throw Error("MeasurementRegressor::fit: the samples have no coefficients (k = 0)");
  if (static_cast<Eigen::Index>(truth.size()) != n) {
    throw Error("MeasurementRegressor::fit: X has " + std::to_string(n) + " rows but there are " +
                std::to_string(truth.size()) + " measurements");
  }
  if (!std::isfinite(ridge) || ridge < 0) {
    throw Error("MeasurementRegressor::fit: ridge " + std::to_string(ridge) +
                " is not a finite non-negative number");
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!X.row(i).allFinite()) {
      throw Error("MeasurementRegressor::fit: row " + std::to_string(i) + " of X is not finite");
    }
  }
  Eigen::MatrixXd Y(n, kOutputs);
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto values = outputsOf(truth[i]);
    for (int o = 0; o < kOutputs; ++o) {
      if (!std::isfinite(values[o])) {
        throw Error("MeasurementRegressor::fit: measurement " + std::to_string(i) + "'s " +
                    kOutputNames[o] + " is not finite");
      }
      Y(i, o) = values[o];
    }
  }
  const Eigen::RowVectorXd mean_x = X.colwise().mean(), mean_y = Y.colwise().mean();
  const Eigen::MatrixXd Xc = X.rowwise() - mean_x, Yc = Y.rowwise() - mean_y;
  // (Xc^T Xc / n + lambda) w = Xc^T yc / n, through Xc = U S V^T:
  // w = V diag(s / (s^2 + n lambda)) U^T yc.
  const double lambda = ridge * Xc.squaredNorm() / static_cast<double>(n * k);
  const Eigen::BDCSVD<Eigen::MatrixXd> svd(Xc, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd& s = svd.singularValues();
  const double cutoff = (s.size() > 0 ? s(0) : 0.0) * static_cast<double>(std::max(n, k)) *
                        std::numeric_limits<double>::epsilon();
  Eigen::VectorXd gain = Eigen::VectorXd::Zero(s.size());
  for (Eigen::Index i = 0; i < s.size(); ++i) {
    if (s(i) > cutoff) gain(i) = s(i) / (s(i) * s(i) + static_cast<double>(n) * lambda);
  }
  const Eigen::MatrixXd Wt = svd.matrixV() * gain.asDiagonal() * (svd.matrixU().transpose() * Yc);

  MeasurementRegressor r;
  r.weights_ = Wt.transpose();
  r.intercept_ = (mean_y - mean_x * Wt).transpose();
  r.ridge_ = ridge;
  return r;
}

BodyMeasurements MeasurementRegressor::predict(const Eigen::VectorXd& x) const {
  if (empty()) throw Error("MeasurementRegressor::predict: the regressor is empty (not fitted)");
  if (x.size() != weights_.cols()) {
    throw Error("MeasurementRegressor::predict: x has " + std::to_string(x.size()) +
                " coefficients, the regressor takes " + std::to_string(weights_.cols()));
  }
  if (!x.allFinite()) throw Error("MeasurementRegressor::predict: x is not finite");
  return measurementsOf(intercept_ + weights_ * x);
}

json MeasurementRegressor::toJson() const {
  json j = json::object();
  j["input_size"] = inputSize();
  if (empty()) return j;
  j["ridge"] = ridge_;
  json fields = json::object();
  for (int o = 0; o < kOutputs; ++o) {
    json w = json::array();
    for (Eigen::Index c = 0; c < weights_.cols(); ++c) w.push_back(weights_(o, c));
    fields[kOutputNames[o]] = {{"intercept", intercept_(o)}, {"weights", std::move(w)}};
  }
  j["fields"] = std::move(fields);
  return j;
}

MeasurementRegressor MeasurementRegressor::fromJson(const json& j) {
  if (!j.is_object()) throw Error("MeasurementRegressor JSON: not an object");
  const auto size_it = j.find("input_size");
  if (size_it == j.end()) throw Error("MeasurementRegressor JSON: no field 'input_size'");
  const int k = nonNegativeInt(*size_it);
  if (k < 0) {
    throw Error("MeasurementRegressor JSON: input_size is " + size_it->dump() +
                ", not a non-negative integer");
  }
  MeasurementRegressor r;
  if (k == 0) return r;
  const auto ridge_it = j.find("ridge");
  r.ridge_ = ridge_it == j.end() ? 0.0 : finiteNumber(*ridge_it, "ridge");
  const auto fields_it = j.find("fields");
  if (fields_it == j.end() || !fields_it->is_object()) {
    throw Error("MeasurementRegressor JSON: no object 'fields'");
  }
  r.weights_.resize(kOutputs, k);
  r.intercept_.resize(kOutputs);
  for (int o = 0; o < kOutputs; ++o) {
    const std::string name = std::string("fields.") + kOutputNames[o];
    const auto f = fields_it->find(kOutputNames[o]);
    if (f == fields_it->end() || !f->is_object()) {
      throw Error("MeasurementRegressor JSON: no object '" + name + "'");
    }
    const auto b = f->find("intercept");
    if (b == f->end()) throw Error("MeasurementRegressor JSON: no field '" + name + ".intercept'");
    r.intercept_(o) = finiteNumber(*b, name + ".intercept");
    const auto w = f->find("weights");
    if (w == f->end() || !w->is_array()) {
      throw Error("MeasurementRegressor JSON: no array '" + name + ".weights'");
    }
    if (static_cast<int>(w->size()) != k) {
      throw Error("MeasurementRegressor JSON: " + name + ".weights has " +
                  std::to_string(w->size()) + " numbers, input_size is " + std::to_string(k));
    }
    for (int c = 0; c < k; ++c) {
      r.weights_(o, c) = finiteNumber((*w)[c], name + ".weights[" + std::to_string(c) + "]");
    }
  }
  return r;
}

nlohmann::json measurementsToJson(const BodyMeasurements& m) {
  return {{"height_m", m.height_m},           {"weight_kg", m.weight_kg},
          {"volume_m3", m.volume_m3},         {"chest_girth_m", m.chest_girth_m},
          {"waist_girth_m", m.waist_girth_m}, {"hip_girth_m", m.hip_girth_m}};
}

BodyMeasurements measurementsFromJson(const nlohmann::json& j, const std::string& what) {
  BodyMeasurements m;
  const auto field = [&](const char* name, double& out) {
    if (!j.is_object() || !j.contains(name) || !j[name].is_number()) {
      throw Error(what + ": measurements lack a number '" + name + "'");
    }
    out = j[name].get<double>();
  };
  field("height_m", m.height_m);
  field("weight_kg", m.weight_kg);
  field("volume_m3", m.volume_m3);
  field("chest_girth_m", m.chest_girth_m);
  field("waist_girth_m", m.waist_girth_m);
  field("hip_girth_m", m.hip_girth_m);
  return m;
}

}  // namespace embody
