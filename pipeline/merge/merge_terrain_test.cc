// Change detection of a merge's terrain (merge_terrain.h ApplyTerrainChanges) on hand-made room
// grids: a box moved is found at both of its places and the merged heights follow the newest
// session; noise under the threshold, small specks, unsure cells and a platform seen from two
// levels are no change, and two levels of a room keep the base's surface.
#include <gtest/gtest.h>

#include "pipeline/merge/internal/merge_terrain.h"
#include "pipeline/terrain/room_fusion.h"
#include "pipeline/terrain/traversability.h"

namespace exo::pipeline::merge::internal {
namespace {

using terrain::kCount;
using terrain::kElevation;

constexpr double kRes = 0.05;  // 4 m x 4 m rooms at 5 cm.
constexpr int kCells = 80;

// A flat floor at height 0 with every cell fused from `count` heights.
core::GridMap Floor(float count = 3.0f) {
  core::GridMap g(kRes, kCells, kCells, Eigen::Vector2d::Zero());
  g.AddLayer(kElevation, 0.0f);
  g.AddLayer(kCount, count);
  return g;
}

// Sets the cells whose centres lie in [x0, x1) x [y0, y1) to `height`.
void Raise(core::GridMap* g, double x0, double y0, double x1, double y1, float height) {
  for (int i = 0; i < kCells; ++i) {
    for (int j = 0; j < kCells; ++j) {
      const Eigen::Vector2d c = g->CellCenter({i, j});
      if (c.x() >= x0 && c.x() < x1 && c.y() >= y0 && c.y() < y1) {
        g->layer(kElevation)(i, j) = height;
      }
    }
  }
}

// Both sessions walked the room's middle at body height 1 m.
const std::vector<Eigen::Vector3d> kBodies = {{2.0, 2.0, 1.0}, {1.0, 3.0, 1.0}};

TEST(ApplyTerrainChanges, MovedBoxIsFoundAtBothPlacesAndFollowsTheNewestSession) {
  core::GridMap base = Floor(), incoming = Floor();
  Raise(&base, 0.5, 0.5, 1.0, 1.0, 0.4f);      // A 0.5 m box, 40 cm high ...
  Raise(&incoming, 2.5, 2.5, 3.0, 3.0, 0.4f);  // ... moved 2 m diagonally.
  core::GridMap merged = base;                 // The median of both is the base's here.
  const std::vector<TerrainChange> changes =
      ApplyTerrainChanges(base, incoming, 7, kBodies, kBodies, MergeOptions{}, &merged);
  ASSERT_EQ(changes.size(), 2u);
  for (const TerrainChange& c : changes) {
    EXPECT_EQ(c.room_id, 7);
    EXPECT_NEAR(c.max_abs_change_m, 0.4, 1e-6);
    // The box's 10 x 10 cells less its rim (not level over 3 x 3): 8 x 8.
    EXPECT_EQ(c.cells, 64);
    EXPECT_NEAR(c.area_m2, 64 * kRes * kRes, 1e-9);
  }
  const TerrainChange& old_place = changes[0].min_xy.x() < 2.0 ? changes[0] : changes[1];
  EXPECT_NEAR(old_place.min_xy.x(), 0.575, 1e-9);
  EXPECT_NEAR(old_place.max_xy.y(), 0.925, 1e-9);
  // The merged room follows the newest session in the changed areas.
  EXPECT_FLOAT_EQ(merged.ValueAt(kElevation, {0.75, 0.75}), 0.0f);
  EXPECT_FLOAT_EQ(merged.ValueAt(kElevation, {2.75, 2.75}), 0.4f);
  EXPECT_FLOAT_EQ(merged.ValueAt(kElevation, {2.0, 1.0}), 0.0f);  // Untouched floor.
}

TEST(ApplyTerrainChanges, NoiseSpecksAndUnsureCellsAreNoChange) {
  const core::GridMap base = Floor();
  // Noise: the whole floor 4 cm higher, under the 5 cm threshold.
  core::GridMap noisy = Floor();
  noisy.layer(kElevation).setConstant(0.04f);
  // A speck: a 0.3 m box whose level interior is 4 x 4 = 16 cells, under 25.
  core::GridMap speck = Floor();
  Raise(&speck, 1.0, 1.0, 1.3, 1.3, 0.2f);
  // A big change seen by one view only (count 1 everywhere).
  core::GridMap unsure = Floor(1.0f);
  Raise(&unsure, 1.0, 1.0, 2.0, 2.0, 0.3f);
  // A change taller than max_change_m: another floor's heights, not furniture.
  core::GridMap other_level = Floor();
  Raise(&other_level, 1.0, 1.0, 2.0, 2.0, 2.6f);
  for (const core::GridMap* incoming : {&noisy, &speck, &unsure, &other_level}) {
    core::GridMap merged = base;
    EXPECT_TRUE(
        ApplyTerrainChanges(base, *incoming, 0, kBodies, kBodies, MergeOptions{}, &merged).empty());
    EXPECT_TRUE(merged.layer(kElevation).isZero());
  }
}

TEST(ApplyTerrainChanges, PlatformSeenFromTwoLevelsIsNoChange) {
  // A landing 1 m x 1 m: the base session saw its underside at 2.6 m from the ground floor, the
  // incoming one its top at 2.8 m from the floor above.
  core::GridMap base = Floor(), incoming = Floor();
  Raise(&base, 1.0, 1.0, 2.0, 2.0, 2.6f);
  Raise(&incoming, 1.0, 1.0, 2.0, 2.0, 2.8f);
  const std::vector<Eigen::Vector3d> upstairs = {{1.5, 1.5, 3.8}};
  core::GridMap merged = base;
  EXPECT_TRUE(
      ApplyTerrainChanges(base, incoming, 0, kBodies, upstairs, MergeOptions{}, &merged).empty());
  // Both from the ground floor: the heights are above reach (lower one > body + 1.5 m), so they
  // are a ceiling's or shelf's, no change to the floor either.
  EXPECT_TRUE(
      ApplyTerrainChanges(base, incoming, 0, kBodies, kBodies, MergeOptions{}, &merged).empty());
  EXPECT_FLOAT_EQ(merged.ValueAt(kElevation, {1.5, 1.5}), 2.6f);
  // The same 20 cm change within reach is one.
  Raise(&base, 1.0, 1.0, 2.0, 2.0, 0.3f);
  Raise(&incoming, 1.0, 1.0, 2.0, 2.0, 0.5f);
  merged = base;
  EXPECT_EQ(
      ApplyTerrainChanges(base, incoming, 0, kBodies, kBodies, MergeOptions{}, &merged).size(), 1u);
}

TEST(ApplyTerrainChanges, TwoLevelsKeepTheBaseSurface) {
  // A gallery 2.8 m above the stairwell's floor: the base saw the floor beneath it, the incoming
  // session the gallery's top. Their median flips between the two from cell to cell; the merged
  // room keeps the base's surface there and the incoming heights elsewhere.
  core::GridMap base = Floor(), incoming = Floor();
  Raise(&incoming, 1.0, 1.0, 2.0, 2.0, 2.8f);
  core::GridMap merged = incoming;
  merged.layer(kElevation)(30, 30) = 0.0f;      // The median's flips.
  Raise(&incoming, 3.0, 3.0, 3.5, 3.5, 0.01f);  // Within noise: the fusion's value stays.
  merged.layer(kElevation)(65, 65) = 0.005f;
  EXPECT_TRUE(
      ApplyTerrainChanges(base, incoming, 0, kBodies, kBodies, MergeOptions{}, &merged).empty());
  EXPECT_FLOAT_EQ(merged.ValueAt(kElevation, {1.5, 1.5}), 0.0f);
  EXPECT_FLOAT_EQ(merged.layer(kElevation).maxCoeff(), 0.005f);
}

}  // namespace
}  // namespace exo::pipeline::merge::internal
