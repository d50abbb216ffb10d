// Unit tests of the terrain module on hand-made grids and scans: eq. 2-3 (a step of exactly h*,
// a ramp, a wall), the normals baseline, the elevation map's fusion rules and its rolling
// window's wrap-around, depth projection, and eq. 1's median fusion.
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>
#include <opencv2/core/mat.hpp>

#include "core/status_testing.h"
#include "pipeline/terrain/depth_projector.h"
#include "pipeline/terrain/elevation_map.h"
#include "pipeline/terrain/reachability.h"
#include "pipeline/terrain/room_fusion.h"
#include "pipeline/terrain/traversability.h"

namespace exo::pipeline::terrain {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// A 1 m x 1 m grid at 2 cm with heights from f(x, y) at cell centres.
template <typename F>
core::GridMap MakeGrid(F f, int n = 50, double res = 0.02) {
  core::GridMap g(res, n, n, Eigen::Vector2d::Zero());
  g.AddLayer(kElevation);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const Eigen::Vector2d c = g.CellCenter({i, j});
      g.layer(kElevation)(i, j) = static_cast<float>(f(c.x(), c.y()));
    }
  }
  return g;
}

TEST(StepTraversability, FlatGroundIsFullyTraversable) {
  auto t = StepTraversability(MakeGrid([](double, double) { return 0.3; }));
  EXO_ASSERT_OK(t);
  EXPECT_FLOAT_EQ(t->layer(kTraversability).minCoeff(), 1.0f);
  EXPECT_FLOAT_EQ(t->layer(kStepHeight).maxCoeff(), 0.0f);
}

TEST(StepTraversability, StepOfExactlyStepHeight) {
  // A step of h* = 0.2 m at x = 0.5 m: eq. 2 gives h_max = h* for cells within s* = 0.2 m of the
  // edge (t = 0) and 0 beyond (t = 1).
  auto t = StepTraversability(MakeGrid([](double x, double) { return x < 0.5 ? 0.0 : 0.2; }),
                              {.stride_m = 0.2, .step_height_m = 0.2, .score = StepScore::kMargin});
  EXO_ASSERT_OK(t);
  const auto& tr = t->layer(kTraversability);
  // Cell i has its centre at 0.01 + 0.02 i; the edge lies between cells 24 and 25.
  EXPECT_FLOAT_EQ(tr(24, 25), 0.0f);  // 1 cm from the edge.
  EXPECT_FLOAT_EQ(tr(15, 25), 0.0f);  // Centre 0.31: cell 25 (0.51) is 0.20 away, within s*.
  EXPECT_FLOAT_EQ(tr(14, 25), 1.0f);  // Centre 0.29: the nearest upper cell is 0.22 away.
  EXPECT_FLOAT_EQ(tr(35, 25), 1.0f);  // Upper side, 0.21 from the lower cells' nearest centre.
  EXPECT_FLOAT_EQ(tr(34, 25), 0.0f);
  EXPECT_NEAR(t->layer(kStepHeight)(24, 25), 0.2f, 1e-6);
}

constexpr StepTraversabilityOptions kMargin{.score = StepScore::kMargin};

TEST(StepTraversability, HalfStepGivesHalfScore) {
  auto t =
      StepTraversability(MakeGrid([](double x, double) { return x < 0.5 ? 0.0 : 0.1; }), kMargin);
  EXO_ASSERT_OK(t);
  EXPECT_NEAR(t->layer(kTraversability)(24, 25), 0.5f, 1e-6);  // eq. 3: 1 - 0.1 / 0.2.
}

TEST(StepTraversability, RampScoresItsRiseOverTheStride) {
  // Slope 0.25: within s* = 0.2 m the largest difference is 0.25 * 0.2 = 0.05 m (along x, at a
  // lattice point exactly s* away), so t = 1 - 0.05 / 0.2 = 0.75 away from the borders.
  auto t = StepTraversability(MakeGrid([](double x, double) { return 0.25 * x; }), kMargin);
  EXO_ASSERT_OK(t);
  EXPECT_NEAR(t->layer(kTraversability)(25, 25), 0.75f, 1e-5);
  // A tighter stride sees less of the ramp.
  auto short_stride =
      StepTraversability(MakeGrid([](double x, double) { return 0.25 * x; }),
                         {.stride_m = 0.1, .step_height_m = 0.2, .score = StepScore::kMargin});
  EXO_ASSERT_OK(short_stride);
  EXPECT_NEAR(short_stride->layer(kTraversability)(25, 25), 0.875f, 1e-5);
}

