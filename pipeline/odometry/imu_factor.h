// The IMU factor of a sliding-window visual-inertial estimator: a Ceres cost linking the states
// of two keyframes through an ImuPreintegration (Forster et al., TRO 2017, eq. 45 plus the bias
// random walk).
//
// Parameter blocks, in this order:
//   pose_i, pose_j:             7 doubles, T_world_body as [tx ty tz qx qy qz qw] (Eigen's
//                               quaternion coefficient order), on the manifold of NewPoseManifold.
//   speed_bias_i, speed_bias_j: 9 doubles, [v_world (m/s), gyro bias (rad/s), accel bias (m/s^2)].
// Residual (15), whitened by the square-root information of blockdiag(preintegration covariance,
// dt sigma_gyro_rw^2 I, dt sigma_accel_rw^2 I):
//   r_R  = Log(dR(bg_i)^T R_i^T R_j)
//   r_v  = R_i^T (v_j - v_i - g dt) - dv(bg_i, ba_i)
//   r_p  = R_i^T (p_j - p_i - v_i dt - g dt^2 / 2) - dp(bg_i, ba_i)
//   r_bg = bg_j - bg_i,  r_ba = ba_j - ba_i
// where the increments are corrected to first order from the preintegration's linearisation
// biases to bias_i (call ImuPreintegration::Reintegrate and rebuild the factor when
// IsFarFromLinearisation says so). Jacobians by Ceres automatic differentiation.
#ifndef EXO_PIPELINE_ODOMETRY_IMU_FACTOR_H_
#define EXO_PIPELINE_ODOMETRY_IMU_FACTOR_H_

#include <Eigen/Core>

#include "pipeline/odometry/imu_preintegration.h"

namespace ceres {
class CostFunction;
class Manifold;
}  // namespace ceres

namespace exo::pipeline {

constexpr int kPoseBlockSize = 7;
constexpr int kSpeedBiasBlockSize = 9;
constexpr int kImuResidualSize = 15;

using Vector15d = Eigen::Matrix<double, kImuResidualSize, 1>;
using Matrix15d = Eigen::Matrix<double, kImuResidualSize, kImuResidualSize>;

// The manifold of a pose block: ceres::ProductManifold<ceres::EuclideanManifold<3>,
// ceres::EigenQuaternionManifold> (translation plus unit quaternion, 6 degrees of freedom).
// The caller owns the result (a ceres::Problem takes ownership unless told otherwise).
ceres::Manifold* NewPoseManifold();

// A cost over (pose_i, speed_bias_i, pose_j, speed_bias_j). The preintegration is copied: later
// changes to it (Reintegrate, more samples) need a new factor. gravity_world is the gravity vector
// (z up: (0, 0, -9.81)). The preintegration must span dt > 0 and its noise densities must be
// positive (else the information is infinite): violations are programmer errors (assert; a
// release build returns nullptr). The caller owns the result (a ceres::Problem takes ownership).
ceres::CostFunction* NewImuFactor(const ImuPreintegration& preintegration,
                                  const Eigen::Vector3d& gravity_world);

// The factor's 15x15 covariance and its square-root information (lower triangular S with
// S^T S = covariance^-1); the whitened residual is S r. S is all NaN when the covariance is not
// positive definite (dt = 0 or a zero noise density).
Matrix15d ImuFactorCovariance(const ImuPreintegration& preintegration);
Matrix15d ImuFactorSqrtInformation(const ImuPreintegration& preintegration);

// The unwhitened residual r above at the given blocks (same layouts), for diagnostics and tests.
Vector15d ImuFactorResidual(const ImuPreintegration& preintegration,
                            const Eigen::Vector3d& gravity_world, const double* pose_i,
                            const double* speed_bias_i, const double* pose_j,
                            const double* speed_bias_j);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ODOMETRY_IMU_FACTOR_H_
