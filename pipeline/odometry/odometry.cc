#include "pipeline/odometry/odometry.h"

#include <ctime>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <future>
#include <map>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <thread>

#include "pipeline/odometry/feature_tracker.h"
#include "pipeline/odometry/stereo_matcher.h"

namespace exo::pipeline {
namespace {

double CpuSeconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

// A selected camera stream with its tracker. A right camera is matched against its left
// camera's features; tracked itself only while the left sees too little (kMinStereoTracks).
struct CameraInput {
  VisualInertialOdometry::Input input;
  int estimator_index = 0;
  std::unique_ptr<FeatureTracker> tracker;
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

// A member of a planned frame set: frame `index` of input `input`, taken at `capture_s` (NaN: at
// the set's time).
struct PlannedMember {
  int input = 0;
  size_t index = 0;
  double capture_s = std::numeric_limits<double>::quiet_NaN();
};
using FrameSets = std::map<double, std::vector<PlannedMember>>;

// The frame sets of a recording by the odometry's grouping (FrameSetGrouping), every
// `stride`-th frame of each tracked camera.
FrameSets PlanFrameSets(const VisualInertialOdometry& odometry, size_t stride) {
  const std::vector<VisualInertialOdometry::Input>& inputs = odometry.inputs();
  const bool by_trigger = odometry.grouping() == FrameSetGrouping::kByTrigger;
  const int trigger = odometry.trigger_input();
  FrameSets sets;
  std::vector<double> triggers;
  if (by_trigger) {
    const auto& frames = inputs[static_cast<size_t>(trigger)].stream->frames;
    for (size_t k = 0; k < frames.size(); k += stride) {
      sets[frames[k].timestamp_s].push_back({trigger, k});
      triggers.push_back(frames[k].timestamp_s);
    }
  }
  for (size_t i = 0; i < inputs.size(); ++i) {
    const int input = static_cast<int>(i);
    if (inputs[i].is_right || (by_trigger && input == trigger)) continue;
    const auto& frames = inputs[i].stream->frames;
    for (size_t k = 0; k < frames.size(); k += stride) {
      const double t = frames[k].timestamp_s;
      const auto next = std::lower_bound(triggers.begin(), triggers.end(), t);
      if (next == triggers.end() || *next == t) {  // At a trigger, or after the last one.
        sets[t].push_back({input, k});
        continue;
      }
      std::vector<PlannedMember>& set = sets[*next];
      // Two frames of one camera before one trigger (a faster or jittering camera): the earlier
      // one becomes a set of its own, the later is attached.
      const auto earlier = std::find_if(set.begin(), set.end(),
                                        [&](const PlannedMember& m) { return m.input == input; });
      if (earlier != set.end()) {
        sets[earlier->capture_s].push_back({input, earlier->index});
        set.erase(earlier);
      }
      set.push_back({input, k, t});
    }
  }
  // The estimator takes the members in input order.
  for (auto& [t, members] : sets) {
    std::sort(members.begin(), members.end(),
              [](const PlannedMember& a, const PlannedMember& b) { return a.input < b.input; });
  }
  return sets;
}

struct LoadedSet {
  Status status;
  std::vector<CameraImages> cameras;  // In the order of the frame set's members.
};

// Decodes frame sets on a thread of its own, a few ahead of the estimator, so that reading the
// dataset (PNG/JPEG decoding: a live camera does not need it) overlaps the processing.
class Prefetcher {
 public:
  Prefetcher(const VisualInertialOdometry& odometry, const FrameSets& sets, bool use_depth)
      : thread_([this, &odometry, &sets, use_depth] {
          for (const auto& [timestamp, members] : sets) {
            LoadedSet set;
            for (const PlannedMember& member : members) {
              StatusOr<CameraImages> images =
                  LoadCameraImages(odometry, member.input, member.index, use_depth);
              if (!images.ok()) {
                set.status = images.status();
                break;
              }
              images->capture_s = member.capture_s;
              set.cameras.push_back(*std::move(images));
            }
            std::unique_lock<std::mutex> lock(mutex_);
            space_.wait(lock, [this] { return stop_ || queue_.size() < kDepth; });
            if (stop_) return;
            queue_.push_back(std::move(set));
            ready_.notify_one();
          }
        }) {}
  ~Prefetcher() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    space_.notify_all();
    thread_.join();
  }
  // The next frame set's images, in order; waits for them.
  LoadedSet Next() {
    std::unique_lock<std::mutex> lock(mutex_);
    ready_.wait(lock, [this] { return !queue_.empty(); });
    LoadedSet set = std::move(queue_.front());
    queue_.pop_front();
    space_.notify_one();
    return set;
  }

