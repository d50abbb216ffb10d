// Exp A-E of `exosense report` (report.h): odometry on the simulator's rigs, the multi-floor map,
// terrain accuracy and traversability. The paper's numbers beside ours are from its Tables I-III
// and Sec. V-E.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/report.h"
#include "clients/cli/store_access.h"
#include "eval/line_plot.h"
#include "eval/room_map_plot.h"
#include "eval/terrain_render.h"
#include "pipeline/terrain/room_fusion.h"
#include "pipeline/terrain/traversability.h"
#include "storage/map_store.h"

namespace exo::cli::report {
namespace {

namespace fs = std::filesystem;

std::string Rpe(const Json& odometry, const char* key) {
  if (!odometry.contains(key)) return "n/a (path too short)";
  return Number(odometry[key]["translation_rmse_m"], 4) + " m / " +
         Number(odometry[key]["rotation_rmse_deg"], 2) + "°";
}

Json RpeNumbers(const Json& odometry) {
  Json j = Json::object();
  for (const char* key : {"rpe_1m", "rpe_5m", "ate_rmse_m", "realtime_factor", "cpu_percent_mean",
                          "degraded_frames", "keyframes"}) {
    if (odometry.contains(key)) j[key] = odometry[key];
  }
  return j;
}

StatusOr<Json> RunOdometry(const Context& c, const std::string& what, const std::string& dataset,
                           const std::string& out, std::vector<std::string> extra = {}) {
  std::vector<std::string> args = {"--dataset", dataset, "--out", out, "--json", "--quiet"};
  args.insert(args.end(), extra.begin(), extra.end());
  return c.Run(what, &RunOdometryCommand, args);
}

// Fig. 8: the submap of the keyframe half-way through the walk, placed in the map, and the room's
// fused terrain over the same cells, in one elevation colour range (d-before.png, d-after.png).
Status WriteFusionFigures(const Context& c, const StairsMap& stairs) {
  namespace terrain = pipeline::terrain;
  EXO_ASSIGN_OR_RETURN(StoreMap opened, OpenMapForReading(stairs.db, "lab"));
  storage::MapStore* store = opened.store.get();
  const storage::MapSummary& map = opened.map;
  EXO_ASSIGN_OR_RETURN(storage::VersionRecord version, store->GetVersion(map.id, std::nullopt));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map.id, version.id));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms,
                       store->ListRooms(map.id, version.id));
  std::vector<const storage::KeyframeRecord*> with_submap;
  for (const storage::KeyframeRecord& k : keyframes) {
    if (k.has_submap) with_submap.push_back(&k);
  }
  const auto room = std::find_if(rooms.begin(), rooms.end(), [](const storage::RoomRecord& r) {
    return r.terrain.has_value();
  });
  if (with_submap.empty() || room == rooms.end()) {
    return FailedPreconditionError("Exp D: the stairs map has no submap or no room terrain");
  }
  const storage::KeyframeRecord& k = *with_submap[with_submap.size() / 2];
  EXO_ASSIGN_OR_RETURN(core::GridMap submap, store->GetSubmap(map.id, k.id));
  const core::GridMap input =
      terrain::FusionInput(submap, terrain::RoomFusionOptions{}.max_variance_m2);
  EXO_ASSIGN_OR_RETURN(core::GridMap before, terrain::FuseSubmaps({{&input, k.T_world_body}}));
  EXO_ASSIGN_OR_RETURN(core::GridMap fused,
                       store->GetRoomTerrain(map.id, version.id, room->room_id));
  core::GridMap after(before.resolution_m(), before.size_x(), before.size_y(), before.origin_m());
  after.AddLayer(terrain::kElevation);
  std::vector<float> common;  // Heights known in both, for one colour range.
  for (int j = 0; j < after.size_y(); ++j) {
    for (int i = 0; i < after.size_x(); ++i) {
      const float z = fused.ValueAt(terrain::kElevation, after.CellCenter({i, j}));
      after.layer(terrain::kElevation)(i, j) = z;
      if (std::isfinite(z) && std::isfinite(before.layer(terrain::kElevation)(i, j))) {
        common.push_back(z);
      }
    }
  }
  eval::TerrainRenderOptions render;
  if (common.size() > 50) {  // 2nd to 98th percentile: the steps, not a stray wall top.
    std::sort(common.begin(), common.end());
    render.min_value = common[common.size() / 50];
    render.max_value = common[common.size() - 1 - common.size() / 50];
  }
  render.pixels_per_cell = std::clamp(600 / std::max({after.size_x(), after.size_y(), 1}), 1, 8);
  render.label = "elevation [m], before fusion";
  EXO_RETURN_IF_ERROR(
      eval::WriteGridPng(c.Figure("d-before.png"), before, terrain::kElevation, render));
  render.label = "elevation [m], after fusion";
  return eval::WriteGridPng(c.Figure("d-after.png"), after, terrain::kElevation, render);
}

}  // namespace

