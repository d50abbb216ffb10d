#include "pipeline/odometry/window_estimator.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <set>
#include <sstream>
#include <unordered_map>

#include "pipeline/odometry/imu_factor.h"
#include "pipeline/odometry/imu_preintegration.h"
#include "pipeline/odometry/internal/observation_cost.h"

namespace exo::pipeline {
namespace {

// Pose block: [tx ty tz qx qy qz qw] of T_world_body (Eigen's quaternion coefficient order).
using PoseBlock = std::array<double, 7>;
// Speed and biases: [v_world (3), gyro bias (3), accel bias (3)].
using SpeedBiasBlock = std::array<double, 9>;

PoseBlock ToBlock(const core::SE3& T) {
  const Eigen::Quaterniond& q = T.rotation();
  const Eigen::Vector3d& t = T.translation();
  return {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()};
}

core::SE3 FromBlock(const PoseBlock& b) {
  return core::SE3(Eigen::Quaterniond(b[6], b[3], b[4], b[5]).normalized(),
                   Eigen::Vector3d(b[0], b[1], b[2]));
}

struct Observation {
  int64_t frame_id = 0;
  int camera = 0;
  Eigen::Vector3d bearing;
  double depth_m = std::numeric_limits<double>::quiet_NaN();
  // The camera from the frame's body at the frame's time: its extrinsics composed with the body's
  // motion to the image's capture (CameraObservations::T_state_capture).
  core::SE3 T_camera_body;
};

struct Landmark {
  std::array<double, 3> position{};
  bool initialised = false;
  bool from_depth = false;
  std::vector<Observation> observations;
};

struct Frame {
  int64_t id = 0;
  double timestamp_s = 0.0;
  PoseBlock pose{};
  SpeedBiasBlock speed_bias{};
  bool keyframe = false;
  bool imu_to_previous = false;  // An IMU factor links it to the previous frame of the window.
};

}  // namespace

struct WindowEstimator::Impl {
  std::vector<EstimatorCamera> cameras;
  std::vector<core::SE3> T_camera_body;
  WindowEstimatorOptions options;
  std::deque<core::ImuSample> imu;
  std::deque<Frame> window;  // Oldest first; the last may be a non-keyframe.
  std::unordered_map<int64_t, Landmark> landmarks;
  int64_t next_frame_id = 0;
  bool initialised = false;
  Eigen::Vector3d gravity;
  // Between Track and Update: the newest frame's window solve is still to come, and the state
  // its prediction came from (Update propagates the velocity again with the IMU sample after it).
  bool update_pending = false;
  std::optional<Frame> predicted_from;
  int inliers = 0;                   // The newest frame's.
  std::vector<std::string> reasons;  // Why the newest frame is degraded.

  Impl(std::vector<EstimatorCamera> c, WindowEstimatorOptions o)
      : cameras(std::move(c)), options(o), gravity(0, 0, -o.gravity_m_s2) {
    for (const EstimatorCamera& camera : cameras)
      T_camera_body.push_back(camera.T_body_camera.Inverse());
  }

  double DepthSigma(int camera, double z) const {
    const EstimatorCamera& c = cameras[camera];
    return c.depth_sigma_a_m + c.depth_sigma_b_per_m * z * z;
  }

  // Samples covering [t0, t1], or empty when the IMU does not cover it without a gap. Only
  // samples up to the first at or after `horizon_s` are used (a frame's pose goes out before the
  // sample after it has arrived: Track's horizon is the frame's time).
  std::vector<core::ImuSample> ImuBetween(
      double t0, double t1, std::string* gap,
      double horizon_s = std::numeric_limits<double>::infinity()) const {
    std::vector<core::ImuSample> out;
    if (imu.empty() || imu.front().timestamp_s > t0 || imu.back().timestamp_s < t1) {
      *gap = "no IMU samples around the frame";
      return {};
    }
    auto first = std::upper_bound(imu.begin(), imu.end(), t0,
                                  [](double t, const auto& s) { return t < s.timestamp_s; });
    if (first != imu.begin()) --first;
    // One more sample on each side: the preintegration's cubic uses the neighbours.
    if (first != imu.begin()) --first;
    for (auto it = first; it != imu.end(); ++it) {
      out.push_back(*it);
      if (it->timestamp_s >= t1) {
        const bool within = it->timestamp_s < horizon_s;
        if (std::next(it) != imu.end() && within) out.push_back(*std::next(it));
        break;
      }
    }
    for (size_t k = 1; k < out.size(); ++k) {
      const double dt = out[k].timestamp_s - out[k - 1].timestamp_s;
      if (dt > options.max_imu_gap_s) {
        std::ostringstream reason;
        reason.precision(2);
        reason << std::fixed << "IMU gap " << dt << " s";
        *gap = reason.str();
        return {};
      }
    }
    return out;
  }