TEST(StepTraversability, ProbabilityIsOneHalfAtExactlyTheStepHeight) {
  // Phi((h* - h_max) / sigma), sigma = 1 cm: h_max = h* gives 0.5; a 16 cm riser (4 sigma below
  // h* = 20 cm) is climbable, 0.99997; a 24 cm one is not, 3e-5; a 19 cm one 0.841 (Phi(1)).
  const auto score_beside = [](double rise) {
    auto t =
        StepTraversability(MakeGrid([rise](double x, double) { return x < 0.5 ? 0.0 : rise; }));
    EXO_EXPECT_OK(t);
    return t->layer(kTraversability)(24, 25);  // 1 cm from the edge.
  };
  EXPECT_NEAR(score_beside(0.20), 0.5f, 1e-4);
  EXPECT_NEAR(score_beside(0.16), 0.99997f, 1e-5);
  EXPECT_NEAR(score_beside(0.24), 3.2e-5f, 1e-5);
  EXPECT_NEAR(score_beside(0.19), 0.8413f, 1e-3);
  // sigma scales the transition: at 2 cm, 19 cm is half a sigma below h*: Phi(0.5) = 0.691.
  auto wide = StepTraversability(MakeGrid([](double x, double) { return x < 0.5 ? 0.0 : 0.19; }),
                                 {.height_sigma_m = 0.02});
  EXO_ASSERT_OK(wide);
  EXPECT_NEAR(wide->layer(kTraversability)(24, 25), 0.6915f, 1e-3);
  EXPECT_EQ(ParseStepScore("margin").value(), StepScore::kMargin);
  EXPECT_STREQ(StepScoreName(ParseStepScore("probability").value()), "probability");
  EXPECT_FALSE(ParseStepScore("median").ok());
}

TEST(StepTraversability, WallIsUntraversableAndUnknownStaysUnknown) {
  core::GridMap g = MakeGrid([](double x, double) { return x > 0.8 ? 1.8 : 0.0; });
  g.layer(kElevation)(10, 10) = kNaN;
  auto t = StepTraversability(g);
  EXO_ASSERT_OK(t);
  EXPECT_FLOAT_EQ(t->layer(kTraversability)(45, 25), 0.0f);  // Wall top: its foot is within s*.
  EXPECT_FLOAT_EQ(t->layer(kTraversability)(35, 25), 0.0f);  // Floor near the wall's foot.
  EXPECT_FLOAT_EQ(t->layer(kTraversability)(20, 25), 1.0f);
  EXPECT_TRUE(std::isnan(t->layer(kTraversability)(10, 10)));
  EXPECT_FLOAT_EQ(t->layer(kTraversability)(11, 10), 1.0f);  // An unknown neighbour is ignored.
}

TEST(StepTraversability, UnknownNeighboursAreIgnoredNotZero) {
  // A lone known cell among unknown ones: nothing to compare with, fully traversable (its height
  // is 0.5 m; an unknown neighbour read as 0 would make it a wall).
  core::GridMap g = MakeGrid([](double, double) { return kNaN; });
  g.layer(kElevation)(5, 5) = 0.5f;
  auto t = StepTraversability(g);
  EXO_ASSERT_OK(t);
  EXPECT_FLOAT_EQ(t->layer(kTraversability)(5, 5), 1.0f);
  EXPECT_EQ(t->CountKnown(kTraversability), 1);
}

// A platform 0.6 m high for x >= 0.5 m whose floor beyond (x < 0.5 m) nobody saw; rays passed
// over that floor at `bound` (the free-space layer).
core::GridMap PlatformBesideShadow(float bound) {
  core::GridMap g = MakeGrid([](double x, double) { return x < 0.5 ? kNaN : 0.6; });
  g.AddLayer(kHeightBound);
  for (int i = 0; i < 25; ++i) {
    for (int j = 0; j < 50; ++j) g.layer(kHeightBound)(i, j) = bound;
  }
  return g;
}

