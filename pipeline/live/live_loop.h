// The onboard loop, live (DESIGN.md "The live loop", README "The live loop"): sensor data from a
// SensorSource runs through stages on their own threads with bounded queues between them,
// ordered by urgency:
//
//   source threads --(per-stream queues)--> odometry: frame sets in time order -> pose
//     --(depth queue)--> terrain: rolling elevation map at depth rate, the traversability window
//                        around the body, a submap at each keyframe
//     --(keyframe queue)--> keyframes: image encoding, ORB features and words, room labels,
//                           loop-closure search
//     --> sink: keyframes joined with their submaps into chunks, sent to the MapSink (the local
//         store, or the server through HttpMapSink with its offline queue)
//   at the end: pose graph, rooms with fused terrain, commit (pipeline/session_writer.h).
//
// Drop rules (a live source is never held up; a paced one, a recording read as fast as possible,
// waits instead and nothing is dropped):
//  - per camera or RGB-D stream at most `camera_queue` frames wait for the odometry; a new frame
//    into a full queue drops that stream's oldest. IMU samples are never dropped.
//  - at most `depth_queue` depth frames and poses wait for the terrain stage; a new one into a
//    full queue drops the oldest of them (keyframe markers are never dropped).
//  - while `keyframe_queue` keyframes wait for encoding, the selector takes no new keyframe
//    (the next frame that qualifies becomes the keyframe instead): counted as deferred.
//  - the sink never drops: while the server is away, HttpMapSink keeps chunks on disk.
// The odometry waits for a frame set until every stream has delivered up to its time and the
// IMU one sample at or past it (the pose goes out then); the window solve after the pose waits
// for the next IMU sample. A live source's stream that is late by more than `max_wait_s` is not
// waited for (its frame joins no set; a stream silent for a second is not waited for at all).
#ifndef EXO_PIPELINE_LIVE_LIVE_LOOP_H_
#define EXO_PIPELINE_LIVE_LIVE_LOOP_H_

#include <atomic>
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "core/grid_map.h"
#include "core/map_sink.h"
#include "core/se3.h"
#include "core/status.h"
#include "core/trajectory.h"
#include "pipeline/live/sensor_source.h"
#include "pipeline/odometry/odometry.h"
#include "pipeline/offline_mapper.h"
#include "pipeline/place/localiser.h"
#include "pipeline/terrain/traversability.h"

namespace exo::pipeline::live {

// The traversability of the square around the body, as the controller reads it.
struct TerrainWindow {
  double timestamp_s = 0.0;         // Of the newest depth frame in it.
  Clock::time_point frame_arrival;  // When that frame reached the loop.
  core::SE3 T_world_body;
  // In the body's gravity-aligned frame (origin at the body, x ahead): layers elevation,
  // traversability and step_height (pipeline/terrain/traversability.h).
  core::GridMap grid;
};

// Localisation mode: where the body is in a prior map, from one RGB-D frame of the mapped camera
// (whose extrinsics are T_body_camera). Called on the localisation thread, so it may take a
// server's round trip. Returns the body's pose in the map (T_map_body), nullopt when the frame
// was not localised, or an error (counted; the loop goes on without that answer).
using RelocaliseFn = std::function<StatusOr<std::optional<core::SE3>>(
    const core::RgbdFrame& frame, const core::SE3& T_body_camera)>;

// A snapshot of the loop while it runs.
struct LiveStatus {
  double sensor_time_s = 0.0;  // Of the newest pose, from the first packet.
  double wall_s = 0.0;
  size_t frame_sets = 0;
  size_t frames_dropped = 0;  // Camera and RGB-D frames, all streams.
  size_t depth_dropped = 0;   // Depth frames and poses the terrain stage dropped.
  size_t keyframes = 0;
  size_t keyframes_deferred = 0;
  size_t chunks_sent = 0;
  size_t camera_queued = 0;  // Frames waiting for the odometry, all streams.
  size_t depth_queued = 0;
  size_t keyframes_queued = 0;
  size_t sink_pending = 0;    // Keyframes encoded, not yet in a sent chunk.
  size_t fixes_accepted = 0;  // Localisation mode.
  double window_hz = 0.0;     // Terrain window refreshes over the last status period.
};

struct LiveLoopOptions {
  OdometryOptions odometry;
  // Keyframes (with the turn rule resolved by the caller: OfflineMapperOptions::turn is not
  // read), images, terrain, rooms, place features and loop closure, the mapped RGB-D stream,
  // the device name and the chunk size. Its poses, frame range and progress are not used.
  OfflineMapperOptions mapper;
  size_t camera_queue = 4;     // Default: 4 frames per stream (200 ms at 20 Hz).
  size_t depth_queue = 8;      // Default: 8 (about 270 ms of two 15 Hz cameras).
  size_t keyframe_queue = 16;  // Default: 16.
  double max_wait_s = 0.05;    // Default: 50 ms.
  // Nice steps below the pose path for the stages behind it (terrain, keyframes, sink,
  // localisation): on a busy machine they wait for a core, not the next pose. 0: same priority.
  // Default: 5.
  int stage_nice = 5;
  // The terrain window: side [m], the patient's stride and step, the most refreshes per second.
  double window_m = 2.0;  // Default: 2 m.
  terrain::StepTraversabilityOptions traversability;
  double window_max_hz = 30.0;   // Default: 30 Hz (every depth frame of two 15 Hz cameras).
  double status_period_s = 1.0;  // Default: 1 s.
  // How long a commit the sink cannot deliver (server away) is retried. Default: 120 s.
  double commit_retry_s = 120.0;
  // Localisation mode, when set: a query for every keyframe, and for the mapped camera's frames
  // while the odometry is degraded (at most one per localize_degraded_interval_s). One query
  // waits at most: a newer one replaces it (a paced source waits instead). Fixes are fused with
  // the odometry as `exosense localize` fuses them (place::Localiser); the pose path never waits
  // for an answer, it applies the latest accepted correction.
  RelocaliseFn relocalise;
  double localize_degraded_interval_s = 0.5;  // Default: 0.5 s.
  place::LocaliserOptions localiser;
  // Set from anywhere (e.g. a signal handler) to end the walk: the source is stopped and what
  // arrived so far is committed. May be null.
  const std::atomic<bool>* stop = nullptr;

