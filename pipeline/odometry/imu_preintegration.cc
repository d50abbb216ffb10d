#include "pipeline/odometry/imu_preintegration.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <string>

namespace exo::pipeline {
namespace {

using Eigen::Matrix3d;
using Eigen::Quaterniond;
using Eigen::Vector3d;

// The preintegrated increments with their bias Jacobians: the state of one RK4 step. The
// quaternion is integrated in its coefficients (w, x, y, z) and renormalised after the step;
// RK4's 5th-order local error keeps the norm drift far below the signal model's error.
struct Increment {
  Eigen::Vector4d q = Eigen::Vector4d(1.0, 0.0, 0.0, 0.0);
  Vector3d v = Vector3d::Zero();
  Vector3d p = Vector3d::Zero();
  Matrix3d J_R_g = Matrix3d::Zero();
  Matrix3d J_v_g = Matrix3d::Zero();
  Matrix3d J_v_a = Matrix3d::Zero();
  Matrix3d J_p_g = Matrix3d::Zero();
  Matrix3d J_p_a = Matrix3d::Zero();
};

Quaterniond ToQuaternion(const Eigen::Vector4d& q) {
  return Quaterniond(q[0], q[1], q[2], q[3]).normalized();
}

// Time derivative of the increments and of the bias Jacobians (the variational equations of the
// paper's eqs. 38-40 in continuous time) at bias-corrected rate omega and specific force a.
// Right perturbation dR(bg + d) = dR Exp(phi): d(phi)/dt = -[omega]x phi - d, so
// d(J_R_g)/dt = -[omega]x J_R_g - I; velocity sees the perturbed rotation through -R [a]x.
Increment Rate(const Increment& y, const Vector3d& omega, const Vector3d& a) {
  const Quaterniond q = ToQuaternion(y.q);
  const Matrix3d R = q.toRotationMatrix();
  const Quaterniond dq = q * Quaterniond(0.0, omega.x(), omega.y(), omega.z());
  Increment rate;
  rate.q = 0.5 * Eigen::Vector4d(dq.w(), dq.x(), dq.y(), dq.z());
  rate.v = R * a;
  rate.p = y.v;
  rate.J_R_g = -core::Skew(omega) * y.J_R_g - Matrix3d::Identity();
  rate.J_v_g = -R * core::Skew(a) * y.J_R_g;
  rate.J_v_a = -R;
  rate.J_p_g = y.J_v_g;
  rate.J_p_a = y.J_v_a;
  return rate;
}

// y + h * k, component-wise.
Increment Advance(const Increment& y, double h, const Increment& k) {
  Increment out;
  out.q = y.q + h * k.q;
  out.v = y.v + h * k.v;
  out.p = y.p + h * k.p;
  out.J_R_g = y.J_R_g + h * k.J_R_g;
  out.J_v_g = y.J_v_g + h * k.J_v_g;
  out.J_v_a = y.J_v_a + h * k.J_v_a;
  out.J_p_g = y.J_p_g + h * k.J_p_g;
  out.J_p_a = y.J_p_a + h * k.J_p_a;
  return out;
}

// Gyro and accel of the Lagrange polynomial through the nodes, at `t_offset_s` after `origin_s`.
// Times are taken relative to the origin so large (Unix) timestamps keep their resolution.
void Interpolate(const std::array<core::ImuSample, 4>& nodes, int num_nodes, double origin_s,
                 double t_offset_s, Vector3d* gyro, Vector3d* accel) {
  gyro->setZero();
  accel->setZero();
  for (int j = 0; j < num_nodes; ++j) {
    const double tau_j = nodes[j].timestamp_s - origin_s;
    double basis = 1.0;
    for (int m = 0; m < num_nodes; ++m) {
      if (m == j) continue;
      const double tau_m = nodes[m].timestamp_s - origin_s;
      basis *= (t_offset_s - tau_m) / (tau_j - tau_m);
    }
    *gyro += basis * nodes[j].gyro_rad_s;
    *accel += basis * nodes[j].accel_m_s2;
  }
}

bool StrictlyIncreasing(const std::array<core::ImuSample, 4>& nodes, int num_nodes) {
  for (int j = 1; j < num_nodes; ++j) {
    if (!(nodes[j].timestamp_s > nodes[j - 1].timestamp_s)) return false;
  }
  return true;
}

}  // namespace

ImuPreintegration::ImuPreintegration(const Vector3d& gyro_bias_rad_s,
                                     const Vector3d& accel_bias_m_s2, const core::ImuNoise& noise)
    : gyro_bias_(gyro_bias_rad_s), accel_bias_(accel_bias_m_s2), noise_(noise) {
  Reset();
}

void ImuPreintegration::Reset() {
  dt_s_ = 0.0;
  delta_R_ = Quaterniond::Identity();
  delta_v_.setZero();
  delta_p_.setZero();
  covariance_.setZero();
  d_R_d_bg_.setZero();
  d_v_d_bg_.setZero();
  d_v_d_ba_.setZero();
  d_p_d_bg_.setZero();
  d_p_d_ba_.setZero();
}

void ImuPreintegration::Integrate(const core::ImuSample& a, const core::ImuSample& b) {
  Segment segment;
  segment.nodes = {a, b, core::ImuSample(), core::ImuSample()};
  segment.num_nodes = 2;
  segment.begin_s = a.timestamp_s;
  segment.end_s = b.timestamp_s;
  assert(StrictlyIncreasing(segment.nodes, 2) && "ImuPreintegration: b must follow a");
  if (!StrictlyIncreasing(segment.nodes, 2)) return;
  segments_.push_back(segment);
  Propagate(segment);
}

void ImuPreintegration::Integrate(const core::ImuSample& before, const core::ImuSample& a,
                                  const core::ImuSample& b, const core::ImuSample& after) {
  Segment segment;
  segment.nodes = {before, a, b, after};
  segment.num_nodes = 4;
  segment.begin_s = a.timestamp_s;
  segment.end_s = b.timestamp_s;
  assert(StrictlyIncreasing(segment.nodes, 4) && "ImuPreintegration: timestamps must increase");
  if (!StrictlyIncreasing(segment.nodes, 4)) return;
  segments_.push_back(segment);
  Propagate(segment);
}

Status ImuPreintegration::IntegrateBetween(const std::vector<core::ImuSample>& samples, double t0_s,
                                           double t1_s) {
  if (!std::isfinite(t0_s) || !std::isfinite(t1_s) || !(t0_s < t1_s)) {
    return InvalidArgumentError("IntegrateBetween: need finite t0 < t1, got [" +
                                std::to_string(t0_s) + ", " + std::to_string(t1_s) + "]");
  }
  for (size_t k = 0; k < samples.size(); ++k) {
    const double t = samples[k].timestamp_s;
    if (!std::isfinite(t) || (k > 0 && !(t > samples[k - 1].timestamp_s))) {
      return InvalidArgumentError(
          "IntegrateBetween: sample timestamps must be finite and "
          "strictly increasing (index " +
          std::to_string(k) + ")");
    }
  }
  if (samples.size() < 2 || samples.front().timestamp_s > t0_s ||
      samples.back().timestamp_s < t1_s) {
    return OutOfRangeError("IntegrateBetween: samples do not cover [" + std::to_string(t0_s) +
                           ", " + std::to_string(t1_s) + "]" +
                           (samples.empty()
                                ? std::string(" (no samples)")
                                : " (they span [" + std::to_string(samples.front().timestamp_s) +
                                      ", " + std::to_string(samples.back().timestamp_s) + "])"));
  }
  // The interval holding t0: the last sample at or before it starts it.
  const auto after_t0 =
      std::upper_bound(samples.begin(), samples.end(), t0_s,
                       [](double t, const core::ImuSample& s) { return t < s.timestamp_s; });
  size_t k = static_cast<size_t>(after_t0 - samples.begin()) - 1;
  for (; k + 1 < samples.size() && samples[k].timestamp_s < t1_s; ++k) {
    Segment segment;
    segment.begin_s = std::max(t0_s, samples[k].timestamp_s);
    segment.end_s = std::min(t1_s, samples[k + 1].timestamp_s);
    if (!(segment.end_s > segment.begin_s)) continue;
    const double interval_s = samples[k + 1].timestamp_s - samples[k].timestamp_s;
    int n = 0;
    if (k >= 1 && samples[k].timestamp_s - samples[k - 1].timestamp_s <= 2.0 * interval_s) {
      segment.nodes[n++] = samples[k - 1];
    }
    segment.nodes[n++] = samples[k];
    segment.nodes[n++] = samples[k + 1];
    if (k + 2 < samples.size() &&
        samples[k + 2].timestamp_s - samples[k + 1].timestamp_s <= 2.0 * interval_s) {
      segment.nodes[n++] = samples[k + 2];
    }
    segment.num_nodes = n;
    segments_.push_back(segment);
    Propagate(segment);
  }
  return Status::Ok();
}

void ImuPreintegration::Reintegrate(const Vector3d& gyro_bias_rad_s,
                                    const Vector3d& accel_bias_m_s2) {
  gyro_bias_ = gyro_bias_rad_s;
  accel_bias_ = accel_bias_m_s2;
  Reset();
  for (const Segment& segment : segments_) Propagate(segment);
}

bool ImuPreintegration::IsFarFromLinearisation(const Vector3d& gyro_bias_rad_s,
                                               const Vector3d& accel_bias_m_s2,
                                               double max_gyro_change_rad_s,
                                               double max_accel_change_m_s2) const {
  return (gyro_bias_rad_s - gyro_bias_).lpNorm<Eigen::Infinity>() > max_gyro_change_rad_s ||
         (accel_bias_m_s2 - accel_bias_).lpNorm<Eigen::Infinity>() > max_accel_change_m_s2;
}

void ImuPreintegration::Propagate(const Segment& segment) {
  const double h = segment.end_s - segment.begin_s;
  // Bias-corrected signal at the RK4 nodes: start, middle and end of the step.
  Vector3d omega[3];
  Vector3d accel[3];
  for (int i = 0; i < 3; ++i) {
    Interpolate(segment.nodes, segment.num_nodes, segment.begin_s, 0.5 * h * i, &omega[i],
                &accel[i]);
    omega[i] -= gyro_bias_;
    accel[i] -= accel_bias_;
  }

  Increment y;
  y.q = Eigen::Vector4d(delta_R_.w(), delta_R_.x(), delta_R_.y(), delta_R_.z());
  y.v = delta_v_;
  y.p = delta_p_;
  y.J_R_g = d_R_d_bg_;
  y.J_v_g = d_v_d_bg_;
  y.J_v_a = d_v_d_ba_;
  y.J_p_g = d_p_d_bg_;
  y.J_p_a = d_p_d_ba_;

  const Increment k1 = Rate(y, omega[0], accel[0]);
  const Increment k2 = Rate(Advance(y, 0.5 * h, k1), omega[1], accel[1]);
  const Increment k3 = Rate(Advance(y, 0.5 * h, k2), omega[1], accel[1]);
  const Increment k4 = Rate(Advance(y, h, k3), omega[2], accel[2]);
  Increment next = Advance(y, h / 6.0, k1);
  next = Advance(next, h / 3.0, k2);
  next = Advance(next, h / 3.0, k3);
  next = Advance(next, h / 6.0, k4);

  // Covariance: first-order discrete propagation (paper eq. 63) with the step's mid-point
  // rotation and specific force. Noise of density sigma over a step h has variance sigma^2 h in
  // the integrated rate; velocity and position share the accelerometer noise (exact moments of
  // integrated white noise: h, h^2 / 2, h^3 / 3).
  const Quaterniond q_begin = delta_R_;
  const Quaterniond q_end = ToQuaternion(next.q);
  const Vector3d phi_step = core::LogSO3(q_begin.conjugate() * q_end);
  const Matrix3d R_mid = (q_begin * core::ExpSO3(0.5 * phi_step)).toRotationMatrix();
  const Matrix3d R_mid_a = R_mid * core::Skew(accel[1]);
  Matrix9d F = Matrix9d::Identity();
  F.block<3, 3>(0, 0) = (q_end.conjugate() * q_begin).toRotationMatrix();
  F.block<3, 3>(3, 0) = -R_mid_a * h;
  F.block<3, 3>(6, 0) = -0.5 * R_mid_a * h * h;
  F.block<3, 3>(6, 3) = Matrix3d::Identity() * h;
  const Matrix3d Jr = core::RightJacobianSO3(phi_step);
  const double gyro_var = noise_.gyro_noise_density * noise_.gyro_noise_density;
  const double accel_var = noise_.accel_noise_density * noise_.accel_noise_density;
  Matrix9d Q = Matrix9d::Zero();
  Q.block<3, 3>(0, 0) = gyro_var * h * Jr * Jr.transpose();
  Q.block<3, 3>(3, 3) = accel_var * h * Matrix3d::Identity();
  Q.block<3, 3>(3, 6) = accel_var * h * h / 2.0 * Matrix3d::Identity();
  Q.block<3, 3>(6, 3) = Q.block<3, 3>(3, 6);
  Q.block<3, 3>(6, 6) = accel_var * h * h * h / 3.0 * Matrix3d::Identity();
  covariance_ = F * covariance_ * F.transpose() + Q;
  covariance_ = 0.5 * (covariance_ + covariance_.transpose()).eval();

  dt_s_ += h;
  delta_R_ = q_end;
  delta_v_ = next.v;
  delta_p_ = next.p;
  d_R_d_bg_ = next.J_R_g;
  d_v_d_bg_ = next.J_v_g;
  d_v_d_ba_ = next.J_v_a;
  d_p_d_bg_ = next.J_p_g;
  d_p_d_ba_ = next.J_p_a;
}

Quaterniond ImuPreintegration::CorrectedDeltaR(const Vector3d& gyro_bias_rad_s) const {
  return (delta_R_ * core::ExpSO3(d_R_d_bg_ * (gyro_bias_rad_s - gyro_bias_))).normalized();
}

Vector3d ImuPreintegration::CorrectedDeltaV(const Vector3d& gyro_bias_rad_s,
                                            const Vector3d& accel_bias_m_s2) const {
  return delta_v_ + d_v_d_bg_ * (gyro_bias_rad_s - gyro_bias_) +
         d_v_d_ba_ * (accel_bias_m_s2 - accel_bias_);
}

Vector3d ImuPreintegration::CorrectedDeltaP(const Vector3d& gyro_bias_rad_s,
                                            const Vector3d& accel_bias_m_s2) const {
  return delta_p_ + d_p_d_bg_ * (gyro_bias_rad_s - gyro_bias_) +
         d_p_d_ba_ * (accel_bias_m_s2 - accel_bias_);
}

std::pair<core::SE3, Vector3d> ImuPreintegration::Predict(const core::SE3& T_world_body_i,
                                                          const Vector3d& v_world_i,
                                                          const Vector3d& gravity_world) const {
  return Predict(T_world_body_i, v_world_i, gravity_world, gyro_bias_, accel_bias_);
}

std::pair<core::SE3, Vector3d> ImuPreintegration::Predict(const core::SE3& T_world_body_i,
                                                          const Vector3d& v_world_i,
                                                          const Vector3d& gravity_world,
                                                          const Vector3d& gyro_bias_rad_s,
                                                          const Vector3d& accel_bias_m_s2) const {
  const Quaterniond& q_i = T_world_body_i.rotation();
  const Vector3d& p_i = T_world_body_i.translation();
  const Quaterniond q_j = q_i * CorrectedDeltaR(gyro_bias_rad_s);
  const Vector3d v_j =
      v_world_i + gravity_world * dt_s_ + q_i * CorrectedDeltaV(gyro_bias_rad_s, accel_bias_m_s2);
  const Vector3d p_j = p_i + v_world_i * dt_s_ + 0.5 * gravity_world * dt_s_ * dt_s_ +
                       q_i * CorrectedDeltaP(gyro_bias_rad_s, accel_bias_m_s2);
  return {core::SE3(q_j, p_j), v_j};
}

}  // namespace exo::pipeline
