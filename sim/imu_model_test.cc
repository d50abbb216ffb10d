#include "sim/imu_model.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/se3.h"
#include "core/status_testing.h"

namespace exo::sim {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

// A corner and a stair flight in the first 10 s (the walk lasts 12 s).
const std::vector<Vector3d> kRoute = {{0, 0, 0}, {2, 0, 0}, {2, 2, 0}, {2, 3.2, 0.6}};
const Vector3d kGravityWorld(0.0, 0.0, -kGravity_m_s2);

GaitTrajectory MakeGait() {
  auto gait = GaitTrajectory::Create(kRoute);
  EXO_EXPECT_OK(gait);
  return *gait;
}

struct NavState {
  Quaterniond q_world_body;
  Vector3d v_world;
  Vector3d p_world;
};

struct NavRate {
  Eigen::Vector4d dq;  // Quaternion derivative as (w, x, y, z).
  Vector3d dv;
  Vector3d dp;
};

NavRate Rate(const NavState& x, const core::ImuSample& imu) {
  const Quaterniond omega(0.0, imu.gyro_rad_s.x(), imu.gyro_rad_s.y(), imu.gyro_rad_s.z());
  const Quaterniond dq = x.q_world_body * omega;
  return {0.5 * Eigen::Vector4d(dq.w(), dq.x(), dq.y(), dq.z()),
          x.q_world_body * imu.accel_m_s2 + kGravityWorld, x.v_world};
}

NavState Step(const NavState& x, const NavRate& k, double h) {
  const Eigen::Vector4d q = Eigen::Vector4d(x.q_world_body.w(), x.q_world_body.x(),
                                            x.q_world_body.y(), x.q_world_body.z()) +
                            h * k.dq;
  return {Quaterniond(q[0], q[1], q[2], q[3]), x.v_world + h * k.dv, x.p_world + h * k.dp};
}

struct IntegrationError {
  double position_m = 0.0;
  double rotation_deg = 0.0;
};

void Accumulate(const NavState& x, const BodyState& truth, IntegrationError* error) {
  error->position_m =
      std::max(error->position_m, (x.p_world - truth.T_world_body.translation()).norm());
  error->rotation_deg =
      std::max(error->rotation_deg,
               core::RotationAngle(truth.T_world_body.rotation().conjugate() * x.q_world_body) *
                   180.0 / std::numbers::pi);
}

NavState TrueState(const BodyState& s) {
  return {s.T_world_body.rotation(), s.v_world_m_s, s.T_world_body.translation()};
}

// Scheme: classic RK4 on (q, v, p) at the 200 Hz step, evaluating the noise-free IMU of the
// continuous trajectory at t, t + dt/2 and t + dt (IdealImuSample at sub-steps), quaternion
// renormalised after each step. RK4 because dead reckoning is unforgiving: a rotation error dtheta
// leaks gravity into position as g * dtheta * T^2 / 2 ~ 500 m/rad over 10 s, so 1 mm needs
// ~1e-6 rad, which a second-order scheme at 200 Hz cannot give across 20 ms foot-strike pulses
// (see the midpoint test below). This checks that the synthetic IMU is the exact derivative of the
// poses, independently of the sampling rate.
TEST(ImuModelTest, NoiseFreeImuIntegratesBackToThePoses) {
  const GaitTrajectory gait = MakeGait();
  ASSERT_GT(gait.duration_s(), 10.0);
  const double dt = 1.0 / 200.0;
  NavState x = TrueState(gait.Evaluate(0.0));
  IntegrationError error;
  for (int k = 0; k < 2000; ++k) {
    const double t = k * dt;
    const core::ImuSample m0 = IdealImuSample(gait.Evaluate(t));
    const core::ImuSample m1 = IdealImuSample(gait.Evaluate(t + 0.5 * dt));
    const core::ImuSample m2 = IdealImuSample(gait.Evaluate(t + dt));
    const NavRate k1 = Rate(x, m0);
    const NavRate k2 = Rate(Step(x, k1, 0.5 * dt), m1);
    const NavRate k3 = Rate(Step(x, k2, 0.5 * dt), m1);
    const NavRate k4 = Rate(Step(x, k3, dt), m2);
    NavRate sum{(k1.dq + 2 * k2.dq + 2 * k3.dq + k4.dq) / 6.0,
                (k1.dv + 2 * k2.dv + 2 * k3.dv + k4.dv) / 6.0,
                (k1.dp + 2 * k2.dp + 2 * k3.dp + k4.dp) / 6.0};
    x = Step(x, sum, dt);
    x.q_world_body.normalize();
    Accumulate(x, gait.Evaluate(t + dt), &error);
  }
  RecordProperty("rk4_max_position_error_m", std::to_string(error.position_m));
  RecordProperty("rk4_max_rotation_error_deg", std::to_string(error.rotation_deg));
  EXPECT_LT(error.position_m, 1e-3);
  EXPECT_LT(error.rotation_deg, 0.1);
}

// Dead reckoning on the 200 Hz samples alone (no sub-steps), with the midpoint scheme of
// discrete preintegration (Forster et al., TRO 2017, as used by VINS-Mono): rotation by Exp of the
// mean rate, velocity and position by the mean world specific force. With `coning`, the
// two-sample coning term (w_k x w_k+1) dt^2 / 12 (Savage, JGCD 1998) is added to the rotation
// vector.
IntegrationError IntegrateSamples(const GaitTrajectory& gait,
                                  const std::vector<core::ImuSample>& imu, size_t steps,
                                  bool coning) {
  NavState x = TrueState(gait.Evaluate(0.0));
  IntegrationError error;
  for (size_t k = 0; k < steps; ++k) {
    const double dt = imu[k + 1].timestamp_s - imu[k].timestamp_s;
    Vector3d phi = 0.5 * (imu[k].gyro_rad_s + imu[k + 1].gyro_rad_s) * dt;
    if (coning) phi += imu[k].gyro_rad_s.cross(imu[k + 1].gyro_rad_s) * dt * dt / 12.0;
    const Quaterniond q_next = (x.q_world_body * core::ExpSO3(phi)).normalized();
    const Vector3d a =
        0.5 * (x.q_world_body * imu[k].accel_m_s2 + q_next * imu[k + 1].accel_m_s2) + kGravityWorld;
    x.p_world += x.v_world * dt + 0.5 * a * dt * dt;
    x.v_world += a * dt;
    x.q_world_body = q_next;
    Accumulate(x, gait.Evaluate(imu[k + 1].timestamp_s), &error);
  }
  return error;
}

// What a consumer of the 200 Hz samples gets. The residual is the second-order scheme's coning
// error (thigh swing about y while turning about z and rolling about x), not the foot-strike
// pulses: measured over 10 s, plain midpoint 1.84 mm / 0.035 deg, with the coning term
// 0.89 mm / 0.035 deg, and both position errors change by < 3% for pulse sigmas of 15-30 ms (the
// peak rotation error is transient, at the pitch jolts). Bounds are these baselines with margin.
TEST(ImuModelTest, MidpointIntegrationOfTheSamplesStaysClose) {
  const GaitTrajectory gait = MakeGait();
  ImuSimOptions options;
  options.add_noise = false;
  const std::vector<core::ImuSample> imu = SimulateImu(gait, options);
  ASSERT_GT(imu.size(), 2001u);
  const IntegrationError midpoint = IntegrateSamples(gait, imu, 2000, /*coning=*/false);
  const IntegrationError coning = IntegrateSamples(gait, imu, 2000, /*coning=*/true);
  RecordProperty("midpoint_max_position_error_m", std::to_string(midpoint.position_m));
  RecordProperty("coning_max_position_error_m", std::to_string(coning.position_m));
  EXPECT_LT(midpoint.position_m, 2.5e-3);
  EXPECT_LT(midpoint.rotation_deg, 0.05);
  EXPECT_LT(coning.position_m, 1.2e-3);
  EXPECT_LT(coning.rotation_deg, 0.05);
}

TEST(ImuModelTest, IdealSampleAtRestReadsGravityUp) {
  BodyState state;
  state.t_s = 2.5;
  state.T_world_body = core::SE3(core::ExpSO3(Vector3d(0.0, 0.3, 0.0)), Vector3d(1, 2, 3));
  const core::ImuSample imu = IdealImuSample(state);
  EXPECT_EQ(imu.timestamp_s, 2.5);
  EXPECT_TRUE(imu.gyro_rad_s.isZero());
  // Pitched by 0.3 rad about y: gravity's reaction (+z world) seen in the body frame.
  EXPECT_TRUE(
      imu.accel_m_s2.isApprox(kGravity_m_s2 * Vector3d(-std::sin(0.3), 0, std::cos(0.3)), 1e-12));
  state.a_world_m_s2 = Vector3d(0, 0, -kGravity_m_s2);  // Free fall.
  EXPECT_LT(IdealImuSample(state).accel_m_s2.norm(), 1e-12);
}

TEST(ImuModelTest, SamplesAreAtTheRateOverTheWholeWalk) {
  const GaitTrajectory gait = MakeGait();
  ImuSimOptions options;
  options.rate_hz = 100.0;
  const std::vector<core::ImuSample> imu = SimulateImu(gait, options);
  ASSERT_EQ(imu.size(), static_cast<size_t>(std::floor(gait.duration_s() * 100.0)) + 1);
  for (size_t k = 0; k < imu.size(); ++k) ASSERT_EQ(imu[k].timestamp_s, k / 100.0);
}

// Std of (noisy - ideal) over the stacked axes.
double NoiseStd(const std::vector<core::ImuSample>& noisy,
                const std::vector<core::ImuSample>& ideal, bool gyro) {
  double sum_sq = 0.0;
  for (size_t k = 0; k < noisy.size(); ++k) {
    const Vector3d d = gyro ? Vector3d(noisy[k].gyro_rad_s - ideal[k].gyro_rad_s)
                            : Vector3d(noisy[k].accel_m_s2 - ideal[k].accel_m_s2);
    sum_sq += d.squaredNorm();
  }
  return std::sqrt(sum_sq / (3.0 * static_cast<double>(noisy.size())));
}

TEST(ImuModelTest, WhiteNoiseHasTheDiscreteStd) {
  const GaitTrajectory gait = MakeGait();
  ImuSimOptions options;
  options.add_noise = false;
  const std::vector<core::ImuSample> ideal = SimulateImu(gait, options);
  options.add_noise = true;
  const std::vector<core::ImuSample> noisy = SimulateImu(gait, options);
  ASSERT_EQ(noisy.size(), ideal.size());
  // Per-sample std = density * sqrt(rate) (Kalibr IMU noise model). With ~7000 draws the estimate
  // is good to ~1%; the bias walk adds < 3% of the white std in quadrature over 12 s.
  const double rate_sqrt = std::sqrt(options.rate_hz);
  EXPECT_NEAR(NoiseStd(noisy, ideal, true) / (options.noise.gyro_noise_density * rate_sqrt), 1.0,
              0.1);
  EXPECT_NEAR(NoiseStd(noisy, ideal, false) / (options.noise.accel_noise_density * rate_sqrt), 1.0,
              0.1);
}

TEST(ImuModelTest, BiasRandomWalkHasTheDiscreteStepStd) {
  const GaitTrajectory gait = MakeGait();
  ImuSimOptions options;
  options.add_noise = false;
  const std::vector<core::ImuSample> ideal = SimulateImu(gait, options);
  options.add_noise = true;
  options.noise.gyro_noise_density = 0.0;
  options.noise.accel_noise_density = 0.0;
  options.noise.gyro_random_walk = 1e-2;
  const std::vector<core::ImuSample> walk = SimulateImu(gait, options);
  // With no white noise, consecutive errors differ by one bias step: std = density * sqrt(dt).
  double sum_sq = 0.0;
  for (size_t k = 0; k + 1 < walk.size(); ++k) {
    const Vector3d e0 = walk[k].gyro_rad_s - ideal[k].gyro_rad_s;
    const Vector3d e1 = walk[k + 1].gyro_rad_s - ideal[k + 1].gyro_rad_s;
    sum_sq += (e1 - e0).squaredNorm();
  }
  const double step_std = std::sqrt(sum_sq / (3.0 * static_cast<double>(walk.size() - 1)));
  EXPECT_NEAR(step_std / (1e-2 * std::sqrt(1.0 / options.rate_hz)), 1.0, 0.1);
  EXPECT_TRUE((walk[0].gyro_rad_s - ideal[0].gyro_rad_s).isZero());  // The bias starts at zero.
}

TEST(ImuModelTest, SeedDeterminesTheNoise) {
  const GaitTrajectory gait = MakeGait();
  ImuSimOptions options;
  options.seed = 7;
  const std::vector<core::ImuSample> a = SimulateImu(gait, options);
  const std::vector<core::ImuSample> b = SimulateImu(gait, options);
  options.seed = 8;
  const std::vector<core::ImuSample> c = SimulateImu(gait, options);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.size(), c.size());
  size_t differing = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    ASSERT_EQ(a[k].gyro_rad_s, b[k].gyro_rad_s);
    ASSERT_EQ(a[k].accel_m_s2, b[k].accel_m_s2);
    if (a[k].gyro_rad_s != c[k].gyro_rad_s && a[k].accel_m_s2 != c[k].accel_m_s2) ++differing;
  }
  EXPECT_EQ(differing, a.size());
}

TEST(ImuModelTest, ValidateRejectsBadOptions) {
  EXO_EXPECT_OK(ImuSimOptions().Validate());
  ImuSimOptions options;
  options.rate_hz = 0.0;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options.rate_hz = std::nan("");
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options = ImuSimOptions();
  options.noise.accel_random_walk = -1e-3;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
  options = ImuSimOptions();
  options.noise.gyro_noise_density = INFINITY;
  EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace exo::sim
