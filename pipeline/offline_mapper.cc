#include "pipeline/offline_mapper.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "pipeline/graph/loop_closer.h"
#include "pipeline/session_writer.h"

namespace exo::pipeline {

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
  SessionWriter writer(options, sink);
  EXO_RETURN_IF_ERROR(writer.Begin(map_name, info));
  result.session_id = writer.session_id();

  auto fail = [&](const Status& status) {
    writer.Abort();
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
  for (size_t k = 0; k < result.keyframe_frames.size(); ++k) {
    const size_t frame_index = result.keyframe_frames[k];
    const int32_t seq = static_cast<int32_t>(k);
    StatusOr<EncodedKeyframe> kf = [&]() -> StatusOr<EncodedKeyframe> {
      EXO_ASSIGN_OR_RETURN(core::RgbdFrame frame, LoadRgbdFrame(*stream, frame_index));
      return EncodeKeyframe(frame, stream->sensor, seq, keyframe_poses[k], options);
    }();
    if (!kf.ok()) return fail(kf.status().WithContext("frame " + std::to_string(frame_index)));
    if (loop_closer) {
      Status added = loop_closer->AddKeyframe({result.session_id, seq}, keyframe_poses[k],
                                              kf->data.T_body_camera, kf->data.intrinsics,
                                              std::move(kf->features), std::move(kf->words));
      if (!added.ok()) return fail(added.WithContext("loop closure"));
    }
    std::optional<core::SubmapData> submap;
    if (terrain_mapper) {
      // The submap holds every depth frame of every stream up to the keyframe's time.
      if (Status s = terrain_mapper->AdvanceTo(kf->data.timestamp_s); !s.ok()) return fail(s);
      submap = core::SubmapData{seq, terrain_mapper->Submap(keyframe_poses[k])};
    }
    if (Status s = writer.Add(std::move(kf->data), std::move(submap)); !s.ok()) return fail(s);
    if (options.progress) options.progress(frame_index + 1, result.frames);
  }
  if (options.progress) options.progress(result.frames, result.frames);
  if (terrain_mapper) result.terrain = terrain_mapper->stats();
  StatusOr<int64_t> version =
      writer.Commit(loop_closer ? &*loop_closer : nullptr,
                    "session " + std::to_string(result.session_id) + " from " + sequence.root,
                    MapperParametersJson(options, keyframes, options.first_frame, end_frame,
                                         loop_closer.has_value()),
                    &result.loops, &result.rooms);
  if (!version.ok()) return fail(version.status());
  result.version_id = *version;
  return result;
}

}  // namespace exo::pipeline
