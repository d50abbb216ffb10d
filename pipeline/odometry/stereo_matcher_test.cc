#include "pipeline/odometry/stereo_matcher.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/status_testing.h"
#include "pipeline/odometry/internal/tracking_test_data.h"

namespace exo::pipeline {
namespace {

using namespace testing_data;

TEST(FeatureTrackerTest, StereoMatchesAgreeWithTrueGeometryAndDepth) {
  const SimWalk& walk = Walk();
  const core::SE3 T_left_right =
      walk.rig.cameras[0].T_body_sensor.Inverse() * walk.rig.cameras[1].T_body_sensor;
  const core::CameraIntrinsics& right = walk.rig.cameras[1].intrinsics;
  const TrackRun& run = walk.Run(0, /*gyro_prior=*/true);
  std::vector<double> errors, surface_errors;
  size_t features_total = 0, found_total = 0, visible_total = 0, found_visible = 0;
  for (size_t k = 0; k < walk.frames[0].size(); k += kStereoEvery) {
    const SimFrame& left_frame = walk.frames[0][k];
    const SimFrame& right_frame = walk.frames[1][k];
    const std::vector<TrackedFeature>& features = run.features[k];
    auto matches = MatchStereo(features, left_frame.grey, right_frame.grey, T_left_right, right);
    EXO_ASSERT_OK(matches);
    ASSERT_EQ(matches->size(), features.size());
    for (size_t i = 0; i < features.size(); ++i) {
      const TrackedFeature& f = features[i];
      const StereoMatch& m = (*matches)[i];
      ++features_total;
      found_total += m.found ? 1 : 0;
      // The true right pixel: the left ray's surface point projected into the right camera.
      const auto uv = walk.Transfer(left_frame, f.bearing, 1, right_frame);
      if (uv && walk.cameras[1]->IsInImage(*uv, 2.0)) {
        ++visible_total;
        found_visible += m.found ? 1 : 0;
      }
      if (!m.found) continue;
      EXPECT_LT(m.epipolar_angle_rad, StereoMatchOptions().epipolar_threshold_rad);
      EXPECT_NEAR(m.bearing_right.norm(), 1.0, 1e-9);
      if (!uv) continue;
      const double error = (*uv - Eigen::Vector2d(m.pixel_right.x, m.pixel_right.y)).norm();
      errors.push_back(error);
      if (!walk.OnDepthEdge(0, left_frame, f.pixel)) surface_errors.push_back(error);
    }
  }
  std::printf(
      "[ stereo ] %zu of %zu left features matched, %zu of the %zu visible in the right image; "
      "error vs the true disparity: median %.3f px, %.1f%% < 1 px, %.1f%% < 2 px; away from "
      "depth edges (%zu): %.1f%% < 2 px\n",
      found_total, features_total, found_visible, visible_total, Median(errors),
      100 * FractionBelow(errors, 1.0), 100 * FractionBelow(errors, 2.0), surface_errors.size(),
      100 * FractionBelow(surface_errors, 2.0));
  EXPECT_GT(static_cast<double>(found_visible), 0.8 * static_cast<double>(visible_total));
  EXPECT_LT(Median(errors), 0.5);
  EXPECT_GT(FractionBelow(errors, 2.0), 0.95);
  // The rest are T-junctions on occluding edges, whose "corner" shifts with the viewpoint.
  EXPECT_GT(FractionBelow(surface_errors, 2.0), 0.99);

  // A wrong calibration (1 degree of extra pitch of the right camera) violates the epipolar
  // constraint for nearly all matches.
  const core::SE3 T_wrong =
      T_left_right *
      core::SE3(core::ExpSO3(Eigen::Vector3d(M_PI / 180.0, 0, 0)), Eigen::Vector3d::Zero());
  auto tracker = MakeTracker(walk.rig.cameras[0].intrinsics);
  auto features = tracker->Track(walk.frames[0][0].grey, 0.0, std::nullopt);
  EXO_ASSERT_OK(features);
  auto good =
      MatchStereo(*features, walk.frames[0][0].grey, walk.frames[1][0].grey, T_left_right, right);
  auto bad = MatchStereo(*features, walk.frames[0][0].grey, walk.frames[1][0].grey, T_wrong, right);
  ASSERT_TRUE(good.ok() && bad.ok());
  const auto found = [](const std::vector<StereoMatch>& m) {
    return std::count_if(m.begin(), m.end(), [](const StereoMatch& s) { return s.found; });
  };
  EXPECT_LT(found(*bad), 0.2 * static_cast<double>(found(*good)));
}

TEST(StereoMatcherTest, RejectsBadInput) {
  const SimWalk& walk = Walk();
  const core::CameraIntrinsics& intrinsics = walk.rig.cameras[0].intrinsics;
  const cv::Mat& grey = walk.frames[0][0].grey;
  const core::SE3 T_left_right(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.11, 0, 0));
  EXPECT_FALSE(MatchStereo({}, grey, cv::Mat(), T_left_right, intrinsics).ok());
  EXPECT_FALSE(MatchStereo({}, grey, cv::Mat(10, 10, CV_8UC1), T_left_right, intrinsics).ok());
  EXPECT_FALSE(MatchStereo({}, grey, grey, core::SE3(), intrinsics).ok());  // No baseline.
  auto none = MatchStereo({}, grey, grey, T_left_right, intrinsics);
  EXO_ASSERT_OK(none);
  EXPECT_TRUE(none->empty());
}

TEST_F(EurocTest, StereoMatchesFollowTheCalibratedEpipolarGeometry) {
  const core::SE3 T_left_right =
      cam0_->sensor.T_body_sensor.Inverse() * cam1_->sensor.T_body_sensor;
  std::vector<double> epipolar_px, disparity;
  size_t total = 0, found = 0;
  for (size_t k = 0; k < 20; k += 5) {
    auto left = LoadGreyImage(*cam0_, k);
    // cam1 is indexed like cam0 (same timestamps); see sequence.h.
    auto right = LoadGreyImage(*cam1_, k);
    ASSERT_TRUE(left.ok() && right.ok());
    ASSERT_NEAR(cam0_->frames[k].timestamp_s, cam1_->frames[k].timestamp_s, 1e-6);
    auto tracker = MakeTracker(cam0_->sensor.intrinsics);
    auto features = tracker->Track(*left, 0.0, std::nullopt);
    EXO_ASSERT_OK(features);
    auto matches = MatchStereo(*features, *left, *right, T_left_right, cam1_->sensor.intrinsics);
    EXO_ASSERT_OK(matches);
    for (size_t i = 0; i < matches->size(); ++i) {
      ++total;
      const StereoMatch& m = (*matches)[i];
      if (!m.found) continue;
      ++found;
      epipolar_px.push_back(m.epipolar_angle_rad * cam1_->sensor.intrinsics.fx);
      disparity.push_back((*features)[i].pixel.x - m.pixel_right.x);
    }
  }
  std::printf(
      "[ euroc stereo ] %zu of %zu matched; epipolar residual median %.2f px; disparity "
      "median %.1f px\n",
      found, total, Median(epipolar_px), Median(disparity));
  EXPECT_GT(static_cast<double>(found), 0.6 * static_cast<double>(total));
  EXPECT_LT(Median(epipolar_px), 0.6);
  // The room is 2-6 m away and the baseline 11 cm: disparities of ~10-30 px, right image left.
  EXPECT_GT(Median(disparity), 5.0);
  EXPECT_LT(Median(disparity), 60.0);
}

}  // namespace
}  // namespace exo::pipeline
