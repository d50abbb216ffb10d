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
  // Drift gate: a fix whose body pose differs from the odometry pose by more than this many
  // sigmas of the drift the odometry model (`odometry`) accumulates over the path walked since
  // the matched keyframe -- translation sigma_per_m x path + sigma per edge x sqrt(edges), the
  // same for rotation, at least `min_drift_m` / `min_drift_deg` -- is not drift but aliasing (a
  // place that looks like another) and is dropped before the graph sees it. A single wrong loop
  // cannot be outvoted in the graph: with no other loop, the chain bends to fit it (home-2floor:
  // one accepted 5 m-off loop took the keyframes' error from 1.8 to 7.5 cm). Defaults: 3 sigmas,
  // 0.1 m, 3 degrees.
  double max_drift_sigmas = 3.0;
  double min_drift_m = 0.1;
  double min_drift_deg = 3.0;
  // Confirmation: a loop counts only when another one, from a keyframe at most
  // `confirm_within_keyframes` away, implies the same correction of the map (world-frame
  // T_fix T_odom^-1 within `confirm_m` and `confirm_deg`). Aliasing rarely repeats consistently;
  // real revisits give a run of loops (7-Scenes: six, from keyframes 16-25). 0 = no confirmation.
  // Defaults: 5 keyframes, 0.1 m, 3 degrees.
  int confirm_within_keyframes = 5;
  double confirm_m = 0.1;
  double confirm_deg = 3.0;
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
  size_t loops_rejected = 0;      // By the graph's gate.
  size_t loops_inconsistent = 0;  // Fixes dropped by the drift gate (not candidates).
  size_t loops_unconfirmed = 0;   // Candidates no other loop confirmed (not offered).
  double relocalise_s = 0.0;
  double optimise_s = 0.0;
};

// The drift gate of LoopClosureOptions: whether a fix T_world_body_fix of a keyframe whose
// odometry pose is T_world_body_odom lies within the drift the odometry model allows over
// `path_m` walked and `edges` odometry edges since the matched keyframe.
bool LoopFixWithinDrift(const core::SE3& T_world_body_odom, const core::SE3& T_world_body_fix,
                        double path_m, int edges, const LoopClosureOptions& options);

// The confirmation rule of LoopClosureOptions: for loops found for keyframe indices
// `keyframes[i]` implying world corrections `corrections[i]` (T_world_body_fix x
// T_world_body_odom^-1), whether each is confirmed by another one.
std::vector<bool> ConfirmLoops(const std::vector<int>& keyframes,
                               const std::vector<core::SE3>& corrections,
                               const LoopClosureOptions& options);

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
    double path_m = 0.0;  // Odometry path length from the first keyframe.
    core::SE3 T_body_camera;
    place::MapKeyframe place;  // Until it enters the relocaliser.
  };
  LoopClosureOptions options_;
  place::Relocaliser relocaliser_;
  std::vector<Keyframe> keyframes_;
  size_t indexed_ = 0;  // Keyframes [0, indexed_) are in the relocaliser.
  struct Loop {
    core::GraphEdge edge;
    int keyframe = 0;      // Index of the keyframe it was found for.
    core::SE3 correction;  // T_world_body_fix T_world_body_odom^-1.
  };
  std::vector<Loop> loops_;
  size_t inconsistent_ = 0;
  double relocalise_s_ = 0.0;
};

}  // namespace exo::pipeline::graph

#endif  // EXO_PIPELINE_GRAPH_LOOP_CLOSER_H_