 private:
  static constexpr size_t kDepth = 4;
  std::mutex mutex_;
  std::condition_variable ready_, space_;
  std::deque<LoadedSet> queue_;
  bool stop_ = false;
  std::thread thread_;  // Last: starts once the members above exist.
};

// Tracks `in` on `grey` with its own tracker (the IMU's rotation since its last frame as the
// prior), as observations with depth from `depth` where valid; `features` gets the tracks.
StatusOr<CameraObservations> TrackAlone(CameraInput& in, int input_index, const cv::Mat& grey,
                                        const cv::Mat& depth, double depth_scale_m,
                                        double timestamp, const core::SE3& T_world_body,
                                        bool use_imu, std::vector<TrackedFeature>* features) {
  const core::SE3 T_world_camera = T_world_body * in.input.stream->sensor.T_body_sensor;
  std::optional<Eigen::Matrix3d> R_prev_cur;
  if (in.has_last && use_imu) {
    R_prev_cur = (in.last_T_world_camera.rotation().inverse() * T_world_camera.rotation())
                     .toRotationMatrix();
  }
  EXO_ASSIGN_OR_RETURN(*features, in.tracker->Track(grey, timestamp, R_prev_cur));
  in.last_T_world_camera = T_world_camera;
  in.has_last = true;
  CameraObservations camera{in.estimator_index, {}};
  camera.features.reserve(features->size());
  for (const TrackedFeature& f : *features) {
    FeatureObservation obs;
    obs.landmark_id = LandmarkId(input_index, f.id);
    obs.bearing = f.bearing;
    if (!depth.empty()) {
      const int u = static_cast<int>(std::lround(f.pixel.x));
      const int v = static_cast<int>(std::lround(f.pixel.y));
      if (u >= 0 && v >= 0 && u < depth.cols && v < depth.rows) {
        const uint16_t d = depth.at<uint16_t>(v, u);
        if (d > 0) obs.depth_m = d * depth_scale_m;
      }
    }
    camera.features.push_back(obs);
  }
  return camera;
}

// Below this many tracks in the left camera of a stereo pair (covered, blinded) the right camera
// is tracked on its own instead of matched against the left's features.
constexpr size_t kMinStereoTracks = 20;

// Tracks one camera of a frame set and its stereo partner: the camera's observations, then the
// partner's (matched against the camera's features, or tracked alone while the camera sees too
// little). Updates only these cameras' trackers and pose memories.
StatusOr<std::vector<CameraObservations>> TrackCamera(std::vector<CameraInput>& inputs,
                                                      int input_index, const CameraImages& images,
                                                      double timestamp,
                                                      const core::SE3& T_world_body, bool use_imu) {
  CameraInput& in = inputs[input_index];
  std::vector<TrackedFeature> features;
  std::vector<CameraObservations> out;
  EXO_ASSIGN_OR_RETURN(CameraObservations camera,
                       TrackAlone(in, input_index, images.grey, images.depth, images.depth_scale_m,
                                  timestamp, T_world_body, use_imu, &features));
  out.push_back(std::move(camera));
  if (in.input.stereo_right < 0 || images.right_grey.empty()) return out;
  CameraInput& right = inputs[in.input.stereo_right];
  if (features.size() < kMinStereoTracks) {
    std::vector<TrackedFeature> right_features;
    EXO_ASSIGN_OR_RETURN(CameraObservations right_alone,
                         TrackAlone(right, in.input.stereo_right, images.right_grey, cv::Mat(), 0.0,
                                    timestamp, T_world_body, use_imu, &right_features));
    out.push_back(std::move(right_alone));
    return out;
  }
  const core::SE3 T_left_right =
      in.input.stream->sensor.T_body_sensor.Inverse() * right.input.stream->sensor.T_body_sensor;
  EXO_ASSIGN_OR_RETURN(std::vector<StereoMatch> matches,
                       MatchStereo(features, images.grey, images.right_grey, T_left_right,
                                   right.input.stream->sensor.intrinsics));
  CameraObservations right_obs{right.estimator_index, {}};
  for (size_t k = 0; k < matches.size(); ++k) {
    if (!matches[k].found) continue;
    FeatureObservation obs;
    obs.landmark_id = LandmarkId(input_index, features[k].id);
    obs.bearing = matches[k].bearing_right;
    right_obs.features.push_back(obs);
  }
  out.push_back(std::move(right_obs));
  return out;
}

}  // namespace

struct VisualInertialOdometry::Impl {
  OdometryOptions options;
  std::vector<CameraInput> cameras;
  std::vector<Input> inputs;
  const SensorStream* imu = nullptr;
  std::unique_ptr<WindowEstimator> estimator;
  double track_s = 0.0;
  double estimate_s = 0.0;
  FrameSetGrouping grouping = FrameSetGrouping::kByTimestamp;
  int trigger_input = -1;
  // The frame set between TrackFrameSet and FinishFrameSet: per member, its input and the body's
  // motion from the set's time to its capture.
  std::vector<std::pair<int, core::SE3>> tracked;
  // Images tracked ahead of their frame set (PretrackImage), by input.
  struct Pretracked {
    double capture_s = 0.0;
    std::vector<CameraObservations> observations;
  };
  std::map<int, Pretracked> pretracked;

