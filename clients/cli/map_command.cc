
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "clients/cli/commands.h"
#include "clients/cli/flags.h"
#include "clients/cli/progress.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/odometry/odometry.h"
#include "pipeline/offline_mapper.h"
#include "pipeline/place/vocabulary.h"
#include "storage/map_store.h"

namespace exo::cli {

int RunMapCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  std::string dataset, db, map_name, poses = "odometry", rgbd_sensor;
  double depth_factor = 5000.0;
  std::string intrinsics_flag;
  pipeline::OfflineMapperOptions options;
  double keyframe_distance_m = options.keyframes.min_distance_m;
  double keyframe_angle_deg = options.keyframes.min_angle_rad * 180.0 / M_PI;
  std::string keyframe_turn = "auto", depth_resolution = "half";
  int jpeg_quality = options.images.jpeg_quality;
  double depth_step = options.images.depth_step_sigmas;
  bool skip_missing = false, json = false, quiet = false;
  std::string terrain = "on", rooms = "auto", room_labeller, frames, vocabulary = "default",
              loop_closure = "auto";
  double submap_length = options.terrain_mapper.submap_length_m;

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
  flags.AddString("rgbd-sensor", &rgbd_sensor, "RGB-D stream to map (default: the first)");
  flags.AddString("intrinsics", &intrinsics_flag,
                  "TUM layout: colour intrinsics fx,fy,cx,cy[,width,height] instead of the "
                  "folder's camera-intrinsics.txt (7-Scenes: that file holds the depth camera's "
                  "585; its colour camera is nearer 525)");
  flags.AddDouble("depth-factor", &depth_factor,
                  "TUM layout: depth units per metre (5000 TUM, 1000 7-Scenes)");
  flags.AddDouble("keyframe-distance", &keyframe_distance_m, "new keyframe after moving [m]");
  flags.AddDouble("keyframe-angle", &keyframe_angle_deg, "new keyframe after turning [deg]");
  flags.AddString("keyframe-turn", &keyframe_turn,
                  "what turning is: heading (about the world's up axis, +z), rotation (the "
                  "whole rotation, thigh swing included), auto (heading when the dataset's "
                  "ground truth is gravity-aligned and used)");
  flags.AddInt("jpeg-quality", &jpeg_quality, "JPEG quality of stored colour images, 1..100");
  flags.AddString("depth-resolution", &depth_resolution,
                  "stored depth: half (2x2 blocks averaged without crossing edges) or full");
  flags.AddDouble("depth-step", &depth_step,
                  "stored depth quantisation step in sigmas of the sensor's depth noise; 0 = "
                  "lossless 16-bit PNG");
  flags.AddString("terrain", &terrain,
                  "on: each keyframe's terrain submap from the depth of all RGB-D streams and "
                  "each room's fused terrain; off: none");
  flags.AddDouble("submap-length", &submap_length, "side of each keyframe's terrain submap [m]");
  flags.AddString("rooms", &rooms,
                  "room labels over time: auto (the simulator's groundtruth/rooms_per_frame.txt "
                  "when the dataset has it, else one room), none (one room), or a file of lines "
                  "'t room_index room_type floor'");
  flags.AddString("room-labeller", &room_labeller,
                  "label each keyframe's image and segment rooms from the labels (instead of "
                  "--rooms): a prototypes file from `exosense rooms prototypes`, or "
                  "onnx:MODEL.onnx,CLASSES.json");
  flags.AddDouble("floor-height", &options.room_segmentation.floor_height_m,
                  "with --room-labeller: floor-to-floor height that splits rooms by floor [m]");
  flags.AddString("frames", &frames, "map only frames A:B of the RGB-D stream (A: = to the end)");
  flags.AddString("vocabulary", &vocabulary,
                  "place-recognition vocabulary for the keyframes' features: 'default' (the "
                  "shipped one), a file, or 'none' (no features: the map cannot relocalise)");
  flags.AddString("loop-closure", &loop_closure,
                  "on: close loops by relocalising each keyframe against the session's earlier "
                  "ones and optimise the pose graph; off: keep the poses as given; auto: on "
                  "unless --poses groundtruth (exact poses, which noisy loop edges could only "
                  "bend)");
  flags.AddBool("skip-missing-frames", &skip_missing,
                "skip frames whose files are missing (reported) instead of failing");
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
  if (!(depth_factor > 0.0)) {
    err << "exosense map: --depth-factor must be > 0\n";
    return 2;
  }