  // Called on the odometry thread with each pose (keep it short: it is the pose path): the pose
  // tracked against the map's landmarks, handed on before the window solve of a keyframe
  // (VisualInertialOdometry::TrackFrameSet).
  std::function<void(double timestamp_s, const EstimatorState& state)> on_pose;
  // Localisation mode: called on the odometry thread with each pose in the map frame, once a
  // correction exists (the latest one composed with the odometry pose).
  std::function<void(double timestamp_s, const core::SE3& T_map_body)> on_map_pose;
  // Called on the terrain thread with each window refresh.
  std::function<void(const TerrainWindow& window)> on_window;
  // Called on RunLive's thread every status_period_s, and once when the walk has ended.
  std::function<void(const LiveStatus& status)> on_status;
  // Test seam: called by each stage ("odometry", "terrain", "keyframes", "sink") before each
  // item it processes, e.g. to make one stage slow.
  std::function<void(const char* stage)> stage_hook;

  Status Validate() const;
};

struct StreamCounts {
  std::string name;
  size_t delivered = 0;
  size_t used = 0;     // In a frame set (cameras, RGB-D) or fed to the odometry (IMU).
  size_t dropped = 0;  // By the camera_queue rule.
  size_t late = 0;     // Arrived after its frame set was processed (max_wait_s).
  std::string error;   // The source's, when the stream ended with one.
};

struct LocalisationCounts {
  size_t queries = 0;                   // Sent to the relocaliser.
  size_t replaced = 0;                  // Waiting queries a newer one replaced.
  size_t errors = 0;                    // Queries that failed (e.g. the server was away).
  size_t offered = 0;                   // Localised fixes.
  size_t accepted = 0;                  // By the localiser's agreement with the odometry.
  std::vector<std::string> rejections;  // Of offered fixes, the localiser's reasons.
  core::Trajectory fixes;               // Accepted, T_map_body at the query frame's time.
  core::Trajectory map_poses;           // Every pose once localised, in the map frame.
  std::vector<double> round_trip_s;     // Per query, from its frame's arrival to its answer.
};

struct LiveResult {
  OfflineMapResult map;  // Session, version, keyframes, rooms, loops, terrain statistics.
  // Every pose after its window solve (FinishFrameSet), as RunOdometry gives it; on_pose had the
  // pose before the solve.
  core::Trajectory trajectory;
  size_t frame_sets = 0;
  size_t degraded = 0;
  // Where the odometry's time went: frame sets that were window keyframes (each a window solve),
  // and the wall time of tracking (with stereo matching) and of the estimator [s].
  size_t window_solves = 0;
  double track_s = 0.0, estimate_s = 0.0;
  // Images tracked while the loop waited for their frame set (attached RGB-D frames, tracked off
  // the trigger's path: FrameSetAssembler's previews).
  size_t tracked_ahead = 0;
  std::vector<StreamCounts> streams;
  size_t depth_dropped = 0;  // Depth frames and poses the terrain stage dropped.
  size_t keyframes_deferred = 0;
  size_t chunks_sent = 0;
  size_t camera_queue_high = 0, depth_queue_high = 0, keyframe_queue_high = 0;
  // Per frame set: from its timestamp reached (its first member's arrival) to its pose handed to
  // on_pose and returned [s].
  std::vector<double> pose_latency_s;
  // Per window refresh: time since the previous one, and the window's age when published (from
  // the newest depth frame's arrival) [s].
  std::vector<double> window_period_s;
  std::vector<double> window_age_s;
  double wall_s = 0.0;
  double cpu_s = 0.0;  // Process CPU time over the run (all threads, the source's too).
  double source_decode_cpu_s = 0.0;  // Of which the source's decoding (SensorSource).
  double sequence_s = 0.0;           // Sensor time from the first to the last pose.
  bool stopped = false;              // Ended by LiveLoopOptions::stop.
  LocalisationCounts localisation;
};

// Runs the loop over `source` into map `map_name` of `sink` until every stream has ended (or
// `stop` is set), then commits the session. On an error the session is aborted and the error
// names the stage. Starts and stops the source.
StatusOr<LiveResult> RunLive(SensorSource& source, const std::string& map_name,
                             const LiveLoopOptions& options, core::MapSink* sink);

// The p-quantile (0..1) of `values` (nearest rank); NaN when empty.
double Quantile(std::vector<double> values, double p);

}  // namespace exo::pipeline::live

#endif  // EXO_PIPELINE_LIVE_LIVE_LOOP_H_