TEST(StepTraversability, EdgeBesideAShadowBelowItIsADropOfUnseenDepth) {
  // Rays passed 10 cm below the platform's top: the floor there is at least 10 cm lower, depth
  // unknown, so the edge (within s* = 0.2 m) scores 0 with h_max >= 0.1; further in is safe.
  auto t = StepTraversability(PlatformBesideShadow(0.5f));
  EXO_ASSERT_OK(t);
  EXPECT_FLOAT_EQ(t->layer(kTraversability)(25, 25), 0.0f);  // 1 cm from the edge.
  EXPECT_FLOAT_EQ(t->layer(kTraversability)(34, 25), 0.0f);  // 0.19 m from the nearest bound.
  EXPECT_NEAR(t->layer(kStepHeight)(25, 25), 0.1f, 1e-6);
  EXPECT_FLOAT_EQ(t->layer(kTraversability)(36, 25), 1.0f);    // 0.22 m in.
  EXPECT_TRUE(std::isnan(t->layer(kTraversability)(10, 25)));  // The shadow stays unknown.
  // Within the margin (1 cm below the top: noise) or above the top (a wall's foot, rays passing
  // beside the wall): no evidence of a drop, the unknown cells are ignored as before.
  for (float bound : {0.59f, 1.2f}) {
    auto same = StepTraversability(PlatformBesideShadow(bound));
    EXO_ASSERT_OK(same);
    EXPECT_FLOAT_EQ(same->layer(kTraversability)(25, 25), 1.0f) << bound;
  }
  // Without the layer the shadow is just unknown.
  core::GridMap plain = PlatformBesideShadow(0.5f);
  plain = MakeGrid([](double x, double) { return x < 0.5 ? kNaN : 0.6; });
  auto ignored = StepTraversability(plain);
  EXO_ASSERT_OK(ignored);
  EXPECT_FLOAT_EQ(ignored->layer(kTraversability)(25, 25), 1.0f);
  EXPECT_FALSE(StepTraversability(plain, {.shadow_margin_m = -0.01}).ok());
}

TEST(StepTraversability, RejectsBadInput) {
  EXPECT_FALSE(StepTraversability(MakeGrid([](double, double) { return 0.0; }),
                                  {.stride_m = 0.2, .step_height_m = 0.0})
                   .ok());
  EXPECT_FALSE(
      StepTraversability(MakeGrid([](double, double) { return 0.0; }), {}, "missing").ok());
  EXPECT_FALSE(
      StepTraversability(MakeGrid([](double, double) { return 0.0; }), {.height_sigma_m = 0.0})
          .ok());
}

TEST(NormalsTraversability, SlopeAgainstCriticalSlope) {
  auto flat = NormalsTraversability(MakeGrid([](double, double) { return 0.1; }));
  EXO_ASSERT_OK(flat);
  EXPECT_NEAR(flat->layer(kTraversability)(25, 25), 1.0f, 1e-6);
  const double slope = std::tan(15.0 * std::numbers::pi / 180.0);
  auto ramp = NormalsTraversability(MakeGrid([&](double x, double) { return slope * x; }));
  EXO_ASSERT_OK(ramp);
  EXPECT_NEAR(ramp->layer(kTraversability)(25, 25), 0.5f, 1e-4);  // 15 of 30 degrees.
  // On a step the riser's cells tilt the fit: the baseline scores them low, as the paper notes.
  auto step =
      NormalsTraversability(MakeGrid([](double x, double) { return x < 0.5 ? 0.0 : 0.16; }));
  EXO_ASSERT_OK(step);
  EXPECT_LT(step->layer(kTraversability)(24, 25), 0.1f);
  EXPECT_NEAR(step->layer(kTraversability)(10, 25), 1.0f, 1e-6);
}

ElevationMapOptions SmallMap() {
  ElevationMapOptions o;
  o.resolution_m = 0.1;
  o.length_m = 1.0;  // 10 x 10 cells.
  return o;
}

