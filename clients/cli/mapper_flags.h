// The flags `exosense map` and `exosense run` share: how the dataset is read and how keyframes,
// images, terrain, rooms, place features and loop closure are made.
#ifndef EXO_CLIENTS_CLI_MAPPER_FLAGS_H_
#define EXO_CLIENTS_CLI_MAPPER_FLAGS_H_

#include <string>

#include "clients/cli/flags.h"
#include "core/status.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/offline_mapper.h"

namespace exo::cli {

class MapperFlags {
 public:
  // Registers the flags on `flags`, with `options`' values as the defaults; both must outlive
  // Resolve.
  MapperFlags(FlagSet* flags, pipeline::OfflineMapperOptions* options);

  // After parsing: fills the options. `ground_truth_poses`: the poses are the dataset's ground
  // truth (loop closure auto is then off). Errors name the flag; InvalidArgument is a usage
  // error, anything else (a vocabulary that cannot be read) a failure.
  Status Resolve(const std::string& dataset, bool ground_truth_poses);

  // After Resolve: how to open the dataset (depth factor, intrinsics, missing frames).
  const pipeline::SequenceOptions& sequence_options() const { return sequence_options_; }
  // With the IMU the odometry's world is gravity-aligned, z up: "auto" turning then measures
  // the heading about +z.
  void UseGravityAlignedOdometry();
  // Opens `dataset` as the sequence options say, by its absolute path.
  StatusOr<pipeline::Sequence> OpenDataset(const std::string& dataset) const;

 private:
  pipeline::OfflineMapperOptions* options_;
  pipeline::SequenceOptions sequence_options_;
  double depth_factor_ = 5000.0;
  std::string intrinsics_;
  double keyframe_distance_m_;
  double keyframe_angle_deg_;
  std::string keyframe_turn_ = "auto", depth_resolution_ = "half";
  int jpeg_quality_;
  double depth_step_;
  bool skip_missing_ = false;
  std::string terrain_ = "on", rooms_ = "auto", room_labeller_, vocabulary_ = "default",
              loop_closure_ = "auto";
  double submap_length_;
};

}  // namespace exo::cli

#endif  // EXO_CLIENTS_CLI_MAPPER_FLAGS_H_
