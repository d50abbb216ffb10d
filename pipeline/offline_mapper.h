// Offline mapping of a recorded sequence into a MapSink: pose source -> keyframe selection ->
// image encoding -> session + version. This is the walking skeleton of DESIGN.md's data flow;
// later stages (odometry, place recognition, terrain, graph) slot in between.
#ifndef EXO_PIPELINE_OFFLINE_MAPPER_H_
#define EXO_PIPELINE_OFFLINE_MAPPER_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/map_sink.h"
#include "core/status.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/graph/loop_closer.h"
#include "pipeline/keyframe_encoder.h"
#include "pipeline/keyframe_selector.h"
#include "pipeline/place/features.h"
#include "pipeline/rooms/room_segmentation.h"
#include "pipeline/terrain/room_fusion.h"
#include "pipeline/terrain/terrain_mapper.h"

namespace exo::pipeline {
namespace place {
class Vocabulary;
}
namespace rooms {
class RoomLabeler;
}

// The room the body is in at a time, as the simulator's groundtruth/rooms_per_frame.txt records
// it, or as a clinician's annotation gives it ("t room_index room_type floor"; room -1 = none).
struct RoomLabelSample {
  double t_s = 0.0;
  int room = -1;
  std::string label;
  int floor = 0;
};
// Reads such a file; errors name the file and line.
StatusOr<std::vector<RoomLabelSample>> ReadRoomLabels(const std::string& path);
// The sample nearest in time to t (samples sorted by time, as ReadRoomLabels returns them);
// null for none.
const RoomLabelSample* NearestRoomLabel(const std::vector<RoomLabelSample>& samples, double t);

struct OfflineMapperOptions {
  // Body poses, interpolated to the frame times. Empty = the dataset's groundtruth.txt. Else the
  // estimated trajectory (odometry) or an external one (e.g. OpenVINS output in TUM format).
  core::Trajectory poses;
  std::string pose_source = "groundtruth";  // Recorded with the session: "odometry", "external:F".
  KeyframeSelectorOptions keyframes;
  // How keyframes.min_angle_rad counts turning. kAuto: the heading about the world's up axis when
  // the poses are the ground truth of a sequence that names it (Sequence::groundtruth_up), else
  // the whole rotation. kHeading: about keyframes.up_world, default +z. kRotation: the whole
  // rotation.
  enum class Turn { kAuto, kHeading, kRotation };
  Turn turn = Turn::kAuto;
  ImageEncoderOptions images;
  std::string rgbd_sensor;  // Stream to map. Default: empty = the first RGB-D stream.
  std::string device = "dataset";
  // Terrain: each keyframe's submap from the depth of all RGB-D streams, and each room's fused
  // terrain (paper eq. 1) in the version. Default: on.
  bool terrain = true;
  terrain::TerrainMapperOptions terrain_mapper;
  terrain::RoomFusionOptions room_fusion;
  // Rooms of the keyframes, from one of (the first that is set):
  //  - room_labeler: each keyframe's colour image labelled (its room_labels and room_embedding
  //    are stored), then rooms segmented from the labels, floors and positions at the final
  //    (optimised) poses by rooms::SegmentRooms with room_segmentation;
  //  - room_labels: each keyframe takes the sample nearest in time;
  //  - neither: all keyframes in one room labelled "unlabelled" on floor 0.
  std::shared_ptr<const rooms::RoomLabeler> room_labeler;
  rooms::RoomSegmentationOptions room_segmentation;
  std::vector<RoomLabelSample> room_labels;
  // Place recognition: each keyframe's ORB features (3D from its depth) and their words in this
  // vocabulary, so that the map can relocalise a device and close loops. Null = none stored.
  std::shared_ptr<const place::Vocabulary> vocabulary;
  place::FeatureOptions features;
  // Loop closure (needs the vocabulary): each keyframe relocalised against the session's earlier
  // keyframes, verified fixes as loop edges, the pose graph optimised; the version keeps the
  // optimised poses, the odometry and accepted loop edges, and room terrain fused at the
  // optimised poses. Default: on.
  bool loop_closure = true;
  graph::LoopClosureOptions loop_closure_options;
  // Frames [first_frame, end_frame) of the mapped stream; end_frame 0 = to the last frame.
  size_t first_frame = 0;
  size_t end_frame = 0;
  size_t keyframes_per_chunk = 16;  // Keyframes per atomic chunk. Default: 16.
  // Whether the version records the pose graph's edges besides the optimised poses. The map
  // server's session upload takes poses and rooms only (its merge jobs build the graph): false
  // for a sink that streams to it. Default: true.
  bool commit_graph_edges = true;
  // Called after each frame with (frames done, total frames); may be empty.
  std::function<void(size_t, size_t)> progress;

  Status Validate() const;
};

struct OfflineMapResult {
  int64_t session_id = 0;
  int64_t version_id = 0;
  size_t frames = 0;                    // RGB-D frames in the stream.
  size_t frames_without_pose = 0;       // Outside the groundtruth's time span or in a gap: skipped.
  std::vector<size_t> keyframe_frames;  // Stream indices of the frames that became keyframes.
  std::vector<std::string> warnings;    // The sequence's plus the mapper's.
  size_t rooms = 0;                     // Rooms written, with fused terrain where any.
  terrain::TerrainStats terrain;
  struct Loops {
    size_t candidates = 0;  // Verified relocalisation fixes offered as loop edges.
    size_t accepted = 0;
    size_t rejected = 0;      // By the pose graph's chi-square gate.
    size_t inconsistent = 0;  // Fixes too far from the odometry to be drift (not candidates).
    size_t unconfirmed = 0;   // Loops no nearby loop agreed with (not candidates).
    double relocalise_s = 0.0;
    double optimise_s = 0.0;
  };
  Loops loops;
};

// Maps `sequence` into map `map_name` of `sink`. On failure after the session began, the session is
// aborted so nothing half-written becomes a version; the error names the frame and file.
StatusOr<OfflineMapResult> MapSequence(const Sequence& sequence, const std::string& map_name,
                                       const OfflineMapperOptions& options, core::MapSink* sink);

}  // namespace exo::pipeline

#endif  // EXO_PIPELINE_OFFLINE_MAPPER_H_