TEST(ElevationMap, FusesConsistentMeasurementsLikeAKalmanFilter) {
  ElevationMap map(SmallMap());
  map.MoveTo({0, 0});
  EXPECT_TRUE(std::isnan(map.HeightAt({0.05, 0.05})));
  map.AddScan({{0.05f, 0.05f, 1.00f, 1e-4f}});
  map.AddScan({{0.05f, 0.05f, 1.01f, 1e-4f}});  // 0.71 sigma of the innovation apart.
  EXPECT_NEAR(map.HeightAt({0.05, 0.05}), 1.005f, 1e-6);
  EXPECT_NEAR(map.VarianceAt({0.05, 0.05}), 0.5e-4f, 1e-9);
  // Unequal variances weigh by the inverse variance.
  map.AddScan({{0.15f, 0.05f, 0.0f, 1e-4f}});
  map.AddScan({{0.15f, 0.05f, 0.03f, 3e-4f}});
  EXPECT_NEAR(map.HeightAt({0.15, 0.05}), 0.0075f, 1e-6);
}

TEST(ElevationMap, ClearlyHigherReplacesClearlyLowerLosesConfidence) {
  ElevationMap map(SmallMap());
  map.MoveTo({0, 0});
  map.AddScan({{0.05f, 0.05f, 0.0f, 1e-6f}});
  map.AddScan({{0.05f, 0.05f, 0.3f, 1e-6f}});  // A box put down: replaced.
  EXPECT_FLOAT_EQ(map.HeightAt({0.05, 0.05}), 0.3f);
  EXPECT_FLOAT_EQ(map.VarianceAt({0.05, 0.05}), 1e-6f);
  map.AddScan({{0.05f, 0.05f, 0.0f, 1e-6f}});  // Lower, later scan: the estimate stays, less sure.
  EXPECT_FLOAT_EQ(map.HeightAt({0.05, 0.05}), 0.3f);
  EXPECT_NEAR(map.VarianceAt({0.05, 0.05}), 1e-6f + 9e-7f, 1e-10);
}

TEST(ElevationMap, WithinOneScanTheTopSurfaceWins) {
  ElevationMap map(SmallMap());
  map.MoveTo({0, 0});
  // One scan sees the floor and a step's edge in the same cell, in either order.
  map.AddScan({{0.05f, 0.05f, 0.0f, 1e-6f}, {0.05f, 0.05f, 0.16f, 1e-6f}});
  map.AddScan({{0.15f, 0.05f, 0.16f, 1e-6f}, {0.15f, 0.05f, 0.0f, 1e-6f}});
  EXPECT_FLOAT_EQ(map.HeightAt({0.05, 0.05}), 0.16f);
  EXPECT_FLOAT_EQ(map.HeightAt({0.15, 0.05}), 0.16f);
  EXPECT_FLOAT_EQ(map.VarianceAt({0.15, 0.05}), 1e-6f);  // The lower point changed nothing.
}

TEST(ElevationMap, RollingWindowWrapsAroundWithoutLosingCellsThatStay) {
  ElevationMap map(SmallMap());  // Window of 10 x 10 cells of 0.1 m.
  map.MoveTo({0, 0});            // Covers [-0.5, 0.5)^2.
  std::vector<HeightMeasurement> scan;
  for (int i = -5; i < 5; ++i) {
    for (int j = -5; j < 5; ++j) {
      scan.push_back({0.1f * i + 0.05f, 0.1f * j + 0.05f, 0.01f * (i + 10 * j), 1e-4f});
    }
  }
  EXPECT_EQ(map.AddScan(scan), 100u);
  EXPECT_EQ(map.AddScan({{0.6f, 0.0f, 1.0f, 1e-4f}}), 0u);  // Outside the window.
  map.MoveTo({0.33, -0.19});  // Shift +3 cells in x, -2 in y: window [-0.2, 0.8) x [-0.7, 0.3).
  for (int i = -5; i < 5; ++i) {
    for (int j = -5; j < 5; ++j) {
      const Eigen::Vector2d p(0.1 * i + 0.05, 0.1 * j + 0.05);
      const bool stays = i >= -2 && j <= 2;
      if (stays) {
        EXPECT_NEAR(map.HeightAt(p), 0.01f * (i + 10 * j), 1e-6) << i << " " << j;
      } else {
        EXPECT_TRUE(std::isnan(map.HeightAt(p))) << i << " " << j;
      }
    }
  }
  // The cells that entered reuse the buffer slots of those that left, and start unknown.
  EXPECT_TRUE(std::isnan(map.HeightAt({0.75, -0.65})));
  map.AddScan({{0.75f, -0.65f, 2.0f, 1e-4f}});
  EXPECT_FLOAT_EQ(map.HeightAt({0.75, -0.65}), 2.0f);
  EXPECT_NEAR(map.HeightAt({-0.15, 0.25}), 0.01f * (-2 + 20), 1e-6);  // Still there.
  const core::GridMap snapshot = map.Snapshot();
  EXPECT_NEAR(snapshot.origin_m().x(), -0.2, 1e-9);
  EXPECT_NEAR(snapshot.origin_m().y(), -0.7, 1e-9);
  EXPECT_EQ(snapshot.CountKnown(kElevation), 7 * 8 + 1);
  EXPECT_FLOAT_EQ(snapshot.ValueAt(kElevation, {0.75, -0.65}), 2.0f);
  // Moving back and far away: a jump larger than the window clears everything.
  map.MoveTo({10, 10});
  EXPECT_EQ(map.Snapshot().CountKnown(kElevation), 0);
}

