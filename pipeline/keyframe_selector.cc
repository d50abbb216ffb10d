#include "pipeline/keyframe_selector.h"

#include <cmath>
#include <string>

namespace exo::pipeline {

Status KeyframeSelectorOptions::Validate() const {
  if (!std::isfinite(min_distance_m) || min_distance_m <= 0.0) {
    return InvalidArgumentError("keyframe min_distance_m must be > 0, got " +
                                std::to_string(min_distance_m));
  }
  if (!std::isfinite(min_angle_rad) || min_angle_rad <= 0.0) {
    return InvalidArgumentError("keyframe min_angle_rad must be > 0, got " +
                                std::to_string(min_angle_rad));
  }
  if (up_world && !(std::abs(up_world->norm() - 1.0) < 1e-6)) {
    return InvalidArgumentError("keyframe up_world must be a unit vector");
  }
  return Status::Ok();
}

double HeadingChange(const Eigen::Quaterniond& q_world_a, const Eigen::Quaterniond& q_world_b,
                     const Eigen::Vector3d& up_world) {
  const Eigen::Quaterniond q = q_world_b * q_world_a.conjugate();
  // Twist about u: the quaternion (w, (v . u) u) normalised; its angle is 2 atan2(v . u, w).
  double angle = 2.0 * std::atan2(q.vec().dot(up_world), q.w());
  if (angle > M_PI) angle -= 2.0 * M_PI;
  if (angle <= -M_PI) angle += 2.0 * M_PI;
  return angle;
}

bool KeyframeSelector::Consider(const core::SE3& T_world_body) {
  if (last_keyframe_) {
    const core::SE3 T_last_current = last_keyframe_->Inverse() * T_world_body;
    const bool moved = T_last_current.translation().norm() >= options_.min_distance_m;
    const double angle = options_.up_world
                             ? std::abs(HeadingChange(last_keyframe_->rotation(),
                                                      T_world_body.rotation(), *options_.up_world))
                             : core::RotationAngle(T_last_current.rotation());
    const bool turned = angle >= options_.min_angle_rad;
    if (!moved && !turned) return false;
  }
  last_keyframe_ = T_world_body;
  return true;
}

std::vector<size_t> SelectKeyframes(const std::vector<core::SE3>& poses,
                                    const KeyframeSelectorOptions& options) {
  KeyframeSelector selector(options);
  std::vector<size_t> indices;
  for (size_t i = 0; i < poses.size(); ++i) {
    if (selector.Consider(poses[i])) indices.push_back(i);
  }
  return indices;
}

}  // namespace exo::pipeline
