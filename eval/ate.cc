#include "eval/ate.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <vector>

#include "eval/association.h"

namespace exo::eval {

StatusOr<AteResult> ComputeAte(const core::Trajectory& groundtruth,
                               const core::Trajectory& estimate, const AteOptions& options) {
  const std::vector<AssociatedPose> associated =
      AssociateByTimestamp(groundtruth, estimate, options.max_time_difference_s);
  if (associated.size() < 3) {
    return InvalidArgumentError("ATE needs at least 3 associated poses, got " +
                                std::to_string(associated.size()) + " within " +
                                std::to_string(options.max_time_difference_s) + " s (" +
                                DescribeTimeRanges(groundtruth, estimate) + ")");
  }
  const auto n = static_cast<Eigen::Index>(associated.size());
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    src.col(i) = associated[static_cast<size_t>(i)].T_world_est.translation();
    dst.col(i) = associated[static_cast<size_t>(i)].T_world_gt.translation();
  }
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, options.estimate_scale);
  AteResult result;
  result.matched = associated.size();
  const Eigen::Matrix3d sR = T.topLeftCorner<3, 3>();
  result.scale = std::cbrt(sR.determinant());
  result.T_gt_est = core::SE3(Eigen::Matrix3d(sR / result.scale), T.topRightCorner<3, 1>());
  double sum_sq = 0.0, sum = 0.0;
  std::vector<double> errors(associated.size());
  for (Eigen::Index i = 0; i < n; ++i) {
    const double error = (sR * src.col(i) + T.topRightCorner<3, 1>() - dst.col(i)).norm();
    sum_sq += error * error;
    sum += error;
    result.max_m = std::max(result.max_m, error);
    errors[static_cast<size_t>(i)] = error;
  }
  std::sort(errors.begin(), errors.end());
  const size_t half = errors.size() / 2;
  result.median_m = errors.size() % 2 == 1 ? errors[half] : 0.5 * (errors[half - 1] + errors[half]);
  result.rmse_m = std::sqrt(sum_sq / static_cast<double>(n));
  result.mean_m = sum / static_cast<double>(n);
  return result;
}

}  // namespace exo::eval
