#include "pipeline/live/live_loop.h"

#include <algorithm>
#include <cmath>
#include <condition_variable>
#include <ctime>
#include <deque>
#include <limits>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include <opencv2/imgproc.hpp>

#include "pipeline/graph/loop_closer.h"
#include "pipeline/keyframe_selector.h"
#include "pipeline/live/internal/bounded_queue.h"
#include "pipeline/live/internal/frame_sets.h"
#include "pipeline/live/internal/joiner.h"
#include "pipeline/live/internal/thread_priority.h"
#include "pipeline/session_writer.h"
#include "pipeline/terrain/terrain_mapper.h"

namespace exo::pipeline::live {
namespace {

double CpuSeconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }
double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// What the odometry thread hands the terrain stage: a depth frame at its pose, a new pose (the
// window follows the body between depth frames), or a keyframe's request for its submap (a
// marker, never dropped).
struct DepthItem {
  bool marker = false;
  bool pose_only = false;
  int terrain_stream = -1;  // TerrainMapper::StreamIndex.
  cv::Mat depth;
  core::SE3 T_world_body;
  double timestamp_s = 0.0;
  Clock::time_point arrival;
  int32_t seq = -1;  // Markers: the keyframe.
};

struct KeyframeItem {
  core::RgbdFrame frame;
  core::SE3 T_world_body;
  int32_t seq = 0;
};

struct QueryItem {
  core::RgbdFrame frame;
  core::SE3 T_odom_body;
  Clock::time_point arrival;
};

// An RGB-D frame of a frame set that still waits for its pose (a stream the odometry does not
// track: its pose is interpolated between the states around it).
struct PendingFrame {
  SensorPacket packet;
};

class Loop final : public SensorReceiver {
 public:
  Loop(SensorSource& source, const LiveLoopOptions& options, core::MapSink* sink)
      : source_(source),
        rig_(source.rig()),
        options_(options),
        paced_(source.paced()),
        writer_(options.mapper, sink),
        depth_queue_(options.depth_queue, paced_, [](const DepthItem& d) { return !d.marker; }),
        keyframe_queue_(options.keyframe_queue, paced_),
        query_queue_(1, paced_),
        joiner_(options.mapper.terrain),
        localiser_(options.localiser),
        selector_(options.mapper.keyframes) {}

  StatusOr<LiveResult> Run(const std::string& map_name);

  void Deliver(SensorPacket packet) override { frames_->Deliver(std::move(packet)); }
  void EndOfStream(int stream, const Status& status) override {
    frames_->EndOfStream(stream, status);
  }

 private:
  Status Setup(const std::string& map_name);
  void Fail(const Status& status);
  bool failed() const {
    std::lock_guard<std::mutex> lock(fail_mutex_);
    return !error_.ok();
  }

  // Odometry stage.
  void OdometryThread();
  Status ProcessFrameSet(internal::FrameSet set);
  // A preview's image tracked ahead of its set (VisualInertialOdometry::PretrackImage).
  Status Pretrack(const internal::FrameSet& preview);
  // A tracked camera's member of `set` as the odometry takes it.
  CameraImages ImagesOf(const SensorPacket& packet, const internal::FrameSet& set) const;
  void Query(const SensorPacket& packet, const core::SE3& T_odom_body);
  void ResolvePending(const core::Trajectory& around,
                      std::vector<std::pair<SensorPacket, core::SE3>>* posed);
  void RouteRgbd(std::vector<std::pair<SensorPacket, core::SE3>> frames);
  // Later stages.
  void TerrainThread();
  void PublishWindow(const core::SE3& T_world_body, double t, Clock::time_point arrival);
  void KeyframeThread();
  void LocaliseThread();
  void SinkThread();
  LiveStatus Snapshot() const;
  void ReportStatus(Clock::time_point* last_status);
  void WaitForSink(Clock::time_point* last_status);
  Status CommitWithRetry();
  void CollectCounts();

  SensorSource& source_;
  const Sequence& rig_;
  const LiveLoopOptions& options_;
  const bool paced_;
  const Clock::time_point start_ = Clock::now();
  std::unique_ptr<VisualInertialOdometry> odometry_;
  std::optional<terrain::TerrainMapper> terrain_;
  std::optional<graph::LoopCloser> loop_closer_;
  SessionWriter writer_;
  int mapped_stream_ = -1;           // Index into rig_.streams.
  std::vector<int> terrain_stream_;  // Per rig stream: TerrainMapper::StreamIndex, or -1.

