#include "core/mesh_geometry.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

namespace embody {
namespace {

struct IntPoint {
  int x, y;
};

TEST(TwiceSignedAreaExact, MatchesTheShoelaceAndItsSign) {
  const std::vector<IntPoint> square = {{0, 0}, {3, 0}, {3, 2}, {0, 2}};
  EXPECT_EQ(twiceSignedAreaExact(square), 12);
  const std::vector<IntPoint> reversed = {{0, 2}, {3, 2}, {3, 0}, {0, 0}};
  EXPECT_EQ(twiceSignedAreaExact(reversed), -12);
  EXPECT_EQ(twiceSignedAreaExact(std::vector<IntPoint>{}), 0);
  EXPECT_EQ(twiceSignedAreaExact(std::vector<IntPoint>{{5, 7}}), 0);
}

TEST(TwiceSignedAreaExact, DoesNotOverflowInt) {
  const int big = 1 << 20;
  const std::vector<IntPoint> square = {{0, 0}, {big, 0}, {big, big}, {0, big}};
  EXPECT_EQ(twiceSignedAreaExact(square), 2 * int64_t{big} * big);
}

TEST(TwiceSignedAreaExact, AgreesWithPolygonSignedArea) {
  const std::vector<IntPoint> points = {{1, 1}, {7, 2}, {5, 6}, {2, 4}};
  Polygon2d polygon;
  for (const IntPoint& p : points) polygon.emplace_back(p.x, p.y);
  EXPECT_EQ(0.5 * static_cast<double>(twiceSignedAreaExact(points)), polygonSignedArea(polygon));
}

struct Section {
  double y = 0;
  bool arm_joined = false;
};

TEST(LowerChestPlane, StopsAtTheFirstSectionWithoutAnArm) {
  int calls = 0;
  double level = 0;
  const Section s = lowerChestPlane(
      1.3,
      [&](double y) {
        ++calls;
        return Section{y, calls < 4};
      },
      level);
  EXPECT_EQ(calls, 4);
  EXPECT_EQ(level, 1.3 - 3 * 0.005);
  EXPECT_EQ(s.y, level);
  EXPECT_FALSE(s.arm_joined);
}

TEST(LowerChestPlane, GivesUpAfterTwentySteps) {
  int calls = 0;
  double level = 0;
  const Section s = lowerChestPlane(
      1.3,
      [&](double y) {
        ++calls;
        return Section{y, true};
      },
      level);
  EXPECT_EQ(calls, 21);
  EXPECT_EQ(level, 1.3 - 20 * 0.005);
  EXPECT_TRUE(s.arm_joined);
}

}  // namespace
}  // namespace embody
