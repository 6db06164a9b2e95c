#include "core/union_find.h"

#include <gtest/gtest.h>

#include <vector>

namespace embody {
namespace {

TEST(UnionFind, StartsAsSingletons) {
  UnionFind sets(4);
  EXPECT_EQ(sets.size(), 4);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(sets.find(i), i);
}

TEST(UnionFind, UniteReportsWhetherSetsWereSeparate) {
  UnionFind sets(3);
  EXPECT_TRUE(sets.unite(0, 1));
  EXPECT_FALSE(sets.unite(1, 0));
  EXPECT_TRUE(sets.unite(2, 1));
  EXPECT_FALSE(sets.unite(0, 2));
}

// The labels the mesh quality, topology and Poisson code count on: a set's representative
// is its smallest member, whatever the order of the unions.
TEST(UnionFind, RepresentativeIsTheSmallestMember) {
  const std::vector<std::vector<std::pair<int, int>>> orders = {
      {{5, 3}, {3, 7}, {7, 1}, {2, 4}},
      {{7, 1}, {2, 4}, {5, 3}, {3, 7}},
      {{4, 2}, {1, 7}, {7, 3}, {3, 5}},
  };
  for (const auto& unions : orders) {
    UnionFind sets(8);
    for (const auto& [a, b] : unions) sets.unite(a, b);
    for (int v : {1, 3, 5, 7}) EXPECT_EQ(sets.find(v), 1);
    for (int v : {2, 4}) EXPECT_EQ(sets.find(v), 2);
    EXPECT_EQ(sets.find(0), 0);
    EXPECT_EQ(sets.find(6), 6);
  }
}

// attach(a, b) keeps b's representative (the labels biometrics' pieces were defined with).
TEST(UnionFind, AttachKeepsTheSecondSetsRepresentative) {
  UnionFind sets(6);
  EXPECT_TRUE(sets.attach(0, 5));
  EXPECT_EQ(sets.find(0), 5);
  EXPECT_TRUE(sets.attach(5, 3));
  EXPECT_EQ(sets.find(0), 3);
  EXPECT_EQ(sets.find(5), 3);
  EXPECT_FALSE(sets.attach(0, 3));
  EXPECT_TRUE(sets.attach(4, 0));  // into 0's set, whose representative is 3
  EXPECT_EQ(sets.find(4), 3);
  EXPECT_EQ(sets.find(1), 1);
}

// Path halving on a long chain leaves every element pointing at the same root.
TEST(UnionFind, LongChainsResolve) {
  constexpr int kN = 10000;
  UnionFind sets(kN);
  for (int i = kN - 1; i > 0; --i) sets.attach(i - 1, i);  // a chain 0 -> 1 -> ... -> kN-1
  for (int i = 0; i < kN; ++i) EXPECT_EQ(sets.find(i), kN - 1);
}

}  // namespace
}  // namespace embody
