// Epipolar geometry on unit bearing vectors, for any camera model (rays beyond 90 degrees
// included): a^T E b = 0 with E = [t_a_b]x R_a_b. Used by the feature tracker (outlier
// rejection between frames) and the stereo matcher (the epipolar check of a match).
#ifndef EXO_PIPELINE_ODOMETRY_EPIPOLAR_H_
#define EXO_PIPELINE_ODOMETRY_EPIPOLAR_H_

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "core/status.h"

namespace exo::pipeline {

// The larger of the two angles (as sines) between a bearing and the epipolar plane of the other.
double EpipolarResidual(const Eigen::Matrix3d& E, const Eigen::Vector3d& a,
                        const Eigen::Vector3d& b);

// [v]x: SkewMatrix(v) * w = v x w.
Eigen::Matrix3d SkewMatrix(const Eigen::Vector3d& v);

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

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_ODOMETRY_EPIPOLAR_H_
