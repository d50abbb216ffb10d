#include "pipeline/odometry/internal/observation_cost.h"

#include <ceres/cost_function.h>

#include <Eigen/Geometry>
#include <cmath>

namespace exo::pipeline::internal {
namespace {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

class ObservationCost final : public ceres::CostFunction {
 public:
  ObservationCost(const Eigen::Vector3d& bearing, double depth_m, const core::SE3& T_camera_body,
                  double bearing_weight, double depth_weight)
      : basis_t_(TangentBasis(bearing).transpose()),
        R_cb_(T_camera_body.rotation().toRotationMatrix()),
        t_cb_(T_camera_body.translation()),
        depth_m_(depth_m),
        bearing_weight_(bearing_weight),
        depth_weight_(depth_weight) {
    set_num_residuals(std::isfinite(depth_m) ? 3 : 2);
    mutable_parameter_block_sizes()->assign({7, 3});
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* pose = parameters[0];
    const Eigen::Map<const Eigen::Vector3d> t(pose);
    const Eigen::Vector3d u(pose[3], pose[4], pose[5]);  // The quaternion's vector part.
    const double w = pose[6];
    const Eigen::Map<const Eigen::Vector3d> X(parameters[1]);
    // p_body = R^T (X - t) with R^T v = v - 2w (u x v) + 2 u x (u x v), the polynomial Eigen
    // evaluates for q.conjugate() * v; M is its matrix.
    const Eigen::Vector3d v = X - t;
    const Eigen::Matrix3d U = Skew(u);
    const Eigen::Matrix3d M = Eigen::Matrix3d::Identity() - 2 * w * U + 2 * U * U;
    const Eigen::Vector3d p_body = M * v;
    const Eigen::Vector3d p_cam = R_cb_ * p_body + t_cb_;
    const double norm = p_cam.norm();
    if (norm < 1e-9) return false;
    const Eigen::Vector3d e = p_cam / norm;
    const bool with_depth = num_residuals() == 3;
    residuals[0] = bearing_weight_ * basis_t_.row(0).dot(e);
    residuals[1] = bearing_weight_ * basis_t_.row(1).dot(e);
    if (with_depth) residuals[2] = depth_weight_ * (p_cam.z() - depth_m_);
    if (jacobians == nullptr || (jacobians[0] == nullptr && jacobians[1] == nullptr)) return true;

    // d residual / d p_body, one row per residual.
    Eigen::Matrix<double, 3, 3> J_cam = Eigen::Matrix3d::Zero();
    J_cam.topRows<2>() =
        bearing_weight_ / norm * basis_t_ * (Eigen::Matrix3d::Identity() - e * e.transpose());
    if (with_depth) J_cam(2, 2) = depth_weight_;
    const Eigen::Matrix3d J_body = J_cam * R_cb_;
    const int rows = num_residuals();
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 7, Eigen::RowMajor>> J(jacobians[0], rows,
                                                                              7);
      // d p_body / d u and / d w of the polynomial above.
      const Eigen::Matrix3d dp_du =
          2 * w * Skew(v) +
          2 * (u * v.transpose() + u.dot(v) * Eigen::Matrix3d::Identity() - 2 * v * u.transpose());
      const Eigen::Vector3d dp_dw = -2 * u.cross(v);
      const Eigen::Matrix3d by_t = -J_body * M;
      const Eigen::Matrix3d by_u = J_body * dp_du;
      const Eigen::Vector3d by_w = J_body * dp_dw;
      J.leftCols<3>() = by_t.topRows(rows);
      J.middleCols<3>(3) = by_u.topRows(rows);
      J.col(6) = by_w.head(rows);
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>> J(jacobians[1], rows,
                                                                              3);
      J = (J_body * M).topRows(rows);
    }
    return true;
  }

 private:
  Eigen::Matrix<double, 2, 3> basis_t_;
  Eigen::Matrix3d R_cb_;
  Eigen::Vector3d t_cb_;
  double depth_m_;
  double bearing_weight_;
  double depth_weight_;
};

}  // namespace

Eigen::Matrix<double, 3, 2> TangentBasis(const Eigen::Vector3d& m) {
  const Eigen::Vector3d a =
      std::abs(m.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  Eigen::Matrix<double, 3, 2> basis;
  basis.col(0) = m.cross(a).normalized();
  basis.col(1) = m.cross(basis.col(0)).normalized();
  return basis;
}

ceres::CostFunction* NewObservationCost(const Eigen::Vector3d& bearing, double depth_m,
                                        const core::SE3& T_camera_body, double bearing_weight,
                                        double depth_weight) {
  return new ObservationCost(bearing, depth_m, T_camera_body, bearing_weight, depth_weight);
}

}  // namespace exo::pipeline::internal