  // Roll and pitch from the mean specific force before the first frame (the body is near rest or
  // walking steadily: the mean over a stride is gravity); yaw is zero.
  core::SE3 GravityAlignedStart(double timestamp_s) const {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    int n = 0;
    for (const core::ImuSample& s : imu) {
      if (s.timestamp_s > timestamp_s) break;
      if (s.timestamp_s < timestamp_s - 1.0) continue;
      mean += s.accel_m_s2;
      ++n;
    }
    if (n == 0) return core::SE3();
    // R_world_body maps the measured "up" (specific force at rest) onto world +z.
    const Eigen::Quaterniond R =
        Eigen::Quaterniond::FromTwoVectors(mean.normalized(), Eigen::Vector3d::UnitZ());
    return core::SE3(R, Eigen::Vector3d::Zero());
  }

  EstimatorState StateOf(const Frame& f) const {
    EstimatorState state;
    state.timestamp_s = f.timestamp_s;
    state.T_world_body = FromBlock(f.pose);
    state.velocity_world = {f.speed_bias[0], f.speed_bias[1], f.speed_bias[2]};
    state.gyro_bias = {f.speed_bias[3], f.speed_bias[4], f.speed_bias[5]};
    state.accel_bias = {f.speed_bias[6], f.speed_bias[7], f.speed_bias[8]};
    state.keyframe = f.keyframe;
    state.inliers = inliers;
    state.landmarks = static_cast<int>(landmarks.size());
    state.degraded = !reasons.empty();
    for (size_t i = 0; i < reasons.size(); ++i) {
      state.degraded_reason += (i ? "; " : "") + reasons[i];
    }
    return state;
  }

  // The body pose and world velocity at `timestamp_s` from `from` by the IMU (samples up to
  // `horizon_s`, see ImuBetween), if it covers the time.
  std::optional<std::pair<core::SE3, Eigen::Vector3d>> PredictByImu(const Frame& from,
                                                                    double timestamp_s,
                                                                    double horizon_s) const {
    std::string gap;
    const std::vector<core::ImuSample> samples =
        ImuBetween(from.timestamp_s, timestamp_s, &gap, horizon_s);
    if (samples.empty()) return std::nullopt;
    ImuPreintegration preintegration(
        Eigen::Vector3d(from.speed_bias[3], from.speed_bias[4], from.speed_bias[5]),
        Eigen::Vector3d(from.speed_bias[6], from.speed_bias[7], from.speed_bias[8]),
        options.imu_noise);
    if (!preintegration.IntegrateBetween(samples, from.timestamp_s, timestamp_s).ok()) {
      return std::nullopt;
    }
    const Eigen::Vector3d v(from.speed_bias[0], from.speed_bias[1], from.speed_bias[2]);
    return preintegration.Predict(FromBlock(from.pose), v, gravity);
  }

  // The body pose and world velocity at `timestamp_s` from the newest frame: by the IMU, else at
  // constant velocity from the last two frames (the velocity then the newest frame's).
  std::pair<core::SE3, Eigen::Vector3d> Predict(double timestamp_s, double horizon_s) const {
    if (window.empty()) {
      return {options.use_imu ? GravityAlignedStart(timestamp_s) : core::SE3(),
              Eigen::Vector3d::Zero()};
    }
    const Frame& last = window.back();
    const Eigen::Vector3d v(last.speed_bias[0], last.speed_bias[1], last.speed_bias[2]);
    if (options.use_imu) {
      if (auto predicted = PredictByImu(last, timestamp_s, horizon_s)) return *predicted;
    }
    if (window.size() >= 2) {
      const Frame& before = window[window.size() - 2];
      const double dt = last.timestamp_s - before.timestamp_s;
      if (dt > 0) {
        const core::SE3 delta = FromBlock(before.pose).Inverse() * FromBlock(last.pose);
        const double ratio = (timestamp_s - last.timestamp_s) / dt;
        return {FromBlock(last.pose) * core::SE3::Interpolate(core::SE3(), delta, ratio), v};
      }
    }
    return {FromBlock(last.pose), v};
  }

