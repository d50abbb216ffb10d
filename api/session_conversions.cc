#include "api/session_conversions.h"

#include <cmath>
#include <cstdio>

#include "api/conversions.h"

namespace exo::api {
namespace {

// `value`, or its error with `where` in front.
template <typename T>
StatusOr<T> In(StatusOr<T> value, const std::string& where) {
  if (!value.ok()) return value.status().WithContext(where);
  return value;
}

using ::exo::api::FromProto;  // The pose and intrinsics forms (conversions.h).
using ::exo::api::ToProto;

v1::EncodedImage ToProto(const core::EncodedImage& image) {
  v1::EncodedImage out;
  out.set_codec(image.codec);
  out.set_data(image.bytes);
  out.set_width(image.width);
  out.set_height(image.height);
  return out;
}

core::EncodedImage FromProto(const v1::EncodedImage& image) {
  return {image.codec(), image.data(), image.width(), image.height()};
}

v1::Blob ToProto(const core::Blob& blob) {
  v1::Blob out;
  out.set_codec(blob.codec);
  out.set_data(blob.bytes);
  return out;
}

v1::KeyframeUpload ToProto(const core::KeyframeData& kf) {
  v1::KeyframeUpload out;
  out.set_seq(kf.seq);
  out.set_timestamp_s(kf.timestamp_s);
  *out.mutable_t_world_body() = ToProto(kf.T_world_body);
  *out.mutable_t_body_camera() = ToProto(kf.T_body_camera);
  *out.mutable_intrinsics() = ToProto(kf.intrinsics);
  out.set_depth_scale_m(kf.depth_scale_m);
  *out.mutable_color() = ToProto(kf.color);
  if (!kf.depth.bytes.empty()) *out.mutable_depth() = ToProto(kf.depth);
  if (!kf.features.empty()) *out.mutable_features() = ToProto(kf.features);
  if (!kf.bow.empty()) *out.mutable_bow() = ToProto(kf.bow);
  for (float v : kf.room_embedding) out.add_room_embedding(v);
  for (const core::LabelScore& l : kf.room_labels) {
    v1::LabelScore* label = out.add_room_labels();
    label->set_label(l.label);
    label->set_score(l.score);
  }
  return out;
}

StatusOr<core::KeyframeData> FromProto(const v1::KeyframeUpload& in) {
  core::KeyframeData kf;
  kf.seq = in.seq();
  kf.timestamp_s = in.timestamp_s();
  const std::string where = "keyframe " + std::to_string(in.seq());
  if (!in.has_t_world_body()) return InvalidArgumentError(where + ": T_world_body missing");
  EXO_ASSIGN_OR_RETURN(kf.T_world_body, In(FromProto(in.t_world_body()), where));
  if (in.has_t_body_camera()) {
    EXO_ASSIGN_OR_RETURN(kf.T_body_camera, In(FromProto(in.t_body_camera()), where));
  }
  EXO_ASSIGN_OR_RETURN(kf.intrinsics, In(FromProto(in.intrinsics()), where));
  kf.depth_scale_m = in.depth_scale_m();
  kf.color = FromProto(in.color());
  if (in.has_depth()) kf.depth = FromProto(in.depth());
  if (in.has_features()) kf.features = {in.features().codec(), in.features().data()};
  if (in.has_bow()) kf.bow = {in.bow().codec(), in.bow().data()};
  kf.room_embedding.assign(in.room_embedding().begin(), in.room_embedding().end());
  for (const v1::LabelScore& l : in.room_labels()) {
    EXO_RETURN_IF_ERROR(ValidateLabel(l.label(), "keyframe room label"));
    kf.room_labels.push_back({l.label(), l.score()});
  }
  return kf;
}

}  // namespace

void AppendLayerValues(const core::GridMap::Layer& layer,
                       google::protobuf::RepeatedField<float>* values) {
  values->Reserve(values->size() + static_cast<int>(layer.size()));
  for (int j = 0; j < layer.cols(); ++j) {
    for (int i = 0; i < layer.rows(); ++i) values->Add(layer(i, j));
  }
}

v1::Grid ToProto(const core::GridMap& grid) {
  v1::Grid out;
  v1::GridInfo* info = out.mutable_info();
  info->set_resolution_m(grid.resolution_m());
  info->set_size_x(grid.size_x());
  info->set_size_y(grid.size_y());
  info->set_origin_x_m(grid.origin_m().x());
  info->set_origin_y_m(grid.origin_m().y());
  for (const std::string& name : grid.LayerNames()) {
    v1::GridLayer* layer = out.add_layers();
    layer->set_name(name);
    AppendLayerValues(grid.layer(name), layer->mutable_values());
  }
  return out;
}

Status ValidateLabel(const std::string& label, const std::string& what) {
  if (label.size() > 64) {
    return InvalidArgumentError(what + " is " + std::to_string(label.size()) +
                                " characters; at most 64");
  }
  for (char c : label) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-')) {
      return InvalidArgumentError(what +
                                  " may hold only a-z, 0-9, '_' and '-' (e.g. 'living_room')");
    }
  }
  return Status::Ok();
}

