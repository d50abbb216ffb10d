// Sparse feature tracking for visual(-inertial) odometry: one FeatureTracker per camera tracks
// Shi-Tomasi corners from frame to frame with pyramidal KLT, seeded by a gyro rotation
// prediction, rejects bad tracks (forward-backward check, epipolar RANSAC on bearing vectors),
// and refills the image on a grid. The stereo matcher (stereo_matcher.h) finds them in the right
// image of a stereo pair.
//
// Cameras are any core::CameraModel (pinhole radial-tangential or equidistant fisheye, rays
// beyond 90 degrees included): geometry is done on unit bearing vectors, never on a
// pinhole-normalised plane.
#ifndef EXO_PIPELINE_ODOMETRY_FEATURE_TRACKER_H_
#define EXO_PIPELINE_ODOMETRY_FEATURE_TRACKER_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

#include "core/camera_model.h"
#include "core/se3.h"
#include "core/status.h"
#include "pipeline/odometry/epipolar.h"

namespace exo::pipeline {

// One feature as observed in the current frame.
struct TrackedFeature {
  int64_t id = -1;    // Unique per tracker (from FeatureTrackerOptions::first_id up), persistent.
  cv::Point2f pixel;  // [px]; (0, 0) is the centre of the top-left pixel (core/camera_model.h).
  Eigen::Vector3d bearing = Eigen::Vector3d::UnitZ();  // Unit vector in the camera frame.
  int track_length = 1;  // Frames it has been observed in, this one included (1 = new).
};

struct FeatureTrackerOptions {
  // Detection.
  int max_features = 180;         // Upper bound on features per frame. Default: 180.
  double min_distance_px = 18.0;  // Between any two features, kept while tracking. Default: 18.
  // The image is split into square cells of this size; detection first fills every cell up to
  // its share of max_features, then the rest anywhere, so features spread. Default: 96 px.
  int grid_cell_px = 96;
  // Shi-Tomasi minimum eigenvalue (cv::cornerMinEigenVal, 3x3 block, grey levels scaled to 0..1):
  // corners must exceed both this absolute floor (above sensor noise of a few grey levels, so a
  // black or flat frame gives nothing) and quality_level times the frame's best. Defaults.
  double min_eigenvalue = 3e-4;
  double quality_level = 0.01;
  int border_px = 10;  // Features keep this far from the image edge [px]. Default: 10.
  // New corners are detected only when fewer than this fraction of max_features are tracked: a
  // detection (corner response over the image, non-maximum suppression, sorting) costs more than
  // tracking 150 features, and a frame that lost a few adds nothing worth it. Default: 0.85.
  double redetect_fraction = 0.85;
  // Detect on the half-resolution pyramid level: a quarter of the cost of the full image, and
  // corners with a 6 x 6 px support, which track better (measured on the simulated walk). The
  // full image is used when there is no such level (klt_pyramid_levels = 0). Default: true.
  bool detect_at_half_resolution = true;

  // Tracking (cv::calcOpticalFlowPyrLK).
  // Odd window side [px]. Default: 15 (21 is twice the cost and drifts more on the fisheye's
  // close, fast-moving surfaces).
  int klt_window_px = 15;
  int klt_pyramid_levels = 3;    // Levels above the full image (maxLevel). Default: 3.
  int klt_max_iterations = 30;   // Per level. Default: 30.
  double klt_epsilon_px = 0.03;  // Per-level convergence [px]. Default: 0.03.
  // A track survives when tracking the result back lands within this of where it started [px].
  // Default: 0.5 px.
  double fb_threshold_px = 0.5;

  // Outlier rejection between consecutive frames. threshold_rad is ignored: ransac_threshold_px
  // is converted with the focal length. Default: on, 1.5 px.
  bool ransac = true;
  double ransac_threshold_px = 1.5;
  EpipolarRansacOptions ransac_options;

  // A frame where nothing survives tracking and nothing is detected (lens covered, black or
  // blank frame) is a dropout: Track returns no features but keeps the previous frame and its
  // features, so the next frame is tracked from them (ids continue; the rotation priors of the
  // skipped frames are chained). After this many consecutive dropouts the state is dropped.
  // Default: 2.
  int max_dropout_frames = 2;

  // Ids are first_id, first_id + 1, ...; give every camera of a rig a disjoint range (e.g.
  // camera_index << 40) when ids must be unique across cameras. Default: 0.
  int64_t first_id = 0;

  // Empty = the whole image; else CV_8UC1 of the camera's size, non-zero where features may be
  // (e.g. zero on the exoskeleton's own leg or a lens vignette). Default: empty.
  cv::Mat mask;

  // Positive counts and sizes, odd klt_window_px >= 5, pyramid levels in 0..6, finite
  // non-negative thresholds, quality_level in [0, 1), valid ransac_options.
  Status Validate() const;
};

// What the last Track() call did, for logs and tuning.
struct TrackStats {
  int previous = 0;      // Features carried into the call.
  int lost_view = 0;     // Predicted or tracked out of the image, or under the mask.
  int lost_klt = 0;      // KLT did not converge.
  int lost_fb = 0;       // Failed the forward-backward check.
  int lost_ransac = 0;   // Epipolar outliers.
  int lost_crowded = 0;  // Closer than min_distance_px to an older feature.
  int tracked = 0;       // Survivors.
  int detected = 0;      // New features.
  bool dropout = false;  // See FeatureTrackerOptions::max_dropout_frames.
};

// Tracks features through the frames of one camera. Not thread-safe; separate trackers (one per
// camera) may run in parallel threads.
class FeatureTracker {
 public:
  // Fails with InvalidArgument for invalid intrinsics or options, or a mask of the wrong type or
  // size.
  static StatusOr<std::unique_ptr<FeatureTracker>> Create(
      const core::CameraIntrinsics& intrinsics, const FeatureTrackerOptions& options = {});

  ~FeatureTracker();
  FeatureTracker(const FeatureTracker&) = delete;
  FeatureTracker& operator=(const FeatureTracker&) = delete;

  // Tracks the features of the previous frame into `grey` (CV_8UC1 of the camera's size),
  // rejects failures and outliers, detects new corners to refill, and returns the features of
  // this frame (tracked ones first, oldest first; then new ones). timestamp_s must increase from
  // call to call.
  //
  // R_prev_cur: rotation of this frame's camera relative to the previous frame's (bearing_prev =
  // R_prev_cur * bearing_cur for a point at infinity), e.g. from the gyro; features are then
  // predicted by rotating their bearings, which keeps KLT locked at high rotation rates, and
  // RANSAC uses the 2-point model. nullopt: the previous pixel is the initial guess.
  //
  // Errors (InvalidArgument; the tracker's state is then unchanged): empty image, wrong type or
  // size, non-finite or non-increasing timestamp, R_prev_cur not a rotation.
  StatusOr<std::vector<TrackedFeature>> Track(const cv::Mat& grey, double timestamp_s,
                                              const std::optional<Eigen::Matrix3d>& R_prev_cur);

  // The features returned by the last successful Track() (empty before the first and after a
  // dropout).
  const std::vector<TrackedFeature>& features() const;
  const TrackStats& last_stats() const;
  const core::CameraModel& camera() const;
  // Forgets all features and the previous frame (ids keep increasing).
  void Reset();

 private:
  struct State;
  explicit FeatureTracker(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ODOMETRY_FEATURE_TRACKER_H_
