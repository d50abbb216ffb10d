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
  EXO_ASSIGN_OR_RETURN(TruthAlignment fit, FitMapToTruth(in_map, in_truth, false));
  fit.basis = "keyframes";
  fit.sources = std::move(alignment.sources);
  return fit;
}

namespace {

// Umeyama's rigid fit of the pairs selected by `use` (truth <- map); the residual per pair.
core::SE3 FitRigid(const std::vector<Eigen::Vector3d>& in_map,
                   const std::vector<Eigen::Vector3d>& in_truth, const std::vector<bool>& use,
                   std::vector<double>* residuals) {
  const auto n = static_cast<Eigen::Index>(std::count(use.begin(), use.end(), true));
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (size_t i = 0, c = 0; i < in_map.size(); ++i) {
    if (!use[i]) continue;
    src.col(static_cast<Eigen::Index>(c)) = in_map[i];
    dst.col(static_cast<Eigen::Index>(c++)) = in_truth[i];
  }
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, false);
  const core::SE3 T_truth_map(Eigen::Quaterniond(Eigen::Matrix3d(T.topLeftCorner<3, 3>())),
                              T.topRightCorner<3, 1>());
  residuals->clear();
  for (size_t i = 0; i < in_map.size(); ++i) {
    residuals->push_back((T_truth_map * in_map[i] - in_truth[i]).norm());
  }
  return T_truth_map;
}

}  // namespace

StatusOr<TruthAlignment> FitMapToTruth(const std::vector<Eigen::Vector3d>& in_map,
                                       const std::vector<Eigen::Vector3d>& in_truth, bool robust) {
  if (in_map.size() != in_truth.size() || in_map.size() < 3) {
    return InvalidArgumentError("a rigid fit needs 3 or more pairs of positions");
  }
  std::vector<bool> use(in_map.size(), true);
  std::vector<double> residuals;
  core::SE3 T_truth_map = FitRigid(in_map, in_truth, use, &residuals);
  if (robust) {
    std::vector<double> sorted = residuals;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double limit = std::max(0.10, 3.0 * sorted[sorted.size() / 2]);
    for (size_t i = 0; i < use.size(); ++i) use[i] = residuals[i] <= limit;
    if (std::count(use.begin(), use.end(), true) >= 3) {
      T_truth_map = FitRigid(in_map, in_truth, use, &residuals);
    }
  }
  TruthAlignment alignment;
  alignment.basis = "fixes";
  double sq = 0.0;
  for (size_t i = 0; i < use.size(); ++i) {
    if (!use[i]) continue;
    sq += residuals[i] * residuals[i];
    ++alignment.pairs;
  }
  alignment.rms_m = std::sqrt(sq / static_cast<double>(alignment.pairs));
  alignment.T_map_truth = T_truth_map.Inverse();
  return alignment;
}

}  // namespace exo::cli
