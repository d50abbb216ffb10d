#include "clients/cli/eval_terrain_context.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>
#include <optional>
#include <ostream>
#include <utility>

#include "clients/cli/store_access.h"
#include "core/trajectory.h"
#include "eval/association.h"
#include "pipeline/terrain/room_fusion.h"
#include "pipeline/terrain/traversability.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

struct StairFootprint {
  Eigen::Vector2d start_xy, direction;  // Centre of the region's low edge; unit walking-up vector.
  double length_m = 0, half_width_m = 0;
  bool Contains(const Eigen::Vector2d& xy) const {
    const Eigen::Vector2d d = xy - start_xy;
    const double along = d.dot(direction);
    const double across = d.x() * direction.y() - d.y() * direction.x();
    return along >= 0 && along <= length_m && std::abs(across) <= half_width_m;
  }
};

std::vector<StairFootprint> StairFootprints(const sim::SceneSpec& scene) {
  std::vector<StairFootprint> footprints;
  for (const sim::StairSpec& stair : scene.stairs) {
    const double a = stair.direction_deg * std::numbers::pi / 180;
    StairFootprint f;
    f.direction = {std::cos(a), std::sin(a)};
    f.start_xy = stair.start_xy - kStairLandingMarginM * f.direction;
    f.length_m = stair.steps * stair.run_m + 2 * kStairLandingMarginM;
    f.half_width_m = 0.5 * stair.width_m + kStairSideMarginM;
    footprints.push_back(f);
  }
  return footprints;
}

// The session whose keyframes align the frames.
StatusOr<int64_t> ChooseSession(storage::MapStore& store,
                                const std::vector<storage::KeyframeRecord>& keyframes,
                                const TerrainEvalFlags& f, int64_t version_id) {
  EXO_ASSIGN_OR_RETURN(const std::optional<int64_t> wanted, ParseId("session", f.session, "auto"));
  std::vector<int64_t> sessions;
  for (const storage::KeyframeRecord& k : keyframes) {
    if (std::find(sessions.begin(), sessions.end(), k.session_id) == sessions.end()) {
      sessions.push_back(k.session_id);
    }
  }
  if (wanted) {
    if (std::find(sessions.begin(), sessions.end(), *wanted) == sessions.end()) {
      return NotFoundError("version " + std::to_string(version_id) +
                           " has no keyframes of session " + std::to_string(*wanted));
    }
    return *wanted;
  }
  if (sessions.empty()) {
    return FailedPreconditionError("version " + std::to_string(version_id) +
                                   " has no keyframes to align the map frame with");
  }
  if (sessions.size() == 1) return sessions[0];
  std::error_code ec;
  const fs::path dataset = fs::weakly_canonical(f.dataset, ec);
  for (int64_t id : sessions) {
    EXO_ASSIGN_OR_RETURN(const storage::SessionRecord session, store.GetSession(id));
    if (!session.info.source.empty() && fs::weakly_canonical(session.info.source, ec) == dataset) {
      return id;
    }
  }
  return FailedPreconditionError(
      "version " + std::to_string(version_id) + " has " + std::to_string(sessions.size()) +
      " sessions and none was recorded from '" + f.dataset + "'; choose one with --session");
}

}  // namespace

void AddTerrainEvalFlags(FlagSet& flags, TerrainEvalFlags* f) {
  flags.AddString("dataset", &f->dataset, "simulated dataset folder (exosense sim --out)", true);
  flags.AddString("db", &f->db, "map store file", true);
  flags.AddString("map", &f->map, "map name", true);
  flags.AddString("version", &f->version, "version id, or 'latest'");
  flags.AddString("session", &f->session,
                  "session id whose keyframes align the frames; 'auto': the session recorded from "
                  "--dataset, or the version's only session");
  flags.AddString("region", &f->region, "'stairs' (staircases and landings) or 'all'");
  flags.AddBool("json", &f->json, "print the result as JSON");
}

Status CheckTerrainEvalFlags(const TerrainEvalFlags& f) {
  if (f.region != "stairs" && f.region != "all") {
    return InvalidArgumentError("--region must be 'stairs' or 'all', got '" + f.region + "'");
  }
  EXO_RETURN_IF_ERROR(ParseId("version", f.version, "latest").status());
  return ParseId("session", f.session, "auto").status();
}

