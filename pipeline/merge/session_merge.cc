#include "pipeline/merge/session_merge.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <numeric>
#include <set>
#include <sstream>
#include <thread>

#include "pipeline/merge/internal/merge_terrain.h"
#include "pipeline/place/relocaliser.h"

namespace exo::pipeline::merge {
namespace {

using core::KeyframeRef;
using core::SE3;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::string Str(double v, int digits = 2) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(digits);
  out << v;
  return out.str();
}

// A verified fix of an incoming keyframe.
struct Fix {
  size_t incoming = 0;  // Index into MergeInput::incoming.
  KeyframeRef map_keyframe;
  SE3 T_base_body;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
};

// Relocalises the incoming keyframes with features against the base, on `threads` threads:
// all of them, or with `alignment` those not in `skip`, with the aligned pose as the prior
// (candidates near it only: the guided second pass). Progress from `progress_from` to
// `progress_to`.
StatusOr<std::vector<Fix>> RelocaliseIncoming(const MergeInput& input, const MergeOptions& options,
                                              const std::optional<SE3>& alignment,
                                              const std::vector<bool>& skip, double progress_from,
                                              double progress_to) {
  const size_t n = input.incoming.size();
  std::vector<std::optional<Fix>> fixes(n);
  std::vector<Status> errors(n);
  std::atomic<size_t> next{0};
  std::atomic<size_t> done{0};
  std::mutex progress_mutex;
  auto work = [&] {
    for (size_t i = next++; i < n; i = next++) {
      const MergeKeyframe& kf = input.incoming[i];
      if (!kf.features.empty() && (skip.empty() || !skip[i])) {
        std::optional<SE3> prior;
        if (alignment) prior = *alignment * kf.T_world_body * kf.T_body_camera;
        StatusOr<place::RelocalisationResult> r =
            input.base_map->LocaliseFeatures(kf.features, kf.words, kf.intrinsics, prior);
        if (!r.ok()) {
          errors[i] = r.status();
        } else if (r->localised) {
          fixes[i] =
              Fix{i, r->keyframe, r->T_world_camera * kf.T_body_camera.Inverse(), r->covariance};
        }
      }
      const size_t finished = ++done;
      if (input.progress && (finished % 16 == 0 || finished == n)) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        input.progress("relocalise", progress_from + (progress_to - progress_from) * finished / n);
      }
    }
  };
  const int threads = std::max(1, std::min<int>(options.threads, static_cast<int>(n)));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  std::vector<Fix> out;
  for (size_t i = 0; i < n; ++i) {
    if (!errors[i].ok()) {
      return errors[i].WithContext("incoming keyframe " +
                                   std::to_string(input.incoming[i].ref.session_id) + "/" +
                                   std::to_string(input.incoming[i].ref.seq));
    }
    if (fixes[i]) out.push_back(*fixes[i]);
  }
  return out;
}

struct Consensus {
  SE3 T_base_incoming;
  std::vector<size_t> inliers;  // Indices into the fixes.
  size_t rival = 0;
};

bool Agrees(const SE3& alignment, const SE3& T_incoming_body, const SE3& T_base_body, double path_m,
            const MergeOptions& o) {
  const SE3 e = (alignment * T_incoming_body).Inverse() * T_base_body;
  return e.translation().norm() <= o.consensus_m + o.consensus_per_m * path_m &&
         core::RotationAngle(e.rotation()) <=
             (o.consensus_deg + o.consensus_deg_per_m * path_m) * M_PI / 180.0;
}

