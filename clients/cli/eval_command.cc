// `exosense eval`: accuracy metrics against ground truth. `eval odometry` compares an estimated
// trajectory with the ground truth: ATE after alignment, RPE at travelled distances (the paper's
// "RPE at 1 m / 5 m") and optionally at time deltas, and a top-view plot. `eval terrain` and
// `eval traversability` (eval_terrain_command.cc) judge a stored map's terrain against a simulated
// dataset's ground truth.
#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <ostream>
#include <utility>

#include "clients/cli/commands.h"
#include "clients/cli/eval_terrain_command.h"
#include "clients/cli/flags.h"
#include "core/trajectory.h"
#include "eval/association.h"
#include "eval/ate.h"
#include "eval/rpe.h"
#include "eval/trajectory_plot.h"

namespace exo::cli {
namespace {

constexpr char kUsage[] =
    "usage: exosense eval <operation> [flags]\n\n"
    "  odometry  ATE and RPE of an estimated trajectory against ground truth (TUM files),\n"
    "            optionally with a top-view plot\n"
    "  terrain   geometric error of a stored map's room terrain against a simulated dataset's\n"
    "            ground-truth scan (mesh samples to nearest scan point), optional error map\n"
    "  traversability\n"
    "            precision, recall and F-score of the step-height and normals traversability\n"
    "            against the simulator's labels for the same stride and step height\n"
    "  rooms     fraction of a stored map's keyframes whose room has the true label and floor\n\n"
    "`exosense eval <operation> --help` lists its flags.\n";

constexpr char kOdometrySummary[] =
    "Compares an estimated trajectory with its ground truth, both TUM files\n"
    "('t tx ty tz qx qy qz qw' per line). Each estimated pose is paired with the ground-truth\n"
    "sample nearest in time, within --max-dt.\n"
    "  ATE  RMSE of the position differences after Umeyama alignment (SE3; Sim3 with --sim3)\n"
    "       (Sturm et al. 2012).\n"
    "  RPE  relative pose error E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) (Sturm et al. 2012) over pose\n"
    "       pairs --delta-m metres apart along the ground-truth path (the end pose nearest to\n"
    "       that distance, within 20%, as rpg_trajectory_evaluation) and, with --delta-s, pairs\n"
    "       that many seconds apart (as TUM's evaluate_rpe.py --fixed_delta). Translation RMSE,\n"
    "       mean, median, max [m] and % of the distance; rotation [deg]. With --sim3 the\n"
    "       estimate's relative motions are scaled by the Sim3 scale.\n"
    "Exit codes: 0 ok, 1 a file could not be read or evaluated, 2 bad flags.";

// "1,5" -> {1, 5}. Empty or "none" -> {}. Each entry must be a positive finite number.
StatusOr<std::vector<double>> ParseList(const std::string& flag, const std::string& text) {
  std::vector<double> values;
  if (text.empty() || text == "none") return values;
  size_t begin = 0;
  while (begin <= text.size()) {
    size_t end = text.find(',', begin);
    if (end == std::string::npos) end = text.size();
    const std::string item = text.substr(begin, end - begin);
    double value = 0;
    const auto [ptr, ec] = std::from_chars(item.data(), item.data() + item.size(), value);
    if (item.empty() || ec != std::errc() || ptr != item.data() + item.size() ||
        !std::isfinite(value) || !(value > 0)) {
      return InvalidArgumentError(
          "--" + flag + " expects positive numbers separated by commas, got '" + text + "'");
    }
    values.push_back(value);
    begin = end + 1;
  }
  return values;
}

std::string Shortest(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%g", value);
  return buffer;
}

nlohmann::json RpeJson(const eval::RpeResult& rpe) {
  const bool distance = rpe.mode == eval::RpeMode::kDistance;
  nlohmann::json translation{{"rmse_m", rpe.translation_m.rmse},
                             {"mean_m", rpe.translation_m.mean},
                             {"median_m", rpe.translation_m.median},
                             {"max_m", rpe.translation_m.max}};
  nlohmann::json rotation{{"rmse_deg", rpe.rotation_deg.rmse},
                          {"mean_deg", rpe.rotation_deg.mean},
                          {"median_deg", rpe.rotation_deg.median},
                          {"max_deg", rpe.rotation_deg.max}};
  nlohmann::json j{{"mode", distance ? "distance" : "time"},
                   {distance ? "delta_m" : "delta_s", rpe.delta},
                   {"pairs", rpe.pair_count()}};
  if (distance) {
    translation["rmse_percent"] = rpe.translation_rmse_percent;
    translation["mean_percent"] = rpe.translation_mean_percent;
    rotation["mean_deg_per_m"] = rpe.rotation_mean_deg_per_m;
  }
  j["translation"] = translation;
  j["rotation"] = rotation;
  return j;
}

void PrintRpe(const eval::RpeResult& rpe, std::ostream& out) {
  const bool distance = rpe.mode == eval::RpeMode::kDistance;
  const std::string head = "RPE at " + Shortest(rpe.delta) + (distance ? " m" : " s") + " (" +
                           std::to_string(rpe.pair_count()) + " pairs): ";
  out << head << "translation RMSE " << FormatFixed(rpe.translation_m.rmse, 4) << " m";
  if (distance) out << " (" << FormatFixed(rpe.translation_rmse_percent, 2) << " %)";
  out << ", mean " << FormatFixed(rpe.translation_m.mean, 4) << ", median "
      << FormatFixed(rpe.translation_m.median, 4) << ", max "
      << FormatFixed(rpe.translation_m.max, 4) << " m\n"
      << std::string(head.size(), ' ') << "rotation RMSE " << FormatFixed(rpe.rotation_deg.rmse, 3)
      << " deg, mean " << FormatFixed(rpe.rotation_deg.mean, 3) << ", median "
      << FormatFixed(rpe.rotation_deg.median, 3) << ", max " << FormatFixed(rpe.rotation_deg.max, 3)
      << " deg";
  if (distance) out << " (" << FormatFixed(rpe.rotation_mean_deg_per_m, 3) << " deg/m)";
  out << "\n";
}

Status WritePlot(const std::string& path, const core::Trajectory& gt, const core::Trajectory& est,
                 const eval::AteResult& ate, double max_dt, bool by_error,
                 const std::string& title) {
  eval::TrajectoryPlotInput input;
  for (const core::StampedPose& p : gt) input.groundtruth_m.push_back(p.T_world_body.translation());
  for (const core::StampedPose& p : est) {
    input.estimate_m.push_back(ate.T_gt_est * (ate.scale * p.T_world_body.translation()));
  }
  if (by_error) {
    input.estimate_error_m.assign(est.size(), std::numeric_limits<double>::quiet_NaN());
    for (const eval::AssociatedPose& a : eval::AssociateByTimestamp(gt, est, max_dt)) {
      input.estimate_error_m[a.est_index] =
          (input.estimate_m[a.est_index] - a.T_world_gt.translation()).norm();
    }
    input.error_label = "ATE [m]";
  }
  eval::TrajectoryPlotOptions options;
  options.title = title;
  return eval::WriteTrajectoryPlot(path, input, options);
}

int RunOdometry(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string gt_path, est_path, delta_m_text = "1,5", delta_s_text, plot_path;
  bool sim3 = false, json = false, plot_errors = false;
  double max_dt = 0.02;
  int stride = 1;
  FlagSet flags("eval odometry", kOdometrySummary);
  flags.AddString("gt", &gt_path, "ground-truth trajectory, TUM format", true);
  flags.AddString("est", &est_path, "estimated trajectory, TUM format", true);
  flags.AddString("delta-m", &delta_m_text,
                  "RPE distances [m], comma-separated; 'none' for no distance RPE");
  flags.AddString("delta-s", &delta_s_text, "RPE time deltas [s], comma-separated");
  flags.AddBool("sim3", &sim3, "align with scale (monocular estimates); RPE uses that scale");
  flags.AddDouble("max-dt", &max_dt, "association tolerance [s]");
  flags.AddInt("stride", &stride, "RPE: every stride-th associated pose starts a pair");
  flags.AddString("plot", &plot_path, "write a top-view PNG of ground truth and aligned estimate");
  flags.AddBool("plot-errors", &plot_errors, "colour the plotted estimate by its ATE error");
  flags.AddBool("json", &json, "print the result as JSON");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense eval odometry: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  StatusOr<std::vector<double>> distances = ParseList("delta-m", delta_m_text);
  StatusOr<std::vector<double>> deltas = ParseList("delta-s", delta_s_text);
  for (const Status& s : {distances.status(), deltas.status()}) {
    if (!s.ok()) {
      err << "exosense eval odometry: " << s.message() << "\n";
      return 2;
    }
  }
  if (!(max_dt >= 0) || stride < 1) {
    err << "exosense eval odometry: "
        << (stride < 1 ? "--stride must be >= 1" : "--max-dt must be >= 0") << "\n";
    return 2;
  }
  eval::RpeOptions rpe_options;
  rpe_options.max_time_difference_s = max_dt;
  rpe_options.start_stride = stride;
  if (plot_errors && plot_path.empty()) {
    err << "exosense eval odometry: --plot-errors needs --plot FILE\n";
    return 2;
  }

  std::vector<std::string> warnings;
  StatusOr<core::Trajectory> gt = core::ReadTumTrajectory(gt_path, &warnings);
  if (!gt.ok()) {
    err << "exosense eval odometry: --gt: " << gt.status().message() << "\n";
    return 1;
  }
  StatusOr<core::Trajectory> est = core::ReadTumTrajectory(est_path, &warnings);
  if (!est.ok()) {
    err << "exosense eval odometry: --est: " << est.status().message() << "\n";
    return 1;
  }
  for (const std::string& warning : warnings) {
    err << "exosense eval odometry: warning: " << warning << "\n";
  }
  const std::string context = "comparing '" + est_path + "' with '" + gt_path + "': ";

  eval::AteOptions ate_options;
  ate_options.max_time_difference_s = max_dt;
  ate_options.estimate_scale = sim3;
  StatusOr<eval::AteResult> ate = eval::ComputeAte(*gt, *est, ate_options);
  if (!ate.ok()) {
    err << "exosense eval odometry: " << context << ate.status().message() << "\n";
    return 1;
  }
  if (!sim3) ate->scale = 1.0;  // Exactly, not cbrt(det R) = 1 +- rounding.
  rpe_options.estimate_scale = ate->scale;

  std::vector<eval::RpeResult> rpes;
  for (const auto& [values, by_distance] :
       {std::pair{&*distances, true}, std::pair{&*deltas, false}}) {
    for (double delta : *values) {
      StatusOr<eval::RpeResult> rpe =
          by_distance ? eval::ComputeRpeAtDistance(*gt, *est, delta, rpe_options)
                      : eval::ComputeRpeAtTimeDelta(*gt, *est, delta, rpe_options);
      if (!rpe.ok()) {
        err << "exosense eval odometry: " << context << rpe.status().message();
        if (by_distance) err << " (choose shorter --delta-m)";
        err << "\n";
        return 1;
      }
      rpes.push_back(std::move(*rpe));
    }
  }

  if (!plot_path.empty()) {
    const std::string title = est_path + " vs " + gt_path + (sim3 ? " (Sim3)" : " (SE3)");
    if (Status s = WritePlot(plot_path, *gt, *est, *ate, max_dt, plot_errors, title); !s.ok()) {
      err << "exosense eval odometry: --plot: " << s.message() << "\n";
      return 1;
    }
  }

  const double gt_length_m = eval::PathLength(*gt);
  if (json) {
    nlohmann::json j{
        {"groundtruth", {{"file", gt_path}, {"poses", gt->size()}, {"path_length_m", gt_length_m}}},
        {"estimate", {{"file", est_path}, {"poses", est->size()}}},
        {"max_time_difference_s", max_dt},
        {"associated", ate->matched},
        {"alignment", sim3 ? "sim3" : "se3"},
        {"ate",
         {{"rmse_m", ate->rmse_m},
          {"mean_m", ate->mean_m},
          {"median_m", ate->median_m},
          {"max_m", ate->max_m},
          {"scale", ate->scale}}},
        {"rpe", nlohmann::json::array()}};
    for (const eval::RpeResult& rpe : rpes) j["rpe"].push_back(RpeJson(rpe));
    if (!plot_path.empty()) j["plot"] = plot_path;
    out << j.dump(2) << "\n";
    return 0;
  }
  out << "ground truth " << gt_path << ": " << gt->size() << " poses, "
      << FormatFixed(gt_length_m, 2) << " m; estimate " << est_path << ": " << est->size()
      << " poses; " << ate->matched << " associated within " << Shortest(max_dt) << " s\n";
  out << "ATE (" << (sim3 ? "Sim3, scale " + FormatFixed(ate->scale, 4) : std::string("SE3"))
      << " alignment): RMSE " << FormatFixed(ate->rmse_m, 4) << " m, mean "
      << FormatFixed(ate->mean_m, 4) << ", median " << FormatFixed(ate->median_m, 4) << ", max "
      << FormatFixed(ate->max_m, 4) << " m\n";
  for (const eval::RpeResult& rpe : rpes) PrintRpe(rpe, out);
  if (!plot_path.empty()) out << "plot: " << plot_path << "\n";
  return 0;
}

}  // namespace

int RunEvalCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    (args.empty() ? err : out) << kUsage;
    return args.empty() ? 2 : 0;
  }
  const std::vector<std::string> rest(args.begin() + 1, args.end());
  if (args[0] == "odometry") return RunOdometry(rest, out, err);
  if (args[0] == "terrain") return RunEvalTerrain(rest, out, err);
  if (args[0] == "traversability") return RunEvalTraversability(rest, out, err);
  if (args[0] == "rooms") return RunEvalRooms(rest, out, err);
  err << "exosense eval: unknown operation '" << args[0] << "'\n\n" << kUsage;
  return 2;
}

}  // namespace exo::cli
