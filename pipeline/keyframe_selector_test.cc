#include "pipeline/keyframe_selector.h"

#include <cmath>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::pipeline {
namespace {

core::SE3 At(double x, double yaw_rad = 0.0) {
  return core::SE3(Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ())),
                   Eigen::Vector3d(x, 0, 0));
}

TEST(KeyframeSelectorTest, EveryThirtyCentimetresOnAStraightLine) {
  // 7 mm steps (no frame lands exactly on the 0.3 m boundary): the first frame at or past 0.3 m
  // from the last keyframe is step 43 (0.301 m), so keyframes at 0, 43, 86, ..., 258 -> 7.
  std::vector<core::SE3> poses;
  for (int i = 0; i <= 300; ++i) poses.push_back(At(i * 0.007));
  const std::vector<size_t> kf = SelectKeyframes(poses, {});
  ASSERT_EQ(kf.size(), 7u);
  for (size_t k = 0; k < kf.size(); ++k) EXPECT_EQ(kf[k], 43 * k);
}

TEST(KeyframeSelectorTest, TurningInPlaceEveryFifteenDegrees) {
  // 0.7 degree steps: the first at or past 15 degrees is step 22 (15.4), so keyframes at 0, 22,
  // ..., 110 over 130 steps -> 6.
  std::vector<core::SE3> poses;
  for (int i = 0; i <= 130; ++i) poses.push_back(At(0.0, i * 0.7 * M_PI / 180.0));
  const std::vector<size_t> kf = SelectKeyframes(poses, {});
  ASSERT_EQ(kf.size(), 6u);
  for (size_t k = 0; k < kf.size(); ++k) EXPECT_EQ(kf[k], 22 * k);
}

TEST(KeyframeSelectorTest, StandingStillGivesOneKeyframe) {
  std::vector<core::SE3> poses(100, At(1.0, 0.2));
  EXPECT_EQ(SelectKeyframes(poses, {}).size(), 1u);
}

// A thigh-mounted unit walking along x at 0.5 m/s: pitch swings +-25 degrees about the body's
// lateral axis each 1.1 s stride, and the heading turns 90 degrees once. With the up axis known
// only the distance and the turn make keyframes; counting the whole rotation, the swing does too.
TEST(KeyframeSelectorTest, HeadingRuleIgnoresThighSwing) {
  std::vector<core::SE3> poses;
  for (int i = 0; i <= 400; ++i) {  // 20 s at 20 Hz, 10 m.
    const double t = 0.05 * i;
    const double yaw = t < 10.0 ? 0.0 : std::min(1.0, (t - 10.0) / 2.0) * M_PI / 2.0;
    const double pitch = 25.0 * M_PI / 180.0 * std::sin(2.0 * M_PI * t / 1.1);
    const Eigen::Quaterniond q(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()));
    poses.emplace_back(q, Eigen::Vector3d(0.5 * t, 0.0, 0.0));
  }
  KeyframeSelectorOptions heading;
  heading.up_world = Eigen::Vector3d::UnitZ();
  // 10 m at 0.3 m: 34 by distance (first included); the 90-degree turn over 2 s (1 m) adds at
  // most 6 for its 15-degree steps, of which some coincide with distance ones.
  const size_t with_heading = SelectKeyframes(poses, heading).size();
  EXPECT_GE(with_heading, 34u);
  EXPECT_LE(with_heading, 40u);
  // The swing alone passes 15 degrees several times per stride.
  EXPECT_GT(SelectKeyframes(poses, {}).size(), 2 * with_heading);
}

TEST(KeyframeSelectorTest, HeadingChangeIsTheTwistAboutUp) {
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  const Eigen::Quaterniond a(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  // Yaw by 40 degrees on top of a, then tilt about a horizontal axis: the twist stays 40.
  const Eigen::Quaterniond b =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitX())) *
      Eigen::Quaterniond(Eigen::AngleAxisd(40 * M_PI / 180, up)) * a;
  const Eigen::Quaterniond yawed = Eigen::Quaterniond(Eigen::AngleAxisd(40 * M_PI / 180, up)) * a;
  EXPECT_NEAR(HeadingChange(a, yawed, up), 40 * M_PI / 180, 1e-12);
  EXPECT_NEAR(HeadingChange(yawed, a, up), -40 * M_PI / 180, 1e-12);
  // Pure tilt: no heading change.
  const Eigen::Quaterniond tilted =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitY())) * a;
  EXPECT_NEAR(HeadingChange(a, tilted, up), 0.0, 1e-12);
  // Tilt and yaw together: the twist is neither 0 nor the whole angle.
  const double mixed = HeadingChange(a, b, up);
  EXPECT_GT(std::abs(mixed), 0.3);
  EXPECT_LT(std::abs(mixed), core::RotationAngle(b * a.conjugate()));
  // A sign flip of the quaternion is the same rotation.
  const Eigen::Quaterniond minus_yawed(-yawed.w(), -yawed.x(), -yawed.y(), -yawed.z());
  EXPECT_NEAR(HeadingChange(a, minus_yawed, up), 40 * M_PI / 180, 1e-12);
}

TEST(KeyframeSelectorTest, OptionsAreValidated) {
  KeyframeSelectorOptions options;
  options.min_distance_m = 0.0;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options.min_distance_m = 0.3;
  options.min_angle_rad = std::nan("");
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options.min_angle_rad = 0.2;
  options.up_world = Eigen::Vector3d(0, 0, 2);
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options.up_world = Eigen::Vector3d(0, 0, 1);
  EXO_EXPECT_OK(options.Validate());
}

}  // namespace
}  // namespace exo::pipeline
