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

// While the odometry waits for the trigger, an RGB-D frame that will be attached to it is handed
// over as a preview (tracked then, off the trigger's path) once the IMU has reached it; it still
// comes in the trigger's set. A frame at a trigger's time is not previewed: it is tracked with
// the trigger's images, in parallel.
TEST(FrameSetsTest, AFrameAttachedToTheNextTriggerIsPreviewedWhileTheTriggerIsAwaited) {
  FrameSetAssembler sets(Streams(), /*paced=*/false, 8, /*max_wait_s=*/5.0);
  size_t imu = 0;
  sets.Deliver(Packet(kTrigger, 0, 0.0));
  sets.Deliver(Packet(kRgbd, 0, 0.0));
  sets.Deliver(Packet(kTrigger, 1, 0.05));   // The trigger's period is known from here.
  sets.Deliver(Packet(kRgbd, 1, 1 / 15.0));  // Before the trigger 0.10.
  DeliverImuUpTo(sets, 0.05, &imu);
  std::optional<FrameSet> set = sets.Next();
  ASSERT_TRUE(set.has_value());
  EXPECT_FALSE(set->preview);  // 0: both at the trigger's time, no preview.
  EXPECT_EQ(set->members.size(), 2u);
  set = sets.Next();  // 1/15 is not previewed before the set 0.05 has gone.
  ASSERT_TRUE(set.has_value());
  EXPECT_FALSE(set->preview);
  EXPECT_DOUBLE_EQ(set->timestamp_s, 0.05);
  EXPECT_EQ(set->members.size(), 1u);
  // The IMU up to 0.075 reaches 1/15.
  DeliverImuUpTo(sets, 0.076, &imu);
  set = sets.Next();
  ASSERT_TRUE(set.has_value());
  EXPECT_TRUE(set->preview);
  ASSERT_EQ(set->members.size(), 1u);
  EXPECT_DOUBLE_EQ(set->members[0].timestamp_s, 1 / 15.0);
  ASSERT_FALSE(set->imu.empty());
  EXPECT_GE(set->imu.back().timestamp_s, 1 / 15.0);  // Up to the first sample at or after it.
  EXPECT_LT(set->imu.back().timestamp_s, 1 / 15.0 + 0.005);
  // Then the trigger: the frame comes again, attached, and is not previewed twice.
  sets.Deliver(Packet(kTrigger, 2, 0.10));
  DeliverImuUpTo(sets, 0.10, &imu);
  set = sets.Next();
  ASSERT_TRUE(set.has_value());
  EXPECT_FALSE(set->preview);
  EXPECT_DOUBLE_EQ(set->timestamp_s, 0.10);
  ASSERT_EQ(set->members.size(), 2u);
  EXPECT_DOUBLE_EQ(set->members[1].timestamp_s, 1 / 15.0);
  sets.Close();
}

// The pose needs the IMU up to the set's time, not past it: a set goes once the sample at (or
// after) its time is in; the window solve then takes the next one through NextImu, which waits
// for it and (live) gives up after the wait limit.
TEST(FrameSetsTest, ASetGoesWithTheImuUpToItsTimeAndNextImuBringsTheSampleAfter) {
  FrameSetAssembler sets(Streams(), /*paced=*/false, 8, /*max_wait_s=*/0.2);
  size_t imu = 0;
  sets.Deliver(Packet(kTrigger, 0, 0.0));
  sets.Deliver(Packet(kRgbd, 0, 0.0));
  DeliverImuUpTo(sets, 0.0, &imu);  // The sample at 0 only.
  std::optional<FrameSet> set = sets.Next();
  ASSERT_TRUE(set.has_value());
  ASSERT_EQ(set->imu.size(), 1u);
  EXPECT_DOUBLE_EQ(set->imu.back().timestamp_s, 0.0);
  std::thread later([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    DeliverImuUpTo(sets, 0.012, &imu);  // 0.005 and 0.010.
  });
  std::optional<core::ImuSample> next = sets.NextImu();
  later.join();
  ASSERT_TRUE(next.has_value());
  EXPECT_DOUBLE_EQ(next->timestamp_s, 0.005);
  next = sets.NextImu();  // Already queued.
  ASSERT_TRUE(next.has_value());
  EXPECT_DOUBLE_EQ(next->timestamp_s, 0.010);
  const Clock::time_point start = Clock::now();
  EXPECT_FALSE(sets.NextImu().has_value());  // Nothing comes: not after the 0.2 s limit.
  EXPECT_LT(Clock::now() - start, std::chrono::seconds(2));
  sets.Close();
}

}  // namespace
}  // namespace exo::pipeline::live::internal
