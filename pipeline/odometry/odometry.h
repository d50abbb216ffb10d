// Visual-inertial odometry over a recorded (or simulated) sequence: the front end tracks features
// in every selected camera (global-shutter cameras, plain or fisheye, and the colour images of the
// RGB-D cameras, whose depth gives metric 3D), matches a stereo pair when there is one, and feeds
// the sliding-window estimator (window_estimator.h) with bearings, depths and IMU samples.
//
// Images are decoded on a second thread, a few frame sets ahead of the processing.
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
  // Use every n-th frame of each camera stream (e.g. 2: 7-Scenes' 30 Hz as 15 Hz). Default 1.
  int frame_stride = 1;
  WindowEstimatorOptions estimator;
  // Progress: (frames done, total frames). May be empty.
  std::function<void(size_t, size_t)> progress;
};

struct OdometryStats {
  size_t frames = 0;           // Frame sets processed (one per distinct timestamp).
  size_t keyframes = 0;        // Frames that became window keyframes (one window solve each).
  size_t degraded_frames = 0;  // Frames whose state was marked degraded.
  double wall_s = 0.0;         // End to end, reading the dataset included.
  double cpu_s = 0.0;          // Process CPU time (both threads: reading and processing).
  double sequence_s = 0.0;     // Duration of the data.
  // Wall time of the processing thread: waiting for the reader thread's decoded images, feature
  // tracking (plus stereo matching), and the estimator. track_s + estimate_s is what a live
  // camera, which delivers decoded images, would cost.
  double load_wait_s = 0.0;
  double track_s = 0.0;
  double estimate_s = 0.0;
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
