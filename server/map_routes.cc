// The read routes of maps: the map list, a map's versions and content, rooms, room terrain and
// keyframe images.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <utility>
#include <vector>

#include "api/conversions.h"
#include "api/exosense.pb.h"
#include "api/session_conversions.h"
#include "pipeline/keyframe_encoder.h"
#include "pipeline/terrain/traversability.h"
#include "server/terrain_view.h"
// Last (see http.h).
#include "server/internal/records.h"
#include "server/internal/response_cache.h"
#include "server/internal/routes.h"

namespace exo::server::internal {
namespace {

// The 2nd and 98th percentiles of a grid's known heights (0, 0 when none is known).
std::pair<double, double> HeightRange(const core::GridMap& grid) {
  if (!grid.HasLayer(pipeline::terrain::kElevation)) return {0.0, 0.0};
  const core::GridMap::Layer& h = grid.layer(pipeline::terrain::kElevation);
  std::vector<float> known;
  for (Eigen::Index k = 0; k < h.size(); ++k) {
    if (std::isfinite(h.data()[k])) known.push_back(h.data()[k]);
  }
  if (known.empty()) return {0.0, 0.0};
  auto at = [&](double q) {
    auto it = known.begin() + static_cast<std::ptrdiff_t>(q * (known.size() - 1));
    std::nth_element(known.begin(), it, known.end());
    return static_cast<double>(*it);
  };
  return {at(0.02), at(0.98)};
}

class MapRoutes {
 public:
  MapRoutes(storage::MapStore* store, ResponseCache* cache, WorkLimit* render_limit)
      : store_(store), cache_(cache), render_limit_(render_limit) {}

  // Only the homes the caller may see.
  Status ListMaps(const httplib::Request& req, httplib::Response& res) {
    EXO_ASSIGN_OR_RETURN(std::vector<storage::MapSummary> maps, store_->ListMaps());
    api::v1::MapList list;
    for (const auto& m : maps) {
      if (MaySeeMap(Caller(), m.name)) *list.add_maps() = ToProto(m);
    }
    Reply(req, res, list);
    return Status::Ok();
  }

  Status GetMap(const httplib::Request& req, httplib::Response& res) {
    EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
    EXO_ASSIGN_OR_RETURN(std::optional<int64_t> version_id, ParseVersionParam(req));
    EXO_ASSIGN_OR_RETURN(storage::MapSummary summary, store_->GetMap(map_id));
    api::v1::MapDetail detail;
    *detail.mutable_summary() = ToProto(summary);
    EXO_ASSIGN_OR_RETURN(std::vector<storage::VersionRecord> versions,
                         store_->ListVersions(map_id));
    for (const auto& v : versions) *detail.add_versions() = ToProto(v);
    if (versions.empty()) {
      if (version_id) {
        return NotFoundError("map " + std::to_string(map_id) + " has no version " +
                             std::to_string(*version_id));
      }
      Reply(req, res, detail);
      return Status::Ok();
    }
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store_->GetVersion(map_id, version_id));
    *detail.mutable_version() = ToProto(version);
    EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                         store_->ListKeyframes(map_id, version.id));
    for (const auto& k : keyframes) {
      *detail.add_keyframes() = ToProto(map_id, k);
      api::v1::StampedPose* pose = detail.add_trajectory();
      pose->set_timestamp_s(k.timestamp_s);
      *pose->mutable_t_world_body() = api::ToProto(k.T_world_body);
    }
    Reply(req, res, detail);
    return Status::Ok();
  }