  std::optional<internal::FrameSetAssembler> frames_;  // From Setup on.
  internal::BoundedQueue<DepthItem> depth_queue_;
  internal::BoundedQueue<KeyframeItem> keyframe_queue_;
  internal::BoundedQueue<QueryItem> query_queue_;
  internal::Joiner joiner_;

  // Localisation mode: the localiser and its latest correction T_map_odom, guarded by
  // localise_mutex_ (the pose path only reads the correction).
  std::mutex localise_mutex_;
  place::Localiser localiser_;
  std::optional<core::SE3> T_map_odom_;
  double last_query_t_ = -std::numeric_limits<double>::infinity();  // Odometry thread's.

  // Owned by the odometry thread until it ends.
  KeyframeSelector selector_;
  int32_t next_seq_ = 0;
  std::optional<EstimatorState> last_state_;
  std::vector<PendingFrame> pending_;

  // Results, guarded by result_mutex_.
  mutable std::mutex result_mutex_;
  LiveResult result_;
  double first_pose_t_ = std::numeric_limits<double>::quiet_NaN();
  double last_pose_t_ = 0.0;
  size_t windows_in_period_ = 0;
  Clock::time_point last_window_;
  double last_window_t_ = -std::numeric_limits<double>::infinity();  // Terrain thread's.

