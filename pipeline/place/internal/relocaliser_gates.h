// The relocaliser's decisions on a verified candidate, apart from the geometry that feeds them, so
// that each can be tested on its own: the acceptance gates of one fix (inliers, inlier ratio, the
// query's depth against the fix) and the ambiguity of the best fix against the others.
#ifndef EXO_PIPELINE_PLACE_INTERNAL_RELOCALISER_GATES_H_
#define EXO_PIPELINE_PLACE_INTERNAL_RELOCALISER_GATES_H_

#include <string>
#include <vector>

#include "core/se3.h"
#include "pipeline/place/relocaliser.h"

namespace exo::pipeline::place::internal {

// What a candidate's PnP verification found.
struct FixEvidence {
  int matches = 0;     // 2D-3D pairs tried.
  int inliers = 0;     // After refinement.
  int with_depth = 0;  // Inliers whose query feature has a measured depth.
  int agreeing = 0;    // Of those, the ones whose depth agrees with the fix.
};

// Why the fix fails RelocaliserOptions' gates, in their order (min_inliers, min_inlier_ratio,
// min_depth_agreement when at least 10 inliers have depth), or empty when it passes.
std::string GateFailure(const RelocaliserOptions& options, const FixEvidence& evidence);

// An accepted fix: its pose and support.
struct AcceptedFix {
  core::SE3 T_world_camera;
  int inliers = 0;
};

// Why `best` is ambiguous: another accepted fix with at least ambiguity_inlier_ratio of its
// inliers farther than ambiguity_distance_m or ambiguity_angle_deg from it. Empty when none is.
std::string AmbiguityReason(const RelocaliserOptions& options, const AcceptedFix& best,
                            const std::vector<AcceptedFix>& others);

}  // namespace exo::pipeline::place::internal

#endif  // EXO_PIPELINE_PLACE_INTERNAL_RELOCALISER_GATES_H_
