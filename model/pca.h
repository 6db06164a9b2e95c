// Principal component analysis of a sample matrix, for the shape and pose bases of the
// bilinear model (model/bilinear_model.h). Rows are samples, columns dimensions; the
// caller centres (and weighs) the samples, about any centre it likes: the result is the
// best rank-k subspace for the rows as given, i.e. the leading eigenvectors of the
// second-moment matrix X^T X / n (the sample covariance when the rows are centred on
// their mean).
//
// Two algorithms, chosen by size:
//  - exact: the eigen-decomposition of the smaller of X^T X (d x d) and the Gram matrix
//    X X^T (n x n; the basis is then X^T u / sqrt(lambda)), when min(n, d) is at most
//    PcaOptions::exact_limit or k is more than a quarter of it;
//  - randomised subspace iteration (Halko, Martinsson and Tropp, "Finding structure with
//    randomness", SIAM Review 53(2), 2011, Alg. 4.4) otherwise: a random d x (k + p)
//    start, q power iterations with re-orthonormalisation, and the exact decomposition of
//    the projected (k + p) x d matrix. Two products with X per iteration, no n x n or
//    d x d matrix; for the leading k components it agrees with the exact basis to well
//    below the model's own error (tests/model/bilinear_model_test.cc compares them).
// Float samples (large pose matrices) are multiplied in float and decomposed in double.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace embody {

struct PcaOptions {
  int components = 10;       // k; capped at min(n, d) and at the numerical rank
  int exact_limit = 1000;    // exact decomposition when min(n, d) <= this
  int power_iterations = 6;  // q of the randomised algorithm
  int oversampling = 10;     // p of the randomised algorithm
  uint64_t seed = 1;         // the random start
  void Check() const;        // throws embody::Error on a value out of range
};

struct PcaResult {
  Eigen::MatrixXd basis;      // d x k, orthonormal columns, by decreasing variance
  Eigen::VectorXd variances;  // k: the variance along each column, lambda_i / n
  double total_variance = 0;  // trace(X^T X) / n: the variance of all d dimensions
  bool exact = true;          // which algorithm ran
  int components() const { return static_cast<int>(basis.cols()); }
  // Fraction of total_variance the k columns hold (1 when total_variance is 0).
  double explained() const;
};

// X: n x d, n >= 1, finite. Components of (numerically) zero variance (below 1e-12 of the
// largest) are dropped, so the result may have fewer than options.components columns.
// Throws embody::Error on an empty matrix.
PcaResult principalComponents(const Eigen::MatrixXd& X, const PcaOptions& options);
PcaResult principalComponents(const Eigen::MatrixXf& X, const PcaOptions& options);

}  // namespace embody
