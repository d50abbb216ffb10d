#include "core/se3.h"

#include <cassert>
#include <cmath>

namespace exo::core {
namespace {

// Below this angle the closed forms lose digits to cancellation; their Taylor series (to the
// theta^4 term, remainder < 1e-17 here) are used instead.
constexpr double kSmallAngle = 1e-2;

// Coefficients of the SO3 left Jacobian V = I + a [phi]x + b [phi]x^2, which is also the SE3
// exponential's translation matrix: a = (1 - cos t) / t^2, b = (t - sin t) / t^3.
void JacobianCoefficients(double theta, double* a, double* b) {
  const double t2 = theta * theta;
  if (theta < kSmallAngle) {
    *a = 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
    *b = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0;
  } else {
    const double s = std::sin(0.5 * theta);
    *a = 2.0 * s * s / t2;  // 1 - cos t = 2 sin^2(t/2), without cancellation.
    *b = (theta - std::sin(theta)) / (t2 * theta);
  }
}

Eigen::Matrix3d LeftJacobianSO3(const Eigen::Vector3d& phi) {
  double a = 0.0;
  double b = 0.0;
  JacobianCoefficients(phi.norm(), &a, &b);
  const Eigen::Matrix3d K = Skew(phi);
  return Eigen::Matrix3d::Identity() + a * K + b * K * K;
}

// V^-1 = I - 1/2 [phi]x + c [phi]x^2 with c = (1 - (t/2) cot(t/2)) / t^2.
Eigen::Matrix3d LeftJacobianInverseSO3(const Eigen::Vector3d& phi) {
  const double theta = phi.norm();
  const double t2 = theta * theta;
  double c = 0.0;
  if (theta < kSmallAngle) {
    c = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0;
  } else {
    const double half = 0.5 * theta;
    c = (1.0 - half * std::cos(half) / std::sin(half)) / t2;
  }
  const Eigen::Matrix3d K = Skew(phi);
  return Eigen::Matrix3d::Identity() - 0.5 * K + c * K * K;
}

}  // namespace

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(),  //
      v.z(), 0.0, -v.x(),   //
      -v.y(), v.x(), 0.0;
  return m;
}

Eigen::Quaterniond ExpSO3(const Eigen::Vector3d& phi) {
  const double theta = phi.norm();
  const double half = 0.5 * theta;
  // sin(theta/2) / theta; its series is exact to double precision below 1e-4.
  const double k = theta < 1e-4 ? 0.5 - theta * theta / 48.0 : std::sin(half) / theta;
  Eigen::Quaterniond q(std::cos(half), k * phi.x(), k * phi.y(), k * phi.z());
  return q.normalized();
}

Eigen::Vector3d LogSO3(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  // q and -q are the same rotation; w >= 0 selects the angle in [0, pi].
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double n = v.norm();
  const double w = q.w();
  if (n < 1e-8) {
    // 2 atan(n / w) / n = (2 / w) (1 - n^2 / (3 w^2) + ...); w ~ 1 here.
    return v * (2.0 / w) * (1.0 - n * n / (3.0 * w * w));
  }
  // atan2 is accurate over the whole range, including near pi where w -> 0.
  const double angle = 2.0 * std::atan2(n, w);
  return v * (angle / n);
}

Eigen::Matrix3d RightJacobianSO3(const Eigen::Vector3d& phi) {
  double a = 0.0;
  double b = 0.0;
  JacobianCoefficients(phi.norm(), &a, &b);
  const Eigen::Matrix3d K = Skew(phi);
  return Eigen::Matrix3d::Identity() - a * K + b * K * K;
}

bool IsFinite(const SE3& T) {
  return T.translation().allFinite() && T.rotation().coeffs().allFinite();
}

double RotationAngle(const Eigen::Quaterniond& q) {
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w()));
}

SE3::SE3(const Eigen::Quaterniond& rotation, const Eigen::Vector3d& translation)
    : rotation_(rotation), translation_(translation) {
  const double norm = rotation_.norm();
  assert(norm > 0.0 && "SE3: zero quaternion");
  rotation_.coeffs() /= norm;
}

SE3::SE3(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation)
    : SE3(Eigen::Quaterniond(rotation), translation) {}

SE3 SE3::FromMatrix(const Eigen::Matrix4d& T) {
  return SE3(Eigen::Matrix3d(T.topLeftCorner<3, 3>()), Eigen::Vector3d(T.topRightCorner<3, 1>()));
}

SE3 SE3::Exp(const Vector6d& xi) {
  const Eigen::Vector3d rho = xi.head<3>();
  const Eigen::Vector3d phi = xi.tail<3>();
  return SE3(ExpSO3(phi), LeftJacobianSO3(phi) * rho);
}

Eigen::Matrix4d SE3::Matrix() const {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = RotationMatrix();
  T.topRightCorner<3, 1>() = translation_;
  return T;
}

Vector6d SE3::Log() const {
  const Eigen::Vector3d phi = LogSO3(rotation_);
  Vector6d xi;
  xi.head<3>() = LeftJacobianInverseSO3(phi) * translation_;
  xi.tail<3>() = phi;
  return xi;
}

SE3 SE3::Inverse() const {
  const Eigen::Quaterniond q_inv = rotation_.conjugate();
  return SE3(q_inv, -(q_inv * translation_));
}

SE3 SE3::operator*(const SE3& other) const {
  return SE3(rotation_ * other.rotation_, rotation_ * other.translation_ + translation_);
}

Eigen::Vector3d SE3::operator*(const Eigen::Vector3d& p) const {
  return rotation_ * p + translation_;
}

SE3 SE3::Interpolate(const SE3& a, const SE3& b, double alpha) {
  // Eigen's slerp takes the shorter arc (it flips b's sign when a.dot(b) < 0).
  const Eigen::Quaterniond q = a.rotation_.slerp(alpha, b.rotation_);
  const Eigen::Vector3d t = (1.0 - alpha) * a.translation_ + alpha * b.translation_;
  return SE3(q, t);
}

bool SE3::IsApprox(const SE3& other, double tol) const {
  if ((translation_ - other.translation_).norm() > tol) return false;
  return RotationAngle(rotation_.conjugate() * other.rotation_) <= tol;
}

}  // namespace exo::core
