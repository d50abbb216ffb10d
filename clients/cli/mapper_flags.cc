#include "clients/cli/mapper_flags.h"

#include <cmath>
#include <filesystem>
#include <memory>

#include "clients/cli/commands.h"
#include "pipeline/place/vocabulary.h"

namespace exo::cli {

MapperFlags::MapperFlags(FlagSet* flags, pipeline::OfflineMapperOptions* options)
    : options_(options),
      keyframe_distance_m_(options->keyframes.min_distance_m),
      keyframe_angle_deg_(options->keyframes.min_angle_rad * 180.0 / M_PI),
      jpeg_quality_(options->images.jpeg_quality),
      depth_step_(options->images.depth_step_sigmas),
      submap_length_(options->terrain_mapper.submap_length_m) {
  flags->AddString("rgbd-sensor", &options->rgbd_sensor,
                   "RGB-D stream to map (default: the first)");
  flags->AddString("intrinsics", &intrinsics_,
                   "TUM layout: colour intrinsics fx,fy,cx,cy[,width,height] instead of the "
                   "folder's camera-intrinsics.txt (7-Scenes: that file holds the depth camera's "
                   "585; its colour camera is nearer 525)");
  flags->AddDouble("depth-factor", &depth_factor_,
                   "TUM layout: depth units per metre (5000 TUM, 1000 7-Scenes)");
  flags->AddDouble("keyframe-distance", &keyframe_distance_m_, "new keyframe after moving [m]");
  flags->AddDouble("keyframe-angle", &keyframe_angle_deg_, "new keyframe after turning [deg]");
  flags->AddString("keyframe-turn", &keyframe_turn_,
                   "what turning is: heading (about the world's up axis, +z), rotation (the "
                   "whole rotation, thigh swing included), auto (heading when the dataset's "
                   "ground truth is gravity-aligned and used)");
  flags->AddInt("jpeg-quality", &jpeg_quality_, "JPEG quality of stored colour images, 1..100");
  flags->AddString("depth-resolution", &depth_resolution_,
                   "stored depth: half (2x2 blocks averaged without crossing edges) or full");
  flags->AddDouble("depth-step", &depth_step_,
                   "stored depth quantisation step in sigmas of the sensor's depth noise; 0 = "
                   "lossless 16-bit PNG");
  flags->AddString("terrain", &terrain_,
                   "on: each keyframe's terrain submap from the depth of all RGB-D streams and "
                   "each room's fused terrain; off: none");
  flags->AddDouble("submap-length", &submap_length_, "side of each keyframe's terrain submap [m]");
  flags->AddString("rooms", &rooms_,
                   "room labels over time: auto (the simulator's groundtruth/rooms_per_frame.txt "
                   "when the dataset has it, else one room), none (one room), or a file of lines "
                   "'t room_index room_type floor'");
  flags->AddString("room-labeller", &room_labeller_,
                   "label each keyframe's image and segment rooms from the labels (instead of "
                   "--rooms): a prototypes file from `exosense rooms prototypes`, or "
                   "onnx:MODEL.onnx,CLASSES.json");
  flags->AddDouble("floor-height", &options->room_segmentation.floor_height_m,
                   "with --room-labeller: floor-to-floor height that splits rooms by floor [m]");
  flags->AddString("vocabulary", &vocabulary_,
                   "place-recognition vocabulary for the keyframes' features: 'default' (the "
                   "shipped one), a file, or 'none' (no features: the map cannot relocalise)");
  flags->AddString("loop-closure", &loop_closure_,
                   "on: close loops by relocalising each keyframe against the session's earlier "
                   "ones and optimise the pose graph; off: keep the poses as given; auto: on "
                   "unless --poses groundtruth (exact poses, which noisy loop edges could only "
                   "bend)");
  flags->AddBool("skip-missing-frames", &skip_missing_,
                 "skip frames whose files are missing (reported) instead of failing");
}

Status MapperFlags::Resolve(const std::string& dataset, bool ground_truth_poses) {
  pipeline::OfflineMapperOptions& options = *options_;
  if (!(depth_factor_ > 0.0)) return InvalidArgumentError("--depth-factor must be > 0");
  if (keyframe_turn_ == "auto") {
    options.turn = pipeline::OfflineMapperOptions::Turn::kAuto;
  } else if (keyframe_turn_ == "heading") {
    options.turn = pipeline::OfflineMapperOptions::Turn::kHeading;
  } else if (keyframe_turn_ == "rotation") {
    options.turn = pipeline::OfflineMapperOptions::Turn::kRotation;
  } else {
    return InvalidArgumentError("--keyframe-turn must be auto, heading or rotation, got '" +
                                keyframe_turn_ + "'");
  }
  if (depth_resolution_ != "half" && depth_resolution_ != "full") {
    return InvalidArgumentError("--depth-resolution must be half or full, got '" +
                                depth_resolution_ + "'");
  }
  options.images.depth_downsample = depth_resolution_ == "half" ? 2 : 1;
  options.images.depth_step_sigmas = depth_step_;
  if (terrain_ != "on" && terrain_ != "off") {
    return InvalidArgumentError("--terrain must be on or off, got '" + terrain_ + "'");
  }
  options.terrain = terrain_ == "on";
  options.terrain_mapper.submap_length_m = submap_length_;
  const std::string rooms_file = RoomLabelsPath(rooms_, dataset);
  if (!room_labeller_.empty()) {
    StatusOr<std::shared_ptr<const pipeline::rooms::RoomLabeler>> labeler =
        LoadRoomLabeler(room_labeller_);
    if (!labeler.ok()) {
      return InvalidArgumentError("--room-labeller: " + labeler.status().message());
    }
    options.room_labeler = *std::move(labeler);
  } else if (rooms_ != "none" && (rooms_ != "auto" || std::filesystem::exists(rooms_file))) {
    StatusOr<std::vector<pipeline::RoomLabelSample>> labels = pipeline::ReadRoomLabels(rooms_file);
    if (!labels.ok()) return InvalidArgumentError("--rooms: " + labels.status().message());
    options.room_labels = *std::move(labels);
  }
  if (vocabulary_ != "none") {
    const std::string path =
        vocabulary_ == "default" ? pipeline::place::DefaultVocabularyPath() : vocabulary_;
    StatusOr<pipeline::place::Vocabulary> loaded = pipeline::place::Vocabulary::Load(path);
    if (!loaded.ok()) {
      return Status(loaded.status().code() == StatusCode::kInvalidArgument ? StatusCode::kDataLoss
                                                                           : loaded.status().code(),
                    "--vocabulary: " + loaded.status().message());
    }
    options.vocabulary = std::make_shared<const pipeline::place::Vocabulary>(*std::move(loaded));
  }
  if (loop_closure_ != "on" && loop_closure_ != "off" && loop_closure_ != "auto") {
    return InvalidArgumentError("--loop-closure must be on, off or auto, got '" + loop_closure_ +
                                "'");
  }
  options.loop_closure = loop_closure_ == "on" || (loop_closure_ == "auto" && !ground_truth_poses);
  options.keyframes.min_distance_m = keyframe_distance_m_;
  options.keyframes.min_angle_rad = keyframe_angle_deg_ * M_PI / 180.0;
  options.images.jpeg_quality = jpeg_quality_;
  if (Status s = options.Validate(); !s.ok()) return InvalidArgumentError(s.message());

  sequence_options_.tum_depth_scale_m = 1.0 / depth_factor_;
  if (!intrinsics_.empty()) {
    StatusOr<core::CameraIntrinsics> intrinsics = ParseIntrinsics(intrinsics_);
    if (!intrinsics.ok()) return InvalidArgumentError(intrinsics.status().message());
    sequence_options_.tum_intrinsics = *intrinsics;
  }
  sequence_options_.skip_missing_frames = skip_missing_;
  return Status::Ok();
}

void MapperFlags::UseGravityAlignedOdometry() {
  if (keyframe_turn_ == "auto") options_->keyframes.up_world = Eigen::Vector3d::UnitZ();
}

StatusOr<pipeline::Sequence> MapperFlags::OpenDataset(const std::string& dataset) const {
  std::error_code ec;
  const std::string path = std::filesystem::absolute(dataset, ec).lexically_normal();
  return pipeline::OpenSequence(ec ? dataset : path, sequence_options_);
}

}  // namespace exo::cli