  // Checks that `camera` is a tracked (not a stereo right) camera input.
  Status CheckInput(const CameraImages& camera, double timestamp_s) const {
    if (camera.input < 0 || camera.input >= static_cast<int>(cameras.size()) ||
        cameras[static_cast<size_t>(camera.input)].input.is_right) {
      return InvalidArgumentError("frame set at t = " + std::to_string(timestamp_s) +
                                  ": no tracked camera input " + std::to_string(camera.input));
    }
    return Status::Ok();
  }

  // The features of `camera` at `capture_s` seen from `T_world_capture`: tracked ahead, or now.
  StatusOr<std::vector<CameraObservations>> Observe(const CameraImages& camera, double capture_s,
                                                    const core::SE3& T_world_capture) {
    if (auto ahead = pretracked.find(camera.input);
        ahead != pretracked.end() && ahead->second.capture_s == capture_s) {
      return std::move(ahead->second.observations);
    }
    return TrackCamera(cameras, camera.input, camera, capture_s, T_world_capture,
                       options.estimator.use_imu);
  }

  FrameSetState Result(EstimatorState state) const {
    FrameSetState out;
    for (const auto& [input, T_state_capture] : tracked) {
      out.T_world_body_capture.push_back(state.T_world_body * T_state_capture);
    }
    out.state = std::move(state);
    return out;
  }
};

VisualInertialOdometry::VisualInertialOdometry(std::unique_ptr<Impl> impl)
    : impl_(std::move(impl)) {}
VisualInertialOdometry::~VisualInertialOdometry() = default;

const std::vector<VisualInertialOdometry::Input>& VisualInertialOdometry::inputs() const {
  return impl_->inputs;
}
const SensorStream* VisualInertialOdometry::imu() const { return impl_->imu; }
double VisualInertialOdometry::track_s() const { return impl_->track_s; }
double VisualInertialOdometry::estimate_s() const { return impl_->estimate_s; }
FrameSetGrouping VisualInertialOdometry::grouping() const { return impl_->grouping; }
int VisualInertialOdometry::trigger_input() const { return impl_->trigger_input; }

StatusOr<std::unique_ptr<VisualInertialOdometry>> VisualInertialOdometry::Create(
    const Sequence& sequence, const OdometryOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  std::vector<CameraInput>& inputs = impl->cameras;
  std::vector<EstimatorCamera> cameras;
  for (const SensorStream& stream : sequence.streams) {
    if (stream.sensor.kind == SensorKind::kImu) continue;
    if (!options.cameras.empty() && std::find(options.cameras.begin(), options.cameras.end(),
                                              stream.sensor.name) == options.cameras.end()) {
      continue;
    }
    if (stream.frames.empty()) continue;
    CameraInput input;
    input.input.stream = &stream;
    input.input.rgbd = stream.sensor.kind == SensorKind::kRgbd;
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
                     [&](const CameraInput& in) { return in.input.stream->sensor.name == name; })) {
      return InvalidArgumentError(sequence.root + ": no camera stream named '" + name + "'");
    }
  }
  if (inputs.empty()) return FailedPreconditionError(sequence.root + ": no camera streams");
  // A stereo pair: cam0 + cam1 (EuRoC, the simulator's front pair) with identical frame times.
  for (size_t l = 0; l < inputs.size(); ++l) {
    for (size_t r = 0; r < inputs.size(); ++r) {
      const SensorStream* left = inputs[l].input.stream;
      const SensorStream* right = inputs[r].input.stream;
      if (left->sensor.name == "cam0" && right->sensor.name == "cam1" &&
          left->frames.size() == right->frames.size()) {
        inputs[l].input.stereo_right = static_cast<int>(r);
        inputs[r].input.is_right = true;
      }
    }
  }
  for (const CameraInput& in : inputs) impl->inputs.push_back(in.input);

  impl->imu = options.use_imu ? sequence.FindFirst(SensorKind::kImu) : nullptr;
  if (impl->imu != nullptr && impl->imu->imu.empty()) impl->imu = nullptr;
  WindowEstimatorOptions estimator_options = options.estimator;
  estimator_options.use_imu = impl->imu != nullptr;
  if (impl->imu != nullptr) estimator_options.imu_noise = impl->imu->sensor.imu_noise;
  impl->options.estimator = estimator_options;
  impl->estimator = std::make_unique<WindowEstimator>(cameras, estimator_options);
  impl->grouping = impl->imu != nullptr ? options.grouping : FrameSetGrouping::kByTimestamp;
  for (size_t i = 0; i < inputs.size(); ++i) {
    if (inputs[i].input.is_right) continue;
    if (impl->trigger_input < 0 ||
        inputs[i].input.stream->frames.size() >
            inputs[static_cast<size_t>(impl->trigger_input)].input.stream->frames.size()) {
      impl->trigger_input = static_cast<int>(i);
    }
  }
  return std::unique_ptr<VisualInertialOdometry>(new VisualInertialOdometry(std::move(impl)));
}