  mutable std::mutex fail_mutex_;
  Status error_;  // The first stage error, guarded by fail_mutex_.
  std::condition_variable done_;
  bool sink_done_ = false;  // Guarded by fail_mutex_.
};

Status Loop::Setup(const std::string& map_name) {
  EXO_ASSIGN_OR_RETURN(odometry_, VisualInertialOdometry::Create(rig_, options_.odometry));
  const OfflineMapperOptions& mapper = options_.mapper;
  for (size_t k = 0; k < rig_.streams.size(); ++k) {
    const SensorStream& s = rig_.streams[k];
    if (s.sensor.kind == SensorKind::kRgbd &&
        (mapper.rgbd_sensor.empty() ? mapped_stream_ < 0 : s.sensor.name == mapper.rgbd_sensor)) {
      mapped_stream_ = static_cast<int>(k);
    }
  }
  if (mapped_stream_ < 0) {
    return FailedPreconditionError(
        rig_.root + ": no RGB-D stream" +
        (mapper.rgbd_sensor.empty() ? std::string() : " named '" + mapper.rgbd_sensor + "'") +
        " to map (mapping needs colour + depth)");
  }
  if (mapper.terrain) {
    StatusOr<terrain::TerrainMapper> created =
        terrain::TerrainMapper::CreateLive(rig_, mapper.terrain_mapper);
    if (!created.ok()) return created.status().WithContext("terrain");
    terrain_.emplace(*std::move(created));
  }
  terrain_stream_.assign(rig_.streams.size(), -1);
  const auto& inputs = odometry_->inputs();
  std::vector<internal::StreamSetup> setups(rig_.streams.size());
  for (size_t k = 0; k < rig_.streams.size(); ++k) {
    const SensorStream& s = rig_.streams[k];
    internal::StreamSetup& setup = setups[k];
    setup.name = s.sensor.name;
    if (terrain_) terrain_stream_[k] = terrain_->StreamIndex(s.sensor.name);
    if (&s == odometry_->imu()) {
      setup.role = internal::StreamRole::kImu;
      continue;
    }
    for (size_t i = 0; i < inputs.size(); ++i) {
      if (inputs[i].stream != &s) continue;
      setup.input = static_cast<int>(i);
      setup.role =
          inputs[i].is_right ? internal::StreamRole::kRight : internal::StreamRole::kMember;
      setup.trigger = odometry_->grouping() == FrameSetGrouping::kByTrigger &&
                      setup.input == odometry_->trigger_input();
    }
    if (setup.role == internal::StreamRole::kRight) {
      for (size_t i = 0; i < inputs.size(); ++i) {
        if (inputs[i].stereo_right == setup.input) setup.input = static_cast<int>(i);
      }
    }
    if (setup.role == internal::StreamRole::kIgnored && s.sensor.kind == SensorKind::kRgbd &&
        (terrain_stream_[k] >= 0 || static_cast<int>(k) == mapped_stream_)) {
      setup.role = internal::StreamRole::kPoseOnly;
    }
  }
  frames_.emplace(std::move(setups), paced_, options_.camera_queue, options_.max_wait_s);
  if (mapper.loop_closure && mapper.vocabulary) {
    loop_closer_.emplace(mapper.vocabulary, mapper.loop_closure_options);
  }
  core::SessionInfo info;
  info.device = mapper.device;
  info.source = rig_.root;
  info.sensor_config = SensorConfigJson(rig_);
  info.pose_source = "odometry";
  const SensorStream& mapped = rig_.streams[static_cast<size_t>(mapped_stream_)];
  info.start_time_s = mapped.frames.empty() ? 0.0 : mapped.frames.front().timestamp_s;
  EXO_RETURN_IF_ERROR(writer_.Begin(map_name, info));
  result_.map.session_id = writer_.session_id();
  result_.map.frames = mapped.frames.size();
  return Status::Ok();
}

void Loop::Fail(const Status& status) {
  {
    std::lock_guard<std::mutex> lock(fail_mutex_);
    if (error_.ok()) error_ = status;
    done_.notify_all();
  }
  if (frames_) frames_->Close();
  depth_queue_.Close();
  keyframe_queue_.Close();
  query_queue_.Close();
  joiner_.KeyframesDone();
  joiner_.SubmapsDone();
}

void Loop::OdometryThread() {
  while (std::optional<internal::FrameSet> set = frames_->Next()) {
    if (options_.stage_hook && !set->preview) options_.stage_hook("odometry");
    const double t = set->timestamp_s;
    if (Status s = ProcessFrameSet(*std::move(set)); !s.ok()) {
      Fail(s.WithContext("odometry at t = " + std::to_string(t) + " s"));
      return;
    }
  }
  // Frames after the last state: its pose within core::InterpolatePose's tolerance, else none.
  if (last_state_) {
    std::vector<std::pair<SensorPacket, core::SE3>> posed;
    core::Trajectory last = {{last_state_->timestamp_s, last_state_->T_world_body}};
    for (PendingFrame& p : pending_) {
      if (StatusOr<core::SE3> pose = core::InterpolatePose(last, p.packet.timestamp_s); pose.ok()) {
        posed.emplace_back(std::move(p.packet), *pose);
      } else {
        ++result_.map.frames_without_pose;
      }
    }
    pending_.clear();
    if (!posed.empty()) RouteRgbd(std::move(posed));
  }
  result_.map.frames_without_pose += pending_.size();
  depth_queue_.Close();
  keyframe_queue_.Close();
  query_queue_.Close();
}

CameraImages Loop::ImagesOf(const SensorPacket& packet, const internal::FrameSet& set) const {
  const internal::StreamSetup& s = frames_->stream(packet.stream);
  CameraImages camera;
  camera.input = s.input;
  if (packet.timestamp_s != set.timestamp_s || set.preview) {
    camera.capture_s = packet.timestamp_s;  // Attached to the set.
  }
  if (packet.rgbd.color.empty()) {
    camera.grey = packet.grey;
  } else {
    cv::cvtColor(packet.rgbd.color, camera.grey, cv::COLOR_BGR2GRAY);
    if (options_.odometry.use_depth) {
      camera.depth = packet.rgbd.depth;
      camera.depth_scale_m = packet.rgbd.depth_scale_m;
    }
  }
  if (auto right = set.rights.find(s.input); right != set.rights.end()) {
    camera.right_grey = right->second.grey;
  }
  return camera;
}

Status Loop::Pretrack(const internal::FrameSet& preview) {
  for (const core::ImuSample& sample : preview.imu) odometry_->AddImu(sample);
  EXO_RETURN_IF_ERROR(odometry_->PretrackImage(ImagesOf(preview.members.front(), preview)));
  std::lock_guard<std::mutex> lock(result_mutex_);
  ++result_.tracked_ahead;
  return Status::Ok();
}

Status Loop::ProcessFrameSet(internal::FrameSet set) {
  if (set.preview) return Pretrack(set);
  const double t = set.timestamp_s;
  const Clock::time_point first_arrival = set.first_arrival;
  for (const core::ImuSample& sample : set.imu) odometry_->AddImu(sample);
  std::vector<CameraImages> images;
  std::vector<SensorPacket> pose_only;
  std::vector<SensorPacket> tracked;
  for (SensorPacket& packet : set.members) {
    if (frames_->stream(packet.stream).role == internal::StreamRole::kPoseOnly) {
      pose_only.push_back(std::move(packet));
      continue;
    }
    images.push_back(ImagesOf(packet, set));
    tracked.push_back(std::move(packet));
  }
  for (SensorPacket& packet : pose_only) pending_.push_back({std::move(packet)});
  std::vector<std::pair<SensorPacket, core::SE3>> posed;
  if (!images.empty()) {
    // The estimator takes the members in input order (as RunOdometry's frame sets have them).
    std::vector<size_t> order(images.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::sort(order.begin(), order.end(),
              [&](size_t a, size_t b) { return images[a].input < images[b].input; });
    std::vector<CameraImages> sorted;
    for (size_t i : order) sorted.push_back(std::move(images[i]));
    // The pose path: the tracked pose goes out before the window solve.
    EXO_ASSIGN_OR_RETURN(const FrameSetState tracked_set, odometry_->TrackFrameSet(t, sorted));
    const EstimatorState& tracked_state = tracked_set.state;
    if (options_.on_pose) options_.on_pose(t, tracked_state);
    std::optional<core::SE3> T_map_body;
    if (options_.relocalise) {
      std::lock_guard<std::mutex> lock(localise_mutex_);
      if (T_map_odom_) T_map_body = *T_map_odom_ * tracked_state.T_world_body;
    }
    if (T_map_body && options_.on_map_pose) options_.on_map_pose(t, *T_map_body);
    const double latency_s = Seconds(Clock::now() - first_arrival);
    // The terrain window follows the tracked pose at once, while the terrain stage keeps up: a
    // pose never waits, nor makes a depth frame drop.
    if (terrain_ && depth_queue_.size() == 0) {
      DepthItem pose_item;
      pose_item.pose_only = true;
      pose_item.T_world_body = tracked_state.T_world_body;
      pose_item.timestamp_s = t;
      pose_item.arrival = first_arrival;
      depth_queue_.Push(std::move(pose_item));
    }
    // The rest of the loop (the map, terrain, keyframes) takes the smoothed state, solved with
    // the IMU sample after the set's.
    if (std::optional<core::ImuSample> next = frames_->NextImu()) odometry_->AddImu(*next);
    FrameSetState estimate = odometry_->FinishFrameSet();
    EstimatorState& state = estimate.state;
    const core::Trajectory set_poses = estimate.Poses(sorted);  // As RunOdometry's trajectory.
    {
      std::lock_guard<std::mutex> lock(result_mutex_);
      result_.trajectory.insert(result_.trajectory.end(), set_poses.begin(), set_poses.end());
      if (T_map_body) result_.localisation.map_poses.push_back({t, *T_map_body});
      result_.pose_latency_s.push_back(latency_s);
      ++result_.frame_sets;
      if (state.degraded) ++result_.degraded;
      if (state.keyframe) ++result_.window_solves;
      if (std::isnan(first_pose_t_)) first_pose_t_ = t;
      last_pose_t_ = t;
    }
    // Frames waiting for a pose get one between the previous state and this one.
    core::Trajectory around;
    if (last_state_) around.push_back({last_state_->timestamp_s, last_state_->T_world_body});
    around.insert(around.end(), set_poses.begin(), set_poses.end());
    ResolvePending(around, &posed);
    for (size_t m = 0; m < order.size(); ++m) {
      SensorPacket& packet = tracked[order[m]];
      if (!packet.rgbd.color.empty()) {
        posed.emplace_back(std::move(packet), estimate.T_world_body_capture[m]);
      }
    }
    last_state_ = std::move(state);
  }
  std::stable_sort(posed.begin(), posed.end(), [](const auto& a, const auto& b) {
    return a.first.timestamp_s < b.first.timestamp_s;
  });
  if (!posed.empty()) RouteRgbd(std::move(posed));
  return Status::Ok();
}

void Loop::ResolvePending(const core::Trajectory& around,
                          std::vector<std::pair<SensorPacket, core::SE3>>* posed) {
  // As the batch mapper interpolates a recording's frames in the whole trajectory: these are the
  // neighbours of every pending frame up to the newest state (core::InterpolatePose's rules).
  std::vector<PendingFrame> still;
  for (PendingFrame& p : pending_) {
    const double tp = p.packet.timestamp_s;
    if (tp > around.back().timestamp_s) {
      still.push_back(std::move(p));
      continue;
    }
    StatusOr<core::SE3> pose = core::InterpolatePose(around, tp);
    if (pose.ok()) {
      posed->emplace_back(std::move(p.packet), *pose);
    } else {
      ++result_.map.frames_without_pose;
    }
  }
  pending_ = std::move(still);
}

void Loop::RouteRgbd(std::vector<std::pair<SensorPacket, core::SE3>> frames) {
  // In time order, streams of one time in the rig's order (as TerrainMapper::AdvanceTo).
  std::sort(frames.begin(), frames.end(), [](const auto& a, const auto& b) {
    return std::make_pair(a.first.timestamp_s, a.first.stream) <
           std::make_pair(b.first.timestamp_s, b.first.stream);
  });
  // Depth of every frame first: a keyframe's submap holds every depth frame up to its time.
  for (const auto& [packet, T_world_body] : frames) {
    const int terrain_stream = terrain_stream_[static_cast<size_t>(packet.stream)];
    if (terrain_stream < 0 || packet.rgbd.depth.empty()) continue;
    DepthItem item;
    item.terrain_stream = terrain_stream;
    item.depth = packet.rgbd.depth;
    item.T_world_body = T_world_body;
    item.timestamp_s = packet.timestamp_s;
    item.arrival = packet.arrival;
    depth_queue_.Push(std::move(item));
  }
  for (auto& [packet, T_world_body] : frames) {
    if (packet.stream != mapped_stream_) continue;
    if (!paced_ && keyframe_queue_.size() >= options_.keyframe_queue) {
      std::lock_guard<std::mutex> lock(result_mutex_);
      ++result_.keyframes_deferred;
      continue;
    }
    const bool degraded = last_state_ && last_state_->degraded;
    if (!selector_.Consider(T_world_body)) {
      if (degraded && packet.timestamp_s - last_query_t_ >= options_.localize_degraded_interval_s) {
        Query(packet, T_world_body);
      }
      continue;
    }
    Query(packet, T_world_body);
    const int32_t seq = next_seq_++;
    {
      std::lock_guard<std::mutex> lock(result_mutex_);
      result_.map.keyframe_frames.push_back(packet.index);
    }
    if (terrain_) {
      DepthItem marker;
      marker.marker = true;
      marker.T_world_body = T_world_body;
      marker.timestamp_s = packet.timestamp_s;
      marker.seq = seq;
      depth_queue_.Push(std::move(marker));
    }
    keyframe_queue_.Push({std::move(packet.rgbd), T_world_body, seq});
  }
}

void Loop::Query(const SensorPacket& packet, const core::SE3& T_odom_body) {
  if (!options_.relocalise) return;
  last_query_t_ = packet.timestamp_s;
  const size_t before = query_queue_.dropped();
  query_queue_.Push({packet.rgbd, T_odom_body, packet.arrival});
  if (query_queue_.dropped() != before) {
    std::lock_guard<std::mutex> lock(result_mutex_);
    ++result_.localisation.replaced;
  }
}

void Loop::LocaliseThread() {
  internal::LowerThisThreadsPriority(options_.stage_nice);
  const core::SE3& T_body_camera =
      rig_.streams[static_cast<size_t>(mapped_stream_)].sensor.T_body_sensor;
  while (std::optional<QueryItem> item = query_queue_.Pop()) {
    if (failed()) break;
    if (options_.stage_hook) options_.stage_hook("localise");
    StatusOr<std::optional<core::SE3>> fix = options_.relocalise(item->frame, T_body_camera);
    const double round_trip_s = Seconds(Clock::now() - item->arrival);
    std::optional<place::LocaliserUpdate> update;
    if (fix.ok()) {
      std::lock_guard<std::mutex> lock(localise_mutex_);
      update = localiser_.Step(item->T_odom_body, *fix);
      if (update->localised) T_map_odom_ = update->T_world_body * item->T_odom_body.Inverse();
    }
    std::lock_guard<std::mutex> lock(result_mutex_);
    LocalisationCounts& counts = result_.localisation;
    ++counts.queries;
    counts.round_trip_s.push_back(round_trip_s);
    if (!fix.ok()) {
      ++counts.errors;
      continue;
    }
    if (update->fix_offered) ++counts.offered;
    if (update->fix_accepted) {
      ++counts.accepted;
      counts.fixes.push_back({item->frame.timestamp_s, **fix});
    } else if (update->fix_offered) {
      counts.rejections.push_back(update->rejection);
    }
  }
}

void Loop::TerrainThread() {
  internal::LowerThisThreadsPriority(options_.stage_nice);
  // A window is due once a depth frame or a newer pose came since the last one; it is published
  // once nothing newer waits (then the newer data refreshes instead), at most window_max_hz,
  // around the newest pose (a pose comes before the depth frames of its frame set, which were
  // taken earlier: the window stays where the body is), aged from the newest arrival.
  bool due = false;
  std::optional<DepthItem> newest;  // Pose, time and arrival of the newest item, without depth.
  while (std::optional<DepthItem> item = depth_queue_.Pop()) {
    if (failed()) break;
    if (options_.stage_hook) options_.stage_hook("terrain");
    if (item->marker) {
      joiner_.AddSubmap(item->seq, {item->seq, terrain_->Submap(item->T_world_body)});
      continue;
    }
    if (!item->pose_only) {
      if (Status s = terrain_->Integrate(item->terrain_stream, item->depth, item->T_world_body);
          !s.ok()) {
        Fail(s.WithContext("terrain at t = " + std::to_string(item->timestamp_s) + " s"));
        break;
      }
      item->depth.release();
      due = true;
    } else if (item->timestamp_s > last_window_t_) {
      due = true;
    }
    if (!newest || item->timestamp_s >= newest->timestamp_s) {
      newest = std::move(item);
    } else {
      newest->arrival = std::max(newest->arrival, item->arrival);
    }
    if (due && depth_queue_.size() == 0 &&
        (options_.window_max_hz <= 0.0 ||
         Seconds(Clock::now() - last_window_) >= 1.0 / options_.window_max_hz)) {
      PublishWindow(newest->T_world_body, newest->timestamp_s, newest->arrival);
      due = false;
    }
  }
  joiner_.SubmapsDone();
}

void Loop::PublishWindow(const core::SE3& T_world_body, double t, Clock::time_point arrival) {
  TerrainWindow window;
  window.timestamp_s = t;
  window.frame_arrival = arrival;
  window.T_world_body = T_world_body;
  core::GridMap elevation =
      terrain_->map().Submap(T_world_body, options_.window_m,
                             options_.mapper.terrain_mapper.depth.max_height_above_sensor_m);
  StatusOr<core::GridMap> scored = terrain::StepTraversability(elevation, options_.traversability);
  if (!scored.ok()) return;  // Options were validated: only an empty window, nothing to show.
  window.grid = *std::move(scored);
  (void)window.grid.SetLayer(terrain::kElevation, elevation.layer(terrain::kElevation));
  if (options_.on_window) options_.on_window(window);
  const Clock::time_point now = Clock::now();
  std::lock_guard<std::mutex> lock(result_mutex_);
  if (last_window_ != Clock::time_point()) {
    result_.window_period_s.push_back(Seconds(now - last_window_));
  }
  result_.window_age_s.push_back(Seconds(now - arrival));
  last_window_ = now;
  last_window_t_ = t;
  ++windows_in_period_;
}

void Loop::KeyframeThread() {
  internal::LowerThisThreadsPriority(options_.stage_nice);
  const SensorInfo& sensor = rig_.streams[static_cast<size_t>(mapped_stream_)].sensor;
  while (std::optional<KeyframeItem> item = keyframe_queue_.Pop()) {
    if (failed()) break;
    if (options_.stage_hook) options_.stage_hook("keyframes");
    StatusOr<EncodedKeyframe> kf =
        EncodeKeyframe(item->frame, sensor, item->seq, item->T_world_body, options_.mapper);
    if (!kf.ok()) {
      Fail(kf.status().WithContext("keyframe " + std::to_string(item->seq)));
      break;
    }
    if (loop_closer_) {
      Status added = loop_closer_->AddKeyframe(
          {writer_.session_id(), item->seq}, item->T_world_body, kf->data.T_body_camera,
          kf->data.intrinsics, std::move(kf->features), std::move(kf->words));
      if (!added.ok()) {
        Fail(added.WithContext("loop closure"));
        break;
      }
    }
    joiner_.AddKeyframe(item->seq, std::move(kf->data));
  }
  joiner_.KeyframesDone();
}

void Loop::SinkThread() {
  internal::LowerThisThreadsPriority(options_.stage_nice);
  while (auto next = joiner_.Next()) {
    if (failed()) break;
    if (options_.stage_hook) options_.stage_hook("sink");
    if (Status s = writer_.Add(std::move(next->first), std::move(next->second)); !s.ok()) {
      Fail(s.WithContext("sink"));
      break;
    }
    std::lock_guard<std::mutex> lock(result_mutex_);
    result_.chunks_sent = writer_.chunks_sent();
  }
  std::lock_guard<std::mutex> lock(fail_mutex_);
  sink_done_ = true;
  done_.notify_all();
}

LiveStatus Loop::Snapshot() const {
  LiveStatus status;
  status.wall_s = Seconds(Clock::now() - start_);
  status.frames_dropped = frames_->dropped();
  status.camera_queued = frames_->queued();
  {
    std::lock_guard<std::mutex> lock(result_mutex_);
    status.sensor_time_s = std::isnan(first_pose_t_) ? 0.0 : last_pose_t_ - first_pose_t_;
    status.frame_sets = result_.frame_sets;
    status.keyframes = result_.map.keyframe_frames.size();
    status.keyframes_deferred = result_.keyframes_deferred;
    status.chunks_sent = result_.chunks_sent;
    status.fixes_accepted = result_.localisation.accepted;
  }
  status.depth_dropped = depth_queue_.dropped();
  status.depth_queued = depth_queue_.size();
  status.keyframes_queued = keyframe_queue_.size();
  status.sink_pending = joiner_.pending();
  return status;
}

// The status, with the window rate since `*last_status` (then now).
void Loop::ReportStatus(Clock::time_point* last_status) {
  const Clock::time_point now = Clock::now();
  LiveStatus status = Snapshot();
  {
    std::lock_guard<std::mutex> lock(result_mutex_);
    status.window_hz = windows_in_period_ / std::max(1e-3, Seconds(now - *last_status));
    windows_in_period_ = 0;
  }
  if (options_.on_status) options_.on_status(status);
  *last_status = now;
}

void Loop::WaitForSink(Clock::time_point* last_status) {
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(std::max(0.05, options_.status_period_s)));
  bool stop_requested = false;
  Clock::time_point next_status = start_ + period;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(fail_mutex_);
      done_.wait_until(lock, std::min(next_status, Clock::now() + std::chrono::milliseconds(100)),
                       [this] { return sink_done_ || !error_.ok(); });
      if (sink_done_ || !error_.ok()) return;
    }
    if (!stop_requested && options_.stop != nullptr && options_.stop->load()) {
      stop_requested = true;
      result_.stopped = true;
      source_.Stop();  // Every stream ends; the stages drain and the sink finishes.
    }
    if (Clock::now() >= next_status) {
      ReportStatus(last_status);
      next_status = *last_status + period;
    }
  }
}