StatusOr<core::GridMap> FromProto(const v1::Grid& in) {
  const v1::GridInfo& info = in.info();
  const int64_t cells = int64_t{info.size_x()} * int64_t{info.size_y()};
  if (info.size_x() <= 0 || info.size_y() <= 0 || cells > kMaxGridCells) {
    return InvalidArgumentError("grid size " + std::to_string(info.size_x()) + " x " +
                                std::to_string(info.size_y()) + " must be positive and at most " +
                                std::to_string(kMaxGridCells) + " cells");
  }
  if (!std::isfinite(info.origin_x_m()) || !std::isfinite(info.origin_y_m())) {
    return InvalidArgumentError("grid origin is not finite");
  }
  if (!(info.resolution_m() >= kMinGridResolutionM && info.resolution_m() <= kMaxGridResolutionM)) {
    char text[128];
    std::snprintf(text, sizeof(text), "grid resolution %g m is outside [%g, %g] m",
                  info.resolution_m(), kMinGridResolutionM, kMaxGridResolutionM);
    return InvalidArgumentError(text);
  }
  for (const v1::GridLayer& layer : in.layers()) {
    if (layer.values_size() != cells) {
      return InvalidArgumentError("grid layer '" + layer.name().substr(0, 64) + "' has " +
                                  std::to_string(layer.values_size()) + " values for " +
                                  std::to_string(cells) + " cells");
    }
  }
  EXO_ASSIGN_OR_RETURN(core::GridMap grid,
                       core::GridMap::Create(info.resolution_m(), info.size_x(), info.size_y(),
                                             {info.origin_x_m(), info.origin_y_m()}));
  for (const v1::GridLayer& layer : in.layers()) {
    core::GridMap::Layer values(info.size_x(), info.size_y());
    for (int j = 0; j < info.size_y(); ++j) {
      for (int i = 0; i < info.size_x(); ++i) values(i, j) = layer.values(j * info.size_x() + i);
    }
    if (layer.name().empty() || grid.HasLayer(layer.name())) {
      return InvalidArgumentError("grid layer names must be unique and not empty");
    }
    EXO_RETURN_IF_ERROR(grid.SetLayer(layer.name(), std::move(values)));
  }
  return grid;
}

v1::SessionCreate ToProto(const std::string& map_name, const core::SessionInfo& info) {
  v1::SessionCreate out;
  out.set_map_name(map_name);
  out.set_device(info.device);
  out.set_source(info.source);
  out.set_sensor_config_json(info.sensor_config);
  out.set_pose_source(info.pose_source);
  out.set_start_time_s(info.start_time_s);
  return out;
}

core::SessionInfo FromProto(const v1::SessionCreate& in) {
  return {in.device(), in.source(), in.sensor_config_json(), in.pose_source(), in.start_time_s()};
}

