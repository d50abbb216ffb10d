// The accessibility report on hand-made room grids: a threshold between two rooms, stairs up to a
// second floor, and the inputs it refuses.
#include "pipeline/terrain/accessibility.h"

#include <functional>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::pipeline::terrain {
namespace {

constexpr double kRes = 0.02;

// A room grid over [x0, x1) x [0, 2) m with heights from `height` (NaN = unknown).
core::GridMap Grid(double x0, double x1, const std::function<double(double, double)>& height) {
  const int nx = static_cast<int>((x1 - x0) / kRes + 0.5), ny = static_cast<int>(2.0 / kRes);
  core::GridMap grid(kRes, nx, ny, Eigen::Vector2d(x0, 0.0));
  grid.AddLayer(kElevation);
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      const Eigen::Vector2d c = grid.CellCenter({i, j});
      grid.layer(kElevation)(i, j) = static_cast<float>(height(c.x(), c.y()));
    }
  }
  return grid;
}

// Walls along y = 0 and y = 2 (1 m high), so that nothing goes round the ends.
double Walled(double y, double floor) { return (y < 0.1 || y > 1.9) ? 1.0 : floor; }

AccessibilityOptions Patient(double step_height_m) {
  AccessibilityOptions options;
  options.step.step_height_m = step_height_m;
  return options;
}

// A hall [0, 2.4) and a bedroom [1.6, 4.5) overlapping at the doorway, which has a 5 cm threshold
// strip at x = 2. The walker went from the hall into the bedroom.
std::vector<AccessibilityRoom> TwoRooms() {
  auto floor = [](double x, double y) { return Walled(y, (x > 1.95 && x < 2.05) ? 0.05 : 0.0); };
  AccessibilityRoom hall{
      .room_id = 0, .label = "corridor", .floor = 0, .terrain = Grid(0.0, 2.4, floor)};
  AccessibilityRoom bedroom{
      .room_id = 1, .label = "bedroom", .floor = 0, .terrain = Grid(1.6, 4.5, floor)};
  for (double x = 0.4; x < 1.9; x += 0.3) hall.walked.emplace_back(x, 1.0, 0.5);
  for (double x = 2.2; x < 4.3; x += 0.3) bedroom.walked.emplace_back(x, 1.0, 0.5);
  return {hall, bedroom};
}

TEST(AccessibilityTest, AThresholdAboveTheStepHeightBlocksTheRoomBehindIt) {
  const std::vector<AccessibilityRoom> rooms = TwoRooms();
  auto able = Accessibility(rooms, 0, Patient(0.10));
  EXO_ASSERT_OK(able);
  ASSERT_EQ(able->rooms.size(), 2u);
  EXPECT_TRUE(able->rooms[0].reachable && able->rooms[0].complete);
  EXPECT_TRUE(able->rooms[1].reachable && able->rooms[1].complete);
  EXPECT_GT(able->rooms[1].reached_area_m2, 2.5);  // ~2.4 x 1.6 m of its own floor.
  EXPECT_TRUE(able->blocking.empty());
  EXPECT_GE(able->passes, 2);  // The reach went from the hall's grid into the bedroom's.

  auto limited = Accessibility(rooms, 0, Patient(0.03));
  EXO_ASSERT_OK(limited);
  EXPECT_TRUE(limited->rooms[0].reachable);
  EXPECT_FALSE(limited->rooms[1].reachable);
  EXPECT_FALSE(limited->rooms[1].complete);
  ASSERT_EQ(limited->blocking.size(), 1u);  // Seen in both grids, one place.
  const BlockingPlace& strip = limited->blocking.front();
  EXPECT_NEAR(strip.height_m, 0.05, 0.005);
  EXPECT_NEAR(strip.center.x(), 2.0, 0.3);
  EXPECT_EQ(strip.floor, 0);
  EXPECT_LT(strip.min_xy.x(), 1.95);
  EXPECT_GT(strip.max_xy.x(), 2.05);

  // From the bedroom the hall is out of reach the same way.
  auto back = Accessibility(rooms, 1, Patient(0.03));
  EXO_ASSERT_OK(back);
  EXPECT_FALSE(back->rooms[0].reachable);
  EXPECT_TRUE(back->rooms[1].reachable);
}

