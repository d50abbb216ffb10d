// `exosense odometry`: runs the visual-inertial odometry over a recorded sequence and writes the
// estimated trajectory (TUM format), with timing and, when the dataset has ground truth, its ATE
// and RPE.

#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/progress.h"
#include "core/trajectory.h"
#include "eval/ate.h"
#include "eval/rpe.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/odometry/odometry.h"

namespace exo::cli {
namespace {

std::vector<std::string> SplitComma(const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream in(text);
  std::string part;
  while (std::getline(in, part, ',')) {
    if (!part.empty()) parts.push_back(part);
  }
  return parts;
}

// Degraded frames by reason, without the reason's numbers ("few features (3 tracked)" ->
// "few features").
std::map<std::string, int> DegradedReasons(const std::vector<pipeline::EstimatorState>& states) {
  std::map<std::string, int> degraded_reasons;
  for (const pipeline::EstimatorState& state : states) {
    if (!state.degraded) continue;
    std::stringstream reasons(state.degraded_reason);
    std::string reason;
    while (std::getline(reasons, reason, ';')) {
      const size_t start = reason.find_first_not_of(' ');
      if (start == std::string::npos) continue;
      ++degraded_reasons[reason.substr(start, reason.find(" (", start) - start)];
    }
  }
  return degraded_reasons;
}

// The --json summary: counts, timing, and with ground truth the ATE and RPE at 1 and 5 m.
nlohmann::json OdometryReport(const std::string& dataset, const std::string& output,
                              const pipeline::Sequence& sequence,
                              const pipeline::OdometryResult& result) {
  const pipeline::OdometryStats& stats = result.stats;
  nlohmann::json report{
      {"dataset", dataset},
      {"out", output},
      {"frames", stats.frames},
      {"degraded_frames", stats.degraded_frames},
      {"degraded_reasons", DegradedReasons(result.states)},
      {"cameras", stats.cameras},
      {"imu", stats.used_imu},
      {"sequence_s", stats.sequence_s},
      {"wall_s", stats.wall_s},
      {"cpu_s", stats.cpu_s},
      {"keyframes", stats.keyframes},
      {"grouping", stats.grouping},
      {"load_wait_s", stats.load_wait_s},
      {"track_s", stats.track_s},
      {"estimate_s", stats.estimate_s},
      {"realtime_factor", stats.wall_s > 0 ? stats.sequence_s / stats.wall_s : 0.0},
      // Without reading the dataset: what a live camera delivering decoded images costs.
      {"processing_realtime_factor", stats.track_s + stats.estimate_s > 0
                                         ? stats.sequence_s / (stats.track_s + stats.estimate_s)
                                         : 0.0},
      {"cpu_percent_mean", stats.sequence_s > 0 ? 100.0 * stats.cpu_s / stats.sequence_s : 0.0},
      // Per second of data: [time since the first frame s, CPU % of one core].
      {"cpu_percent", stats.cpu_percent}};
  if (!sequence.groundtruth.empty()) {
    if (auto ate = eval::ComputeAte(sequence.groundtruth, result.trajectory); ate.ok()) {
      report["ate_rmse_m"] = ate->rmse_m;
    }
    for (double d : {1.0, 5.0}) {
      auto rpe = eval::ComputeRpeAtDistance(sequence.groundtruth, result.trajectory, d);
      if (!rpe.ok()) continue;
      const std::string key = "rpe_" + std::to_string(static_cast<int>(d)) + "m";
      report[key] = {{"translation_rmse_m", rpe->translation_m.rmse},
                     {"rotation_rmse_deg", rpe->rotation_deg.rmse},
                     {"pairs", rpe->pair_count()}};
    }
  }
  return report;
}

// The text summary (without --json).
void PrintOdometrySummary(const std::string& output, const pipeline::OdometryStats& stats,
                          const nlohmann::json& report, std::ostream& out) {
  out << std::fixed << std::setprecision(3) << "wrote " << output << ": " << stats.frames
      << " poses, " << stats.degraded_frames << " degraded, " << stats.sequence_s
      << " s of data in " << stats.wall_s << " s (" << report["realtime_factor"].get<double>()
      << "x real time)\n";
  if (report.contains("ate_rmse_m")) {
    out << "ATE RMSE " << report["ate_rmse_m"].get<double>() << " m\n";
  }
  for (const char* key : {"rpe_1m", "rpe_5m"}) {
    if (!report.contains(key)) continue;
    out << key << ": translation " << report[key]["translation_rmse_m"].get<double>()
        << " m, rotation " << report[key]["rotation_rmse_deg"].get<double>() << " deg\n";
  }
}
}  // namespace

int RunOdometryCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string dataset, output, cameras, frame;
  double depth_factor = 5000.0;
  std::string intrinsics_flag;
  int max_features = 150;
  int every = 1;
  pipeline::WindowEstimatorOptions estimator;
  // Both configurations' thresholds when given (WindowEstimatorOptions has one pair each).
  double keyframe_distance_m = std::numeric_limits<double>::quiet_NaN();
  double keyframe_angle_deg = std::numeric_limits<double>::quiet_NaN();
  bool no_imu = false, no_depth = false, json = false, quiet = false;
  std::string grouping = "trigger";
  FlagSet flags(
      "odometry",
      "Estimates the trajectory of a recorded sequence (TUM RGB-D, EuRoC or the exosense\n"
      "layout) with the visual-inertial odometry and writes it in TUM format.");
  flags.AddString("dataset", &dataset, "dataset folder", true);
  flags.AddString("out", &output, "trajectory file to write (TUM: t tx ty tz qx qy qz qw)", true);
  flags.AddString("cameras", &cameras, "comma-separated camera streams to use (default: all)");
  flags.AddString("frame", &frame, "write this sensor's poses instead of the body's");
  flags.AddString("intrinsics", &intrinsics_flag,
                  "TUM layout: colour intrinsics fx,fy,cx,cy[,width,height] instead of the "
                  "folder's camera-intrinsics.txt (7-Scenes: that file holds the depth camera's "
                  "585; its colour camera is nearer 525)");
  flags.AddDouble("depth-factor", &depth_factor,
                  "TUM layout: depth units per metre (5000 TUM, 1000 7-Scenes)");
  flags.AddInt("max-features", &max_features, "features tracked per camera");
  flags.AddInt("every", &every, "use every n-th frame of each camera (2: 30 Hz data as 15 Hz)");
  flags.AddDouble("keyframe-distance", &keyframe_distance_m,
                  "window keyframe after moving this far [m]",
                  FormatDouble(estimator.keyframe_distance_m) + " with the IMU, " +
                      FormatDouble(estimator.keyframe_distance_no_imu_m) + " without");
  flags.AddDouble("keyframe-angle", &keyframe_angle_deg, "... or turning this much [deg]",
                  FormatDouble(std::round(estimator.keyframe_angle_rad * 180.0 / M_PI)) +
                      " with the IMU, " +
                      FormatDouble(std::round(estimator.keyframe_angle_no_imu_rad * 180.0 / M_PI)) +
                      " without");
  flags.AddDouble("keyframe-interval", &estimator.keyframe_interval_s, "... or this long [s]");
  flags.AddInt("window", &estimator.window_keyframes, "keyframes in the sliding window");
  flags.AddInt("iterations", &estimator.max_iterations, "solver iterations per window solve");
  flags.AddString("grouping", &grouping,
                  "trigger: one state per frame of the fastest camera, other cameras' images "
                  "attached to the next one by the IMU (needs the IMU); timestamp: one state per "
                  "distinct image time");
  flags.AddBool("no-imu", &no_imu, "ignore the IMU");
  flags.AddBool("no-depth", &no_depth, "ignore the depth of RGB-D streams");
  flags.AddBool("json", &json, "print the result as JSON");
  flags.AddBool("quiet", &quiet, "no progress on stderr");
  if (Status s = flags.Parse(args); !s.ok()) {
    err << "exosense odometry: " << s.message() << "\n";
    return 2;
  }
  if (flags.help_requested()) {
    out << flags.Usage();
    return 0;
  }
  if (grouping != "trigger" && grouping != "timestamp") {
    err << "exosense odometry: --grouping must be trigger or timestamp, not '" << grouping << "'\n";
    return 2;
  }
  if (!(depth_factor > 0.0) || max_features < 8 || every < 1) {
    err << "exosense odometry: --depth-factor must be > 0, --max-features >= 8, --every >= 1\n";
    return 2;
  }
  if (!std::isnan(keyframe_distance_m)) {
    estimator.keyframe_distance_m = estimator.keyframe_distance_no_imu_m = keyframe_distance_m;
  }
  if (!std::isnan(keyframe_angle_deg)) {
    estimator.keyframe_angle_rad = estimator.keyframe_angle_no_imu_rad =
        keyframe_angle_deg * M_PI / 180.0;
  }
  if (!(estimator.keyframe_distance_m > 0.0) || !(estimator.keyframe_angle_rad > 0.0) ||
      !(estimator.keyframe_interval_s > 0.0) || estimator.window_keyframes < 2 ||
      estimator.window_keyframes > 64 || estimator.max_iterations < 1 ||
      estimator.max_iterations > 100) {
    err << "exosense odometry: --keyframe-distance, --keyframe-angle and --keyframe-interval must "
           "be > 0, --window in 2..64, --iterations in 1..100\n";
    return 2;
  }
  pipeline::SequenceOptions sequence_options;
  sequence_options.tum_depth_scale_m = 1.0 / depth_factor;
  if (!intrinsics_flag.empty()) {
    StatusOr<core::CameraIntrinsics> intrinsics = ParseIntrinsics(intrinsics_flag);
    if (!intrinsics.ok()) {
      err << "exosense odometry: " << intrinsics.status().message() << "\n";
      return 2;
    }
    sequence_options.tum_intrinsics = *intrinsics;
  }
  StatusOr<pipeline::Sequence> sequence = pipeline::OpenSequence(dataset, sequence_options);
  if (!sequence.ok()) {
    err << "exosense odometry: " << sequence.status().message() << "\n";
    return 1;
  }
  for (const std::string& warning : sequence->warnings) err << "warning: " << warning << "\n";
  core::SE3 T_body_frame;
  if (!frame.empty()) {
    const pipeline::SensorStream* stream = sequence->Find(frame);
    if (stream == nullptr) {
      err << "exosense odometry: --frame: no sensor named '" << frame << "'\n";
      return 2;
    }
    T_body_frame = stream->sensor.T_body_sensor;
  }

