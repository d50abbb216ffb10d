// A map's versions and a version's content by route: the version DAG, keyframes, trajectory per
// session, the pose graph, and the difference between two versions.
#include <cmath>
#include <map>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "server/internal/records.h"
// Last (see http.h).
#include "server/internal/routes.h"

namespace exo::server::internal {
namespace {

// A version from a route capture: an id or "latest".
StatusOr<storage::VersionRecord> VersionOf(storage::MapStore* store, int64_t map_id,
                                           const std::string& capture) {
  std::optional<int64_t> id;
  if (capture != "latest") {
    EXO_ASSIGN_OR_RETURN(int64_t parsed, ParseId(capture, "version id"));
    id = parsed;
  }
  return store->GetVersion(map_id, id);
}

Status ListVersions(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> versions, store->ListVersions(map_id));
  api::v1::VersionList list;
  list.set_map_id(map_id);
  for (const storage::VersionRecord& v : versions) *list.add_versions() = ToProto(v);
  Reply(req, res, list);
  return Status::Ok();
}

Status ListKeyframes(storage::MapStore* store, const httplib::Request& req,
                     httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, VersionOf(store, map_id, req.matches[2]));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, version.id));
  api::v1::KeyframeList list;
  list.set_version_id(version.id);
  for (const storage::KeyframeRecord& k : keyframes) *list.add_keyframes() = ToProto(map_id, k);
  Reply(req, res, list);
  return Status::Ok();
}

Status GetTrajectory(storage::MapStore* store, const httplib::Request& req,
                     httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, VersionOf(store, map_id, req.matches[2]));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, version.id));
  api::v1::Trajectory trajectory;
  trajectory.set_version_id(version.id);
  api::v1::SessionTrajectory* current = nullptr;
  for (const storage::KeyframeRecord& k : keyframes) {  // Ordered by session, then seq.
    if (current == nullptr || current->session_id() != k.session_id) {
      current = trajectory.add_sessions();
      current->set_session_id(k.session_id);
    }
    api::v1::StampedPose* pose = current->add_poses();
    pose->set_timestamp_s(k.timestamp_s);
    *pose->mutable_t_world_body() = api::ToProto(k.T_world_body);
  }
  Reply(req, res, trajectory);
  return Status::Ok();
}

Status GetGraph(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, VersionOf(store, map_id, req.matches[2]));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, version.id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::EdgeRecord> edges,
                       store->ListEdges(map_id, version.id));
  api::v1::PoseGraph graph;
  graph.set_version_id(version.id);
  for (const storage::KeyframeRecord& k : keyframes) {
    api::v1::GraphNode* node = graph.add_nodes();
    node->set_keyframe_id(k.id);
    node->set_session_id(k.session_id);
    *node->mutable_t_world_body() = api::ToProto(k.T_world_body);
  }
  for (const storage::EdgeRecord& e : edges) {
    api::v1::GraphEdge* edge = graph.add_edges();
    edge->set_kind(core::EdgeKindName(e.edge.kind));
    edge->set_from_keyframe_id(e.from_keyframe_id);
    edge->set_to_keyframe_id(e.to_keyframe_id);
    *edge->mutable_t_from_to() = api::ToProto(e.edge.T_from_to);
    for (int r = 0; r < 6; ++r) {
      for (int c = 0; c < 6; ++c) edge->add_information(e.edge.information(r, c));
    }
  }
  Reply(req, res, graph);
  return Status::Ok();
}

Status Diff(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord a, VersionOf(store, map_id, req.matches[2]));
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord b, VersionOf(store, map_id, req.matches[3]));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> kf_a,
                       store->ListKeyframes(map_id, a.id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> kf_b,
                       store->ListKeyframes(map_id, b.id));
  api::v1::VersionDiff diff;
  diff.set_version_a(a.id);
  diff.set_version_b(b.id);
  diff.set_edges_a(a.edge_count);
  diff.set_edges_b(b.edge_count);
  std::map<int64_t, const storage::KeyframeRecord*> in_a;
  for (const storage::KeyframeRecord& k : kf_a) in_a[k.id] = &k;
  std::map<int64_t, bool> seen;
  for (const storage::KeyframeRecord& k : kf_b) {
    auto it = in_a.find(k.id);
    if (it == in_a.end()) {
      diff.add_added_keyframe_ids(k.id);
      continue;
    }
    seen[k.id] = true;
    const core::SE3 delta = it->second->T_world_body.Inverse() * k.T_world_body;
    const double distance = delta.translation().norm();
    const double angle = core::LogSO3(delta.rotation()).norm();
    if (distance > 1e-3 || angle > 0.1 * M_PI / 180.0) {
      api::v1::KeyframeMove* move = diff.add_moved();
      move->set_keyframe_id(k.id);
      move->set_distance_m(distance);
      move->set_angle_rad(angle);
    }
  }
  for (const storage::KeyframeRecord& k : kf_a) {
    if (!seen.count(k.id)) diff.add_removed_keyframe_ids(k.id);
  }
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms_a, store->ListRooms(map_id, a.id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms_b, store->ListRooms(map_id, b.id));
  std::map<int32_t, std::pair<std::string, std::string>> labels;
  for (const storage::RoomRecord& r : rooms_a) labels[r.room_id].first = r.label;
  for (const storage::RoomRecord& r : rooms_b) labels[r.room_id].second = r.label;
  for (const auto& [room_id, pair] : labels) {
    if (pair.first == pair.second) continue;
    api::v1::RoomChange* change = diff.add_rooms();
    change->set_room_id(room_id);
    change->set_label_a(pair.first);
    change->set_label_b(pair.second);
  }
  Reply(req, res, diff);
  return Status::Ok();
}

}  // namespace

void AddVersionRoutes(Router& router, storage::MapStore* store) {
  auto bind = [store](StoreHandler fn) { return WithStore(store, fn); };
  const std::string version = R"(/v1/maps/([^/]+)/versions/([^/]+))";
  router.Add("GET", R"(/v1/maps/([^/]+)/versions)", Action::kReadMap, Object::kMap,
             bind(&ListVersions));
  router.Add("GET", version + "/keyframes", Action::kReadMap, Object::kMap, bind(&ListKeyframes));
  router.Add("GET", version + "/trajectory", Action::kReadMap, Object::kMap, bind(&GetTrajectory));
  router.Add("GET", version + "/graph", Action::kReadMap, Object::kMap, bind(&GetGraph));
  router.Add("GET", version + "/diff/([^/]+)", Action::kReadMap, Object::kMap, bind(&Diff));
}

}  // namespace exo::server::internal
