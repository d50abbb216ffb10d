#include "server/internal/records.h"

#include "api/conversions.h"

namespace exo::server::internal {

api::v1::GridInfo ToProto(const storage::GridInfo& g) {
  api::v1::GridInfo out;
  out.set_resolution_m(g.resolution_m);
  out.set_size_x(g.size_x);
  out.set_size_y(g.size_y);
  out.set_origin_x_m(g.origin_m.x());
  out.set_origin_y_m(g.origin_m.y());
  for (const std::string& layer : g.layers) out.add_layers(layer);
  return out;
}

api::v1::MapSummary ToProto(const storage::MapSummary& m) {
  api::v1::MapSummary out;
  out.set_id(m.id);
  out.set_name(m.name);
  out.set_created_at_s(m.created_at_s);
  out.set_latest_version_id(m.latest_version_id.value_or(0));
  out.set_version_count(m.version_count);
  out.set_session_count(m.session_count);
  out.set_keyframe_count(m.keyframe_count);
  return out;
}

api::v1::Version ToProto(const storage::VersionRecord& v) {
  api::v1::Version out;
  out.set_id(v.id);
  out.set_map_id(v.map_id);
  out.set_session_id(v.session_id.value_or(0));
  out.set_kind(v.kind);
  out.set_description(v.description);
  out.set_parameters_json(v.parameters_json);
  out.set_created_at_s(v.created_at_s);
  for (int64_t p : v.parent_ids) out.add_parent_ids(p);
  out.set_keyframe_count(v.keyframe_count);
  return out;
}

api::v1::Keyframe ToProto(int64_t map_id, const storage::KeyframeRecord& k) {
  api::v1::Keyframe out;
  out.set_id(k.id);
  out.set_session_id(k.session_id);
  out.set_seq(k.seq);
  out.set_timestamp_s(k.timestamp_s);
  *out.mutable_t_world_body() = api::ToProto(k.T_world_body);
  *out.mutable_t_world_body_odom() = api::ToProto(k.T_world_body_odom);
  *out.mutable_t_body_camera() = api::ToProto(k.T_body_camera);
  *out.mutable_intrinsics() = api::ToProto(k.intrinsics);
  out.set_depth_scale_m(k.depth_scale_m);
  out.set_has_depth(k.has_depth);
  out.set_image_url("/v1/maps/" + std::to_string(map_id) + "/keyframes/" + std::to_string(k.id) +
                    "/image");
  return out;
}

}  // namespace exo::server::internal