  // A version never changes, so its room list (whose height ranges need every room's grid) is
  // kept with the rendered terrain.
  Status GetRooms(const httplib::Request& req, httplib::Response& res) {
    EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
    EXO_ASSIGN_OR_RETURN(std::optional<int64_t> version_id, ParseVersionParam(req));
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store_->GetVersion(map_id, version_id));
    const std::string key = "rooms/" + std::to_string(map_id) + "/" + std::to_string(version.id) +
                            "/" + req.get_header_value("Accept");
    if (ReplyFromCache(cache_, key, res)) return Status::Ok();
    EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms,
                         store_->ListRooms(map_id, version.id));
    api::v1::RoomList list;
    list.set_version_id(version.id);
    for (const storage::RoomRecord& r : rooms) {
      api::v1::Room* room = list.add_rooms();
      room->set_room_id(r.room_id);
      room->set_label(r.label);
      room->set_floor(r.floor);
      for (int64_t id : r.keyframe_ids) room->add_keyframe_ids(id);
      if (r.terrain) {
        *room->mutable_terrain() = ToProto(*r.terrain);
        room->set_terrain_url("/v1/maps/" + std::to_string(map_id) + "/rooms/" +
                              std::to_string(r.room_id) +
                              "/terrain?version=" + std::to_string(version.id));
        EXO_ASSIGN_OR_RETURN(core::GridMap grid,
                             store_->GetRoomTerrain(map_id, version.id, r.room_id));
        const auto [low, high] = HeightRange(grid);
        room->set_terrain_low_m(low);
        room->set_terrain_high_m(high);
      }
    }
    Reply(req, res, list);
    KeepInCache(cache_, key, res);
    return Status::Ok();
  }

  // ?layer=elevation|traversability, &stride=S&step=H&score=probability|margin for
  // traversability, &format=png|ply|grid (grid: TerrainGrid as protobuf or JSON).
  Status GetRoomTerrain(const httplib::Request& req, httplib::Response& res) {
    namespace terrain = pipeline::terrain;
    EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
    EXO_ASSIGN_OR_RETURN(int32_t room_id, ParseRoomId(req.matches[2]));
    EXO_ASSIGN_OR_RETURN(std::optional<int64_t> version_id, ParseVersionParam(req));
    EXO_ASSIGN_OR_RETURN(std::string layer,
                         ParseChoiceParam(req, "layer", {"elevation", "traversability"}));
    EXO_ASSIGN_OR_RETURN(std::string format,
                         ParseChoiceParam(req, "format", {"png", "ply", "grid", "overlay"}));
    // format=overlay: elevation is coloured over [min, max] (a viewer gives one floor's range).
    EXO_ASSIGN_OR_RETURN(double low, ParseDoubleParam(req, "min", 0.0, -100.0, 100.0));
    EXO_ASSIGN_OR_RETURN(double high, ParseDoubleParam(req, "max", 1.0, -100.0, 100.0));
    if (format == "overlay" && !(high > low)) {
      return InvalidArgumentError("query parameters: max must be above min");
    }
    EXO_ASSIGN_OR_RETURN(std::string score,
                         ParseChoiceParam(req, "score", {"probability", "margin"}));
    terrain::StepTraversabilityOptions step;
    // A person's stride and step, and bounded work per request: the traversability cost grows
    // with the square of the stride in cells.
    EXO_ASSIGN_OR_RETURN(step.stride_m, ParseDoubleParam(req, "stride", step.stride_m, 0.0, 1.0));
    EXO_ASSIGN_OR_RETURN(step.step_height_m,
                         ParseDoubleParam(req, "step", step.step_height_m, 0.01, 0.5));
    EXO_ASSIGN_OR_RETURN(step.score, terrain::ParseStepScore(score));
    // A version never changes: its pictures are rendered once and kept.
    EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store_->GetVersion(map_id, version_id));
    char parameters[96];
    std::snprintf(parameters, sizeof(parameters), "%.6g/%.6g", step.stride_m, step.step_height_m);
    const std::string key =
        std::to_string(map_id) + "/" + std::to_string(version.id) + "/" + std::to_string(room_id) +
        "/" + layer + "/" + format + "/" + score + "/" + parameters + "/" +
        (format == "grid" ? req.get_header_value("Accept") : "") +
        (format == "overlay" ? std::to_string(low) + "/" + std::to_string(high) : "");
    if (ReplyFromCache(cache_, key, res)) return Status::Ok();
    const WorkSlot slot(render_limit_);
    EXO_RETURN_IF_ERROR(
        RenderTerrain(req, res, map_id, version.id, room_id, layer, format, step, low, high));
    KeepInCache(cache_, key, res);
    return Status::Ok();
  }

  Status RenderTerrain(const httplib::Request& req, httplib::Response& res, int64_t map_id,
                       int64_t version_id, int32_t room_id, const std::string& layer,
                       const std::string& format,
                       const pipeline::terrain::StepTraversabilityOptions& step, double low,
                       double high) {
    namespace terrain = pipeline::terrain;
    EXO_ASSIGN_OR_RETURN(RoomTerrain room, LoadRoomTerrain(store_, map_id, version_id, room_id));
    const bool traversability = layer == "traversability";
    if (format == "ply") {
      if (traversability) {
        return InvalidArgumentError("format=ply is the elevation surface; use layer=elevation");
      }
      res.set_content(RoomTerrainPly(room), "application/x-ply");
    } else if (format == "png") {
      EXO_ASSIGN_OR_RETURN(TerrainPicture picture,
                           RenderRoomTerrain(store_, map_id, room,
                                             traversability ? std::optional(step) : std::nullopt));
      res.set_content(std::move(picture.png), "image/png");
    } else if (format == "overlay") {
      EXO_ASSIGN_OR_RETURN(
          std::string png,
          RenderRoomOverlay(store_, map_id, room,
                            traversability ? std::optional(step) : std::nullopt, low, high));
      res.set_content(std::move(png), "image/png");
    } else {
      const core::GridMap* shown = &room.grid;
      std::string shown_layer = terrain::kElevation;
      core::GridMap computed;
      if (traversability) {
        EXO_ASSIGN_OR_RETURN(computed, ComputeRoomTraversability(store_, map_id, room, step));
        shown = &computed;
        shown_layer = terrain::kTraversability;
      }
      api::v1::TerrainGrid grid;
      grid.set_version_id(room.version_id);
      grid.set_room_id(room.room.room_id);
      *grid.mutable_grid() = ToProto(*room.room.terrain);
      grid.set_layer(layer);
      api::AppendLayerValues(shown->layer(shown_layer), grid.mutable_values());
      if (traversability) {
        grid.set_stride_m(step.stride_m);
        grid.set_step_height_m(step.step_height_m);
      }
      Reply(req, res, grid);
      return Status::Ok();
    }
    res.status = 200;
    return Status::Ok();
  }

  Status GetKeyframeImage(const httplib::Request& req, httplib::Response& res) {
    EXO_ASSIGN_OR_RETURN(int64_t map_id, MapId(req));
    EXO_ASSIGN_OR_RETURN(int64_t keyframe_id, ParseId(req.matches[2], "keyframe id"));
    storage::ImageKind kind = storage::ImageKind::kColor;
    if (req.has_param("kind")) {
      const std::string value = req.get_param_value("kind");
      if (value == "depth") {
        kind = storage::ImageKind::kDepth;
      } else if (value != "color") {
        return InvalidArgumentError("query parameter 'kind' must be 'color' or 'depth', got '" +
                                    value.substr(0, 40) + "'");
      }
    }
    EXO_ASSIGN_OR_RETURN(core::EncodedImage image,
                         store_->GetKeyframeImage(map_id, keyframe_id, kind));
    if (image.codec == "depth-vst16") {
      // Clients get depth as a plain 16-bit PNG in the keyframe's depth units (at the stored
      // resolution, which may be below the colour image's).
      EXO_ASSIGN_OR_RETURN(cv::Mat depth, pipeline::DecodeImage(image));
      EXO_ASSIGN_OR_RETURN(image, pipeline::EncodeDepthPng16(depth, {}));
    }
    res.status = 200;
    // Keyframe images never change once written, but they are photos of a patient's home: kept
    // by the clinician's own browser only (never a shared cache), for the length of a visit.
    res.set_header("Cache-Control", "private, max-age=3600");
    res.set_content(std::move(image.bytes), image.codec == "jpeg" ? "image/jpeg" : "image/png");
    return Status::Ok();
  }

 private:
  storage::MapStore* store_;
  ResponseCache* cache_;
  WorkLimit* render_limit_;
};

}  // namespace