Status Loop::CommitWithRetry() {
  // A server that is away is waited for (HttpMapSink keeps the chunks meanwhile).
  const Clock::time_point deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(
                         std::chrono::duration<double>(options_.commit_retry_s));
  const std::string parameters = MapperParametersJson(
      options_.mapper, options_.mapper.keyframes, 0,
      rig_.streams[static_cast<size_t>(mapped_stream_)].frames.size(), loop_closer_.has_value());
  for (;;) {
    StatusOr<int64_t> version = writer_.Commit(
        loop_closer_ ? &*loop_closer_ : nullptr,
        "session " + std::to_string(writer_.session_id()) + " from " + rig_.root + " (live)",
        parameters, &result_.map.loops, &result_.map.rooms);
    if (version.ok()) {
      result_.map.version_id = *version;
      return Status::Ok();
    }
    if (version.status().code() != StatusCode::kUnavailable || Clock::now() > deadline) {
      return version.status().WithContext("commit");
    }
    std::this_thread::sleep_for(std::chrono::seconds(2));
  }
}

void Loop::CollectCounts() {
  if (terrain_) result_.map.terrain = terrain_->stats();
  result_.track_s = odometry_->track_s();
  result_.estimate_s = odometry_->estimate_s();
  result_.chunks_sent = writer_.chunks_sent();
  result_.depth_dropped = depth_queue_.dropped();
  result_.camera_queue_high = frames_->high_water();
  result_.depth_queue_high = depth_queue_.high_water();
  result_.keyframe_queue_high = keyframe_queue_.high_water();
  for (const StreamCounts& counts : frames_->counts()) {
    if (counts.delivered == 0 && counts.error.empty()) continue;
    result_.streams.push_back(counts);
    if (!counts.error.empty()) {
      result_.map.warnings.push_back("stream " + counts.name + " ended: " + counts.error);
    }
  }
  result_.sequence_s = std::isnan(first_pose_t_) ? 0.0 : last_pose_t_ - first_pose_t_;
}

