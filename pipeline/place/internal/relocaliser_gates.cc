#include "pipeline/place/internal/relocaliser_gates.h"

#include <cmath>

namespace exo::pipeline::place::internal {

std::string GateFailure(const RelocaliserOptions& options, const FixEvidence& evidence) {
  if (evidence.inliers < options.min_inliers) {
    return "too few PnP inliers (" + std::to_string(evidence.inliers) + " < " +
           std::to_string(options.min_inliers) + ")";
  }
  if (evidence.inliers < options.min_inlier_ratio * evidence.matches) {
    return "inlier ratio too low (" + std::to_string(evidence.inliers) + " of " +
           std::to_string(evidence.matches) + " matches)";
  }
  const double agreement =
      evidence.with_depth > 0 ? static_cast<double>(evidence.agreeing) / evidence.with_depth : -1;
  if (evidence.with_depth >= 10 && agreement < options.min_depth_agreement) {
    return "the query's depth disagrees with the fix (" + std::to_string(evidence.agreeing) +
           " of " + std::to_string(evidence.with_depth) + " inliers agree)";
  }
  return {};
}

std::string AmbiguityReason(const RelocaliserOptions& options, const AcceptedFix& best,
                            const std::vector<AcceptedFix>& others) {
  for (const AcceptedFix& other : others) {
    if (other.inliers < options.ambiguity_inlier_ratio * best.inliers) continue;
    const core::SE3 d = best.T_world_camera.Inverse() * other.T_world_camera;
    const double angle_deg = core::RotationAngle(d.rotation()) * 180.0 / M_PI;
    if (d.translation().norm() > options.ambiguity_distance_m ||
        angle_deg > options.ambiguity_angle_deg) {
      return "ambiguous: two places fit (" + std::to_string(best.inliers) + " and " +
             std::to_string(other.inliers) + " inliers, " + std::to_string(d.translation().norm()) +
             " m apart)";
    }
  }
  return {};
}

}  // namespace exo::pipeline::place::internal
