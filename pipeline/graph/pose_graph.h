// Pose-graph optimisation (issue 7 item 1): keyframe poses as nodes, relative-pose constraints
// (core::GraphEdge: odometry, loop, inter-session) as edges, solved by Ceres with a robust loss on
// the edges that place recognition proposed, so that one wrong loop cannot bend the map.
//
// Residual of an edge from node a to node b, measured T_ab with information W (6x6, translation
// then rotation, in the tangent space of T_ab, as core/map_sink.h defines it):
//   E = T_ab^-1 * T_world_a^-1 * T_world_b,   r = [t(E); LogSO3(q(E))],   cost = r^T W r.
// r is the SE3 logarithm of E to first order (the exact log's translation is V^-1(phi) t(E), which
// differs from t(E) by O(|phi| |t(E)|)): simpler to differentiate, and equal to first order at a
// solution, where the errors are small.
// The chi-square of an edge is r^T W r at the solution, without the robust loss.
//
// Gauge: fixed nodes are held constant (e.g. a prior map's keyframes when a second session is
// merged in). Every connected component of the graph (over the edges in use) that holds no fixed
// node has its first node, in input order, held constant instead; with no fixed nodes and a
// connected graph that is the first node, returned at its input pose. (When rejecting an edge
// splits a component, the new part's first node is held where the previous solve put it.)
//
// Outlier rejection: after a solve, every loop and inter-session edge whose chi-square exceeds
// `outlier_chi2_gate` is marked rejected, and the graph is solved again without those edges
// (from the current poses), until no further edge is rejected or `max_rejection_rounds` is spent.
// A rejected edge is never re-admitted. Odometry edges are never rejected and carry no robust loss.
#ifndef EXO_PIPELINE_GRAPH_POSE_GRAPH_H_
#define EXO_PIPELINE_GRAPH_POSE_GRAPH_H_

#include <cstddef>
#include <vector>

#include "core/map_sink.h"
#include "core/se3.h"
#include "core/status.h"

namespace exo::pipeline::graph {

// 99.9% quantile of the chi-square distribution with 6 degrees of freedom: a correct edge with a
// correct information matrix exceeds it once in a thousand.
constexpr double kChi2Quantile999Dof6 = 22.458;

struct PoseGraphNode {
  core::KeyframeRef keyframe;  // Unique among the nodes.
  core::SE3 T_world_body;      // Initial guess (odometry, or the prior map's optimised pose).
  bool fixed = false;          // Held constant. Default: free.
};

struct PoseGraphOptions {
  // Cauchy loss rho(s) = c^2 log(1 + s / c^2) on loop and inter-session edges, s = r^T W r, with
  // c = robust_loss_scale (in standard deviations). A loop that odometry's own uncertainty between
  // its ends (sigma) can explain within about 2 c sigma pulls the graph into agreement; one much
  // further off is down-weighted to almost nothing and then caught by the gate. Default: 3.
  // 0 = no robust loss (plain least squares on every edge).
  double robust_loss_scale = 3.0;
  // Chi-square above which a loop or inter-session edge is rejected. Default: the 99.9% quantile
  // for 6 dof (22.458). +infinity disables rejection.
  double outlier_chi2_gate = kChi2Quantile999Dof6;
  // Solve-and-reject rounds after the first solve. Default: 3. 0 = never reject.
  int max_rejection_rounds = 3;
  // Levenberg-Marquardt iterations per solve. Default: 100.
  int max_iterations = 100;
  // Relative cost change at which a solve has converged. Default: 1e-9.
  double function_tolerance = 1e-9;
  int num_threads = 1;  // Threads for Jacobian evaluation and the linear solver. Default: 1.

  // Scale >= 0 and finite; gate > 0 (may be +infinity); rounds >= 0; iterations >= 1;
  // tolerance > 0; threads >= 1.
  Status Validate() const;
};

// The outcome of one input edge.
struct PoseGraphEdgeResult {
  bool accepted = true;  // False: rejected by the gate and left out of the final solve.
  double chi2 = 0.0;     // r^T W r at the final poses (also for rejected edges).
};

struct PoseGraphResult {
  // Optimised poses, in the order of the input nodes (fixed and gauge nodes unchanged).
  std::vector<core::VersionContent::Pose> poses;
  std::vector<PoseGraphEdgeResult> edges;  // In the order of the input edges.
  size_t rejected_edges = 0;
  // Ceres cost (1/2 the sum of the robustified chi-squares) at the initial poses with all edges,
  // and at the final poses with the accepted edges.
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int solves = 0;             // 1 + rejection rounds that re-solved.
  int iterations = 0;         // Levenberg-Marquardt iterations over all solves.
  bool converged = false;     // The last solve met a tolerance (not the iteration limit).
  double solve_time_s = 0.0;  // Wall time of the whole call.
};

// Optimises the graph. Fails with InvalidArgument, naming the node or edge index, on: a duplicate
// keyframe, a non-finite pose, an edge naming an unknown node or the same node at both ends, a
// non-finite measurement, or an information matrix that is not finite, symmetric (to 1e-9
// relative) and positive definite; with InvalidArgument on invalid options; with Internal when
// Ceres reports an unusable solution. Empty `nodes` (and edges) gives an empty result.
// Thread-safe: no shared state.
StatusOr<PoseGraphResult> OptimizePoseGraph(const std::vector<PoseGraphNode>& nodes,
                                            const std::vector<core::GraphEdge>& edges,
                                            const PoseGraphOptions& options = {});

// The residual r of the header for one edge at the given poses (unwhitened), for tests and
// diagnostics.
core::Vector6d EdgeResidual(const core::SE3& T_from_to_measured, const core::SE3& T_world_from,
                            const core::SE3& T_world_to);

}  // namespace exo::pipeline::graph

#endif  // EXO_PIPELINE_GRAPH_POSE_GRAPH_H_
