// Odometry edges of the pose graph: one edge between each pair of consecutive keyframes of a
// session, measuring their relative odometry pose, with an information matrix from a drift model.
//
// Drift model, per edge of length d = |t(T_from_to)| [m] turning by theta = angle(T_from_to)
// [rad], the same standard deviation on each axis and no correlations:
//   sigma_translation [m]   = translation_sigma_m + translation_sigma_per_m * d
//   sigma_rotation    [rad] = rotation_sigma_rad + rotation_sigma_per_m * d
//                             + rotation_sigma_per_rad * theta
//   information = diag(1/sigma_t^2 (x3), 1/sigma_r^2 (x3)), translation then rotation.
// The edges' errors are independent, so over n evenly spaced keyframes the chain's sigma grows
// with sqrt(n): with keyframes every s metres, the drift per metre the model implies is about
// sigma_t(s) / sqrt(s) (default at s = 0.3 m: 0.014 m per edge, ~0.026 m per metre).
#ifndef EXO_PIPELINE_GRAPH_ODOMETRY_EDGES_H_
#define EXO_PIPELINE_GRAPH_ODOMETRY_EDGES_H_

#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "core/map_sink.h"
#include "core/se3.h"
#include "core/status.h"
#include "pipeline/graph/pose_graph.h"

namespace exo::pipeline::graph {

// Defaults lie between our odometry on the simulator (RPE over 1 m: 0.004 m / 0.15 degrees,
// BENCHMARKS.md "Odometry (issue 5)") and on real data (7-Scenes RedKitchen RGB-D: 0.08 m /
// 4.5 degrees over 1 m; the paper's OpenVINS on H2: 0.06 m / 3.45 degrees), so that the drift of
// real recordings stays within about 3 sigma of the model and loop closures are not rejected as
// outliers. Tighten them for a rig whose drift is known to be smaller.
struct OdometryEdgeOptions {
  double translation_sigma_m = 0.005;                // Per edge [m]. Default: 5 mm.
  double translation_sigma_per_m = 0.03;             // Per metre of the edge [m/m]. Default: 3%.
  double rotation_sigma_rad = 0.1 * M_PI / 180.0;    // Per edge [rad]. Default: 0.1 degrees.
  double rotation_sigma_per_m = 1.0 * M_PI / 180.0;  // Per metre [rad/m]. Default: 1 degree/m.
  double rotation_sigma_per_rad = 0.02;              // Per radian turned [rad/rad]. Default: 2%.

  // All finite; the per-edge terms > 0 (a zero-length edge keeps a finite information), the
  // others >= 0.
  Status Validate() const;
};

// The model's information for an edge measuring T_from_to. Options must be valid.
Eigen::Matrix<double, 6, 6> OdometryInformation(const core::SE3& T_from_to,
                                                const OdometryEdgeOptions& options = {});

// Edges kOdometry from each node to the next one of the same session, in input order (nodes of
// other sessions in between do not break the chain), T_from_to = T_world_from^-1 T_world_to of
// their poses, which should be the odometry poses. `fixed` is ignored. Fails with
// InvalidArgument on invalid options or a non-finite pose (naming the node).
StatusOr<std::vector<core::GraphEdge>> MakeOdometryEdges(const std::vector<PoseGraphNode>& nodes,
                                                         const OdometryEdgeOptions& options = {});

}  // namespace exo::pipeline::graph

#endif  // EXO_PIPELINE_GRAPH_ODOMETRY_EDGES_H_
