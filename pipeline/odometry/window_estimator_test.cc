// The estimator alone, on synthetic observations with exact geometry: a walking trajectory from
// the simulator's gait model, landmarks on the walls of a room, two cameras (one with depth), the
// simulator's IMU. This isolates the back end from feature tracking: its errors here are the
// estimator's own.
#include "pipeline/odometry/window_estimator.h"

#include <random>

#include <gtest/gtest.h>

#include "core/status_testing.h"
#include "eval/rpe.h"
#include "sim/gait.h"
#include "sim/imu_model.h"

namespace exo::pipeline {
namespace {

struct SyntheticCamera {
  core::SE3 T_body_camera;
  double focal_px = 300.0;
  int width = 640, height = 480;
  bool depth = false;
};

class SyntheticWorld {
 public:
  SyntheticWorld() : rng_(3) {
    // A 10 x 8 x 3 m room around the route: points on the walls, floor and ceiling.
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int i = 0; i < 6000; ++i) {
      Eigen::Vector3d p(-3 + 10 * u(rng_), -3 + 8 * u(rng_), 3 * u(rng_));
      switch (i % 6) {
        case 0:
          p.x() = -3;
          break;
        case 1:
          p.x() = 7;
          break;
        case 2:
          p.y() = -3;
          break;
        case 3:
          p.y() = 5;
          break;
        case 4:
          p.z() = 0;
          break;
        default:
          p.z() = 3;
          break;
      }
      points_.push_back(p);
    }
    // Forward-looking camera (z along body x) and a depth camera looking forward-left, both
    // pitched down a little as on a thigh.
    const Eigen::Matrix3d forward = (Eigen::Matrix3d() << 0, 0, 1, -1, 0, 0, 0, -1, 0).finished();
    cameras_.push_back({core::SE3(Eigen::Quaterniond(forward), Eigen::Vector3d(0.1, 0.05, 0))});
    const Eigen::Matrix3d left =
        Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitZ()).toRotationMatrix() * forward;
    cameras_.push_back(
        {core::SE3(Eigen::Quaterniond(left), Eigen::Vector3d(0.1, 0.1, 0)), 300.0, 640, 480, true});
  }

  std::vector<EstimatorCamera> EstimatorCameras() const {
    std::vector<EstimatorCamera> out;
    for (const SyntheticCamera& c : cameras_) out.push_back({c.T_body_camera, c.focal_px, 1.0});
    return out;
  }

  // Observations of every camera from body pose T_world_body, with pixel noise (sigma 0.5 px)
  // and depth noise; at most 150 per camera.
  std::vector<CameraObservations> Observe(const core::SE3& T_world_body, bool blind = false) {
    return ObserveFrom(std::vector<core::SE3>(cameras_.size(), T_world_body), blind);
  }
  // The same with camera c seeing from body pose T_world_body[c] (cameras on other clocks).
  std::vector<CameraObservations> ObserveFrom(const std::vector<core::SE3>& T_world_body,
                                              bool blind = false) {
    std::vector<CameraObservations> out;
    std::normal_distribution<double> noise(0.0, 0.5);
    for (size_t c = 0; c < cameras_.size(); ++c) {
      const SyntheticCamera& cam = cameras_[c];
      CameraObservations obs{static_cast<int>(c), {}};
      const core::SE3 T_camera_world = (T_world_body[c] * cam.T_body_camera).Inverse();
      for (size_t i = 0; i < points_.size() && obs.features.size() < 150 && !blind; ++i) {
        const Eigen::Vector3d p = T_camera_world * points_[i];
        if (p.z() < 0.3 || p.norm() > 7.0) continue;
        const double u = cam.focal_px * p.x() / p.z(), v = cam.focal_px * p.y() / p.z();
        if (std::abs(u) > cam.width / 2.0 || std::abs(v) > cam.height / 2.0) continue;
        FeatureObservation f;
        f.landmark_id = static_cast<int64_t>(i);
        f.bearing =
            Eigen::Vector3d((u + noise(rng_)) / cam.focal_px, (v + noise(rng_)) / cam.focal_px, 1.0)
                .normalized();
        if (cam.depth) f.depth_m = p.z() * (1.0 + 0.002 * noise(rng_));
        obs.features.push_back(f);
      }
      out.push_back(std::move(obs));
    }
    return out;
  }

 private:
  std::mt19937 rng_;
  std::vector<Eigen::Vector3d> points_;
  std::vector<SyntheticCamera> cameras_;
};

struct SimulatedRun {
  core::Trajectory estimate, truth;
  std::vector<EstimatorState> states;
};

// How the depth camera (camera 1) is timed: with the state (0), or `offset_s` before it, its
// observations attached to the state with the body's motion between the two (or without it).
struct CaptureTiming {
  double offset_s = 0.0;
  bool with_motion = true;
};

