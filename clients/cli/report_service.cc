// Exp F, the merge and the relocalisation service of `exosense report` (report.h): the prior
// map of Exp C used by a second walk, and 7-Scenes relocalised in process and over HTTP.
#include <cmath>
#include <filesystem>
#include <memory>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/report.h"
#include "clients/cli/store_access.h"
#include "core/trajectory.h"
#include "eval/trajectory_plot.h"
#include "server/map_server.h"
#include "server/merge_job.h"
#include "storage/map_store.h"

namespace exo::cli::report {
namespace {

namespace fs = std::filesystem;

std::vector<Eigen::Vector3d> Positions(const core::Trajectory& trajectory) {
  std::vector<Eigen::Vector3d> p;
  for (const core::StampedPose& pose : trajectory) p.push_back(pose.T_world_body.translation());
  return p;
}

}  // namespace

StatusOr<Section> Localisation(const Context& c) {
  EXO_ASSIGN_OR_RETURN(HomeMap home, EnsureHomeMap(c));
  Section s{"Exp F: localisation in a prior map (Fig. 11)"};
  const std::string fused = c.Work("f-fused.txt"), fixes = c.Work("f-fixes.txt");
  EXO_ASSIGN_OR_RETURN(
      Json j,
      c.Run("Exp F: localisation mode, session 1 against the map of session 0", &RunLocalizeCommand,
            {"--db", home.db, "--map", "home", "--version", std::to_string(home.version_id),
             "--dataset", home.second.dir, "--poses", "odometry", "--every", c.full() ? "1" : "3",
             "--out", fused, "--fixes", fixes, "--json", "--quiet"}));
  EXO_ASSIGN_OR_RETURN(core::Trajectory truth,
                       core::ReadTumTrajectory(home.second.dir + "/groundtruth.txt"));
  EXO_ASSIGN_OR_RETURN(core::Trajectory path, core::ReadTumTrajectory(fused));
  EXO_ASSIGN_OR_RETURN(core::Trajectory fix_poses, core::ReadTumTrajectory(fixes));
  eval::TrajectoryPlotInput plot{Positions(truth), Positions(path)};
  plot.estimate_label = "localisation mode (odometry + fixes)";
  plot.markers_m = Positions(fix_poses);
  plot.markers_label = "accepted fixes";
  eval::TrajectoryPlotOptions options;
  options.title = "Exp F: home-2floor session 1 in the map of session 0 (top view)";
  EXO_RETURN_IF_ERROR(eval::WriteTrajectoryPlot(c.Figure("f-localisation.png"), plot, options));

  s.numbers = {{"walked_m", j["walked_m"]},
               {"walked_mapped_m", j["walked_mapped_m"]},
               {"fixes_accepted", j["fixes_accepted"]},
               {"accepted_in_mapped", j["accepted_in_mapped"]},
               {"metres_per_accepted_fix_mapped", j["metres_per_accepted_fix_mapped"]},
               {"wrong_accepted_fixes", j["wrong_accepted_fixes"]},
               {"median_fix_error_m", j["median_fix_error_m"]},
               {"fused_rmse_m", j["fused_rmse_m"]},
               {"median_ms", j["median_ms"]}};
  const double walked = j["walked_m"].get<double>();
  const size_t accepted = j["fixes_accepted"].get<size_t>();
  s.markdown =
      "A second route through the home (`home-2floor` session 1, rig `" + home.second.rig +
      "`, the pipeline's own odometry) in localisation mode against the map of session 0 (" +
      std::to_string(home.keyframes) + " keyframes), every " + (c.full() ? "" : "3rd ") +
      "RGB-D frame queried; a fix is accepted when it agrees with the odometry.\n\n" +
      Table({"", "ours", "paper (E2)"},
            {{"path walked", Number(j["walked_m"], 1) + " m", "about 80 m"},
             {"accepted fixes", std::to_string(accepted), "about 60"},
             {"metres per fix", accepted > 0 ? FormatFixed(walked / accepted, 2) + " m" : "n/a",
              "about 0.8 m"},
             {"metres per fix where mapped (within 1 m of a map keyframe)",
              Number(j["metres_per_accepted_fix_mapped"], 2) + " m over " +
                  Number(j["walked_mapped_m"], 1) + " m",
              ""},
             {"wrong accepted fixes (> 25 cm or 5°)", Number(j["wrong_accepted_fixes"], 0),
              "not reported"},
             {"median error of accepted fixes", Number(j["median_fix_error_m"], 3) + " m", ""},
             {"fused trajectory RMSE", Number(j["fused_rmse_m"], 3) + " m", ""}}) +
      "![localisation](" + Context::FigureLink("f-localisation.png") + ")\n";
  return s;
}

StatusOr<Section> Merge(const Context& c) {
  EXO_ASSIGN_OR_RETURN(HomeMap home, EnsureHomeMap(c));
  Section s{"Beyond the paper: two sessions of the home merged"};
  EXO_ASSIGN_OR_RETURN(
      Json job,
      c.Run("merge: session 1 (its own odometry) into the map of session 0", &RunMergeCommand,
            {"--db", home.db, "--map", "home", "--base", std::to_string(home.version_id),
             "--dataset", home.second.dir, "--poses", "odometry", "--json", "--quiet"}));
  const Json& r = job["result"];
  const int64_t version = job["version_id"].get<int64_t>();
  const int64_t session = r["inputs"]["session_id"].get<int64_t>();
  // Session 1's keyframes in the merged version against the simulator's ground truth: the base
  // was mapped from ground truth, so the map frame is the simulator's.
  EXO_ASSIGN_OR_RETURN(StoreMap opened, OpenMapForReading(home.db, "home"));
  EXO_ASSIGN_OR_RETURN(core::Trajectory truth,
                       core::ReadTumTrajectory(home.second.dir + "/groundtruth.txt"));
  EXO_ASSIGN_OR_RETURN(
      server::SessionPositionPairs pairs,
      server::SessionPositionsAgainst(opened.store.get(), opened.map.id, version, session, truth));
  double sum2 = 0, max_error = 0;
  for (size_t k = 0; k < pairs.estimated.size(); ++k) {
    const double e = (pairs.estimated[k] - pairs.reference[k]).norm();
    sum2 += e * e;
    max_error = std::max(max_error, e);
  }
  const size_t n = pairs.estimated.size();
  if (n == 0) return InternalError("merge: no keyframe of session 1 has ground truth");
  const double ate = std::sqrt(sum2 / n);
  s.numbers = {{"version_id", version},
               {"incoming_keyframes", r["incoming_keyframes"]},
               {"relocalised", r["relocalised"]},
               {"consensus_fixes", r["consensus"]["fixes"]},
               {"kept", r["keyframes_kept"]},
               {"absorbed", r["keyframes_absorbed"]},
               {"rooms_matched", r["rooms_matched"]},
               {"rooms_added", r["rooms_added"]},
               {"ate_rmse_m", ate},
               {"ate_max_m", max_error},
               {"timing_s", r["timing_s"]}};
  double seconds = 0;
  for (const auto& [step, t] : r["timing_s"].items()) seconds += t.get<double>();
  s.markdown =
      "Session 1 mapped with its own odometry (so in its own frame) and merged into the version "
      "of Exp C (`exosense merge --dataset`): every incoming keyframe relocalised against the "
      "base, one rigid alignment agreed by the verified fixes, a joint pose graph with the base "
      "fixed, rooms matched and re-fused. The paper has no merge; the target is issue 9's.\n\n" +
      Table({"", "ours", "target"},
            {{"incoming keyframes relocalised",
              Number(r["relocalised"], 0) + " of " + Number(r["incoming_keyframes"], 0), ""},
             {"fixes agreeing on the alignment", Number(r["consensus"]["fixes"], 0), ">= 5"},
             {"keyframes kept / absorbed",
              Number(r["keyframes_kept"], 0) + " / " + Number(r["keyframes_absorbed"], 0), ""},
             {"rooms matched / added",
              Number(r["rooms_matched"], 0) + " / " + Number(r["rooms_added"], 0), ""},
             {"ATE of session 1's keyframes in the merged map",
              FormatFixed(100 * ate, 1) + " cm (max " + FormatFixed(100 * max_error, 1) + " cm)",
              "<= 3 cm"},
             {"merge time (relocalise, optimise, terrain)", FormatFixed(seconds, 1) + " s", ""}});
  return s;
}

StatusOr<Section> RelocalisationService(const Context& c) {
  Section s{"Beyond the paper: relocalisation latency, in process and over HTTP"};
  const std::string kitchen = (fs::path(c.data_dir()) / "7scenes-redkitchen").string();
  if (!fs::exists(fs::path(kitchen) / "groundtruth.txt")) {
    s.markdown = "Skipped: 7-Scenes RedKitchen is not in `" + c.data_dir() + "` (--data).\n";
    s.numbers["skipped"] = true;
    return s;
  }
  const std::string db = c.Work("kitchen.db");
  const std::vector<std::string> camera = {"--dataset", kitchen,        "--depth-factor",
                                           "1000",      "--intrinsics", "525,525,320,240"};
  std::vector<std::string> map_args = camera;
  map_args.insert(map_args.end(), {"--db", db, "--map", "kitchen", "--poses", "groundtruth",
                                   "--frames", "0:701", "--terrain", "off", "--json", "--quiet"});
  EXO_ASSIGN_OR_RETURN(Json mapped, c.Run("relocalisation: mapping 7-Scenes frames 0-700",
                                          &RunMapCommand, map_args));
  std::vector<std::string> query = camera;
  query.insert(query.end(), {"--map", "kitchen", "--frames", "900:1000", "--every",
                             c.full() ? "1" : "4", "--json", "--quiet"});
  std::vector<std::string> local = query;
  local.insert(local.end(), {"--db", db});
  EXO_ASSIGN_OR_RETURN(Json in_process, c.Run("relocalisation: frames 900-999, in process",
                                              &RunRelocalizeCommand, local));

  // The same queries through the device client against a real server on a free port.
  EXO_ASSIGN_OR_RETURN(std::string token_text,
                       c.RunText("relocalisation: a device token", &RunTokenCommand,
                                 {"create", "--db", db, "--kind", "device", "--map", "kitchen"}));
  // `token create` prints the token alone on its last line.
  while (!token_text.empty() && token_text.back() == '\n') token_text.pop_back();
  const std::string token = token_text.substr(token_text.rfind('\n') + 1);
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<storage::MapStore> store, storage::OpenSqliteMapStore(db));
  server::ServerOptions options;
  options.port = 0;
  server::MapServer server(store.get(), options);
  EXO_RETURN_IF_ERROR(server.Start());
  std::vector<std::vector<std::string>> rows;
  const auto row = [](const std::string& name, const Json& j) -> std::vector<std::string> {
    const Json& m = j["summary"];
    return {name, Number(m["localised"], 0) + " / " + Number(m["queried"], 0),
            Number(m["within_5cm_3deg"], 0), Number(m["wrong_over_25cm_5deg"], 0),
            Number(m["median_ms"], 1) + " ms"};
  };
  rows.push_back(row("in process (`exosense relocalize --db`)", in_process));
  s.numbers["in_process"] = in_process["summary"];
  for (const char* depth : {"1", "2"}) {
    std::vector<std::string> remote = query;
    remote.insert(remote.end(), {"--server", "http://127.0.0.1:" + std::to_string(server.port()),
                                 "--token", token, "--send-depth", depth});
    StatusOr<Json> over_http =
        c.Run(std::string("relocalisation: over HTTP, depth at 1/") + depth + " resolution",
              &RunRelocalizeCommand, remote);
    if (!over_http.ok()) {
      server.Stop();
      return over_http.status();
    }
    rows.push_back(row(std::string("over HTTP, depth at 1/") + depth + " resolution", *over_http));
    s.numbers[std::string("http_depth_1_") + depth] = (*over_http)["summary"];
  }
  server.Stop();
  s.markdown =
      "7-Scenes RedKitchen: frames 0-700 mapped at their ground-truth poses (" +
      Number(mapped["keyframes"], 0) + " keyframes), frames 900-999 " +
      (c.full() ? "" : "(every 4th) ") +
      "relocalised one at a time; the times are a query's wall time as the client sees it "
      "(over HTTP: JPEG and PNG encoding, the request and the answer included). The paper gives "
      "no latency. Latency under load (8 devices, a map of 1,000 keyframes, p50 <= 20 ms "
      "and p99 <= 60 ms) is measured by `build/bench/exo_server_load`; see BENCHMARKS.md.\n\n" +
      Table({"", "localised", "within 5 cm and 3°", "wrong (> 25 cm or 5°)", "median time"}, rows);
  return s;
}

}  // namespace exo::cli::report
