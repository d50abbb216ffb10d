#include "clients/cli/truth_alignment.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "core/trajectory.h"
#include "storage/map_store.h"

namespace exo::cli {

nlohmann::json TruthAlignment::ToJson() const {
  return {{"basis", basis}, {"pairs", pairs}, {"rms_m", rms_m}, {"sources", sources}};
}

StatusOr<TruthAlignment> AlignMapToTruth(storage::MapStore* store, int64_t map_id,
                                         int64_t version_id, const pipeline::Sequence& query) {
  EXO_ASSIGN_OR_RETURN(std::vector<storage::KeyframeRecord> keyframes,
                       store->ListKeyframes(map_id, version_id));
  // Each session's ground truth, read once: the query's own, or its recording's when at hand.
  std::map<int64_t, std::optional<core::Trajectory>> truth;
  TruthAlignment alignment;
  std::vector<Eigen::Vector3d> in_map, in_truth;
  for (const storage::KeyframeRecord& k : keyframes) {
    auto it = truth.find(k.session_id);
    if (it == truth.end()) {
      std::optional<core::Trajectory> gt;
      StatusOr<storage::SessionRecord> session = store->GetSession(k.session_id);
      const std::string source = session.ok() ? session->info.source : std::string();
      std::error_code ec;
      if (!source.empty() && std::filesystem::weakly_canonical(source, ec) ==
                                 std::filesystem::weakly_canonical(query.root, ec)) {
        gt = query.groundtruth;
      } else if (!source.empty() && std::filesystem::is_directory(source, ec)) {
        if (StatusOr<pipeline::Sequence> recording = pipeline::OpenSequence(source);
            recording.ok()) {
          gt = recording->groundtruth;
        }
      }
      if (gt && gt->empty()) gt.reset();
      if (gt) alignment.sources.push_back(source);
      it = truth.emplace(k.session_id, std::move(gt)).first;
    }
    if (!it->second) continue;
    StatusOr<core::SE3> T_truth_body = core::InterpolatePose(*it->second, k.timestamp_s);
    if (!T_truth_body.ok()) continue;
    in_map.push_back(k.T_world_body.translation());
    in_truth.push_back(T_truth_body->translation());
  }
  if (in_map.size() < 3) {
    return NotFoundError(
        alignment.sources.empty()
            ? "no session of the map version was recorded from a folder at hand with ground truth"
            : "fewer than 3 keyframes of the map version lie within their recording's ground "
              "truth");
  }
  EXO_ASSIGN_OR_RETURN(TruthAlignment fit, FitMapToTruth(in_map, in_truth));
  fit.basis = "keyframes";
  fit.sources = std::move(alignment.sources);
  return fit;
}

StatusOr<TruthAlignment> FitMapToTruth(const std::vector<Eigen::Vector3d>& in_map,
                                       const std::vector<Eigen::Vector3d>& in_truth) {
  if (in_map.size() != in_truth.size() || in_map.size() < 3) {
    return InvalidArgumentError("a rigid fit needs 3 or more pairs of positions");
  }
  Eigen::Matrix3Xd src(3, static_cast<Eigen::Index>(in_map.size()));
  Eigen::Matrix3Xd dst(3, static_cast<Eigen::Index>(in_map.size()));
  for (size_t i = 0; i < in_map.size(); ++i) {
    src.col(static_cast<Eigen::Index>(i)) = in_map[i];
    dst.col(static_cast<Eigen::Index>(i)) = in_truth[i];
  }
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, false);  // truth <- map
  const core::SE3 T_truth_map(Eigen::Quaterniond(Eigen::Matrix3d(T.topLeftCorner<3, 3>())),
                              T.topRightCorner<3, 1>());
  TruthAlignment alignment;
  alignment.basis = "keyframes";
  double sq = 0.0;
  for (size_t i = 0; i < in_map.size(); ++i) {
    sq += (T_truth_map * in_map[i] - in_truth[i]).squaredNorm();
  }
  alignment.pairs = in_map.size();
  alignment.rms_m = std::sqrt(sq / static_cast<double>(in_map.size()));
  alignment.T_map_truth = T_truth_map.Inverse();
  return alignment;
}

StatusOr<TruthAlignment> FitFixesToTruth(
    const std::vector<std::pair<core::SE3, core::SE3>>& fix_and_truth) {
  if (fix_and_truth.size() < 3) {
    return InvalidArgumentError("an alignment by fixes needs 3 or more of them");
  }
  std::vector<core::SE3> estimates;  // T_map_truth, one per fix.
  for (const auto& [T_map_body, T_truth_body] : fix_and_truth) {
    estimates.push_back(T_map_body * T_truth_body.Inverse());
  }
  const auto agree = [](const core::SE3& a, const core::SE3& b) {
    const core::SE3 d = a.Inverse() * b;
    return d.translation().norm() <= 0.10 && core::RotationAngle(d.rotation()) <= 5.0 * M_PI / 180;
  };
  // The estimate the most others agree with, then the mean of those.
  size_t best = 0, best_support = 0;
  for (size_t i = 0; i < estimates.size(); ++i) {
    size_t support = 0;
    for (const core::SE3& other : estimates) support += agree(estimates[i], other) ? 1 : 0;
    if (support > best_support) {
      best = i;
      best_support = support;
    }
  }
  Eigen::Vector4d q_sum = Eigen::Vector4d::Zero();
  Eigen::Vector3d t_sum = Eigen::Vector3d::Zero();
  const Eigen::Quaterniond& q_ref = estimates[best].rotation();
  std::vector<size_t> used;
  for (size_t i = 0; i < estimates.size(); ++i) {
    if (!agree(estimates[best], estimates[i])) continue;
    Eigen::Quaterniond q = estimates[i].rotation();
    if (q.dot(q_ref) < 0) q.coeffs() = -q.coeffs();  // One hemisphere, for the mean.
    q_sum += q.coeffs();
    t_sum += estimates[i].translation();
    used.push_back(i);
  }
  Eigen::Quaterniond q_mean;
  q_mean.coeffs() = q_sum.normalized();
  const core::SE3 T_map_truth(q_mean, t_sum / static_cast<double>(used.size()));
  TruthAlignment alignment;
  alignment.basis = "fixes";
  alignment.pairs = used.size();
  double sq = 0.0;
  for (size_t i : used) {
    const auto& [T_map_body, T_truth_body] = fix_and_truth[i];
    sq += ((T_map_truth * T_truth_body).translation() - T_map_body.translation()).squaredNorm();
  }
  alignment.rms_m = std::sqrt(sq / static_cast<double>(used.size()));
  alignment.T_map_truth = T_map_truth;
  return alignment;
}

}  // namespace exo::cli
