// Alignment of two gravity-aligned world frames (an odometry map frame and the simulator's world):
// they differ by a rotation about z (yaw) and a translation, 4 degrees of freedom. Visual-inertial
// odometry observes roll and pitch through gravity, so a full SE3 alignment would only fit noise.
#ifndef EXO_EVAL_YAW_ALIGNMENT_H_
#define EXO_EVAL_YAW_ALIGNMENT_H_

#include <vector>

#include <Eigen/Core>

#include "core/status.h"

namespace exo::eval {

// p_a = Rz(yaw) * p_b + translation: maps frame b to frame a ("T_a_b").
struct YawTransform {
  double yaw_rad = 0.0;
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& p_b) const;
  // The x-y part only (z and the z translation dropped), for 2D label lookups.
  Eigen::Vector2d ApplyXy(const Eigen::Vector2d& p_b) const;
  YawTransform Inverse() const;
};

struct YawAlignment {
  YawTransform T_target_source;
  double rmse_m = 0.0;  // Of |T * source_k - target_k| after alignment.
  size_t pairs = 0;
};

// Least-squares yaw + xyz translation minimising sum |Rz(yaw) s_k + t - d_k|^2 over paired points
// (closed form: the yaw of the 2D Procrustes problem on the centred x-y coordinates, then
// t = mean(d) - Rz mean(s)). InvalidArgument when the sizes differ, fewer than 2 pairs are given,
// or the source's x-y positions are all (nearly, < 1 cm) the same, which leaves yaw undetermined.
StatusOr<YawAlignment> AlignYawTranslation(const std::vector<Eigen::Vector3d>& source,
                                           const std::vector<Eigen::Vector3d>& target);

}  // namespace exo::eval

#endif  // EXO_EVAL_YAW_ALIGNMENT_H_