// The alignment most fixes agree with (each fix's own alignment is a hypothesis), then the mean
// of its supporters' alignments. Fails with the reason when the gates of MergeOptions refuse it.
StatusOr<Consensus> FindConsensus(const MergeInput& input, const std::vector<Fix>& fixes,
                                  const std::vector<double>& path_m, const MergeOptions& o,
                                  MergeReport* report) {
  const size_t n_in = input.incoming.size();
  if (fixes.size() < static_cast<size_t>(o.min_consensus_fixes)) {
    return FailedPreconditionError(
        "too few verified matches with the map: " + std::to_string(fixes.size()) + " of " +
        std::to_string(n_in) + " keyframes relocalised, at least " +
        std::to_string(o.min_consensus_fixes) + " needed (another home, or no overlap)");
  }
  std::vector<SE3> hypotheses;
  for (const Fix& f : fixes) {
    hypotheses.push_back(f.T_base_body * input.incoming[f.incoming].T_world_body.Inverse());
  }
  auto support = [&](size_t h) {
    std::vector<size_t> in;
    for (size_t k = 0; k < fixes.size(); ++k) {
      const double path = std::abs(path_m[fixes[k].incoming] - path_m[fixes[h].incoming]);
      if (Agrees(hypotheses[h], input.incoming[fixes[k].incoming].T_world_body,
                 fixes[k].T_base_body, path, o)) {
        in.push_back(k);
      }
    }
    return in;
  };
  std::vector<std::vector<size_t>> supporters(fixes.size());
  size_t best = 0;
  for (size_t h = 0; h < fixes.size(); ++h) {
    supporters[h] = support(h);
    if (supporters[h].size() > supporters[best].size()) best = h;
  }
  Consensus c;
  c.inliers = supporters[best];
  const std::set<size_t> best_set(c.inliers.begin(), c.inliers.end());
  for (size_t h = 0; h < fixes.size(); ++h) {
    if (best_set.count(h)) continue;
    size_t own = 0;
    for (size_t k : supporters[h]) own += best_set.count(k) ? 0 : 1;
    c.rival = std::max(c.rival, own);
  }
  // The supporters' mean rotation (normalised sign-aligned quaternion sum), then the translation
  // that best maps their positions under it (the mean of their own translations would carry each
  // one's rotation error times its distance from the incoming frame's origin).
  Eigen::Vector4d q = Eigen::Vector4d::Zero();
  const Eigen::Quaterniond q_ref = hypotheses[best].rotation();
  for (size_t k : c.inliers) {
    Eigen::Quaterniond qk = hypotheses[k].rotation();
    if (qk.dot(q_ref) < 0.0) qk.coeffs() = -qk.coeffs();
    q += qk.coeffs();
  }
  const Eigen::Quaterniond rotation(q / q.norm());
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  for (size_t k : c.inliers) {
    t += fixes[k].T_base_body.translation() -
         rotation * input.incoming[fixes[k].incoming].T_world_body.translation();
  }
  c.T_base_incoming = SE3(rotation, t / static_cast<double>(c.inliers.size()));
  std::set<KeyframeRef> map_keyframes;
  double path_lo = INFINITY, path_hi = -INFINITY;
  for (size_t k : c.inliers) {
    map_keyframes.insert(fixes[k].map_keyframe);
    path_lo = std::min(path_lo, path_m[fixes[k].incoming]);
    path_hi = std::max(path_hi, path_m[fixes[k].incoming]);
  }
  report->consensus_fixes = c.inliers.size();
  report->consensus_map_keyframes = map_keyframes.size();
  report->consensus_path_m = path_hi - path_lo;
  report->rival_fixes = c.rival;
  report->T_base_incoming = c.T_base_incoming;
  const std::string figures = std::to_string(c.inliers.size()) + " of " +
                              std::to_string(fixes.size()) + " verified fixes agree";
  if (c.inliers.size() < static_cast<size_t>(o.min_consensus_fixes)) {
    return FailedPreconditionError("no consistent alignment: " + figures + ", at least " +
                                   std::to_string(o.min_consensus_fixes) + " needed");
  }
  if (map_keyframes.size() < static_cast<size_t>(o.min_consensus_map_keyframes)) {
    return FailedPreconditionError("the alignment rests on too few places: " + figures +
                                   " but match only " + std::to_string(map_keyframes.size()) +
                                   " map keyframes, at least " +
                                   std::to_string(o.min_consensus_map_keyframes) + " needed");
  }
  if (report->consensus_path_m < o.min_consensus_path_m) {
    return FailedPreconditionError("the alignment rests on one spot: " + figures + " over only " +
                                   Str(report->consensus_path_m) + " m of the walk, at least " +
                                   Str(o.min_consensus_path_m) + " m needed");
  }
  if (c.inliers.size() < o.min_consensus_fraction * fixes.size()) {
    return FailedPreconditionError("inconsistent consensus: only " + figures + ", at least " +
                                   Str(100.0 * o.min_consensus_fraction, 0) + "% needed");
  }
  if (c.rival >= std::max<double>(o.min_consensus_fixes, o.max_rival_fraction * c.inliers.size())) {
    return FailedPreconditionError("ambiguous alignment: " + figures + ", but " +
                                   std::to_string(c.rival) +
                                   " others agree on a different one (a repeated place?)");
  }
  return c;
}

