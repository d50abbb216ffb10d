#include "eval/yaw_alignment.h"

#include <cmath>
#include <string>

namespace exo::eval {

Eigen::Vector3d YawTransform::operator*(const Eigen::Vector3d& p_b) const {
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  return {c * p_b.x() - s * p_b.y() + translation_m.x(),
          s * p_b.x() + c * p_b.y() + translation_m.y(), p_b.z() + translation_m.z()};
}

Eigen::Vector2d YawTransform::ApplyXy(const Eigen::Vector2d& p_b) const {
  return (*this * Eigen::Vector3d(p_b.x(), p_b.y(), 0.0)).head<2>();
}

YawTransform YawTransform::Inverse() const {
  YawTransform inverse;
  inverse.yaw_rad = -yaw_rad;
  inverse.translation_m = -(inverse * translation_m);  // -Rz(-yaw) t.
  return inverse;
}

StatusOr<YawAlignment> AlignYawTranslation(const std::vector<Eigen::Vector3d>& source,
                                           const std::vector<Eigen::Vector3d>& target) {
  if (source.size() != target.size()) {
    return InvalidArgumentError("yaw alignment: " + std::to_string(source.size()) +
                                " source points but " + std::to_string(target.size()) +
                                " target points");
  }
  if (source.size() < 2) {
    return InvalidArgumentError("yaw alignment needs at least 2 point pairs, got " +
                                std::to_string(source.size()));
  }
  const double n = static_cast<double>(source.size());
  Eigen::Vector3d mean_s = Eigen::Vector3d::Zero(), mean_d = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < source.size(); ++k) {
    mean_s += source[k] / n;
    mean_d += target[k] / n;
  }
  double dot = 0, cross = 0, spread = 0;
  for (size_t k = 0; k < source.size(); ++k) {
    const Eigen::Vector2d s = (source[k] - mean_s).head<2>(), d = (target[k] - mean_d).head<2>();
    dot += s.dot(d);
    cross += s.x() * d.y() - s.y() * d.x();
    spread = std::max(spread, s.norm());
  }
  if (spread < 0.01) {
    return InvalidArgumentError(
        "yaw alignment: the source positions span less than 1 cm horizontally, so the yaw is "
        "undetermined");
  }
  YawAlignment result;
  result.pairs = source.size();
  result.T_target_source.yaw_rad = std::atan2(cross, dot);
  result.T_target_source.translation_m =
      mean_d - (result.T_target_source * mean_s);  // translation is still zero here.
  double sum_sq = 0;
  for (size_t k = 0; k < source.size(); ++k) {
    sum_sq += (result.T_target_source * source[k] - target[k]).squaredNorm();
  }
  result.rmse_m = std::sqrt(sum_sq / n);
  return result;
}

}  // namespace exo::eval
