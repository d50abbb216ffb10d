// Accuracy of a merge (issue 9, bench/merge_targets.sh): the keyframes of one session in a map
// version -- kept ones at the version's poses, absorbed ones through their anchors -- against the
// simulator's ground truth at their timestamps.
//
//   exo_merge_eval --db F --map NAME --version V --session S --groundtruth DIR/groundtruth.txt
//                  [--frame-session B --frame-groundtruth DIR/groundtruth.txt]
//
// The map frame is the base session's: with --frame-session, map and ground-truth frames are
// related by the yaw + translation fitted to session B's keyframes (a base mapped from
// odometry); without it they are taken as one (a base mapped from ground truth). Prints JSON:
// ATE RMSE, median and max of the session's keyframes, kept and absorbed counts.
#include <algorithm>
#include <cmath>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/trajectory.h"
#include "eval/yaw_alignment.h"
#include "server/merge_job.h"
#include "storage/map_store.h"

namespace {

int Fail(const std::string& message) {
  std::cerr << "exo_merge_eval: " << message << "\n";
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  std::string db, map, groundtruth, frame_groundtruth;
  int64_t version = 0, session = 0, frame_session = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--db")
      db = value;
    else if (flag == "--map")
      map = value;
    else if (flag == "--version")
      version = std::stoll(value);
    else if (flag == "--session")
      session = std::stoll(value);
    else if (flag == "--groundtruth")
      groundtruth = value;
    else if (flag == "--frame-session")
      frame_session = std::stoll(value);
    else if (flag == "--frame-groundtruth")
      frame_groundtruth = value;
    else
      return Fail("unknown flag " + flag);
  }
  if (db.empty() || map.empty() || version <= 0 || session <= 0 || groundtruth.empty()) {
    return Fail("need --db --map --version --session --groundtruth");
  }
  exo::storage::SqliteMapStoreOptions options;
  options.read_only = true;
  auto store = exo::storage::OpenSqliteMapStore(db, options);
  if (!store.ok()) return Fail(store.status().message());
  auto summary = (*store)->FindMap(map);
  if (!summary.ok()) return Fail(summary.status().message());
  auto truth = exo::core::ReadTumTrajectory(groundtruth);
  if (!truth.ok()) return Fail(truth.status().message());
  auto pairs =
      exo::server::SessionPositionsAgainst(store->get(), summary->id, version, session, *truth);
  if (!pairs.ok()) return Fail(pairs.status().message());
  if (pairs->estimated.empty()) return Fail("no keyframe of the session matches ground truth");

  exo::eval::YawTransform T_gt_map;
  double frame_rmse = 0.0;
  if (frame_session > 0) {
    auto frame_truth = exo::core::ReadTumTrajectory(frame_groundtruth);
    if (!frame_truth.ok()) return Fail(frame_truth.status().message());
    auto frame = exo::server::SessionPositionsAgainst(store->get(), summary->id, version,
                                                      frame_session, *frame_truth);
    if (!frame.ok()) return Fail(frame.status().message());
    auto aligned = exo::eval::AlignYawTranslation(frame->estimated, frame->reference);
    if (!aligned.ok()) return Fail(aligned.status().message());
    T_gt_map = aligned->T_target_source;
    frame_rmse = aligned->rmse_m;
  }
  std::vector<double> errors;
  double sum2 = 0.0;
  for (size_t k = 0; k < pairs->estimated.size(); ++k) {
    const double e = (T_gt_map * pairs->estimated[k] - pairs->reference[k]).norm();
    errors.push_back(e);
    sum2 += e * e;
  }
  std::sort(errors.begin(), errors.end());
  nlohmann::json out{{"version", version},
                     {"session", session},
                     {"keyframes", errors.size()},
                     {"kept", pairs->kept},
                     {"absorbed", pairs->absorbed},
                     {"ate_rmse_m", std::sqrt(sum2 / errors.size())},
                     {"ate_median_m", errors[errors.size() / 2]},
                     {"ate_max_m", errors.back()},
                     {"frame_session", frame_session},
                     {"frame_alignment_rmse_m", frame_rmse}};
  std::cout << out.dump(2) << "\n";
  return 0;
}
