// `exosense eval traversability`: the step-height and normals traversability of a stored map
// version's room terrain against the simulator's labels for the same patient (paper Exp E; frames
// and regions: eval_terrain_context.h).
#include <algorithm>
#include <map>
#include <nlohmann/json.hpp>
#include <ostream>
#include <utility>

#include "clients/cli/eval_terrain_command.h"
#include "clients/cli/eval_terrain_context.h"
#include "clients/cli/flags.h"
#include "core/grid_map.h"
#include "eval/terrain_eval.h"
#include "eval/terrain_render.h"
#include "pipeline/terrain/reachability.h"
#include "pipeline/terrain/traversability.h"
#include "sim/ground_truth.h"
#include "sim/scene.h"

namespace exo::cli {
namespace {

using Json = nlohmann::json;

constexpr char kTraversabilitySummary[] =
    "Traversability classification of a map version's room terrain (paper Exp E): the\n"
    "step-height method (eq. 2, stride --stride, step height --step) scored as the probability\n"
    "that the largest step is within h*, with islands unreachable from the walked keyframes\n"
    "removed ('step', ours), and as the paper's eq. 3 margin\n"
    "('step_margin'), and the surface-normals baseline ('normals'), are computed on each room's "
    "elevation grid and compared with ground-truth labels\n"
    "recomputed from the dataset's scene.json for the same patient (step height h* = --step, edge\n"
    "radius = --stride): a cell is predicted traversable iff t > threshold, for thresholds\n"
    "0.1 .. 0.9; traversable is the positive class. Reports precision, recall, F-score and counts\n"
    "per threshold and method, and coverage (fraction of the ground-truth surface cells of the\n"
    "evaluated floors in the region with a known prediction). --outcome-map writes a top-view PNG\n"
    "of the step-height method's per-cell outcome (true/false positive/negative) at\n"
    "--outcome-threshold.\n"
    "Exit codes: 0 ok, 1 a file, map or room could not be read or evaluated, 2 bad flags.";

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
  out << head << " " << r.evaluated_cells << " cells, coverage " << FormatFixed(100 * r.coverage, 1)
      << " %\n  threshold  precision  recall  F-score\n";
  for (const eval::ClassificationAtThreshold& t : r.thresholds) {
    out << "  " << FormatFixed(t.threshold, 1) << "        " << FormatFixed(t.precision, 3)
        << "      " << FormatFixed(t.recall, 3) << "   " << FormatFixed(t.f_score, 3) << "\n";
  }
}

}  // namespace

int RunEvalTraversability(const std::vector<std::string>& args, std::ostream& out,
                          std::ostream& err) {
  TerrainEvalFlags common;
  pipeline::terrain::StepTraversabilityOptions step;
  double gt_resolution_m = 0.01;
  std::string outcome_map;
  double outcome_threshold = 0.5;
  FlagSet flags("eval traversability", kTraversabilitySummary);
  AddTerrainEvalFlags(flags, &common);
  flags.AddDouble("stride", &step.stride_m, "s*: stride, neighbourhood radius [m]");
  flags.AddDouble("step", &step.step_height_m, "h*: step height the patient can take [m]");
  flags.AddDouble("gt-resolution", &gt_resolution_m, "ground-truth label grid resolution [m]");
  flags.AddString("outcome-map", &outcome_map,
                  "write a PNG of the step method's per-cell outcome (top view)");
  flags.AddDouble("outcome-threshold", &outcome_threshold, "threshold of --outcome-map, [0, 1)");
  Status parsed = flags.Parse(args);
  if (parsed.ok()) parsed = CheckTerrainEvalFlags(common);
  if (parsed.ok()) parsed = step.Validate();
  if (parsed.ok() && !(gt_resolution_m >= 0.002 && gt_resolution_m <= 0.2)) {
    parsed = InvalidArgumentError("--gt-resolution must be in [0.002, 0.2] m");
  }
  if (parsed.ok() && !(outcome_threshold >= 0 && outcome_threshold < 1)) {
    parsed = InvalidArgumentError("--outcome-threshold must be in [0, 1)");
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
  StatusOr<TerrainEvalContext> context = LoadTerrainEvalContext(common);
  if (!context.ok()) return fail(context.status());
  const TerrainEvalContext& c = *context;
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
  // [0]: ours (step height, probability score); [1]: the paper's eq. 3 on the same h_max.
  std::vector<Method> methods(3);
  methods[0].name = "step";
  methods[1].name = "step_margin";
  methods[2].name = "normals";
  pipeline::terrain::StepTraversabilityOptions margin = step;
  step.score = pipeline::terrain::StepScore::kProbability;
  margin.score = pipeline::terrain::StepScore::kMargin;
  for (const RoomTerrain& room : c.rooms) {
    // Ours also drops steppable islands nobody can get onto (table tops).
    StatusOr<core::GridMap> by_step =
        pipeline::terrain::ReachableStepTraversability(room.grid, c.walked, step);
    StatusOr<core::GridMap> by_margin = pipeline::terrain::StepTraversability(room.grid, margin);
    StatusOr<core::GridMap> by_normals = pipeline::terrain::NormalsTraversability(room.grid);
    for (const Status& s : {by_step.status(), by_margin.status(), by_normals.status()}) {
      if (!s.ok()) return fail(s.WithContext("room " + std::to_string(room.record.room_id)));
    }
    methods[0].predictions.push_back(std::move(*by_step));
    methods[1].predictions.push_back(std::move(*by_margin));
    methods[2].predictions.push_back(std::move(*by_normals));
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

  if (!outcome_map.empty()) {
    std::vector<core::GridMap> outcomes;
    for (size_t r = 0; r < c.rooms.size(); ++r) {
      StatusOr<core::GridMap> o = eval::TraversabilityOutcomeMap(
          methods[0].predictions[r], pipeline::terrain::kTraversability,
          labels.at(c.rooms[r].record.floor), sim::kTraversableLayer, T_gt_map, outcome_threshold,
          c.region);
      if (!o.ok()) return fail(o.status());
      outcomes.push_back(std::move(*o));
    }
    const core::GridMap merged = MergeRoomGrids(outcomes, eval::kOutcomeLayer, RoomMerge::kFirst);
    eval::TerrainRenderOptions render;
    render.colouring = eval::TerrainColouring::kOutcome;
    render.pixels_per_cell =
        std::clamp(1200 / std::max({merged.size_x(), merged.size_y(), 1}), 1, 8);
    render.label = "step method at t > " + FormatFixed(outcome_threshold, 2);
    if (Status s = eval::WriteGridPng(outcome_map, merged, eval::kOutcomeLayer, render); !s.ok()) {
      return fail(s.WithContext("--outcome-map"));
    }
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
           {"outcome_map", outcome_map.empty() ? Json() : Json(outcome_map)},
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
  out << "patient: stride s* " << FormatFixed(step.stride_m, 3) << " m, step height h* "
      << FormatFixed(step.step_height_m, 3) << " m; region " << common.region << "\n";
  for (const Method& method : methods) {
    PrintClassification(std::string(method.name) + " method, all rooms:", method.overall, out);
  }
  return 0;
}

}  // namespace exo::cli
