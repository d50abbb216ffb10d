// Stamped poses and trajectory files in TUM format: "t tx ty tz qx qy qz qw" per line, '#'
// comments, seconds and metres (DESIGN.md conventions).
#ifndef EXO_CORE_TRAJECTORY_H_
#define EXO_CORE_TRAJECTORY_H_

#include <string>
#include <vector>

#include "core/se3.h"
#include "core/status.h"

namespace exo::core {

struct StampedPose {
  double timestamp_s = 0.0;
  SE3 T_world_body;
};

// Sorted by strictly increasing timestamp.
using Trajectory = std::vector<StampedPose>;

// Reads a TUM trajectory. Errors name the file and 1-based line: a line without 8 numbers, a
// non-finite value, a zero quaternion, a timestamp before the previous one. A pose at the same
// time as the one before is dropped (the first is kept, as TUM's tools and evo take one pose per
// time) with one warning naming the file, added to `warnings` or, without it, printed on stderr.
// Quaternions are normalised on read.
StatusOr<Trajectory> ReadTumTrajectory(const std::string& path,
                                       std::vector<std::string>* warnings = nullptr);
StatusOr<Trajectory> ParseTumTrajectory(const std::string& text, const std::string& source_name,
                                        std::vector<std::string>* warnings = nullptr);

// Writes with 9 decimals (timestamps in the shortest form that reads back to the same double);
// creates or truncates the file.
Status WriteTumTrajectory(const std::string& path, const Trajectory& trajectory);
std::string FormatTumTrajectory(const Trajectory& trajectory);
// One line of that format (with its newline), e.g. for a pose stream; and the header line.
std::string FormatTumPose(const StampedPose& pose);
inline constexpr char kTumHeader[] = "# timestamp tx ty tz qx qy qz qw\n";

// Pose at time t by interpolation between the two neighbouring samples. Fails with OutOfRange when
// t lies outside [first, last] by more than `tolerance_s`, or when the neighbouring samples are
// more than `max_gap_s` apart (a gap in the recording must not be papered over).
StatusOr<SE3> InterpolatePose(const Trajectory& trajectory, double t, double max_gap_s = 0.5,
                              double tolerance_s = 1e-6);

}  // namespace exo::core

#endif  // EXO_CORE_TRAJECTORY_H_