  if (keyframe_turn == "auto") {
    options.turn = pipeline::OfflineMapperOptions::Turn::kAuto;
  } else if (keyframe_turn == "heading") {
    options.turn = pipeline::OfflineMapperOptions::Turn::kHeading;
  } else if (keyframe_turn == "rotation") {
    options.turn = pipeline::OfflineMapperOptions::Turn::kRotation;
  } else {
    err << "exosense map: --keyframe-turn must be auto, heading or rotation, got '" << keyframe_turn
        << "'\n";
    return 2;
  }
  if (depth_resolution != "half" && depth_resolution != "full") {
    err << "exosense map: --depth-resolution must be half or full, got '" << depth_resolution
        << "'\n";
    return 2;
  }
  options.images.depth_downsample = depth_resolution == "half" ? 2 : 1;
  options.images.depth_step_sigmas = depth_step;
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
  if (terrain != "on" && terrain != "off") {
    err << "exosense map: --terrain must be on or off, got '" << terrain << "'\n";
    return 2;
  }
  options.terrain = terrain == "on";
  options.terrain_mapper.submap_length_m = submap_length;
  const std::string rooms_file = RoomLabelsPath(rooms, dataset);
  if (!room_labeller.empty()) {
    StatusOr<std::shared_ptr<const pipeline::rooms::RoomLabeler>> labeler =
        LoadRoomLabeler(room_labeller);
    if (!labeler.ok()) {
      err << "exosense map: --room-labeller: " << labeler.status().message() << "\n";
      return 2;
    }
    options.room_labeler = *std::move(labeler);
  } else if (rooms != "none" && (rooms != "auto" || std::filesystem::exists(rooms_file))) {
    StatusOr<std::vector<pipeline::RoomLabelSample>> labels = pipeline::ReadRoomLabels(rooms_file);
    if (!labels.ok()) {
      err << "exosense map: --rooms: " << labels.status().message() << "\n";
      return 2;
    }
    options.room_labels = *std::move(labels);
  }
  if (Status s = ParseFrameRange(frames, &options.first_frame, &options.end_frame); !s.ok()) {
    err << "exosense map: " << s.message() << "\n";
    return 2;
  }
  if (vocabulary != "none") {
    const std::string path =
        vocabulary == "default" ? pipeline::place::DefaultVocabularyPath() : vocabulary;
    StatusOr<pipeline::place::Vocabulary> loaded = pipeline::place::Vocabulary::Load(path);
    if (!loaded.ok()) {
      err << "exosense map: --vocabulary: " << loaded.status().message() << "\n";
      return 1;
    }
    options.vocabulary = std::make_shared<const pipeline::place::Vocabulary>(*std::move(loaded));
  }
  if (loop_closure != "on" && loop_closure != "off" && loop_closure != "auto") {
    err << "exosense map: --loop-closure must be on, off or auto, got '" << loop_closure << "'\n";
    return 2;
  }
  options.loop_closure = loop_closure == "on" || (loop_closure == "auto" && poses != "groundtruth");
  options.rgbd_sensor = rgbd_sensor;
  options.keyframes.min_distance_m = keyframe_distance_m;
  options.keyframes.min_angle_rad = keyframe_angle_deg * M_PI / 180.0;
  options.images.jpeg_quality = jpeg_quality;
  if (Status s = options.Validate(); !s.ok()) {
    err << "exosense map: " << s.message() << "\n";
    return 2;
  }
  if (!quiet) options.progress = ProgressPrinter(err, "mapping");

  pipeline::SequenceOptions sequence_options;
  sequence_options.tum_depth_scale_m = 1.0 / depth_factor;
  if (!intrinsics_flag.empty()) {
    StatusOr<core::CameraIntrinsics> intrinsics = ParseIntrinsics(intrinsics_flag);
    if (!intrinsics.ok()) {
      err << "exosense map: " << intrinsics.status().message() << "\n";
      return 2;
    }
    sequence_options.tum_intrinsics = *intrinsics;
  }
  sequence_options.skip_missing_frames = skip_missing;
  std::error_code ec;
  const std::string dataset_path = std::filesystem::absolute(dataset, ec).lexically_normal();
  StatusOr<pipeline::Sequence> sequence =
      pipeline::OpenSequence(ec ? dataset : dataset_path, sequence_options);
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
    // With the IMU the estimator's world is gravity-aligned, z up.
    if (estimated->stats.used_imu && keyframe_turn == "auto") {
      options.keyframes.up_world = Eigen::Vector3d::UnitZ();
    }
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
