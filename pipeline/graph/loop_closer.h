// Loop closure over one session's keyframes (paper III-C): each new keyframe is relocalised
// against the session's keyframes recorded well before it (bag-of-words candidates verified by
// PnP with their stored 3D points, pipeline/place/relocaliser.h); a verified fix becomes a loop
// edge; the pose graph of odometry and loop edges is optimised with a robust loss and a chi-square
// gate (pose_graph.h), so one wrong loop cannot bend the map. The submaps ride on their nodes.
#ifndef EXO_PIPELINE_GRAPH_LOOP_CLOSER_H_
#define EXO_PIPELINE_GRAPH_LOOP_CLOSER_H_

#include <memory>
#include <vector>

#include "core/map_sink.h"
#include "core/status.h"
#include "pipeline/graph/odometry_edges.h"
#include "pipeline/graph/pose_graph.h"
#include "pipeline/place/relocaliser.h"

namespace exo::pipeline::graph {

struct LoopClosureOptions {
  // A keyframe is a loop candidate for keyframes at least this many keyframes later. Default: 10
  // (3 m of walking at 0.3 m spacing: nearer ones are the odometry's business).
  int min_keyframe_gap = 10;
  // Loop edges: the fix's covariance, floored at these standard deviations (the fix is relative
  // to a drifting local map, and 7-Scenes fixes are within 1-4 cm and 2 degrees). Defaults: 2 cm,
  // 1 degree.
  double min_sigma_m = 0.02;
  double min_sigma_deg = 1.0;
  place::RelocaliserOptions relocaliser;
  OdometryEdgeOptions odometry;
  PoseGraphOptions graph;

  Status Validate() const;
};

struct LoopClosureResult {
  std::vector<core::VersionContent::Pose> poses;  // Optimised, in keyframe order.
  std::vector<core::GraphEdge> edges;             // Odometry and accepted loop edges.
  size_t loop_candidates = 0;                     // Verified fixes offered as loop edges.
  size_t loops_accepted = 0;
  size_t loops_rejected = 0;  // By the graph's gate.
  double relocalise_s = 0.0;
  double optimise_s = 0.0;
};

class LoopCloser {
 public:
  LoopCloser(std::shared_ptr<const place::Vocabulary> vocabulary, LoopClosureOptions options);

  // Adds the next keyframe of the session (in order) at its odometry pose with its features and
  // their words, and looks for a loop with the keyframes min_keyframe_gap or more before it.
  Status AddKeyframe(const core::KeyframeRef& ref, const core::SE3& T_world_body,
                     const core::SE3& T_body_camera, const core::CameraIntrinsics& intrinsics,
                     std::vector<place::Feature> features, std::vector<uint32_t> words);

  // Optimises the graph of all keyframes added so far.
  StatusOr<LoopClosureResult> Optimise() const;

 private:
  struct Keyframe {
    core::KeyframeRef ref;
    core::SE3 T_world_body;
    core::SE3 T_body_camera;
    place::MapKeyframe place;  // Until it enters the relocaliser.
  };
  LoopClosureOptions options_;
  place::Relocaliser relocaliser_;
  std::vector<Keyframe> keyframes_;
  size_t indexed_ = 0;  // Keyframes [0, indexed_) are in the relocaliser.
  std::vector<core::GraphEdge> loops_;
  double relocalise_s_ = 0.0;
};

}  // namespace exo::pipeline::graph

#endif  // EXO_PIPELINE_GRAPH_LOOP_CLOSER_H_
