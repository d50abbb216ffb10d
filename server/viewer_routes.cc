// The routes behind the clinician web viewer (issue 10): the patient profile, room label
// corrections, the accessibility report, and the viewer's own files under /ui/.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>

#include "api/exosense.pb.h"
#include "pipeline/terrain/accessibility.h"
#include "server/auth.h"
#include "server/internal/ui_assets.h"
#include "server/terrain_view.h"
#include "server/version_edit.h"
// Last (see http.h).
#include "server/internal/records.h"
#include "server/internal/response_cache.h"
#include "server/internal/routes.h"

namespace exo::server::internal {
namespace {

namespace terrain = pipeline::terrain;

// The stored profile, or the paper's defaults when the home has none.
StatusOr<api::v1::PatientProfile> LoadProfile(storage::MapStore* store, int64_t map_id) {
  api::v1::PatientProfile out;
  StatusOr<storage::PatientProfile> stored = store->GetPatientProfile(map_id);
  if (stored.ok()) {
    out.set_stride_m(stored->stride_m);
    out.set_step_height_m(stored->step_height_m);
    out.set_updated_at_s(stored->updated_at_s);
    out.set_updated_by(stored->updated_by);
    return out;
  }
  if (stored.status().code() != StatusCode::kNotFound) return stored.status();
  const terrain::StepTraversabilityOptions defaults;
  out.set_stride_m(defaults.stride_m);
  out.set_step_height_m(defaults.step_height_m);
  out.set_is_default(true);
  return out;
}

Status GetProfile(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
  EXO_ASSIGN_OR_RETURN(api::v1::PatientProfile profile, LoadProfile(store, map_id));
  Reply(req, res, profile);
  return Status::Ok();
}

Status PutProfile(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
  api::v1::PatientProfile body;
  EXO_RETURN_IF_ERROR(ParseBody(req, &body));
  EXO_RETURN_IF_ERROR(store->SetPatientProfile(map_id, {.stride_m = body.stride_m(),
                                                        .step_height_m = body.step_height_m(),
                                                        .updated_by = AuditActor(Caller())}));
  EXO_ASSIGN_OR_RETURN(api::v1::PatientProfile profile, LoadProfile(store, map_id));
  Reply(req, res, profile);
  return Status::Ok();
}

Status PutRoomLabel(storage::MapStore* store, const httplib::Request& req, httplib::Response& res) {
  EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
  EXO_ASSIGN_OR_RETURN(int32_t room_id, ParseRoomId(req.matches[2]));
  api::v1::RoomLabelUpdate body;
  EXO_RETURN_IF_ERROR(ParseBody(req, &body));
  if (body.version_id() < 0) return InvalidArgumentError("version_id must be >= 0");
  EXO_ASSIGN_OR_RETURN(
      RelabelResult result,
      RelabelRoom(store, map_id,
                  body.version_id() > 0 ? std::optional(body.version_id()) : std::nullopt, room_id,
                  body.label(), AuditActor(Caller())));
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version,
                       store->GetVersion(map_id, result.version_id));
  Reply(req, res, ToProto(version), result.created ? 201 : 200);
  return Status::Ok();
}

// The version's rooms (`records`, of its `keyframes`) with their terrain and walked positions.
StatusOr<std::vector<terrain::AccessibilityRoom>> LoadAccessibilityRooms(
    storage::MapStore* store, int64_t map_id, int64_t version_id,
    const std::vector<storage::RoomRecord>& records,
    const std::vector<storage::KeyframeRecord>& keyframes) {
  std::map<int64_t, const storage::KeyframeRecord*> by_id;
  for (const storage::KeyframeRecord& k : keyframes) by_id[k.id] = &k;
  std::vector<terrain::AccessibilityRoom> rooms;
  for (const storage::RoomRecord& r : records) {
    terrain::AccessibilityRoom room{.room_id = r.room_id, .label = r.label, .floor = r.floor};
    std::vector<const storage::KeyframeRecord*> members;
    for (int64_t id : r.keyframe_ids) {
      if (auto it = by_id.find(id); it != by_id.end()) members.push_back(it->second);
    }
    // Walking order: by session, then time.
    std::sort(members.begin(), members.end(), [](const auto* a, const auto* b) {
      return std::tie(a->session_id, a->seq) < std::tie(b->session_id, b->seq);
    });
    for (const storage::KeyframeRecord* k : members) {
      room.walked.push_back(k->T_world_body.translation());
    }
    if (r.terrain) {
      EXO_ASSIGN_OR_RETURN(room.terrain, store->GetRoomTerrain(map_id, version_id, r.room_id));
    }
    rooms.push_back(std::move(room));
  }
  return rooms;
}

// The entrance by default: the room of the version's first keyframe (of its oldest session).
StatusOr<int32_t> DefaultStartRoom(const std::vector<storage::RoomRecord>& rooms,
                                   const std::vector<storage::KeyframeRecord>& keyframes) {
  const storage::KeyframeRecord* first = nullptr;
  for (const storage::KeyframeRecord& k : keyframes) {
    if (first == nullptr ||
        std::tie(k.session_id, k.seq) < std::tie(first->session_id, first->seq)) {
      first = &k;
    }
  }
  for (const storage::RoomRecord& r : rooms) {
    if (first != nullptr && r.terrain &&
        std::binary_search(r.keyframe_ids.begin(), r.keyframe_ids.end(), first->id)) {
      return r.room_id;
    }
  }
  return FailedPreconditionError("the version has no room with terrain to start from");
}

class AccessibilityRoute {
 public:
  AccessibilityRoute(storage::MapStore* store, ResponseCache* cache, WorkLimit* limit)
      : store_(store), cache_(cache), limit_(limit) {}

