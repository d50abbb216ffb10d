// `exosense eval terrain` / `eval traversability`: the rooms with terrain of a stored map version
// against the simulator's ground truth of the dataset they were mapped from.
//
// Frames: the map's world frame (odometry) and the simulator's world are both gravity-aligned and
// differ by a yaw and a translation. T_gt_map is fitted (4-DoF least squares, eval/yaw_alignment.h)
// to the version's keyframe positions against groundtruth.txt at the same timestamps (within
// 20 ms), and the ground truth is moved into the map frame (scan points; label look-ups through
// T_gt_map) rather than resampling the estimated grids.
#include "clients/cli/eval_terrain_command.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <ostream>
#include <utility>

#include "clients/cli/flags.h"
#include "core/grid_map.h"
#include "core/grid_mesh.h"
#include "core/trajectory.h"
#include "eval/association.h"
#include "eval/point_index.h"
#include "eval/terrain_eval.h"
#include "eval/terrain_render.h"
#include "eval/yaw_alignment.h"
#include "pipeline/terrain/traversability.h"
#include "sim/ground_truth.h"
#include "sim/scene.h"
#include "storage/map_store.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

// Region "stairs": each flight's footprint (steps * run long, width wide) extended by
// kLandingMarginM before the first and after the last step, so that the bottom and top landings
// with the nosing and the last riser's top edge are in, and by kSideMarginM on both sides (the
// side walls' feet).
constexpr double kLandingMarginM = 0.5;
constexpr double kSideMarginM = 0.1;
constexpr double kMaxTimeDifferenceS = 0.02;  // Keyframe to ground-truth association.

constexpr char kTerrainSummary[] =
    "Geometric accuracy of a map version's room terrain (paper Exp D): each room's elevation\n"
    "grid is meshed, --samples-per-m2 points are sampled on the mesh surface, and each sample's\n"
    "distance to the nearest point of the dataset's ground-truth scan\n"
    "(groundtruth/surfaces.ply) is reported as mean, p90 and max, for all samples and for\n"
    "samples on near-horizontal (normal <= 30 deg from vertical) and near-vertical (> 60 deg)\n"
    "faces, per room and over all rooms. The map frame is aligned to the simulator's by yaw +\n"
    "translation fitted to the keyframes' positions. --region stairs keeps the scene's staircases\n"
    "(footprints + 0.5 m landings at both ends + 0.1 m sides).\n"
    "Exit codes: 0 ok, 1 a file, map or room could not be read or evaluated, 2 bad flags.";

constexpr char kTraversabilitySummary[] =
    "Traversability classification of a map version's room terrain (paper Exp E): both the\n"
    "step-height method (eq. 2-3, stride --stride, step height --step) and the surface-normals\n"
    "baseline are computed on each room's elevation grid and compared with ground-truth labels\n"
    "recomputed from the dataset's scene.json for the same patient (step height h* = --step, edge\n"
    "radius = --stride): a cell is predicted traversable iff t > threshold, for thresholds\n"
    "0.1 .. 0.9; traversable is the positive class. Reports precision, recall, F-score and counts\n"
    "per threshold and method, and coverage (fraction of the ground-truth surface cells of the\n"
    "evaluated floors in the region with a known prediction).\n"
    "Exit codes: 0 ok, 1 a file, map or room could not be read or evaluated, 2 bad flags.";

struct CommonFlags {
  std::string dataset, db, map, version = "latest", session = "auto", region = "all";
  bool json = false;
};

void AddCommonFlags(FlagSet& flags, CommonFlags* f) {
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

// "latest"/"auto" -> nullopt; else a positive integer.
StatusOr<std::optional<int64_t>> ParseId(const std::string& flag, const std::string& text,
                                         const std::string& keyword) {
  if (text == keyword) return std::optional<int64_t>();
  size_t used = 0;
  long long value = 0;
  try {
    value = std::stoll(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size() || value <= 0) {
    return InvalidArgumentError("--" + flag + " expects a positive id or '" + keyword + "', got '" +
                                text + "'");
  }
  return std::optional<int64_t>(value);
}

Status CheckCommonFlags(const CommonFlags& f) {
  if (f.region != "stairs" && f.region != "all") {
    return InvalidArgumentError("--region must be 'stairs' or 'all', got '" + f.region + "'");
  }
  EXO_RETURN_IF_ERROR(ParseId("version", f.version, "latest").status());
  return ParseId("session", f.session, "auto").status();
}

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
    f.start_xy = stair.start_xy - kLandingMarginM * f.direction;
    f.length_m = stair.steps * stair.run_m + 2 * kLandingMarginM;
    f.half_width_m = 0.5 * stair.width_m + kSideMarginM;
    footprints.push_back(f);
  }
  return footprints;
}