  // The camera of `c` from the body at its frame's time.
  core::SE3 CameraFrom(const CameraObservations& c) const {
    return T_camera_body[c.camera] * c.T_state_capture.Inverse();
  }

  Frame* FindFrame(int64_t id) {
    for (Frame& f : window) {
      if (f.id == id) return &f;
    }
    return nullptr;
  }

  bool PointInFront(const Landmark& landmark, const Observation& obs, const Frame& frame) const {
    const core::SE3 T_wb = FromBlock(frame.pose);
    const Eigen::Vector3d X(landmark.position[0], landmark.position[1], landmark.position[2]);
    const Eigen::Vector3d p_cam = obs.T_camera_body * (T_wb.Inverse() * X);
    return p_cam.normalized().dot(obs.bearing) > std::cos(0.2);
  }

  // Pixel error of one observation at the current estimate.
  double PixelError(const Landmark& landmark, const Observation& obs, const Frame& frame) const {
    const core::SE3 T_wb = FromBlock(frame.pose);
    const Eigen::Vector3d X(landmark.position[0], landmark.position[1], landmark.position[2]);
    const Eigen::Vector3d p_cam = obs.T_camera_body * (T_wb.Inverse() * X);
    const double angle = std::acos(std::clamp(p_cam.normalized().dot(obs.bearing), -1.0, 1.0));
    return angle * cameras[obs.camera].focal_px;
  }

  ceres::CostFunction* CostFor(const Observation& obs) const {
    const EstimatorCamera& c = cameras[obs.camera];
    const double depth =
        std::isfinite(obs.depth_m) && obs.depth_m < options.max_depth_m ? obs.depth_m : NAN;
    const double depth_weight = std::isfinite(depth) ? 1.0 / DepthSigma(obs.camera, depth) : 0.0;
    return internal::NewObservationCost(obs.bearing, depth, obs.T_camera_body,
                                        c.focal_px / c.pixel_sigma, depth_weight);
  }

  // Robust pose-only refinement of `frame` against initialised landmarks; returns inliers.
  int RefinePose(Frame& frame, const std::vector<CameraObservations>& observations) {
    ceres::Problem::Options problem_options;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    std::unique_ptr<ceres::Manifold> manifold(NewPoseManifold());
    problem.AddParameterBlock(frame.pose.data(), 7, manifold.get());
    std::vector<std::array<double, 3>> points;
    int used = 0;
    points.reserve(1024);
    std::vector<std::pair<const Landmark*, Observation>> pairs;
    for (const CameraObservations& camera : observations) {
      for (const FeatureObservation& f : camera.features) {
        auto it = landmarks.find(f.landmark_id);
        if (it == landmarks.end() || !it->second.initialised) continue;
        pairs.push_back(
            {&it->second, {frame.id, camera.camera, f.bearing, f.depth_m, CameraFrom(camera)}});
      }
    }
    if (pairs.size() < static_cast<size_t>(options.min_inliers))
      return static_cast<int>(pairs.size());
    points.resize(pairs.size());
    const double huber = options.huber_px;  // Residuals are in pixels / pixel_sigma.
    for (size_t i = 0; i < pairs.size(); ++i) {
      points[i] = pairs[i].first->position;
      problem.AddResidualBlock(CostFor(pairs[i].second), new ceres::HuberLoss(huber),
                               frame.pose.data(), points[i].data());
      problem.SetParameterBlockConstant(points[i].data());
    }
    ceres::Solver::Options solver;
    solver.linear_solver_type = ceres::DENSE_QR;
    solver.max_num_iterations = 10;
    solver.num_threads = 1;
    ceres::Solver::Summary summary;
    ceres::Solve(solver, &problem, &summary);
    for (const auto& [landmark, obs] : pairs) {
      if (PixelError(*landmark, obs, frame) < options.outlier_px) ++used;
    }
    return used;
  }

