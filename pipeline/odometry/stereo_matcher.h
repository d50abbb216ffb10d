// Stereo matching of a calibrated, unrectified camera pair (any camera model): the left camera's
// tracked features found in the right image, for metric depth from the baseline.
#ifndef EXO_PIPELINE_ODOMETRY_STEREO_MATCHER_H_
#define EXO_PIPELINE_ODOMETRY_STEREO_MATCHER_H_

#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

#include "core/camera_model.h"
#include "core/se3.h"
#include "core/status.h"
#include "pipeline/odometry/feature_tracker.h"

namespace exo::pipeline {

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

#endif  // EXO_PIPELINE_ODOMETRY_STEREO_MATCHER_H_
