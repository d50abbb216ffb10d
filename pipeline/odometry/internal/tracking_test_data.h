// Test data shared by the tracker and stereo matcher tests: a short simulated walk rendered once
// per test binary (the rig's three fisheye cameras and a noisy IMU, with ground-truth geometry),
// the EuRoC V1_01 micro sequence as a fixture, and small statistics helpers.
#ifndef EXO_PIPELINE_ODOMETRY_INTERNAL_TRACKING_TEST_DATA_H_
#define EXO_PIPELINE_ODOMETRY_INTERNAL_TRACKING_TEST_DATA_H_

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "core/se3.h"
#include "core/status_testing.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/odometry/feature_tracker.h"
#include "sim/gait.h"
#include "sim/imu_model.h"
#include "sim/renderer.h"
#include "sim/rig.h"
#include "sim/scene.h"
#include "sim/sensor_noise.h"

namespace exo::pipeline::testing_data {

inline double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

inline double FractionBelow(const std::vector<double>& v, double limit) {
  if (v.empty()) return 0.0;
  return static_cast<double>(
             std::count_if(v.begin(), v.end(), [&](double x) { return x < limit; })) /
         static_cast<double>(v.size());
}

inline int CountTracked(const std::vector<TrackedFeature>& features) {
  return static_cast<int>(
      std::count_if(features.begin(), features.end(),
                    [](const TrackedFeature& f) { return f.track_length >= 2; }));
}

// R_body0_body1 from gyro samples over [t0, t1] (trapezoidal rate, piecewise constant).
inline Eigen::Matrix3d IntegrateGyro(const std::vector<core::ImuSample>& imu, double t0,
                                     double t1) {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (size_t i = 0; i + 1 < imu.size(); ++i) {
    const double a = std::max(t0, imu[i].timestamp_s);
    const double b = std::min(t1, imu[i + 1].timestamp_s);
    if (b <= a) continue;
    const Eigen::Vector3d w = 0.5 * (imu[i].gyro_rad_s + imu[i + 1].gyro_rad_s);
    q = q * core::ExpSO3(w * (b - a));
  }
  return q.normalized().toRotationMatrix();
}

// ---------------------------------------------------------------------------------------------
// A short walk through the simulated flat, rendered once for all tests: the rig's three fisheye
// cameras (cam0/cam1 front stereo, cam2 lateral) at 20 Hz, with read noise, and a noisy IMU.

struct SimFrame {
  double t_s = 0.0;
  core::SE3 T_world_cam;
  cv::Mat grey;
};

// One tracker's output over the walk.
struct TrackRun {
  std::vector<std::vector<TrackedFeature>> features;  // Per frame.
  std::vector<TrackStats> stats;
};

struct SimWalk {
  sim::SceneGeometry geometry;
  std::unique_ptr<sim::Raycaster> raycaster;
  sim::RigSpec rig;
  std::vector<std::unique_ptr<core::CameraModel>> cameras;  // cam0, cam1, cam2.
  std::vector<std::vector<SimFrame>> frames;                // [camera][frame].
  std::vector<core::ImuSample> imu;
  double peak_rate_rad_s = 0.0;  // Largest body angular rate over the frames.
  double render_s = 0.0;

  // The gyro's rotation prediction R_prev_cur for camera c between frames k - 1 and k.
  Eigen::Matrix3d GyroPrior(int c, size_t k) const {
    const Eigen::Matrix3d R_body_cam =
        rig.cameras[static_cast<size_t>(c)].T_body_sensor.RotationMatrix();
    const Eigen::Matrix3d R_b0_b1 = IntegrateGyro(imu, frames[0][k - 1].t_s, frames[0][k].t_s);
    return R_body_cam.transpose() * R_b0_b1 * R_body_cam;
  }

  std::optional<sim::RayHit> Hit(const SimFrame& frame, const Eigen::Vector3d& bearing) const {
    return raycaster->Cast(frame.T_world_cam.translation(),
                           frame.T_world_cam.RotationMatrix() * bearing, 30.0);
  }

  // Where the surface point seen along `bearing` in `from` appears in `to` (camera c_to);
  // nullopt when nothing is hit, it does not project or it is occluded in `to`.
  std::optional<Eigen::Vector2d> Transfer(const SimFrame& from, const Eigen::Vector3d& bearing,
                                          int c_to, const SimFrame& to) const {
    const auto hit = Hit(from, bearing);
    if (!hit) return std::nullopt;
    Eigen::Vector2d uv;
    if (!cameras[static_cast<size_t>(c_to)]->Project(to.T_world_cam.Inverse() * hit->point_world,
                                                     &uv)) {
      return std::nullopt;
    }
    const Eigen::Vector3d o_to = to.T_world_cam.translation();
    const double range = (hit->point_world - o_to).norm();
    const auto seen = raycaster->Cast(o_to, (hit->point_world - o_to) / range, 30.0);
    if (!seen || seen->t_m < range - 0.01) return std::nullopt;  // Occluded.
    return uv;
  }

  // True when the surface within 3 px of `pixel` spans more than 10% in range: a corner formed
  // by an occluding edge over the background (a T-junction), which has no single 3D point.
  bool OnDepthEdge(int c, const SimFrame& frame, const cv::Point2f& pixel) const {
    double lo = 1e9, hi = 0;
    for (int dy = -3; dy <= 3; dy += 3) {
      for (int dx = -3; dx <= 3; dx += 3) {
        Eigen::Vector3d bearing;
        if (!cameras[static_cast<size_t>(c)]->Unproject({pixel.x + dx, pixel.y + dy}, &bearing))
          continue;
        const auto hit = Hit(frame, bearing);
        lo = std::min(lo, hit ? hit->t_m : 30.0);
        hi = std::max(hi, hit ? hit->t_m : 30.0);
      }
    }
    return hi > 1.1 * lo;
  }

