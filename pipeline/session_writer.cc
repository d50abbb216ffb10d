#include "pipeline/session_writer.h"

#include <map>

#include <nlohmann/json.hpp>

#include "core/json_forms.h"
#include "pipeline/graph/loop_closer.h"
#include "pipeline/place/vocabulary.h"
#include "pipeline/rooms/room_labeler.h"

namespace exo::pipeline {

std::string SensorConfigJson(const Sequence& sequence) {
  nlohmann::json sensors = nlohmann::json::array();
  for (const SensorStream& stream : sequence.streams) {
    const SensorInfo& s = stream.sensor;
    nlohmann::json j = {{"name", s.name},
                        {"rate_hz", s.rate_hz},
                        {"T_body_sensor", core::PoseToJson(s.T_body_sensor)}};
    switch (s.kind) {
      case SensorKind::kCamera:
        j["kind"] = "camera";
        break;
      case SensorKind::kRgbd:
        j["kind"] = "rgbd";
        break;
      case SensorKind::kImu:
        j["kind"] = "imu";
        break;
    }
    if (s.kind != SensorKind::kImu) {
      j["camera"] = core::IntrinsicsToJson(s.intrinsics);
    }
    if (s.kind == SensorKind::kRgbd) j["depth_scale_m"] = s.depth_scale_m;
    sensors.push_back(std::move(j));
  }
  return nlohmann::json{{"format", sequence.format}, {"sensors", std::move(sensors)}}.dump();
}

KeyframeSelectorOptions ResolveTurn(const Sequence& sequence, const OfflineMapperOptions& options) {
  KeyframeSelectorOptions keyframes = options.keyframes;
  switch (options.turn) {
    case OfflineMapperOptions::Turn::kAuto:
      if (!keyframes.up_world && options.poses.empty())
        keyframes.up_world = sequence.groundtruth_up;
      break;
    case OfflineMapperOptions::Turn::kHeading:
      if (!keyframes.up_world) keyframes.up_world = Eigen::Vector3d::UnitZ();
      break;
    case OfflineMapperOptions::Turn::kRotation:
      keyframes.up_world.reset();
      break;
  }
  return keyframes;
}

StatusOr<EncodedKeyframe> EncodeKeyframe(const core::RgbdFrame& frame, const SensorInfo& sensor,
                                         int32_t seq, const core::SE3& T_world_body,
                                         const OfflineMapperOptions& options) {
  const ImageEncoderOptions& images = options.images;
  EncodedKeyframe out;
  core::KeyframeData& kf = out.data;
  kf.seq = seq;
  kf.timestamp_s = frame.timestamp_s;
  kf.T_world_body = T_world_body;
  kf.T_body_camera = sensor.T_body_sensor;
  kf.intrinsics = frame.intrinsics;
  kf.depth_scale_m = frame.depth_scale_m;
  EXO_ASSIGN_OR_RETURN(kf.color, EncodeColorJpeg(frame.color, images));
  if (!frame.depth.empty()) {
    EXO_ASSIGN_OR_RETURN(kf.depth, EncodeKeyframeDepth(frame.depth, frame.depth_scale_m,
                                                       sensor.depth_noise, images));
  }
  if (options.room_labeler) {
    EXO_RETURN_IF_ERROR(rooms::LabelKeyframe(*options.room_labeler, frame.color, &kf));
    // The built-in labeller's appearance descriptor (5,810 values, 23 kB) is recomputed from the
    // stored colour image when needed; only encoder embeddings (CLIP: 512) are worth storing.
    if (options.room_labeler->name() == "prototype") kf.room_embedding.clear();
  }
  if (options.vocabulary) {
    EXO_ASSIGN_OR_RETURN(std::unique_ptr<core::CameraModel> camera,
                         core::CreateCameraModel(frame.intrinsics));
    EXO_ASSIGN_OR_RETURN(
        out.features, place::ExtractFeatures(frame.color, frame.depth, frame.depth_scale_m, *camera,
                                             options.features));
    out.words = place::QuantiseFeatures(*options.vocabulary, out.features);
    kf.bow = place::EncodeWords(*options.vocabulary, out.words);
    kf.features = place::EncodeFeatures(out.features);
  }
  return out;
}

Status SessionWriter::Begin(const std::string& map_name, const core::SessionInfo& info) {
  EXO_ASSIGN_OR_RETURN(session_id_, sink_->BeginSession(map_name, info));
  open_ = true;
  return Status::Ok();
}

Status SessionWriter::Add(core::KeyframeData keyframe, std::optional<core::SubmapData> submap) {
  const size_t k = mapped_.size();
  MappedKeyframe m{keyframe.timestamp_s, keyframe.T_world_body, {}, keyframe.room_labels};
  if (submap) {
    m.submap = terrain::FusionInput(submap->grid, options_.room_fusion.max_variance_m2);
    chunk_.submaps.push_back(*std::move(submap));
  }
  mapped_.push_back(std::move(m));
  if (chunk_.keyframes.empty()) chunk_.chunk_id = "keyframes-" + std::to_string(k);
  chunk_.keyframes.push_back(std::move(keyframe));
  if (chunk_.keyframes.size() == options_.keyframes_per_chunk) return SendChunk();
  return Status::Ok();
}

Status SessionWriter::SendChunk() {
  if (chunk_.keyframes.empty()) return Status::Ok();
  EXO_RETURN_IF_ERROR(sink_->AppendChunk(session_id_, chunk_));
  ++chunks_sent_;
  chunk_.keyframes.clear();
  chunk_.submaps.clear();
  return Status::Ok();
}

StatusOr<int64_t> SessionWriter::Commit(const graph::LoopCloser* loops,
                                        const std::string& description,
                                        const std::string& parameters_json,
                                        OfflineMapResult::Loops* loop_stats, size_t* rooms) {
  EXO_RETURN_IF_ERROR(SendChunk());
  core::VersionRequest request;
  if (loops != nullptr) {
    StatusOr<graph::LoopClosureResult> closed = loops->Optimise();
    if (!closed.ok()) return closed.status().WithContext("pose graph");
    // The optimised poses move the keyframes and, with them, their submaps (elastic map).
    for (size_t k = 0; k < mapped_.size(); ++k) {
      mapped_[k].T_world_body = closed->poses[k].T_world_body;
    }
    *loop_stats = {closed->loop_candidates,    closed->loops_accepted,    closed->loops_rejected,
                   closed->loops_inconsistent, closed->loops_unconfirmed, closed->relocalise_s,
                   closed->optimise_s};
    request.session_poses = std::move(closed->poses);
    if (options_.commit_graph_edges) request.edges = std::move(closed->edges);
  }
  EXO_ASSIGN_OR_RETURN(request.rooms, MakeRooms());
  *rooms = request.rooms.size();
  request.description = description;
  request.parameters_json = parameters_json;
  EXO_ASSIGN_OR_RETURN(const int64_t version, sink_->CommitSession(session_id_, request));
  open_ = false;
  return version;
}

void SessionWriter::Abort() {
  if (open_) (void)sink_->AbortSession(session_id_);
  open_ = false;
}

// Rooms (without terrain; room_id = index) from the label samples: a keyframe in no room joins
// the previous keyframe's room.
std::vector<core::RoomData> SessionWriter::RoomsFromSamples() const {
  const std::vector<MappedKeyframe>& keyframes = mapped_;
  const int64_t session_id = session_id_;
  const std::vector<RoomLabelSample>& samples = options_.room_labels;
  std::map<int, core::RoomData> rooms;  // By the labels' room index.
  int current = samples.empty() ? 0 : -1;
  for (size_t k = 0; k < keyframes.size(); ++k) {
    const RoomLabelSample* label = NearestRoomLabel(samples, keyframes[k].t_s);
    if (label != nullptr && label->room >= 0) {
      current = label->room;
      rooms[current].label = label->label;
      rooms[current].floor = label->floor;
    }
    if (current < 0) {  // Before the first labelled keyframe: the first room seen.
      for (const RoomLabelSample& s : samples) {
        if (s.room >= 0) {
          current = s.room;
          rooms[current].label = s.label;
          rooms[current].floor = s.floor;
          break;
        }
      }
      if (current < 0) current = 0;
    }
    core::RoomData& room = rooms[current];
    if (room.label.empty()) room.label = "unlabelled";
    room.keyframes.push_back({session_id, static_cast<int32_t>(k)});
  }
  std::vector<core::RoomData> out;
  for (auto& [index, room] : rooms) {
    room.room_id = static_cast<int32_t>(out.size());
    out.push_back(std::move(room));
  }
  return out;
}

// Rooms (without terrain) segmented from the labeller's labels at the keyframes' final positions.
StatusOr<std::vector<core::RoomData>> SessionWriter::RoomsFromLabels() const {
  const std::vector<MappedKeyframe>& keyframes = mapped_;
  std::vector<rooms::RoomKeyframe> input(keyframes.size());
  for (size_t k = 0; k < keyframes.size(); ++k) {
    input[k].ref = {session_id_, static_cast<int32_t>(k)};
    input[k].timestamp_s = keyframes[k].t_s;
    input[k].p_world = keyframes[k].T_world_body.translation();
    input[k].labels = keyframes[k].labels;
  }
  EXO_ASSIGN_OR_RETURN(rooms::RoomSegmentation segmentation,
                       rooms::SegmentRooms(input, options_.room_segmentation));
  return std::move(segmentation.rooms);
}

// The rooms, each with the median fusion of its keyframes' submaps.
StatusOr<std::vector<core::RoomData>> SessionWriter::MakeRooms() const {
  const std::vector<MappedKeyframe>& keyframes = mapped_;
  const OfflineMapperOptions& options = options_;
  std::vector<core::RoomData> rooms;
  if (options.room_labeler) {
    EXO_ASSIGN_OR_RETURN(rooms, RoomsFromLabels());
  } else {
    rooms = RoomsFromSamples();
  }
  for (core::RoomData& room : rooms) {
    std::vector<terrain::PlacedSubmap> placed;
    for (const core::KeyframeRef& ref : room.keyframes) {
      const MappedKeyframe& kf = keyframes[static_cast<size_t>(ref.seq)];
      if (kf.submap.size_x() > 0) placed.push_back({&kf.submap, kf.T_world_body});
    }
    if (placed.empty()) continue;
    StatusOr<core::GridMap> fused = terrain::FuseSubmaps(placed, options.room_fusion);
    if (fused.ok()) {
      room.terrain = std::move(fused).value();
    } else if (fused.status().code() != StatusCode::kFailedPrecondition) {
      return fused.status().WithContext("room '" + room.label + "'");
    }  // No valid cell in any submap: the room has no terrain.
  }
  return rooms;
}

std::string MapperParametersJson(const OfflineMapperOptions& options,
                                 const KeyframeSelectorOptions& keyframes, size_t first_frame,
                                 size_t end_frame, bool loop_closure) {
  return nlohmann::json{
      {"pose_source", options.pose_source},
      {"keyframe_min_distance_m", options.keyframes.min_distance_m},
      {"keyframe_min_angle_rad", options.keyframes.min_angle_rad},
      {"keyframe_turn", keyframes.up_world ? "heading" : "rotation"},
      {"jpeg_quality", options.images.jpeg_quality},
      {"place_features", options.vocabulary ? options.features.max_features : 0},
      {"vocabulary_id",
       options.vocabulary ? std::to_string(options.vocabulary->id()) : std::string()},
      {"frames", {first_frame, end_frame}},
      {"loop_closure", loop_closure},
      {"depth_downsample", options.images.depth_downsample},
      {"depth_step_sigmas", options.images.depth_step_sigmas},
      {"terrain", options.terrain},
      {"terrain_resolution_m", options.terrain_mapper.map.resolution_m},
      {"submap_length_m", options.terrain_mapper.submap_length_m},
      {"room_source", options.room_labeler          ? options.room_labeler->name()
                      : options.room_labels.empty() ? "none"
                                                    : "labels"}}
      .dump();
}

}  // namespace exo::pipeline
