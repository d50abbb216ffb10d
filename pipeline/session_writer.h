// One mapping session written into a MapSink as its keyframes come: each keyframe encoded from its
// decoded RGB-D frame (EncodeKeyframe), keyframes and their terrain submaps sent in atomic chunks,
// and at the end the pose graph optimised (when loops were looked for), the rooms made with their
// fused terrain and the session committed as a version. The batch mapper (offline_mapper.h) and
// the live loop (live/live_loop.h) write through it, so both make the same map from the same
// keyframes.
#ifndef EXO_PIPELINE_SESSION_WRITER_H_
#define EXO_PIPELINE_SESSION_WRITER_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/map_sink.h"
#include "core/rgbd_frame.h"
#include "core/status.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/offline_mapper.h"

namespace exo::pipeline {

// A keyframe as stored, with its place-recognition features and words (empty without a
// vocabulary) for the loop closer.
struct EncodedKeyframe {
  core::KeyframeData data;
  std::vector<place::Feature> features;
  std::vector<uint32_t> words;
};

// Encodes `frame` of RGB-D sensor `sensor` as keyframe `seq` at body pose T_world_body: JPEG
// colour, quantised depth, room labels (options.room_labeler) and ORB features with their words
// (options.vocabulary).
StatusOr<EncodedKeyframe> EncodeKeyframe(const core::RgbdFrame& frame, const SensorInfo& sensor,
                                         int32_t seq, const core::SE3& T_world_body,
                                         const OfflineMapperOptions& options);

// Not thread-safe: one caller, keyframes in order. `sink` must outlive the writer.
class SessionWriter {
 public:
  SessionWriter(const OfflineMapperOptions& options, core::MapSink* sink)
      : options_(options), sink_(sink) {}

  // Starts the session. Call once, first.
  Status Begin(const std::string& map_name, const core::SessionInfo& info);
  int64_t session_id() const { return session_id_; }

  // Adds the next keyframe (seq = keyframes so far) with its submap (none without terrain); a
  // chunk is sent every OfflineMapperOptions::keyframes_per_chunk keyframes.
  Status Add(core::KeyframeData keyframe, std::optional<core::SubmapData> submap);
  size_t keyframes() const { return mapped_.size(); }
  size_t chunks_sent() const { return chunks_sent_; }

  // Sends the last chunk, optimises `loops` (null: the poses stay as given; its result goes to
  // `loop_stats`), makes the rooms with their fused terrain and commits with `parameters_json`.
  // Returns the version id; `rooms` gets the rooms written.
  StatusOr<int64_t> Commit(const graph::LoopCloser* loops, const std::string& description,
                           const std::string& parameters_json, OfflineMapResult::Loops* loop_stats,
                           size_t* rooms);

  // Aborts the session (best effort: the caller's error is what matters). Safe to call twice or
  // before Begin.
  void Abort();

 private:
  struct MappedKeyframe {
    double t_s;
    core::SE3 T_world_body;
    core::GridMap submap;  // Elevation only, invalid cells NaN; empty without terrain.
    std::vector<core::LabelScore> labels;  // The room labeller's, when there is one.
  };
  Status SendChunk();
  StatusOr<std::vector<core::RoomData>> MakeRooms() const;
  std::vector<core::RoomData> RoomsFromSamples() const;
  StatusOr<std::vector<core::RoomData>> RoomsFromLabels() const;

  OfflineMapperOptions options_;
  core::MapSink* sink_;
  int64_t session_id_ = 0;
  bool open_ = false;
  std::vector<MappedKeyframe> mapped_;
  core::SessionChunk chunk_;
  size_t chunks_sent_ = 0;
};

// The version's record of how it was built (VersionRequest::parameters_json): the mapper's
// options, with the keyframe selector's resolved turn rule and the mapped frame range.
std::string MapperParametersJson(const OfflineMapperOptions& options,
                                 const KeyframeSelectorOptions& keyframes, size_t first_frame,
                                 size_t end_frame, bool loop_closure);

// SessionInfo::sensor_config: the rig of `sequence` as JSON.
std::string SensorConfigJson(const Sequence& sequence);

// The selector's options once OfflineMapperOptions::turn is resolved for `sequence`.
KeyframeSelectorOptions ResolveTurn(const Sequence& sequence, const OfflineMapperOptions& options);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_SESSION_WRITER_H_