StatusOr<Section> CameraStudy(const Context& c) {
  const Walk walk = c.full() ? Walk{"home-2floor", 60} : Walk{"flat-small", 6};
  struct Rig {
    const char *name, *fov;
    int cameras;
    const char* paper;  // Table I: RPE translation / rotation RMSE.
  };
  static constexpr Rig kRigs[] = {{"narrow2", "64° x 90°", 2, "fail"},
                                  {"narrow3", "64° x 90°", 3, "0.61 m / 3.57°"},
                                  {"wide2", "92.4° x 126°", 2, "0.34 m / 2.38°"},
                                  {"wide3", "92.4° x 126°", 3, "0.11 m / 2.70°"}};
  Section s{"Exp A: camera configuration study (Table I)"};
  std::vector<std::vector<std::string>> rows;
  for (const Rig& rig : kRigs) {
    EXO_ASSIGN_OR_RETURN(SimRun sim, Simulate(c, walk, rig.name, 0, false));
    EXO_ASSIGN_OR_RETURN(Json odo,
                         RunOdometry(c, std::string("Exp A: odometry, rig ") + rig.name, sim.dir,
                                     c.Work(std::string("a-") + rig.name + ".txt")));
    rows.push_back({rig.name, rig.fov, std::to_string(rig.cameras), Rpe(odo, "rpe_1m"),
                    Rpe(odo, "rpe_5m"), Number(odo["ate_rmse_m"], 3) + " m", rig.paper});
    s.numbers[rig.name] = RpeNumbers(odo);
  }
  s.markdown = "`" + walk.scene + "`, " + FormatFixed(walk.seconds, 0) +
               " s walk (thigh-mounted gait), global-shutter cameras + IMU, the pipeline's own "
               "visual-inertial odometry. Paper: Table I (VILENS-MC on real walks).\n\n" +
               Table({"rig", "FoV (H x V)", "cameras", "RPE@1m ours", "RPE@5m ours", "ATE ours",
                      "paper RPE"},
                     rows);
  return s;
}

