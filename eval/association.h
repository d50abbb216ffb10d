// Timestamp association of an estimated trajectory with its ground truth, shared by the ATE and
// RPE metrics: each estimated pose is paired with the ground-truth sample nearest in time.
#ifndef EXO_EVAL_ASSOCIATION_H_
#define EXO_EVAL_ASSOCIATION_H_

#include <cstddef>
#include <string>
#include <vector>

#include "core/se3.h"
#include "core/trajectory.h"

namespace exo::eval {

struct AssociatedPose {
  double timestamp_s = 0.0;  // The estimate's timestamp.
  size_t gt_index = 0;       // Indices into the two input trajectories.
  size_t est_index = 0;
  core::SE3 T_world_gt;   // Ground-truth pose (Q in Sturm et al.).
  core::SE3 T_world_est;  // Estimated pose (P), in the estimate's own world frame.
};

// For every estimated pose, in order, the ground-truth sample nearest in time (the later of two
// equidistant samples); pairs further apart than `max_time_difference_s` are dropped. Both
// trajectories must be sorted by time (as core::Trajectory promises). No interpolation. A
// ground-truth sample may pair with several estimated poses when the estimate runs at a higher
// rate. Empty inputs give an empty result.
std::vector<AssociatedPose> AssociateByTimestamp(const core::Trajectory& groundtruth,
                                                 const core::Trajectory& estimate,
                                                 double max_time_difference_s);

// "estimate [t0, t1] s (n poses), ground truth [t0, t1] s (m poses)": for error messages that
// explain why few poses associated.
std::string DescribeTimeRanges(const core::Trajectory& groundtruth,
                               const core::Trajectory& estimate);

}  // namespace exo::eval

#endif  // EXO_EVAL_ASSOCIATION_H_
