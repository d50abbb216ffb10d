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
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "core/status.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/odometry/window_estimator.h"

namespace exo::pipeline {

// How frames of several cameras become frame sets (one estimator state each).
//   kByTimestamp: one set per distinct timestamp (cameras on different clocks make a state each:
//                 a 20 Hz and a 15 Hz stream give 30 states per second).
//   kByTrigger:   one set per frame of the trigger camera (the tracked camera with the most
//                 frames; the global-shutter cameras of a rig share its clock); a frame of another
//                 camera joins the first trigger at or after it, with its capture time, and the
//                 estimator moves its observations to the state by the IMU's motion between the
//                 two. Frames after the last trigger make sets of their own. Needs the IMU.
enum class FrameSetGrouping { kByTimestamp, kByTrigger };

struct OdometryOptions {
  // Camera and RGB-D streams to use, by name. Empty = all of them.
  std::vector<std::string> cameras;
  bool use_imu = true;    // When the sequence has an IMU.
  bool use_depth = true;  // Depth of RGB-D streams.
  int max_features_per_camera = 150;
  // Use every n-th frame of each camera stream (e.g. 2: 7-Scenes' 30 Hz as 15 Hz). Default 1.
  int frame_stride = 1;
  // kByTrigger when the IMU is used, else kByTimestamp (without an IMU, an image at another time
  // has no motion to move it by).
  FrameSetGrouping grouping = FrameSetGrouping::kByTrigger;
  // Track each image attached to a later state before that state's set, as the live loop does
  // while it waits for the trigger (VisualInertialOdometry::PretrackImage). The same trajectory
  // either way; for comparing the two. Default: false.
  bool track_attached_ahead = false;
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
  std::string grouping;  // "trigger (cam0)" or "timestamp".
};

struct OdometryResult {
  // T_world_body at every frame's time: each frame set's state and each attached image's capture
  // (FrameSetGrouping), in time order; world gravity-aligned with IMU.
  core::Trajectory trajectory;
  std::vector<EstimatorState> states;  // One per frame set.
  OdometryStats stats;
};

// The images of one camera of a frame set, decoded (as a driver delivers them).
struct CameraImages {
  int input = 0;  // Index into VisualInertialOdometry::inputs().
  cv::Mat grey;   // CV_8UC1. An RGB-D camera's colour converted to grey.
  cv::Mat depth;  // RGB-D with use_depth: CV_16UC1; else empty.
  double depth_scale_m = 0.0;
  cv::Mat right_grey;  // The stereo partner's image of the same index, when the camera has one.
  // When the image was taken, if not at its frame set's time (an image attached to the next
  // state, see FrameSetGrouping); NaN: at the frame set's time.
  double capture_s = std::numeric_limits<double>::quiet_NaN();
};

// A frame set's estimate: the state at the set's time and the body's pose at each member's
// capture (the state's pose composed with the IMU's motion to the capture; the state's pose for a
// member taken at the set's time).
struct FrameSetState {
  EstimatorState state;
  std::vector<core::SE3> T_world_body_capture;  // In the order of the set's members.

  // The set's poses in time order, as RunOdometry's trajectory holds them: each attached image's
  // capture pose (once per capture time; `images` are the set's members), then the state's.
  core::Trajectory Poses(const std::vector<CameraImages>& images) const;
};

// The odometry one frame set at a time, for a live loop or a recording (RunOdometry below).
// A frame set is the images of every tracked camera that share one timestamp; the IMU samples
// come between frame sets. Not thread-safe: one caller feeds it in time order.
class VisualInertialOdometry {
 public:
  // A camera stream of the sequence it tracks.
  struct Input {
    const SensorStream* stream = nullptr;
    bool rgbd = false;
    // The right camera of a stereo pair (cam0 + cam1 with as many frames): its images come with
    // the left camera's frame set as CameraImages::right_grey, never as a member of its own.
    bool is_right = false;
    int stereo_right = -1;  // Of a left camera: the index of its right camera; else -1.
  };

  // The streams come from `sequence` (only their sensor descriptions are read; `sequence` must
  // outlive the odometry). Fails naming a camera of `options` that the sequence lacks.
  static StatusOr<std::unique_ptr<VisualInertialOdometry>> Create(const Sequence& sequence,
                                                                  const OdometryOptions& options);
  ~VisualInertialOdometry();

  const std::vector<Input>& inputs() const;
  const SensorStream* imu() const;  // The IMU used, or null.

  // IMU samples in time order. Before TrackFrameSet at t, feed every sample up to the first one
  // at or after t; before FinishFrameSet, the one after that too (the estimator interpolates
  // between the neighbours of t: Track predicts without the second, Update propagates the
  // velocity again with it). More do no harm.
  void AddImu(const core::ImuSample& sample);
  // One frame set at `timestamp_s` (strictly increasing), the members in input order. Fails
  // only on a programming error (an input out of range) or an image the tracker cannot take.
  // TrackFrameSet then FinishFrameSet.
  StatusOr<FrameSetState> AddFrameSet(double timestamp_s, const std::vector<CameraImages>& images);
  // The halves of AddFrameSet, for a loop that hands the pose on before the window solve
  // (WindowEstimator::Track and Update): TrackFrameSet tracks the features and refines the pose
  // (the pose path); FinishFrameSet solves the window on a keyframe and returns the smoothed state
  // of the same frame set. A TrackFrameSet without a FinishFrameSet before it runs that first.
  StatusOr<FrameSetState> TrackFrameSet(double timestamp_s,
                                        const std::vector<CameraImages>& images);
  FrameSetState FinishFrameSet();
  // Tracks one image of a tracked camera ahead of the frame set it will be in (an RGB-D frame
  // attached to the next trigger arrives up to a trigger period before it): TrackFrameSet then
  // takes its features instead of tracking it on the pose path. `image.capture_s` is its time.
  // Between the last frame set and the one it is in (a set tracked and not finished is finished
  // first), with the IMU fed up to the first sample at or after its time. The result is the same
  // as tracking it in its set: both predict its pose from the last state with the IMU up to its
  // time.
  Status PretrackImage(const CameraImages& image);
  // The grouping in use (OdometryOptions::grouping, kByTimestamp without an IMU) and, with
  // kByTrigger, the trigger camera's input.
  FrameSetGrouping grouping() const;
  int trigger_input() const;

  // Wall time spent in AddFrameSet: feature tracking (and stereo matching), and the estimator.
  double track_s() const;
  double estimate_s() const;

 private:
  struct Impl;
  explicit VisualInertialOdometry(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Decodes frame `index` of input `input` (and its stereo partner's) as AddFrameSet takes it.
StatusOr<CameraImages> LoadCameraImages(const VisualInertialOdometry& odometry, int input,
                                        size_t index, bool use_depth);

StatusOr<OdometryResult> RunOdometry(const Sequence& sequence, const OdometryOptions& options);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ODOMETRY_ODOMETRY_H_
