// Rigid-body transforms over Eigen, following DESIGN.md's frame convention:
// `T_a_b` maps a point in frame b to frame a: p_a = T_a_b * p_b. World frames are gravity-aligned,
// z up. Rotations use unit quaternions; tangent vectors are ordered [rho (translation); phi
// (rotation)] for SE3 and phi for SO3, with the exponential map of Barfoot/Sola.
#ifndef EXO_CORE_SE3_H_
#define EXO_CORE_SE3_H_

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace exo::core {

using Vector6d = Eigen::Matrix<double, 6, 1>;

// [v]x: the skew-symmetric matrix with Skew(a) * b == a.cross(b).
Eigen::Matrix3d Skew(const Eigen::Vector3d& v);

// SO3 exponential / logarithm. ExpSO3(phi) rotates by |phi| radians about phi/|phi|.
// LogSO3 returns the angle-axis vector with angle in [0, pi]. Both are exact near zero.
Eigen::Quaterniond ExpSO3(const Eigen::Vector3d& phi);
Eigen::Vector3d LogSO3(const Eigen::Quaterniond& q);

// Right Jacobian of SO3: ExpSO3(phi + dphi) ~= ExpSO3(phi) * ExpSO3(RightJacobianSO3(phi) * dphi).
Eigen::Matrix3d RightJacobianSO3(const Eigen::Vector3d& phi);

// Rotation angle of q in radians, in [0, pi].
double RotationAngle(const Eigen::Quaterniond& q);

class SE3 {
 public:
  SE3() : rotation_(Eigen::Quaterniond::Identity()), translation_(Eigen::Vector3d::Zero()) {}
  // The quaternion is normalised; a zero quaternion is a programmer error.
  SE3(const Eigen::Quaterniond& rotation, const Eigen::Vector3d& translation);
  // From a 3x3 rotation matrix (re-orthonormalised through the quaternion) and translation.
  SE3(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation);

  static SE3 Identity() { return SE3(); }
  // From a 4x4 homogeneous matrix; the bottom row is ignored.
  static SE3 FromMatrix(const Eigen::Matrix4d& T);
  static SE3 Exp(const Vector6d& xi);  // xi = [rho; phi].

  const Eigen::Quaterniond& rotation() const { return rotation_; }
  const Eigen::Vector3d& translation() const { return translation_; }
  Eigen::Matrix3d RotationMatrix() const { return rotation_.toRotationMatrix(); }
  Eigen::Matrix4d Matrix() const;
  Vector6d Log() const;

  SE3 Inverse() const;
  SE3 operator*(const SE3& other) const;
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const;

  // Interpolation on the manifold: alpha = 0 gives a, 1 gives b; rotation by slerp, translation
  // linearly (the convention of TUM-style trajectory interpolation).
  static SE3 Interpolate(const SE3& a, const SE3& b, double alpha);

  bool IsApprox(const SE3& other, double tol = 1e-9) const;

 private:
  Eigen::Quaterniond rotation_;
  Eigen::Vector3d translation_;
};

// True when the translation and the rotation's coefficients are all finite (an SE3 keeps its
// quaternion normalised, so finite coefficients are a valid rotation).
bool IsFinite(const SE3& T);

}  // namespace exo::core

#endif  // EXO_CORE_SE3_H_
