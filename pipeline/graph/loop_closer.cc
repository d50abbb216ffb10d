#include "pipeline/graph/loop_closer.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace exo::pipeline::graph {

Status LoopClosureOptions::Validate() const {
  if (min_keyframe_gap < 1) return InvalidArgumentError("loop closure: min_keyframe_gap >= 1");
  if (!(min_sigma_m > 0.0 && std::isfinite(min_sigma_m) && min_sigma_deg > 0.0 &&
        std::isfinite(min_sigma_deg))) {
    return InvalidArgumentError("loop closure: minimum sigmas must be finite and > 0");
  }
  if (confirm_within_keyframes < 0 || !(confirm_m >= 0.0 && std::isfinite(confirm_m)) ||
      !(confirm_deg >= 0.0 && std::isfinite(confirm_deg))) {
    return InvalidArgumentError("loop closure: confirmation window and tolerances must be >= 0");
  }
  if (!(max_drift_sigmas > 0.0 && std::isfinite(max_drift_sigmas) && min_drift_m >= 0.0 &&
        std::isfinite(min_drift_m) && min_drift_deg >= 0.0 && std::isfinite(min_drift_deg))) {
    return InvalidArgumentError("loop closure: the drift gate must be finite, sigmas > 0");
  }
  EXO_RETURN_IF_ERROR(odometry.Validate());
  EXO_RETURN_IF_ERROR(relocaliser.Validate());
  return graph.Validate();
}

LoopCloser::LoopCloser(std::shared_ptr<const place::Vocabulary> vocabulary,
                       LoopClosureOptions options)
    : options_(std::move(options)), relocaliser_(std::move(vocabulary), options_.relocaliser) {}

Status LoopCloser::AddKeyframe(const core::KeyframeRef& ref, const core::SE3& T_world_body,
                               const core::SE3& T_body_camera,
                               const core::CameraIntrinsics& intrinsics,
                               std::vector<place::Feature> features, std::vector<uint32_t> words) {
  const auto t0 = std::chrono::steady_clock::now();
  // Keyframes far enough back enter the relocaliser, at their odometry poses.
  const size_t gap = static_cast<size_t>(options_.min_keyframe_gap);
  while (indexed_ + gap <= keyframes_.size()) {
    EXO_RETURN_IF_ERROR(relocaliser_.AddKeyframe(std::move(keyframes_[indexed_].place)));
    ++indexed_;
  }
  // Odometry path length from the first keyframe to this one.
  const double path_m =
      keyframes_.empty()
          ? 0.0
          : keyframes_.back().path_m +
                (T_world_body.translation() - keyframes_.back().T_world_body.translation()).norm();
  if (indexed_ > 0) {
    EXO_ASSIGN_OR_RETURN(place::RelocalisationResult fix,
                         relocaliser_.LocaliseFeatures(features, words, intrinsics));
    if (fix.localised) {
      // The fix is relative to the local map around the matched keyframe: the edge joins them.
      const auto matched_it =
          std::find_if(keyframes_.begin(), keyframes_.end(),
                       [&](const Keyframe& kf) { return kf.ref == fix.keyframe; });
      const Keyframe* matched = matched_it == keyframes_.end() ? nullptr : &*matched_it;
      const core::SE3 T_world_body_fix = fix.T_world_camera * T_body_camera.Inverse();
      if (matched != nullptr &&
          !LoopFixWithinDrift(T_world_body, T_world_body_fix, path_m - matched->path_m,
                              static_cast<int>(keyframes_.end() - matched_it), options_)) {
        ++inconsistent_;
        matched = nullptr;
      }
      if (matched != nullptr) {
        core::GraphEdge loop;
        loop.kind = core::EdgeKind::kLoop;
        loop.from = matched->ref;
        loop.to = ref;
        loop.T_from_to = matched->T_world_body.Inverse() * T_world_body_fix;
        // Diagonal information from the fix's covariance (camera frame, about the same as the
        // body's for a small lever arm), floored.
        loop.information.setZero();
        const double min_rot = options_.min_sigma_deg * M_PI / 180.0;
        for (int i = 0; i < 6; ++i) {
          const double floor = i < 3 ? options_.min_sigma_m : min_rot;
          const double var = std::max(fix.covariance(i, i), floor * floor);
          loop.information(i, i) = 1.0 / var;
        }
        loops_.push_back(
            {loop, static_cast<int>(keyframes_.size()), T_world_body_fix * T_world_body.Inverse()});
      }
    }
  }
  Keyframe kf;
  kf.ref = ref;
  kf.T_world_body = T_world_body;
  kf.path_m = path_m;
  kf.T_body_camera = T_body_camera;
  kf.place.ref = ref;
  kf.place.T_world_camera = T_world_body * T_body_camera;
  kf.place.features = std::move(features);
  kf.place.words = std::move(words);
  keyframes_.push_back(std::move(kf));
  relocalise_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Status::Ok();
}