  void AddObservations(const Frame& frame, const std::vector<CameraObservations>& observations) {
    for (const CameraObservations& camera : observations) {
      for (const FeatureObservation& f : camera.features) {
        Landmark& landmark = landmarks[f.landmark_id];
        Observation obs{frame.id, camera.camera, f.bearing.normalized(), f.depth_m,
                        CameraFrom(camera)};
        if (!(obs.depth_m > 0.05 && obs.depth_m < options.max_depth_m)) obs.depth_m = NAN;
        // An observation that disagrees with a mapped point is dropped (a bad track).
        if (landmark.initialised && PixelError(landmark, obs, frame) > 3 * options.outlier_px) {
          continue;
        }
        landmark.observations.push_back(obs);
        if (!landmark.initialised && std::isfinite(obs.depth_m)) {
          const Eigen::Vector3d p_cam = obs.bearing * (obs.depth_m / obs.bearing.z());
          const Eigen::Vector3d X = FromBlock(frame.pose) * (obs.T_camera_body.Inverse() * p_cam);
          landmark.position = {X.x(), X.y(), X.z()};
          landmark.initialised = true;
          landmark.from_depth = true;
        }
      }
    }
  }

  // Midpoint triangulation from the two observations with the widest parallax.
  void TriangulateNew() {
    for (auto& [id, landmark] : landmarks) {
      if (landmark.initialised || landmark.observations.size() < 2) continue;
      const Observation& a = landmark.observations.front();
      const Observation& b = landmark.observations.back();
      const Frame* fa = FindFrame(a.frame_id);
      const Frame* fb = FindFrame(b.frame_id);
      if (fa == nullptr || fb == nullptr) continue;
      const core::SE3 Ta = FromBlock(fa->pose) * a.T_camera_body.Inverse();
      const core::SE3 Tb = FromBlock(fb->pose) * b.T_camera_body.Inverse();
      const Eigen::Vector3d da = Ta.rotation() * a.bearing;
      const Eigen::Vector3d db = Tb.rotation() * b.bearing;
      if (std::acos(std::clamp(da.dot(db), -1.0, 1.0)) < options.min_parallax_rad) continue;
      const Eigen::Vector3d ca = Ta.translation(), cb = Tb.translation();
      // Closest points of the rays ca + s da and cb + r db.
      const double d = da.dot(db);
      const Eigen::Vector3d w = ca - cb;
      const double denom = 1.0 - d * d;
      if (denom < 1e-9) continue;
      const double s = (d * db.dot(w) - da.dot(w)) / denom;
      const double r = (db.dot(w) - d * da.dot(w)) / denom;
      if (s <= 0.05 || r <= 0.05 || s > 2 * options.max_depth_m) continue;
      const Eigen::Vector3d X = 0.5 * (ca + s * da + cb + r * db);
      landmark.position = {X.x(), X.y(), X.z()};
      landmark.initialised = true;
    }
  }

  bool IsKeyframe(const Frame& frame) const {
    const Frame* last = nullptr;
    for (auto it = window.rbegin(); it != window.rend(); ++it) {
      if (it->keyframe && it->id != frame.id) {
        last = &*it;
        break;
      }
    }
    if (last == nullptr) return true;
    const core::SE3 delta = FromBlock(last->pose).Inverse() * FromBlock(frame.pose);
    const double distance_m =
        options.use_imu ? options.keyframe_distance_m : options.keyframe_distance_no_imu_m;
    const double angle_rad =
        options.use_imu ? options.keyframe_angle_rad : options.keyframe_angle_no_imu_rad;
    return delta.translation().norm() > distance_m ||
           core::RotationAngle(delta.rotation()) > angle_rad ||
           frame.timestamp_s - last->timestamp_s > options.keyframe_interval_s;
  }

  void RemoveFrame(int64_t id) {
    for (auto it = landmarks.begin(); it != landmarks.end();) {
      auto& obs = it->second.observations;
      obs.erase(std::remove_if(obs.begin(), obs.end(),
                               [id](const Observation& o) { return o.frame_id == id; }),
                obs.end());
      if (obs.empty()) {
        it = landmarks.erase(it);
      } else {
        ++it;
      }
    }
    window.erase(
        std::remove_if(window.begin(), window.end(), [id](const Frame& f) { return f.id == id; }),
        window.end());
  }