struct RoomTerrain {
  storage::RoomRecord record;
  core::GridMap grid;
};

struct Context {
  sim::SceneSpec scene;
  std::string map_name;
  int64_t map_id = 0, version_id = 0, session_id = 0;
  eval::YawAlignment alignment;  // T_target_source = T_gt_map.
  size_t keyframes = 0;
  std::vector<RoomTerrain> rooms;
  eval::RegionXy region;  // In the ground-truth frame; empty = everywhere.
};

// The session whose keyframes align the frames.
StatusOr<int64_t> ChooseSession(storage::MapStore& store,
                                const std::vector<storage::KeyframeRecord>& keyframes,
                                const CommonFlags& f, int64_t version_id) {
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

StatusOr<Context> LoadContext(const CommonFlags& f) {
  Context c;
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

  if (!fs::is_regular_file(f.db)) return NotFoundError("map store '" + f.db + "' does not exist");
  storage::SqliteMapStoreOptions store_options;
  store_options.read_only = true;
  StatusOr<std::unique_ptr<storage::MapStore>> store =
      storage::OpenSqliteMapStore(f.db, store_options);
  if (!store.ok()) return store.status();
  StatusOr<storage::MapSummary> map = (*store)->FindMap(f.map);
  if (!map.ok()) {
    return NotFoundError("map '" + f.map + "' not found in '" + f.db +
                         "': " + map.status().message());
  }
  c.map_name = f.map;
  c.map_id = map->id;
  EXO_ASSIGN_OR_RETURN(const std::optional<int64_t> version_id,
                       ParseId("version", f.version, "latest"));
  StatusOr<storage::VersionRecord> version = (*store)->GetVersion(c.map_id, version_id);
  if (!version.ok()) return version.status().WithContext("map '" + f.map + "'");
  c.version_id = version->id;

  EXO_ASSIGN_OR_RETURN(const std::vector<storage::KeyframeRecord> keyframes,
                       (*store)->ListKeyframes(c.map_id, c.version_id));
  EXO_ASSIGN_OR_RETURN(c.session_id, ChooseSession(**store, keyframes, f, c.version_id));
  core::Trajectory estimate;
  for (const storage::KeyframeRecord& k : keyframes) {
    if (k.session_id == c.session_id) estimate.push_back({k.timestamp_s, k.T_world_body});
  }
  std::sort(estimate.begin(), estimate.end(),
            [](const auto& a, const auto& b) { return a.timestamp_s < b.timestamp_s; });
  c.keyframes = estimate.size();
  const std::vector<eval::AssociatedPose> pairs =
      eval::AssociateByTimestamp(gt, estimate, kMaxTimeDifferenceS);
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
                       (*store)->ListRooms(c.map_id, c.version_id));
  for (const storage::RoomRecord& room : rooms) {
    if (!room.terrain) continue;
    StatusOr<core::GridMap> grid = (*store)->GetRoomTerrain(c.map_id, c.version_id, room.room_id);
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

std::string Fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  return buffer;
}

Json AlignmentJson(const Context& c) {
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

void PrintAlignment(const Context& c, std::ostream& out) {
  const eval::YawTransform& T = c.alignment.T_target_source;
  out << "map '" << c.map_name << "' version " << c.version_id << ", " << c.rooms.size()
      << " rooms with terrain; frames aligned on " << c.alignment.pairs << " keyframes of session "
      << c.session_id << ": yaw " << Fixed(T.yaw_rad * 180 / std::numbers::pi, 2)
      << " deg, translation (" << Fixed(T.translation_m.x(), 3) << ", "
      << Fixed(T.translation_m.y(), 3) << ", " << Fixed(T.translation_m.z(), 3) << ") m, RMSE "
      << Fixed(c.alignment.rmse_m, 4) << " m\n";
}

// --- eval terrain
// ---------------------------------------------------------------------------------

Json StatsJson(const eval::DistanceStats& s) {
  return {{"count", s.count}, {"mean_m", s.mean_m}, {"p90_m", s.p90_m}, {"max_m", s.max_m}};
}

Json TerrainJson(const eval::TerrainEvalResult& r) {
  return {{"all", StatsJson(r.all)},
          {"horizontal", StatsJson(r.horizontal)},
          {"vertical", StatsJson(r.vertical)}};
}

std::string StatsText(const eval::DistanceStats& s) {
  return std::to_string(s.count) + " samples, mean " + Fixed(100 * s.mean_m, 2) + " cm, p90 " +
         Fixed(100 * s.p90_m, 2) + " cm, max " + Fixed(100 * s.max_m, 2) + " cm";
}

void PrintTerrain(const std::string& head, const eval::TerrainEvalResult& r, std::ostream& out) {
  out << head << "\n  all         " << StatsText(r.all) << "\n  horizontal  "
      << StatsText(r.horizontal) << "\n  vertical    " << StatsText(r.vertical) << "\n";
}

// The mean of the finite error-grid values over all rooms, on one grid spanning them all at the
// finest room resolution.
core::GridMap MergeErrorGrids(const std::vector<core::GridMap>& grids) {
  double resolution = std::numeric_limits<double>::infinity();
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  for (const core::GridMap& g : grids) {
    resolution = std::min(resolution, g.resolution_m());
    lo = lo.cwiseMin(g.origin_m());
    hi = hi.cwiseMax(g.origin_m() + g.LengthM());
  }
  const int nx = std::max(1, static_cast<int>(std::ceil((hi.x() - lo.x()) / resolution - 1e-6)));
  const int ny = std::max(1, static_cast<int>(std::ceil((hi.y() - lo.y()) / resolution - 1e-6)));
  core::GridMap merged(resolution, nx, ny, lo);
  merged.AddLayer(eval::kErrorLayer);
  core::GridMap::Layer& out = merged.layer(eval::kErrorLayer);
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      double sum = 0;
      int n = 0;
      for (const core::GridMap& g : grids) {
        const float v = g.ValueAt(eval::kErrorLayer, merged.CellCenter({i, j}));
        if (std::isfinite(v)) sum += v, ++n;
      }
      if (n > 0) out(i, j) = static_cast<float>(sum / n);
    }
  }
  return merged;
}

}  // namespace