TEST(ElevationMap, FreeSpaceBoundsTheCellsARayCrossesBeforeItsEnd) {
  ElevationMap map;  // 2 cm, 8 m, centred on the origin.
  // A ray from 1 m up at x = 0.01 down to the floor at x = 1.01 (descending 1 m per m): each cell
  // it crosses is bounded by the ray's height where it leaves the cell.
  EXPECT_EQ(map.AddFreeSpace({0.01f, 0.01f, 1.0f}, {{1.01f, 0.01f, 0.0f}}), 50u);
  EXPECT_NEAR(map.HeightBoundAt({0.01, 0.01}), 0.99f, 1e-5);  // Leaves at x = 0.02.
  EXPECT_NEAR(map.HeightBoundAt({0.51, 0.01}), 0.49f, 1e-5);  // Leaves at x = 0.52.
  EXPECT_NEAR(map.HeightBoundAt({0.99, 0.01}), 0.01f, 1e-5);  // The last cell before the end.
  EXPECT_TRUE(std::isnan(map.HeightBoundAt({1.01, 0.01})));   // The end's own cell.
  EXPECT_TRUE(std::isnan(map.HeightBoundAt({0.5, 0.2})));     // Off the ray.
  // A higher ray over the same cells leaves the lower bound; a rising ray bounds nothing.
  EXPECT_EQ(map.AddFreeSpace({0.01f, 0.01f, 2.0f}, {{1.01f, 0.01f, 1.5f}}), 0u);
  EXPECT_EQ(map.AddFreeSpace({0.01f, 0.21f, 0.5f}, {{1.01f, 0.21f, 0.9f}}), 0u);
  EXPECT_EQ(map.AddFreeSpace({0.01f, 0.21f, kNaN}, {{1.01f, 0.21f, 0.0f}}), 0u);
  // Snapshots and submaps carry the bound on unknown cells only.
  map.AddScan({{0.51f, 0.01f, 0.3f, 1e-4f}});
  const core::GridMap snapshot = map.Snapshot();
  EXPECT_TRUE(std::isnan(snapshot.ValueAt(kHeightBound, {0.51, 0.01})));
  EXPECT_NEAR(snapshot.ValueAt(kHeightBound, {0.49, 0.01}), 0.51f, 1e-5);
  const core::GridMap sub = map.Submap(core::SE3(Eigen::Quaterniond::Identity(), {0, 0, 0.2}), 4);
  EXPECT_NEAR(sub.ValueAt(kHeightBound, {0.49, 0.01}), 0.31f, 1e-5);  // Relative to the node.
  EXPECT_EQ(sub.CountKnown(kHeightBound), 49);
  // A ray leaving the window bounds every cell up to the window's edge, on either side.
  ElevationMap wide;  // Window [-4, 4) m.
  wide.AddFreeSpace({0.01f, 0.41f, 1.0f}, {{-5.0f, 0.41f, 0.0f}, {5.0f, 0.41f, 0.0f}});
  EXPECT_TRUE(std::isfinite(wide.HeightBoundAt({-3.99, 0.41})));
  EXPECT_TRUE(std::isfinite(wide.HeightBoundAt({3.99, 0.41})));
  // Cells leaving the window forget their bounds.
  map.MoveTo({10, 0});
  map.MoveTo({0, 0});
  EXPECT_TRUE(std::isnan(map.HeightBoundAt({0.51, 0.01})));
}