  // Camera c tracked over the walk with (or without) the gyro prior; computed once.
  const TrackRun& Run(int c, bool gyro_prior) const {
    static std::map<std::pair<int, bool>, TrackRun> runs;
    auto [it, inserted] = runs.try_emplace({c, gyro_prior});
    if (!inserted) return it->second;
    auto tracker = FeatureTracker::Create(rig.cameras[static_cast<size_t>(c)].intrinsics);
    if (!tracker.ok()) std::abort();
    for (size_t k = 0; k < frames[static_cast<size_t>(c)].size(); ++k) {
      const SimFrame& frame = frames[static_cast<size_t>(c)][k];
      std::optional<Eigen::Matrix3d> prior;
      if (k > 0 && gyro_prior) prior = GyroPrior(c, k);
      auto features = (*tracker)->Track(frame.grey, frame.t_s, prior);
      if (!features.ok()) std::abort();
      it->second.features.push_back(*features);
      it->second.stats.push_back((*tracker)->last_stats());
    }
    return it->second;
  }
};

// 1.3 s of walking (26 frames) from t = 1.8 s: full speed, through a foot strike and the thigh's
// swing reversal, i.e. the highest rotation rates of the gait. cam1, the right one of the front
// stereo pair (cam0's twin), is only rendered on every third frame, for the stereo tests.
constexpr double kWalkStart_s = 1.8;
constexpr int kWalkFrames = 26;
constexpr int kStereoEvery = 3;

inline const SimWalk& Walk() {
  static const SimWalk* walk = [] {
    const auto start = std::chrono::steady_clock::now();
    auto* w = new SimWalk;
    auto scene = sim::BuiltinScene("flat-small");
    if (!scene.ok()) std::abort();
    w->geometry = sim::BuildGeometry(*scene);
    w->raycaster = std::make_unique<sim::Raycaster>(w->geometry);
    auto rig = sim::MakeRig("default");
    auto gait = sim::GaitTrajectory::Create(scene->routes[0]);
    if (!rig.ok() || !gait.ok()) std::abort();
    w->rig = *rig;
    sim::ImuSimOptions imu_options;
    imu_options.noise = w->rig.imu_noise;
    imu_options.seed = 3;
    w->imu = sim::SimulateImu(*gait, imu_options);
    std::mt19937_64 rng(11);
    for (int c = 0; c < 3; ++c) {
      const sim::RigCamera& cam = w->rig.cameras[static_cast<size_t>(c)];
      auto model = core::CreateCameraModel(cam.intrinsics);
      if (!model.ok()) std::abort();
      w->cameras.push_back(std::move(model).value());
      std::vector<SimFrame> frames;
      for (int k = 0; k < kWalkFrames; ++k) {
        SimFrame f;
        f.t_s = kWalkStart_s + k / cam.rate_hz;
        const sim::BodyState state = gait->Evaluate(f.t_s);
        w->peak_rate_rad_s = std::max(w->peak_rate_rad_s, state.omega_body_rad_s.norm());
        f.T_world_cam = state.T_world_body * cam.T_body_sensor;
        if (c == 1 && k % kStereoEvery != 0) {
          frames.push_back(std::move(f));
          continue;
        }
        const sim::RenderedView view =
            sim::Render(*w->raycaster, *w->cameras.back(), f.T_world_cam);
        f.grey = sim::ToGrey(view.color);
        sim::AddImageNoise(f.grey, cam.image_noise_sigma, rng);
        frames.push_back(std::move(f));
      }
      w->frames.push_back(std::move(frames));
    }
    w->render_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return w;
  }();
  return *walk;
}

inline std::unique_ptr<FeatureTracker> MakeTracker(const core::CameraIntrinsics& intrinsics,
                                                   const FeatureTrackerOptions& options = {}) {
  auto tracker = FeatureTracker::Create(intrinsics, options);
  EXO_EXPECT_OK(tracker);
  return tracker.ok() ? std::move(tracker).value() : nullptr;
}

// ---------------------------------------------------------------------------------------------
// EuRoC V1_01 (real stereo, pinhole radial-tangential, 752x480).

class EurocTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string dir = std::string(EXO_SHARED_DATA_DIR) + "/euroc-v101-micro";
    if (!std::filesystem::exists(dir)) GTEST_SKIP() << "no EuRoC data at " << dir;
    auto sequence = OpenSequence(dir);
    EXO_ASSERT_OK(sequence);
    sequence_ = std::move(sequence).value();
    cam0_ = sequence_.Find("cam0");
    cam1_ = sequence_.Find("cam1");
    imu_ = sequence_.Find("imu0");
    ASSERT_TRUE(cam0_ && cam1_ && imu_);
  }
  Eigen::Matrix3d GyroPrior(size_t k) const {
    const Eigen::Matrix3d R_body_cam = cam0_->sensor.T_body_sensor.RotationMatrix();
    return R_body_cam.transpose() *
           IntegrateGyro(imu_->imu, cam0_->frames[k - 1].timestamp_s,
                         cam0_->frames[k].timestamp_s) *
           R_body_cam;
  }

  Sequence sequence_;
  const SensorStream* cam0_ = nullptr;
  const SensorStream* cam1_ = nullptr;
  const SensorStream* imu_ = nullptr;
};

}  // namespace exo::pipeline::testing_data

#endif  // EXO_PIPELINE_ODOMETRY_INTERNAL_TRACKING_TEST_DATA_H_
