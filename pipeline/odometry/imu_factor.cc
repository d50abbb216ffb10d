#include "pipeline/odometry/imu_factor.h"

#include <cassert>
#include <cmath>

#include <ceres/autodiff_cost_function.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <ceres/rotation.h>
#include <Eigen/Cholesky>
#include <Eigen/Geometry>

namespace exo::pipeline {
namespace {

template <typename T>
using Vector3 = Eigen::Matrix<T, 3, 1>;

// SO3 exponential and logarithm that are differentiable by Jets, including at zero (Ceres'
// conversions switch to their first-order series there). Ceres orders quaternions (w, x, y, z).
template <typename T>
Eigen::Quaternion<T> Exp(const Vector3<T>& phi) {
  T q[4];
  ceres::AngleAxisToQuaternion(phi.data(), q);
  return Eigen::Quaternion<T>(q[0], q[1], q[2], q[3]);
}

template <typename T>
Vector3<T> Log(const Eigen::Quaternion<T>& q) {
  const T wxyz[4] = {q.w(), q.x(), q.y(), q.z()};
  Vector3<T> phi;
  ceres::QuaternionToAngleAxis(wxyz, phi.data());
  return phi;
}

// What the factor needs from the preintegration (copied: the factor outlives any estimator
// bookkeeping and must not see later re-integrations).
struct Increments {
  explicit Increments(const ImuPreintegration& p)
      : dt_s(p.dt_s()),
        delta_R(p.delta_R()),
        delta_v(p.delta_v()),
        delta_p(p.delta_p()),
        d_R_d_bg(p.d_R_d_bg()),
        d_v_d_bg(p.d_v_d_bg()),
        d_v_d_ba(p.d_v_d_ba()),
        d_p_d_bg(p.d_p_d_bg()),
        d_p_d_ba(p.d_p_d_ba()),
        gyro_bias(p.gyro_bias()),
        accel_bias(p.accel_bias()) {}

  double dt_s;
  Eigen::Quaterniond delta_R;
  Eigen::Vector3d delta_v;
  Eigen::Vector3d delta_p;
  Eigen::Matrix3d d_R_d_bg;
  Eigen::Matrix3d d_v_d_bg;
  Eigen::Matrix3d d_v_d_ba;
  Eigen::Matrix3d d_p_d_bg;
  Eigen::Matrix3d d_p_d_ba;
  Eigen::Vector3d gyro_bias;
  Eigen::Vector3d accel_bias;
};

// The unwhitened residual of the header, for double or Jet.
template <typename T>
void Residual(const Increments& m, const Eigen::Vector3d& gravity_world, const T* pose_i,
              const T* speed_bias_i, const T* pose_j, const T* speed_bias_j, T* residual) {
  const Eigen::Map<const Vector3<T>> p_i(pose_i);
  const Eigen::Map<const Eigen::Quaternion<T>> q_i(pose_i + 3);
  const Eigen::Map<const Vector3<T>> p_j(pose_j);
  const Eigen::Map<const Eigen::Quaternion<T>> q_j(pose_j + 3);
  const Eigen::Map<const Vector3<T>> v_i(speed_bias_i);
  const Eigen::Map<const Vector3<T>> bg_i(speed_bias_i + 3);
  const Eigen::Map<const Vector3<T>> ba_i(speed_bias_i + 6);
  const Eigen::Map<const Vector3<T>> v_j(speed_bias_j);
  const Eigen::Map<const Vector3<T>> bg_j(speed_bias_j + 3);
  const Eigen::Map<const Vector3<T>> ba_j(speed_bias_j + 6);

  // First-order correction to bias_i (paper eq. 44).
  const Vector3<T> dbg = bg_i - m.gyro_bias.cast<T>();
  const Vector3<T> dba = ba_i - m.accel_bias.cast<T>();
  const Eigen::Quaternion<T> delta_R = m.delta_R.cast<T>() * Exp<T>(m.d_R_d_bg.cast<T>() * dbg);
  const Vector3<T> delta_v =
      m.delta_v.cast<T>() + m.d_v_d_bg.cast<T>() * dbg + m.d_v_d_ba.cast<T>() * dba;
  const Vector3<T> delta_p =
      m.delta_p.cast<T>() + m.d_p_d_bg.cast<T>() * dbg + m.d_p_d_ba.cast<T>() * dba;

  const T dt(m.dt_s);
  const Vector3<T> g = gravity_world.cast<T>();
  const Eigen::Quaternion<T> q_i_inverse = q_i.conjugate();
  Eigen::Map<Vector3<T>> r_R(residual);
  Eigen::Map<Vector3<T>> r_v(residual + 3);
  Eigen::Map<Vector3<T>> r_p(residual + 6);
  Eigen::Map<Vector3<T>> r_bg(residual + 9);
  Eigen::Map<Vector3<T>> r_ba(residual + 12);
  r_R = Log<T>(delta_R.conjugate() * (q_i_inverse * q_j));
  r_v = q_i_inverse * Vector3<T>(v_j - v_i - g * dt) - delta_v;
  r_p = q_i_inverse * Vector3<T>(p_j - p_i - v_i * dt - T(0.5) * g * dt * dt) - delta_p;
  r_bg = bg_j - bg_i;
  r_ba = ba_j - ba_i;
}

class ImuCost {
 public:
  ImuCost(const ImuPreintegration& preintegration, const Eigen::Vector3d& gravity_world)
      : increments_(preintegration),
        gravity_world_(gravity_world),
        sqrt_information_(ImuFactorSqrtInformation(preintegration)) {}

