#include "pipeline/place/localiser.h"

#include <cmath>

namespace exo::pipeline::place {

Status LocaliserOptions::Validate() const {
  for (double v : {tolerance_m, tolerance_per_m, tolerance_deg, tolerance_deg_per_m}) {
    if (!(v >= 0.0 && std::isfinite(v))) {
      return InvalidArgumentError("localiser: tolerances must be finite and >= 0");
    }
  }
  if (reinitialise_after < 2) return InvalidArgumentError("localiser: reinitialise_after >= 2");
  return Status::Ok();
}

bool Localiser::Agree(const core::SE3& a, const core::SE3& b, double distance_m, double* d_m,
                      double* d_deg) const {
  // Compare the body poses the two corrections give at the current odometry pose.
  const core::SE3 pa = a * *last_odom_;
  const core::SE3 pb = b * *last_odom_;
  const core::SE3 d = pa.Inverse() * pb;
  *d_m = d.translation().norm();
  *d_deg = core::RotationAngle(d.rotation()) * 180.0 / M_PI;
  return *d_m <= options_.tolerance_m + options_.tolerance_per_m * distance_m &&
         *d_deg <= options_.tolerance_deg + options_.tolerance_deg_per_m * distance_m;
}

LocaliserUpdate Localiser::Step(const core::SE3& T_odom_body,
                                const std::optional<core::SE3>& fix_T_world_body) {
  if (last_odom_) walked_m_ += (T_odom_body.translation() - last_odom_->translation()).norm();
  last_odom_ = T_odom_body;
  LocaliserUpdate update;
  if (fix_T_world_body) {
    update.fix_offered = true;
    const core::SE3 correction = *fix_T_world_body * T_odom_body.Inverse();
    double d_m = 0.0, d_deg = 0.0;
    if (T_world_odom_ &&
        Agree(*T_world_odom_, correction, walked_m_ - last_fix_walked_m_, &d_m, &d_deg)) {
      T_world_odom_ = correction;
      last_fix_walked_m_ = walked_m_;
      update.fix_accepted = true;
      candidate_.reset();
      candidate_support_ = 0;
    } else {
      if (T_world_odom_) {
        update.rejection = "disagrees with odometry by " + std::to_string(d_m) + " m, " +
                           std::to_string(d_deg) + " deg";
      }
      // A candidate correction: kept while fixes keep agreeing with it.
      double c_m = 0.0, c_deg = 0.0;
      if (candidate_ &&
          Agree(*candidate_, correction, walked_m_ - candidate_walked_m_, &c_m, &c_deg)) {
        ++candidate_support_;
      } else {
        candidate_support_ = 1;
      }
      candidate_ = correction;
      candidate_walked_m_ = walked_m_;
      const int needed = T_world_odom_ ? options_.reinitialise_after : 2;
      if (candidate_support_ >= needed) {
        T_world_odom_ = correction;
        last_fix_walked_m_ = walked_m_;
        update.fix_accepted = true;
        update.rejection.clear();
        candidate_.reset();
        candidate_support_ = 0;
      } else if (!T_world_odom_) {
        update.rejection = "waiting for a second fix that agrees with this one";
      }
    }
  }
  if (T_world_odom_) {
    update.localised = true;
    update.T_world_body = *T_world_odom_ * T_odom_body;
  }
  update.distance_since_fix_m = walked_m_ - last_fix_walked_m_;
  return update;
}

}  // namespace exo::pipeline::place