Eigen::Matrix<double, 6, 6> FlooredInformation(const Eigen::Matrix<double, 6, 6>& covariance,
                                               const MergeOptions& o) {
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
  const double min_rot = o.min_sigma_deg * M_PI / 180.0;
  for (int i = 0; i < 6; ++i) {
    const double floor = i < 3 ? o.min_sigma_m : min_rot;
    const double var = std::max(covariance(i, i), floor * floor);
    information(i, i) = 1.0 / var;
  }
  return information;
}

// Horizontal viewing direction of a body pose's camera.
Eigen::Vector2d ViewDirection(const SE3& T_world_body, const SE3& T_body_camera) {
  const Eigen::Vector3d z = (T_world_body * T_body_camera).RotationMatrix().col(2);
  const Eigen::Vector2d xy(z.x(), z.y());
  return xy.norm() > 1e-6 ? Eigen::Vector2d(xy.normalized()) : Eigen::Vector2d::Zero();
}

// Edges of the merged graph over the kept keyframes: the edges between kept ones, and for every
// connected group of absorbed keyframes, a chain through the kept keyframes it touched, measured
// from the merged poses (consistent with every edge the solve accepted).
std::vector<core::GraphEdge> SparsifyEdges(const std::vector<core::GraphEdge>& edges,
                                           const std::map<KeyframeRef, SE3>& pose,
                                           const std::set<KeyframeRef>& absorbed,
                                           const MergeOptions& o) {
  std::vector<core::GraphEdge> out;
  std::map<KeyframeRef, KeyframeRef> parent;  // Union-find over absorbed keyframes.
  std::function<KeyframeRef(const KeyframeRef&)> find = [&](const KeyframeRef& r) {
    auto it = parent.find(r);
    if (it == parent.end() || it->second == r) return r;
    return it->second = find(it->second);
  };
  for (const KeyframeRef& r : absorbed) parent[r] = r;
  for (const core::GraphEdge& e : edges) {
    const bool a = absorbed.count(e.from) > 0, b = absorbed.count(e.to) > 0;
    if (!a && !b) {
      out.push_back(e);
    } else if (a && b) {
      parent[find(e.from)] = find(e.to);
    }
  }
  std::map<KeyframeRef, std::set<KeyframeRef>> touched;  // Group root -> kept neighbours.
  for (const core::GraphEdge& e : edges) {
    const bool a = absorbed.count(e.from) > 0, b = absorbed.count(e.to) > 0;
    if (a && !b) touched[find(e.from)].insert(e.to);
    if (b && !a) touched[find(e.to)].insert(e.from);
  }
  std::set<std::pair<KeyframeRef, KeyframeRef>> have;
  for (const core::GraphEdge& e : out) have.insert({e.from, e.to});
  for (const auto& [root, kept] : touched) {
    const std::vector<KeyframeRef> chain(kept.begin(), kept.end());
    for (size_t i = 0; i + 1 < chain.size(); ++i) {
      const KeyframeRef& from = chain[i];
      const KeyframeRef& to = chain[i + 1];
      if (have.count({from, to}) || have.count({to, from})) continue;
      const bool same_session = from.session_id == to.session_id;
      core::GraphEdge e;
      e.kind = same_session ? core::EdgeKind::kOdometry : core::EdgeKind::kInterSession;
      e.from = from;
      e.to = to;
      e.T_from_to = pose.at(from).Inverse() * pose.at(to);
      e.information = same_session ? graph::OdometryInformation(e.T_from_to, o.odometry)
                                   : FlooredInformation(Eigen::Matrix<double, 6, 6>::Zero(), o);
      have.insert({from, to});
      out.push_back(e);
    }
  }
  return out;
}

