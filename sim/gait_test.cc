#include "sim/gait.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "sim/imu_model.h"

namespace exo::sim {
namespace {

using Eigen::Vector3d;

const std::vector<Vector3d> kCornerRoute = {{0, 0, 0}, {3, 0, 0}, {3, 3, 0}};

GaitTrajectory MakeGait(const std::vector<Vector3d>& route, const GaitOptions& options = {}) {
  auto gait = GaitTrajectory::Create(route, options);
  EXO_EXPECT_OK(gait);
  return *gait;
}

// Horizontal distance from p to the polyline through the route.
double DistanceToRoute(const std::vector<Vector3d>& route, const Vector3d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i + 1 < route.size(); ++i) {
    const Eigen::Vector2d a = route[i].head<2>();
    const Eigen::Vector2d ab = route[i + 1].head<2>() - a;
    const double s = std::clamp((p.head<2>() - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (p.head<2>() - (a + s * ab)).norm());
  }
  return best;
}

// Pitch of R = Rz(yaw) Ry(pitch) Rx(roll): R(2, 0) = -sin(pitch).
double Pitch(const core::SE3& T) { return -std::asin(T.RotationMatrix()(2, 0)); }

TEST(GaitTrajectoryTest, WalksTheCornerRouteAtTheRequestedSpeed) {
  const GaitTrajectory gait = MakeGait(kCornerRoute);
  const GaitOptions options;
  // 6 m at 0.5 m/s plus the default 1 s of ramps (half a ramp each end at zero speed).
  EXPECT_NEAR(gait.duration_s(), 6.0 / 0.5 + options.ramp_s, 1e-9);

  const core::Trajectory poses = gait.Sample(100.0);
  ASSERT_FALSE(poses.empty());
  double mean_height_m = 0.0;
  double max_deviation_m = 0.0;
  for (const core::StampedPose& pose : poses) {
    mean_height_m += pose.T_world_body.translation().z();
    max_deviation_m =
        std::max(max_deviation_m, DistanceToRoute(kCornerRoute, pose.T_world_body.translation()));
  }
  mean_height_m /= static_cast<double>(poses.size());
  // The corner is cut by ~0.2 * turn radius; sway adds 2 cm.
  EXPECT_LT(max_deviation_m, options.turn_radius_m);
  // Bounce averages out; the foot-strike dips lower the mean by well under 1 mm.
  EXPECT_NEAR(mean_height_m, options.sensor_height_m, 0.005);
  EXPECT_TRUE(poses.front().T_world_body.translation().isApprox(Vector3d(0, 0, 0.55), 1e-9));
  EXPECT_LT((poses.back().T_world_body.translation() - Vector3d(3, 3, 0.55)).norm(), 1e-3);

  // Walking speed during the cruise is the requested one (slower only through the corner).
  const BodyState cruise = gait.Evaluate(3.0);
  EXPECT_NEAR(cruise.v_world_m_s.x(), options.speed_m_s, 0.15);  // Sway and bounce add a little.
  // Heading follows the route: body x points along +x first, along +y after the corner.
  EXPECT_GT(gait.Evaluate(3.0).T_world_body.RotationMatrix()(0, 0), 0.9);
  EXPECT_GT(gait.Evaluate(gait.duration_s() - 2.0).T_world_body.RotationMatrix()(1, 0), 0.9);
}

TEST(GaitTrajectoryTest, StartsAndEndsAtRest) {
  const GaitTrajectory gait = MakeGait(kCornerRoute);
  for (double t : {-1.0, 0.0, gait.duration_s(), gait.duration_s() + 5.0}) {
    const BodyState state = gait.Evaluate(t);
    EXPECT_LT(state.v_world_m_s.norm(), 1e-6) << t;
    EXPECT_LT(state.omega_body_rad_s.norm(), 1e-6) << t;
    EXPECT_LT(state.a_world_m_s2.norm(), 1e-3) << t;
  }
  EXPECT_EQ(gait.Evaluate(-1.0).t_s, 0.0);
  EXPECT_EQ(gait.Evaluate(1e6).t_s, gait.duration_s());
}

TEST(GaitTrajectoryTest, ThighPitchPeaksNearTheAmplitude) {
  const GaitOptions options;
  const GaitTrajectory gait = MakeGait(kCornerRoute, options);
  double max_pitch = 0.0;
  for (const core::StampedPose& pose : gait.Sample(200.0)) {
    max_pitch = std::max(max_pitch, std::abs(Pitch(pose.T_world_body)));
  }
  // The swing peaks at the amplitude; the foot-strike jolt (sigma * impact rate * 0.61 = 0.05 rad)
  // lands on top of it.
  EXPECT_GT(max_pitch, options.thigh_pitch_amplitude_rad);
  EXPECT_LT(max_pitch, 1.2 * options.thigh_pitch_amplitude_rad);
}

TEST(GaitTrajectoryTest, ImuPeaksMatchThePaperSequences) {
  const GaitOptions options;
  const GaitTrajectory gait = MakeGait(kCornerRoute, options);
  double max_accel = 0.0;
  double max_gyro = 0.0;
  for (const core::StampedPose& pose : gait.Sample(200.0)) {
    const core::ImuSample imu = IdealImuSample(gait.Evaluate(pose.timestamp_s));
    max_accel = std::max(max_accel, imu.accel_m_s2.norm());
    max_gyro = std::max(max_gyro, imu.gyro_rad_s.norm());
  }
  // Paper, Exp. B: H2 peaks at 37.6 m/s^2 and 4.4 rad/s, H3 at 55.1 m/s^2 and 5.0 rad/s.
  EXPECT_GE(max_accel, 30.0);
  EXPECT_LE(max_accel, 55.0);
  EXPECT_NEAR(max_accel, options.impact_peak_m_s2, 3.0);
  EXPECT_GE(max_gyro, 2.0);
  EXPECT_LE(max_gyro, 6.0);
}

TEST(GaitTrajectoryTest, ClimbsAStairFlight) {
  const GaitOptions options;
  const GaitTrajectory gait = MakeGait({{0, 0, 0}, {1.2, 0, 0.6}}, options);
  const Vector3d start = gait.Evaluate(0.0).T_world_body.translation();
  const Vector3d end = gait.Evaluate(gait.duration_s()).T_world_body.translation();
  // The last strike's dip may still be fading at the end (<0.4 mm).
  EXPECT_NEAR(end.z() - start.z(), 0.6, 1e-3);
  EXPECT_NEAR(start.z(), options.sensor_height_m, 1e-9);
  EXPECT_NEAR((end - start).x(), 1.2, 1e-3);
  // Halfway up the flight the unit is halfway up (within bounce and dips).
  const double mid_z = gait.Evaluate(0.5 * gait.duration_s()).T_world_body.translation().z();
  EXPECT_NEAR(mid_z, 0.3 + options.sensor_height_m, 0.04);
}

TEST(GaitTrajectoryTest, DerivativesMatchFiniteDifferences) {
  const GaitTrajectory gait = MakeGait({{0, 0, 0}, {2, 0, 0}, {2, 2, 0.5}, {0, 2, 0.5}});
  auto position = [&](double t) { return gait.Evaluate(t).T_world_body.translation(); };
  double max_v_error = 0.0;
  double max_a_error = 0.0;
  double max_omega_error = 0.0;
  // Every 37 ms: lands at all phases of the gait, on pulses, corners and ramps.
  for (double t = 0.01; t < gait.duration_s() - 0.01; t += 0.037) {
    const BodyState state = gait.Evaluate(t);
    const double h = 1e-4;  // Truncation ~h^2 * jerk / 6, rounding ~1e-16 * 3 m / h^2.
    const Vector3d v_fd = (position(t + h) - position(t - h)) / (2 * h);
    const Vector3d a_fd = (position(t + h) - 2 * position(t) + position(t - h)) / (h * h);
    const Eigen::Quaterniond dq = gait.Evaluate(t - h).T_world_body.rotation().conjugate() *
                                  gait.Evaluate(t + h).T_world_body.rotation();
    const Vector3d omega_fd = core::LogSO3(dq) / (2 * h);
    max_v_error = std::max(max_v_error, (v_fd - state.v_world_m_s).norm());
    max_a_error = std::max(max_a_error, (a_fd - state.a_world_m_s2).norm());
    max_omega_error = std::max(max_omega_error, (omega_fd - state.omega_body_rad_s).norm());
  }
  // Measured: 3.2e-6 m/s, 1.1e-4 m/s^2 (against pulse peaks of ~30 m/s^2), 3.1e-5 rad/s; the
  // finite differences' own truncation error dominates.
  EXPECT_LT(max_v_error, 1e-5);
  EXPECT_LT(max_a_error, 1e-3);
  EXPECT_LT(max_omega_error, 1e-4);
}

TEST(GaitTrajectoryTest, UTurnStaysFinite) {
  const GaitTrajectory gait = MakeGait({{0, 0, 0}, {2, 0, 0}, {0, 0, 0}});
  double max_gyro = 0.0;
  for (const core::StampedPose& pose : gait.Sample(200.0)) {
    const BodyState state = gait.Evaluate(pose.timestamp_s);
    ASSERT_TRUE(state.a_world_m_s2.allFinite() && state.omega_body_rad_s.allFinite());
    max_gyro = std::max(max_gyro, state.omega_body_rad_s.norm());
  }
  // The walker slows and turns on the spot: pi rad over the kernel's width.
  EXPECT_LT(max_gyro, 8.0);
  EXPECT_NEAR(gait.Evaluate(gait.duration_s()).T_world_body.RotationMatrix()(0, 0), -1.0, 1e-3);
}

TEST(GaitTrajectoryTest, SampleTimestampsAreExactMultiples) {
  const GaitTrajectory gait = MakeGait({{0, 0, 0}, {1, 0, 0}});
  const core::Trajectory poses = gait.Sample(30.0);
  ASSERT_EQ(poses.size(), static_cast<size_t>(std::floor(gait.duration_s() * 30.0)) + 1);
  for (size_t k = 0; k < poses.size(); ++k) EXPECT_EQ(poses[k].timestamp_s, k / 30.0);
  EXPECT_TRUE(gait.Sample(0.0).empty());
  EXPECT_TRUE(gait.Sample(std::nan("")).empty());
}

TEST(GaitTrajectoryTest, ShortRouteShortensTheRamps) {
  const GaitTrajectory gait = MakeGait({{0, 0, 0}, {0.2, 0, 0}});
  // 0.2 m at 0.5 m/s: ramps of 0.4 s each, no cruise.
  EXPECT_NEAR(gait.duration_s(), 0.8, 1e-9);
  EXPECT_NEAR(gait.Evaluate(gait.duration_s()).T_world_body.translation().x(), 0.2, 1e-3);
}

TEST(GaitTrajectoryTest, RejectsInvalidOptions) {
  auto rejects = [](void (*mutate)(GaitOptions&)) {
    GaitOptions options;
    mutate(options);
    const Status status = options.Validate();
    const auto gait = GaitTrajectory::Create(kCornerRoute, options);
    return status.code() == StatusCode::kInvalidArgument &&
           gait.status().code() == StatusCode::kInvalidArgument;
  };
  EXO_EXPECT_OK(GaitOptions().Validate());
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.speed_m_s = 0.0; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.speed_m_s = 2.5; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.speed_m_s = std::nan(""); }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.stride_frequency_hz = -1.0; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.thigh_pitch_amplitude_rad = -0.1; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.bounce_amplitude_m = INFINITY; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.sensor_height_m = 0.0; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.impact_peak_m_s2 = 9.0; }));  // Below gravity.
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.impact_peak_rad_s = -1.0; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.turn_radius_m = 0.0; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.sway_amplitude_m = -0.01; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.roll_amplitude_rad = 0.6; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.impact_width_s = 0.001; }));
  EXPECT_TRUE(rejects([](GaitOptions& o) { o.ramp_s = 0.0; }));
  GaitOptions slow;
  slow.speed_m_s = 2.0;  // The closed upper bound is accepted.
  EXO_EXPECT_OK(slow.Validate());
}

