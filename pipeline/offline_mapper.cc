#include "pipeline/offline_mapper.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "core/json_forms.h"
#include "pipeline/graph/loop_closer.h"
#include "pipeline/place/place_database.h"
#include "pipeline/place/vocabulary.h"
#include "pipeline/rooms/room_labeler.h"

namespace exo::pipeline {
namespace {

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

// Encodes frame `index` of `stream` as a keyframe at pose T_world_body.
// The selector's options once OfflineMapperOptions::turn is resolved.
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

StatusOr<core::KeyframeData> MakeKeyframe(const SensorStream& stream, size_t index, int32_t seq,
                                          const core::SE3& T_world_body,
                                          const OfflineMapperOptions& options,
                                          std::vector<place::Feature>* features_out,
                                          std::vector<uint32_t>* words_out) {
  const ImageEncoderOptions& images = options.images;
  EXO_ASSIGN_OR_RETURN(core::RgbdFrame frame, LoadRgbdFrame(stream, index));
  core::KeyframeData kf;
  kf.seq = seq;
  kf.timestamp_s = frame.timestamp_s;
  kf.T_world_body = T_world_body;
  kf.T_body_camera = stream.sensor.T_body_sensor;
  kf.intrinsics = frame.intrinsics;
  kf.depth_scale_m = frame.depth_scale_m;
  EXO_ASSIGN_OR_RETURN(kf.color, EncodeColorJpeg(frame.color, images));
  if (!frame.depth.empty()) {
    EXO_ASSIGN_OR_RETURN(kf.depth, EncodeKeyframeDepth(frame.depth, frame.depth_scale_m,
                                                       stream.sensor.depth_noise, images));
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
    EXO_ASSIGN_OR_RETURN(std::vector<place::Feature> features,
                         place::ExtractFeatures(frame.color, frame.depth, frame.depth_scale_m,
                                                *camera, options.features));
    std::vector<uint32_t> words = place::QuantiseFeatures(*options.vocabulary, features);
    kf.bow = place::EncodeWords(*options.vocabulary, words);
    kf.features = place::EncodeFeatures(features);
    *features_out = std::move(features);
    *words_out = std::move(words);
  }
  return kf;
}

struct MappedKeyframe {
  double t_s;
  core::SE3 T_world_body;
  core::GridMap submap;  // Elevation only, invalid cells NaN; empty without terrain.
  std::vector<core::LabelScore> labels;  // The room labeller's, when there is one.
};

// Rooms (without terrain; room_id = index) from the label samples: a keyframe in no room joins
// the previous keyframe's room.
std::vector<core::RoomData> RoomsFromSamples(const std::vector<MappedKeyframe>& keyframes,
                                             int64_t session_id,
                                             const std::vector<RoomLabelSample>& samples) {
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
StatusOr<std::vector<core::RoomData>> RoomsFromLabels(
    const std::vector<MappedKeyframe>& keyframes, int64_t session_id,
    const rooms::RoomSegmentationOptions& options) {
  std::vector<rooms::RoomKeyframe> input(keyframes.size());
  for (size_t k = 0; k < keyframes.size(); ++k) {
    input[k].ref = {session_id, static_cast<int32_t>(k)};
    input[k].timestamp_s = keyframes[k].t_s;
    input[k].p_world = keyframes[k].T_world_body.translation();
    input[k].labels = keyframes[k].labels;
  }
  EXO_ASSIGN_OR_RETURN(rooms::RoomSegmentation segmentation, rooms::SegmentRooms(input, options));
  return std::move(segmentation.rooms);
}

// The rooms, each with the median fusion of its keyframes' submaps.
StatusOr<std::vector<core::RoomData>> MakeRooms(const std::vector<MappedKeyframe>& keyframes,
                                                int64_t session_id,
                                                const OfflineMapperOptions& options) {
  std::vector<core::RoomData> rooms;
  if (options.room_labeler) {
    EXO_ASSIGN_OR_RETURN(rooms, RoomsFromLabels(keyframes, session_id, options.room_segmentation));
  } else {
    rooms = RoomsFromSamples(keyframes, session_id, options.room_labels);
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

}  // namespace

Status OfflineMapperOptions::Validate() const {
  EXO_RETURN_IF_ERROR(keyframes.Validate());
  EXO_RETURN_IF_ERROR(images.Validate());
  if (terrain) EXO_RETURN_IF_ERROR(terrain_mapper.Validate());
  EXO_RETURN_IF_ERROR(room_fusion.Validate());
  if (room_labeler) EXO_RETURN_IF_ERROR(room_segmentation.Validate());
  if (vocabulary) EXO_RETURN_IF_ERROR(features.Validate());
  if (keyframes_per_chunk == 0) return InvalidArgumentError("keyframes_per_chunk must be > 0");
  return Status::Ok();
}

const RoomLabelSample* NearestRoomLabel(const std::vector<RoomLabelSample>& samples, double t) {
  if (samples.empty()) return nullptr;
  auto it = std::lower_bound(samples.begin(), samples.end(), t,
                             [](const RoomLabelSample& s, double v) { return s.t_s < v; });
  if (it == samples.end()) return &samples.back();
  if (it != samples.begin() && t - std::prev(it)->t_s < it->t_s - t) --it;
  return &*it;
}

StatusOr<std::vector<RoomLabelSample>> ReadRoomLabels(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFoundError(path + ": cannot open room labels");
  std::vector<RoomLabelSample> labels;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    RoomLabelSample s;
    if (!(fields >> s.t_s >> s.room >> s.label >> s.floor) || !std::isfinite(s.t_s) ||
        s.label.size() > 64) {
      return InvalidArgumentError(path + ":" + std::to_string(number) +
                                  ": expected 't room_index room_type floor'");
    }
    if (!labels.empty() && !(s.t_s > labels.back().t_s)) {
      return InvalidArgumentError(path + ":" + std::to_string(number) +
                                  ": timestamps must increase");
    }
    labels.push_back(std::move(s));
  }
  return labels;
}

StatusOr<OfflineMapResult> MapSequence(const Sequence& sequence, const std::string& map_name,
                                       const OfflineMapperOptions& options, core::MapSink* sink) {
  EXO_RETURN_IF_ERROR(options.Validate());
  const SensorStream* stream = options.rgbd_sensor.empty() ? sequence.FindFirst(SensorKind::kRgbd)
                                                           : sequence.Find(options.rgbd_sensor);
  if (stream == nullptr || stream->sensor.kind != SensorKind::kRgbd) {
    return FailedPreconditionError(
        sequence.root + ": no RGB-D stream" +
        (options.rgbd_sensor.empty() ? std::string() : " named '" + options.rgbd_sensor + "'") +
        " to map (mapping needs colour + depth)");
  }
  if (stream->frames.empty()) return FailedPreconditionError(sequence.root + ": no RGB-D frames");
  const core::Trajectory& poses = options.poses.empty() ? sequence.groundtruth : options.poses;
  if (poses.empty()) {
    return FailedPreconditionError(sequence.root +
                                   ": --poses groundtruth needs the dataset's groundtruth.txt, "
                                   "which is missing or empty");
  }

  OfflineMapResult result;
  result.frames = stream->frames.size();
  result.warnings = sequence.warnings;

  // Poses first (cheap), so that only keyframes are decoded and encoded.
  const KeyframeSelectorOptions keyframes = ResolveTurn(sequence, options);
  KeyframeSelector selector(keyframes);
  std::vector<core::SE3> keyframe_poses;
  const size_t end_frame = options.end_frame == 0
                               ? stream->frames.size()
                               : std::min(options.end_frame, stream->frames.size());
  if (options.first_frame >= end_frame) {
    return InvalidArgumentError("frames " + std::to_string(options.first_frame) + ":" +
                                std::to_string(end_frame) + " select nothing of the stream's " +
                                std::to_string(stream->frames.size()) + " frames");
  }
  for (size_t i = options.first_frame; i < end_frame; ++i) {
    StatusOr<core::SE3> T_world_body = core::InterpolatePose(poses, stream->frames[i].timestamp_s);
    if (!T_world_body.ok()) {
      ++result.frames_without_pose;
      continue;
    }
    if (selector.Consider(*T_world_body)) {
      result.keyframe_frames.push_back(i);
      keyframe_poses.push_back(*T_world_body);
    }
  }
  if (result.frames_without_pose > 0) {
    result.warnings.push_back(std::to_string(result.frames_without_pose) + " of " +
                              std::to_string(result.frames) + " frames have no " +
                              options.pose_source +
                              " pose (outside its time span or in a gap) and were not mapped");
  }
  if (result.keyframe_frames.empty()) {
    return FailedPreconditionError(sequence.root + ": no frame has a pose; nothing to map");
  }

  core::SessionInfo info;
  info.device = options.device;
  info.source = sequence.root;
  info.sensor_config = SensorConfigJson(sequence);
  info.pose_source = options.pose_source;
  info.start_time_s = stream->frames.front().timestamp_s;
  EXO_ASSIGN_OR_RETURN(result.session_id, sink->BeginSession(map_name, info));

  auto fail = [&](const Status& status) {
    (void)sink->AbortSession(result.session_id);  // Best effort; the original error matters.
    return status;
  };
  std::optional<terrain::TerrainMapper> terrain_mapper;
  if (options.terrain) {
    StatusOr<terrain::TerrainMapper> created =
        terrain::TerrainMapper::Create(sequence, poses, options.terrain_mapper);
    if (!created.ok()) return fail(created.status().WithContext("terrain"));
    terrain_mapper.emplace(std::move(created).value());
  }
  std::optional<graph::LoopCloser> loop_closer;
  if (options.loop_closure && options.vocabulary) {
    loop_closer.emplace(options.vocabulary, options.loop_closure_options);
  }
  std::vector<place::Feature> features;
  std::vector<uint32_t> words;
  std::vector<MappedKeyframe> mapped;
  core::SessionChunk chunk;
  for (size_t k = 0; k < result.keyframe_frames.size(); ++k) {
    const size_t frame_index = result.keyframe_frames[k];
    StatusOr<core::KeyframeData> kf = MakeKeyframe(*stream, frame_index, static_cast<int32_t>(k),
                                                   keyframe_poses[k], options, &features, &words);
    if (!kf.ok()) return fail(kf.status().WithContext("frame " + std::to_string(frame_index)));
    if (loop_closer) {
      Status added = loop_closer->AddKeyframe({result.session_id, static_cast<int32_t>(k)},
                                              keyframe_poses[k], kf->T_body_camera, kf->intrinsics,
                                              std::move(features), std::move(words));
      if (!added.ok()) return fail(added.WithContext("loop closure"));
    }
    MappedKeyframe m{kf->timestamp_s, keyframe_poses[k], {}, kf->room_labels};
    if (terrain_mapper) {
      // The submap holds every depth frame of every stream up to the keyframe's time.
      if (Status s = terrain_mapper->AdvanceTo(kf->timestamp_s); !s.ok()) return fail(s);
      core::SubmapData submap{static_cast<int32_t>(k), terrain_mapper->Submap(keyframe_poses[k])};
      m.submap = terrain::FusionInput(submap.grid, options.room_fusion.max_variance_m2);
      chunk.submaps.push_back(std::move(submap));
    }
    mapped.push_back(std::move(m));
    if (chunk.keyframes.empty()) chunk.chunk_id = "keyframes-" + std::to_string(k);
    chunk.keyframes.push_back(std::move(kf).value());
    if (chunk.keyframes.size() == options.keyframes_per_chunk ||
        k + 1 == result.keyframe_frames.size()) {
      if (Status s = sink->AppendChunk(result.session_id, chunk); !s.ok()) return fail(s);
      chunk.keyframes.clear();
      chunk.submaps.clear();
    }
    if (options.progress) options.progress(frame_index + 1, result.frames);
  }
  if (options.progress) options.progress(result.frames, result.frames);
  if (terrain_mapper) result.terrain = terrain_mapper->stats();
  core::VersionRequest request;
  if (loop_closer) {
    StatusOr<graph::LoopClosureResult> closed = loop_closer->Optimise();
    if (!closed.ok()) return fail(closed.status().WithContext("pose graph"));
    // The optimised poses move the keyframes and, with them, their submaps (elastic map).
    for (size_t k = 0; k < mapped.size(); ++k) {
      mapped[k].T_world_body = closed->poses[k].T_world_body;
    }
    result.loops = {closed->loop_candidates,    closed->loops_accepted,    closed->loops_rejected,
                    closed->loops_inconsistent, closed->loops_unconfirmed, closed->relocalise_s,
                    closed->optimise_s};
    request.session_poses = std::move(closed->poses);
    request.edges = std::move(closed->edges);
  }
  StatusOr<std::vector<core::RoomData>> rooms = MakeRooms(mapped, result.session_id, options);
  if (!rooms.ok()) return fail(rooms.status());
  result.rooms = rooms->size();

  request.description = "session " + std::to_string(result.session_id) + " from " + sequence.root;
  request.parameters_json = nlohmann::json{
      {"pose_source", options.pose_source},
      {"keyframe_min_distance_m", options.keyframes.min_distance_m},
      {"keyframe_min_angle_rad", options.keyframes.min_angle_rad},
      {"keyframe_turn", keyframes.up_world ? "heading" : "rotation"},
      {"jpeg_quality", options.images.jpeg_quality},
      {"place_features", options.vocabulary ? options.features.max_features : 0},
      {"vocabulary_id",
       options.vocabulary ? std::to_string(options.vocabulary->id()) : std::string()},
      {"frames", {options.first_frame, end_frame}},
      {"loop_closure", loop_closer.has_value()},
      {"depth_downsample", options.images.depth_downsample},
      {"depth_step_sigmas", options.images.depth_step_sigmas},
      {"terrain", options.terrain},
      {"terrain_resolution_m", options.terrain_mapper.map.resolution_m},
      {"submap_length_m", options.terrain_mapper.submap_length_m},
      {"room_source",
       options.room_labeler ? options.room_labeler->name()
       : options.room_labels.empty()
           ? "none"
           : "labels"}}.dump();
  request.rooms = std::move(rooms).value();
  StatusOr<int64_t> version = sink->CommitSession(result.session_id, request);
  if (!version.ok()) return fail(version.status());
  result.version_id = *version;
  return result;
}

}  // namespace exo::pipeline