StatusOr<Section> Odometry(const Context& c) {
  const Walk walk = c.full() ? Walk{"home-2floor", 120} : Walk{"flat-small", 12};
  Section s{"Exp B: odometry accuracy and CPU use (Table II, Fig. 6)"};
  EXO_ASSIGN_OR_RETURN(SimRun sim, Simulate(c, walk, "default", 0, false));
  const std::string trajectory = c.Work("b-odometry.txt");
  EXO_ASSIGN_OR_RETURN(Json odo,
                       RunOdometry(c, "Exp B: odometry, default rig", sim.dir, trajectory));
  s.numbers["default_rig"] = RpeNumbers(odo);
  std::vector<std::vector<std::string>> rows = {
      {"ours, `" + walk.scene + "` " + FormatFixed(walk.seconds, 0) + " s, default rig",
       Rpe(odo, "rpe_1m"), Rpe(odo, "rpe_5m")},
      {"paper: ORB-SLAM (H2)", "0.08 m / 3.14°", "0.27 m / 3.62°"},
      {"paper: OpenVINS (H2)", "0.06 m / 3.45°", "0.20 m / 3.40°"},
      {"paper: VILENS-MC (H2)", "0.10 m / 3.62°", "0.26 m / 3.20°"}};

  // 7-Scenes, RGB-D only (every 2nd frame: 15 Hz), with the colour camera's 525 px.
  const std::string kitchen = (fs::path(c.data_dir()) / "7scenes-redkitchen").string();
  if (fs::exists(fs::path(kitchen) / "groundtruth.txt")) {
    EXO_ASSIGN_OR_RETURN(Json k, RunOdometry(c, "Exp B: odometry, 7-Scenes RedKitchen (RGB-D)",
                                             kitchen, c.Work("b-kitchen.txt"),
                                             {"--depth-factor", "1000", "--every", "2",
                                              "--intrinsics", "525,525,320,240"}));
    rows.insert(rows.begin() + 1,
                {"ours, 7-Scenes RedKitchen, RGB-D only", Rpe(k, "rpe_1m"), Rpe(k, "rpe_5m")});
    s.numbers["7scenes"] = RpeNumbers(k);
  }

  // Fig. 6: CPU over time (the odometry's own per-second CPU samples).
  eval::LineSeries cpu{"ours: odometry, % of one core", {}, {31, 119, 180}, false};
  for (const Json& sample : odo["cpu_percent"]) {
    cpu.points.emplace_back(sample[0].get<double>(), sample[1].get<double>());
  }
  eval::LinePlotOptions plot;
  plot.title = "Exp B: CPU use over time, " + walk.scene + ", default rig";
  plot.x_label = "time [s]";
  plot.y_label = "CPU [% of one core]";
  plot.y_min = 0.0;
  EXO_RETURN_IF_ERROR(eval::WriteLinePlot(c.Figure("b-cpu.png"), {cpu}, plot));

  // The external-odometry path: the same trajectory file, as OpenVINS would write it (TUM),
  // imported by the mapper instead of running the VIO.
  EXO_ASSIGN_OR_RETURN(
      Json imported,
      c.Run("Exp B: map with the trajectory imported as external odometry", &RunMapCommand,
            {"--dataset", sim.dir, "--db", c.Work("b-import.db"), "--map", "imported", "--poses",
             trajectory, "--terrain", "off", "--loop-closure", "off", "--json", "--quiet"}));
  s.numbers["import"] = {{"keyframes", imported["keyframes"]},
                         {"pose_source", imported["pose_source"]}};

  s.markdown =
      "RPE translation / rotation RMSE at 1 m and 5 m of travelled distance. Ours on simulated "
      "walks with the default rig (3 wide fisheye cameras at 20 Hz, D435i + D455 at 15 Hz, IMU "
      "at 200 Hz) and on 7-Scenes; the paper's on its sequence H2 (slow walk with a small "
      "staircase).\n\n" +
      Table({"method", "RPE@1m", "RPE@5m"}, rows) + "CPU: mean " +
      Number(odo["cpu_percent_mean"], 0) + "% of one core, " + Number(odo["realtime_factor"], 2) +
      "x real time end to end (the paper: OpenVINS under 10% on its computer, about half of "
      "VILENS-MC).\n\n![CPU over time](" +
      Context::FigureLink("b-cpu.png") +
      ")\n\n**External odometry import:** `exosense map --poses " +
      fs::path(trajectory).filename().string() +
      "` (a TUM file, the format OpenVINS writes) "
      "built a map of " +
      Number(imported["keyframes"], 0) + " keyframes from it without running the odometry.\n";
  return s;
}