void VisualInertialOdometry::AddImu(const core::ImuSample& sample) {
  impl_->estimator->AddImu(sample);
}

core::Trajectory FrameSetState::Poses(const std::vector<CameraImages>& images) const {
  std::map<double, core::SE3> captures;  // Attached images precede the set's time.
  for (size_t m = 0; m < images.size() && m < T_world_body_capture.size(); ++m) {
    if (std::isfinite(images[m].capture_s) && images[m].capture_s != state.timestamp_s) {
      captures.emplace(images[m].capture_s, T_world_body_capture[m]);
    }
  }
  core::Trajectory poses;
  for (const auto& [t, pose] : captures) poses.push_back({t, pose});
  poses.push_back({state.timestamp_s, state.T_world_body});
  return poses;
}

StatusOr<FrameSetState> VisualInertialOdometry::AddFrameSet(
    double timestamp_s, const std::vector<CameraImages>& images) {
  EXO_RETURN_IF_ERROR(TrackFrameSet(timestamp_s, images).status());
  return FinishFrameSet();
}

StatusOr<FrameSetState> VisualInertialOdometry::TrackFrameSet(
    double timestamp_s, const std::vector<CameraImages>& images) {
  using Clock = std::chrono::steady_clock;
  Impl& s = *impl_;
  if (!s.tracked.empty()) FinishFrameSet();
  const auto track_start = Clock::now();
  const core::SE3 T_world_body = s.estimator->PredictPose(timestamp_s);
  std::vector<CameraObservations> observations;
  // Where each image was taken from: an image taken before the set's time is tracked at its
  // capture, and its observations are moved to the state by the IMU's prediction between the two
  // (both from the last state).
  std::vector<core::SE3> T_world_capture(images.size()), T_state_capture(images.size());
  std::vector<bool> seen(s.cameras.size(), false);
  for (size_t m = 0; m < images.size(); ++m) {
    const CameraImages& camera = images[m];
    EXO_RETURN_IF_ERROR(s.CheckInput(camera, timestamp_s));
    if (seen[static_cast<size_t>(camera.input)]) {
      return InvalidArgumentError("frame set at t = " + std::to_string(timestamp_s) +
                                  ": camera input " + std::to_string(camera.input) + " twice");
    }
    seen[static_cast<size_t>(camera.input)] = true;
    const bool at_set = !std::isfinite(camera.capture_s) || camera.capture_s == timestamp_s;
    // With the IMU up to the capture, as PretrackImage predicts it.
    T_world_capture[m] =
        at_set ? T_world_body : s.estimator->PredictPose(camera.capture_s, camera.capture_s);
    T_state_capture[m] = at_set ? core::SE3() : T_world_body.Inverse() * T_world_capture[m];
  }
  // The cameras are tracked in parallel: each has its own tracker (and its stereo partner's).
  // Those tracked ahead are not tracked again.
  const auto track = [&](size_t m) {
    const CameraImages& camera = images[m];
    return s.Observe(camera, std::isfinite(camera.capture_s) ? camera.capture_s : timestamp_s,
                     T_world_capture[m]);
  };
  std::vector<std::future<StatusOr<std::vector<CameraObservations>>>> others;
  for (size_t m = 1; m < images.size(); ++m) {
    others.push_back(std::async(std::launch::async, track, m));
  }
  std::vector<StatusOr<std::vector<CameraObservations>>> tracked;
  if (!images.empty()) tracked.push_back(track(0));
  for (auto& other : others) tracked.push_back(other.get());
  for (size_t m = 0; m < images.size(); ++m) {
    if (!tracked[m].ok()) return tracked[m].status();
    for (CameraObservations& obs : *tracked[m]) {
      obs.T_state_capture = T_state_capture[m];
      observations.push_back(std::move(obs));
    }
  }
  for (size_t m = 0; m < images.size(); ++m)
    s.tracked.push_back({images[m].input, T_state_capture[m]});
  s.pretracked.clear();
  const auto estimate_start = Clock::now();
  s.track_s += std::chrono::duration<double>(estimate_start - track_start).count();
  EstimatorState state = s.estimator->Track(timestamp_s, observations);
  s.estimate_s += std::chrono::duration<double>(Clock::now() - estimate_start).count();
  return s.Result(std::move(state));
}

