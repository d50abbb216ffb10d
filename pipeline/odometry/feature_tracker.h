// Sparse feature tracking for visual(-inertial) odometry: one FeatureTracker per camera tracks
// Shi-Tomasi corners from frame to frame with pyramidal KLT, seeded by a gyro rotation
// prediction, rejects bad tracks (forward-backward check, epipolar RANSAC on bearing vectors),
// and refills the image on a grid. MatchStereo finds the left features in the right image of a
// stereo pair.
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

namespace exo::pipeline {

// One feature as observed in the current frame.
struct TrackedFeature {
  int64_t id = -1;    // Unique per tracker (from FeatureTrackerOptions::first_id up), persistent.
  cv::Point2f pixel;  // [px]; (0, 0) is the centre of the top-left pixel (core/camera_model.h).
  Eigen::Vector3d bearing = Eigen::Vector3d::UnitZ();  // Unit vector in the camera frame.
  int track_length = 1;  // Frames it has been observed in, this one included (1 = new).
};

// Epipolar RANSAC on bearing-vector correspondences (see FindEpipolarInliers).
struct EpipolarRansacOptions {
  // Inlier when both bearings are within this angle of their epipolar planes [rad].
  // Default: 0.005 rad (~1.5 px at the rig fisheye's 290 px/rad).
  double threshold_rad = 0.005;
  double confidence = 0.999;  // Stop when an all-inlier sample was drawn this surely. Default.
  int max_iterations = 300;   // Default: 300.
  // With a rotation prior the 2-point model is used; when it explains fewer than this fraction of
  // the points (the prior disagrees with the images, e.g. a gyro timing error), the 8-point model
  // is tried as well and the better one kept. Default: 0.6.
  double prior_min_inlier_fraction = 0.6;
  uint64_t seed = 1;  // Sampling is deterministic for a given seed.

  // threshold_rad in (0, 0.5), confidence in (0, 1), max_iterations >= 1, fraction in [0, 1].
  Status Validate() const;
};

// Marks which correspondences (bearing_a[i], bearing_b[i]) fit one relative pose a <- b, i.e. an
// essential matrix E = [t_a_b]x R_a_b with bearing_a^T E bearing_b = 0. Residual: the larger of
// the two angles between a bearing and the epipolar plane the other one defines.
//
// Model: with `R_a_b_prior` (e.g. integrated gyro), translation-only 2-point RANSAC (t is the
// cross product of two epipolar-plane normals; few iterations, robust at high rotation rates),
// falling back to the linear 8-point model when the prior explains too little (see options).
// Without it, the linear 8-point model on bearings. Both work on unit vectors, so rays at any
// angle to the optical axis (fisheye beyond 90 degrees) are handled. The best model is re-fit to
// its inliers once. With fewer than 8 correspondences (2 with a prior) nothing can be rejected
// and all are returned as inliers. Degenerate motion (no translation) makes every E fit the
// inliers; outliers are then only rejected when they contradict the sampled translation.
//
// Inputs must have equal size and unit-norm entries (programmer error otherwise).
std::vector<bool> FindEpipolarInliers(const std::vector<Eigen::Vector3d>& bearing_a,
                                      const std::vector<Eigen::Vector3d>& bearing_b,
                                      const std::optional<Eigen::Matrix3d>& R_a_b_prior,
                                      const EpipolarRansacOptions& options);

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

struct StereoMatchOptions {
  // Search: each left feature's 9 x 9 patch of the half-resolution images (18 x 18 px of the
  // full ones) is compared by zero-mean normalised cross-correlation (ZNCC, insensitive to the
  // cameras' different gain and offset) along its epipolar curve in the right image, for depths
  // from min_depth_m to infinity in ~1 px steps there.
  double min_depth_m = 0.2;  // Nearest point searched for [m]. Default: 0.2 m.
  // The best ZNCC must reach min_zncc (also required of the refined match, full resolution) and
  // beat every other local maximum more than 2 half-resolution px away by ambiguity_margin
  // (repetitive texture is skipped). Defaults: 0.7, 0.05 (EuRoC V1_01 and the simulated rig).
  double min_zncc = 0.7;
  double ambiguity_margin = 0.05;
  // Refinement: KLT from the search's pixel (one pyramid level), and back to the left image,
  // after mapping the left image to the right one's gain and offset (the medians over the
  // searched patch pairs; EuRoC's cam1 is ~15 grey levels darker). A feature whose left patch is
  // flat or at the border is tracked with the full pyramid from its bearing at prior_depth_m.
  int klt_window_px = 15;        // As FeatureTrackerOptions. Default: 15.
  int klt_pyramid_levels = 3;    // Default: 3.
  int klt_max_iterations = 30;   // Default: 30.
  double klt_epsilon_px = 0.01;  // Default: 0.01.
  double fb_threshold_px = 0.5;  // Right-to-left check [px]. Default: 0.5.
  double prior_depth_m = 2.0;    // [m] Default: 2 m.
  // Accept when both bearings are within this angle of the epipolar plane through the other one
  // and the baseline [rad]. Default: 0.005 rad (~1.5 px at 290 px/rad, ~2.3 px at EuRoC's 458).
  double epipolar_threshold_rad = 0.005;
  int border_px = 2;  // Matches closer to the right image's edge are rejected [px]. Default: 2.

  // Same rules as FeatureTrackerOptions; depths finite and > 0, min_zncc in [-1, 1], margin >= 0.
  Status Validate() const;
};

struct StereoMatch {
  bool found = false;
  cv::Point2f pixel_right;                                   // Valid when found.
  Eigen::Vector3d bearing_right = Eigen::Vector3d::UnitZ();  // Unit, right camera frame.
  double epipolar_angle_rad = 0.0;  // Residual of the match (see epipolar_threshold_rad).
};

// Finds each left feature in the right image of a calibrated pair (unrectified; any camera
// model): ZNCC search along the epipolar curve, gain-compensated KLT refinement with a
// right-to-left consistency check, then the epipolar constraint, positive depth along both rays
// (rays parallel within the threshold, i.e. far points, are accepted) and the ZNCC of the
// refined match. Returns one StereoMatch per left feature, in order. T_left_right maps
// right-camera points to the left camera (p_left = T_left_right * p_right); its translation must
// not be zero. Thread-safe (no shared state).
//
// Errors (InvalidArgument): invalid intrinsics or options, empty or non-CV_8UC1 images, a right
// image whose size differs from right_intrinsics, a zero baseline.
StatusOr<std::vector<StereoMatch>> MatchStereo(const std::vector<TrackedFeature>& left_features,
                                               const cv::Mat& left_grey, const cv::Mat& right_grey,
                                               const core::SE3& T_left_right,
                                               const core::CameraIntrinsics& right_intrinsics,
                                               const StereoMatchOptions& options = {});

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ODOMETRY_FEATURE_TRACKER_H_