void AddMapRoutes(Router& router, storage::MapStore* store, ResponseCache* cache,
                  WorkLimit* render_limit) {
  auto routes = std::make_shared<MapRoutes>(store, cache, render_limit);
  auto bind = [routes](Status (MapRoutes::*method)(const httplib::Request&, httplib::Response&)) {
    return [routes, method](const httplib::Request& req, httplib::Response& res) {
      return ((*routes).*method)(req, res);
    };
  };
  router.Add("GET", "/v1/maps", Action::kListMaps, Object::kNone, bind(&MapRoutes::ListMaps));
  router.Add("GET", R"(/v1/maps/([^/]+))", Action::kReadMap, Object::kMap,
             bind(&MapRoutes::GetMap));
  router.Add("GET", R"(/v1/maps/([^/]+)/rooms)", Action::kReadMap, Object::kMap,
             bind(&MapRoutes::GetRooms));
  router.Add("GET", R"(/v1/maps/([^/]+)/rooms/([^/]+)/terrain)", Action::kReadMap, Object::kMap,
             bind(&MapRoutes::GetRoomTerrain));
  router.Add("GET", R"(/v1/maps/([^/]+)/keyframes/([^/]+)/image)", Action::kReadMap, Object::kMap,
             bind(&MapRoutes::GetKeyframeImage));
}

}  // namespace exo::server::internal
