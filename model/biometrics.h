// Body measurements ("biometrics") from the shape the tracker estimates, two ways:
//  - measured directly on a rest-pose mesh of the tracking topology (model/topology.h),
//    which is what the bilinear model synthesises: measureBody (body/measure.h) needs
//    the full 13380-vertex body and its skeleton, the tracking mesh has neither;
//  - predicted from the shape coefficients by an affine regressor, the seed paper's
//    route (Hasler et al., CVPR 2010: "a linear regressor gives height, weight and other
//    measures from shape"), which costs a k-vector product instead of a mesh.
// Units: metres, m^3 and kilograms everywhere. Axes as in core/mesh.h: y up, the person
// faces +z, the person's left is +x.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "core/body_measurements.h"
#include "core/mesh.h"

namespace embody {

// Tracking-vertex ids that stand in for the landmarks measureBody reads from the full
// body and its skeleton. Girths are placed by the same landmarks as measureBody's, and
// the loops of a section are told apart by the mesh's connectivity instead of by bone
// chains: below a horizontal plane, a hanging hand stays connected to its arm only, a leg
// to its foot, the torso to the crotch (see measureTrackingBody).
struct TrackingLandmarks {
  int nipple_left = -1;  // kNippleVertexLeft / Right: the chest plane
  int nipple_right = -1;
  int navel = -1;  // kNavelVertex: the waist plane
  // The lowest front-to-back midline vertex (the perineum between the legs): the lower
  // end of the buttocks search, and the vertex whose piece of the mesh below a plane is
  // the torso.
  int crotch = -1;
  // Vertices of largest / smallest x (the middle fingertips; the rest A-pose holds the
  // arms out to the sides): the piece of mesh holding one is an arm.
  int hand_left = -1;
  int hand_right = -1;
  // The lowest vertex on each side (a sole): below the crotch, a leg is its foot's piece.
  int foot_left = -1;
  int foot_right = -1;

  // {"nipple_left": id, ...}, every field by name. fromJson throws embody::Error naming
  // the field that is missing or not a non-negative integer.
  nlohmann::json toJson() const;
  static TrackingLandmarks fromJson(const nlohmann::json& j);
  bool operator==(const TrackingLandmarks&) const = default;
};

// measureBody's measurements, on a rest-pose (A-pose) mesh of the tracking topology,
// without a skeleton. `vertices`: #V x 3 (e.g. TrackingTopology::select of a shaped
// body, or BilinearModel::synthesize in the rest pose); `triangles` the topology's.
// As measureBody, except where its definitions read bones:
//  - height: y extent of the vertices the triangles use; volume: closedMeshVolume() of
//    the mesh, holes capped; weight: kBodyDensityKgPerM3 x volume.
//  - chest / waist: the convex hull of the torso's loop at the mean y of the nipple
//    landmarks / at the navel's y. The torso's loop is the largest of those whose part of
//    the mesh below the plane holds the crotch (an arm's loop bounds its hand's part).
//    When the hands' part is the crotch's (the plane runs through an armpit), the chest
//    plane is lowered in 5 mm steps, by at most 10 cm, as measureBody does.
//  - hip: at the y of the lowest-z vertex of the torso-and-legs part below the navel's
//    plane, between the crotch and the navel (measureBody searches from the knees within
//    the hip joints' width; docs/experiments.md has where the buttocks' most posterior
//    point was found). The hull of every loop whose part holds the
//    crotch or a foot: hands hanging beside the thighs are left out, and so are breasts
//    or a belly hanging down to that level as loops of their own (measureBody counts
//    those as torso).
// The tracking mesh is a decimation of the full body, so the figures run slightly below
// measureBody's (a dropped crown or sole vertex; chords through a convex body; the
// nipple is not a tracking vertex); docs/experiments.md has the comparison.
// Throws embody::Error on an empty mesh, an index or landmark out of range, a non-finite
// vertex, landmarks in the wrong order (the nipples must be above the navel, the navel
// above the crotch: landmarks of another topology), or a mesh that capping cannot close
// (inconsistently oriented or non-manifold).
BodyMeasurements measureTrackingBody(const Vertices& vertices, const Triangles& triangles,
                                     const TrackingLandmarks& landmarks);

// An affine map from shape coefficients x (k) to the six measurements height_m,
// weight_kg, volume_m3, chest_girth_m, waist_girth_m, hip_girth_m; predict() leaves the
// plane levels at 0. Each output is fitted on its own, by ridge regression:
//   min over b, w of  1/n sum_i (y_i - b - w.x_i)^2 + lambda |w|^2,
//   lambda = ridge x (the mean variance of x's coordinates over the samples),
// so the ridge is relative and does not change with the scale of x; the intercept b is not
// penalised (the prediction at the samples' mean x is their mean y for any ridge).
// Directions of x whose variance is far above lambda are fitted by least squares, those
// far below it are ignored: the default only tames directions the samples barely span
// (n <= k, or coefficients that are nearly dependent); with ridge 0 the minimum-norm
// least-squares solution. Solved in double through the SVD of the centred samples.
class MeasurementRegressor {
 public:
  static constexpr double kDefaultRidge = 1e-9;

  // X: n x k, one sample's coefficients a row; truth: n measurements. Throws
  // embody::Error on n < 2, k < 1, truth.size() != n, a non-finite entry of X or of a
  // fitted field, or a negative or non-finite ridge.
  static MeasurementRegressor fit(const Eigen::MatrixXd& X,
                                  const std::vector<BodyMeasurements>& truth,
                                  double ridge = kDefaultRidge);

  // Throws embody::Error on an empty regressor, x of a size other than inputSize(), or a
  // non-finite x.
  BodyMeasurements predict(const Eigen::VectorXd& x) const;

  // The stature's row of the affine map: predict(x).height_m == heightIntercept() +
  // heightWeights().dot(x). Empty (and 0) for an empty regressor.
  double heightIntercept() const { return empty() ? 0.0 : intercept_(0); }
  Eigen::VectorXd heightWeights() const {
    return empty() ? Eigen::VectorXd() : Eigen::VectorXd(weights_.row(0).transpose());
  }

  int inputSize() const { return static_cast<int>(weights_.cols()); }
  bool empty() const { return weights_.cols() == 0; }

  // {"input_size": k, "ridge": r, "fields": {"height_m": {"intercept": b, "weights":
  // [k numbers]}, ...}}, every field by name; doubles print exactly (17 digits), so the
  // round trip is exact. An empty regressor is {"input_size": 0}. fromJson throws
  // embody::Error naming the field that is missing, not a finite number, or of a length
  // other than input_size.
  nlohmann::json toJson() const;
  static MeasurementRegressor fromJson(const nlohmann::json& j);

 private:
  Eigen::MatrixXd weights_;    // 6 x k, rows in the order above
  Eigen::VectorXd intercept_;  // 6
  double ridge_ = 0;           // as fitted; kept for the record
};

// Measurements as databases store them (DatabaseSubject::measurements_json):
// {"height_m", "weight_kg", "volume_m3", "chest_girth_m", "waist_girth_m", "hip_girth_m"}.
nlohmann::json measurementsToJson(const BodyMeasurements& m);
// Throws embody::Error naming `what` and the field on a missing or non-numeric field.
BodyMeasurements measurementsFromJson(const nlohmann::json& j, const std::string& what);

}  // namespace embody
