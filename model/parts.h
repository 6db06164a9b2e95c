// Body parts found from data: triangles clustered by how they move, for the part-wise
// pose PCA of the bilinear model (model/bilinear_model.h). No skeleton and no labels:
// a triangle's feature vector is whatever the caller measured of its motion (the
// bilinear model passes each triangle's pose rotations across training samples), and
// the clustering keeps each part one edge-connected region of the mesh.
//
// Algorithm (deterministic from the seed):
//  1. k-means on the feature vectors, k-means++ initialisation (Arthur and Vassilvitskii,
//     SODA 2007) from a generator seeded by PartOptions::seed, Lloyd iterations until
//     no label changes (or kmeans_iterations); an emptied cluster is re-seeded at the
//     triangle farthest from its centre.
//  2. smoothing_rounds of neighbour majority: a triangle whose edge neighbours agree on
//     another part (at least two of its three) joins it.
//  3. connectivity: each part's edge-connected components are found; a part's largest
//     component keeps it, and every other component of at least min_part_fraction *
//     F / parts triangles becomes a part of its own (k-means may put the two forearms in
//     one cluster when they move alike); smaller ones, and whole parts below that size,
//     join the neighbouring part they share most edges with.
//     Merging can leave fewer parts than asked for (k-means spends clusters on small,
//     fast-moving regions such as fingers, which then merge): while there are fewer
//     than PartOptions::parts, the part of largest feature scatter is split by 2-means
//     on its own triangles (bisecting k-means, Steinbach, Karypis and Kumar, KDD
//     workshop 2000), smoothed and cleaned up as above; a split the clean-up undoes is
//     not tried again on that part.
//  4. parts are renumbered 0..K-1 in the order of their lowest triangle index.
// K is PartOptions::parts unless no part can be split further (fewer), or step 3 made
// separate parts of one cluster's distant regions (more).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "core/mesh.h"

namespace embody {

// The (up to three) triangles sharing an edge with each triangle, -1 for a boundary
// edge; at a non-manifold edge (more than two triangles) each pair is connected as far
// as three slots allow. neighbours[k][e] is across edge e = (corner e, corner e+1).
std::vector<std::array<int, 3>> triangleNeighbours(const Triangles& triangles);

// Edge-connected components of the triangles with equal labels: component[k] in
// 0..count-1. With all labels equal, the mesh's connected components.
std::vector<int> labelComponents(const std::vector<std::array<int, 3>>& neighbours,
                                 const std::vector<int>& labels, int* count);

struct PartOptions {
  int parts = 24;                   // k of k-means
  uint64_t seed = 1;                // k-means++ initialisation
  int kmeans_iterations = 100;      // Lloyd iterations at most
  int smoothing_rounds = 4;         // neighbour-majority rounds
  double min_part_fraction = 0.25;  // of the average part size F / parts
  void Check() const;               // throws embody::Error on a value out of range
};

// Part labels (#F, 0..K-1) of the triangles. features: #F x dims, one row per triangle
// (finite). Throws embody::Error when the row count differs from the triangles', or when
// there are fewer triangles than parts.
std::vector<int> clusterTriangles(const Eigen::MatrixXf& features, const Triangles& triangles,
                                  const PartOptions& options);

}  // namespace embody