  // Optimises the window: every frame's pose (the oldest fixed), speeds and biases with IMU,
  // and the landmarks; then drops observations that stay outliers. `imu_problem`: why the newest
  // frame has no IMU factor to the one before it. A pair of older keyframes without one (a gap
  // the window still spans, up to a second or two after it) is solved by vision alone and does
  // not degrade the newest state, whose own IMU link is intact.
  void OptimiseWindow(std::string* imu_problem) {
    ceres::Problem::Options problem_options;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    std::unique_ptr<ceres::Manifold> manifold(NewPoseManifold());
    for (Frame& f : window) {
      problem.AddParameterBlock(f.pose.data(), 7, manifold.get());
      if (options.use_imu) problem.AddParameterBlock(f.speed_bias.data(), 9);
    }
    problem.SetParameterBlockConstant(window.front().pose.data());
    std::unordered_map<int64_t, Frame*> by_id;
    for (Frame& f : window) by_id[f.id] = &f;
    for (auto& [id, landmark] : landmarks) {
      if (!landmark.initialised) continue;
      int added = 0;
      for (const Observation& obs : landmark.observations) {
        auto frame = by_id.find(obs.frame_id);
        if (frame == by_id.end()) continue;
        if (!PointInFront(landmark, obs, *frame->second)) continue;
        problem.AddResidualBlock(CostFor(obs), new ceres::HuberLoss(options.huber_px),
                                 frame->second->pose.data(), landmark.position.data());
        ++added;
      }
      // A point seen once without depth is not constrained: hold it.
      if (added == 1 && !landmark.from_depth) {
        problem.SetParameterBlockConstant(landmark.position.data());
      }
    }
    if (options.use_imu) {
      for (size_t k = 1; k < window.size(); ++k) {
        Frame& a = window[k - 1];
        Frame& b = window[k];
        b.imu_to_previous = false;
        std::string gap;
        const std::vector<core::ImuSample> samples = ImuBetween(a.timestamp_s, b.timestamp_s, &gap);
        const bool newest = k + 1 == window.size();
        if (samples.empty()) {
          if (newest) *imu_problem = gap;
          continue;
        }
        ImuPreintegration preintegration(
            Eigen::Vector3d(a.speed_bias[3], a.speed_bias[4], a.speed_bias[5]),
            Eigen::Vector3d(a.speed_bias[6], a.speed_bias[7], a.speed_bias[8]), options.imu_noise);
        if (!preintegration.IntegrateBetween(samples, a.timestamp_s, b.timestamp_s).ok()) {
          if (newest) *imu_problem = "IMU samples do not cover the frames";
          continue;
        }
        problem.AddResidualBlock(NewImuFactor(preintegration, gravity), nullptr, a.pose.data(),
                                 a.speed_bias.data(), b.pose.data(), b.speed_bias.data());
        b.imu_to_previous = true;
      }
    }
    ceres::Solver::Options solver;
    solver.linear_solver_type = ceres::DENSE_SCHUR;
    solver.max_num_iterations = options.max_iterations;
    solver.num_threads = 1;
    ceres::Solver::Summary summary;
    ceres::Solve(solver, &problem, &summary);

    // Drop persistent outliers so they do not pull on the next solves.
    for (auto& [id, landmark] : landmarks) {
      if (!landmark.initialised) continue;
      auto& obs = landmark.observations;
      obs.erase(std::remove_if(obs.begin(), obs.end(),
                               [&](const Observation& o) {
                                 auto frame = by_id.find(o.frame_id);
                                 return frame != by_id.end() &&
                                        PixelError(landmark, o, *frame->second) >
                                            2 * options.outlier_px;
                               }),
                obs.end());
      if (obs.empty()) landmark.initialised = false;
    }
  }
};

WindowEstimator::WindowEstimator(std::vector<EstimatorCamera> cameras,
                                 WindowEstimatorOptions options)
    : impl_(std::make_unique<Impl>(std::move(cameras), options)) {}

WindowEstimator::~WindowEstimator() = default;

void WindowEstimator::AddImu(const core::ImuSample& sample) {
  if (!impl_->imu.empty() && sample.timestamp_s <= impl_->imu.back().timestamp_s) return;
  impl_->imu.push_back(sample);
  // Keep what the window can still need.
  const double keep_from =
      impl_->window.empty() ? sample.timestamp_s - 2.0 : impl_->window.front().timestamp_s - 0.1;
  while (impl_->imu.size() > 2 && impl_->imu[1].timestamp_s < keep_from) impl_->imu.pop_front();
}

core::SE3 WindowEstimator::PredictPose(double timestamp_s, double horizon_s) const {
  return impl_->Predict(timestamp_s, std::isfinite(horizon_s) ? horizon_s : timestamp_s).first;
}

EstimatorState WindowEstimator::AddFrame(double timestamp_s,
                                         const std::vector<CameraObservations>& observations) {
  Track(timestamp_s, observations);
  return Update();
}

EstimatorState WindowEstimator::Track(double timestamp_s,
                                      const std::vector<CameraObservations>& observations) {
  Impl& s = *impl_;
  if (s.update_pending) Update();
  s.reasons.clear();
  Frame frame;
  frame.id = s.next_frame_id++;
  frame.timestamp_s = timestamp_s;
  const auto [T_predicted, v_predicted] = s.Predict(timestamp_s, timestamp_s);
  frame.pose = ToBlock(T_predicted);
  s.predicted_from.reset();
  if (!s.window.empty()) {
    s.predicted_from = s.window.back();
    // Biases carried, the velocity propagated by the IMU (a frame that is no keyframe is never
    // solved: a copied velocity would be stale by the time the next frame predicts from it).
    frame.speed_bias = s.window.back().speed_bias;
    frame.speed_bias[0] = v_predicted.x();
    frame.speed_bias[1] = v_predicted.y();
    frame.speed_bias[2] = v_predicted.z();
    if (s.options.use_imu) {
      std::string gap;
      if (s.ImuBetween(s.window.back().timestamp_s, timestamp_s, &gap, timestamp_s).empty()) {
        s.reasons.push_back(gap);
      }
    }
  }

  const int inliers = s.RefinePose(frame, observations);
  s.inliers = inliers;
  if (!s.window.empty() && inliers < s.options.min_inliers) {
    s.reasons.push_back("few features (" + std::to_string(inliers) + " tracked)");
    if (!s.options.use_imu) frame.pose = ToBlock(PredictPose(timestamp_s, timestamp_s));
  }

  // A non-keyframe at the head of the window is replaced by the new frame.
  if (!s.window.empty() && !s.window.back().keyframe) s.RemoveFrame(s.window.back().id);
  frame.keyframe = s.IsKeyframe(frame);
  s.window.push_back(frame);
  Frame& added = s.window.back();
  s.AddObservations(added, observations);
  s.TriangulateNew();
  s.update_pending = true;
  return s.StateOf(added);
}

EstimatorState WindowEstimator::Update() {
  Impl& s = *impl_;
  if (s.window.empty()) return EstimatorState();
  if (!s.update_pending) return s.StateOf(s.window.back());
  s.update_pending = false;
  Frame& newest = s.window.back();
  if (s.options.use_imu && s.predicted_from) {
    // Track predicted without the sample after the frame (the cubic's last neighbour); now that
    // it is here, the velocity the next prediction (or the window solve) starts from is the full
    // one. The pose stays the refined one.
    const auto predicted = s.PredictByImu(*s.predicted_from, newest.timestamp_s,
                                          std::numeric_limits<double>::infinity());
    if (predicted) {
      for (int i = 0; i < 3; ++i) newest.speed_bias[static_cast<size_t>(i)] = predicted->second[i];
    }
  }
  s.predicted_from.reset();
  if (newest.keyframe && s.window.size() >= 2) {
    std::string imu_problem;
    s.OptimiseWindow(&imu_problem);
    if (!imu_problem.empty() && s.reasons.empty()) s.reasons.push_back(imu_problem);
  }
  // Slide: keep window_keyframes keyframes (plus the newest frame).
  int keyframes = 0;
  for (const Frame& f : s.window) keyframes += f.keyframe ? 1 : 0;
  while (keyframes > s.options.window_keyframes) {
    s.RemoveFrame(s.window.front().id);
    --keyframes;
  }
  return s.StateOf(s.window.back());
}

}  // namespace exo::pipeline
