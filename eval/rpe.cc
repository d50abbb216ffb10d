#include "eval/rpe.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "eval/association.h"

namespace exo::eval {
namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

std::string Format(const char* format, double a, double b = 0.0, double c = 0.0) {
  char buffer[256];
  std::snprintf(buffer, sizeof(buffer), format, a, b, c);
  return buffer;
}

RpeStats Summarise(std::vector<double> values) {
  RpeStats stats;
  if (values.empty()) return stats;
  double sum = 0.0, sum_sq = 0.0;
  for (double v : values) {
    sum += v;
    sum_sq += v * v;
    stats.max = std::max(stats.max, v);
  }
  const auto n = static_cast<double>(values.size());
  stats.rmse = std::sqrt(sum_sq / n);
  stats.mean = sum / n;
  std::sort(values.begin(), values.end());
  const size_t half = values.size() / 2;
  stats.median = values.size() % 2 == 1 ? values[half] : 0.5 * (values[half - 1] + values[half]);
  return stats;
}

// E_ij = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j), with the estimated relative translation scaled.
RpePair EvaluatePair(const std::vector<AssociatedPose>& poses, size_t i, size_t j, double scale) {
  const core::SE3 Q_ij = poses[i].T_world_gt.Inverse() * poses[j].T_world_gt;
  const core::SE3 P_ij_unscaled = poses[i].T_world_est.Inverse() * poses[j].T_world_est;
  const core::SE3 P_ij(P_ij_unscaled.rotation(), scale * P_ij_unscaled.translation());
  const core::SE3 E = Q_ij.Inverse() * P_ij;
  RpePair pair;
  pair.i = i;
  pair.j = j;
  pair.t_i_s = poses[i].timestamp_s;
  pair.t_j_s = poses[j].timestamp_s;
  pair.translation_error_m = E.translation().norm();
  pair.rotation_error_deg = core::RotationAngle(E.rotation()) * kDegPerRad;
  return pair;
}

StatusOr<std::vector<AssociatedPose>> Associate(const core::Trajectory& groundtruth,
                                                const core::Trajectory& estimate,
                                                const RpeOptions& options) {
  std::vector<AssociatedPose> poses =
      AssociateByTimestamp(groundtruth, estimate, options.max_time_difference_s);
  if (poses.size() < 2) {
    return InvalidArgumentError("RPE needs at least 2 poses associated by timestamp, got " +
                                std::to_string(poses.size()) + " within " +
                                Format("%g", options.max_time_difference_s) + " s (" +
                                DescribeTimeRanges(groundtruth, estimate) + ")");
  }
  return poses;
}

// Cumulative ground-truth path length at each associated pose.
std::vector<double> GroundTruthDistances(const std::vector<AssociatedPose>& poses) {
  std::vector<double> s(poses.size(), 0.0);
  for (size_t k = 1; k < poses.size(); ++k) {
    s[k] = s[k - 1] +
           (poses[k].T_world_gt.translation() - poses[k - 1].T_world_gt.translation()).norm();
  }
  return s;
}

// Index j > i of the value in the non-decreasing `values` nearest to `target`; the earliest such
// index on a tie. Requires i + 1 < values.size().
size_t NearestAfter(const std::vector<double>& values, size_t i, double target) {
  const auto first = values.begin() + static_cast<std::ptrdiff_t>(i + 1);
  const auto upper = std::lower_bound(first, values.end(), target);
  if (upper == first) return i + 1;
  // The earliest index holding the value just below the target (values may repeat).
  const auto lower = std::lower_bound(first, upper, *(upper - 1));
  if (upper == values.end() || target - *lower <= *upper - target) {
    return static_cast<size_t>(lower - values.begin());
  }
  return static_cast<size_t>(upper - values.begin());
}

RpeResult Finish(RpeMode mode, double delta, size_t associated, std::vector<RpePair> pairs) {
  RpeResult result;
  result.mode = mode;
  result.delta = delta;
  result.associated = associated;
  std::vector<double> translation, rotation;
  translation.reserve(pairs.size());
  rotation.reserve(pairs.size());
  for (const RpePair& pair : pairs) {
    translation.push_back(pair.translation_error_m);
    rotation.push_back(pair.rotation_error_deg);
  }
  result.translation_m = Summarise(std::move(translation));
  result.rotation_deg = Summarise(std::move(rotation));
  if (mode == RpeMode::kDistance) {
    result.translation_rmse_percent = 100.0 * result.translation_m.rmse / delta;
    result.translation_mean_percent = 100.0 * result.translation_m.mean / delta;
    result.rotation_mean_deg_per_m = result.rotation_deg.mean / delta;
  }
  result.pairs = std::move(pairs);
  return result;
}

Status ValidateDelta(double delta, const char* what) {
  if (!std::isfinite(delta) || !(delta > 0.0)) {
    return InvalidArgumentError(std::string("RPE: ") + what + " must be positive and finite, got " +
                                Format("%g", delta));
  }
  return Status::Ok();
}

}  // namespace

