#include "eval/ate.h"

#include <cmath>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::eval {
namespace {

core::Trajectory Square() {
  core::Trajectory t;
  const double xy[][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}, {0.5, 0.5}};
  for (int i = 0; i < 5; ++i) {
    t.push_back({i * 0.1, core::SE3(Eigen::Quaterniond::Identity(),
                                    Eigen::Vector3d(xy[i][0], xy[i][1], 0.2 * i))});
  }
  return t;
}

TEST(AteTest, RigidlyMovedEstimateHasZeroErrorAndRecoversTheMotion) {
  const core::Trajectory gt = Square();
  const core::SE3 T_est_gt(Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ())),
                           Eigen::Vector3d(3, -1, 0.5));
  core::Trajectory est = gt;
  for (auto& p : est) p.T_world_body = T_est_gt * p.T_world_body;
  auto ate = ComputeAte(gt, est);
  EXO_ASSERT_OK(ate);
  EXPECT_EQ(ate->matched, 5u);
  EXPECT_NEAR(ate->rmse_m, 0.0, 1e-9);
  EXPECT_TRUE(ate->T_gt_est.IsApprox(T_est_gt.Inverse(), 1e-9));
}

TEST(AteTest, HandComputedErrorOfOneDisplacedPose) {
  // Points of a square plus its centre; the estimate displaces the centre by d along z, a
  // direction the alignment cannot absorb without making the others worse: Umeyama's best rigid fit
  // moves everything by d/5 in z. Errors: 4 corners d/5, centre 4d/5 -> RMSE = d*sqrt((4/25 +
  // 16/25)/5) = d*sqrt(4/25) = 0.4 d.
  core::Trajectory gt = Square();
  for (auto& p : gt) {
    Eigen::Vector3d t = p.T_world_body.translation();
    t.z() = 0;
    p.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), t);
  }
  core::Trajectory est = gt;
  const double d = 0.1;
  est[4].T_world_body = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.5, 0.5, d));
  auto ate = ComputeAte(gt, est);
  EXO_ASSERT_OK(ate);
  EXPECT_NEAR(ate->rmse_m, 0.4 * d, 1e-6);
  EXPECT_NEAR(ate->max_m, 0.8 * d, 1e-6);
}

TEST(AteTest, ScaleIsRecoveredOnlyWhenAsked) {
  const core::Trajectory gt = Square();
  core::Trajectory est = gt;
  for (auto& p : est)
    p.T_world_body = core::SE3(Eigen::Quaterniond::Identity(), 2.0 * p.T_world_body.translation());
  AteOptions sim3;
  sim3.estimate_scale = true;
  auto with_scale = ComputeAte(gt, est, sim3);
  EXO_ASSERT_OK(with_scale);
  EXPECT_NEAR(with_scale->scale, 0.5, 1e-9);
  EXPECT_NEAR(with_scale->rmse_m, 0.0, 1e-9);
  auto rigid = ComputeAte(gt, est);
  EXO_ASSERT_OK(rigid);
  EXPECT_GT(rigid->rmse_m, 0.1);
}

TEST(AteTest, TooFewAssociationsIsAnError) {
  core::Trajectory gt = Square();
  core::Trajectory est = gt;
  for (auto& p : est) p.timestamp_s += 1.0;  // No timestamps within 20 ms.
  EXPECT_EQ(ComputeAte(gt, est).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace exo::eval
