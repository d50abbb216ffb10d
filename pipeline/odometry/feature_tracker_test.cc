#include "pipeline/odometry/feature_tracker.h"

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

#include <time.h>

#include "core/status_testing.h"
#include "pipeline/odometry/internal/tracking_test_data.h"
#include "pipeline/odometry/stereo_matcher.h"

namespace exo::pipeline {
namespace {

using namespace testing_data;

// ---------------------------------------------------------------------------------------------

TEST(FeatureTrackerTest, TracksAgreeWithGroundTruthOnTheFisheyeCameras) {
  const SimWalk& walk = Walk();
  std::printf("[ sim ] rendered the walk in %.1f s; peak body rate %.1f rad/s\n", walk.render_s,
              walk.peak_rate_rad_s);
  // The thigh's gait reaches several rad/s (paper Fig. 3: up to ~5 rad/s).
  EXPECT_GT(walk.peak_rate_rad_s, 2.5);
  for (const int c : {0, 2}) {
    SCOPED_TRACE("cam" + std::to_string(c));
    const TrackRun& run = walk.Run(c, /*gyro_prior=*/true);
    const std::vector<SimFrame>& frames = walk.frames[static_cast<size_t>(c)];
    std::map<int64_t, TrackedFeature> previous;
    // First observation of each feature: frame index and bearing, for the accumulated drift.
    std::map<int64_t, std::pair<size_t, Eigen::Vector3d>> first;
    std::vector<double> step_errors, drift_errors, counts;
    size_t unhit = 0, on_edge_bad = 0;
    for (size_t k = 0; k < frames.size(); ++k) {
      const std::vector<TrackedFeature>& features = run.features[k];
      if (k > 0) counts.push_back(CountTracked(features));
      std::map<int64_t, TrackedFeature> current;
      for (const TrackedFeature& f : features) {
        current[f.id] = f;
        EXPECT_NEAR(f.bearing.norm(), 1.0, 1e-9);
        if (f.track_length == 1) {
          first[f.id] = {k, f.bearing};
          continue;
        }
        const auto prev = previous.find(f.id);
        ASSERT_NE(prev, previous.end());
        EXPECT_EQ(prev->second.track_length + 1, f.track_length);
        // Frame-to-frame: the previous observation's surface point, projected with the true
        // relative pose.
        const auto uv = walk.Transfer(frames[k - 1], prev->second.bearing, c, frames[k]);
        if (!uv) {
          ++unhit;
          continue;
        }
        const double error = (*uv - Eigen::Vector2d(f.pixel.x, f.pixel.y)).norm();
        step_errors.push_back(error);
        if (error > 2.0 && walk.OnDepthEdge(c, frames[k - 1], prev->second.pixel)) {
          ++on_edge_bad;
        }
        const auto& [k0, bearing0] = first.at(f.id);
        const auto uv0 = walk.Transfer(frames[k0], bearing0, c, frames[k]);
        if (uv0 && f.track_length >= 10) {
          drift_errors.push_back((*uv0 - Eigen::Vector2d(f.pixel.x, f.pixel.y)).norm());
        }
      }
      previous = std::move(current);
    }
    const double median = Median(step_errors);
    const double within_2px = FractionBelow(step_errors, 2.0);
    const size_t beyond_2px =
        step_errors.size() - static_cast<size_t>(std::llround(within_2px * step_errors.size()));
    std::printf(
        "[ cam%d ] frame-to-frame error: median %.3f px, %.1f%% < 1 px, %.1f%% < 2 px (%zu "
        "tracks, %zu of the %zu beyond 2 px on depth edges, %zu occluded); drift since the "
        "first frame at track length >= 10: median %.2f px, %.0f%% < 2 px (%zu)\n",
        c, median, 100 * FractionBelow(step_errors, 1.0), 100 * within_2px, step_errors.size(),
        on_edge_bad, beyond_2px, unhit, Median(drift_errors),
        100 * FractionBelow(drift_errors, 2.0), drift_errors.size());
    ASSERT_GT(step_errors.size(), 1000u);
    // Brief's targets: median below 0.5 px and more than 90% of tracks within 2 px.
    EXPECT_LT(median, 0.5);
    EXPECT_GT(within_2px, 0.9);
  }
}

TEST(FeatureTrackerTest, EnoughTracksWhileWalkingAndTheGyroPriorHelps) {
  const SimWalk& walk = Walk();
  for (const int c : {0, 2}) {
    std::vector<double> with_prior, without_prior;
    int lost_with = 0, lost_without = 0;
    for (const bool use_prior : {true, false}) {
      const TrackRun& run = walk.Run(c, use_prior);
      for (size_t k = 1; k < run.features.size(); ++k) {
        (use_prior ? with_prior : without_prior).push_back(CountTracked(run.features[k]));
        const TrackStats& s = run.stats[k];
        (use_prior ? lost_with : lost_without) += s.lost_klt + s.lost_fb + s.lost_ransac;
      }
    }
    std::printf(
        "[ cam%d ] tracked per frame with gyro prior: median %.0f, min %.0f (%d lost in KLT, "
        "forward-backward or RANSAC); without: median %.0f, min %.0f (%d lost)\n",
        c, Median(with_prior), *std::min_element(with_prior.begin(), with_prior.end()), lost_with,
        Median(without_prior), *std::min_element(without_prior.begin(), without_prior.end()),
        lost_without);
    // Brief: median >= 80 tracked features per frame on the fisheye cameras while walking.
    EXPECT_GE(Median(with_prior), 80) << "cam" << c;
    EXPECT_GE(*std::min_element(with_prior.begin(), with_prior.end()), 80) << "cam" << c;
    EXPECT_LE(lost_with, lost_without) << "cam" << c;
  }
}

TEST(FeatureTrackerTest, BlackFrameDropsFeaturesAndTrackingRecovers) {
  const SimWalk& walk = Walk();
  const auto& frames = walk.frames[0];
  const core::CameraIntrinsics& intrinsics = walk.rig.cameras[0].intrinsics;
  cv::Mat noisy_black(frames[0].grey.size(), CV_8UC1, cv::Scalar(0));
  std::mt19937_64 rng(5);
  sim::AddImageNoise(noisy_black, 2.0, rng);
  const std::vector<std::pair<std::string, cv::Mat>> blanks = {
      {"black", cv::Mat::zeros(frames[0].grey.size(), CV_8UC1)},
      {"black with read noise", noisy_black},
      {"flat grey", cv::Mat(frames[0].grey.size(), CV_8UC1, cv::Scalar(128))}};
  constexpr size_t kBlank = 10;
  for (const auto& [name, blank] : blanks) {
    SCOPED_TRACE(name);
    auto tracker = MakeTracker(intrinsics);
    ASSERT_NE(tracker, nullptr);
    std::vector<int> total(frames.size()), tracked(frames.size());
    std::set<int64_t> before;
    int continued = 0;
    bool dropout = false;
    for (size_t k = 0; k < kBlank + 4; ++k) {
      std::optional<Eigen::Matrix3d> prior;
      if (k > 0) prior = walk.GyroPrior(0, k);
      auto features = tracker->Track(k == kBlank ? blank : frames[k].grey, frames[k].t_s, prior);
      EXO_ASSERT_OK(features);
      total[k] = static_cast<int>(features->size());
      tracked[k] = CountTracked(*features);
      if (k == kBlank) dropout = tracker->last_stats().dropout;
      if (k == kBlank - 1) {
        for (const TrackedFeature& f : *features) before.insert(f.id);
      }
      if (k == kBlank + 1) {
        for (const TrackedFeature& f : *features) continued += before.count(f.id) ? 1 : 0;
      }
    }
    std::printf(
        "[ %s ] features before %d, blank %d, after %d/%d/%d (tracked %d/%d/%d, %d ids "
        "carried across the blank)\n",
        name.c_str(), total[kBlank - 1], total[kBlank], total[kBlank + 1], total[kBlank + 2],
        total[kBlank + 3], tracked[kBlank + 1], tracked[kBlank + 2], tracked[kBlank + 3],
        continued);
    EXPECT_LE(total[kBlank], 5);
    EXPECT_TRUE(dropout);
    // Recovered within 2 frames: as many features as before, most of them tracked.
    EXPECT_GE(total[kBlank + 2], 0.9 * total[kBlank - 1]);
    EXPECT_GE(tracked[kBlank + 2], 80);
  }
}

TEST(FeatureTrackerTest, StartsOnABlackFrameAndPicksUpWhenTextureAppears) {
  const SimWalk& walk = Walk();
  auto tracker = MakeTracker(walk.rig.cameras[0].intrinsics);
  ASSERT_NE(tracker, nullptr);
  const cv::Mat black = cv::Mat::zeros(walk.frames[0][0].grey.size(), CV_8UC1);
  for (int k = 0; k < 3; ++k) {
    auto features = tracker->Track(black, 0.1 * k, std::nullopt);
    EXO_ASSERT_OK(features);
    EXPECT_TRUE(features->empty());
  }
  auto first = tracker->Track(walk.frames[0][1].grey, 1.0, std::nullopt);
  EXO_ASSERT_OK(first);
  EXPECT_GE(first->size(), 150u);
  auto second = tracker->Track(walk.frames[0][2].grey, 1.05, walk.GyroPrior(0, 2));
  EXO_ASSERT_OK(second);
  EXPECT_GE(CountTracked(*second), 100);
}

TEST(FeatureTrackerTest, ALongBlackoutForgetsTheOldFeatures) {
  const SimWalk& walk = Walk();
  auto tracker = MakeTracker(walk.rig.cameras[0].intrinsics);  // max_dropout_frames = 2.
  ASSERT_NE(tracker, nullptr);
  const auto& frames = walk.frames[0];
  const cv::Mat black = cv::Mat::zeros(frames[0].grey.size(), CV_8UC1);
  auto before = tracker->Track(frames[0].grey, frames[0].t_s, std::nullopt);
  EXO_ASSERT_OK(before);
  int64_t max_id = 0;
  for (const TrackedFeature& f : *before) max_id = std::max(max_id, f.id);
  for (size_t k = 1; k <= 3; ++k) {
    auto blank = tracker->Track(black, frames[k].t_s, std::nullopt);
    EXO_ASSERT_OK(blank);
    EXPECT_TRUE(blank->empty());
    EXPECT_EQ(tracker->last_stats().dropout, k <= 2) << k;  // The third one resets.
  }
  auto after = tracker->Track(frames[4].grey, frames[4].t_s, std::nullopt);
  EXO_ASSERT_OK(after);
  EXPECT_GE(after->size(), 150u);
  for (const TrackedFeature& f : *after) {
    EXPECT_GT(f.id, max_id);
    EXPECT_EQ(f.track_length, 1);
  }
}

TEST(FeatureTrackerTest, SmallAndOddSizedImages) {
  // Fewer pyramid levels than asked for, no half-resolution level to detect on at 9 x 7.
  for (const auto& [width, height] : {std::pair{33, 21}, std::pair{9, 7}}) {
    const auto intrinsics =
        core::CameraIntrinsics::Pinhole(width, height, 30.0, 30.0, width / 2.0, height / 2.0);
    FeatureTrackerOptions options;
    options.border_px = 2;
    auto tracker = MakeTracker(intrinsics, options);
    ASSERT_NE(tracker, nullptr);
    cv::Mat image(height, width, CV_8UC1);
    cv::RNG rng(3);
    for (int k = 0; k < 3; ++k) {
      rng.fill(image, cv::RNG::UNIFORM, 0, 256);
      auto features = tracker->Track(image, k, Eigen::Matrix3d::Identity());
      EXO_ASSERT_OK(features);
      for (const TrackedFeature& f : *features) {
        EXPECT_TRUE(tracker->camera().IsInImage({f.pixel.x, f.pixel.y}));
      }
      auto matches =
          MatchStereo(*features, image, image,
                      core::SE3(Eigen::Quaterniond::Identity(), {0.1, 0, 0}), intrinsics);
      EXO_ASSERT_OK(matches);
    }
  }
}
TEST(FeatureTrackerTest, MaskKeepsFeaturesOut) {
  const SimWalk& walk = Walk();
  const core::CameraIntrinsics& intrinsics = walk.rig.cameras[0].intrinsics;
  FeatureTrackerOptions options;
  options.mask = cv::Mat(intrinsics.height, intrinsics.width, CV_8UC1, cv::Scalar(255));
  options.mask.colRange(0, intrinsics.width / 2).setTo(0);  // Left half unusable.
  auto tracker = MakeTracker(intrinsics, options);
  ASSERT_NE(tracker, nullptr);
  for (size_t k = 0; k < 8; ++k) {
    auto features = tracker->Track(walk.frames[0][k].grey, walk.frames[0][k].t_s,
                                   k > 0 ? std::optional(walk.GyroPrior(0, k)) : std::nullopt);
    EXO_ASSERT_OK(features);
    EXPECT_GT(features->size(), 60u);
    for (const TrackedFeature& f : *features) {
      EXPECT_GE(cvRound(f.pixel.x), intrinsics.width / 2) << "frame " << k;
    }
  }
}

TEST(FeatureTrackerTest, FeaturesAreSpreadAndUnique) {
  const SimWalk& walk = Walk();
  FeatureTrackerOptions options;
  auto tracker = MakeTracker(walk.rig.cameras[2].intrinsics, options);
  ASSERT_NE(tracker, nullptr);
  std::set<int64_t> ids_seen;
  int64_t last_max_id = -1;
  for (size_t k = 0; k < 10; ++k) {
    auto features = tracker->Track(walk.frames[2][k].grey, walk.frames[2][k].t_s,
                                   k > 0 ? std::optional(walk.GyroPrior(2, k)) : std::nullopt);
    EXO_ASSERT_OK(features);
    EXPECT_LE(static_cast<int>(features->size()), options.max_features);
    std::set<int64_t> ids;
    for (size_t i = 0; i < features->size(); ++i) {
      const TrackedFeature& f = (*features)[i];
      EXPECT_TRUE(ids.insert(f.id).second);
      if (f.track_length == 1) {
        EXPECT_GT(f.id, last_max_id);  // New ids are never reused.
        EXPECT_FALSE(ids_seen.count(f.id));
      }
      for (size_t j = 0; j < i; ++j) {
        const cv::Point2f d = f.pixel - (*features)[j].pixel;
        EXPECT_GE(std::sqrt(d.dot(d)), options.min_distance_px - 1.0);
      }
    }
    for (const TrackedFeature& f : *features) {
      ids_seen.insert(f.id);
      last_max_id = std::max(last_max_id, f.id);
    }
  }
  // Spread: features in most 96 px cells of the first frame's grid.
  auto fresh = MakeTracker(walk.rig.cameras[2].intrinsics, options);
  auto features = fresh->Track(walk.frames[2][0].grey, 0.0, std::nullopt);
  EXO_ASSERT_OK(features);
  EXPECT_EQ(static_cast<int>(features->size()), options.max_features);
  std::set<int> cells;
  for (const TrackedFeature& f : *features) {
    cells.insert(static_cast<int>(f.pixel.y / 96) * 8 + static_cast<int>(f.pixel.x / 96));
  }
  EXPECT_GE(cells.size(), 28u);  // Of 5 x 7 = 35 cells.
}

TEST(FeatureTrackerTest, RejectsBadInput) {
  const SimWalk& walk = Walk();
  const core::CameraIntrinsics& intrinsics = walk.rig.cameras[0].intrinsics;
  auto tracker = MakeTracker(intrinsics);
  ASSERT_NE(tracker, nullptr);
  const cv::Mat& grey = walk.frames[0][0].grey;
  EXPECT_EQ(tracker->Track(cv::Mat(), 0.0, std::nullopt).status().code(),
            StatusCode::kInvalidArgument);
  auto wrong_size = tracker->Track(cv::Mat(480, 640, CV_8UC1, cv::Scalar(0)), 0.0, std::nullopt);
  EXPECT_EQ(wrong_size.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(wrong_size.status().message().find("640x480"), std::string::npos)
      << wrong_size.status().message();
  cv::Mat colour;
  cv::cvtColor(grey, colour, cv::COLOR_GRAY2BGR);
  EXPECT_FALSE(tracker->Track(colour, 0.0, std::nullopt).ok());
  EXPECT_FALSE(tracker->Track(grey, std::nan(""), std::nullopt).ok());
  EXO_ASSERT_OK(tracker->Track(grey, 1.0, std::nullopt));
  EXPECT_FALSE(tracker->Track(grey, 1.0, std::nullopt).ok());  // Not increasing.
  EXPECT_FALSE(tracker->Track(grey, 2.0, Eigen::Matrix3d::Constant(0.5)).ok());
  // Errors leave the state alone.
  EXPECT_GE(tracker->features().size(), 150u);
  auto again = tracker->Track(grey, 1.1, Eigen::Matrix3d::Identity());
  EXO_ASSERT_OK(again);
  EXPECT_GE(CountTracked(*again), 150);

  FeatureTrackerOptions bad;
  bad.klt_window_px = 20;
  EXPECT_FALSE(FeatureTracker::Create(intrinsics, bad).ok());
  bad = FeatureTrackerOptions();
  bad.mask = cv::Mat(10, 10, CV_8UC1);
  EXPECT_FALSE(FeatureTracker::Create(intrinsics, bad).ok());
  core::CameraIntrinsics no_size = intrinsics;
  no_size.width = 0;
  EXPECT_FALSE(FeatureTracker::Create(no_size, {}).ok());
}

TEST_F(EurocTest, TracksTwentyFramesAndPassesRansac) {
  const core::CameraIntrinsics& intrinsics = cam0_->sensor.intrinsics;
  EXPECT_EQ(intrinsics.model, core::CameraModelType::kPinholeRadTan);
  auto tracker = MakeTracker(intrinsics);
  ASSERT_NE(tracker, nullptr);
  std::map<int64_t, cv::Point2f> first_pixel;
  std::vector<TrackedFeature> last;
  int lost_ransac = 0, tracked_total = 0;
  for (size_t k = 0; k < 20; ++k) {
    auto grey = LoadGreyImage(*cam0_, k);
    EXO_ASSERT_OK(grey);
    auto features = tracker->Track(*grey, cam0_->frames[k].timestamp_s,
                                   k > 0 ? std::optional(GyroPrior(k)) : std::nullopt);
    EXO_ASSERT_OK(features);
    const TrackStats& stats = tracker->last_stats();
    if (k == 0) {
      EXPECT_GE(features->size(), 120u);
      for (const TrackedFeature& f : *features) first_pixel[f.id] = f.pixel;
    } else {
      EXPECT_GE(CountTracked(*features), 110) << "frame " << k;
      lost_ransac += stats.lost_ransac;
      tracked_total += stats.tracked;
    }
    last = *features;
  }
  // The features that lived through all 20 frames fit one essential matrix by OpenCV's own
  // estimator (an independent check; fine here, EuRoC is pinhole).
  std::vector<cv::Point2f> p0, p19;
  for (const TrackedFeature& f : last) {
    if (f.track_length < 20) continue;
    p0.push_back(first_pixel.at(f.id));
    p19.push_back(f.pixel);
  }
  std::printf("[ euroc ] %zu features lived 20 frames; RANSAC rejected %d of %d tracks\n",
              p0.size(), lost_ransac, tracked_total + lost_ransac);
  ASSERT_GE(p0.size(), 80u);
  EXPECT_LT(lost_ransac, 0.05 * tracked_total);
  const cv::Matx33d K(intrinsics.fx, 0, intrinsics.cx, 0, intrinsics.fy, intrinsics.cy, 0, 0, 1);
  std::vector<cv::Point2f> n0, n19;
  cv::undistortPoints(p0, n0, K, intrinsics.distortion);
  cv::undistortPoints(p19, n19, K, intrinsics.distortion);
  cv::Mat inliers;
  const cv::Mat E = cv::findEssentialMat(n0, n19, 1.0, cv::Point2d(0, 0), cv::RANSAC, 0.999,
                                         1.0 / intrinsics.fx, inliers);
  ASSERT_FALSE(E.empty());
  EXPECT_GT(cv::countNonZero(inliers), 0.95 * static_cast<double>(p0.size()));
}

// ---------------------------------------------------------------------------------------------
// Speed on one core (cv::setNumThreads(1)): the rig's 480x640 fisheye (the pixel count of
// 640x480) and EuRoC's 752x480. Thread CPU time is reported beside wall time because the machine
// may be shared; no bound is asserted (flaky under load, meaningless under sanitizers).

double ThreadCpuMs() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
}

struct Timings {
  std::vector<double> cpu_ms, wall_ms;
  template <typename F>
  void Time(const F& f) {
    const double cpu = ThreadCpuMs();
    const auto wall = std::chrono::steady_clock::now();
    f();
    wall_ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - wall).count());
    cpu_ms.push_back(ThreadCpuMs() - cpu);
  }
  std::string Summary() const {
    std::vector<double> c = cpu_ms, w = wall_ms;
    std::sort(c.begin(), c.end());
    std::sort(w.begin(), w.end());
    char text[160];
    std::snprintf(text, sizeof(text),
                  "CPU median %.2f ms, p90 %.2f ms, max %.2f ms (wall median %.2f ms)",
                  c[c.size() / 2], c[c.size() * 9 / 10], c.back(), w[w.size() / 2]);
    return text;
  }
};