Status ValidateInput(const MergeInput& input) {
  if (input.base_map == nullptr) return InvalidArgumentError("merge: no base map to align to");
  if (input.incoming.empty()) return InvalidArgumentError("merge: no incoming keyframes");
  if (!input.load_submap || !input.load_room_terrain) {
    return InvalidArgumentError("merge: terrain loaders missing");
  }
  std::set<KeyframeRef> seen;
  for (const MergeKeyframe& kf : input.base) seen.insert(kf.ref);
  for (const MergeKeyframe& kf : input.incoming) {
    if (!seen.insert(kf.ref).second) {
      return InvalidArgumentError("merge: keyframe " + std::to_string(kf.ref.session_id) + "/" +
                                  std::to_string(kf.ref.seq) +
                                  " is already part of the base version");
    }
    if (!core::IsFinite(kf.T_world_body) || !core::IsFinite(kf.T_world_body_odom)) {
      return InvalidArgumentError("merge: keyframe " + std::to_string(kf.ref.session_id) + "/" +
                                  std::to_string(kf.ref.seq) + " has a non-finite pose");
    }
    if (kf.words.size() != kf.features.size()) {
      return InvalidArgumentError("merge: keyframe words and features differ in number");
    }
  }
  return Status::Ok();
}

}  // namespace

Status MergeOptions::Validate() const {
  for (double v :
       {consensus_m, consensus_per_m, consensus_deg, consensus_deg_per_m, min_consensus_path_m,
        redundant_distance_m, redundant_angle_deg, redundant_height_m, room_match_m,
        change_threshold_m, change_flatness_m, max_change_m, change_max_above_body_m}) {
    if (!(v >= 0.0 && std::isfinite(v))) {
      return InvalidArgumentError("merge options: tolerances must be finite and >= 0");
    }
  }
  if (min_consensus_fixes < 2 || min_consensus_map_keyframes < 1) {
    return InvalidArgumentError("merge options: at least 2 fixes and 1 map keyframe");
  }
  for (double f : {min_consensus_fraction, max_rival_fraction, room_match_fraction}) {
    if (!(f >= 0.0 && f <= 1.0)) return InvalidArgumentError("merge options: fractions in [0, 1]");
  }
  if (!(min_sigma_m > 0.0 && min_sigma_deg > 0.0)) {
    return InvalidArgumentError("merge options: edge sigmas must be > 0");
  }
  if (min_change_cells < 1 || min_change_count < 1 || threads < 1) {
    return InvalidArgumentError(
        "merge options: min_change_cells, min_change_count and threads >= 1");
  }
  EXO_RETURN_IF_ERROR(odometry.Validate());
  EXO_RETURN_IF_ERROR(graph.Validate());
  return room_fusion.Validate();
}

