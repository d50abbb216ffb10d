// Absolute trajectory error (Sturm et al. 2012, TUM RGB-D benchmark): associate estimated and
// ground-truth poses by timestamp, align the estimate to the ground truth with Umeyama's method
// (SE3, or Sim3 for monocular-scale estimates), and report the RMSE of the position differences.
#ifndef EXO_EVAL_ATE_H_
#define EXO_EVAL_ATE_H_

#include <cstddef>

#include "core/se3.h"
#include "core/status.h"
#include "core/trajectory.h"

namespace exo::eval {

struct AteOptions {
  double max_time_difference_s = 0.02;  // Association tolerance. Default: 20 ms (TUM's tool).
  bool estimate_scale = false;          // Sim3 instead of SE3 alignment.
};

struct AteResult {
  size_t matched = 0;  // Associated pose pairs.
  double rmse_m = 0.0;
  double mean_m = 0.0;
  double median_m = 0.0;  // Mean of the two middle errors for an even count.
  double max_m = 0.0;
  core::SE3 T_gt_est;  // Alignment applied to the estimate.
  double scale = 1.0;  // 1 unless estimate_scale.
};

// Fails with InvalidArgument when fewer than 3 poses associate.
StatusOr<AteResult> ComputeAte(const core::Trajectory& groundtruth,
                               const core::Trajectory& estimate, const AteOptions& options = {});

}  // namespace exo::eval

#endif  // EXO_EVAL_ATE_H_