StatusOr<TerrainEvalContext> LoadTerrainEvalContext(const TerrainEvalFlags& f, bool with_submaps) {
  TerrainEvalContext c;
  if (!fs::is_directory(f.dataset)) {
    return NotFoundError("dataset folder '" + f.dataset + "' does not exist");
  }
  const fs::path dataset(f.dataset);
  {
    StatusOr<sim::SceneSpec> scene = sim::LoadSceneFile((dataset / "scene.json").string());
    if (!scene.ok()) return scene.status().WithContext("dataset '" + f.dataset + "'");
    c.scene = std::move(*scene);
  }
  const std::string gt_path = (dataset / "groundtruth.txt").string();
  EXO_ASSIGN_OR_RETURN(const core::Trajectory gt, core::ReadTumTrajectory(gt_path));

  EXO_ASSIGN_OR_RETURN(StoreMap opened, OpenMapForReading(f.db, f.map));
  storage::MapStore* store = opened.store.get();
  c.map_name = f.map;
  c.map_id = opened.map.id;
  EXO_ASSIGN_OR_RETURN(const std::optional<int64_t> version_id,
                       ParseId("version", f.version, "latest"));
  StatusOr<storage::VersionRecord> version = store->GetVersion(c.map_id, version_id);
  if (!version.ok()) return version.status().WithContext("map '" + f.map + "'");
  c.version_id = version->id;

  EXO_ASSIGN_OR_RETURN(const std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(c.map_id, c.version_id));
  EXO_ASSIGN_OR_RETURN(c.session_id, ChooseSession(*store, keyframes, f, c.version_id));
  core::Trajectory estimate;
  for (const storage::KeyframeRecord& k : keyframes) {
    c.walked.push_back(k.T_world_body.translation());
    if (k.session_id == c.session_id) estimate.push_back({k.timestamp_s, k.T_world_body});
  }
  std::sort(estimate.begin(), estimate.end(),
            [](const auto& a, const auto& b) { return a.timestamp_s < b.timestamp_s; });
  c.keyframes = estimate.size();
  const std::vector<eval::AssociatedPose> pairs =
      eval::AssociateByTimestamp(gt, estimate, kKeyframeMaxTimeDifferenceS);
  std::vector<Eigen::Vector3d> p_map, p_gt;
  for (const eval::AssociatedPose& a : pairs) {
    p_map.push_back(a.T_world_est.translation());
    p_gt.push_back(a.T_world_gt.translation());
  }
  StatusOr<eval::YawAlignment> alignment = eval::AlignYawTranslation(p_map, p_gt);
  if (!alignment.ok()) {
    return alignment.status().WithContext("aligning session " + std::to_string(c.session_id) +
                                          "'s " + std::to_string(estimate.size()) +
                                          " keyframes with '" + gt_path + "' (" +
                                          std::to_string(pairs.size()) + " within 20 ms; " +
                                          eval::DescribeTimeRanges(gt, estimate) + ")");
  }
  c.alignment = *alignment;

  EXO_ASSIGN_OR_RETURN(const std::vector<storage::RoomRecord> rooms,
                       store->ListRooms(c.map_id, c.version_id));
  for (const storage::RoomRecord& room : rooms) {
    if (!room.terrain) continue;
    StatusOr<core::GridMap> grid = store->GetRoomTerrain(c.map_id, c.version_id, room.room_id);
    if (!grid.ok()) return grid.status().WithContext("room " + std::to_string(room.room_id));
    if (!grid->HasLayer(pipeline::terrain::kElevation)) {
      return InvalidArgumentError("room " + std::to_string(room.room_id) + "'s terrain has no '" +
                                  pipeline::terrain::kElevation + "' layer");
    }
    c.rooms.push_back({room, std::move(*grid)});
  }
  if (c.rooms.empty()) {
    return FailedPreconditionError("version " + std::to_string(c.version_id) + " of map '" + f.map +
                                   "' has no rooms with terrain (" + std::to_string(rooms.size()) +
                                   " rooms)");
  }

  if (with_submaps) {
    for (const storage::KeyframeRecord& k : keyframes) {
      if (!k.has_submap) continue;
      StatusOr<core::GridMap> submap = store->GetSubmap(c.map_id, k.id);
      if (!submap.ok()) return submap.status().WithContext("keyframe " + std::to_string(k.id));
      const core::GridMap input = pipeline::terrain::FusionInput(
          *submap, pipeline::terrain::RoomFusionOptions{}.max_variance_m2);
      StatusOr<core::GridMap> placed = pipeline::terrain::FuseSubmaps({{&input, k.T_world_body}});
      if (!placed.ok()) {
        if (placed.status().code() == StatusCode::kFailedPrecondition) continue;  // No cell.
        return placed.status().WithContext("keyframe " + std::to_string(k.id) + "'s submap");
      }
      c.placed_submaps.push_back(std::move(*placed));
    }
  }

  if (f.region == "stairs") {
    const std::vector<StairFootprint> stairs = StairFootprints(c.scene);
    if (stairs.empty()) {
      return FailedPreconditionError("--region stairs: scene '" + c.scene.name +
                                     "' of the dataset has no staircase");
    }
    c.region = [stairs](const Eigen::Vector2d& xy) {
      return std::any_of(stairs.begin(), stairs.end(),
                         [&xy](const StairFootprint& s) { return s.Contains(xy); });
    };
  }
  return c;
}