TEST(ElevationMap, SubmapIsInTheNodesGravityAlignedFrame) {
  ElevationMap map;  // 2 cm, 8 m.
  map.MoveTo({1, 2});
  map.AddScan({{2.01f, 2.01f, 0.5f, 1e-4f}});  // 1 m ahead of the node along world x.
  // Node at (1, 2, 0.3) heading +90 deg (facing world +y), tilted 30 deg about its own x axis:
  // the tilt does not count, world +x is the node frame's -y.
  const Eigen::Quaterniond q = Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitX());
  const core::GridMap sub = map.Submap(core::SE3(q, {1, 2, 0.3}), 4.0);
  EXPECT_EQ(sub.size_x(), 200);
  EXPECT_NEAR(sub.origin_m().x(), -2.0, 1e-9);
  EXPECT_EQ(sub.CountKnown(kElevation), 1);
  EXPECT_NEAR(sub.ValueAt(kElevation, {0.0, -1.01}), 0.2f, 1e-6);  // 0.5 - 0.3.
  const core::SE3 g = GravityAligned(core::SE3(q, {1, 2, 0.3}));
  EXPECT_NEAR(core::RotationAngle(g.rotation()), std::numbers::pi / 2, 1e-9);
}

TEST(DepthProjector, FlatFloorSeenFromAboveHasItsHeightAndTheNoiseModelsVariance) {
  const core::CameraIntrinsics intr = core::CameraIntrinsics::Pinhole(64, 48, 50, 50, 32, 24);
  DepthNoise noise{.sigma_a_m = 0.001, .sigma_b_per_m = 0.002};
  auto projector = DepthProjector::Create(intr, 1e-3, noise, {.lateral_px = 0.0});
  EXO_ASSERT_OK(projector);
  // Camera 1.2 m above the floor looking straight down (camera z = map -z).
  const core::SE3 T_map_camera(
      Eigen::Quaterniond(Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX())),
      {0, 0, 1.2});
  cv::Mat depth(48, 64, CV_16UC1, cv::Scalar(1200));
  depth.at<uint16_t>(0, 0) = 0;  // No measurement.
  std::vector<HeightMeasurement> points;
  EXO_ASSERT_OK(projector->Project(depth, T_map_camera, &points));
  EXPECT_EQ(points.size(), 64u * 48u - 1u);
  const double sigma = 0.001 + 0.002 * 1.2 * 1.2;
  for (const HeightMeasurement& m : points) {
    ASSERT_NEAR(m.z, 0.0f, 1e-5);
    ASSERT_NEAR(m.variance, sigma * sigma, 1e-9);  // Looking straight down: all axial.
  }
  // The pixel at the principal point lies under the camera.
  EXPECT_NEAR(points[24 * 64 + 32 - 1].x, 0.0f, 1e-6);
  // Free-space ray ends every 12th pixel, each pulled back from the floor along its ray by
  // 3 sigma + 4 cm (sigma of the depth, 1.2 m for every pixel here).
  std::vector<Eigen::Vector3f> ends;
  EXO_ASSERT_OK(projector->Project(depth, T_map_camera, &points, &ends));
  EXPECT_EQ(ends.size(), 5u * 4u);  // Pixels 6, 18, ... of 64 x 48.
  const Eigen::Vector3f camera(0, 0, 1.2f);
  for (const Eigen::Vector3f& e : ends) {
    const float d = (e - camera).norm();
    const float to_floor = 1.2f * d / (1.2f - e.z());  // Along the same ray.
    ASSERT_NEAR(to_floor - d, 3 * sigma + 0.04, 1e-4);
  }
  EXPECT_FALSE(projector->Project(cv::Mat(10, 10, CV_16UC1), T_map_camera, &points).ok());
}

// A 1 m x 1 m submap (2 cm) of constant height h relative to its node.
core::GridMap ConstantSubmap(float h) {
  core::GridMap g(0.02, 50, 50, {-0.5, -0.5});
  g.AddLayer(kElevation, h);
  g.AddLayer(kVariance, 1e-6f);
  return g;
}