Status RpeOptions::Validate() const {
  if (!std::isfinite(max_time_difference_s) || max_time_difference_s < 0.0) {
    return InvalidArgumentError("RpeOptions.max_time_difference_s must be >= 0, got " +
                                Format("%g", max_time_difference_s));
  }
  if (!std::isfinite(estimate_scale) || !(estimate_scale > 0.0)) {
    return InvalidArgumentError("RpeOptions.estimate_scale must be > 0, got " +
                                Format("%g", estimate_scale));
  }
  if (!std::isfinite(time_tolerance_s) || time_tolerance_s < 0.0) {
    return InvalidArgumentError("RpeOptions.time_tolerance_s must be >= 0 (0 = automatic), got " +
                                Format("%g", time_tolerance_s));
  }
  if (!std::isfinite(max_distance_difference) || !(max_distance_difference > 0.0)) {
    return InvalidArgumentError("RpeOptions.max_distance_difference must be > 0, got " +
                                Format("%g", max_distance_difference));
  }
  if (start_stride < 1) {
    return InvalidArgumentError("RpeOptions.start_stride must be >= 1, got " +
                                std::to_string(start_stride));
  }
  return Status::Ok();
}

StatusOr<RpeResult> ComputeRpeAtTimeDelta(const core::Trajectory& groundtruth,
                                          const core::Trajectory& estimate, double delta_s,
                                          const RpeOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_RETURN_IF_ERROR(ValidateDelta(delta_s, "time delta"));
  EXO_ASSIGN_OR_RETURN(const std::vector<AssociatedPose> poses,
                       Associate(groundtruth, estimate, options));

  std::vector<double> t(poses.size());
  for (size_t k = 0; k < poses.size(); ++k) t[k] = poses[k].timestamp_s;
  double tolerance_s = options.time_tolerance_s;
  if (tolerance_s == 0.0) {
    std::vector<double> spacing(t.size() - 1);
    for (size_t k = 1; k < t.size(); ++k) spacing[k - 1] = t[k] - t[k - 1];
    tolerance_s = 0.5 * Summarise(std::move(spacing)).median;
  }

  std::vector<RpePair> pairs;
  const auto stride = static_cast<size_t>(options.start_stride);
  for (size_t i = 0; i + 1 < poses.size(); i += stride) {
    const double target = t[i] + delta_s;
    const size_t j = NearestAfter(t, i, target);
    if (std::abs(t[j] - target) > tolerance_s) continue;
    pairs.push_back(EvaluatePair(poses, i, j, options.estimate_scale));
  }
  if (pairs.empty()) {
    return InvalidArgumentError(Format("RPE at %g s: no pose pair %g s apart (within %g s): ",
                                       delta_s, delta_s, tolerance_s) +
                                Format("the %g associated poses span %.3f s",
                                       static_cast<double>(poses.size()), t.back() - t.front()));
  }
  const std::vector<double> s = GroundTruthDistances(poses);
  for (RpePair& pair : pairs) pair.gt_distance_m = s[pair.j] - s[pair.i];
  return Finish(RpeMode::kTime, delta_s, poses.size(), std::move(pairs));
}

StatusOr<RpeResult> ComputeRpeAtDistance(const core::Trajectory& groundtruth,
                                         const core::Trajectory& estimate, double distance_m,
                                         const RpeOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_RETURN_IF_ERROR(ValidateDelta(distance_m, "distance"));
  EXO_ASSIGN_OR_RETURN(const std::vector<AssociatedPose> poses,
                       Associate(groundtruth, estimate, options));

  const std::vector<double> s = GroundTruthDistances(poses);
  const double max_difference_m = options.max_distance_difference * distance_m;
  std::vector<RpePair> pairs;
  const auto stride = static_cast<size_t>(options.start_stride);
  for (size_t i = 0; i + 1 < poses.size(); i += stride) {
    const double target = s[i] + distance_m;
    const size_t j = NearestAfter(s, i, target);
    if (std::abs(s[j] - target) > max_difference_m) continue;
    RpePair pair = EvaluatePair(poses, i, j, options.estimate_scale);
    pair.gt_distance_m = s[j] - s[i];
    pairs.push_back(pair);
  }
  if (pairs.empty()) {
    const std::string what = Format("RPE at %g m: ", distance_m);
    if (s.back() < distance_m - max_difference_m) {
      return InvalidArgumentError(
          what + Format("the associated ground-truth path is only %.3f m long (%g poses)", s.back(),
                        static_cast<double>(poses.size())));
    }
    return InvalidArgumentError(
        what + Format("no pose pair %g m (+- %g m) apart along the %.3f m ground-truth path; "
                      "are its samples too sparse?",
                      distance_m, max_difference_m, s.back()));
  }
  return Finish(RpeMode::kDistance, distance_m, poses.size(), std::move(pairs));
}

double PathLength(const core::Trajectory& trajectory) {
  double length = 0.0;
  for (size_t k = 1; k < trajectory.size(); ++k) {
    length +=
        (trajectory[k].T_world_body.translation() - trajectory[k - 1].T_world_body.translation())
            .norm();
  }
  return length;
}

}  // namespace exo::eval
