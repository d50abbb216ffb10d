// Keyframe selection: evenly spaced graph nodes (paper III-C). A frame becomes a keyframe when the
// body has moved at least `min_distance_m` or turned at least `min_angle_rad` since the last
// keyframe; the first frame always is one.
//
// "Turned" is the heading change (rotation about the world's up axis) when the world frame's up
// direction is known, else the whole rotation. A thigh-mounted unit pitches by tens of degrees
// every stride and comes back: counted as turning, that swing made 79 keyframes over a 9.4 m walk
// instead of 44 (BENCHMARKS.md "Map store"), each one a view of a place a neighbour already has.
#ifndef EXO_PIPELINE_KEYFRAME_SELECTOR_H_
#define EXO_PIPELINE_KEYFRAME_SELECTOR_H_

#include <optional>
#include <vector>

#include "core/se3.h"
#include "core/status.h"

namespace exo::pipeline {

struct KeyframeSelectorOptions {
  double min_distance_m = 0.30;                // Default: 0.3 m (DESIGN.md).
  double min_angle_rad = 15.0 * M_PI / 180.0;  // Default: 15 degrees.
  // The world frame's up direction (unit), when it is gravity-aligned: the angle rule then
  // measures the heading change about it. Default: unknown (nullopt) = the whole rotation.
  std::optional<Eigen::Vector3d> up_world;

  // Distance and angle finite and > 0; up_world of unit length.
  Status Validate() const;
};

class KeyframeSelector {
 public:
  explicit KeyframeSelector(const KeyframeSelectorOptions& options) : options_(options) {}

  // Returns true when a frame at pose T_world_body should be a keyframe, and then takes it as the
  // new reference. Call once per frame, in time order.
  bool Consider(const core::SE3& T_world_body);

  void Reset() { last_keyframe_.reset(); }

 private:
  KeyframeSelectorOptions options_;
  std::optional<core::SE3> last_keyframe_;
};

// The rotation angle of q_world_b * q_world_a^-1 about the unit axis `up_world` in (-pi, pi]: the
// twist of its swing-twist decomposition, so tilting about any horizontal axis adds nothing.
double HeadingChange(const Eigen::Quaterniond& q_world_a, const Eigen::Quaterniond& q_world_b,
                     const Eigen::Vector3d& up_world);

// Indices of the keyframes among `poses` (time-ordered), as KeyframeSelector would pick them.
std::vector<size_t> SelectKeyframes(const std::vector<core::SE3>& poses,
                                    const KeyframeSelectorOptions& options);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_KEYFRAME_SELECTOR_H_