TEST(FeatureTrackerSpeed, TimePerCallOnOneCore) {
  const SimWalk& walk = Walk();
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  auto tracker = MakeTracker(walk.rig.cameras[0].intrinsics);
  const core::SE3 T_left_right =
      walk.rig.cameras[0].T_body_sensor.Inverse() * walk.rig.cameras[1].T_body_sensor;
  Timings track, stereo;
  for (int repeat = 0; repeat < 2; ++repeat) {
    tracker->Reset();
    for (size_t k = 0; k < walk.frames[0].size(); ++k) {
      StatusOr<std::vector<TrackedFeature>> features = std::vector<TrackedFeature>();
      const std::optional<Eigen::Matrix3d> prior =
          k > 0 ? std::optional(walk.GyroPrior(0, k)) : std::nullopt;
      const auto call = [&] {
        features = tracker->Track(walk.frames[0][k].grey, walk.frames[0][k].t_s, prior);
      };
      if (k == 0) {
        call();  // Detection only.
      } else {
        track.Time(call);
      }
      EXO_ASSERT_OK(features);
      if (k % kStereoEvery != 0) continue;
      stereo.Time([&] {
        ASSERT_TRUE(MatchStereo(*features, walk.frames[0][k].grey, walk.frames[1][k].grey,
                                T_left_right, walk.rig.cameras[1].intrinsics)
                        .ok());
      });
    }
  }
  std::printf("[ speed ] 480x640 fisheye, 1 thread: Track() %s\n", track.Summary().c_str());
  std::printf("[ speed ] 480x640 fisheye, 1 thread: MatchStereo() %s\n", stereo.Summary().c_str());

  const std::string dir = std::string(EXO_SHARED_DATA_DIR) + "/euroc-v101-micro";
  if (std::filesystem::exists(dir)) {
    auto sequence = OpenSequence(dir);
    EXO_ASSERT_OK(sequence);
    const SensorStream* cam0 = sequence->Find("cam0");
    auto euroc = MakeTracker(cam0->sensor.intrinsics);
    Timings timings;
    for (size_t k = 0; k < 20; ++k) {
      auto grey = LoadGreyImage(*cam0, k);
      EXO_ASSERT_OK(grey);
      const auto call = [&] {
        EXO_ASSERT_OK(euroc->Track(*grey, cam0->frames[k].timestamp_s, std::nullopt));
      };
      if (k == 0) {
        call();
      } else {
        timings.Time(call);
      }
    }
    std::printf("[ speed ] EuRoC 752x480, 1 thread: Track() %s\n", timings.Summary().c_str());
  }
  cv::setNumThreads(threads);
}

}  // namespace
}  // namespace exo::pipeline