StatusOr<LiveResult> Loop::Run(const std::string& map_name) {
  const double cpu_start = CpuSeconds();
  EXO_RETURN_IF_ERROR(Setup(map_name));
  std::thread sink([this] { SinkThread(); });
  std::thread keyframes([this] { KeyframeThread(); });
  std::thread terrain;
  if (terrain_) {
    terrain = std::thread([this] { TerrainThread(); });
  } else {
    joiner_.SubmapsDone();
  }
  std::thread localise;
  if (options_.relocalise) localise = std::thread([this] { LocaliseThread(); });
  std::thread odometry([this] { OdometryThread(); });
  if (Status started = source_.Start(this); !started.ok()) Fail(started);

  Clock::time_point last_status = start_;
  WaitForSink(&last_status);
  source_.Stop();
  odometry.join();
  if (terrain.joinable()) terrain.join();
  keyframes.join();
  sink.join();
  if (localise.joinable()) localise.join();
  {
    std::lock_guard<std::mutex> lock(fail_mutex_);
    if (!error_.ok()) {
      writer_.Abort();
      return error_;
    }
  }
  ReportStatus(&last_status);  // The last status: how the walk ended.
  if (Status committed = CommitWithRetry(); !committed.ok()) {
    writer_.Abort();
    return committed;
  }
  CollectCounts();
  result_.wall_s = Seconds(Clock::now() - start_);
  result_.cpu_s = CpuSeconds() - cpu_start;
  result_.source_decode_cpu_s = source_.decode_cpu_s();
  return std::move(result_);
}

}  // namespace

