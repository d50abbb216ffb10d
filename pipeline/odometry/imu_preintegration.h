// On-manifold IMU preintegration between two keyframes (Forster, Carlone, Dellaert, Scaramuzza,
// "On-Manifold Preintegration for Real-Time Visual-Inertial Odometry", IEEE TRO 2017): the
// relative motion increments dR, dv, dp measured by the IMU between t_i and t_j, independent of
// the states at i, so an estimator can re-linearise poses and velocities without re-integrating.
//
// Conventions (frames of DESIGN.md / core/se3.h): body = IMU frame; the increments are expressed in
// body frame i with gravity removed:
//   R_j = R_i dR,  v_j = v_i + g dt + R_i dv,  p_j = p_i + v_i dt + g dt^2 / 2 + R_i dp,
// with g the world gravity vector (z up: (0, 0, -9.81)). Measurements are corrected by the
// linearisation biases: omega = gyro - bg, a = accel - ba. Errors are right perturbations:
// dR_true = dR Exp(delta_phi), dv_true = dv + delta_v, dp_true = dp + delta_p; the covariance and
// the bias Jacobians are in this [delta_phi, delta_v, delta_p] order.
//
// Integration scheme. The signal within each sample interval [t_k, t_k+1] is modelled by the
// Lagrange polynomial through the interval's two samples and, when present, one neighbour on each
// side (a cubic: 4th-order accurate; quadratic or linear when neighbours are missing), and the
// increments plus their bias Jacobians are integrated over it with one classical RK4 step (the
// variational equations ride along, so the Jacobians are those of the integrated increments, not
// a first-order approximation of them). Why: at 200 Hz on the thigh gait of sim/gait.h, over 1 s
// windows, a linear signal model (the midpoint / trapezoidal scheme of VINS-Mono, with or without
// the coning term) errs by up to 4.8 mm, 0.033 deg and 6.8 mm/s, i.e. ~3 sigma of the gyro noise
// at the EuRoC densities; the cubic by 0.24 mm, 0.0015 deg and 0.34 mm/s (0.15-0.2 sigma). The
// worst windows are those that begin or end inside a foot-strike pulse (the cubic's errors are
// ~1e-6 m elsewhere).
// The signal model, not the integrator, is the limit: more RK4 sub-steps change nothing, and a
// 6-sample quintic would gain another ~15x at three samples of latency for errors already far
// below the noise. The cubic's cost is one sample of latency (the sample after the interval) and
// ~5 us per sample. The covariance uses the first-order discrete propagation of the paper
// (Sec. V-B) with the interval's mid-point rotation and specific force; a Monte-Carlo check
// agrees within ~2% (see the test).
//
// Not thread-safe for concurrent mutation; const methods may run concurrently.
#ifndef EXO_PIPELINE_ODOMETRY_IMU_PREINTEGRATION_H_
#define EXO_PIPELINE_ODOMETRY_IMU_PREINTEGRATION_H_

#include <array>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/imu_sample.h"
#include "core/se3.h"
#include "core/status.h"

namespace exo::pipeline {

using Matrix9d = Eigen::Matrix<double, 9, 9>;

class ImuPreintegration {
 public:
  // Bias changes up to which the first-order correction is good enough (IsFarFromLinearisation):
  // with every axis at these changes, a 1 s window of the thigh gait is corrected to within 6% of
  // the 1-sigma white-noise spread of the increments at the EuRoC densities (measured in
  // imu_preintegration_test.cc, BiasCorrectionMatchesReintegration; twice the changes give ~25%,
  // dominated by the gyro x accel cross term the first-order correction leaves out).
  static constexpr double kDefaultMaxGyroBiasChange_rad_s = 2e-3;
  static constexpr double kDefaultMaxAccelBiasChange_m_s2 = 0.05;

  // Starts empty (dt = 0, identity increments, zero covariance) at the linearisation biases.
  // Noise densities must be finite and >= 0 (zero gives a singular covariance, which the IMU
  // factor rejects).
  ImuPreintegration(const Eigen::Vector3d& gyro_bias_rad_s, const Eigen::Vector3d& accel_bias_m_s2,
                    const core::ImuNoise& noise);

  // Appends the interval [a.timestamp_s, b.timestamp_s] with the signal linear between a and b
  // (second order; for streaming without latency). b.timestamp_s <= a.timestamp_s is a programmer
  // error (assert; ignored in release builds). Intervals are concatenated in call order: the
  // caller passes contiguous ones.
  void Integrate(const core::ImuSample& a, const core::ImuSample& b);
  // Appends [a.timestamp_s, b.timestamp_s] with the cubic through before, a, b, after (strictly
  // increasing timestamps, else a programmer error as above): the accurate form.
  void Integrate(const core::ImuSample& before, const core::ImuSample& a, const core::ImuSample& b,
                 const core::ImuSample& after);
  // Appends [t0_s, t1_s] from time-sorted samples that cover it (some sample at or before t0_s and
  // some at or after t1_s). Partial intervals at the ends are integrated on the same polynomial
  // (interpolation, not a copy of the nearest sample). Neighbours for the cubic are taken from
  // the vector: pass one sample before and after the covering ones for full accuracy at the ends.
  // A neighbour more than twice the interval's length away (a dropped-sample gap) is not used.
  // InvalidArgument for t0_s >= t1_s, non-finite times or timestamps that do not strictly
  // increase; OutOfRange when the samples do not cover [t0_s, t1_s]. Nothing is appended on error.
  Status IntegrateBetween(const std::vector<core::ImuSample>& samples, double t0_s, double t1_s);

