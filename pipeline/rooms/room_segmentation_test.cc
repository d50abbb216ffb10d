// SegmentRooms on hand-made walks: keyframes every 0.3 m with label distributions.
#include <gtest/gtest.h>

#include "core/status_testing.h"

#include <cmath>

#include "pipeline/rooms/room_segmentation.h"

namespace exo::pipeline::rooms {
namespace {

class Walk {
 public:
  // `count` keyframes from `from` towards `to` (both ends included when count > 1), each labelled
  // `label` with `confidence` (the rest spread on "other"); empty label = no evidence.
  Walk& Go(const Eigen::Vector3d& from, const Eigen::Vector3d& to, int count,
           const std::string& label, float confidence = 0.8f) {
    for (int i = 0; i < count; ++i) {
      RoomKeyframe kf;
      kf.ref = {1, static_cast<int32_t>(keyframes_.size())};
      kf.timestamp_s = 0.5 * static_cast<double>(keyframes_.size());
      kf.p_world = count > 1 ? from + (to - from) * (double(i) / (count - 1)) : from;
      if (!label.empty()) {
        kf.labels = {{label, confidence}};
        if (label != "other") kf.labels.push_back({"other", 1.0f - confidence});
      }
      keyframes_.push_back(std::move(kf));
    }
    return *this;
  }
  const std::vector<RoomKeyframe>& keyframes() const { return keyframes_; }
  std::vector<RoomKeyframe>& mutable_keyframes() { return keyframes_; }

 private:
  std::vector<RoomKeyframe> keyframes_;
};

Eigen::Vector3d P(double x, double y, double z = 0.5) { return {x, y, z}; }

StatusOr<RoomSegmentation> Segment(const Walk& walk) {
  return SegmentRooms(walk.keyframes(), RoomSegmentationOptions());
}

TEST(RoomSegmentationTest, AShortBlipInAHallwayIsNotARoom) {
  Walk walk;
  walk.Go(P(0, 0), P(2.7, 0), 10, "corridor")
      .Go(P(3.0, 0), P(3.3, 0), 2, "bathroom", 0.95f)
      .Go(P(3.6, 0), P(6.3, 0), 10, "corridor");
  auto rooms = Segment(walk);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->rooms.size(), 1u);
  EXPECT_EQ(rooms->rooms[0].label, "corridor");
  EXPECT_EQ(rooms->rooms[0].keyframes.size(), 22u);
  EXPECT_EQ(rooms->labels[10], "corridor");
}

TEST(RoomSegmentationTest, ARealVisitIsARoomAndTheWayBackJoinsTheCorridor) {
  Walk walk;
  walk.Go(P(0, 0), P(3, 0), 11, "corridor")
      .Go(P(3, 0.3), P(3, 3), 10, "kitchen")
      .Go(P(3, 2.7), P(3, 0.3), 9, "kitchen")
      .Go(P(3, 0), P(0, 0), 11, "corridor");
  auto rooms = Segment(walk);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->rooms.size(), 2u);
  EXPECT_EQ(rooms->rooms[0].label, "corridor");
  EXPECT_EQ(rooms->rooms[0].keyframes.size(), 22u);
  EXPECT_EQ(rooms->rooms[0].keyframes.back().seq, 40);
  EXPECT_EQ(rooms->rooms[1].label, "kitchen");
  EXPECT_EQ(rooms->rooms[1].keyframes.size(), 19u);
  EXPECT_EQ(rooms->rooms[1].room_id, 1);
}

TEST(RoomSegmentationTest, FloorsComeFromHeightAndStairsFromBetweenFloors) {
  // Kitchen on floor 0 (body at 0.5 m), stairs the images call "corridor", a kitchen on floor 1.
  Walk walk;
  walk.Go(P(0, 0, 0.5), P(3, 0, 0.5), 10, "kitchen")
      .Go(P(3.3, 0, 0.7), P(6.6, 0, 3.1), 12, "corridor")
      .Go(P(6.6, 0.3, 3.3), P(3.9, 0.3, 3.3), 10, "kitchen");
  auto rooms = Segment(walk);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->rooms.size(), 3u);
  EXPECT_EQ(rooms->rooms[0].label, "kitchen");
  EXPECT_EQ(rooms->rooms[0].floor, 0);
  EXPECT_EQ(rooms->rooms[1].label, "stairs");
  EXPECT_EQ(rooms->rooms[1].floor, 0);
  EXPECT_EQ(rooms->rooms[2].label, "kitchen");
  EXPECT_EQ(rooms->rooms[2].floor, 1);
  EXPECT_EQ(rooms->rooms[2].keyframes.size(), 12u);  // With the two top steps (below).
  EXPECT_EQ(rooms->floors.back(), 1);
  // The lowest and highest two steps are within 0.6 m of a floor: their label decides, and the
  // corridor runs there are too short to be rooms of their own: they join the larger neighbour.
  for (const core::RoomData& room : rooms->rooms) EXPECT_NE(room.label, "corridor");
}

TEST(RoomSegmentationTest, FarApartSegmentsWithOneLabelAreTwoRooms) {
  Walk walk;
  walk.Go(P(0, 0), P(3, 0), 10, "corridor")
      .Go(P(3.3, 0), P(8, 0), 16, "office")
      .Go(P(8.3, 0), P(11, 0), 10, "corridor");
  auto rooms = Segment(walk);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->rooms.size(), 3u);
  EXPECT_EQ(rooms->rooms[0].label, "corridor");
  EXPECT_EQ(rooms->rooms[2].label, "corridor");
  EXPECT_EQ(rooms->room_of_keyframe.front(), 0);
  EXPECT_EQ(rooms->room_of_keyframe.back(), 2);
}