Status LiveLoopOptions::Validate() const {
  if (odometry.frame_stride != 1) {
    return InvalidArgumentError("the live loop uses every frame (odometry frame_stride 1)");
  }
  EXO_RETURN_IF_ERROR(mapper.Validate());
  if (camera_queue == 0 || depth_queue == 0 || keyframe_queue == 0) {
    return InvalidArgumentError("queue bounds must be >= 1");
  }
  if (!(max_wait_s >= 0.0)) return InvalidArgumentError("max_wait_s must be >= 0");
  if (stage_nice < 0 || stage_nice > 19) {
    return InvalidArgumentError("stage_nice must be 0..19, got " + std::to_string(stage_nice));
  }
  if (!(window_m >= 2 * mapper.terrain_mapper.map.resolution_m) ||
      window_m * 0.7072 > 0.5 * mapper.terrain_mapper.map.length_m) {
    return InvalidArgumentError("terrain window of " + std::to_string(window_m) +
                                " m must span two cells and fit the rolling map at any heading");
  }
  EXO_RETURN_IF_ERROR(traversability.Validate());
  if (!(window_max_hz >= 0.0)) return InvalidArgumentError("window_max_hz must be >= 0");
  if (!(status_period_s > 0.0)) return InvalidArgumentError("status_period_s must be > 0");
  if (!(commit_retry_s >= 0.0)) return InvalidArgumentError("commit_retry_s must be >= 0");
  if (!(localize_degraded_interval_s > 0.0)) {
    return InvalidArgumentError("localize_degraded_interval_s must be > 0");
  }
  EXO_RETURN_IF_ERROR(localiser.Validate());
  return Status::Ok();
}

StatusOr<LiveResult> RunLive(SensorSource& source, const std::string& map_name,
                             const LiveLoopOptions& options, core::MapSink* sink) {
  EXO_RETURN_IF_ERROR(options.Validate());
  Loop loop(source, options, sink);
  return loop.Run(map_name);
}

double Quantile(std::vector<double> values, double p) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values.begin(), values.end());
  const double rank = std::ceil(std::clamp(p, 0.0, 1.0) * static_cast<double>(values.size()));
  const size_t index = rank < 1.0 ? 0 : static_cast<size_t>(rank) - 1;
  return values[std::min(index, values.size() - 1)];
}

}  // namespace exo::pipeline::live
