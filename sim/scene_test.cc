#include "sim/scene.h"

#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::sim {
namespace {

using ::testing::HasSubstr;

TEST(SceneTest, BuiltinsAreValidAndMeetTheirBriefs) {
  for (const std::string& name : BuiltinSceneNames()) {
    auto scene = BuiltinScene(name);
    EXO_ASSERT_OK(scene) << name << ": " << scene.status().ToString();
    EXPECT_GE(scene->routes.size(), 2u) << name << ": two sessions per home";
  }
  auto flat = BuiltinScene("flat-small");
  EXPECT_EQ(flat->rooms.size(), 2u);
  ASSERT_EQ(flat->doors.size(), 1u);
  EXPECT_DOUBLE_EQ(flat->doors[0].threshold_m, 0.02);

  auto lab = BuiltinScene("lab-stairs");
  ASSERT_EQ(lab->stairs.size(), 1u);
  EXPECT_EQ(lab->stairs[0].steps, 4);
  EXPECT_GE(lab->stairs[0].rise_m, 0.15);
  EXPECT_LE(lab->stairs[0].rise_m, 0.18);

  auto home = BuiltinScene("home-2floor");
  std::set<RoomType> types;
  std::set<int> floors;
  for (const RoomSpec& room : home->rooms) {
    types.insert(room.type);
    floors.insert(room.floor);
  }
  for (RoomType t : {RoomType::kKitchen, RoomType::kLivingRoom, RoomType::kCorridor,
                     RoomType::kBedroom, RoomType::kBathroom, RoomType::kOffice}) {
    EXPECT_TRUE(types.count(t)) << RoomTypeName(t);
  }
  EXPECT_EQ(floors.size(), 2u);
  ASSERT_EQ(home->stairs.size(), 1u);
  EXPECT_GE(home->stairs[0].steps, 12);
  EXPECT_LE(home->stairs[0].steps, 16);
  // The flight climbs exactly one floor.
  EXPECT_NEAR(home->stairs[0].steps * home->stairs[0].rise_m, home->floor_height_m, 1e-9);
}

TEST(SceneTest, JsonRoundTrip) {
  auto home = BuiltinScene("home-2floor");
  EXO_ASSERT_OK(home);
  auto again = ParseSceneJson(SceneToJson(*home), "round-trip");
  EXO_ASSERT_OK(again);
  EXPECT_EQ(SceneToJson(*again), SceneToJson(*home));
}

TEST(SceneTest, StrictParsingNamesTheProblem) {
  const std::string base = R"({"name": "x", "rooms": [{"name": "a", "type": "kitchen",
      "min_xy": [0, 0], "max_xy": [3, 3]}], "routes": [[[0.5, 0.5, 0], [2, 2, 0]]])";
  EXO_ASSERT_OK(ParseSceneJson(base + "}", "t"));
  auto unknown = ParseSceneJson(base + R"(, "colour": 1})", "t.json");
  EXPECT_THAT(unknown.status().message(), HasSubstr("unknown key 'colour'"));
  auto bad_type = ParseSceneJson(
      R"({"name": "x", "rooms": [{"name": "a", "type": "garage", "min_xy": [0, 0],
      "max_xy": [3, 3]}], "routes": [[[0.5, 0.5, 0], [2, 2, 0]]]})",
      "t.json");
  EXPECT_THAT(bad_type.status().message(), HasSubstr("rooms[0]"));
  EXPECT_THAT(bad_type.status().message(), HasSubstr("garage"));
  auto bad_door =
      ParseSceneJson(base + R"(, "doors": [{"rooms": ["a", "b"], "center_xy": [3, 1]}]})", "t");
  EXPECT_THAT(bad_door.status().message(), HasSubstr("unknown room 'b'"));
  auto not_json = ParseSceneJson("{", "broken.json");
  EXPECT_THAT(not_json.status().message(), HasSubstr("broken.json: invalid JSON"));
  EXPECT_EQ(LoadScene("no-such-scene").status().code(), StatusCode::kNotFound);
}

TEST(SceneTest, GeometryHasDoorOpeningsAndSteps) {
  auto flat = BuiltinScene("flat-small");
  const SceneGeometry geometry = BuildGeometry(*flat);
  // The wall at x = 4 between the rooms is cut by the 0.9 m door centred at y = 2: no wall box
  // contains the doorway's centre at 1 m height, but one contains a point 1 m beside it.
  auto wall_at = [&](const Eigen::Vector3d& p) {
    for (const SolidBox& b : geometry.boxes) {
      if (b.kind != SurfaceKind::kWall) continue;
      const Eigen::Vector3d local = b.R_world_box.transpose() * (p - b.center_m);
      if ((local.cwiseAbs().array() <= b.half_size_m.array()).all()) return true;
    }
    return false;
  };
  EXPECT_FALSE(wall_at({4.0, 2.0, 1.0}));
  EXPECT_TRUE(wall_at({4.0, 3.0, 1.0}));
  EXPECT_TRUE(wall_at({4.0, 2.0, 2.2}));  // Lintel above the 2 m door.
  int thresholds = 0;
  for (const SolidBox& b : geometry.boxes) thresholds += b.kind == SurfaceKind::kThreshold;
  EXPECT_EQ(thresholds, 1);

  auto lab = BuiltinScene("lab-stairs");
  int steps = 0;
  for (const SolidBox& b : BuildGeometry(*lab).boxes) steps += b.kind == SurfaceKind::kStep;
  EXPECT_EQ(steps, 4);
}

TEST(SceneTest, RoomsAndFloorsAreLookedUp) {
  auto home = BuiltinScene("home-2floor");
  EXPECT_EQ(home->FloorOf(0.0), 0);
  EXPECT_EQ(home->FloorOf(2.8), 1);
  EXPECT_EQ(home->FloorOf(1.2), 0);
  const int kitchen = home->RoomAt({8, 2}, 0), office = home->RoomAt({8, 2}, 1);
  ASSERT_GE(kitchen, 0);
  ASSERT_GE(office, 0);
  EXPECT_EQ(home->rooms[static_cast<size_t>(kitchen)].type, RoomType::kKitchen);
  EXPECT_EQ(home->rooms[static_cast<size_t>(office)].type, RoomType::kOffice);
  // The two-storey stairwell is on both floors.
  EXPECT_EQ(home->RoomAt({9, 7}, 0), home->RoomAt({9, 7}, 1));
  EXPECT_EQ(home->RoomAt({50, 50}, 0), -1);
}

}  // namespace
}  // namespace exo::sim