// A stairwell: floor at 0 for x < 1, five 16 cm steps of 30 cm, a landing at 0.8 m from x = 2.5;
// an upper room on floor 1 at 0.8 m overlapping the landing. The walker climbed.
std::vector<AccessibilityRoom> Stairs() {
  auto stairwell = [](double x, double y) {
    const double h = x < 1.0 ? 0.0 : x < 2.5 ? 0.16 * (1 + static_cast<int>((x - 1.0) / 0.3)) : 0.8;
    return Walled(y, h);
  };
  AccessibilityRoom stairs{
      .room_id = 3, .label = "stairs", .floor = 0, .terrain = Grid(0.0, 4.0, stairwell)};
  AccessibilityRoom upper{
      .room_id = 4, .label = "bedroom", .floor = 1, .terrain = Grid(3.0, 6.0, [](double, double y) {
                                                      return Walled(y, 0.8);
                                                    })};
  for (double x = 0.3; x < 3.5; x += 0.3) {
    stairs.walked.emplace_back(x, 1.0, stairwell(x, 1.0) + 0.5);
  }
  for (double x = 3.6; x < 5.8; x += 0.3) upper.walked.emplace_back(x, 1.0, 1.3);
  return {stairs, upper};
}

TEST(AccessibilityTest, StairsLeadUpstairsOnlyForAPatientWhoCanClimbThem) {
  const std::vector<AccessibilityRoom> rooms = Stairs();
  auto climber = Accessibility(rooms, 3, Patient(0.20));
  EXO_ASSERT_OK(climber);
  EXPECT_TRUE(climber->rooms[0].complete);
  EXPECT_TRUE(climber->rooms[1].reachable && climber->rooms[1].complete);
  EXPECT_TRUE(climber->blocking.empty());

  auto limited = Accessibility(rooms, 3, Patient(0.10));
  EXO_ASSERT_OK(limited);
  EXPECT_TRUE(limited->rooms[0].reachable);  // The floor at the foot of the stairs.
  EXPECT_FALSE(limited->rooms[0].complete);
  EXPECT_FALSE(limited->rooms[1].reachable);
  ASSERT_FALSE(limited->blocking.empty());
  const BlockingPlace& flight = limited->blocking.front();
  EXPECT_NEAR(flight.height_m, 0.16, 0.01);  // The first riser.
  EXPECT_NEAR(flight.center.x(), 1.0, 0.3);
  EXPECT_GT(flight.max_xy.x(), 2.0);  // The whole flight is the place.
}

TEST(AccessibilityTest, RefusesWhatItCannotStartFrom) {
  std::vector<AccessibilityRoom> rooms = TwoRooms();
  EXPECT_EQ(Accessibility(rooms, 7).status().code(), StatusCode::kInvalidArgument);
  AccessibilityOptions bad = Patient(0.1);
  bad.max_barrier_m = 0.05;  // Below h*.
  EXPECT_EQ(Accessibility(rooms, 0, bad).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Accessibility(rooms, 0, Patient(-1)).status().code(), StatusCode::kInvalidArgument);
  // A patient who cannot stand anywhere the walker did (the walker stood on the wall's top):
  // nothing reached, no error.
  std::vector<AccessibilityRoom> on_wall = rooms;
  on_wall[0].walked = {{1.0, 0.05, 1.5}};
  auto nowhere = Accessibility(on_wall, 0, Patient(0.1));
  EXO_ASSERT_OK(nowhere);
  EXPECT_FALSE(nowhere->rooms[0].reachable);
  EXPECT_FALSE(nowhere->rooms[1].reachable);
  rooms[0].walked = {{10.0, 10.0, 0.5}};  // Nowhere on its grid.
  EXPECT_EQ(Accessibility(rooms, 0).status().code(), StatusCode::kInvalidArgument);
  rooms[0].terrain = core::GridMap();  // No terrain.
  EXPECT_EQ(Accessibility(rooms, 0).status().code(), StatusCode::kInvalidArgument);
  auto from_bedroom = Accessibility(rooms, 1, Patient(0.1));
  EXO_ASSERT_OK(from_bedroom);
  EXPECT_FALSE(from_bedroom->rooms[0].reachable);  // A room without terrain is reached by nothing.
}

}  // namespace
}  // namespace exo::pipeline::terrain
