// The live loop's frame sets by trigger (FrameSetGrouping::kByTrigger), packets delivered by hand:
// a 20 Hz trigger camera, a 15 Hz RGB-D camera, a 200 Hz IMU.
#include "pipeline/live/internal/frame_sets.h"

#include <thread>

#include <gtest/gtest.h>

namespace exo::pipeline::live::internal {
namespace {

constexpr int kTrigger = 0, kRgbd = 1, kImu = 2;

std::vector<StreamSetup> Streams() {
  return {{"cam0", StreamRole::kMember, 0, true},
          {"rgbd", StreamRole::kMember, 1, false},
          {"imu0", StreamRole::kImu, -1, false}};
}

SensorPacket Packet(int stream, size_t index, double t) {
  SensorPacket p;
  p.stream = stream;
  p.index = index;
  p.timestamp_s = t;
  p.arrival = Clock::now();
  p.imu.timestamp_s = t;
  return p;
}

void DeliverImuUpTo(FrameSetAssembler& sets, double t, size_t* next) {
  while (*next * 0.005 <= t) {
    sets.Deliver(Packet(kImu, *next, *next * 0.005));
    ++*next;
  }
}

TEST(FrameSetsTest, ATriggersSetTakesTheOtherCamerasFramesSinceTheLastTrigger) {
  FrameSetAssembler sets(Streams(), /*paced=*/true, 8, 0.05);
  size_t imu = 0;
  // Trigger at 0, 0.05, 0.10, 0.15, 0.20; RGB-D at 0, 1/15, 2/15, 0.20; then both end.
  for (size_t k = 0; k < 5; ++k) sets.Deliver(Packet(kTrigger, k, 0.05 * k));
  for (size_t k = 0; k < 4; ++k) sets.Deliver(Packet(kRgbd, k, k / 15.0));
  DeliverImuUpTo(sets, 0.3, &imu);
  for (int s : {kTrigger, kRgbd, kImu}) sets.EndOfStream(s, Status::Ok());
  // Expected: {0: both at 0}, {0.05}, {0.10: RGB-D 1/15 attached}, {0.15: 2/15}, {0.20: both}.
  const std::vector<std::pair<double, std::vector<double>>> expected = {{0.0, {0.0, 0.0}},
                                                                        {0.05, {0.05}},
                                                                        {0.10, {0.10, 1 / 15.0}},
                                                                        {0.15, {0.15, 2 / 15.0}},
                                                                        {0.20, {0.20, 0.20}}};
  for (const auto& [t, members] : expected) {
    std::optional<FrameSet> set = sets.Next();
    ASSERT_TRUE(set.has_value()) << t;
    EXPECT_DOUBLE_EQ(set->timestamp_s, t);
    ASSERT_EQ(set->members.size(), members.size()) << t;
    for (size_t m = 0; m < members.size(); ++m) {
      EXPECT_DOUBLE_EQ(set->members[m].timestamp_s, members[m]) << t;
    }
  }
  EXPECT_FALSE(sets.Next().has_value());
}

TEST(FrameSetsTest, TwoFramesOfOneCameraBeforeATriggerMakeASetOfTheEarlierOne) {
  FrameSetAssembler sets(Streams(), /*paced=*/true, 8, 0.05);
  size_t imu = 0;
  sets.Deliver(Packet(kTrigger, 0, 0.0));
  sets.Deliver(Packet(kTrigger, 1, 0.10));  // The trigger missed 0.05.
  for (size_t k = 0; k < 3; ++k) sets.Deliver(Packet(kRgbd, k, 0.04 * k));
  DeliverImuUpTo(sets, 0.2, &imu);
  for (int s : {kTrigger, kRgbd, kImu}) sets.EndOfStream(s, Status::Ok());
  std::vector<std::pair<double, size_t>> got;
  while (std::optional<FrameSet> set = sets.Next()) {
    got.push_back({set->timestamp_s, set->members.size()});
  }
  const std::vector<std::pair<double, size_t>> expected = {{0.0, 2}, {0.04, 1}, {0.10, 2}};
  EXPECT_EQ(got, expected);
}

// Live (not paced): the trigger's set goes as soon as its frame and the IMU are in, without
// waiting for the RGB-D camera's next frame when it is not due before the trigger.
TEST(FrameSetsTest, LiveATriggerDoesNotWaitForACameraWhoseNextFrameIsNotDue) {
  FrameSetAssembler sets(Streams(), /*paced=*/false, 8, /*max_wait_s=*/5.0);
  size_t imu = 0;
  sets.Deliver(Packet(kTrigger, 0, 0.0));
  sets.Deliver(Packet(kRgbd, 0, 0.0));
  sets.Deliver(Packet(kRgbd, 1, 1 / 15.0));  // Its spacing is known from here: 66.7 ms.
  sets.Deliver(Packet(kTrigger, 1, 0.05));
  sets.Deliver(Packet(kTrigger, 2, 0.10));
  DeliverImuUpTo(sets, 0.2, &imu);
  ASSERT_TRUE(sets.Next().has_value());  // 0
  ASSERT_TRUE(sets.Next().has_value());  // 0.05
  // At 0.10 the RGB-D frame 1/15 is attached; its next (2/15 = 0.133) is not due by 0.10.
  const Clock::time_point start = Clock::now();
  std::optional<FrameSet> set = sets.Next();
  ASSERT_TRUE(set.has_value());
  EXPECT_DOUBLE_EQ(set->timestamp_s, 0.10);
  EXPECT_EQ(set->members.size(), 2u);
  EXPECT_LT(Clock::now() - start, std::chrono::seconds(1));  // Not the 5 s max_wait.
  // At 0.15 the RGB-D frame 2/15 is due (before 0.15): the set waits for it.
  sets.Deliver(Packet(kTrigger, 3, 0.15));
  std::thread late([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    sets.Deliver(Packet(kRgbd, 2, 2 / 15.0));
  });
  set = sets.Next();
  late.join();
  ASSERT_TRUE(set.has_value());
  EXPECT_DOUBLE_EQ(set->timestamp_s, 0.15);
  ASSERT_EQ(set->members.size(), 2u);
  EXPECT_DOUBLE_EQ(set->members[1].timestamp_s, 2 / 15.0);
  sets.Close();
}

}  // namespace
}  // namespace exo::pipeline::live::internal
