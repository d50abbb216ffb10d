#include "pipeline/odometry/odometry.h"

#include <ctime>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "pipeline/odometry/feature_tracker.h"

namespace exo::pipeline {
namespace {

double CpuSeconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

// A selected camera stream with its tracker.
struct CameraInput {
  const SensorStream* stream = nullptr;
  int estimator_index = 0;
  std::unique_ptr<FeatureTracker> tracker;
  bool rgbd = false;
  int stereo_right = -1;  // Index (into inputs) of the right camera whose images it matches.
  bool is_right = false;  // Only matched against its left camera, not tracked itself.
  core::SE3 last_T_world_camera;
  bool has_last = false;
};

// Landmark ids: camera in the high bits, the tracker's feature id below.
int64_t LandmarkId(int input, int64_t feature_id) {
  return (static_cast<int64_t>(input) << 40) | feature_id;
}

double FocalPx(const core::CameraIntrinsics& intrinsics) {
  return 0.5 * (intrinsics.fx + intrinsics.fy);
}

}  // namespace

StatusOr<OdometryResult> RunOdometry(const Sequence& sequence, const OdometryOptions& options) {
  std::vector<CameraInput> inputs;
  std::vector<EstimatorCamera> cameras;
  for (const SensorStream& stream : sequence.streams) {
    if (stream.sensor.kind == SensorKind::kImu) continue;
    if (!options.cameras.empty() && std::find(options.cameras.begin(), options.cameras.end(),
                                              stream.sensor.name) == options.cameras.end()) {
      continue;
    }
    if (stream.frames.empty()) continue;
    CameraInput input;
    input.stream = &stream;
    input.rgbd = stream.sensor.kind == SensorKind::kRgbd;
    FeatureTrackerOptions tracker_options;
    tracker_options.max_features = options.max_features_per_camera;
    tracker_options.first_id = 1;
    EXO_ASSIGN_OR_RETURN(input.tracker,
                         FeatureTracker::Create(stream.sensor.intrinsics, tracker_options));
    input.estimator_index = static_cast<int>(cameras.size());
    EstimatorCamera camera;
    camera.T_body_camera = stream.sensor.T_body_sensor;
    camera.focal_px = FocalPx(stream.sensor.intrinsics);
    camera.depth_sigma_a_m = stream.sensor.depth_noise.sigma_a_m;
    camera.depth_sigma_b_per_m = stream.sensor.depth_noise.sigma_b_per_m;
    cameras.push_back(camera);
    inputs.push_back(std::move(input));
  }
  for (const std::string& name : options.cameras) {
    if (std::none_of(inputs.begin(), inputs.end(),
                     [&](const CameraInput& in) { return in.stream->sensor.name == name; })) {
      return InvalidArgumentError(sequence.root + ": no camera stream named '" + name + "'");
    }
  }
  if (inputs.empty()) return FailedPreconditionError(sequence.root + ": no camera streams");
  // A stereo pair: cam0 + cam1 (EuRoC, the simulator's front pair) with identical frame times.
  for (size_t l = 0; l < inputs.size(); ++l) {
    for (size_t r = 0; r < inputs.size(); ++r) {
      const SensorStream* left = inputs[l].stream;
      const SensorStream* right = inputs[r].stream;
      if (left->sensor.name == "cam0" && right->sensor.name == "cam1" &&
          left->frames.size() == right->frames.size()) {
        inputs[l].stereo_right = static_cast<int>(r);
        inputs[r].is_right = true;
      }
    }
  }

  const SensorStream* imu = options.use_imu ? sequence.FindFirst(SensorKind::kImu) : nullptr;
  if (imu != nullptr && imu->imu.empty()) imu = nullptr;
  WindowEstimatorOptions estimator_options = options.estimator;
  estimator_options.use_imu = imu != nullptr;
  if (imu != nullptr) estimator_options.imu_noise = imu->sensor.imu_noise;
  WindowEstimator estimator(cameras, estimator_options);

  // Frame sets: every distinct timestamp of the selected (non-right) streams.
  std::map<double, std::vector<std::pair<int, size_t>>> frame_sets;
  for (size_t i = 0; i < inputs.size(); ++i) {
    if (inputs[i].is_right) continue;
    const auto& frames = inputs[i].stream->frames;
    for (size_t k = 0; k < frames.size(); ++k) {
      frame_sets[frames[k].timestamp_s].push_back({static_cast<int>(i), k});
    }
  }

  OdometryResult result;
  result.stats.used_imu = imu != nullptr;
  for (const CameraInput& in : inputs) result.stats.cameras.push_back(in.stream->sensor.name);
  const auto wall_start = std::chrono::steady_clock::now();
  const double cpu_start = CpuSeconds();
  double cpu_mark = cpu_start, wall_mark_t = frame_sets.begin()->first;
  auto wall_mark = wall_start;
  size_t imu_next = 0;
  size_t done = 0;
  for (const auto& [timestamp, members] : frame_sets) {
    // IMU up to a little beyond the frame, so that the interval to it is covered.
    while (imu != nullptr && imu_next < imu->imu.size() &&
           imu->imu[imu_next].timestamp_s <= timestamp + 0.02) {
      estimator.AddImu(imu->imu[imu_next++]);
    }
    const core::SE3 T_world_body = estimator.PredictPose(timestamp);
    std::vector<CameraObservations> observations;
    for (const auto& [input_index, frame_index] : members) {
      CameraInput& in = inputs[input_index];
      cv::Mat grey;
      cv::Mat depth;
      double depth_scale = 0.0;
      if (in.rgbd) {
        EXO_ASSIGN_OR_RETURN(core::RgbdFrame frame, LoadRgbdFrame(*in.stream, frame_index));
        cv::cvtColor(frame.color, grey, cv::COLOR_BGR2GRAY);
        if (options.use_depth) {
          depth = frame.depth;
          depth_scale = frame.depth_scale_m;
        }
      } else {
        EXO_ASSIGN_OR_RETURN(grey, LoadGreyImage(*in.stream, frame_index));
      }
      const core::SE3 T_world_camera = T_world_body * in.stream->sensor.T_body_sensor;
      std::optional<Eigen::Matrix3d> R_prev_cur;
      if (in.has_last && estimator_options.use_imu) {
        R_prev_cur = (in.last_T_world_camera.rotation().inverse() * T_world_camera.rotation())
                         .toRotationMatrix();
      }
      EXO_ASSIGN_OR_RETURN(std::vector<TrackedFeature> features,
                           in.tracker->Track(grey, timestamp, R_prev_cur));
      CameraObservations camera{in.estimator_index, {}};
      camera.features.reserve(features.size());
      for (const TrackedFeature& f : features) {
        FeatureObservation obs;
        obs.landmark_id = LandmarkId(input_index, f.id);
        obs.bearing = f.bearing;
        if (!depth.empty()) {
          const int u = static_cast<int>(std::lround(f.pixel.x));
          const int v = static_cast<int>(std::lround(f.pixel.y));
          if (u >= 0 && v >= 0 && u < depth.cols && v < depth.rows) {
            const uint16_t d = depth.at<uint16_t>(v, u);
            if (d > 0) obs.depth_m = d * depth_scale;
          }
        }
        camera.features.push_back(obs);
      }
      observations.push_back(std::move(camera));
      if (in.stereo_right >= 0) {
        CameraInput& right = inputs[in.stereo_right];
        EXO_ASSIGN_OR_RETURN(cv::Mat right_grey, LoadGreyImage(*right.stream, frame_index));
        const core::SE3 T_left_right =
            in.stream->sensor.T_body_sensor.Inverse() * right.stream->sensor.T_body_sensor;
        EXO_ASSIGN_OR_RETURN(
            std::vector<StereoMatch> matches,
            MatchStereo(features, grey, right_grey, T_left_right, right.stream->sensor.intrinsics));
        CameraObservations right_obs{right.estimator_index, {}};
        for (size_t k = 0; k < matches.size(); ++k) {
          if (!matches[k].found) continue;
          FeatureObservation obs;
          obs.landmark_id = LandmarkId(input_index, features[k].id);
          obs.bearing = matches[k].bearing_right;
          right_obs.features.push_back(obs);
        }
        observations.push_back(std::move(right_obs));
      }
      in.last_T_world_camera = T_world_camera;
      in.has_last = true;
    }
    EstimatorState state = estimator.AddFrame(timestamp, observations);
    // Trackers predict from the refined pose next time.
    for (const auto& [input_index, frame_index] : members) {
      inputs[input_index].last_T_world_camera =
          state.T_world_body * inputs[input_index].stream->sensor.T_body_sensor;
    }
    result.trajectory.push_back({timestamp, state.T_world_body});
    if (state.degraded) ++result.stats.degraded_frames;
    result.states.push_back(std::move(state));
    ++done;
    if (timestamp - wall_mark_t >= 1.0) {
      const auto now = std::chrono::steady_clock::now();
      const double cpu = CpuSeconds();
      result.stats.cpu_percent.push_back({timestamp - frame_sets.begin()->first,
                                          100.0 * (cpu - cpu_mark) / (timestamp - wall_mark_t)});
      cpu_mark = cpu;
      wall_mark_t = timestamp;
      wall_mark = now;
    }
    if (options.progress) options.progress(done, frame_sets.size());
  }
  result.stats.frames = done;
  result.stats.wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  result.stats.cpu_s = CpuSeconds() - cpu_start;
  result.stats.sequence_s = frame_sets.rbegin()->first - frame_sets.begin()->first;
  return result;
}

}  // namespace exo::pipeline