FrameSetState VisualInertialOdometry::FinishFrameSet() {
  using Clock = std::chrono::steady_clock;
  Impl& s = *impl_;
  const auto start = Clock::now();
  FrameSetState result = s.Result(s.estimator->Update());
  s.estimate_s += std::chrono::duration<double>(Clock::now() - start).count();
  // Trackers predict from the refined pose next time.
  for (size_t m = 0; m < s.tracked.size(); ++m) {
    CameraInput& in = s.cameras[static_cast<size_t>(s.tracked[m].first)];
    in.last_T_world_camera = result.T_world_body_capture[m] * in.input.stream->sensor.T_body_sensor;
  }
  s.tracked.clear();
  return result;
}

Status VisualInertialOdometry::PretrackImage(const CameraImages& image) {
  using Clock = std::chrono::steady_clock;
  Impl& s = *impl_;
  if (!s.tracked.empty()) FinishFrameSet();
  if (!std::isfinite(image.capture_s)) {
    return InvalidArgumentError("an image tracked ahead of its frame set needs its capture time");
  }
  EXO_RETURN_IF_ERROR(s.CheckInput(image, image.capture_s));
  const auto start = Clock::now();
  s.pretracked.erase(image.input);
  const core::SE3 T_world_capture = s.estimator->PredictPose(image.capture_s, image.capture_s);
  EXO_ASSIGN_OR_RETURN(std::vector<CameraObservations> observations,
                       s.Observe(image, image.capture_s, T_world_capture));
  s.pretracked[image.input] = {image.capture_s, std::move(observations)};
  s.track_s += std::chrono::duration<double>(Clock::now() - start).count();
  return Status::Ok();
}