TEST(RoomFusion, MedianOfOverlappingHeightsRemovesAnOutlier) {
  const core::GridMap a = ConstantSubmap(0.0f);
  const core::GridMap b = ConstantSubmap(0.01f);
  core::GridMap c = ConstantSubmap(-0.02f);
  c.layer(kElevation)(25, 25) = 0.5f;  // A person's foot in one submap.
  const core::SE3 at(Eigen::Quaterniond::Identity(), {2.0, 1.0, 0.1});
  auto fused = FuseSubmaps({{&a, at}, {&b, at}, {&c, at}});
  EXO_ASSERT_OK(fused);
  EXPECT_NEAR(fused->origin_m().x(), 1.5, 1e-9);
  EXPECT_EQ(fused->size_x(), 50);
  EXPECT_NEAR(fused->ValueAt(kElevation, {2.01, 1.01}), 0.11f, 1e-6);  // median(0,.01,.5)+.1
  EXPECT_NEAR(fused->ValueAt(kElevation, {1.6, 1.3}), 0.1f, 1e-6);     // median(0, .01, -.02)
  EXPECT_FLOAT_EQ(fused->ValueAt(kCount, {1.6, 1.3}), 3.0f);
}

TEST(RoomFusion, FreeSpaceBoundsAreFusedWhereNoHeightIsKnown) {
  core::GridMap a = ConstantSubmap(0.0f), b = ConstantSubmap(0.0f), c = ConstantSubmap(0.0f);
  for (core::GridMap* g : {&a, &b, &c}) g->AddLayer(kHeightBound);
  for (int j = 0; j < 50; ++j) {
    for (int i = 0; i < 10; ++i) {  // x < -0.3: unknown in all three, bounded in each.
      for (core::GridMap* g : {&a, &b, &c}) g->layer(kElevation)(i, j) = kNaN;
      a.layer(kHeightBound)(i, j) = -0.3f;
      b.layer(kHeightBound)(i, j) = -0.2f;
      c.layer(kHeightBound)(i, j) = 0.4f;
    }
    a.layer(kHeightBound)(30, j) = -0.5f;  // Where another submap knows the height: dropped.
  }
  const core::SE3 at(Eigen::Quaterniond::Identity(), {0.0, 0.0, 1.0});
  const std::vector<core::GridMap> inputs = {FusionInput(a, 4e-4), FusionInput(b, 4e-4),
                                             FusionInput(c, 4e-4)};
  auto fused = FuseSubmaps({{&inputs[0], at}, {&inputs[1], at}, {&inputs[2], at}});
  EXO_ASSERT_OK(fused);
  ASSERT_TRUE(fused->HasLayer(kHeightBound));
  EXPECT_NEAR(fused->ValueAt(kHeightBound, {-0.45, 0.0}), 0.8f, 1e-6);  // median + node z.
  EXPECT_TRUE(std::isnan(fused->ValueAt(kHeightBound, {0.11, 0.0})));
  EXPECT_NEAR(fused->ValueAt(kElevation, {0.11, 0.0}), 1.0f, 1e-6);
}

