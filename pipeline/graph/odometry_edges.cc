#include "pipeline/graph/odometry_edges.h"

#include <cmath>
#include <map>
#include <string>

namespace exo::pipeline::graph {

Status OdometryEdgeOptions::Validate() const {
  auto check = [](double v, const char* name, bool positive) {
    if (!std::isfinite(v) || v < 0.0 || (positive && v == 0.0)) {
      return InvalidArgumentError(std::string("odometry edges: ") + name + " must be finite and " +
                                  (positive ? "> 0" : ">= 0"));
    }
    return Status::Ok();
  };
  EXO_RETURN_IF_ERROR(check(translation_sigma_m, "translation_sigma_m", true));
  EXO_RETURN_IF_ERROR(check(translation_sigma_per_m, "translation_sigma_per_m", false));
  EXO_RETURN_IF_ERROR(check(rotation_sigma_rad, "rotation_sigma_rad", true));
  EXO_RETURN_IF_ERROR(check(rotation_sigma_per_m, "rotation_sigma_per_m", false));
  EXO_RETURN_IF_ERROR(check(rotation_sigma_per_rad, "rotation_sigma_per_rad", false));
  return Status::Ok();
}

Eigen::Matrix<double, 6, 6> OdometryInformation(const core::SE3& T_from_to,
                                                const OdometryEdgeOptions& options) {
  const double distance_m = T_from_to.translation().norm();
  const double angle_rad = core::RotationAngle(T_from_to.rotation());
  const double sigma_t = options.translation_sigma_m + options.translation_sigma_per_m * distance_m;
  const double sigma_r = options.rotation_sigma_rad + options.rotation_sigma_per_m * distance_m +
                         options.rotation_sigma_per_rad * angle_rad;
  core::Vector6d diagonal;
  diagonal.head<3>().setConstant(1.0 / (sigma_t * sigma_t));
  diagonal.tail<3>().setConstant(1.0 / (sigma_r * sigma_r));
  return diagonal.asDiagonal();
}

StatusOr<std::vector<core::GraphEdge>> MakeOdometryEdges(const std::vector<PoseGraphNode>& nodes,
                                                         const OdometryEdgeOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  std::map<int64_t, size_t> last_of_session;
  std::vector<core::GraphEdge> edges;
  for (size_t i = 0; i < nodes.size(); ++i) {
    const core::SE3& T = nodes[i].T_world_body;
    if (!T.translation().allFinite() || !T.rotation().coeffs().allFinite()) {
      return InvalidArgumentError("odometry edges: node " + std::to_string(i) + " (" +
                                  std::to_string(nodes[i].keyframe.session_id) + "/" +
                                  std::to_string(nodes[i].keyframe.seq) + "): pose not finite");
    }
    const auto [last, first] = last_of_session.try_emplace(nodes[i].keyframe.session_id, i);
    if (first) continue;
    const PoseGraphNode& from = nodes[last->second];
    core::GraphEdge edge;
    edge.kind = core::EdgeKind::kOdometry;
    edge.from = from.keyframe;
    edge.to = nodes[i].keyframe;
    edge.T_from_to = from.T_world_body.Inverse() * T;
    edge.information = OdometryInformation(edge.T_from_to, options);
    edges.push_back(edge);
    last->second = i;
  }
  return edges;
}

}  // namespace exo::pipeline::graph
