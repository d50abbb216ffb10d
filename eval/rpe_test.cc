#include "eval/rpe.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::eval {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;

core::SE3 Pose(double x, double y, double z, double yaw_rad = 0.0) {
  return core::SE3(Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ())),
                   Eigen::Vector3d(x, y, z));
}

// n poses along +x, `step_m` apart, every `dt_s` seconds, body axes aligned with the world.
core::Trajectory StraightLine(int n, double step_m, double dt_s) {
  core::Trajectory t;
  for (int k = 0; k < n; ++k) t.push_back({k * dt_s, Pose(k * step_m, 0, 0)});
  return t;
}

// A curved 3D path with changing attitude, 10 Hz, 20 s.
core::Trajectory Wiggle() {
  core::Trajectory t;
  for (int k = 0; k <= 200; ++k) {
    const double s = 0.1 * k;
    const Eigen::Quaterniond q = Eigen::AngleAxisd(0.3 * s, Eigen::Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(0.2 * std::sin(s), Eigen::Vector3d::UnitX());
    t.push_back({s, core::SE3(q, Eigen::Vector3d(2 * std::cos(0.3 * s), 2 * std::sin(0.3 * s),
                                                 0.1 * std::sin(2 * s)))});
  }
  return t;
}

TEST(RpeTest, IdenticalAndRigidlyMovedEstimatesHaveZeroError) {
  const core::Trajectory gt = Wiggle();
  // RPE only sees relative motion: a different world frame for the estimate changes nothing.
  const core::SE3 T_est_gt(
      Eigen::Quaterniond(Eigen::AngleAxisd(1.1, Eigen::Vector3d(1, 2, 3).normalized())),
      Eigen::Vector3d(5, -3, 2));
  core::Trajectory moved = gt;
  for (auto& p : moved) p.T_world_body = T_est_gt * p.T_world_body;
  for (const core::Trajectory* est : {&gt, const_cast<const core::Trajectory*>(&moved)}) {
    auto by_time = ComputeRpeAtTimeDelta(gt, *est, 1.0);
    EXO_ASSERT_OK(by_time);
    EXPECT_EQ(by_time->pair_count(), 191u);  // Starts 0..19 s with a pose 1 s later.
    EXPECT_NEAR(by_time->translation_m.max, 0.0, 1e-9);
    EXPECT_NEAR(by_time->rotation_deg.max, 0.0, 1e-6);
    auto by_distance = ComputeRpeAtDistance(gt, *est, 1.0);
    EXO_ASSERT_OK(by_distance);
    EXPECT_GT(by_distance->pair_count(), 150u);
    EXPECT_NEAR(by_distance->translation_m.max, 0.0, 1e-9);
    EXPECT_NEAR(by_distance->rotation_deg.max, 0.0, 1e-6);
  }
}

TEST(RpeTest, EstimateScaledByTenPercentDriftsTenCentimetresPerMetre) {
  // 1 m/s along a heading of 30 degrees (body x forward), 10 Hz, 10 s: 101 poses, 10 m.
  core::Trajectory gt, est;
  const Eigen::Vector3d heading(std::cos(30 * kDeg), std::sin(30 * kDeg), 0);
  for (int k = 0; k <= 100; ++k) {
    const Eigen::Vector3d p = 0.1 * k * heading;
    gt.push_back({0.1 * k, Pose(p.x(), p.y(), p.z(), 30 * kDeg)});
    est.push_back({0.1 * k, Pose(1.1 * p.x(), 1.1 * p.y(), 1.1 * p.z(), 30 * kDeg)});
  }
  RpeOptions exact;  // Only segments of exactly d (multiples of the 0.1 m spacing).
  exact.max_distance_difference = 0.005;
  for (double d : {1.0, 5.0}) {
    auto rpe = ComputeRpeAtDistance(gt, est, d, exact);
    EXO_ASSERT_OK(rpe);
    // Starts 0 .. 10 - d metres, one per 0.1 m.
    EXPECT_EQ(rpe->pair_count(), static_cast<size_t>(std::lround((10 - d) * 10)) + 1);
    EXPECT_NEAR(rpe->translation_m.rmse, 0.1 * d, 1e-9);
    EXPECT_NEAR(rpe->translation_m.mean, 0.1 * d, 1e-9);
    EXPECT_NEAR(rpe->translation_m.median, 0.1 * d, 1e-9);
    EXPECT_NEAR(rpe->translation_m.max, 0.1 * d, 1e-9);
    EXPECT_NEAR(rpe->translation_rmse_percent, 10.0, 1e-7);
    EXPECT_NEAR(rpe->translation_mean_percent, 10.0, 1e-7);
    EXPECT_NEAR(rpe->rotation_deg.rmse, 0.0, 1e-6);
    for (const RpePair& pair : rpe->pairs) EXPECT_NEAR(pair.gt_distance_m, d, 1e-9);
  }
  // The same drift over 1 s at 1 m/s.
  auto by_time = ComputeRpeAtTimeDelta(gt, est, 1.0);
  EXO_ASSERT_OK(by_time);
  EXPECT_EQ(by_time->pair_count(), 91u);
  EXPECT_NEAR(by_time->translation_m.rmse, 0.1, 1e-9);
  EXPECT_EQ(by_time->translation_rmse_percent, 0.0);  // Distance mode only.
  // Telling RPE the estimate's scale (as a Sim3 alignment would) removes the error.
  RpeOptions rescaled = exact;
  rescaled.estimate_scale = 1.0 / 1.1;
  auto corrected = ComputeRpeAtDistance(gt, est, 1.0, rescaled);
  EXO_ASSERT_OK(corrected);
  EXPECT_NEAR(corrected->translation_m.max, 0.0, 1e-9);
}

TEST(RpeTest, DefaultDistanceToleranceKeepsNearEndSegmentsWithinTwentyPercent) {
  // rpg_trajectory_evaluation's rule: the end pose nearest to s_i + d, within 0.2 d. Near the end
  // of a 10 m path, a start at 9.1 m pairs with the last pose, 0.9 m on.
  const core::Trajectory gt = StraightLine(101, 0.1, 0.1);
  core::Trajectory est = gt;
  for (auto& p : est) p.T_world_body = Pose(1.1 * p.T_world_body.translation().x(), 0, 0);
  auto rpe = ComputeRpeAtDistance(gt, est, 1.0);
  EXO_ASSERT_OK(rpe);
  EXPECT_GE(rpe->pair_count(), 92u);
  bool found_short = false;
  for (const RpePair& pair : rpe->pairs) {
    EXPECT_GE(pair.gt_distance_m, 0.8 - 1e-9);
    EXPECT_LE(pair.gt_distance_m, 1.2 + 1e-9);
    EXPECT_NEAR(pair.translation_error_m, 0.1 * pair.gt_distance_m, 1e-9);
    if (pair.i == 91) {
      found_short = true;
      EXPECT_EQ(pair.j, 100u);
      EXPECT_NEAR(pair.gt_distance_m, 0.9, 1e-9);
    }
  }
  EXPECT_TRUE(found_short);
}

TEST(RpeTest, OneRotatedPoseGivesTheExactRotationAndLeverArmErrors) {
  // Straight line, 0.1 m and 0.1 s per step, 11 poses; the estimate's pose 5 alone is yawed by
  // 10 degrees. Pairs one step apart: (4,5) sees the 10 degrees and no translation error; (5,6)
  // sees -10 degrees, and the next step seen from the rotated frame points 10 degrees off:
  // |Rz(-10deg) v - v| = 2 |v| sin(5 deg). The other 8 pairs are exact.
  const core::Trajectory gt = StraightLine(11, 0.1, 0.1);
  core::Trajectory est = gt;
  const double theta = 10 * kDeg;
  est[5].T_world_body = Pose(0.5, 0, 0, theta);
  auto rpe = ComputeRpeAtTimeDelta(gt, est, 0.1);
  EXO_ASSERT_OK(rpe);
  ASSERT_EQ(rpe->pair_count(), 10u);
  EXPECT_NEAR(rpe->pairs[4].rotation_error_deg, 10.0, 1e-9);
  EXPECT_NEAR(rpe->pairs[4].translation_error_m, 0.0, 1e-12);
  EXPECT_NEAR(rpe->pairs[5].rotation_error_deg, 10.0, 1e-9);
  const double lever = 2 * 0.1 * std::sin(theta / 2);
  EXPECT_NEAR(rpe->pairs[5].translation_error_m, lever, 1e-12);
  EXPECT_NEAR(rpe->rotation_deg.max, 10.0, 1e-9);
  EXPECT_NEAR(rpe->rotation_deg.rmse, 10.0 * std::sqrt(2.0 / 10.0), 1e-9);
  EXPECT_NEAR(rpe->rotation_deg.mean, 2.0, 1e-9);
  EXPECT_NEAR(rpe->rotation_deg.median, 0.0, 1e-9);
  EXPECT_NEAR(rpe->translation_m.rmse, lever / std::sqrt(10.0), 1e-12);
  EXPECT_NEAR(rpe->translation_m.max, lever, 1e-12);
}

TEST(RpeTest, YawDriftOfKDegreesPerMetreGivesKTimesDDegrees) {
  // The estimate integrates the true forward steps (5 cm) but turns by k degrees per metre:
  // P_n = S^n with S = (Rz(phi), [step, 0, 0]), phi = k * step. Then P_i^-1 P_j = S^m for
  // m = j - i, whose rotation is m * phi = k * d and whose translation is
  // step * sum_{l < m} (cos l phi, sin l phi), summed here as a complex geometric series.
  const double step = 0.05, k_deg_per_m = 2.0;
  const double phi = k_deg_per_m * step * kDeg;
  const core::Trajectory gt = StraightLine(201, step, 0.05);  // 10 m.
  core::Trajectory est;
  const core::SE3 S = Pose(step, 0, 0, phi);
  core::SE3 P;
  for (const core::StampedPose& g : gt) {
    est.push_back({g.timestamp_s, P});
    P = P * S;
  }
  RpeOptions exact;  // Only segments of exactly d (multiples of the 5 cm spacing).
  exact.max_distance_difference = 0.005;
  for (double d : {1.0, 5.0}) {
    auto rpe = ComputeRpeAtDistance(gt, est, d, exact);
    EXO_ASSERT_OK(rpe);
    const int m = static_cast<int>(std::lround(d / step));
    EXPECT_EQ(rpe->pair_count(), static_cast<size_t>(201 - m));
    EXPECT_NEAR(rpe->rotation_deg.rmse, k_deg_per_m * d, 1e-9);
    for (const RpePair& pair : rpe->pairs) {
      EXPECT_NEAR(pair.rotation_error_deg, k_deg_per_m * d, 1e-9);
    }
    EXPECT_NEAR(rpe->rotation_mean_deg_per_m, k_deg_per_m, 1e-9);
    const std::complex<double> ratio = std::polar(1.0, phi);
    const std::complex<double> sum = (1.0 - std::pow(ratio, m)) / (1.0 - ratio);
    const double expected_m = step * std::abs(sum - std::complex<double>(m, 0));
    EXPECT_NEAR(rpe->translation_m.rmse, expected_m, 1e-9);
    EXPECT_NEAR(rpe->translation_m.max, expected_m, 1e-9);
  }
}

// A hand-made five-pose case, one pose a second along x:
//   t            0    1    2    3    4
//   gt x         0    1    2    3    4
//   est x        0    1    2.5  3    4.5  (pose 4 also yawed by 30 degrees)
TEST(RpeTest, TimeDeltaOnFivePosesByHand) {
  core::Trajectory gt, est;
  const double est_x[] = {0, 1, 2.5, 3, 4.5};
  for (int k = 0; k < 5; ++k) {
    gt.push_back({1.0 * k, Pose(k, 0, 0)});
    est.push_back({1.0 * k, Pose(est_x[k], 0, 0, k == 4 ? 30 * kDeg : 0.0)});
  }
  // delta 1 s: pairs (0,1) (1,2) (2,3) (3,4); est steps 1, 1.5, 0.5, 1.5 against 1:
  // translation errors 0, 0.5, 0.5, 0.5; rotation errors 0, 0, 0, 30.
  auto one = ComputeRpeAtTimeDelta(gt, est, 1.0);
  EXO_ASSERT_OK(one);
  ASSERT_EQ(one->pair_count(), 4u);
  EXPECT_EQ(one->associated, 5u);
  for (size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(one->pairs[k].i, k);
    EXPECT_EQ(one->pairs[k].j, k + 1);
    EXPECT_DOUBLE_EQ(one->pairs[k].t_j_s - one->pairs[k].t_i_s, 1.0);
    EXPECT_NEAR(one->pairs[k].gt_distance_m, 1.0, 1e-12);
  }
  EXPECT_NEAR(one->translation_m.rmse, std::sqrt(0.75 / 4), 1e-12);
  EXPECT_NEAR(one->translation_m.mean, 0.375, 1e-12);
  EXPECT_NEAR(one->translation_m.median, 0.5, 1e-12);
  EXPECT_NEAR(one->translation_m.max, 0.5, 1e-12);
  EXPECT_NEAR(one->rotation_deg.rmse, 15.0, 1e-9);
  EXPECT_NEAR(one->rotation_deg.mean, 7.5, 1e-9);
  EXPECT_NEAR(one->rotation_deg.median, 0.0, 1e-9);
  EXPECT_NEAR(one->rotation_deg.max, 30.0, 1e-9);

  // delta 2 s: pairs (0,2) (1,3) (2,4) -- a start at 3 s has nothing 2 s later. Est 2.5, 2, 2
  // against 2: errors 0.5, 0, 0; rotation 0, 0, 30.
  auto two = ComputeRpeAtTimeDelta(gt, est, 2.0);
  EXO_ASSERT_OK(two);
  ASSERT_EQ(two->pair_count(), 3u);
  EXPECT_EQ(two->pairs[2].i, 2u);
  EXPECT_EQ(two->pairs[2].j, 4u);
  EXPECT_NEAR(two->translation_m.rmse, std::sqrt(0.25 / 3), 1e-12);
  EXPECT_NEAR(two->translation_m.mean, 0.5 / 3, 1e-12);
  EXPECT_NEAR(two->translation_m.median, 0.0, 1e-12);
  EXPECT_NEAR(two->rotation_deg.rmse, 30.0 / std::sqrt(3.0), 1e-9);

  // A stride of 2 keeps the starts 0 and 2.
  RpeOptions stride;
  stride.start_stride = 2;
  auto strided = ComputeRpeAtTimeDelta(gt, est, 1.0, stride);
  EXO_ASSERT_OK(strided);
  ASSERT_EQ(strided->pair_count(), 2u);
  EXPECT_EQ(strided->pairs[1].i, 2u);
  EXPECT_NEAR(strided->translation_m.mean, 0.25, 1e-12);
}

TEST(RpeTest, TooFewPosesOrNoPairsAreInvalidArguments) {
  const core::Trajectory gt = StraightLine(101, 0.1, 0.1);  // 10 m in 10 s.
  const core::Trajectory one_pose(gt.begin(), gt.begin() + 1);
  auto few = ComputeRpeAtTimeDelta(gt, one_pose, 1.0);
  EXPECT_EQ(few.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(few.status().message().find("at least 2 poses"), std::string::npos)
      << few.status().message();
  EXPECT_EQ(ComputeRpeAtDistance(gt, core::Trajectory{}, 1.0).status().code(),
            StatusCode::kInvalidArgument);

  auto too_far = ComputeRpeAtDistance(gt, gt, 50.0);
  EXPECT_EQ(too_far.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(too_far.status().message().find("only 10.000 m long"), std::string::npos)
      << too_far.status().message();
  auto too_long = ComputeRpeAtTimeDelta(gt, gt, 60.0);
  EXPECT_EQ(too_long.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(too_long.status().message().find("span 10.000 s"), std::string::npos)
      << too_long.status().message();

  EXPECT_EQ(ComputeRpeAtDistance(gt, gt, 0.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeRpeAtTimeDelta(gt, gt, -1.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ComputeRpeAtTimeDelta(gt, gt, std::nan("")).status().code(),
            StatusCode::kInvalidArgument);
  RpeOptions bad;
  bad.start_stride = 0;
  EXPECT_EQ(ComputeRpeAtDistance(gt, gt, 1.0, bad).status().code(), StatusCode::kInvalidArgument);
  bad = {};
  bad.estimate_scale = 0.0;
  EXPECT_EQ(bad.Validate().code(), StatusCode::kInvalidArgument);
}

TEST(RpeTest, TimestampsThatDoNotAssociateAreAnError) {
  const core::Trajectory gt = StraightLine(11, 0.1, 1.0);
  core::Trajectory est = gt;
  for (auto& p : est) p.timestamp_s += 0.5;  // Half-way between ground-truth samples.
  auto rpe = ComputeRpeAtTimeDelta(gt, est, 1.0);
  ASSERT_EQ(rpe.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(rpe.status().message().find("got 0 within 0.02 s"), std::string::npos)
      << rpe.status().message();
  EXPECT_NE(rpe.status().message().find("estimate [0.500, 10.500] s"), std::string::npos)
      << rpe.status().message();
  // Within a looser tolerance they do associate.
  RpeOptions loose;
  loose.max_time_difference_s = 0.5;
  EXO_EXPECT_OK(ComputeRpeAtTimeDelta(gt, est, 1.0, loose));
}

// ---- Independent O(n^2) reference, written from the definitions with 4x4 matrices. ----

struct NaivePair {
  size_t i, j;
  double trans, rot_deg;
};

Eigen::Matrix4d Matrix(const core::SE3& T) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M.topLeftCorner<3, 3>() = T.rotation().toRotationMatrix();
  M.topRightCorner<3, 1>() = T.translation();
  return M;
}

struct NaiveAssociated {
  double t;
  Eigen::Matrix4d Q, P;
};

std::vector<NaiveAssociated> NaiveAssociate(const core::Trajectory& gt, const core::Trajectory& est,
                                            double max_dt) {
  std::vector<NaiveAssociated> out;
  for (const auto& e : est) {
    size_t best = 0;
    for (size_t g = 0; g < gt.size(); ++g) {
      if (std::abs(gt[g].timestamp_s - e.timestamp_s) <=
          std::abs(gt[best].timestamp_s - e.timestamp_s)) {
        best = g;
      }
    }
    if (std::abs(gt[best].timestamp_s - e.timestamp_s) <= max_dt) {
      out.push_back({e.timestamp_s, Matrix(gt[best].T_world_body), Matrix(e.T_world_body)});
    }
  }
  return out;
}

NaivePair NaiveError(const std::vector<NaiveAssociated>& a, size_t i, size_t j, double scale) {
  const Eigen::Matrix4d Qij = a[i].Q.inverse() * a[j].Q;
  Eigen::Matrix4d Pij = a[i].P.inverse() * a[j].P;
  Pij.topRightCorner<3, 1>() *= scale;
  const Eigen::Matrix4d E = Qij.inverse() * Pij;
  const double c = std::clamp((E.topLeftCorner<3, 3>().trace() - 1.0) / 2.0, -1.0, 1.0);
  return {i, j, E.topRightCorner<3, 1>().norm(), std::acos(c) * 180.0 / kPi};
}

std::vector<NaivePair> NaiveByDistance(const std::vector<NaiveAssociated>& a, double d,
                                       size_t stride, double scale) {
  std::vector<NaivePair> pairs;
  for (size_t i = 0; i < a.size(); i += stride) {
    size_t best = 0;
    double best_diff = 0.2 * d;
    bool found = false;
    for (size_t j = i + 1; j < a.size(); ++j) {
      double length = 0;  // From scratch each time: O(n^3) overall, fine for a test.
      for (size_t k = i + 1; k <= j; ++k) {
        length += (a[k].Q.topRightCorner<3, 1>() - a[k - 1].Q.topRightCorner<3, 1>()).norm();
      }
      const double diff = std::abs(length - d);
      if (diff < best_diff || (!found && diff <= best_diff)) {
        best = j;
        best_diff = diff;
        found = true;
      }
    }
    if (found) pairs.push_back(NaiveError(a, i, best, scale));
  }
  return pairs;
}

std::vector<NaivePair> NaiveByTime(const std::vector<NaiveAssociated>& a, double delta,
                                   size_t stride, double scale) {
  std::vector<double> gaps;
  for (size_t k = 1; k < a.size(); ++k) gaps.push_back(a[k].t - a[k - 1].t);
  std::vector<double> sorted = gaps;
  std::sort(sorted.begin(), sorted.end());
  const size_t h = sorted.size() / 2;
  const double median = sorted.size() % 2 ? sorted[h] : (sorted[h - 1] + sorted[h]) / 2;
  std::vector<NaivePair> pairs;
  for (size_t i = 0; i < a.size(); i += stride) {
    size_t best = a.size();
    for (size_t j = i + 1; j < a.size(); ++j) {
      if (best == a.size() ||
          std::abs(a[j].t - a[i].t - delta) < std::abs(a[best].t - a[i].t - delta)) {
        best = j;
      }
    }
    if (best < a.size() && std::abs(a[best].t - a[i].t - delta) <= median / 2) {
      pairs.push_back(NaiveError(a, i, best, scale));
    }
  }
  return pairs;
}

void ExpectSame(const RpeResult& rpe, const std::vector<NaivePair>& naive) {
  ASSERT_EQ(rpe.pair_count(), naive.size());
  ASSERT_GT(naive.size(), 10u);
  double sum_sq_t = 0, sum_sq_r = 0, max_t = 0;
  std::vector<double> t;
  for (size_t k = 0; k < naive.size(); ++k) {
    EXPECT_EQ(rpe.pairs[k].i, naive[k].i);
    EXPECT_EQ(rpe.pairs[k].j, naive[k].j);
    EXPECT_NEAR(rpe.pairs[k].translation_error_m, naive[k].trans, 1e-9);
    EXPECT_NEAR(rpe.pairs[k].rotation_error_deg, naive[k].rot_deg, 1e-5);  // acos near 0.
    sum_sq_t += naive[k].trans * naive[k].trans;
    sum_sq_r += naive[k].rot_deg * naive[k].rot_deg;
    max_t = std::max(max_t, naive[k].trans);
    t.push_back(naive[k].trans);
  }
  std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(t.size() / 2), t.end());
  const double upper_middle = t[t.size() / 2];
  const double median =
      t.size() % 2 ? upper_middle
                   : (upper_middle + *std::max_element(t.begin(), t.begin() + t.size() / 2)) / 2;
  const auto n = static_cast<double>(naive.size());
  EXPECT_NEAR(rpe.translation_m.rmse, std::sqrt(sum_sq_t / n), 1e-9);
  EXPECT_NEAR(rpe.translation_m.max, max_t, 1e-9);
  EXPECT_NEAR(rpe.translation_m.median, median, 1e-9);
  EXPECT_NEAR(rpe.rotation_deg.rmse, std::sqrt(sum_sq_r / n), 1e-5);
}

TEST(RpeTest, MatchesANaiveReferenceOnARandomTrajectory) {
  std::mt19937 rng(20240517);
  std::normal_distribution<double> noise(0.0, 1.0);
  // Ground truth at 20 Hz for 15 s: a random walk in velocity and attitude.
  core::Trajectory gt;
  core::SE3 T;
  Eigen::Vector3d v(0.8, 0, 0);
  for (int k = 0; k < 300; ++k) {
    gt.push_back({0.05 * k, T});
    v += 0.05 * Eigen::Vector3d(noise(rng), noise(rng), 0.2 * noise(rng));
    core::Vector6d xi;
    xi << 0.05 * v, 0.02 * noise(rng), 0.02 * noise(rng), 0.08 * noise(rng);
    T = T * core::SE3::Exp(xi);
  }
  // Estimate at about 10 Hz with jittered stamps (some beyond the 20 ms association window),
  // drifting in scale and yaw, noisy, in its own world frame.
  const core::SE3 T_est_gt(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY())),
                           Eigen::Vector3d(1, 2, 3));
  core::Trajectory est;
  std::uniform_real_distribution<double> jitter(-0.004, 0.004);
  for (int k = 0; k < 150; ++k) {
    const double t = 0.013 + 0.1 * k + jitter(rng) + (k % 17 == 5 ? 0.012 : 0.0);
    const size_t g = static_cast<size_t>(std::lround(t / 0.05));
    if (g >= gt.size()) break;
    core::Vector6d xi;
    xi << 0.01 * noise(rng), 0.01 * noise(rng), 0.01 * noise(rng), 0.005 * noise(rng),
        0.005 * noise(rng), 0.005 * noise(rng);
    const core::SE3 drift(Eigen::Quaterniond(Eigen::AngleAxisd(0.01 * t, Eigen::Vector3d::UnitZ())),
                          Eigen::Vector3d::Zero());
    core::SE3 P = T_est_gt * drift * gt[g].T_world_body * core::SE3::Exp(xi);
    P = core::SE3(P.rotation(), 1.03 * P.translation());
    est.push_back({t, P});
  }
  const std::vector<NaiveAssociated> naive = NaiveAssociate(gt, est, 0.02);
  ASSERT_LT(naive.size(), est.size());  // Some stamps fall outside the window.
  ASSERT_GT(naive.size(), 100u);

  for (double scale : {1.0, 1 / 1.03}) {
    for (int stride : {1, 3}) {
      RpeOptions options;
      options.estimate_scale = scale;
      options.start_stride = stride;
      for (double d : {1.0, 3.0}) {
        SCOPED_TRACE("distance " + std::to_string(d) + " stride " + std::to_string(stride));
        auto rpe = ComputeRpeAtDistance(gt, est, d, options);
        EXO_ASSERT_OK(rpe);
        EXPECT_EQ(rpe->associated, naive.size());
        ExpectSame(*rpe, NaiveByDistance(naive, d, static_cast<size_t>(stride), scale));
      }
      for (double delta : {1.0, 2.5}) {
        SCOPED_TRACE("delta " + std::to_string(delta) + " stride " + std::to_string(stride));
        auto rpe = ComputeRpeAtTimeDelta(gt, est, delta, options);
        EXO_ASSERT_OK(rpe);
        ExpectSame(*rpe, NaiveByTime(naive, delta, static_cast<size_t>(stride), scale));
      }
    }
  }
}

}  // namespace
}  // namespace exo::eval
