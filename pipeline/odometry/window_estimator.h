// The back end of the visual-inertial odometry: a keyframe sliding-window (fixed-lag) estimator
// over body poses, velocities and IMU biases and the 3D landmarks seen from them, solved with
// Ceres. It knows nothing about images: the front end (odometry.h) tracks features and hands over,
// per frame, unit bearing vectors per camera with the landmark each belongs to and, for RGB-D
// cameras, the measured depth.
//
// Per frame: predict the pose (IMU preintegration from the previous state, else constant
// velocity), refine it against the landmarks already in the map (robust pose-only solve), add the
// observations, initialise new landmarks (from depth, or by triangulating two views with enough
// parallax), and — on keyframes — optimise the whole window: reprojection (tangent-plane bearing
// error, valid for any field of view), depth and IMU factors, the oldest keyframe held fixed.
// A frame without usable features (black, covered, featureless) or a gap in the IMU never fails:
// the state is carried by what remains and flagged as degraded with the reason.
#ifndef EXO_PIPELINE_ODOMETRY_WINDOW_ESTIMATOR_H_
#define EXO_PIPELINE_ODOMETRY_WINDOW_ESTIMATOR_H_

#include <cstdint>
#include <deque>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera_model.h"
#include "core/imu_sample.h"
#include "core/se3.h"

namespace exo::pipeline {

struct EstimatorCamera {
  core::SE3 T_body_camera;
  double focal_px = 500.0;   // Converts bearing error to pixels (for the noise model).
  double pixel_sigma = 1.0;  // Feature position noise [px].
  // Depth noise sigma(z) = a + b z^2 [m] for RGB-D cameras (ignored without depth).
  double depth_sigma_a_m = 0.0012;
  double depth_sigma_b_per_m = 0.0019;
};

struct FeatureObservation {
  int64_t landmark_id = 0;  // Chosen by the front end; the same id in two cameras = one point.
  Eigen::Vector3d bearing = Eigen::Vector3d::UnitZ();         // Unit vector in the camera frame.
  double depth_m = std::numeric_limits<double>::quiet_NaN();  // z-depth when measured.
};

struct CameraObservations {
  int camera = 0;  // Index into the estimator's cameras.
  std::vector<FeatureObservation> features;
  // The body's motion from the frame's time to this image's capture, T_body(frame)^-1
  // T_body(capture): identity for an image taken at the frame's time; for a camera on another
  // clock (an RGB-D camera beside 20 Hz global-shutter cameras) the IMU's prediction between the
  // two (VisualInertialOdometry attaches such an image to the next state).
  core::SE3 T_state_capture;
};

struct WindowEstimatorOptions {
  bool use_imu = true;
  core::ImuNoise imu_noise;
  double gravity_m_s2 = 9.81;
  int window_keyframes = 8;  // Keyframes kept in the window. Default: 8.
  // A new keyframe after this translation or this rotation, or this long. With the IMU, every
  // state carries all cameras (FrameSetGrouping::kByTrigger) and the IMU bridges the frames
  // between keyframes: 10 cm / 10 degrees (drift at 1 and 5 m lower than at 5 cm / 5 degrees on
  // the simulated walks, half the window solves; BENCHMARKS.md "The odometry's budget").
  // Without it (RGB-D odometry alone) the closer 5 cm / 5 degrees (wider spacing raised 7-Scenes'
  // drift at 5 m by 11%).
  double keyframe_distance_m = 0.10;
  double keyframe_angle_rad = 0.17453292519943295;  // 10 degrees.
  double keyframe_distance_no_imu_m = 0.05;
  double keyframe_angle_no_imu_rad = 0.087;  // 5 degrees (4.98).
  double keyframe_interval_s = 0.25;
  int max_iterations = 6;          // Per window solve.
  double huber_px = 1.5;           // Robust loss scale, in pixels.
  double outlier_px = 4.0;         // Observations beyond this after a solve are dropped.
  double min_parallax_rad = 0.02;  // To triangulate a landmark without depth (~1.1 degrees).
  double max_depth_m = 8.0;        // Depth measurements beyond are ignored.
  int min_inliers = 12;            // Fewer: the visual update is unreliable -> degraded.
  double max_imu_gap_s = 0.05;     // Longer gaps between samples: no IMU factor -> degraded.
};

struct EstimatorState {
  double timestamp_s = 0.0;
  core::SE3 T_world_body;
  Eigen::Vector3d velocity_world = Eigen::Vector3d::Zero();
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_bias = Eigen::Vector3d::Zero();
  bool degraded = false;
  std::string degraded_reason;  // e.g. "few features (3)", "IMU gap 0.20 s".
  int inliers = 0;              // Observations of mapped landmarks used for this frame.
  int landmarks = 0;            // In the window.
  bool keyframe = false;
};

class WindowEstimator {
 public:
  WindowEstimator(std::vector<EstimatorCamera> cameras, WindowEstimatorOptions options);
  ~WindowEstimator();
  WindowEstimator(const WindowEstimator&) = delete;
  WindowEstimator& operator=(const WindowEstimator&) = delete;

  // IMU samples in time order; before or between frames.
  void AddImu(const core::ImuSample& sample);
  // One frame: the observations of every camera at `timestamp_s` (strictly increasing).
  // Track then Update.
  EstimatorState AddFrame(double timestamp_s, const std::vector<CameraObservations>& cameras);
  // The two halves of AddFrame, for a caller that hands the pose on before the window solve:
  // Track refines the new frame's pose against the mapped landmarks (a few ms) and adds it to the
  // window; its state is the one a controller needs now. Update then solves the window when the
  // frame is a keyframe (tens of ms) and slides it; its state is the smoothed one. Update comes
  // before the next Track (a Track without one runs it first). With the IMU, Track uses the
  // samples up to the first at or after the frame's time, Update the one after that as well (the
  // preintegration's cubic takes a neighbour on each side): feed it before Update.
  EstimatorState Track(double timestamp_s, const std::vector<CameraObservations>& cameras);
  EstimatorState Update();

  // Pose prediction for the front end (e.g. rotation to guide feature tracking): the body pose at
  // `timestamp_s` from the latest state and the IMU samples up to the first at or after
  // `horizon_s` (default: `timestamp_s`), without changing anything. Track predicts the same way
  // with its frame's time as the horizon, so that a live caller can hand a frame over as soon as
  // the first IMU sample at or after it has come; Update wants the one after that too.
  core::SE3 PredictPose(double timestamp_s,
                        double horizon_s = std::numeric_limits<double>::quiet_NaN()) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ODOMETRY_WINDOW_ESTIMATOR_H_