StatusOr<MergeOutput> MergeIntoBase(const MergeInput& input, const MergeOptions& options,
                                    MergeReport* report_out) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_RETURN_IF_ERROR(ValidateInput(input));
  MergeOutput out;
  MergeReport& report = out.report;
  report.incoming_keyframes = input.incoming.size();
  auto fail = [&](const Status& status) {
    if (report_out != nullptr) *report_out = report;
    return status;
  };

  // 1-2. Relocalise and agree on one alignment.
  auto t0 = std::chrono::steady_clock::now();
  EXO_ASSIGN_OR_RETURN(std::vector<Fix> fixes,
                       RelocaliseIncoming(input, options, std::nullopt, {}, 0.0, 0.4));
  report.relocalised = fixes.size();
  std::vector<double> path_m(input.incoming.size(), 0.0);
  for (size_t i = 1; i < input.incoming.size(); ++i) {
    path_m[i] = path_m[i - 1] + (input.incoming[i].T_world_body.translation() -
                                 input.incoming[i - 1].T_world_body.translation())
                                    .norm();
  }
  StatusOr<Consensus> consensus = FindConsensus(input, fixes, path_m, options, &report);
  if (!consensus.ok()) return fail(consensus.status());
  // Guided pass: the keyframes without a fix again, against the map keyframes near their aligned
  // pose only; fixes that agree with the consensus join it.
  if (options.guided_pass) {
    std::vector<bool> fixed(input.incoming.size(), false);
    for (const Fix& f : fixes) fixed[f.incoming] = true;
    EXO_ASSIGN_OR_RETURN(
        std::vector<Fix> guided,
        RelocaliseIncoming(input, options, consensus->T_base_incoming, fixed, 0.4, 0.6));
    const SE3& A = consensus->T_base_incoming;
    for (const Fix& f : guided) {
      // The tolerance of a fix next to the consensus' nearest supporter along the path.
      double nearest = INFINITY;
      for (size_t k : consensus->inliers) {
        nearest = std::min(nearest, std::abs(path_m[fixes[k].incoming] - path_m[f.incoming]));
      }
      if (!Agrees(A, input.incoming[f.incoming].T_world_body, f.T_base_body, nearest, options)) {
        continue;
      }
      consensus->inliers.push_back(fixes.size());
      fixes.push_back(f);
      ++report.guided_fixes;
    }
  }
  report.relocalise_s = Seconds(t0);
  if (input.progress) input.progress("optimise", 0.6);

  // 3. The joint graph: base fixed, incoming aligned, their edges and the consensus fixes.
  t0 = std::chrono::steady_clock::now();
  std::map<KeyframeRef, SE3> pose;
  std::vector<graph::PoseGraphNode> nodes;
  for (const MergeKeyframe& kf : input.base) {
    pose[kf.ref] = kf.T_world_body;
    nodes.push_back({kf.ref, kf.T_world_body, true});
  }
  std::vector<graph::PoseGraphNode> incoming_odometry;
  for (const MergeKeyframe& kf : input.incoming) {
    nodes.push_back({kf.ref, consensus->T_base_incoming * kf.T_world_body, false});
    incoming_odometry.push_back({kf.ref, kf.T_world_body_odom, false});
  }
  for (const graph::PoseGraphNode& n : nodes) pose[n.keyframe] = n.T_world_body;
  std::vector<core::GraphEdge> edges;
  bool has_odometry = false;
  for (const core::GraphEdge& e : input.incoming_edges) {
    if (!pose.count(e.from) || !pose.count(e.to)) continue;  // Joins a keyframe not merged.
    has_odometry |= e.kind == core::EdgeKind::kOdometry;
    edges.push_back(e);
  }
  if (!has_odometry) {
    EXO_ASSIGN_OR_RETURN(std::vector<core::GraphEdge> odometry,
                         graph::MakeOdometryEdges(incoming_odometry, options.odometry));
    edges.insert(edges.end(), odometry.begin(), odometry.end());
  }
  const size_t first_inter_session = edges.size();
  for (size_t k : consensus->inliers) {
    const Fix& f = fixes[k];
    core::GraphEdge e;
    e.kind = core::EdgeKind::kInterSession;
    e.from = f.map_keyframe;
    e.to = input.incoming[f.incoming].ref;
    e.T_from_to = pose.at(f.map_keyframe).Inverse() * f.T_base_body;
    e.information = FlooredInformation(f.covariance, options);
    edges.push_back(e);
  }
  EXO_ASSIGN_OR_RETURN(graph::PoseGraphResult solved,
                       graph::OptimizePoseGraph(nodes, edges, options.graph));
  std::vector<core::GraphEdge> accepted;
  for (size_t i = 0; i < edges.size(); ++i) {
    if (!solved.edges[i].accepted) {
      report.inter_session_rejected += i >= first_inter_session ? 1 : 0;
      continue;
    }
    report.inter_session_edges += i >= first_inter_session ? 1 : 0;
    accepted.push_back(edges[i]);
  }
  for (const core::VersionContent::Pose& p : solved.poses) pose[p.keyframe] = p.T_world_body;
  report.optimise_s = Seconds(t0);
  if (input.progress) input.progress("select keyframes", 0.7);

  // 4. Bounded growth: absorb incoming keyframes whose place and view are already covered.
  struct Kept {
    KeyframeRef ref;
    Eigen::Vector3d p;
    Eigen::Vector2d view;
  };
  std::vector<Kept> kept;
  for (const MergeKeyframe& kf : input.base) {
    kept.push_back(
        {kf.ref, kf.T_world_body.translation(), ViewDirection(kf.T_world_body, kf.T_body_camera)});
  }
  const double cos_angle = std::cos(options.redundant_angle_deg * M_PI / 180.0);
  std::set<KeyframeRef> absorbed;
  out.absorbed = input.base_absorbed;
  for (const MergeKeyframe& kf : input.incoming) {
    const SE3& T = pose.at(kf.ref);
    out.incoming_poses.push_back({kf.ref, T});
    const Eigen::Vector3d p = T.translation();
    const Eigen::Vector2d view = ViewDirection(T, kf.T_body_camera);
    const Kept* anchor = nullptr;
    double best = INFINITY;
    for (const Kept& k : kept) {
      const double d = (k.p.head<2>() - p.head<2>()).norm();
      if (d <= options.redundant_distance_m && d < best &&
          std::abs(k.p.z() - p.z()) <= options.redundant_height_m &&
          k.view.dot(view) >= cos_angle) {
        best = d;
        anchor = &k;
      }
    }
    if (anchor != nullptr) {
      out.absorbed.push_back({kf.ref, anchor->ref, pose.at(anchor->ref).Inverse() * T, -1});
      absorbed.insert(kf.ref);
    } else {
      kept.push_back({kf.ref, p, view});
    }
  }
  report.absorbed = absorbed.size();
  report.kept = input.incoming.size() - absorbed.size();
  for (const MergeKeyframe& kf : input.base) out.content.poses.push_back({kf.ref, kf.T_world_body});
  for (const core::VersionContent::Pose& p : out.incoming_poses) {
    if (!absorbed.count(p.keyframe)) out.content.poses.push_back(p);
  }
  out.content.edges = input.base_edges;
  for (const core::GraphEdge& e : SparsifyEdges(accepted, pose, absorbed, options)) {
    out.content.edges.push_back(e);
  }

  // 5-6. Rooms and their terrain.
  t0 = std::chrono::steady_clock::now();
  if (input.progress) input.progress("rooms and terrain", 0.75);
  Status rooms = internal::MergeRoomsAndTerrain(input, options, pose, &out);
  if (!rooms.ok()) return fail(rooms);
  report.terrain_s = Seconds(t0);
  if (input.progress) input.progress("done", 1.0);
  if (report_out != nullptr) *report_out = report;
  return out;
}

}  // namespace exo::pipeline::merge