  // Re-integrates every appended interval at new linearisation biases (exact, unlike the
  // first-order correction). Costs as much as the original integration.
  void Reintegrate(const Eigen::Vector3d& gyro_bias_rad_s, const Eigen::Vector3d& accel_bias_m_s2);
  // True when some component of the bias differs from the linearisation point by more than the
  // thresholds (infinity-norm), i.e. when Reintegrate should be preferred over the correction.
  bool IsFarFromLinearisation(const Eigen::Vector3d& gyro_bias_rad_s,
                              const Eigen::Vector3d& accel_bias_m_s2,
                              double max_gyro_change_rad_s = kDefaultMaxGyroBiasChange_rad_s,
                              double max_accel_change_m_s2 = kDefaultMaxAccelBiasChange_m_s2) const;

  // Increments at the linearisation biases.
  double dt_s() const { return dt_s_; }
  const Eigen::Quaterniond& delta_R() const { return delta_R_; }
  const Eigen::Vector3d& delta_v() const { return delta_v_; }  // [m/s]
  const Eigen::Vector3d& delta_p() const { return delta_p_; }  // [m]
  // Covariance of [delta_phi (rad), delta_v (m/s), delta_p (m)] from the white noise densities.
  // The bias random walk is not in it: the IMU factor adds dt * sigma_rw^2 for the bias change.
  const Matrix9d& covariance() const { return covariance_; }

  // Jacobians of the increments w.r.t. the biases, at the linearisation point (right perturbation
  // for rotation: dR(bg + d) ~= dR Exp(d_R_d_bg d)).
  const Eigen::Matrix3d& d_R_d_bg() const { return d_R_d_bg_; }
  const Eigen::Matrix3d& d_v_d_bg() const { return d_v_d_bg_; }
  const Eigen::Matrix3d& d_v_d_ba() const { return d_v_d_ba_; }
  const Eigen::Matrix3d& d_p_d_bg() const { return d_p_d_bg_; }
  const Eigen::Matrix3d& d_p_d_ba() const { return d_p_d_ba_; }

  const Eigen::Vector3d& gyro_bias() const { return gyro_bias_; }    // Linearisation point.
  const Eigen::Vector3d& accel_bias() const { return accel_bias_; }  // Linearisation point.
  const core::ImuNoise& noise() const { return noise_; }

  // Increments at other biases by the first-order correction (paper eq. 44).
  Eigen::Quaterniond CorrectedDeltaR(const Eigen::Vector3d& gyro_bias_rad_s) const;
  Eigen::Vector3d CorrectedDeltaV(const Eigen::Vector3d& gyro_bias_rad_s,
                                  const Eigen::Vector3d& accel_bias_m_s2) const;
  Eigen::Vector3d CorrectedDeltaP(const Eigen::Vector3d& gyro_bias_rad_s,
                                  const Eigen::Vector3d& accel_bias_m_s2) const;

  // (T_world_body_j, v_world_j) from the state at i, at the linearisation biases. gravity_world is
  // the gravity vector, e.g. (0, 0, -sim::kGravity_m_s2).
  std::pair<core::SE3, Eigen::Vector3d> Predict(const core::SE3& T_world_body_i,
                                                const Eigen::Vector3d& v_world_i,
                                                const Eigen::Vector3d& gravity_world) const;
  // The same with the increments corrected to the given biases.
  std::pair<core::SE3, Eigen::Vector3d> Predict(const core::SE3& T_world_body_i,
                                                const Eigen::Vector3d& v_world_i,
                                                const Eigen::Vector3d& gravity_world,
                                                const Eigen::Vector3d& gyro_bias_rad_s,
                                                const Eigen::Vector3d& accel_bias_m_s2) const;

 private:
  // One integration step: [begin_s, end_s] on the polynomial through `num_nodes` samples.
  struct Segment {
    std::array<core::ImuSample, 4> nodes;
    int num_nodes = 0;
    double begin_s = 0.0;
    double end_s = 0.0;
  };

  void Reset();
  void Propagate(const Segment& segment);

  Eigen::Vector3d gyro_bias_;
  Eigen::Vector3d accel_bias_;
  core::ImuNoise noise_;
  std::vector<Segment> segments_;  // Kept for Reintegrate.

  double dt_s_ = 0.0;
  Eigen::Quaterniond delta_R_;
  Eigen::Vector3d delta_v_;
  Eigen::Vector3d delta_p_;
  Matrix9d covariance_;
  Eigen::Matrix3d d_R_d_bg_;
  Eigen::Matrix3d d_v_d_bg_;
  Eigen::Matrix3d d_v_d_ba_;
  Eigen::Matrix3d d_p_d_bg_;
  Eigen::Matrix3d d_p_d_ba_;
};

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ODOMETRY_IMU_PREINTEGRATION_H_
