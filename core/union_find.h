// Disjoint sets over 0..n-1 with path halving. After unite() each set's representative is
// its smallest member, so the labels that come out do not depend on the order of unions.
// (attach() instead keeps the second set's representative, for labels that were defined
// that way; do not mix the two on one UnionFind.)
#pragma once

#include <algorithm>
#include <numeric>
#include <vector>

namespace embody {

class UnionFind {
 public:
  explicit UnionFind(int n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }
  int find(int x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  // True when a and b were in different sets.
  bool unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a == b) return false;
    parent_[std::max(a, b)] = std::min(a, b);
    return true;
  }
  // Joins a's set into b's: b's representative becomes that of both. True when a and b
  // were in different sets.
  bool attach(int a, int b) {
    a = find(a);
    b = find(b);
    if (a == b) return false;
    parent_[a] = b;
    return true;
  }
  int size() const { return static_cast<int>(parent_.size()); }

 private:
  std::vector<int> parent_;
};

}  // namespace embody
