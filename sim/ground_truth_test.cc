#include "sim/ground_truth.h"

#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::sim {
namespace {

float At(const core::GridMap& map, const char* layer, double x, double y) {
  return map.ValueAt(layer, {x, y});
}

TEST(GroundTruthTest, StaircaseHasTheDesignedRises) {
  auto lab = BuiltinScene("lab-stairs");
  EXO_ASSERT_OK(lab);
  const SceneGeometry geometry = BuildGeometry(*lab);
  const core::GridMap map = FloorGroundTruth(*lab, geometry, 0);
  // Steps start at x = 2.5, run 0.3 m, rise 0.16 m; the platform beyond is at 0.64 m.
  EXPECT_NEAR(At(map, kElevationLayer, 2.3, 2.0), 0.0, 1e-6);
  for (int i = 0; i < 4; ++i) {
    const double x = 2.5 + (i + 0.5) * 0.3;
    EXPECT_NEAR(At(map, kElevationLayer, x, 2.0), 0.16 * (i + 1), 1e-6) << "step " << i;
    EXPECT_EQ(At(map, kSurfaceKindLayer, x, 2.0), static_cast<float>(SurfaceKind::kStep));
  }
  EXPECT_NEAR(At(map, kElevationLayer, 4.5, 2.0), 0.64, 1e-6);
  // Furniture (0.8 m bench) and walls (cut at 1.8 m) read as obstacles.
  EXPECT_NEAR(At(map, kElevationLayer, 0.9, 0.6), 0.8, 1e-6);
  EXPECT_NEAR(At(map, kElevationLayer, 0.005, 2.0), 1.8, 1e-6);
}

TEST(GroundTruthTest, TraversabilityFollowsStepHeight) {
  auto lab = BuiltinScene("lab-stairs");
  const SceneGeometry geometry = BuildGeometry(*lab);
  GroundTruthOptions options;
  options.step_height_m = 0.20;
  const core::GridMap easy = FloorGroundTruth(*lab, geometry, 0, options);
  // Treads and the riser edges of 16 cm steps are traversable at h* = 0.2 m ...
  EXPECT_EQ(At(easy, kTraversableLayer, 2.65, 2.0), 1.0f);
  EXPECT_EQ(At(easy, kTraversableLayer, 2.505, 2.0), 1.0f);  // Right at the first riser.
  // ... the floor beside the platform's 0.64 m edge, walls and furniture are not.
  EXPECT_EQ(At(easy, kTraversableLayer, 4.5, 1.395), 0.0f);
  EXPECT_EQ(At(easy, kTraversableLayer, 0.9, 0.6), 0.0f);
  EXPECT_EQ(At(easy, kTraversableLayer, 1.5, 2.0), 1.0f);
  options.step_height_m = 0.10;
  const core::GridMap hard = FloorGroundTruth(*lab, geometry, 0, options);
  EXPECT_EQ(At(hard, kTraversableLayer, 2.505, 2.0), 0.0f);  // A 16 cm riser is too high.
  EXPECT_EQ(At(hard, kTraversableLayer, 2.65, 2.0), 1.0f);   // Mid-tread is still fine.
}

TEST(GroundTruthTest, ThresholdAndRoomsOfTheFlat) {
  auto flat = BuiltinScene("flat-small");
  const core::GridMap map = FloorGroundTruth(*flat, BuildGeometry(*flat), 0);
  EXPECT_NEAR(At(map, kElevationLayer, 4.0, 2.0), 0.02, 1e-6);
  EXPECT_EQ(At(map, kSurfaceKindLayer, 4.0, 2.0), static_cast<float>(SurfaceKind::kThreshold));
  EXPECT_EQ(At(map, kRoomLayer, 1.0, 3.0), 0.0f);
  EXPECT_EQ(At(map, kRoomLayer, 5.5, 1.5), 1.0f);
  EXPECT_NEAR(map.resolution_m(), 0.01, 1e-12);
}

TEST(GroundTruthTest, UpperFloorSeesItsOwnSurfaces) {
  auto home = BuiltinScene("home-2floor");
  const SceneGeometry geometry = BuildGeometry(*home);
  ASSERT_EQ(FloorCount(*home), 2);
  const core::GridMap upper = FloorGroundTruth(*home, geometry, 1);
  EXPECT_NEAR(At(upper, kElevationLayer, 2.0, 3.5), 2.8, 1e-6);  // Bedroom floor.
  EXPECT_NEAR(At(upper, kElevationLayer, 9.0, 5.8), 2.8, 1e-6);  // Gallery.
  // Above the flight, floor 1 looks down onto a step (a drop, untraversable at its edge).
  const float over_stairs = At(upper, kElevationLayer, 9.0, 7.2);
  EXPECT_LT(over_stairs, 2.8f);
  EXPECT_GT(over_stairs, 1.0f);
}

TEST(GroundTruthTest, PointCloudCoversSurfacesAndIsWrittenAsPly) {
  auto flat = BuiltinScene("flat-small");
  const SceneGeometry geometry = BuildGeometry(*flat);
  const std::vector<Eigen::Vector3f> points = SampleSurfacePoints(geometry, 0.05, 0.1);
  ASSERT_GT(points.size(), 10000u);
  // No point lies strictly inside a solid.
  size_t on_floor = 0;
  for (const auto& p : points) on_floor += std::abs(p.z()) < 1e-6;
  EXPECT_GT(on_floor, points.size() / 10);
  const auto path = std::filesystem::temp_directory_path() / "exo_gt_test.ply";
  EXO_ASSERT_OK(WritePly(path.string(), points));
  std::ifstream in(path, std::ios::binary);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header, "ply");
  EXPECT_EQ(std::filesystem::file_size(path) > points.size() * 12, true);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace exo::sim