StatusOr<Section> MultiFloorMap(const Context& c) {
  EXO_ASSIGN_OR_RETURN(HomeMap home, EnsureHomeMap(c));
  Section s{"Exp C: multi-floor map coloured by room type (Fig. 7)"};
  EXO_ASSIGN_OR_RETURN(
      Json rooms_eval,
      c.Run("Exp C: room labels against the simulator's", &RunEvalCommand,
            {"rooms", "--db", home.db, "--map", "home", "--version",
             std::to_string(home.version_id), "--dataset", home.base.dir, "--json"}));
  EXO_ASSIGN_OR_RETURN(StoreMap opened, OpenMapForReading(home.db, "home"));
  EXO_ASSIGN_OR_RETURN(std::vector<storage::RoomRecord> rooms,
                       opened.store->ListRooms(opened.map.id, home.version_id));
  std::vector<core::GridMap> grids;
  grids.reserve(rooms.size());  // No reallocation: the entries point into it.
  std::vector<eval::RoomMapEntry> entries;
  std::set<int> floors;
  for (const storage::RoomRecord& room : rooms) {
    floors.insert(room.floor);
    if (!room.terrain) continue;
    EXO_ASSIGN_OR_RETURN(grids.emplace_back(), opened.store->GetRoomTerrain(
                                                   opened.map.id, home.version_id, room.room_id));
    entries.push_back({&grids.back(), pipeline::terrain::kElevation, room.label, room.floor});
  }
  eval::RoomMapPlotOptions plot;
  plot.title = "Exp C: home-2floor, each room's fused terrain coloured by its type";
  EXO_RETURN_IF_ERROR(eval::WriteRoomMapPlot(c.Figure("c-rooms.png"), entries, plot));
  s.numbers = {{"keyframes", home.keyframes},
               {"rooms", rooms.size()},
               {"rooms_with_terrain", entries.size()},
               {"floors", floors.size()},
               {"path_m", home.base.path_m},
               {"room_label_correct", rooms_eval["correct"]},
               {"floor_correct", rooms_eval["floor_correct"]}};
  s.markdown = "`home-2floor` (two floors joined by a staircase), " +
               FormatFixed(home.base.walk.seconds, 0) + " s walk of " +
               FormatFixed(home.base.path_m, 1) + " m, rig `" + home.base.rig +
               "`, poses: ground truth. " + std::to_string(home.keyframes) + " keyframes in " +
               std::to_string(rooms.size()) + " rooms on " + std::to_string(floors.size()) +
               " floors; keyframes in the right room " + Number(rooms_eval["correct"], 1, 100) +
               "%, on the right floor " + Number(rooms_eval["floor_correct"], 1, 100) +
               "% (room labels: the simulator's, as `exosense map --rooms auto`). The paper "
               "shows this figure for its sequence H4 without a number.\n\n![rooms by type](" +
               Context::FigureLink("c-rooms.png") + ")\n";
  return s;
}

StatusOr<Section> TerrainAccuracy(const Context& c) {
  EXO_ASSIGN_OR_RETURN(StairsMap stairs, EnsureStairsMap(c));
  EXO_RETURN_IF_ERROR(WriteFusionFigures(c, stairs));
  Section s{"Exp D: terrain reconstruction error (Table III, Fig. 8-9)"};
  EXO_ASSIGN_OR_RETURN(Json t, c.Run("Exp D: terrain against the scene's mesh", &RunEvalCommand,
                                     {"terrain", "--dataset", stairs.sim.dir, "--db", stairs.db,
                                      "--map", "lab", "--region", "stairs", "--submaps",
                                      "--error-map", c.Figure("d-error.png"), "--json"}));
  const auto row = [](const std::string& name, const Json& stats) -> std::vector<std::string> {
    return {name, "2", Number(stats["mean_m"], 2, 100), Number(stats["max_m"], 2, 100),
            Number(stats["p90_m"], 2, 100)};
  };
  const Json& after = t["overall"]["all"];
  std::vector<std::vector<std::string>> rows = {
      row("ours, rooms fused (median of submaps)", after)};
  if (t.contains("single_submaps")) {
    rows.push_back(row("ours, single submaps (before fusion)", t["single_submaps"]["all"]));
    s.numbers["before_fusion"] = t["single_submaps"]["all"];
  }
  rows.push_back({"paper: Exo (E1)", "2", "0.80", "6.64", "1.85"});
  rows.push_back({"paper: Human (H4)", "2", "1.36", "8.45", "2.84"});
  s.numbers["after_fusion"] = after;
  s.numbers["horizontal"] = t["overall"]["horizontal"];
  s.markdown = "`lab-stairs` " + FormatFixed(stairs.sim.walk.seconds, 0) + " s, rig `" +
               stairs.sim.rig + "`, poses: " + stairs.poses +
               "; the staircases and landings cropped, the terrain meshed and sampled at 10,000 "
               "points/m², each sample's distance to the scene's exact surface (the paper: to a "
               "laser scan).\n\n" +
               Table({"terrain", "res. [cm]", "mean [cm]", "max [cm]", "90% [cm]"}, rows) +
               "On horizontal faces alone (treads, landings; the paper's Fig. 9 says to ignore "
               "the near-vertical ones): mean " +
               Number(t["overall"]["horizontal"]["mean_m"], 2, 100) + " cm, 90% " +
               Number(t["overall"]["horizontal"]["p90_m"], 2, 100) +
               " cm.\n\nFig. 8: the submap of the keyframe half-way through the walk (left, before "
               "fusion) and the room's fused terrain, the median of all submaps, over the same "
               "cells (right):\n\n![before fusion](" +
               Context::FigureLink("d-before.png") + ") ![after fusion](" +
               Context::FigureLink("d-after.png") +
               ")\n\nFig. 9: mean error per cell (top view):\n\n![error map](" +
               Context::FigureLink("d-error.png") + ")\n";
  return s;
}

