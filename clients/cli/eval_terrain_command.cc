// `exosense eval terrain`: the rooms with terrain of a stored map version against the ground-truth
// scan of the simulated dataset they were mapped from (paper Exp D; frames and regions:
// eval_terrain_context.h).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>
#include <utility>

#include "clients/cli/eval_terrain_command.h"
#include "clients/cli/eval_terrain_context.h"
#include "clients/cli/flags.h"
#include "core/grid_map.h"
#include "core/grid_mesh.h"
#include "eval/point_index.h"
#include "eval/terrain_eval.h"
#include "eval/terrain_render.h"
#include "pipeline/terrain/traversability.h"
#include "sim/ground_truth.h"
#include "sim/scene.h"

namespace exo::cli {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

constexpr char kTerrainSummary[] =
    "Geometric accuracy of a map version's room terrain (paper Exp D): each room's elevation\n"
    "grid is meshed, --samples-per-m2 points are sampled on the mesh surface, and each sample's\n"
    "distance to the nearest point of the dataset's ground-truth scan (groundtruth/surfaces.ply,\n"
    "or with --scan-spacing one resampled from scene.json) is reported as mean, p90 and max,\n"
    "for all samples and for samples on near-horizontal (normal <= 30 deg from vertical) and\n"
    "near-vertical (> 60 deg) faces, per room and over all rooms. The simulator's scan has a\n"
    "point every 2 cm on up-facing and every 5 cm on other faces, which alone puts a sample on\n"
    "the true surface 0.8 cm / 1.9 cm from its nearest point on average. The map frame is aligned "
    "to the simulator's by yaw +\n"
    "translation fitted to the keyframes' positions. --region stairs keeps the scene's staircases\n"
    "(footprints + 0.5 m landings at both ends + 0.1 m sides). --submaps also evaluates every\n"
    "keyframe's submap alone, placed with its node's pose, its samples pooled ('single\n"
    "submaps'): the terrain before the room fusion of paper eq. 1.\n"
    "Exit codes: 0 ok, 1 a file, map or room could not be read or evaluated, 2 bad flags.";

Json StatsJson(const eval::DistanceStats& s) {
  return {{"count", s.count}, {"mean_m", s.mean_m}, {"p90_m", s.p90_m}, {"max_m", s.max_m}};
}

Json TerrainJson(const eval::TerrainEvalResult& r) {
  return {{"all", StatsJson(r.all)},
          {"horizontal", StatsJson(r.horizontal)},
          {"vertical", StatsJson(r.vertical)}};
}

std::string StatsText(const eval::DistanceStats& s) {
  return std::to_string(s.count) + " samples, mean " + FormatFixed(100 * s.mean_m, 2) +
         " cm, p90 " + FormatFixed(100 * s.p90_m, 2) + " cm, max " + FormatFixed(100 * s.max_m, 2) +
         " cm";
}

void PrintTerrain(const std::string& head, const eval::TerrainEvalResult& r, std::ostream& out) {
  out << head << "\n  all         " << StatsText(r.all) << "\n  horizontal  "
      << StatsText(r.horizontal) << "\n  vertical    " << StatsText(r.vertical) << "\n";
}

}  // namespace