// Walks an L-shaped route for `duration_s`, 20 frames/s; `blind_frames` see nothing; IMU samples
// in (gap_from_s, gap_to_s) are withheld.
SimulatedRun Simulate(bool use_imu, double duration_s, std::pair<int, int> blind_frames = {-1, -1},
                      std::pair<double, double> imu_gap = {-1, -1}, CaptureTiming timing = {}) {
  auto gait = sim::GaitTrajectory::Create({{0, 0, 0}, {3, 0, 0}, {3, 2, 0}});
  EXO_EXPECT_OK(gait);
  sim::ImuSimOptions imu_options;
  imu_options.seed = 5;
  const std::vector<core::ImuSample> imu = sim::SimulateImu(*gait, imu_options);
  SyntheticWorld world;
  WindowEstimatorOptions options;
  options.use_imu = use_imu;
  options.imu_noise = imu_options.noise;
  options.gravity_m_s2 = sim::kGravity_m_s2;
  WindowEstimator estimator(world.EstimatorCameras(), options);
  SimulatedRun run;
  size_t next_imu = 0;
  const int frames = static_cast<int>(duration_s * 20);
  for (int k = 0; k < frames; ++k) {
    const double t = 0.05 * k + 0.5;
    while (next_imu < imu.size() && imu[next_imu].timestamp_s <= t + 0.02) {
      const double ts = imu[next_imu].timestamp_s;
      if (use_imu && !(ts > imu_gap.first && ts < imu_gap.second)) {
        estimator.AddImu(imu[next_imu]);
      }
      ++next_imu;
    }
    const core::SE3 truth = gait->Evaluate(t).T_world_body;
    const core::SE3 truth_capture = gait->Evaluate(t - timing.offset_s).T_world_body;
    const bool blind = k >= blind_frames.first && k <= blind_frames.second;
    std::vector<CameraObservations> observations = world.ObserveFrom({truth, truth_capture}, blind);
    if (timing.with_motion) observations[1].T_state_capture = truth.Inverse() * truth_capture;
    EstimatorState state = estimator.AddFrame(t, observations);
    run.estimate.push_back({t, state.T_world_body});
    run.truth.push_back({t, truth});
    run.states.push_back(state);
  }
  return run;
}

TEST(WindowEstimatorTest, DepthAndImuGiveCentimetreDriftPerMetre) {
  const SimulatedRun run = Simulate(/*use_imu=*/true, 6.0);
  auto rpe = eval::ComputeRpeAtDistance(run.truth, run.estimate, 1.0);
  EXO_ASSERT_OK(rpe);
  // Issue 5 target for the whole system: <= 0.03 m at 1 m; with exact data association the back
  // end alone must do clearly better.
  EXPECT_LT(rpe->translation_m.rmse, 0.02);
  for (const EstimatorState& s : run.states) EXPECT_FALSE(s.degraded) << s.degraded_reason;
}

// A depth camera on its own clock: its image 30 ms before the state, attached to it with the
// body's motion in between, gives the accuracy of one taken with the state; without the motion
// the state is pulled by the 30 ms of walking.
TEST(WindowEstimatorTest, AnImageTakenBeforeItsStateIsMovedToItByTheBodysMotion) {
  const auto rpe = [](const SimulatedRun& run) {
    auto r = eval::ComputeRpeAtDistance(run.truth, run.estimate, 1.0);
    EXO_EXPECT_OK(r);
    return r.ok() ? r->translation_m.rmse : 1e9;
  };
  const double together = rpe(Simulate(true, 6.0));
  const double attached = rpe(Simulate(true, 6.0, {-1, -1}, {-1, -1}, {0.03, true}));
  const double unmoved = rpe(Simulate(true, 6.0, {-1, -1}, {-1, -1}, {0.03, false}));
  // The bound of DepthAndImuGiveCentimetreDriftPerMetre; and the motion must matter.
  EXPECT_LT(attached, 0.02);
  EXPECT_LT(attached, 1.5 * together + 0.002);
  EXPECT_GT(unmoved, 2 * attached) << "together " << together << ", attached " << attached;
}

TEST(WindowEstimatorTest, VisualOnlyWithDepthTracks) {
  const SimulatedRun run = Simulate(/*use_imu=*/false, 4.0);
  auto rpe = eval::ComputeRpeAtDistance(run.truth, run.estimate, 1.0);
  EXO_ASSERT_OK(rpe);
  EXPECT_LT(rpe->translation_m.rmse, 0.03);
}

TEST(WindowEstimatorTest, BlindFramesAreCarriedByTheImuAndRecover) {
  const SimulatedRun run = Simulate(true, 3.5, {40, 45});
  for (int k = 40; k <= 45; ++k) {
    EXPECT_TRUE(run.states[k].degraded);
    EXPECT_NE(run.states[k].degraded_reason.find("few features"), std::string::npos);
  }
  EXPECT_FALSE(run.states[50].degraded) << run.states[50].degraded_reason;
  // Six frames (0.3 s) on the IMU alone: the motion since the last seeing frame stays within a
  // few centimetres of the truth, during the blind spell and after.
  const auto relative = [](const core::Trajectory& t, int a, int b) {
    return t[a].T_world_body.Inverse() * t[b].T_world_body;
  };
  for (int k = 40; k < 60; ++k) {
    const core::SE3 error = relative(run.truth, 39, k).Inverse() * relative(run.estimate, 39, k);
    EXPECT_LT(error.translation().norm(), 0.05) << k;
  }
}

TEST(WindowEstimatorTest, ImuGapIsReportedAndVisionCarriesOn) {
  const SimulatedRun run = Simulate(true, 3.5, {-1, -1}, {2.0, 2.4});
  bool reported = false;
  for (const EstimatorState& s : run.states) {
    if (s.degraded_reason.find("IMU") != std::string::npos) reported = true;
  }
  EXPECT_TRUE(reported);
  EXPECT_FALSE(run.states.back().degraded) << run.states.back().degraded_reason;
  auto rpe = eval::ComputeRpeAtDistance(run.truth, run.estimate, 1.0);
  EXO_ASSERT_OK(rpe);
  EXPECT_LT(rpe->translation_m.rmse, 0.05);
}

}  // namespace
}  // namespace exo::pipeline