  // ?start=ROOM&stride=S&step=H&version=V; stride and step default to the home's profile.
  Status Get(const httplib::Request& req, httplib::Response& res) {
    EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
    EXO_ASSIGN_OR_RETURN(std::optional<int64_t> version_id, ParseVersionParam(req));
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store_->GetVersion(map_id, version_id));
    EXO_ASSIGN_OR_RETURN(api::v1::PatientProfile profile, LoadProfile(store_, map_id));
    terrain::AccessibilityOptions options;
    EXO_ASSIGN_OR_RETURN(options.step.stride_m,
                         ParseDoubleParam(req, "stride", profile.stride_m(), 0.0, 1.0));
    EXO_ASSIGN_OR_RETURN(options.step.step_height_m,
                         ParseDoubleParam(req, "step", profile.step_height_m(), 0.01, 0.5));
    options.max_barrier_m = std::max(options.max_barrier_m, options.step.step_height_m);
    EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> records,
                         store_->ListRooms(map_id, version.id));
    // Listed for the default start room or a report not in the cache, not for a cached answer.
    std::optional<std::vector<storage::KeyframeRecord>> keyframes;
    int32_t start = 0;
    if (req.has_param("start")) {
      EXO_ASSIGN_OR_RETURN(start, ParseRoomId(req.get_param_value("start")));
    } else {
      EXO_ASSIGN_OR_RETURN(keyframes, store_->ListKeyframes(map_id, version.id));
      EXO_ASSIGN_OR_RETURN(start, DefaultStartRoom(records, *keyframes));
    }
    if (std::none_of(records.begin(), records.end(),
                     [&](const storage::RoomRecord& r) { return r.room_id == start; })) {
      return NotFoundError("version " + std::to_string(version.id) + " has no room " +
                           std::to_string(start));
    }
    char parameters[96];
    std::snprintf(parameters, sizeof(parameters), "%.6g/%.6g", options.step.stride_m,
                  options.step.step_height_m);
    const std::string key = "access/" + std::to_string(map_id) + "/" + std::to_string(version.id) +
                            "/" + std::to_string(start) + "/" + parameters + "/" +
                            req.get_header_value("Accept");
    if (ReplyFromCache(cache_, key, res)) return Status::Ok();
    const WorkSlot slot(limit_);
    const auto began = std::chrono::steady_clock::now();
    if (!keyframes) {
      EXO_ASSIGN_OR_RETURN(keyframes, store_->ListKeyframes(map_id, version.id));
    }
    EXO_ASSIGN_OR_RETURN(std::vector<terrain::AccessibilityRoom> rooms,
                         LoadAccessibilityRooms(store_, map_id, version.id, records, *keyframes));
    for (const terrain::AccessibilityRoom& room : rooms) {
      if (room.terrain.size_x() > 0) {
        EXO_RETURN_IF_ERROR(CheckStrideCells(options.step.stride_m, room.terrain, room.room_id));
      }
    }
    EXO_ASSIGN_OR_RETURN(terrain::AccessibilityReport report,
                         terrain::Accessibility(rooms, start, options));
    api::v1::AccessibilityReport out;
    out.set_version_id(version.id);
    out.set_start_room_id(start);
    out.set_stride_m(options.step.stride_m);
    out.set_step_height_m(options.step.step_height_m);
    out.set_passes(report.passes);
    for (const terrain::RoomAccess& r : report.rooms) {
      api::v1::AccessibleRoom* room = out.add_rooms();
      room->set_room_id(r.room_id);
      room->set_label(r.label);
      room->set_floor(r.floor);
      room->set_reachable(r.reachable);
      room->set_complete(r.complete);
      room->set_walked_places(r.walked_places);
      room->set_reached_places(r.reached_places);
      room->set_reached_area_m2(r.reached_area_m2);
    }
    for (const terrain::BlockingPlace& b : report.blocking) {
      api::v1::BlockingPlace* place = out.add_blocking();
      place->set_room_id(b.room_id);
      place->set_floor(b.floor);
      place->set_x_m(b.center.x());
      place->set_y_m(b.center.y());
      place->set_z_m(b.center.z());
      place->set_min_x_m(b.min_xy.x());
      place->set_min_y_m(b.min_xy.y());
      place->set_max_x_m(b.max_xy.x());
      place->set_max_y_m(b.max_xy.y());
      place->set_height_m(b.height_m);
      place->set_cells(b.cells);
    }
    out.set_compute_s(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - began).count());
    Reply(req, res, out);
    KeepInCache(cache_, key, res);
    return Status::Ok();
  }

 private:
  storage::MapStore* store_;
  ResponseCache* cache_;
  WorkLimit* limit_;
};

