// Localisation mode (paper III-F, Exp F): a continuous pose in a prior map from odometry and
// occasional relocalisation fixes. The pose is the latest accepted correction T_world_odom
// composed with the odometry pose; a fix is accepted when it agrees with the odometry's prediction
// within a tolerance that grows with the distance walked since the last accepted fix. The first
// correction needs two fixes that agree with each other through the odometry between them, and
// a run of fixes that agree with each other but not with the current correction replaces it (the
// old one was wrong or the odometry jumped). In unmapped places the pose is the odometry carried
// forward from the last correction.
#ifndef EXO_PIPELINE_PLACE_LOCALISER_H_
#define EXO_PIPELINE_PLACE_LOCALISER_H_

#include <optional>
#include <string>

#include "core/se3.h"
#include "core/status.h"

namespace exo::pipeline::place {

struct LocaliserOptions {
  // A fix agrees with a prediction when they differ by at most base + per_m x distance walked
  // since the reference (translation) and base_deg + per_m_deg x distance (rotation).
  // Defaults: 0.10 m + 5% of the distance, 3 degrees + 1 degree per metre (odometry drifts about
  // 1-4% of the distance: BENCHMARKS.md "Odometry").
  double tolerance_m = 0.10;
  double tolerance_per_m = 0.05;
  double tolerance_deg = 3.0;
  double tolerance_deg_per_m = 1.0;
  // Fixes in a row, agreeing with each other and not with the correction, that replace it.
  // Default: 3.
  int reinitialise_after = 3;

  Status Validate() const;
};

struct LocaliserUpdate {
  bool localised = false;  // T_world_body is set (a correction exists).
  core::SE3 T_world_body;  // Map-frame body pose.
  bool fix_offered = false;
  bool fix_accepted = false;
  std::string rejection;              // Why an offered fix was not accepted.
  double distance_since_fix_m = 0.0;  // Walked since the last accepted fix (odometry).
};

class Localiser {
 public:
  explicit Localiser(LocaliserOptions options = {}) : options_(options) {}

  // One step, in time order: the odometry pose of the body and, when the relocaliser localised
  // this frame, its fix of the body in the map frame.
  LocaliserUpdate Step(const core::SE3& T_odom_body,
                       const std::optional<core::SE3>& fix_T_world_body);

 private:
  // Whether two estimates of T_world_odom agree, `distance_m` walked apart.
  bool Agree(const core::SE3& a, const core::SE3& b, double distance_m, double* d_m,
             double* d_deg) const;

  LocaliserOptions options_;
  std::optional<core::SE3> T_world_odom_;
  double walked_m_ = 0.0;
  std::optional<core::SE3> last_odom_;
  double last_fix_walked_m_ = 0.0;
  // Fixes not (yet) accepted: the latest candidate correction, when it was seen, and how many
  // fixes in a row agreed with it.
  std::optional<core::SE3> candidate_;
  double candidate_walked_m_ = 0.0;
  int candidate_support_ = 0;
};

}  // namespace exo::pipeline::place

#endif  // EXO_PIPELINE_PLACE_LOCALISER_H_