bool LoopFixWithinDrift(const core::SE3& T_world_body_odom, const core::SE3& T_world_body_fix,
                        double path_m, int edges, const LoopClosureOptions& options) {
  const OdometryEdgeOptions& o = options.odometry;
  const double k = options.max_drift_sigmas;
  const double root_edges = std::sqrt(std::max(0, edges));
  const double max_t = std::max(options.min_drift_m, k * (o.translation_sigma_per_m * path_m +
                                                          o.translation_sigma_m * root_edges));
  const double max_r =
      std::max(options.min_drift_deg * M_PI / 180.0,
               k * (o.rotation_sigma_per_m * path_m + o.rotation_sigma_rad * root_edges));
  const core::SE3 error = T_world_body_odom.Inverse() * T_world_body_fix;
  return error.translation().norm() <= max_t && core::RotationAngle(error.rotation()) <= max_r;
}

std::vector<bool> ConfirmLoops(const std::vector<int>& keyframes,
                               const std::vector<core::SE3>& corrections,
                               const LoopClosureOptions& options) {
  const int within = options.confirm_within_keyframes;
  std::vector<bool> confirmed(keyframes.size(), within == 0);
  for (size_t a = 0; a < keyframes.size() && within > 0; ++a) {
    for (size_t b = 0; b < keyframes.size() && !confirmed[a]; ++b) {
      if (a == b || std::abs(keyframes[a] - keyframes[b]) > within) continue;
      const core::SE3 d = corrections[a].Inverse() * corrections[b];
      confirmed[a] = d.translation().norm() <= options.confirm_m &&
                     core::RotationAngle(d.rotation()) <= options.confirm_deg * M_PI / 180.0;
    }
  }
  return confirmed;
}

StatusOr<LoopClosureResult> LoopCloser::Optimise() const {
  LoopClosureResult result;
  result.loops_inconsistent = inconsistent_;
  result.relocalise_s = relocalise_s_;
  std::vector<PoseGraphNode> nodes;
  nodes.reserve(keyframes_.size());
  for (const Keyframe& kf : keyframes_) nodes.push_back({kf.ref, kf.T_world_body, false});
  EXO_ASSIGN_OR_RETURN(std::vector<core::GraphEdge> edges,
                       MakeOdometryEdges(nodes, options_.odometry));
  const size_t odometry_edges = edges.size();
  // Confirmed loops only.
  std::vector<int> found_for;
  std::vector<core::SE3> corrections;
  for (const Loop& loop : loops_) {
    found_for.push_back(loop.keyframe);
    corrections.push_back(loop.correction);
  }
  const std::vector<bool> confirmed = ConfirmLoops(found_for, corrections, options_);
  for (size_t a = 0; a < loops_.size(); ++a) {
    if (confirmed[a]) {
      edges.push_back(loops_[a].edge);
    } else {
      ++result.loops_unconfirmed;
    }
  }
  result.loop_candidates = edges.size() - odometry_edges;
  if (result.loop_candidates == 0 || nodes.size() < 2) {
    for (const PoseGraphNode& n : nodes) result.poses.push_back({n.keyframe, n.T_world_body});
    result.edges = std::move(edges);
    return result;
  }
  EXO_ASSIGN_OR_RETURN(PoseGraphResult solved, OptimizePoseGraph(nodes, edges, options_.graph));
  result.poses = std::move(solved.poses);
  result.optimise_s = solved.solve_time_s;
  for (size_t i = 0; i < edges.size(); ++i) {
    if (i >= odometry_edges) {
      if (solved.edges[i].accepted) {
        ++result.loops_accepted;
      } else {
        ++result.loops_rejected;
        continue;
      }
    }
    result.edges.push_back(edges[i]);
  }
  return result;
}

}  // namespace exo::pipeline::graph