v1::SessionChunk ToProto(const core::SessionChunk& chunk) {
  v1::SessionChunk out;
  for (const core::KeyframeData& kf : chunk.keyframes) *out.add_keyframes() = ToProto(kf);
  for (const core::SubmapData& submap : chunk.submaps) {
    v1::SubmapUpload* s = out.add_submaps();
    s->set_keyframe_seq(submap.keyframe_seq);
    *s->mutable_grid() = ToProto(submap.grid);
  }
  for (const core::ImuSample& sample : chunk.imu) {
    v1::ImuSample* s = out.add_imu();
    s->set_timestamp_s(sample.timestamp_s);
    s->set_gx(sample.gyro_rad_s.x());
    s->set_gy(sample.gyro_rad_s.y());
    s->set_gz(sample.gyro_rad_s.z());
    s->set_ax(sample.accel_m_s2.x());
    s->set_ay(sample.accel_m_s2.y());
    s->set_az(sample.accel_m_s2.z());
  }
  return out;
}

StatusOr<core::SessionChunk> FromProto(const v1::SessionChunk& in, std::string chunk_id) {
  core::SessionChunk chunk;
  chunk.chunk_id = std::move(chunk_id);
  chunk.keyframes.reserve(in.keyframes_size());
  for (const v1::KeyframeUpload& kf : in.keyframes()) {
    EXO_ASSIGN_OR_RETURN(chunk.keyframes.emplace_back(), FromProto(kf));
  }
  for (const v1::SubmapUpload& s : in.submaps()) {
    EXO_ASSIGN_OR_RETURN(
        core::GridMap grid,
        In(FromProto(s.grid()), "submap of keyframe " + std::to_string(s.keyframe_seq())));
    chunk.submaps.push_back({s.keyframe_seq(), std::move(grid)});
  }
  chunk.imu.reserve(in.imu_size());
  for (const v1::ImuSample& s : in.imu()) {
    chunk.imu.push_back({s.timestamp_s(), Eigen::Vector3d(s.gx(), s.gy(), s.gz()),
                         Eigen::Vector3d(s.ax(), s.ay(), s.az())});
  }
  return chunk;
}

StatusOr<v1::CommitRequest> ToProto(const core::VersionRequest& request, int64_t session_id) {
  if (request.content || !request.edges.empty()) {
    return UnimplementedError(
        "a session upload carries rooms and poses only (no graph edges or whole contents)");
  }
  v1::CommitRequest out;
  out.set_description(request.description);
  out.set_parameters_json(request.parameters_json);
  for (const core::RoomData& room : request.rooms) {
    v1::RoomUpload* r = out.add_rooms();
    r->set_room_id(room.room_id);
    r->set_label(room.label);
    r->set_floor(room.floor);
    for (const core::KeyframeRef& ref : room.keyframes) {
      if (ref.session_id != session_id) {
        return InvalidArgumentError("an uploaded room names only its session's keyframes");
      }
      r->add_keyframe_seqs(ref.seq);
    }
    if (room.terrain) *r->mutable_terrain() = ToProto(*room.terrain);
  }
  for (const core::VersionContent::Pose& pose : request.session_poses) {
    v1::SessionPose* p = out.add_poses();
    p->set_seq(pose.keyframe.seq);
    *p->mutable_t_world_body() = ToProto(pose.T_world_body);
  }
  return out;
}

StatusOr<core::VersionRequest> FromProto(const v1::CommitRequest& in, int64_t session_id) {
  core::VersionRequest request;
  request.description = in.description();
  request.parameters_json = in.parameters_json().empty() ? "{}" : in.parameters_json();
  for (const v1::RoomUpload& r : in.rooms()) {
    core::RoomData& room = request.rooms.emplace_back();
    room.room_id = r.room_id();
    EXO_RETURN_IF_ERROR(ValidateLabel(r.label(), "label of room " + std::to_string(r.room_id())));
    room.label = r.label();
    room.floor = r.floor();
    for (int32_t seq : r.keyframe_seqs()) room.keyframes.push_back({session_id, seq});
    if (r.has_terrain()) {
      EXO_ASSIGN_OR_RETURN(room.terrain, In(FromProto(r.terrain()),
                                            "terrain of room " + std::to_string(r.room_id())));
    }
  }
  for (const v1::SessionPose& p : in.poses()) {
    EXO_ASSIGN_OR_RETURN(core::SE3 pose, In(FromProto(p.t_world_body()),
                                            "pose of keyframe " + std::to_string(p.seq())));
    request.session_poses.push_back({{session_id, p.seq()}, pose});
  }
  return request;
}

}  // namespace exo::api