int RunEvalTerrain(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  TerrainEvalFlags common;
  std::string error_map;
  bool submaps = false;
  double samples_per_m2 = 10000, error_max_m = 0.05, scan_spacing_m = 0;
  FlagSet flags("eval terrain", kTerrainSummary);
  AddTerrainEvalFlags(flags, &common);
  flags.AddDouble("samples-per-m2", &samples_per_m2, "mesh samples per square metre");
  flags.AddDouble("scan-spacing", &scan_spacing_m,
                  "0: the dataset's groundtruth/surfaces.ply; > 0: a scan resampled from "
                  "scene.json with this point spacing on every face [m]");
  flags.AddString("error-map", &error_map, "write a PNG of the per-cell mean error (top view)");
  flags.AddBool("submaps", &submaps, "also the single submaps' accuracy, before fusion");
  flags.AddDouble("error-max", &error_max_m,
                  "error at the top of the error map's colour scale [m]");
  Status parsed = flags.Parse(args);
  if (parsed.ok()) parsed = CheckTerrainEvalFlags(common);
  if (parsed.ok() && !(samples_per_m2 > 0 && std::isfinite(samples_per_m2))) {
    parsed = InvalidArgumentError("--samples-per-m2 must be > 0");
  }
  if (parsed.ok() && !(scan_spacing_m == 0 || (scan_spacing_m >= 0.002 && scan_spacing_m <= 0.2))) {
    parsed = InvalidArgumentError("--scan-spacing must be 0 or in [0.002, 0.2] m");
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
  StatusOr<TerrainEvalContext> context = LoadTerrainEvalContext(common, submaps);
  if (!context.ok()) return fail(context.status());
  const TerrainEvalContext& c = *context;

  const std::string cloud_path =
      (fs::path(common.dataset) / "groundtruth" / "surfaces.ply").string();
  StatusOr<std::vector<Eigen::Vector3f>> cloud =
      scan_spacing_m > 0
          ? sim::SampleSurfacePoints(sim::BuildGeometry(c.scene), scan_spacing_m, scan_spacing_m)
          : core::ReadPlyVertices(cloud_path);
  if (!cloud.ok()) {
    return fail(cloud.status().WithContext(
        "ground-truth scan (a dataset simulated with --no-point-cloud has none; --scan-spacing "
        "resamples one from scene.json)"));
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
  // The grid's heights outside the region set unknown.
  const auto in_region = [&](core::GridMap grid) {
    if (!c.region) return grid;
    core::GridMap::Layer& h = grid.layer(pipeline::terrain::kElevation);
    for (int i = 0; i < grid.size_x(); ++i) {
      for (int j = 0; j < grid.size_y(); ++j) {
        if (!c.region(T_gt_map.ApplyXy(grid.CellCenter({i, j})))) {
          h(i, j) = std::numeric_limits<float>::quiet_NaN();
        }
      }
    }
    return grid;
  };
  for (const RoomTerrain& room : c.rooms) {
    StatusOr<eval::TerrainEvalResult> r =
        eval::EvaluateTerrain(in_region(room.grid), pipeline::terrain::kElevation, index, options);
    if (!r.ok()) return fail(r.status().WithContext("room " + std::to_string(room.record.room_id)));
    pooled.Append(r->samples);
    if (r->error_grid) error_grids.push_back(std::move(*r->error_grid));
    r->samples = {};
    r->error_grid.reset();
    results.emplace_back(&room, std::move(*r));
  }
  // Before fusion: every submap alone, its samples pooled.
  std::optional<eval::TerrainEvalResult> single;
  if (submaps && c.placed_submaps.empty()) {
    return fail(FailedPreconditionError("--submaps: version " + std::to_string(c.version_id) +
                                        " of map '" + common.map + "' has no keyframe submaps"));
  }
  if (submaps) {
    eval::TerrainEvalOptions single_options = options;
    single_options.error_grid = false;
    eval::TerrainSamples samples;
    for (const core::GridMap& g : c.placed_submaps) {
      const core::GridMap cropped = in_region(g);
      if (cropped.CountKnown(pipeline::terrain::kElevation) == 0) continue;
      StatusOr<eval::TerrainEvalResult> r =
          eval::EvaluateTerrain(cropped, pipeline::terrain::kElevation, index, single_options);
      if (!r.ok()) return fail(r.status().WithContext("a single submap"));
      samples.Append(r->samples);
    }
    single = eval::SummariseSamples(std::move(samples));
  }
  const eval::TerrainEvalResult overall = eval::SummariseSamples(std::move(pooled));
  if (overall.all.count == 0) {
    return fail(FailedPreconditionError("no terrain of the " + std::to_string(c.rooms.size()) +
                                        " rooms lies in region '" + common.region + "'"));
  }

  if (!error_map.empty()) {
    const core::GridMap merged = MergeRoomGrids(error_grids, eval::kErrorLayer, RoomMerge::kMean);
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
    if (single) {
      j["single_submaps"] = TerrainJson(*single);
      j["single_submaps"]["submaps"] = c.placed_submaps.size();
    }
    out << j.dump(2) << "\n";
    return 0;
  }
  PrintAlignment(c, out);
  out << "ground-truth scan: " << index.size() << " points; " << samples_per_m2
      << " samples per m^2 of mesh; region " << common.region << "\n";
  for (const auto& [room, r] : results) {
    PrintTerrain("room " + std::to_string(room->record.room_id) + " (" + room->record.label +
                     ", floor " + std::to_string(room->record.floor) + ", " +
                     FormatFixed(r.mesh_area_m2, 2) + " m^2 of mesh):",
                 r, out);
  }
  PrintTerrain("all rooms:", overall, out);
  if (single) {
    PrintTerrain("single submaps (" + std::to_string(c.placed_submaps.size()) + ", before fusion):",
                 *single, out);
  }
  if (!error_map.empty()) out << "error map: " << error_map << "\n";
  return 0;
}

}  // namespace exo::cli