  pipeline::OdometryOptions options;
  options.cameras = SplitComma(cameras);
  options.use_imu = !no_imu;
  options.use_depth = !no_depth;
  options.max_features_per_camera = max_features;
  options.frame_stride = every;
  options.grouping = grouping == "timestamp" ? pipeline::FrameSetGrouping::kByTimestamp
                                             : pipeline::FrameSetGrouping::kByTrigger;
  options.estimator = estimator;
  if (!quiet) options.progress = ProgressPrinter(err, "odometry");
  StatusOr<pipeline::OdometryResult> result = pipeline::RunOdometry(*sequence, options);
  if (!result.ok()) {
    err << "exosense odometry: " << result.status().message() << "\n";
    return 1;
  }
  core::Trajectory written = result->trajectory;
  for (core::StampedPose& pose : written) pose.T_world_body = pose.T_world_body * T_body_frame;
  if (Status s = core::WriteTumTrajectory(output, written); !s.ok()) {
    err << "exosense odometry: " << s.message() << "\n";
    return 1;
  }

  const nlohmann::json report = OdometryReport(dataset, output, *sequence, *result);
  if (json) {
    out << report.dump(2) << "\n";
  } else {
    PrintOdometrySummary(output, result->stats, report, out);
  }
  return 0;
}

}  // namespace exo::cli
