#include "model/parts.h"

#include <algorithm>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <unordered_map>

#include "core/error.h"
#include "core/random.h"

namespace embody {
namespace {

// Uniform in [0, 1) from 53 bits (core/random.h). std::mt19937_64, not Random: the parts'
// stream is part of the learned model.
double uniform01(std::mt19937_64& gen) { return uniform53(gen); }

// Squared distances of every feature row to one centre.
void distancesTo(const Eigen::MatrixXf& features, const Eigen::RowVectorXf& centre,
                 Eigen::VectorXd& d2) {
  d2.resize(features.rows());
  for (Eigen::Index k = 0; k < features.rows(); ++k) {
    d2(k) = static_cast<double>((features.row(k) - centre).squaredNorm());
  }
}

std::vector<int> kmeans(const Eigen::MatrixXf& features, const PartOptions& options) {
  const int F = static_cast<int>(features.rows());
  const int K = options.parts;
  std::mt19937_64 gen(options.seed);
  Eigen::MatrixXf centres(K, features.cols());
  // k-means++: each next centre drawn with probability proportional to the squared
  // distance to the nearest centre so far.
  Eigen::VectorXd nearest = Eigen::VectorXd::Constant(F, std::numeric_limits<double>::infinity());
  Eigen::VectorXd d2;
  int pick = static_cast<int>(uniform01(gen) * F);
  for (int c = 0; c < K; ++c) {
    centres.row(c) = features.row(pick);
    distancesTo(features, centres.row(c), d2);
    nearest = nearest.cwiseMin(d2);
    const double total = nearest.sum();
    if (!(total > 0)) {  // fewer distinct features than parts: any unused triangle
      pick = (pick + 1) % F;
      continue;
    }
    double u = uniform01(gen) * total;
    pick = F - 1;
    for (int k = 0; k < F; ++k) {
      u -= nearest(k);
      if (u < 0) {
        pick = k;
        break;
      }
    }
  }
  // Lloyd iterations; squared distances as |f|^2 - 2 f.c + |c|^2 by one product.
  std::vector<int> labels(F, -1);
  const Eigen::VectorXf feature_norm2 = features.rowwise().squaredNorm();
  Eigen::MatrixXf cross(F, K);
  Eigen::VectorXd best_d2(F);
  for (int it = 0; it < options.kmeans_iterations; ++it) {
    cross.noalias() = features * centres.transpose();
    const Eigen::VectorXf centre_norm2 = centres.rowwise().squaredNorm();
    bool changed = false;
    for (int k = 0; k < F; ++k) {
      int best = 0;
      float best_d = std::numeric_limits<float>::infinity();
      for (int c = 0; c < K; ++c) {
        const float d = centre_norm2(c) - 2 * cross(k, c);
        if (d < best_d) {
          best_d = d;
          best = c;
        }
      }
      best_d2(k) = std::max(0.0, static_cast<double>(best_d + feature_norm2(k)));
      if (labels[k] != best) {
        labels[k] = best;
        changed = true;
      }
    }
    if (!changed) break;
    centres.setZero();
    std::vector<int> count(K, 0);
    for (int k = 0; k < F; ++k) {
      centres.row(labels[k]) += features.row(k);
      ++count[labels[k]];
    }
    for (int c = 0; c < K; ++c) {
      if (count[c] > 0) {
        centres.row(c) /= static_cast<float>(count[c]);
        continue;
      }
      // An emptied cluster restarts at the triangle worst served by its centre.
      Eigen::Index far = 0;
      best_d2.maxCoeff(&far);
      centres.row(c) = features.row(far);
      best_d2(far) = 0;
    }
  }
  return labels;
}

void smooth(const std::vector<std::array<int, 3>>& neighbours, std::vector<int>& labels,
            int rounds) {
  std::vector<int> next(labels.size());
  for (int r = 0; r < rounds; ++r) {
    bool changed = false;
    for (size_t k = 0; k < labels.size(); ++k) {
      next[k] = labels[k];
      const auto& nb = neighbours[k];
      for (int e = 0; e < 3; ++e) {
        if (nb[e] < 0) continue;
        const int l = labels[nb[e]];
        if (l == labels[k]) continue;
        int agree = 0;
        for (int f = 0; f < 3; ++f) agree += nb[f] >= 0 && labels[nb[f]] == l;
        if (agree >= 2) {
          next[k] = l;
          break;
        }
      }
      changed |= next[k] != labels[k];
    }
    labels.swap(next);
    if (!changed) break;
  }
}

// Step 3 of the header: one connected component per part, none below min_size.
void enforceConnectivity(const std::vector<std::array<int, 3>>& neighbours,
                         std::vector<int>& labels, int min_size) {
  const int F = static_cast<int>(labels.size());
  int next_label = *std::max_element(labels.begin(), labels.end()) + 1;
  for (int pass = 0; pass < F + 1; ++pass) {
    int count = 0;
    const std::vector<int> comp = labelComponents(neighbours, labels, &count);
    std::vector<int> size(count, 0), label_of(count, -1);
    std::vector<std::vector<int>> members(count);
    for (int k = 0; k < F; ++k) {
      ++size[comp[k]];
      label_of[comp[k]] = labels[k];
      members[comp[k]].push_back(k);
    }
    std::map<int, int> largest;  // label -> its largest component
    for (int c = 0; c < count; ++c) {
      auto it = largest.find(label_of[c]);
      if (it == largest.end() || size[c] > size[it->second]) largest[label_of[c]] = c;
    }
    std::vector<int> small;
    bool changed = false;
    for (int c = 0; c < count; ++c) {
      const bool main = largest[label_of[c]] == c;
      if (size[c] >= min_size) {
        if (!main) {  // a sizeable second region: a part of its own
          for (int k : members[c]) labels[k] = next_label;
          ++next_label;
          changed = true;
        }
      } else {
        small.push_back(c);
      }
    }
    // Smallest first, each into the neighbouring label it shares most edges with (labels
    // as updated so far, so every merge joins it to a neighbour: components only fall).
    std::sort(small.begin(), small.end(), [&](int a, int b) {
      return size[a] != size[b] ? size[a] < size[b] : members[a][0] < members[b][0];
    });
    for (int c : small) {
      const int own = labels[members[c][0]];
      std::map<int, int> shared;
      for (int k : members[c]) {
        for (int n : neighbours[k]) {
          if (n >= 0 && labels[n] != own) ++shared[labels[n]];
        }
      }
      if (shared.empty()) continue;  // a whole small connected piece of mesh: keep it
      int best = -1, best_count = -1;
      for (const auto& [l, n] : shared) {
        if (n > best_count) {
          best = l;
          best_count = n;
        }
      }
      for (int k : members[c]) labels[k] = best;
      changed = true;
    }
    if (!changed) return;
  }
}

// Squared scatter of each part's features about its mean.
std::vector<double> partScatter(const Eigen::MatrixXf& features, const std::vector<int>& labels,
                                int count) {
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(count, features.cols());
  std::vector<double> sq(count, 0.0);
  std::vector<int> n(count, 0);
  for (size_t k = 0; k < labels.size(); ++k) {
    sum.row(labels[k]) += features.row(k).cast<double>();
    sq[labels[k]] += features.row(k).cast<double>().squaredNorm();
    ++n[labels[k]];
  }
  for (int q = 0; q < count; ++q) {
    sq[q] = n[q] ? sq[q] - sum.row(q).squaredNorm() / n[q] : 0.0;
  }
  return sq;
}

int relabelCompact(std::vector<int>& labels) {
  std::map<int, int> renumber;
  for (int& l : labels) {
    auto it = renumber.find(l);
    if (it == renumber.end()) it = renumber.emplace(l, static_cast<int>(renumber.size())).first;
    l = it->second;
  }
  return static_cast<int>(renumber.size());
}

// Step 3b: while there are fewer than `target` parts, the part of largest scatter is
// split in two by 2-means on its own triangles (bisecting k-means, Steinbach, Karypis
// and Kumar 2000), then smoothed and made connected as above; a part whose split does
// not survive the clean-up is not tried again.
void bisectToCount(const Eigen::MatrixXf& features,
                   const std::vector<std::array<int, 3>>& neighbours, std::vector<int>& labels,
                   int target, int min_size, const PartOptions& options) {
  std::vector<char> failed;  // by lowest triangle of the part
  failed.assign(labels.size(), 0);
  std::mt19937_64 gen(options.seed ^ 0x6b15ec7ull);
  for (int guard = 0; guard < 4 * target + 16; ++guard) {
    const int count = relabelCompact(labels);
    if (count >= target) return;
    std::vector<int> lowest(count, -1);
    for (size_t k = 0; k < labels.size(); ++k) {
      if (lowest[labels[k]] < 0) lowest[labels[k]] = static_cast<int>(k);
    }
    const std::vector<double> scatter = partScatter(features, labels, count);
    int worst = -1;
    for (int q = 0; q < count; ++q) {
      if (failed[lowest[q]]) continue;
      if (worst < 0 || scatter[q] > scatter[worst]) worst = q;
    }
    if (worst < 0) return;  // nothing left to split
    std::vector<int> members;
    for (size_t k = 0; k < labels.size(); ++k) {
      if (labels[k] == worst) members.push_back(static_cast<int>(k));
    }
    if (static_cast<int>(members.size()) < 2 * min_size) {
      failed[lowest[worst]] = 1;
      continue;
    }
    Eigen::MatrixXf sub(members.size(), features.cols());
    for (size_t i = 0; i < members.size(); ++i) sub.row(i) = features.row(members[i]);
    PartOptions two = options;
    two.parts = 2;
    two.seed = gen();
    const std::vector<int> half = kmeans(sub, two);
    std::vector<int> trial = labels;
    for (size_t i = 0; i < members.size(); ++i) {
      if (half[i] == 1) trial[members[i]] = count;  // a new label
    }
    smooth(neighbours, trial, options.smoothing_rounds);
    enforceConnectivity(neighbours, trial, min_size);
    if (relabelCompact(trial) > count) {
      labels = trial;
    } else {
      failed[lowest[worst]] = 1;
    }
  }
}

}  // namespace

std::vector<std::array<int, 3>> triangleNeighbours(const Triangles& triangles) {
  const int F = static_cast<int>(triangles.rows());
  std::vector<std::array<int, 3>> neighbours(F, {-1, -1, -1});
  // edge (lo, hi) -> the (triangle, edge slot) pairs on it, in triangle order.
  std::unordered_map<uint64_t, std::vector<std::pair<int, int>>> edges;
  edges.reserve(static_cast<size_t>(F) * 2);
  for (int k = 0; k < F; ++k) {
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = triangles(k, e), b = triangles(k, (e + 1) % 3);
      const uint64_t key = (static_cast<uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
      edges[key].push_back({k, e});
    }
  }
  for (const auto& [key, list] : edges) {
    for (size_t i = 0; i + 1 < list.size(); ++i) {
      // A chain over the triangles of the edge (a manifold edge: one pair).
      auto& [k1, e1] = list[i];
      auto& [k2, e2] = list[i + 1];
      if (neighbours[k1][e1] < 0) neighbours[k1][e1] = k2;
      if (neighbours[k2][e2] < 0) neighbours[k2][e2] = k1;
    }
  }
  return neighbours;
}

std::vector<int> labelComponents(const std::vector<std::array<int, 3>>& neighbours,
                                 const std::vector<int>& labels, int* count) {
  const int F = static_cast<int>(labels.size());
  std::vector<int> comp(F, -1), stack;
  int n = 0;
  for (int s = 0; s < F; ++s) {
    if (comp[s] >= 0) continue;
    comp[s] = n;
    stack.push_back(s);
    while (!stack.empty()) {
      const int k = stack.back();
      stack.pop_back();
      for (int m : neighbours[k]) {
        if (m >= 0 && comp[m] < 0 && labels[m] == labels[k]) {
          comp[m] = n;
          stack.push_back(m);
        }
      }
    }
    ++n;
  }
  if (count) *count = n;
  return comp;
}

void PartOptions::Check() const {
  if (parts < 1) throw Error("parts: the part count must be positive");
  if (kmeans_iterations < 1) throw Error("parts: kmeans_iterations must be positive");
  if (smoothing_rounds < 0) throw Error("parts: negative smoothing_rounds");
  if (!(min_part_fraction >= 0 && min_part_fraction <= 1)) {
    throw Error("parts: min_part_fraction must be in [0, 1]");
  }
}

std::vector<int> clusterTriangles(const Eigen::MatrixXf& features, const Triangles& triangles,
                                  const PartOptions& options) {
  options.Check();
  const int F = static_cast<int>(triangles.rows());
  if (features.rows() != F) {
    throw Error("clusterTriangles: " + std::to_string(features.rows()) + " feature rows for " +
                std::to_string(F) + " triangles");
  }
  if (F < options.parts) {
    throw Error("clusterTriangles: " + std::to_string(F) + " triangles cannot make " +
                std::to_string(options.parts) + " parts");
  }
  if (!features.allFinite()) throw Error("clusterTriangles: a feature is not finite");
  const auto neighbours = triangleNeighbours(triangles);
  std::vector<int> labels = kmeans(features, options);
  smooth(neighbours, labels, options.smoothing_rounds);
  const int min_size = std::max(1, static_cast<int>(options.min_part_fraction * F / options.parts));
  enforceConnectivity(neighbours, labels, min_size);
  bisectToCount(features, neighbours, labels, options.parts, min_size, options);
  // Renumber by lowest triangle index.
  std::map<int, int> renumber;
  for (int k = 0; k < F; ++k) {
    if (!renumber.count(labels[k])) {
      const int id = static_cast<int>(renumber.size());
      renumber[labels[k]] = id;
    }
  }
  for (int& l : labels) l = renumber[l];
  return labels;
}

}  // namespace embody