StatusOr<CameraImages> LoadCameraImages(const VisualInertialOdometry& odometry, int input,
                                        size_t index, bool use_depth) {
  const VisualInertialOdometry::Input& in = odometry.inputs().at(static_cast<size_t>(input));
  CameraImages camera;
  camera.input = input;
  try {
    if (in.rgbd) {
      EXO_ASSIGN_OR_RETURN(core::RgbdFrame frame, LoadRgbdFrame(*in.stream, index));
      cv::cvtColor(frame.color, camera.grey, cv::COLOR_BGR2GRAY);
      if (use_depth) {
        camera.depth = frame.depth;
        camera.depth_scale_m = frame.depth_scale_m;
      }
    } else {
      EXO_ASSIGN_OR_RETURN(camera.grey, LoadGreyImage(*in.stream, index));
    }
    if (in.stereo_right >= 0) {
      EXO_ASSIGN_OR_RETURN(camera.right_grey,
                           LoadGreyImage(*odometry.inputs()[in.stereo_right].stream, index));
    }
  } catch (const cv::Exception& e) {  // Never let it end a reader thread (and the process).
    return DataLossError("could not read frame " + std::to_string(index) + " of " +
                         in.stream->sensor.name + ": " + e.what());
  }
  return camera;
}

StatusOr<OdometryResult> RunOdometry(const Sequence& sequence, const OdometryOptions& options) {
  if (options.frame_stride < 1) return InvalidArgumentError("frame_stride must be >= 1");
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<VisualInertialOdometry> odometry,
                       VisualInertialOdometry::Create(sequence, options));
  const std::vector<VisualInertialOdometry::Input>& inputs = odometry->inputs();
  const SensorStream* imu = odometry->imu();

  const FrameSets frame_sets = PlanFrameSets(*odometry, static_cast<size_t>(options.frame_stride));

  OdometryResult result;
  result.stats.used_imu = imu != nullptr;
  result.stats.grouping =
      odometry->grouping() == FrameSetGrouping::kByTrigger
          ? "trigger (" +
                inputs[static_cast<size_t>(odometry->trigger_input())].stream->sensor.name + ")"
          : "timestamp";
  for (const auto& in : inputs) result.stats.cameras.push_back(in.stream->sensor.name);
  using Clock = std::chrono::steady_clock;
  const auto seconds_since = [](Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
  };
  const auto wall_start = Clock::now();
  const double cpu_start = CpuSeconds();
  double cpu_mark = cpu_start, wall_mark_t = frame_sets.begin()->first;
  size_t imu_next = 0;
  size_t done = 0;
  Prefetcher prefetcher(*odometry, frame_sets, options.use_depth);
  for (const auto& [timestamp, members] : frame_sets) {
    const auto wait_start = Clock::now();
    LoadedSet loaded = prefetcher.Next();
    result.stats.load_wait_s += seconds_since(wait_start);
    if (!loaded.status.ok()) return loaded.status;
    // IMU up to a little beyond the frame, so that the interval to it is covered.
    while (imu != nullptr && imu_next < imu->imu.size() &&
           imu->imu[imu_next].timestamp_s <= timestamp + 0.02) {
      odometry->AddImu(imu->imu[imu_next++]);
    }
    for (const CameraImages& camera : loaded.cameras) {
      if (options.track_attached_ahead && std::isfinite(camera.capture_s)) {
        EXO_RETURN_IF_ERROR(odometry->PretrackImage(camera));
      }
    }
    EXO_ASSIGN_OR_RETURN(FrameSetState estimate, odometry->AddFrameSet(timestamp, loaded.cameras));
    for (const core::StampedPose& pose : estimate.Poses(loaded.cameras)) {
      result.trajectory.push_back(pose);
    }
    EstimatorState& state = estimate.state;
    if (state.keyframe) ++result.stats.keyframes;
    if (state.degraded) ++result.stats.degraded_frames;
    result.states.push_back(std::move(state));
    ++done;
    if (timestamp - wall_mark_t >= 1.0) {
      const double cpu = CpuSeconds();
      result.stats.cpu_percent.push_back({timestamp - frame_sets.begin()->first,
                                          100.0 * (cpu - cpu_mark) / (timestamp - wall_mark_t)});
      cpu_mark = cpu;
      wall_mark_t = timestamp;
    }
    if (options.progress) options.progress(done, frame_sets.size());
  }
  result.stats.frames = done;
  result.stats.track_s = odometry->track_s();
  result.stats.estimate_s = odometry->estimate_s();
  result.stats.wall_s = seconds_since(wall_start);
  result.stats.cpu_s = CpuSeconds() - cpu_start;
  result.stats.sequence_s = frame_sets.rbegin()->first - frame_sets.begin()->first;
  return result;
}

}  // namespace exo::pipeline
