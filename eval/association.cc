#include "eval/association.h"

#include <cmath>
#include <cstdio>

namespace exo::eval {

std::vector<AssociatedPose> AssociateByTimestamp(const core::Trajectory& groundtruth,
                                                 const core::Trajectory& estimate,
                                                 double max_time_difference_s) {
  std::vector<AssociatedPose> associated;
  if (groundtruth.empty()) return associated;
  // Both sorted by time: the nearest ground-truth sample only moves forward.
  size_t j = 0;
  for (size_t i = 0; i < estimate.size(); ++i) {
    const double t = estimate[i].timestamp_s;
    while (j + 1 < groundtruth.size() && std::abs(groundtruth[j + 1].timestamp_s - t) <=
                                             std::abs(groundtruth[j].timestamp_s - t)) {
      ++j;
    }
    if (!(std::abs(groundtruth[j].timestamp_s - t) <= max_time_difference_s)) continue;
    associated.push_back({t, j, i, groundtruth[j].T_world_body, estimate[i].T_world_body});
  }
  return associated;
}

std::string DescribeTimeRanges(const core::Trajectory& groundtruth,
                               const core::Trajectory& estimate) {
  auto range = [](const core::Trajectory& t) {
    if (t.empty()) return std::string("no poses");
    char buffer[120];
    std::snprintf(buffer, sizeof(buffer), "[%.3f, %.3f] s (%zu poses)", t.front().timestamp_s,
                  t.back().timestamp_s, t.size());
    return std::string(buffer);
  };
  return "estimate " + range(estimate) + ", ground truth " + range(groundtruth);
}

}  // namespace exo::eval