TEST(GaitTrajectoryTest, RejectsDegenerateRoutes) {
  auto code = [](const std::vector<Vector3d>& route) {
    return GaitTrajectory::Create(route).status().code();
  };
  EXPECT_EQ(code({}), StatusCode::kInvalidArgument);
  EXPECT_EQ(code({{1, 2, 0}}), StatusCode::kInvalidArgument);
  EXPECT_EQ(code({{1, 2, 0}, {1, 2, 0}}), StatusCode::kInvalidArgument);
  EXPECT_EQ(code({{0, 0, 0}, {std::nan(""), 0, 0}}), StatusCode::kInvalidArgument);
  EXPECT_EQ(code({{0, 0, 0}, {0, 0, 2}}), StatusCode::kInvalidArgument);     // A ladder.
  EXPECT_EQ(code({{0, 0, 0}, {0.5, 0, 1}}), StatusCode::kInvalidArgument);   // 63 degrees.
  EXPECT_EQ(code({{0, 0, 0}, {0.05, 0, 0}}), StatusCode::kInvalidArgument);  // 5 cm.
  // Consecutive duplicates are dropped rather than rejected.
  EXPECT_EQ(code({{0, 0, 0}, {0, 0, 0}, {1, 0, 0}}), StatusCode::kOk);
}

}  // namespace
}  // namespace exo::sim
