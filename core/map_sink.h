// MapSink: where the pipeline writes what it maps (DESIGN.md data flow). The embedded default is
// the local SQLite store (storage::OpenSqliteMapStore); a device streams to the server over HTTP
// through the client library implementing the same interface. The same pipeline code path serves
// offline processing of a recorded folder and live streaming.
#ifndef EXO_CORE_MAP_SINK_H_
#define EXO_CORE_MAP_SINK_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera_model.h"
#include "core/grid_map.h"
#include "core/imu_sample.h"
#include "core/se3.h"
#include "core/status.h"

namespace exo::core {

// An opaque encoded payload: `codec` names its format ("jpeg", "png16", "orb-v1", "bow-v1", ...).
// The module that produces a payload owns its layout; the store only keeps it, content-addressed.
struct Blob {
  std::string codec;
  std::string bytes;
  bool empty() const { return bytes.empty(); }
};

// An encoded image as stored: "jpeg" (8-bit colour), "png16" (16-bit single-channel depth) or
// "depth-vst16" (depth quantised in steps of its noise; pipeline/keyframe_encoder.h decodes it).
// Depth may be smaller than colour by an integer factor: its width/height say so.
struct EncodedImage {
  std::string codec;
  std::string bytes;
  int width = 0;
  int height = 0;
};

// A recording of one home by one device.
struct SessionInfo {
  std::string device;         // e.g. "exosense-unit-03" or "dataset".
  std::string source;         // Where the data came from (dataset folder, stream id).
  std::string sensor_config;  // JSON description of the rig (sensors, extrinsics).
  std::string pose_source;    // "groundtruth", "odometry", "external:<file>".
  double start_time_s = 0.0;  // Timestamp of the first frame.
};

// Score of one room class for a keyframe (e.g. CLIP similarity turned into a probability).
struct LabelScore {
  std::string label;
  float score = 0.0f;
};

// One keyframe, immutable once written.
struct KeyframeData {
  int32_t seq = 0;  // 0-based order within its session; unique per session.
  double timestamp_s = 0.0;
  SE3 T_world_body;   // Odometry (or given) pose of the body at timestamp_s.
  SE3 T_body_camera;  // Extrinsics of the camera whose images these are.
  CameraIntrinsics intrinsics;
  double depth_scale_m = 1e-3;  // Metres per depth unit in `depth`.
  EncodedImage color;           // "jpeg".
  EncodedImage depth;           // "png16" or "depth-vst16"; may be empty (no depth).
  // Place recognition and room payloads; empty when the pipeline did not compute them.
  Blob features;  // Keypoints, descriptors and 3D points (pipeline/place defines the codec).
  Blob bow;       // Bag-of-words vector (pipeline/place).
  std::vector<float> room_embedding;    // Image embedding for room classification.
  std::vector<LabelScore> room_labels;  // Distribution over room classes.
};

// The local terrain map around a keyframe, in the keyframe body's gravity-aligned frame (origin at
// the body, z up, yaw of the body), so it moves with the node when the graph is optimised.
struct SubmapData {
  int32_t keyframe_seq = 0;  // A keyframe of the same session (in this or an earlier chunk).
  GridMap grid;              // Layers such as "elevation", "variance".
};

// A part of a session written atomically. `chunk_id` makes the write idempotent: sending the same
// chunk again is a no-op, so an upload can be resumed after a dropped connection.
struct SessionChunk {
  std::string chunk_id;  // 1-128 printable characters, unique within the session.
  std::vector<KeyframeData> keyframes;
  std::vector<SubmapData> submaps;
  std::vector<ImuSample> imu;  // Increasing timestamps.
};

// A keyframe named independently of the store's row ids: its session and sequence number.
struct KeyframeRef {
  int64_t session_id = 0;
  int32_t seq = 0;
  friend bool operator==(const KeyframeRef&, const KeyframeRef&) = default;
  friend auto operator<=>(const KeyframeRef&, const KeyframeRef&) = default;
};

enum class EdgeKind { kOdometry, kLoop, kInterSession };

// A relative-pose constraint of the pose graph: T_from_to measured with `information` (6x6,
// ordered translation then rotation, in the tangent space of T_from_to).
struct GraphEdge {
  EdgeKind kind = EdgeKind::kOdometry;
  KeyframeRef from;
  KeyframeRef to;
  SE3 T_from_to;
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Identity();
};

// A room of a version: a labelled set of keyframes on one floor, optionally with its fused terrain
// (in the map frame).
struct RoomData {
  int32_t room_id = 0;  // Unique within the version.
  std::string label;    // "kitchen", "corridor", ...
  int32_t floor = 0;
  std::vector<KeyframeRef> keyframes;
  std::optional<GridMap> terrain;
};

// What a version holds. Every keyframe it names must belong to the map.
struct VersionContent {
  struct Pose {
    KeyframeRef keyframe;
    SE3 T_world_body;  // Optimised pose in this version.
  };
  std::vector<Pose> poses;  // The version's keyframes.
  std::vector<GraphEdge> edges;
  std::vector<RoomData> rooms;
};

// What a committed session's version records besides its keyframes.
struct VersionRequest {
  std::string description;
  std::string parameters_json = "{}";  // Parameters used to build it (keyframe spacing, ...).
  // The whole content of the new version (e.g. after pose-graph optimisation). When absent, the
  // version is its parent's content plus the session's keyframes at their odometry poses.
  std::optional<VersionContent> content;
  // When `content` is absent: the rooms this session adds (naming its own keyframes only), on
  // top of the parent's rooms; their room ids are shifted past the parent's largest.
  std::vector<RoomData> rooms;
  // When `content` is absent: optimised poses of this session's keyframes (e.g. after its pose
  // graph closed loops) replacing their odometry poses; keyframes not named keep theirs.
  std::vector<VersionContent::Pose> session_poses;
  // When `content` is absent: graph edges the session adds after the parent's; each joins a
  // keyframe of this session to one of this session or of the parent version.
  std::vector<GraphEdge> edges;
};

// Not thread-safe unless an implementation says so. A session is written by one caller.
class MapSink {
 public:
  virtual ~MapSink() = default;

  // Starts a session in map `map_name` (created when absent) and returns its id.
  virtual StatusOr<int64_t> BeginSession(const std::string& map_name, const SessionInfo& info) = 0;

  // Appends a chunk to an open session, atomically (all or nothing). Resending a chunk id that was
  // stored with the same content succeeds without writing; with different content it fails.
  virtual Status AppendChunk(int64_t session_id, const SessionChunk& chunk) = 0;

  // Closes the session and writes a new map version on top of the map's latest version. Returns
  // the version id. Atomic.
  virtual StatusOr<int64_t> CommitSession(int64_t session_id, const VersionRequest& request) = 0;

  // Marks an open session as aborted; its keyframes never become part of a version.
  virtual Status AbortSession(int64_t session_id) = 0;
};

// Name of an edge kind as stored and served: "odometry", "loop", "inter_session".
const char* EdgeKindName(EdgeKind kind);
StatusOr<EdgeKind> ParseEdgeKind(const std::string& name);

}  // namespace exo::core

#endif  // EXO_CORE_MAP_SINK_H_