TEST(Reachability, IslandsAreCutOffAndGapsBridgedOnlyWithoutADrop) {
  // A 2 m square of floor at 0 with a gap of unknown cells at 0.40 <= x < 0.60 (a camera
  // shadow), and a 0.75 m table top at 1.2 <= x, y whose edge is untraversable.
  core::GridMap terrain = MakeGrid(
      [](double x, double y) {
        if (x >= 0.4 && x < 0.6) return kNaN;
        return x >= 1.2 && y >= 1.2 ? 0.75f : 0.0f;
      },
      100);
  auto t = StepTraversability(terrain);
  EXO_ASSERT_OK(t);
  const std::vector<Eigen::Vector3d> walked = {{0.1, 0.1, 0.55}};  // Body 0.55 m above.
  auto reach = Reachability(terrain, *t, walked);
  EXO_ASSERT_OK(reach);
  const auto& r = reach->layer(kReachable);
  EXPECT_FLOAT_EQ(r(5, 5), 1.0f);     // Where the walker stood.
  EXPECT_FLOAT_EQ(r(35, 5), 1.0f);    // Across the 0.2 m gap, same height.
  EXPECT_FLOAT_EQ(r(85, 85), 0.0f);   // The table top: flat, traversable, not reachable.
  EXPECT_TRUE(std::isnan(r(25, 5)));  // The gap itself stays unknown.
  core::GridMap zeroed = *t;
  auto n = ZeroUnreachable(terrain, &zeroed, walked);
  EXO_ASSERT_OK(n);
  EXPECT_GT(*n, 0u);
  EXPECT_FLOAT_EQ(zeroed.layer(kTraversability)(85, 85), 0.0f);
  EXPECT_FLOAT_EQ(zeroed.layer(kTraversability)(35, 5), 1.0f);

  // A gap wider than max_gap_m is not bridged; a free-space bound more than h* below the entry
  // height (a drop hiding in the gap) blocks it too.
  auto narrow = Reachability(terrain, *t, walked, {.max_gap_m = 0.1});
  EXO_ASSERT_OK(narrow);
  EXPECT_FLOAT_EQ(narrow->layer(kReachable)(35, 5), 0.0f);
  core::GridMap with_drop = terrain;
  with_drop.AddLayer(kHeightBound);
  for (int j = 0; j < 100; ++j) with_drop.layer(kHeightBound)(25, j) = -0.3f;
  auto dropped = Reachability(with_drop, *t, walked);
  EXO_ASSERT_OK(dropped);
  EXPECT_FLOAT_EQ(dropped->layer(kReachable)(35, 5), 0.0f);

  // A walker on the table's level (body at 1.3 m) would seed it; one 1.5 m above the floor is
  // outside the seed band and seeds nothing.
  auto up = Reachability(terrain, *t, {{1.5, 1.5, 1.3}});
  EXO_ASSERT_OK(up);
  EXPECT_FLOAT_EQ(up->layer(kReachable)(85, 85), 1.0f);
  EXPECT_FLOAT_EQ(up->layer(kReachable)(5, 5), 0.0f);
  auto high = Reachability(terrain, *t, {{0.1, 0.1, 1.5}});
  EXO_ASSERT_OK(high);
  EXPECT_FLOAT_EQ(high->layer(kReachable)(5, 5), 0.0f);

  EXPECT_FALSE(Reachability(terrain, terrain, walked).ok());  // No traversability layer.
  EXPECT_FALSE(Reachability(terrain, *t, walked, {.threshold = 1.0}).ok());
  EXPECT_FALSE(Reachability(MakeGrid([](double, double) { return 0.0; }), *t, walked).ok());
}

TEST(RoomFusion, PlacesSubmapsWithTheirNodesHeadingAndSkipsUncertainCells) {
  core::GridMap a = ConstantSubmap(kNaN);
  a.layer(kElevation)(40, 25) = 0.2f;  // 0.31 m ahead of the node along its x.
  a.layer(kElevation)(10, 25) = 0.7f;
  a.layer(kVariance)(10, 25) = 1.0f;  // Too uncertain to count.
  const core::SE3 node(
      Eigen::Quaterniond(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ())),
      {0, 0, 0});
  auto fused = FuseSubmaps({{&a, node}});
  EXO_ASSERT_OK(fused);
  EXPECT_EQ(fused->CountKnown(kElevation), 1);
  EXPECT_NEAR(fused->ValueAt(kElevation, {-0.01, 0.31}), 0.2f, 1e-6);  // Node x = world y.
  // Two submaps disagreeing: the upper middle value, a measured height.
  const core::GridMap low = ConstantSubmap(0.0f);
  const core::GridMap high = ConstantSubmap(0.16f);
  auto pair = FuseSubmaps({{&low, {}}, {&high, {}}});
  EXO_ASSERT_OK(pair);
  EXPECT_FLOAT_EQ(pair->ValueAt(kElevation, {0.0, 0.0}), 0.16f);
  EXPECT_FALSE(FuseSubmaps({}).ok());
  const core::GridMap empty = ConstantSubmap(kNaN);
  EXPECT_FALSE(FuseSubmaps({{&empty, {}}}).ok());
}

}  // namespace
}  // namespace exo::pipeline::terrain