Json AlignmentJson(const TerrainEvalContext& c) {
  const eval::YawTransform& T = c.alignment.T_target_source;
  return {{"session_id", c.session_id},
          {"keyframes", c.keyframes},
          {"associated", c.alignment.pairs},
          {"yaw_deg", T.yaw_rad * 180 / std::numbers::pi},
          {"translation_m", {T.translation_m.x(), T.translation_m.y(), T.translation_m.z()}},
          {"rmse_m", c.alignment.rmse_m}};
}

Json RoomJson(const storage::RoomRecord& room) {
  return {{"room_id", room.room_id}, {"label", room.label}, {"floor", room.floor}};
}

void PrintAlignment(const TerrainEvalContext& c, std::ostream& out) {
  const eval::YawTransform& T = c.alignment.T_target_source;
  out << "map '" << c.map_name << "' version " << c.version_id << ", " << c.rooms.size()
      << " rooms with terrain; frames aligned on " << c.alignment.pairs << " keyframes of session "
      << c.session_id << ": yaw " << FormatFixed(T.yaw_rad * 180 / std::numbers::pi, 2)
      << " deg, translation (" << FormatFixed(T.translation_m.x(), 3) << ", "
      << FormatFixed(T.translation_m.y(), 3) << ", " << FormatFixed(T.translation_m.z(), 3)
      << ") m, RMSE " << FormatFixed(c.alignment.rmse_m, 4) << " m\n";
}

core::GridMap MergeRoomGrids(const std::vector<core::GridMap>& grids, const std::string& layer,
                             RoomMerge rule) {
  double resolution = std::numeric_limits<double>::infinity();
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  for (const core::GridMap& g : grids) {
    resolution = std::min(resolution, g.resolution_m());
    const core::GridMap::Layer& e = g.layer(layer);
    for (int i = 0; i < g.size_x(); ++i) {
      for (int j = 0; j < g.size_y(); ++j) {
        if (!std::isfinite(e(i, j))) continue;
        const Eigen::Vector2d corner = g.origin_m() + g.resolution_m() * Eigen::Vector2d(i, j);
        lo = lo.cwiseMin(corner);
        hi = hi.cwiseMax(corner + Eigen::Vector2d::Constant(g.resolution_m()));
      }
    }
  }
  if (!lo.allFinite()) lo = hi = Eigen::Vector2d::Zero();  // No sample anywhere.
  const int nx = std::max(1, static_cast<int>(std::ceil((hi.x() - lo.x()) / resolution - 1e-6)));
  const int ny = std::max(1, static_cast<int>(std::ceil((hi.y() - lo.y()) / resolution - 1e-6)));
  core::GridMap merged(resolution, nx, ny, lo);
  merged.AddLayer(layer);
  core::GridMap::Layer& out = merged.layer(layer);
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      double sum = 0;
      int n = 0;
      for (const core::GridMap& g : grids) {
        const float v = g.ValueAt(layer, merged.CellCenter({i, j}));
        if (!std::isfinite(v)) continue;
        sum += v, ++n;
        if (rule == RoomMerge::kFirst) break;
      }
      if (n > 0) out(i, j) = static_cast<float>(sum / n);
    }
  }
  return merged;
}

}  // namespace exo::cli
