#include "pipeline/odometry/imu_preintegration.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include <ceres/ceres.h>
#include <gtest/gtest.h>
#include <Eigen/Eigenvalues>

#include "core/se3.h"
#include "core/status_testing.h"
#include "pipeline/odometry/imu_factor.h"
#include "sim/gait.h"
#include "sim/imu_model.h"

namespace exo::pipeline {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

// The route of sim/imu_model_test.cc: a corner and a stair flight; the walk lasts ~11.7 s.
const std::vector<Vector3d> kRoute = {{0, 0, 0}, {2, 0, 0}, {2, 2, 0}, {2, 3.2, 0.6}};
const Vector3d kGravityWorld(0.0, 0.0, -sim::kGravity_m_s2);

// The gait and its exact 200 Hz IMU, built once (the tests only read them).
struct Walk {
  Walk() {
    auto created = sim::GaitTrajectory::Create(kRoute);
    EXO_EXPECT_OK(created);
    gait = std::make_unique<sim::GaitTrajectory>(*created);
    sim::ImuSimOptions options;
    options.add_noise = false;
    imu = sim::SimulateImu(*gait, options);
  }
  std::unique_ptr<sim::GaitTrajectory> gait;
  std::vector<core::ImuSample> imu;
};

const Walk& TheWalk() {
  static const Walk* walk = new Walk();
  return *walk;
}

struct Errors {
  double position_m = 0.0;
  double rotation_deg = 0.0;
  double velocity_m_s = 0.0;
};

// Predicts the state at t1 from the true state at t0 and compares with the truth at t1.
Errors PredictionError(const ImuPreintegration& preintegration, double t0, double t1) {
  const sim::BodyState start = TheWalk().gait->Evaluate(t0);
  const sim::BodyState end = TheWalk().gait->Evaluate(t1);
  const auto [T_j, v_j] =
      preintegration.Predict(start.T_world_body, start.v_world_m_s, kGravityWorld);
  Errors e;
  e.position_m = (T_j.translation() - end.T_world_body.translation()).norm();
  e.rotation_deg =
      core::RotationAngle(end.T_world_body.rotation().conjugate() * T_j.rotation()) * kRadToDeg;
  e.velocity_m_s = (v_j - end.v_world_m_s).norm();
  return e;
}

void KeepWorst(const Errors& e, Errors* worst) {
  worst->position_m = std::max(worst->position_m, e.position_m);
  worst->rotation_deg = std::max(worst->rotation_deg, e.rotation_deg);
  worst->velocity_m_s = std::max(worst->velocity_m_s, e.velocity_m_s);
}

ImuPreintegration Integrated(double t0, double t1, const Vector3d& bg = Vector3d::Zero(),
                             const Vector3d& ba = Vector3d::Zero(),
                             const std::vector<core::ImuSample>* samples = nullptr) {
  ImuPreintegration preintegration(bg, ba, core::ImuNoise());
  const Status status = preintegration.IntegrateBetween(samples ? *samples : TheWalk().imu, t0, t1);
  EXO_EXPECT_OK(status);
  return preintegration;
}

// Window starts over the walk, on and off the 200 Hz sample grid (t0 + 1 s stays within it).
std::vector<double> WindowStarts() {
  std::vector<double> starts;
  for (double t = 0.0; t + 1.0 <= TheWalk().gait->duration_s(); t += 0.1) {
    starts.push_back(t);
    starts.push_back(t + 0.0013);
  }
  return starts;
}

// (a) Noise-free IMU of the thigh gait, 1 s windows starting every 0.1 s (on and off the sample
// grid) over the whole walk: the prediction reproduces the truth. Measured worst case (windows
// that start or end inside a foot-strike pulse; elsewhere the errors are ~1e-6 m / 2e-6 deg):
// 0.24 mm, 0.0015 deg, 0.34 mm/s. Bounds: twice that (the brief's 1 mm / 0.01 deg is met with a
// margin of 4-6).
TEST(ImuPreintegrationTest, PredictReproducesGroundTruthOverOneSecondWindows) {
  Errors worst;
  for (double t0 : WindowStarts()) {
    KeepWorst(PredictionError(Integrated(t0, t0 + 1.0), t0, t0 + 1.0), &worst);
  }
  RecordProperty("max_position_error_m", std::to_string(worst.position_m));
  RecordProperty("max_rotation_error_deg", std::to_string(worst.rotation_deg));
  RecordProperty("max_velocity_error_m_s", std::to_string(worst.velocity_m_s));
  EXPECT_LT(worst.position_m, 5e-4);
  EXPECT_LT(worst.rotation_deg, 3e-3);
  EXPECT_LT(worst.velocity_m_s, 7e-4);
}

// The two-sample form (signal linear between samples: the midpoint scheme's model) is the
// second-order baseline. On 1 s windows every 0.1 s of the walk, measured worst case: linear
// 4.8 mm / 0.033 deg / 6.8 mm/s, four-sample cubic 0.21 mm / 0.0014 deg / 0.29 mm/s.
TEST(ImuPreintegrationTest, CubicSignalModelBeatsTheLinearOne) {
  const std::vector<core::ImuSample>& imu = TheWalk().imu;
  Errors linear;
  Errors cubic;
  for (size_t first = 1; first + 200 + 1 < imu.size(); first += 20) {
    ImuPreintegration two(Vector3d::Zero(), Vector3d::Zero(), core::ImuNoise());
    ImuPreintegration four(Vector3d::Zero(), Vector3d::Zero(), core::ImuNoise());
    for (size_t k = first; k < first + 200; ++k) {
      two.Integrate(imu[k], imu[k + 1]);
      four.Integrate(imu[k - 1], imu[k], imu[k + 1], imu[k + 2]);
    }
    const double t0 = imu[first].timestamp_s;
    const double t1 = imu[first + 200].timestamp_s;
    KeepWorst(PredictionError(two, t0, t1), &linear);
    KeepWorst(PredictionError(four, t0, t1), &cubic);
  }
  RecordProperty("linear_max_position_error_m", std::to_string(linear.position_m));
  RecordProperty("linear_max_rotation_error_deg", std::to_string(linear.rotation_deg));
  EXPECT_LT(linear.position_m, 1e-2);  // Twice the measured baseline.
  EXPECT_LT(linear.rotation_deg, 0.07);
  EXPECT_LT(cubic.position_m * 10.0, linear.position_m);
  EXPECT_LT(cubic.rotation_deg * 10.0, linear.rotation_deg);
  EXPECT_LT(cubic.velocity_m_s * 10.0, linear.velocity_m_s);
}

TEST(ImuPreintegrationTest, FourSampleCallsEqualIntegrateBetweenOnTheGrid) {
  const std::vector<core::ImuSample>& imu = TheWalk().imu;
  ImuPreintegration calls(Vector3d::Zero(), Vector3d::Zero(), core::ImuNoise());
  for (size_t k = 400; k < 600; ++k) calls.Integrate(imu[k - 1], imu[k], imu[k + 1], imu[k + 2]);
  const ImuPreintegration range = Integrated(imu[400].timestamp_s, imu[600].timestamp_s);
  EXPECT_DOUBLE_EQ(calls.dt_s(), range.dt_s());
  EXPECT_TRUE(calls.delta_R().isApprox(range.delta_R(), 1e-15));
  EXPECT_TRUE(calls.delta_p().isApprox(range.delta_p(), 1e-15));
  EXPECT_TRUE(calls.covariance().isApprox(range.covariance(), 1e-15));
}

// Integration between arbitrary times interpolates the end intervals on the same polynomial, so
// splitting a window inside a sample interval only moves one RK4 step boundary: the increments
// change by the RK4 local error (measured 7e-8 m/s, 5e-8 m, 6e-10 rad, on a foot-strike pulse),
// far below the signal model's error. Copying the nearest sample instead would err by ~1e-3.
TEST(ImuPreintegrationTest, SplittingAWindowOffTheGridChangesNothing) {
  const double t0 = 2.0013;
  const double t_split = 2.5042;
  const double t1 = 3.0071;
  const ImuPreintegration whole = Integrated(t0, t1);
  ImuPreintegration split(Vector3d::Zero(), Vector3d::Zero(), core::ImuNoise());
  EXO_ASSERT_OK(split.IntegrateBetween(TheWalk().imu, t0, t_split));
  EXO_ASSERT_OK(split.IntegrateBetween(TheWalk().imu, t_split, t1));
  EXPECT_NEAR(split.dt_s(), t1 - t0, 1e-12);
  EXPECT_LT(core::RotationAngle(whole.delta_R().conjugate() * split.delta_R()), 1e-8);
  EXPECT_LT((whole.delta_v() - split.delta_v()).norm(), 1e-6);
  EXPECT_LT((whole.delta_p() - split.delta_p()).norm(), 1e-6);
  EXPECT_LT((whole.d_p_d_bg() - split.d_p_d_bg()).norm(), 1e-6);
  EXPECT_TRUE(whole.covariance().isApprox(split.covariance(), 1e-4));
}

TEST(ImuPreintegrationTest, IntegrateBetweenRejectsBadInput) {
  const std::vector<core::ImuSample>& imu = TheWalk().imu;
  ImuPreintegration p(Vector3d::Zero(), Vector3d::Zero(), core::ImuNoise());
  EXPECT_EQ(p.IntegrateBetween({}, 1.0, 2.0).code(), StatusCode::kOutOfRange);
  EXPECT_EQ(p.IntegrateBetween(imu, 2.0, 2.0).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(p.IntegrateBetween(imu, 2.0, std::nan("")).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(p.IntegrateBetween(imu, -0.1, 1.0).code(), StatusCode::kOutOfRange);
  EXPECT_EQ(p.IntegrateBetween(imu, 11.0, imu.back().timestamp_s + 0.01).code(),
            StatusCode::kOutOfRange);
  std::vector<core::ImuSample> repeated(imu.begin(), imu.begin() + 10);
  repeated[5].timestamp_s = repeated[4].timestamp_s;
  EXPECT_EQ(p.IntegrateBetween(repeated, 0.0, 0.04).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(p.dt_s(), 0.0);  // Nothing appended on error.
  EXPECT_TRUE(p.covariance().isZero());
}

// (b) The bias Jacobians integrated along with the increments equal central differences of
// re-integrations at perturbed biases (window with a foot strike, non-zero linearisation point).
// Measured agreement: 2e-8 to 5e-8 relative for the gyro-bias Jacobians, 5e-12 for the accel
// ones (the differences' own truncation error); bound 1e-6.
TEST(ImuPreintegrationTest, BiasJacobiansMatchNumericalDifferentiation) {
  const Vector3d bg0(0.004, -0.003, 0.002);
  const Vector3d ba0(0.05, -0.04, 0.03);
  const ImuPreintegration base = Integrated(3.3, 4.3, bg0, ba0);
  Matrix3d R_g, v_g, v_a, p_g, p_a;
  const double eps_g = 1e-4;
  const double eps_a = 1e-3;
  for (int i = 0; i < 3; ++i) {
    ImuPreintegration plus = base;
    ImuPreintegration minus = base;
    plus.Reintegrate(bg0 + eps_g * Vector3d::Unit(i), ba0);
    minus.Reintegrate(bg0 - eps_g * Vector3d::Unit(i), ba0);
    R_g.col(i) = (core::LogSO3(base.delta_R().conjugate() * plus.delta_R()) -
                  core::LogSO3(base.delta_R().conjugate() * minus.delta_R())) /
                 (2 * eps_g);
    v_g.col(i) = (plus.delta_v() - minus.delta_v()) / (2 * eps_g);
    p_g.col(i) = (plus.delta_p() - minus.delta_p()) / (2 * eps_g);
    plus.Reintegrate(bg0, ba0 + eps_a * Vector3d::Unit(i));
    minus.Reintegrate(bg0, ba0 - eps_a * Vector3d::Unit(i));
    v_a.col(i) = (plus.delta_v() - minus.delta_v()) / (2 * eps_a);
    p_a.col(i) = (plus.delta_p() - minus.delta_p()) / (2 * eps_a);
  }
  auto relative = [](const Matrix3d& numeric, const Matrix3d& analytic) {
    return (numeric - analytic).norm() / analytic.norm();
  };
  EXPECT_LT(relative(R_g, base.d_R_d_bg()), 1e-6);
  EXPECT_LT(relative(v_g, base.d_v_d_bg()), 1e-6);
  EXPECT_LT(relative(v_a, base.d_v_d_ba()), 1e-6);
  EXPECT_LT(relative(p_g, base.d_p_d_bg()), 1e-6);
  EXPECT_LT(relative(p_a, base.d_p_d_ba()), 1e-6);
}

struct DeltaErrors {
  double rotation = 0.0;  // In units of the 1-sigma white-noise spread of each block.
  double velocity = 0.0;
  double position = 0.0;
};

// First-order correction of `base` to the biases vs exact re-integration, in sigmas.
DeltaErrors CorrectionError(const ImuPreintegration& base, const Vector3d& bg, const Vector3d& ba,
                            bool correct) {
  ImuPreintegration exact = base;
  exact.Reintegrate(bg, ba);
  const Matrix9d& C = base.covariance();
  const Quaterniond R = correct ? base.CorrectedDeltaR(bg) : base.delta_R();
  const Vector3d v = correct ? base.CorrectedDeltaV(bg, ba) : base.delta_v();
  const Vector3d p = correct ? base.CorrectedDeltaP(bg, ba) : base.delta_p();
  DeltaErrors e;
  e.rotation = core::LogSO3(R.conjugate() * exact.delta_R()).norm() /
               std::sqrt(C.block<3, 3>(0, 0).trace() / 3);
  e.velocity = (v - exact.delta_v()).norm() / std::sqrt(C.block<3, 3>(3, 3).trace() / 3);
  e.position = (p - exact.delta_p()).norm() / std::sqrt(C.block<3, 3>(6, 6).trace() / 3);
  return e;
}

// (c) For bias changes up to the re-integration thresholds (every axis at the threshold), the
// first-order correction stays within 0.1 sigma of full re-integration (measured worst: 0.06 sigma
// in velocity), the error is second order (a quarter at half the change), and it is far better
// than no correction.
TEST(ImuPreintegrationTest, BiasCorrectionMatchesReintegration) {
  const Vector3d bg_change =
      ImuPreintegration::kDefaultMaxGyroBiasChange_rad_s * Vector3d(1.0, -1.0, 1.0);
  const Vector3d ba_change =
      ImuPreintegration::kDefaultMaxAccelBiasChange_m_s2 * Vector3d(1.0, 1.0, -1.0);
  for (double t0 : {1.0, 3.3, 6.0, 9.0}) {
    SCOPED_TRACE("window start " + std::to_string(t0));
    const ImuPreintegration base = Integrated(t0, t0 + 1.0);
    const DeltaErrors at_threshold = CorrectionError(base, bg_change, ba_change, true);
    EXPECT_LT(at_threshold.rotation, 0.1);
    EXPECT_LT(at_threshold.velocity, 0.1);
    EXPECT_LT(at_threshold.position, 0.1);
    const DeltaErrors half = CorrectionError(base, 0.5 * bg_change, 0.5 * ba_change, true);
    EXPECT_NEAR(at_threshold.velocity / half.velocity, 4.0, 0.5);
    EXPECT_NEAR(at_threshold.position / half.position, 4.0, 0.5);
    const DeltaErrors none = CorrectionError(base, bg_change, ba_change, false);
    EXPECT_GT(none.velocity, 10.0 * at_threshold.velocity);
    EXPECT_GT(none.position, 10.0 * at_threshold.position);
    EXPECT_GT(none.rotation, 10.0 * at_threshold.rotation);

    EXPECT_FALSE(base.IsFarFromLinearisation(0.9 * bg_change, 0.9 * ba_change));
    EXPECT_TRUE(base.IsFarFromLinearisation(1.1 * bg_change, Vector3d::Zero()));
    EXPECT_TRUE(base.IsFarFromLinearisation(Vector3d::Zero(), 1.1 * ba_change));
  }
}

TEST(ImuPreintegrationTest, ReintegrateEqualsAFreshIntegration) {
  const Vector3d bg(0.01, 0.02, -0.01);
  const Vector3d ba(0.2, -0.1, 0.3);
  ImuPreintegration moved = Integrated(5.0, 6.0);
  moved.Reintegrate(bg, ba);
  const ImuPreintegration fresh = Integrated(5.0, 6.0, bg, ba);
  EXPECT_EQ(moved.gyro_bias(), bg);
  EXPECT_EQ(moved.accel_bias(), ba);
  EXPECT_DOUBLE_EQ(moved.dt_s(), fresh.dt_s());
  EXPECT_TRUE(moved.delta_R().isApprox(fresh.delta_R(), 1e-15));
  EXPECT_TRUE(moved.delta_v().isApprox(fresh.delta_v(), 1e-15));
  EXPECT_TRUE(moved.delta_p().isApprox(fresh.delta_p(), 1e-15));
  EXPECT_TRUE(moved.d_p_d_bg().isApprox(fresh.d_p_d_bg(), 1e-15));
  EXPECT_TRUE(moved.covariance().isApprox(fresh.covariance(), 1e-15));
}

// (e) Positive definite, growing with the window, and of the expected size: the rotation block
// of white gyro noise is sigma_g^2 dt I (isotropic noise stays isotropic under rotation).
TEST(ImuPreintegrationTest, CovarianceIsPositiveDefiniteAndGrowsWithTime) {
  const core::ImuNoise noise;
  double previous_traces[3] = {0.0, 0.0, 0.0};
  for (double dt : {0.05, 0.25, 0.5, 1.0, 2.0}) {
    SCOPED_TRACE("dt " + std::to_string(dt));
    const ImuPreintegration p = Integrated(4.0, 4.0 + dt);
    const Matrix9d& C = p.covariance();
    EXPECT_TRUE(C.isApprox(C.transpose(), 1e-12));
    const Eigen::SelfAdjointEigenSolver<Matrix9d> eigen(C);
    EXPECT_GT(eigen.eigenvalues().minCoeff(), 0.0);
    for (int block = 0; block < 3; ++block) {
      const double trace = C.block<3, 3>(3 * block, 3 * block).trace();
      EXPECT_GT(trace, previous_traces[block]);
      previous_traces[block] = trace;
    }
    const double gyro_var = noise.gyro_noise_density * noise.gyro_noise_density;
    const Matrix3d C_rotation = C.block<3, 3>(0, 0);
    EXPECT_TRUE(C_rotation.isApprox(gyro_var * dt * Matrix3d::Identity(), 1e-3));
    // Velocity: at least the accelerometer's own sigma_a^2 dt; gravity leaks in via rotation.
    const double accel_var = noise.accel_noise_density * noise.accel_noise_density;
    const double velocity_trace = C.block<3, 3>(3, 3).trace();
    EXPECT_GT(velocity_trace, 3 * accel_var * dt);

    const Matrix15d factor = ImuFactorCovariance(p);
    EXPECT_TRUE((factor.topLeftCorner<9, 9>() == C));
    EXPECT_NEAR(factor(9, 9), dt * noise.gyro_random_walk * noise.gyro_random_walk, 1e-20);
    EXPECT_NEAR(factor(14, 14), dt * noise.accel_random_walk * noise.accel_random_walk, 1e-18);
    const Matrix15d S = ImuFactorSqrtInformation(p);
    EXPECT_TRUE((S * factor * S.transpose()).isApprox(Matrix15d::Identity(), 1e-8));
  }
}

// (e) Monte Carlo: 200 integrations of the exact IMU plus white noise at the stated densities
// (per-sample sigma = density * sqrt(rate), as sim/imu_model.cc draws it). The spread of the
// increments about the noise-free ones matches the propagated covariance: per-block mean variance
// ratio within 20% (the estimate's own spread is ~6% for 600 draws) and the mean normalised error
// squared (NEES, chi-square with 9 dof, so correlations count) within 9 +- 1.2 (+-4 sigma).
TEST(ImuPreintegrationTest, CovarianceMatchesMonteCarlo) {
  const double t0 = 2.0;
  const double t1 = 3.0;
  const core::ImuNoise noise;
  std::vector<core::ImuSample> window;
  for (const core::ImuSample& s : TheWalk().imu) {
    if (s.timestamp_s >= t0 - 0.02 && s.timestamp_s <= t1 + 0.02) window.push_back(s);
  }
  const ImuPreintegration nominal = Integrated(t0, t1, Vector3d::Zero(), Vector3d::Zero(), &window);
  const Matrix9d& C = nominal.covariance();
  const Eigen::LLT<Matrix9d> llt(C);
  ASSERT_EQ(llt.info(), Eigen::Success);

  const double rate_sqrt = std::sqrt(200.0);
  std::mt19937_64 rng(20240611);
  std::normal_distribution<double> normal(0.0, 1.0);
  constexpr int kRuns = 200;
  Matrix9d sample_covariance = Matrix9d::Zero();
  double nees = 0.0;
  for (int run = 0; run < kRuns; ++run) {
    std::vector<core::ImuSample> noisy = window;
    for (core::ImuSample& s : noisy) {
      for (int i = 0; i < 3; ++i)
        s.gyro_rad_s[i] += noise.gyro_noise_density * rate_sqrt * normal(rng);
      for (int i = 0; i < 3; ++i) {
        s.accel_m_s2[i] += noise.accel_noise_density * rate_sqrt * normal(rng);
      }
    }
    const ImuPreintegration p = Integrated(t0, t1, Vector3d::Zero(), Vector3d::Zero(), &noisy);
    Eigen::Matrix<double, 9, 1> e;
    e << core::LogSO3(nominal.delta_R().conjugate() * p.delta_R()), p.delta_v() - nominal.delta_v(),
        p.delta_p() - nominal.delta_p();
    sample_covariance += e * e.transpose() / kRuns;
    nees += e.dot(llt.solve(e)) / kRuns;
  }
  for (int block = 0; block < 3; ++block) {
    const double ratio = sample_covariance.block<3, 3>(3 * block, 3 * block).trace() /
                         C.block<3, 3>(3 * block, 3 * block).trace();
    EXPECT_NEAR(ratio, 1.0, 0.2) << "block " << block;
  }
  EXPECT_NEAR(nees, 9.0, 1.2);
}

// Pose block [tx ty tz qx qy qz qw] and speed-bias block [v bg ba].
std::array<double, 7> PoseBlock(const core::SE3& T) {
  const Quaterniond& q = T.rotation();
  const Vector3d& t = T.translation();
  return {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()};
}

std::array<double, 9> SpeedBiasBlock(const Vector3d& v, const Vector3d& bg, const Vector3d& ba) {
  return {v.x(), v.y(), v.z(), bg.x(), bg.y(), bg.z(), ba.x(), ba.y(), ba.z()};
}

core::SE3 FromPoseBlock(const std::array<double, 7>& b) {
  return core::SE3(Quaterniond(b[6], b[3], b[4], b[5]), Vector3d(b[0], b[1], b[2]));
}

TEST(ImuFactorTest, PoseManifoldIsTranslationTimesEigenQuaternion) {
  std::unique_ptr<ceres::Manifold> manifold(NewPoseManifold());
  EXPECT_EQ(manifold->AmbientSize(), 7);
  EXPECT_EQ(manifold->TangentSize(), 6);
  const std::array<double, 7> x =
      PoseBlock(core::SE3(core::ExpSO3(Vector3d(0.1, 0.2, -0.3)), Vector3d(1, 2, 3)));
  const double delta[6] = {0.1, -0.2, 0.3, 0.0, 0.0, 0.05};
  std::array<double, 7> moved;
  ASSERT_TRUE(manifold->Plus(x.data(), delta, moved.data()));
  EXPECT_NEAR(moved[0], 1.1, 1e-15);
  EXPECT_NEAR(moved[2], 3.3, 1e-15);
  // The quaternion moves about z only, by an angle of 2 * 0.05 (Ceres' quaternion tangent).
  const Quaterniond change =
      FromPoseBlock(moved).rotation() * FromPoseBlock(x).rotation().inverse();
  EXPECT_NEAR(core::RotationAngle(change), 0.1, 1e-12);
  EXPECT_NEAR(std::abs(core::LogSO3(change).normalized().z()), 1.0, 1e-12);
}

// (d) At the true states (zero bias, exact IMU) the residual is the integration error only:
// over the windows of the PredictReproduces... test, measured at most 2.7e-5 rad, 3.4e-4 m/s,
// 2.4e-4 m (windows ending inside a foot strike), whitened norm at most 0.26.
TEST(ImuFactorTest, ResidualVanishesAtTheTrueStates) {
  const sim::GaitTrajectory& gait = *TheWalk().gait;
  double worst_whitened = 0.0;
  for (double t0 : WindowStarts()) {
    SCOPED_TRACE("window start " + std::to_string(t0));
    const ImuPreintegration p = Integrated(t0, t0 + 1.0);
    const sim::BodyState si = gait.Evaluate(t0);
    const sim::BodyState sj = gait.Evaluate(t0 + 1.0);
    const std::array<double, 7> pose_i = PoseBlock(si.T_world_body);
    const std::array<double, 7> pose_j = PoseBlock(sj.T_world_body);
    const std::array<double, 9> sb_i =
        SpeedBiasBlock(si.v_world_m_s, Vector3d::Zero(), Vector3d::Zero());
    const std::array<double, 9> sb_j =
        SpeedBiasBlock(sj.v_world_m_s, Vector3d::Zero(), Vector3d::Zero());
    const Vector15d r =
        ImuFactorResidual(p, kGravityWorld, pose_i.data(), sb_i.data(), pose_j.data(), sb_j.data());
    EXPECT_LT(r.segment<3>(0).norm(), 5e-5);
    EXPECT_LT(r.segment<3>(3).norm(), 7e-4);
    EXPECT_LT(r.segment<3>(6).norm(), 5e-4);
    EXPECT_TRUE(r.tail<6>().isZero());

    std::unique_ptr<ceres::CostFunction> cost(NewImuFactor(p, kGravityWorld));
    ASSERT_NE(cost, nullptr);
    ASSERT_EQ(cost->num_residuals(), 15);
    ASSERT_EQ(cost->parameter_block_sizes(), (std::vector<int32_t>{7, 9, 7, 9}));
    const double* blocks[] = {pose_i.data(), sb_i.data(), pose_j.data(), sb_j.data()};
    Vector15d whitened;
    ASSERT_TRUE(cost->Evaluate(blocks, whitened.data(), nullptr));
    EXPECT_TRUE(whitened.isApprox(ImuFactorSqrtInformation(p) * r, 1e-9));
    worst_whitened = std::max(worst_whitened, whitened.norm());
  }
  EXPECT_LT(worst_whitened, 0.5);
}

ceres::Solver::Options TightSolverOptions() {
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 50;
  options.function_tolerance = 1e-14;
  options.gradient_tolerance = 1e-14;
  options.parameter_tolerance = 1e-14;
  return options;
}

// (d) Pose and speed-bias at i held at the truth, the state at j perturbed by 10 cm, ~6 deg,
// 0.2 m/s and bias offsets: the solve brings the cost from ~1e9 to ~0 and lands on the
// preintegrated prediction (15 residuals, 15 degrees of freedom), i.e. on the truth up to the
// integration error of the PredictReproduces... test.
TEST(ImuFactorTest, SolveRecoversThePerturbedEndState) {
  const double t0 = 2.0;
  const double t1 = 3.0;
  const sim::GaitTrajectory& gait = *TheWalk().gait;
  const ImuPreintegration p = Integrated(t0, t1);
  const sim::BodyState si = gait.Evaluate(t0);
  const sim::BodyState sj = gait.Evaluate(t1);
  std::array<double, 7> pose_i = PoseBlock(si.T_world_body);
  std::array<double, 9> sb_i = SpeedBiasBlock(si.v_world_m_s, Vector3d::Zero(), Vector3d::Zero());
  const core::SE3 perturbed(sj.T_world_body.rotation() * core::ExpSO3(Vector3d(0.05, -0.08, 0.06)),
                            sj.T_world_body.translation() + Vector3d(0.1, -0.05, 0.08));
  std::array<double, 7> pose_j = PoseBlock(perturbed);
  std::array<double, 9> sb_j =
      SpeedBiasBlock(sj.v_world_m_s + Vector3d(0.2, -0.1, 0.15), Vector3d(0.01, -0.01, 0.02),
                     Vector3d(0.1, 0.2, -0.1));
  ceres::Problem problem;
  problem.AddResidualBlock(NewImuFactor(p, kGravityWorld), nullptr, pose_i.data(), sb_i.data(),
                           pose_j.data(), sb_j.data());
  problem.SetManifold(pose_i.data(), NewPoseManifold());
  problem.SetManifold(pose_j.data(), NewPoseManifold());
  problem.SetParameterBlockConstant(pose_i.data());
  problem.SetParameterBlockConstant(sb_i.data());
  ceres::Solver::Summary summary;
  ceres::Solve(TightSolverOptions(), &problem, &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.FullReport();
  EXPECT_GT(summary.initial_cost, 1e6);
  EXPECT_LT(summary.final_cost, 1e-12);

  const auto [T_pred, v_pred] = p.Predict(si.T_world_body, si.v_world_m_s, kGravityWorld);
  const core::SE3 T_j = FromPoseBlock(pose_j);
  EXPECT_LT((T_j.translation() - T_pred.translation()).norm(), 1e-9);
  EXPECT_LT(core::RotationAngle(T_pred.rotation().conjugate() * T_j.rotation()), 1e-9);
  EXPECT_LT((Vector3d(sb_j[0], sb_j[1], sb_j[2]) - v_pred).norm(), 1e-9);
  for (int i = 3; i < 9; ++i) EXPECT_NEAR(sb_j[i], 0.0, 1e-9);
  EXPECT_LT((T_j.translation() - sj.T_world_body.translation()).norm(), 5e-4);
  EXPECT_LT(
      core::RotationAngle(sj.T_world_body.rotation().conjugate() * T_j.rotation()) * kRadToDeg,
      3e-3);
  EXPECT_LT((Vector3d(sb_j[0], sb_j[1], sb_j[2]) - sj.v_world_m_s).norm(), 7e-4);
}

// The sign conventions of the bias correction, end to end: the exact IMU plus a constant bias,
// preintegrated at zero bias; states fixed at the truth (velocities held by a SubsetManifold), the
// biases free. Solve, re-integrate at the estimate while it is far from the linearisation point
// (the estimator's loop), solve again: the bias is recovered up to what the integration error
// allows (measured: 3e-8 rad/s, 1.4e-6 m/s^2 after one re-integration).
TEST(ImuFactorTest, SolveRecoversAConstantBiasWithReintegration) {
  const double t0 = 2.0;
  const double t1 = 3.0;
  const Vector3d true_bg(0.01, -0.008, 0.005);
  const Vector3d true_ba(0.08, -0.05, 0.1);
  std::vector<core::ImuSample> biased = TheWalk().imu;
  for (core::ImuSample& s : biased) {
    s.gyro_rad_s += true_bg;
    s.accel_m_s2 += true_ba;
  }
  const sim::GaitTrajectory& gait = *TheWalk().gait;
  const sim::BodyState si = gait.Evaluate(t0);
  const sim::BodyState sj = gait.Evaluate(t1);
  std::array<double, 7> pose_i = PoseBlock(si.T_world_body);
  std::array<double, 7> pose_j = PoseBlock(sj.T_world_body);
  std::array<double, 9> sb_i = SpeedBiasBlock(si.v_world_m_s, Vector3d::Zero(), Vector3d::Zero());
  std::array<double, 9> sb_j = SpeedBiasBlock(sj.v_world_m_s, Vector3d::Zero(), Vector3d::Zero());

  ImuPreintegration p = Integrated(t0, t1, Vector3d::Zero(), Vector3d::Zero(), &biased);
  int reintegrations = 0;
  for (int round = 0; round < 5; ++round) {
    ceres::Problem problem;
    problem.AddResidualBlock(NewImuFactor(p, kGravityWorld), nullptr, pose_i.data(), sb_i.data(),
                             pose_j.data(), sb_j.data());
    problem.SetParameterBlockConstant(pose_i.data());
    problem.SetParameterBlockConstant(pose_j.data());
    problem.SetManifold(sb_i.data(), new ceres::SubsetManifold(9, {0, 1, 2}));
    problem.SetManifold(sb_j.data(), new ceres::SubsetManifold(9, {0, 1, 2}));
    ceres::Solver::Summary summary;
    ceres::Solve(TightSolverOptions(), &problem, &summary);
    ASSERT_TRUE(summary.IsSolutionUsable()) << summary.FullReport();
    const Vector3d bg(sb_i[3], sb_i[4], sb_i[5]);
    const Vector3d ba(sb_i[6], sb_i[7], sb_i[8]);
    if (!p.IsFarFromLinearisation(bg, ba)) break;
    p.Reintegrate(bg, ba);
    ++reintegrations;
  }
  const Vector3d bg(sb_i[3], sb_i[4], sb_i[5]);
  const Vector3d ba(sb_i[6], sb_i[7], sb_i[8]);
  EXPECT_GE(reintegrations, 1);
  EXPECT_LT((bg - true_bg).norm(), 1e-6);
  EXPECT_LT((ba - true_ba).norm(), 1e-4);
  EXPECT_LT((Vector3d(sb_j[3], sb_j[4], sb_j[5]) - bg).norm(), 1e-9);
}

}  // namespace
}  // namespace exo::pipeline