StatusOr<Section> Traversability(const Context& c) {
  EXO_ASSIGN_OR_RETURN(StairsMap stairs, EnsureStairsMap(c));
  Section s{"Exp E: traversability, step height against normals (Fig. 10)"};
  EXO_ASSIGN_OR_RETURN(
      Json t, c.Run("Exp E: traversability against the scene's labels", &RunEvalCommand,
                    {"traversability", "--dataset", stairs.sim.dir, "--db", stairs.db, "--map",
                     "lab", "--region", "stairs", "--stride", "0.2", "--step", "0.2",
                     "--outcome-map", c.Figure("e-outcome.png"), "--json"}));
  struct Curve {
    const char* method;
    const char* label;
    bool dashed;
  };
  std::vector<eval::LineSeries> series;
  std::vector<std::vector<std::string>> rows;
  for (const Curve& curve :
       {Curve{"step", "step height (ours)", false}, Curve{"normals", "normals (baseline)", true}}) {
    const Json& thresholds = t["methods"][curve.method]["thresholds"];
    const std::string name = curve.method;
    eval::LineSeries f{name + " F", {}, {31, 119, 180}, curve.dashed};
    eval::LineSeries p{name + " precision", {}, {44, 160, 44}, curve.dashed};
    eval::LineSeries r{name + " recall", {}, {255, 127, 14}, curve.dashed};
    double best_f = 0, best_threshold = 0, f_at_half = 0;
    for (const Json& at : thresholds) {
      const double threshold = at["threshold"].get<double>();
      f.points.emplace_back(threshold, at["f_score"].get<double>());
      p.points.emplace_back(threshold, at["precision"].get<double>());
      r.points.emplace_back(threshold, at["recall"].get<double>());
      if (at["f_score"].get<double>() > best_f) {
        best_f = at["f_score"].get<double>();
        best_threshold = threshold;
      }
      if (std::abs(threshold - 0.5) < 1e-6) f_at_half = at["f_score"].get<double>();
    }
    series.push_back(std::move(f));
    series.push_back(std::move(p));
    series.push_back(std::move(r));
    rows.push_back({curve.label, FormatFixed(f_at_half, 3),
                    FormatFixed(best_f, 3) + " at " + FormatFixed(best_threshold, 1),
                    curve.dashed ? "below 0.87 at every threshold" : "0.93 at 0.5, above 0.9"});
    s.numbers[curve.method] = {{"f_at_0_5", f_at_half},
                               {"best_f", best_f},
                               {"best_threshold", best_threshold},
                               {"coverage", t["methods"][curve.method]["coverage"]}};
  }
  eval::LinePlotOptions plot;
  plot.title = "Exp E: lab-stairs, s* = h* = 0.2 m; solid: step height (ours), dashed: normals";
  plot.x_label = "traversability threshold";
  plot.y_label = "score";
  plot.y_min = 0.0;
  plot.y_max = 1.0;
  EXO_RETURN_IF_ERROR(eval::WriteLinePlot(c.Figure("e-prf.png"), series, plot));
  s.markdown =
      "`lab-stairs`, the map of Exp D; a patient's stride s* = 0.2 m and step height "
      "h* = 0.2 m (the paper's setting); cells of the staircases and landings scored "
      "against the simulator's exact traversable labels (the paper: hand labels).\n\n" +
      Table({"method", "F at 0.5", "best F", "paper"}, rows) + "![P/R/F curves](" +
      Context::FigureLink("e-prf.png") +
      ")\n\nOutcome of the step method at 0.5 (blue "
      "right, orange called traversable but is not, light blue traversable but "
      "missed, red right):\n\n![outcome map](" +
      Context::FigureLink("e-outcome.png") + ")\n";
  return s;
}

}  // namespace exo::cli::report
