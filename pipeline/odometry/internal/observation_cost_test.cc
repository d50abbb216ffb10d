// The visual factor's analytic Jacobians against Ceres' automatic differentiation of the same
// residual, written here independently as a templated functor.
#include "pipeline/odometry/internal/observation_cost.h"

#include <ceres/ceres.h>

#include <Eigen/Geometry>
#include <random>

#include <gtest/gtest.h>

namespace exo::pipeline::internal {
namespace {

struct ReferenceCost {
  Eigen::Matrix<double, 3, 2> basis;
  Eigen::Matrix3d R_cb;
  Eigen::Vector3d t_cb;
  double depth_m, bearing_weight, depth_weight;

  template <typename T>
  bool operator()(const T* pose, const T* point, T* residual) const {
    const Eigen::Matrix<T, 3, 1> t(pose[0], pose[1], pose[2]);
    const Eigen::Quaternion<T> q(pose[6], pose[3], pose[4], pose[5]);
    const Eigen::Matrix<T, 3, 1> X(point[0], point[1], point[2]);
    const Eigen::Matrix<T, 3, 1> p_cam =
        R_cb.cast<T>() * (q.conjugate() * (X - t)) + t_cb.cast<T>();
    const Eigen::Matrix<T, 3, 1> u = p_cam / p_cam.norm();
    residual[0] = T(bearing_weight) * basis.col(0).cast<T>().dot(u);
    residual[1] = T(bearing_weight) * basis.col(1).cast<T>().dot(u);
    if (std::isfinite(depth_m)) residual[2] = T(depth_weight) * (p_cam.z() - T(depth_m));
    return true;
  }
};

TEST(ObservationCostTest, AnalyticJacobiansEqualAutomaticDifferentiation) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    const bool with_depth = trial % 2 == 0;
    const Eigen::Quaterniond q_wb = Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized();
    const Eigen::Vector3d t_wb(n(rng), n(rng), n(rng));
    const core::SE3 T_camera_body(Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized(),
                                  Eigen::Vector3d(0.1 * n(rng), 0.1 * n(rng), 0.1 * n(rng)));
    // A point in front of the camera, and a measured bearing near (not at) its true one.
    const Eigen::Vector3d p_cam(0.5 * n(rng), 0.5 * n(rng), 2.0 + std::abs(n(rng)));
    const core::SE3 T_world_camera = core::SE3(q_wb, t_wb) * T_camera_body.Inverse();
    const Eigen::Vector3d X = T_world_camera * p_cam;
    const Eigen::Vector3d bearing =
        (p_cam + Eigen::Vector3d(0.02 * n(rng), 0.02 * n(rng), 0.0)).normalized();
    const double depth = with_depth ? p_cam.z() + 0.01 : std::numeric_limits<double>::quiet_NaN();
    const double bearing_weight = 300.0, depth_weight = 1.0 / 0.004;

    std::unique_ptr<ceres::CostFunction> analytic(
        NewObservationCost(bearing, depth, T_camera_body, bearing_weight, depth_weight));
    auto* reference = new ReferenceCost{TangentBasis(bearing),
                                        T_camera_body.rotation().toRotationMatrix(),
                                        T_camera_body.translation(),
                                        depth,
                                        bearing_weight,
                                        depth_weight};
    std::unique_ptr<ceres::CostFunction> autodiff;
    if (with_depth) {
      autodiff.reset(new ceres::AutoDiffCostFunction<ReferenceCost, 3, 7, 3>(reference));
    } else {
      autodiff.reset(new ceres::AutoDiffCostFunction<ReferenceCost, 2, 7, 3>(reference));
    }
    ASSERT_EQ(analytic->num_residuals(), autodiff->num_residuals());
    ASSERT_EQ(analytic->parameter_block_sizes(), autodiff->parameter_block_sizes());

    const double pose[7] = {t_wb.x(), t_wb.y(), t_wb.z(), q_wb.x(), q_wb.y(), q_wb.z(), q_wb.w()};
    const double* parameters[2] = {pose, X.data()};
    const int rows = analytic->num_residuals();
    double r_a[3], r_b[3], jp_a[21], jp_b[21], jx_a[9], jx_b[9];
    double* j_a[2] = {jp_a, jx_a};
    double* j_b[2] = {jp_b, jx_b};
    ASSERT_TRUE(analytic->Evaluate(parameters, r_a, j_a));
    ASSERT_TRUE(autodiff->Evaluate(parameters, r_b, j_b));
    for (int i = 0; i < rows; ++i) EXPECT_NEAR(r_a[i], r_b[i], 1e-9) << "residual " << i;
    // Round-off only: the same expression differentiated two ways.
    for (int i = 0; i < rows * 7; ++i)
      EXPECT_NEAR(jp_a[i], jp_b[i], 1e-6 * (1 + std::abs(jp_b[i])));
    for (int i = 0; i < rows * 3; ++i)
      EXPECT_NEAR(jx_a[i], jx_b[i], 1e-6 * (1 + std::abs(jx_b[i])));
    // A constant block gets no Jacobian.
    double* only_pose[2] = {jp_a, nullptr};
    EXPECT_TRUE(analytic->Evaluate(parameters, r_a, only_pose));
  }
}

TEST(ObservationCostTest, APointAtTheCameraCentreIsRefused) {
  const core::SE3 T_camera_body;
  std::unique_ptr<ceres::CostFunction> cost(
      NewObservationCost(Eigen::Vector3d::UnitZ(), std::numeric_limits<double>::quiet_NaN(),
                         T_camera_body, 300.0, 0.0));
  const double pose[7] = {1, 2, 3, 0, 0, 0, 1};
  const double point[3] = {1, 2, 3};
  const double* parameters[2] = {pose, point};
  double residuals[2];
  EXPECT_FALSE(cost->Evaluate(parameters, residuals, nullptr));
}

}  // namespace
}  // namespace exo::pipeline::internal