TEST(RoomSegmentationTest, RevisitingARoomLaterJoinsItsEarlierSegment) {
  Walk walk;
  walk.Go(P(0, 0), P(3, 0), 10, "living_room")
      .Go(P(3.3, 0), P(6, 0), 10, "kitchen")
      .Go(P(6, 1), P(3.3, 1), 10, "kitchen")
      .Go(P(3, 0.8), P(0, 0.8), 10, "living_room")  // Another path, 0.8 m from the first.
      .Go(P(0, 3), P(0, 6), 10, "corridor");
  auto rooms = Segment(walk);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->rooms.size(), 3u);
  EXPECT_EQ(rooms->rooms[0].label, "living_room");
  EXPECT_EQ(rooms->rooms[0].keyframes.size(), 20u);
  EXPECT_EQ(rooms->rooms[1].keyframes.size(), 20u);
  EXPECT_EQ(rooms->rooms[2].label, "corridor");
}

TEST(RoomSegmentationTest, KeyframesWithoutEvidenceFollowTheirNeighbours) {
  Walk walk;
  walk.Go(P(0, 0), P(2, 0), 8, "bedroom")
      .Go(P(2.3, 0), P(3, 0), 4, "")
      .Go(P(3.3, 0), P(5, 0), 8, "bedroom");
  auto rooms = Segment(walk);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->rooms.size(), 1u);
  EXPECT_EQ(rooms->rooms[0].label, "bedroom");
}

TEST(RoomSegmentationTest, GivenFloorsOverrideHeights) {
  Walk walk;
  walk.Go(P(0, 0), P(3, 0), 10, "office").Go(P(3, 0), P(0, 0), 10, "office");
  for (size_t k = 10; k < 20; ++k) walk.mutable_keyframes()[k].floor = 2;
  auto rooms = Segment(walk);
  EXO_ASSERT_OK(rooms);
  ASSERT_EQ(rooms->rooms.size(), 2u);
  EXPECT_EQ(rooms->rooms[1].floor, 2);
}

TEST(RoomSegmentationTest, ViewLeadPutsTheDoorWhereTheBodyPassesIt) {
  // A forward camera sees the kitchen 3 keyframes (0.9 m) before the body is in it.
  Walk walk;
  walk.Go(P(0, 0), P(1.8, 0), 7, "corridor").Go(P(2.1, 0), P(5.7, 0), 13, "kitchen");
  RoomSegmentationOptions options;
  auto own = SegmentRooms(walk.keyframes(), options);
  EXO_ASSERT_OK(own);
  ASSERT_EQ(own->rooms.size(), 2u);
  EXPECT_EQ(own->rooms[1].keyframes.size(), 13u);
  options.view_lead_m = 0.85;
  auto lead = SegmentRooms(walk.keyframes(), options);
  EXO_ASSERT_OK(lead);
  ASSERT_EQ(lead->rooms.size(), 2u);
  EXPECT_EQ(lead->rooms[0].keyframes.size(), 10u);
  EXPECT_EQ(lead->rooms[1].label, "kitchen");
  EXPECT_EQ(lead->rooms[1].keyframes.front().seq, 10);
}

TEST(RoomSegmentationTest, MakesRoomKeyframesFromStoredKeyframes) {
  core::KeyframeData kf;
  kf.seq = 4;
  kf.timestamp_s = 2.5;
  kf.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 2, 3.3));
  kf.room_labels = {{"office", 0.9f}, {"corridor", 0.1f}};
  const RoomKeyframe rk = MakeRoomKeyframe(kf, 7);
  EXPECT_EQ(rk.ref, (core::KeyframeRef{7, 4}));
  EXPECT_EQ(rk.timestamp_s, 2.5);
  EXPECT_EQ(rk.p_world, Eigen::Vector3d(1, 2, 3.3));
  EXPECT_FALSE(rk.floor.has_value());
  ASSERT_EQ(rk.labels.size(), 2u);
}

TEST(RoomSegmentationTest, BadInputsAreErrors) {
  EXO_EXPECT_OK(SegmentRooms({}, {}));
  EXPECT_TRUE(SegmentRooms({}, {})->rooms.empty());
  Walk walk;
  walk.Go(P(0, 0), P(1, 0), 4, "office");
  std::vector<RoomKeyframe> backwards = walk.keyframes();
  backwards[2].timestamp_s = -1.0;
  EXPECT_EQ(SegmentRooms(backwards, {}).status().code(), StatusCode::kInvalidArgument);
  std::vector<RoomKeyframe> nan = walk.keyframes();
  nan[1].p_world.x() = NAN;
  EXPECT_FALSE(SegmentRooms(nan, {}).ok());
  std::vector<RoomKeyframe> unnamed = walk.keyframes();
  unnamed[0].labels[0].label.clear();
  EXPECT_FALSE(SegmentRooms(unnamed, {}).ok());
  RoomSegmentationOptions options;
  options.switch_probability = 1.5;
  EXPECT_FALSE(SegmentRooms(walk.keyframes(), options).ok());
  options = {};
  options.stairs_tolerance_m = 2.0;
  EXPECT_FALSE(SegmentRooms(walk.keyframes(), options).ok());
  options = {};
  options.view_lead_m = -1.0;
  EXPECT_FALSE(SegmentRooms(walk.keyframes(), options).ok());
}

}  // namespace
}  // namespace exo::pipeline::rooms