  template <typename T>
  bool operator()(const T* pose_i, const T* speed_bias_i, const T* pose_j, const T* speed_bias_j,
                  T* residual) const {
    Eigen::Matrix<T, kImuResidualSize, 1> r;
    Residual(increments_, gravity_world_, pose_i, speed_bias_i, pose_j, speed_bias_j, r.data());
    Eigen::Map<Eigen::Matrix<T, kImuResidualSize, 1>> whitened(residual);
    whitened = sqrt_information_.cast<T>() * r;
    return true;
  }

 private:
  Increments increments_;
  Eigen::Vector3d gravity_world_;
  Matrix15d sqrt_information_;
};

}  // namespace

ceres::Manifold* NewPoseManifold() {
  return new ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>();
}

Matrix15d ImuFactorCovariance(const ImuPreintegration& preintegration) {
  const core::ImuNoise& noise = preintegration.noise();
  const double dt = preintegration.dt_s();
  Matrix15d covariance = Matrix15d::Zero();
  covariance.topLeftCorner<9, 9>() = preintegration.covariance();
  // Random walk: the bias change over dt has variance sigma_rw^2 dt per axis.
  covariance.block<3, 3>(9, 9) =
      Eigen::Matrix3d::Identity() * dt * noise.gyro_random_walk * noise.gyro_random_walk;
  covariance.block<3, 3>(12, 12) =
      Eigen::Matrix3d::Identity() * dt * noise.accel_random_walk * noise.accel_random_walk;
  return covariance;
}

Matrix15d ImuFactorSqrtInformation(const ImuPreintegration& preintegration) {
  // covariance = L L^T  =>  covariance^-1 = L^-T L^-1, so S = L^-1 whitens: |S r|^2 = r^T C^-1 r.
  const Eigen::LLT<Matrix15d> llt(ImuFactorCovariance(preintegration));
  if (llt.info() != Eigen::Success) return Matrix15d::Constant(std::nan(""));
  return llt.matrixL().solve(Matrix15d::Identity());
}

Vector15d ImuFactorResidual(const ImuPreintegration& preintegration,
                            const Eigen::Vector3d& gravity_world, const double* pose_i,
                            const double* speed_bias_i, const double* pose_j,
                            const double* speed_bias_j) {
  Vector15d r;
  Residual(Increments(preintegration), gravity_world, pose_i, speed_bias_i, pose_j, speed_bias_j,
           r.data());
  return r;
}

ceres::CostFunction* NewImuFactor(const ImuPreintegration& preintegration,
                                  const Eigen::Vector3d& gravity_world) {
  const bool valid =
      preintegration.dt_s() > 0.0 &&
      Eigen::LLT<Matrix15d>(ImuFactorCovariance(preintegration)).info() == Eigen::Success;
  assert(valid && "NewImuFactor: empty preintegration or non-positive noise densities");
  if (!valid) return nullptr;
  return new ceres::AutoDiffCostFunction<ImuCost, kImuResidualSize, kPoseBlockSize,
                                         kSpeedBiasBlockSize, kPoseBlockSize, kSpeedBiasBlockSize>(
      new ImuCost(preintegration, gravity_world));
}

}  // namespace exo::pipeline