// The viewer's files, compiled into the server (internal/ui_assets.h): nothing is read from disk,
// so no path a client sends can reach the file system.
void AddUiRoutes(Router& router) {
  auto serve = [](const std::string& name, httplib::Response& res) -> Status {
    for (const UiAsset& asset : UiAssets()) {
      if (asset.name != name) continue;
      res.status = 200;
      res.set_content(std::string(asset.body), std::string(asset.content_type));
      // The viewer talks only to this server, and runs no script it did not ship.
      res.set_header("Content-Security-Policy",
                     "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; "
                     "script-src 'self'; connect-src 'self'; frame-ancestors 'none'");
      res.set_header("X-Content-Type-Options", "nosniff");
      res.set_header("Cache-Control", "no-cache");
      return Status::Ok();
    }
    return NotFoundError("no viewer file '" + name.substr(0, 60) + "'");
  };
  router.Add("GET", "/", std::nullopt, Object::kNone,
             [](const httplib::Request&, httplib::Response& res) {
               res.set_redirect("/ui/");
               return Status::Ok();
             });
  router.Add("GET", "/ui", std::nullopt, Object::kNone,
             [](const httplib::Request&, httplib::Response& res) {
               res.set_redirect("/ui/");
               return Status::Ok();
             });
  router.Add("GET", "/ui/", std::nullopt, Object::kNone,
             [serve](const httplib::Request&, httplib::Response& res) {
               return serve("index.html", res);
             });
  router.Add("GET", R"(/ui/([^/]+))", std::nullopt, Object::kNone,
             [serve](const httplib::Request& req, httplib::Response& res) {
               return serve(req.matches[1], res);
             });
}

}  // namespace

void AddViewerRoutes(Router& router, storage::MapStore* store, ResponseCache* cache,
                     WorkLimit* render_limit) {
  router.Add("GET", R"(/v1/maps/([^/]+)/profile)", Action::kReadMap, Object::kMap,
             WithStore(store, &GetProfile));
  router.Add("PUT", R"(/v1/maps/([^/]+)/profile)", Action::kAnnotate, Object::kMap,
             WithStore(store, &PutProfile));
  router.Add("PUT", R"(/v1/maps/([^/]+)/rooms/([^/]+)/label)", Action::kAnnotate, Object::kMap,
             WithStore(store, &PutRoomLabel));
  auto access = std::make_shared<AccessibilityRoute>(store, cache, render_limit);
  router.Add("GET", R"(/v1/maps/([^/]+)/accessibility)", Action::kReadMap, Object::kMap,
             [access](const httplib::Request& req, httplib::Response& res) {
               return access->Get(req, res);
             });
  AddUiRoutes(router);
}

}  // namespace exo::server::internal