int RunEvalTerrain(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  CommonFlags common;
  std::string error_map;
  double samples_per_m2 = 10000, error_max_m = 0.05;
  FlagSet flags("eval terrain", kTerrainSummary);
  AddCommonFlags(flags, &common);
  flags.AddDouble("samples-per-m2", &samples_per_m2, "mesh samples per square metre");
  flags.AddString("error-map", &error_map, "write a PNG of the per-cell mean error (top view)");
  flags.AddDouble("error-max", &error_max_m,
                  "error at the top of the error map's colour scale [m]");
  Status parsed = flags.Parse(args);
  if (parsed.ok()) parsed = CheckCommonFlags(common);
  if (parsed.ok() && !(samples_per_m2 > 0 && std::isfinite(samples_per_m2))) {
    parsed = InvalidArgumentError("--samples-per-m2 must be > 0");
  }
  if (parsed.ok() && !(error_max_m > 0 && std::isfinite(error_max_m))) {
    parsed = InvalidArgumentError("--error-max must be > 0");
  }
  if (!parsed.ok()) {
    err << "exosense eval terrain: " << parsed.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  const auto fail = [&err](const Status& s) {
    err << "exosense eval terrain: " << s.message() << "\n";
    return 1;
  };
  StatusOr<Context> context = LoadContext(common);
  if (!context.ok()) return fail(context.status());
  const Context& c = *context;

  const std::string cloud_path =
      (fs::path(common.dataset) / "groundtruth" / "surfaces.ply").string();
  StatusOr<std::vector<Eigen::Vector3f>> cloud = core::ReadPlyVertices(cloud_path);
  if (!cloud.ok()) {
    return fail(cloud.status().WithContext(
        "ground-truth scan (a dataset simulated with --no-point-cloud has none)"));
  }
  const eval::YawTransform T_map_gt = c.alignment.T_target_source.Inverse();
  for (Eigen::Vector3f& p : *cloud) p = (T_map_gt * p.cast<double>()).cast<float>();
  const eval::PointIndex index(*cloud, 0.05);

  eval::TerrainEvalOptions options;
  options.samples_per_m2 = samples_per_m2;
  options.error_grid = !error_map.empty();
  const eval::YawTransform& T_gt_map = c.alignment.T_target_source;
  eval::TerrainSamples pooled;
  std::vector<std::pair<const RoomTerrain*, eval::TerrainEvalResult>> results;
  std::vector<core::GridMap> error_grids;
  for (const RoomTerrain& room : c.rooms) {
    core::GridMap grid = room.grid;
    if (c.region) {
      core::GridMap::Layer& h = grid.layer(pipeline::terrain::kElevation);
      for (int i = 0; i < grid.size_x(); ++i) {
        for (int j = 0; j < grid.size_y(); ++j) {
          if (!c.region(T_gt_map.ApplyXy(grid.CellCenter({i, j})))) {
            h(i, j) = std::numeric_limits<float>::quiet_NaN();
          }
        }
      }
    }
    StatusOr<eval::TerrainEvalResult> r =
        eval::EvaluateTerrain(grid, pipeline::terrain::kElevation, index, options);
    if (!r.ok()) return fail(r.status().WithContext("room " + std::to_string(room.record.room_id)));
    pooled.Append(r->samples);
    if (r->error_grid) error_grids.push_back(std::move(*r->error_grid));
    r->samples = {};
    r->error_grid.reset();
    results.emplace_back(&room, std::move(*r));
  }
  const eval::TerrainEvalResult overall = eval::SummariseSamples(std::move(pooled));
  if (overall.all.count == 0) {
    return fail(FailedPreconditionError("no terrain of the " + std::to_string(c.rooms.size()) +
                                        " rooms lies in region '" + common.region + "'"));
  }

  if (!error_map.empty()) {
    const core::GridMap merged = MergeErrorGrids(error_grids);
    eval::TerrainRenderOptions render;
    render.colouring = eval::TerrainColouring::kError;
    render.min_value = 0.0;
    render.max_value = error_max_m;
    render.pixels_per_cell =
        std::clamp(1200 / std::max({merged.size_x(), merged.size_y(), 1}), 1, 8);
    render.label = "mean error [m]";
    if (Status s = eval::WriteGridPng(error_map, merged, eval::kErrorLayer, render); !s.ok()) {
      return fail(s.WithContext("--error-map"));
    }
  }

  if (common.json) {
    Json j{{"dataset", common.dataset},
           {"db", common.db},
           {"map", common.map},
           {"version_id", c.version_id},
           {"region", common.region},
           {"alignment", AlignmentJson(c)},
           {"groundtruth_points", index.size()},
           {"samples_per_m2", samples_per_m2},
           {"rooms", Json::array()},
           {"overall", TerrainJson(overall)}};
    for (const auto& [room, r] : results) {
      Json room_json = RoomJson(room->record);
      room_json["resolution_m"] = room->grid.resolution_m();
      room_json["mesh_area_m2"] = r.mesh_area_m2;
      room_json["beyond_search"] = r.beyond_search;
      room_json.update(TerrainJson(r));
      j["rooms"].push_back(room_json);
    }
    if (!error_map.empty()) j["error_map"] = error_map;
    out << j.dump(2) << "\n";
    return 0;
  }
  PrintAlignment(c, out);
  out << "ground-truth scan: " << index.size() << " points; " << samples_per_m2
      << " samples per m^2 of mesh; region " << common.region << "\n";
  for (const auto& [room, r] : results) {
    PrintTerrain("room " + std::to_string(room->record.room_id) + " (" + room->record.label +
                     ", floor " + std::to_string(room->record.floor) + ", " +
                     Fixed(r.mesh_area_m2, 2) + " m^2 of mesh):",
                 r, out);
  }
  PrintTerrain("all rooms:", overall, out);
  if (!error_map.empty()) out << "error map: " << error_map << "\n";
  return 0;
}

namespace {

// --- eval traversability
// --------------------------------------------------------------------------

Json ClassificationJson(const eval::TraversabilityEvalResult& r) {
  Json thresholds = Json::array();
  for (const eval::ClassificationAtThreshold& t : r.thresholds) {
    thresholds.push_back({{"threshold", t.threshold},
                          {"precision", t.precision},
                          {"recall", t.recall},
                          {"f_score", t.f_score},
                          {"true_positive", t.true_positive},
                          {"false_positive", t.false_positive},
                          {"false_negative", t.false_negative},
                          {"true_negative", t.true_negative}});
  }
  return {{"evaluated_cells", r.evaluated_cells},
          {"unlabelled_cells", r.unlabelled_cells},
          {"groundtruth_surface_cells", r.groundtruth_surface_cells},
          {"covered_cells", r.covered_cells},
          {"coverage", r.coverage},
          {"thresholds", thresholds}};
}

void PrintClassification(const std::string& head, const eval::TraversabilityEvalResult& r,
                         std::ostream& out) {
  out << head << " " << r.evaluated_cells << " cells, coverage " << Fixed(100 * r.coverage, 1)
      << " %\n  threshold  precision  recall  F-score\n";
  for (const eval::ClassificationAtThreshold& t : r.thresholds) {
    out << "  " << Fixed(t.threshold, 1) << "        " << Fixed(t.precision, 3) << "      "
        << Fixed(t.recall, 3) << "   " << Fixed(t.f_score, 3) << "\n";
  }
}

}  // namespace

int RunEvalTraversability(const std::vector<std::string>& args, std::ostream& out,
                          std::ostream& err) {
  CommonFlags common;
  pipeline::terrain::StepTraversabilityOptions step;
  double gt_resolution_m = 0.01;
  FlagSet flags("eval traversability", kTraversabilitySummary);
  AddCommonFlags(flags, &common);
  flags.AddDouble("stride", &step.stride_m, "s*: stride, neighbourhood radius [m]");
  flags.AddDouble("step", &step.step_height_m, "h*: step height the patient can take [m]");
  flags.AddDouble("gt-resolution", &gt_resolution_m, "ground-truth label grid resolution [m]");
  Status parsed = flags.Parse(args);
  if (parsed.ok()) parsed = CheckCommonFlags(common);
  if (parsed.ok()) parsed = step.Validate();
  if (parsed.ok() && !(gt_resolution_m >= 0.002 && gt_resolution_m <= 0.2)) {
    parsed = InvalidArgumentError("--gt-resolution must be in [0.002, 0.2] m");
  }
  if (!parsed.ok()) {
    err << "exosense eval traversability: " << parsed.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  const auto fail = [&err](const Status& s) {
    err << "exosense eval traversability: " << s.message() << "\n";
    return 1;
  };
  StatusOr<Context> context = LoadContext(common);
  if (!context.ok()) return fail(context.status());
  const Context& c = *context;
  const eval::YawTransform& T_gt_map = c.alignment.T_target_source;
  const eval::YawTransform T_map_gt = T_gt_map.Inverse();

  // Ground-truth labels per floor for this patient: untraversable within s* of a height jump > h*.
  const sim::SceneGeometry geometry = sim::BuildGeometry(c.scene);
  const int floors = sim::FloorCount(c.scene);
  std::map<int, core::GridMap> labels;
  for (const RoomTerrain& room : c.rooms) {
    const int floor = room.record.floor;
    if (floor < 0 || floor >= floors) {
      return fail(InvalidArgumentError(
          "room " + std::to_string(room.record.room_id) + " is on floor " + std::to_string(floor) +
          " but scene '" + c.scene.name + "' has " + std::to_string(floors) + " floors"));
    }
    if (labels.count(floor)) continue;
    sim::GroundTruthOptions gt_options;
    gt_options.resolution_m = gt_resolution_m;
    gt_options.step_height_m = step.step_height_m;
    gt_options.edge_radius_m = step.stride_m;
    labels.emplace(floor, sim::FloorGroundTruth(c.scene, geometry, floor, gt_options));
  }

  struct Method {
    const char* name;
    std::vector<core::GridMap> predictions;  // Per room.
    std::vector<eval::TraversabilityEvalResult> rooms;
    eval::TraversabilityEvalResult overall;
  };
  std::vector<Method> methods(2);
  methods[0].name = "step";
  methods[1].name = "normals";
  for (const RoomTerrain& room : c.rooms) {
    StatusOr<core::GridMap> by_step = pipeline::terrain::StepTraversability(room.grid, step);
    StatusOr<core::GridMap> by_normals = pipeline::terrain::NormalsTraversability(room.grid);
    for (const Status& s : {by_step.status(), by_normals.status()}) {
      if (!s.ok()) return fail(s.WithContext("room " + std::to_string(room.record.room_id)));
    }
    methods[0].predictions.push_back(std::move(*by_step));
    methods[1].predictions.push_back(std::move(*by_normals));
  }
  for (Method& method : methods) {
    for (size_t r = 0; r < c.rooms.size(); ++r) {
      const core::GridMap& prediction = method.predictions[r];
      // A room is judged on its own grid's footprint (and the region).
      const eval::RegionXy in_room = [&](const Eigen::Vector2d& xy_gt) {
        return (!c.region || c.region(xy_gt)) &&
               prediction.CellAt(T_map_gt.ApplyXy(xy_gt)).has_value();
      };
      StatusOr<eval::TraversabilityEvalResult> result = eval::EvaluateTraversability(
          prediction, pipeline::terrain::kTraversability, labels.at(c.rooms[r].record.floor),
          sim::kTraversableLayer, T_gt_map, in_room);
      if (!result.ok()) return fail(result.status());
      method.overall.Append(*result);
      method.rooms.push_back(std::move(*result));
    }
    // Coverage over all rooms of each floor, a ground-truth cell counted once.
    method.overall.groundtruth_surface_cells = method.overall.covered_cells = 0;
    for (const auto& [floor, gt] : labels) {
      std::vector<const core::GridMap*> on_floor;
      for (size_t r = 0; r < c.rooms.size(); ++r) {
        if (c.rooms[r].record.floor == floor) on_floor.push_back(&method.predictions[r]);
      }
      const eval::Coverage coverage =
          eval::ComputeCoverage(on_floor, pipeline::terrain::kTraversability, gt,
                                sim::kTraversableLayer, T_gt_map, c.region);
      method.overall.groundtruth_surface_cells += coverage.groundtruth_surface_cells;
      method.overall.covered_cells += coverage.covered_cells;
    }
    const size_t surface = method.overall.groundtruth_surface_cells;
    method.overall.coverage =
        surface > 0 ? static_cast<double>(method.overall.covered_cells) / surface : 0.0;
  }
  if (methods[0].overall.evaluated_cells == 0) {
    return fail(FailedPreconditionError(
        "no known terrain cell of the " + std::to_string(c.rooms.size()) +
        " rooms lies on a ground-truth surface in region '" + common.region + "'"));
  }

  if (common.json) {
    Json j{{"dataset", common.dataset},
           {"db", common.db},
           {"map", common.map},
           {"version_id", c.version_id},
           {"region", common.region},
           {"stride_m", step.stride_m},
           {"step_height_m", step.step_height_m},
           {"groundtruth_resolution_m", gt_resolution_m},
           {"alignment", AlignmentJson(c)},
           {"methods", Json::object()}};
    for (const Method& method : methods) {
      Json m = ClassificationJson(method.overall);
      m["rooms"] = Json::array();
      for (size_t r = 0; r < c.rooms.size(); ++r) {
        Json room_json = RoomJson(c.rooms[r].record);
        room_json.update(ClassificationJson(method.rooms[r]));
        m["rooms"].push_back(room_json);
      }
      j["methods"][method.name] = m;
    }
    out << j.dump(2) << "\n";
    return 0;
  }
  PrintAlignment(c, out);
  out << "patient: stride s* " << Fixed(step.stride_m, 3) << " m, step height h* "
      << Fixed(step.step_height_m, 3) << " m; region " << common.region << "\n";
  for (const Method& method : methods) {
    PrintClassification(std::string(method.name) + " method, all rooms:", method.overall, out);
  }
  return 0;
}

}  // namespace exo::cli
