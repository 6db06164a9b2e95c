// A keypoint regressor: each named keypoint (e.g. COCO's body joints, body/keypoints.h)
// a fixed weighted mean of mesh vertices, like SMPL's J_regressor, so a fitter can
// constrain sum_i w_i v_i of the model's mesh. Weights are non-negative and sum to 1:
// the regressed point moves with any rotation and translation of the mesh and stays in
// the convex hull of its vertices. Learned by least squares on the simplex over
// (mesh, keypoint truth) pairs in many poses, so one set of weights holds in every pose.
// Metres, the meshes' frame.
#pragma once

#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

#include "core/mesh.h"

namespace embody {

struct KeypointRegressorOptions {
  // Vertices a keypoint may use: the `candidates` nearest to it on average over the
  // training pairs (looked at on up to `selection_samples` evenly spaced pairs); 96
  // measured best on the tests' database (docs/bilinear-model.md).
  int candidates = 96;
  int selection_samples = 256;
  // Tikhonov weight towards small (spread) weights, relative to the normal matrix's mean
  // diagonal: it keeps the fit from resting on a few vertices that happen to fit the
  // training bodies.
  double ridge = 1e-3;
  void Check() const;  // throws embody::Error naming the field
};

struct KeypointRegressor {
  std::vector<std::string> names;
  // weights[k]: (vertex, weight) pairs of keypoint k, vertices increasing, weights > 0
  // summing to 1.
  std::vector<std::vector<std::pair<int, double>>> weights;

  bool empty() const { return names.empty(); }
  int size() const { return static_cast<int>(names.size()); }
  // sum_i w_i mesh(i); throws embody::Error when k is out of range or the mesh has too
  // few vertices.
  Eigen::Vector3d apply(const Vertices& mesh, int k) const;
  // Throws embody::Error starting with `what` unless names are unique and non-empty,
  // there is one weight list per name, each non-empty, its vertices increasing and below
  // vertex_count, its weights finite and >= 0 and their sum within 1e-9 of 1.
  void check(int vertex_count, const std::string& what) const;
};

// Fits the regressor on pairs (meshes[n], truth[n]): meshes of one topology (#V x 3),
// truth K x 3 with K = names.size(). Throws embody::Error on no pairs, mismatched sizes
// or bad options.
KeypointRegressor fitKeypointRegressor(const std::vector<std::string>& names,
                                       const std::vector<const Vertices*>& meshes,
                                       const std::vector<const Vertices*>& truth,
                                       const KeypointRegressorOptions& options = {});

// min_w 1/2 w^T G w - c^T w subject to w >= 0 and sum(w) = 1, for G symmetric positive
// definite (n x n): an active-set method (Lawson-Hanson's, with the equality kept by a
// Lagrange multiplier), exact up to rounding. Returns the weights (n).
Eigen::VectorXd simplexLeastSquares(const Eigen::MatrixXd& G, const Eigen::VectorXd& c);

}  // namespace embody
