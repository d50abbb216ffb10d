#include <iostream>
#include <nlohmann/json.hpp>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/mapper_flags.h"
#include "clients/cli/progress.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/odometry/odometry.h"
#include "pipeline/offline_mapper.h"
#include "storage/map_store.h"

namespace exo::cli {

int RunMapCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string dataset, db, map_name, poses = "odometry", frames;
  bool json = false, quiet = false;
  pipeline::OfflineMapperOptions options;

  FlagSet flags(
      "map",
      "Maps a recorded dataset (TUM RGB-D, EuRoC or the exosense sequence layout) into a\n"
      "map store: selects keyframes, stores their images, depth and poses as a new\n"
      "session and a new map version.");
  flags.AddString("dataset", &dataset, "dataset folder", true);
  flags.AddString("db", &db, "map store file (SQLite; created when missing)", true);
  flags.AddString("map", &map_name, "map (home) name; created when missing", true);
  flags.AddString("poses", &poses,
                  "pose source: odometry (the estimator, exosense odometry), groundtruth, or a "
                  "TUM trajectory file of body poses (e.g. OpenVINS output), interpolated to the "
                  "frames");
  MapperFlags mapper(&flags, &options);
  flags.AddString("frames", &frames, "map only frames A:B of the RGB-D stream (A: = to the end)");
  flags.AddBool("json", &json, "print the result as JSON");
  flags.AddBool("quiet", &quiet, "no progress on stderr");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense map: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (Status s = mapper.Resolve(dataset, poses == "groundtruth"); !s.ok()) {
    err << "exosense map: " << s.message() << "\n";
    return s.code() == StatusCode::kInvalidArgument ? 2 : 1;
  }
  if (poses != "groundtruth" && poses != "odometry") {
    StatusOr<core::Trajectory> external = core::ReadTumTrajectory(poses);
    if (!external.ok()) {
      err << "exosense map: --poses: " << external.status().message() << "\n";
      return 2;
    }
    if (external->empty()) {
      err << "exosense map: --poses: " << poses << " holds no poses\n";
      return 2;
    }
    options.poses = *std::move(external);
    options.pose_source = "external:" + poses;
  }
  if (Status s = ParseFrameRange(frames, &options.first_frame, &options.end_frame); !s.ok()) {
    err << "exosense map: " << s.message() << "\n";
    return 2;
  }
  if (!quiet) options.progress = ProgressPrinter(err, "mapping");

  StatusOr<pipeline::Sequence> sequence = mapper.OpenDataset(dataset);
  if (!sequence.ok()) {
    err << "exosense map: " << sequence.status().message() << "\n";
    return 1;
  }
  nlohmann::json odometry_report;
  if (poses == "odometry") {
    pipeline::OdometryOptions odometry;
    if (!quiet) odometry.progress = ProgressPrinter(err, "odometry");
    StatusOr<pipeline::OdometryResult> estimated = pipeline::RunOdometry(*sequence, odometry);
    if (!estimated.ok()) {
      err << "exosense map: odometry: " << estimated.status().message() << "\n";
      return 1;
    }
    options.poses = std::move(estimated->trajectory);
    options.pose_source = "odometry";
    if (estimated->stats.used_imu) mapper.UseGravityAlignedOdometry();
    odometry_report = {{"frames", estimated->stats.frames},
                       {"degraded_frames", estimated->stats.degraded_frames},
                       {"cameras", estimated->stats.cameras},
                       {"imu", estimated->stats.used_imu},
                       {"wall_s", estimated->stats.wall_s}};
  }
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(db);
  if (!store.ok()) {
    err << "exosense map: " << store.status().message() << "\n";
    return 1;
  }
  StatusOr<pipeline::OfflineMapResult> result =
      pipeline::MapSequence(*sequence, map_name, options, store->get());
  if (!result.ok()) {
    err << "exosense map: " << result.status().message() << "\n";
    return 1;
  }
  StatusOr<storage::MapSummary> summary = (*store)->FindMap(map_name);
  const int64_t map_id = summary.ok() ? summary->id : 0;
  if (json) {
    out << nlohmann::json{{"db", db},
                          {"map", map_name},
                          {"map_id", map_id},
                          {"session_id", result->session_id},
                          {"version_id", result->version_id},
                          {"pose_source", options.pose_source},
                          {"odometry", odometry_report},
                          {"frames", result->frames},
                          {"frames_without_pose", result->frames_without_pose},
                          {"keyframes", result->keyframe_frames.size()},
                          {"keyframe_frames", result->keyframe_frames},
                          {"rooms", result->rooms},
                          {"loops",
                           {{"candidates", result->loops.candidates},
                            {"accepted", result->loops.accepted},
                            {"rejected", result->loops.rejected},
                            {"inconsistent", result->loops.inconsistent},
                            {"unconfirmed", result->loops.unconfirmed},
                            {"relocalise_s", result->loops.relocalise_s},
                            {"optimise_s", result->loops.optimise_s}}},
                          {"terrain",
                           {{"depth_frames", result->terrain.frames},
                            {"depth_frames_without_pose", result->terrain.frames_without_pose},
                            {"measurements", result->terrain.measurements},
                            {"decode_s", result->terrain.decode_s},
                            {"integrate_s", result->terrain.integrate_s}}},
                          {"warnings", result->warnings}}
               .dump(2)
        << "\n";
  } else {
    for (const std::string& warning : result->warnings) err << "warning: " << warning << "\n";
    out << "mapped " << result->frames << " frames -> " << result->keyframe_frames.size()
        << " keyframes (" << result->rooms << " rooms) into map '" << map_name << "' (id " << map_id
        << "), session " << result->session_id << ", version " << result->version_id << " in " << db
        << "\n";
  }
  return 0;
}

}  // namespace exo::cli
