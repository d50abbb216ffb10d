// Visual-inertial odometry over a recorded (or simulated) sequence: the front end tracks features
// in every selected camera (global-shutter cameras, plain or fisheye, and the colour images of the
// RGB-D cameras, whose depth gives metric 3D), matches a stereo pair when there is one, and feeds
// the sliding-window estimator (window_estimator.h) with bearings, depths and IMU samples.
//
// Configurations follow from the streams: the full simulated rig (3 fisheye cameras, 2 RGB-D,
// IMU), RGB-D only without IMU (7-Scenes), stereo + IMU (EuRoC), or any subset of cameras.
#ifndef EXO_PIPELINE_ODOMETRY_ODOMETRY_H_
#define EXO_PIPELINE_ODOMETRY_ODOMETRY_H_

#include <functional>
#include <string>
#include <vector>

#include "core/status.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/odometry/window_estimator.h"

namespace exo::pipeline {

struct OdometryOptions {
  // Camera and RGB-D streams to use, by name. Empty = all of them.
  std::vector<std::string> cameras;
  bool use_imu = true;    // When the sequence has an IMU.
  bool use_depth = true;  // Depth of RGB-D streams.
  int max_features_per_camera = 150;
  WindowEstimatorOptions estimator;
  // Progress: (frames done, total frames). May be empty.
  std::function<void(size_t, size_t)> progress;
};

struct OdometryStats {
  size_t frames = 0;           // Frame sets processed (one per distinct timestamp).
  size_t degraded_frames = 0;  // Frames whose state was marked degraded.
  double wall_s = 0.0;         // Processing time.
  double cpu_s = 0.0;          // Process CPU time while processing.
  double sequence_s = 0.0;     // Duration of the data.
  // CPU use over time (as the paper's Fig. 6): (sequence time [s], CPU [% of one core]) per
  // second of data.
  std::vector<std::pair<double, double>> cpu_percent;
  std::vector<std::string> cameras;  // Streams used.
  bool used_imu = false;
};

struct OdometryResult {
  core::Trajectory trajectory;  // T_world_body per frame set; world gravity-aligned with IMU.
  std::vector<EstimatorState> states;
  OdometryStats stats;
};

StatusOr<OdometryResult> RunOdometry(const Sequence& sequence, const OdometryOptions& options);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ODOMETRY_ODOMETRY_H_
