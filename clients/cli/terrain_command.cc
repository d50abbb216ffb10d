// `exosense terrain`: a stored map version's room terrain for people to look at -- a top-view PNG
// of its elevation or of the traversability for one patient (stride s*, step height h*), and a
// PLY mesh of its surface; without outputs, the rooms that have terrain.
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/store_access.h"
#include "pipeline/terrain/traversability.h"
#include "server/terrain_view.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

using Json = nlohmann::json;
namespace terrain = pipeline::terrain;

constexpr char kSummary[] =
    "A map version's room terrain as pictures and meshes. Without --room: lists the rooms with\n"
    "terrain. With --room: --png writes a top view of the room's elevation (viridis, with a\n"
    "colour bar and a scale bar) or, with --layer traversability, of what a patient with stride\n"
    "--stride and step height --step can step on (the paper's blue = traversable, red = not),\n"
    "scored as --score (probability: that the largest step within the stride is within h*;\n"
    "margin: the paper's eq. 3), beside unseen drops 0, islands unreachable from the version's\n"
    "keyframes 0; --ply writes the room's elevation as a triangle mesh (binary PLY, map frame).\n"
    "Exit codes: 0 ok, 1 the store, map, version or room could not be read or a file written,\n"
    "2 bad flags.";

// Writes `bytes` to `path` (created or truncated); the error names the path.
Status WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return InvalidArgumentError("cannot open " + path + " for writing");
  file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!file.flush()) return DataLossError("cannot write " + path);
  return Status::Ok();
}

}  // namespace

int RunTerrainCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string db, map_name, version_flag = "latest", layer = "elevation", png, ply;
  std::string score = "probability";
  int room_id = -1, pixels_per_cell = 0;
  bool json = false;
  terrain::StepTraversabilityOptions step;
  FlagSet flags("terrain", kSummary);
  flags.AddString("db", &db, "map store file (SQLite)", true);
  flags.AddString("map", &map_name, "map (home) name", true);
  flags.AddString("version", &version_flag, "map version id or 'latest'");
  flags.AddInt("room", &room_id, "room id (see the listing without --room)");
  flags.AddString("layer", &layer, "what --png shows: elevation or traversability");
  flags.AddDouble("stride", &step.stride_m, "s*: the patient's stride [m]");
  flags.AddDouble("step", &step.step_height_m, "h*: the step height the patient can take [m]");
  flags.AddString("score", &score, "traversability score: probability or margin (eq. 3)");
  flags.AddString("png", &png, "write a top-view PNG of --layer");
  flags.AddInt("pixels-per-cell", &pixels_per_cell, "PNG pixels per cell side; 0 = fit ~1200 px");
  flags.AddString("ply", &ply, "write the room's elevation as a PLY triangle mesh");
  flags.AddBool("json", &json, "print the result as JSON");
  Status parsed = flags.Parse(args);
  StatusOr<std::optional<int64_t>> version_id = ParseId("version", version_flag, "latest");
  if (parsed.ok()) parsed = version_id.status();
  if (parsed.ok() && layer != "elevation" && layer != "traversability") {
    parsed =
        InvalidArgumentError("--layer must be elevation or traversability, got '" + layer + "'");
  }
  if (parsed.ok()) {
    StatusOr<terrain::StepScore> parsed_score = terrain::ParseStepScore(score);
    parsed = parsed_score.status().WithContext("--score");
    if (parsed_score.ok()) step.score = *parsed_score;
  }
  if (parsed.ok()) parsed = step.Validate();
  if (parsed.ok() && (!png.empty() || !ply.empty()) && room_id < 0) {
    parsed = InvalidArgumentError("--png and --ply need --room");
  }
  if (parsed.ok() && (pixels_per_cell < 0 || pixels_per_cell > 64)) {
    parsed = InvalidArgumentError("--pixels-per-cell must be in [0, 64]");
  }
  if (!parsed.ok()) {
    err << "exosense terrain: " << parsed.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  const auto fail = [&err](const Status& s) {
    err << "exosense terrain: " << s.message() << "\n";
    return 1;
  };

  StatusOr<StoreMap> opened = OpenMapForReading(db, map_name);
  if (!opened.ok()) return fail(opened.status());
  storage::MapStore* store = opened->store.get();
  const storage::MapSummary* map = &opened->map;
  StatusOr<storage::VersionRecord> version = store->GetVersion(map->id, *version_id);
  if (!version.ok()) return fail(version.status().WithContext("map '" + map_name + "'"));
  StatusOr<std::vector<storage::RoomRecord>> rooms = store->ListRooms(map->id, version->id);
  if (!rooms.ok()) return fail(rooms.status());

  Json j{{"map", map_name}, {"version_id", version->id}, {"rooms", Json::array()}};
  for (const storage::RoomRecord& r : *rooms) {
    if (!r.terrain) continue;
    j["rooms"].push_back({{"room_id", r.room_id},
                          {"label", r.label},
                          {"floor", r.floor},
                          {"keyframes", r.keyframe_ids.size()}});
  }
  if (room_id >= 0) {
    StatusOr<server::RoomTerrain> room =
        server::LoadRoomTerrain(store, map->id, version->id, room_id);
    if (!room.ok()) return fail(room.status());
    const core::GridMap& grid = room->grid;
    Json result{{"room_id", room_id},
                {"resolution_m", grid.resolution_m()},
                {"size", {grid.size_x(), grid.size_y()}},
                {"known_cells", grid.CountKnown(terrain::kElevation)}};
    if (!png.empty()) {
      const bool traversability = layer == "traversability";
      StatusOr<server::TerrainPicture> picture = server::RenderRoomTerrain(
          store, map->id, *room,
          traversability ? std::optional<terrain::StepTraversabilityOptions>(step) : std::nullopt,
          pixels_per_cell);
      if (!picture.ok()) return fail(picture.status().WithContext("--png"));
      if (Status s = WriteBytes(png, picture->png); !s.ok()) return fail(s.WithContext("--png"));
      if (traversability) {
        result["unreachable_cells_zeroed"] = picture->unreachable_zeroed;
        result["stride_m"] = step.stride_m;
        result["step_height_m"] = step.step_height_m;
        result["score"] = terrain::StepScoreName(step.score);
      }
      result["png"] = png;
      result["layer"] = layer;
    }
    if (!ply.empty()) {
      size_t triangles = 0;
      if (Status s = WriteBytes(ply, server::RoomTerrainPly(*room, &triangles)); !s.ok()) {
        return fail(s.WithContext("--ply"));
      }
      result["ply"] = ply;
      result["triangles"] = triangles;
    }
    j["room"] = result;
  }

  if (json) {
    out << j.dump(2) << "\n";
    return 0;
  }
  out << "map '" << map_name << "' version " << version->id << ": " << j["rooms"].size()
      << " rooms with terrain\n";
  for (const Json& r : j["rooms"]) {
    out << "  room " << r["room_id"] << " (" << r["label"].get<std::string>() << ", floor "
        << r["floor"] << ", " << r["keyframes"] << " keyframes)\n";
  }
  if (j.contains("room")) {
    const Json& r = j["room"];
    if (r.contains("png")) out << "png: " << r["png"].get<std::string>() << "\n";
    if (r.contains("ply")) {
      out << "ply: " << r["ply"].get<std::string>() << " (" << r["triangles"] << " triangles)\n";
    }
  }
  return 0;
}

}  // namespace exo::cli
