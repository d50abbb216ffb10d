#include "pipeline/terrain/room_fusion.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "pipeline/terrain/elevation_map.h"
#include "pipeline/terrain/traversability.h"

namespace exo::pipeline::terrain {
namespace {

struct Placement {
  Eigen::Matrix2d R;  // Node heading.
  Eigen::Vector2d t;  // Node position.
  double z = 0;       // Node height.
};

Placement Place(const core::SE3& T_map_node) {
  const core::SE3 T = GravityAligned(T_map_node);
  return {T.RotationMatrix().topLeftCorner<2, 2>(), T.translation().head<2>(), T.translation().z()};
}

}  // namespace

Status RoomFusionOptions::Validate() const {
  if (!(resolution_m == 0.0 || (resolution_m >= 0.005 && resolution_m <= 1.0))) {
    return InvalidArgumentError("fusion resolution must be 0 (the submaps') or in [0.005, 1] m");
  }
  if (!(max_variance_m2 > 0)) return InvalidArgumentError("max variance must be > 0");
  if (min_count < 1) return InvalidArgumentError("min count must be >= 1");
  return Status::Ok();
}

StatusOr<core::GridMap> FuseSubmaps(const std::vector<PlacedSubmap>& submaps,
                                    const RoomFusionOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (submaps.empty()) return InvalidArgumentError("no submaps to fuse");
  for (const PlacedSubmap& s : submaps) {
    if (s.submap == nullptr || !s.submap->HasLayer(kElevation)) {
      return InvalidArgumentError("a submap has no elevation layer");
    }
  }
  const double res =
      options.resolution_m > 0 ? options.resolution_m : submaps.front().submap->resolution_m();
  const float max_var = static_cast<float>(options.max_variance_m2);
  const auto valid = [&](const core::GridMap& g, int i, int j) {
    const float h = g.layer(kElevation)(i, j);
    if (!std::isfinite(h)) return false;
    if (!g.HasLayer(kVariance)) return true;
    const float v = g.layer(kVariance)(i, j);
    return !(v > max_var);  // NaN variance: accepted (no variance known).
  };

  // Extent: the placed corners of each submap's valid cells.
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  std::vector<Placement> placements;
  std::vector<Eigen::Vector4i> valid_box;  // i0, j0, i1, j1 (inclusive); i0 > i1 when none.
  for (const PlacedSubmap& s : submaps) {
    const core::GridMap& g = *s.submap;
    Eigen::Vector4i box(g.size_x(), g.size_y(), -1, -1);
    for (int i = 0; i < g.size_x(); ++i) {
      for (int j = 0; j < g.size_y(); ++j) {
        if (!valid(g, i, j)) continue;
        box = Eigen::Vector4i(std::min(box[0], i), std::min(box[1], j), std::max(box[2], i),
                              std::max(box[3], j));
      }
    }
    placements.push_back(Place(s.T_map_node));
    valid_box.push_back(box);
    if (box[0] > box[2]) continue;
    const Placement& p = placements.back();
    const double r = g.resolution_m();
    for (int corner = 0; corner < 4; ++corner) {
      const Eigen::Vector2d local(g.origin_m().x() + r * (corner & 1 ? box[2] + 1 : box[0]),
                                  g.origin_m().y() + r * (corner & 2 ? box[3] + 1 : box[1]));
      const Eigen::Vector2d w = p.t + p.R * local;
      lo = lo.cwiseMin(w);
      hi = hi.cwiseMax(w);
    }
  }
  if (!(lo.x() <= hi.x())) return FailedPreconditionError("no submap has a valid cell");
  const Eigen::Vector2d origin((lo / res).array().floor() * res);
  const int nx = static_cast<int>(std::ceil((hi.x() - origin.x()) / res));
  const int ny = static_cast<int>(std::ceil((hi.y() - origin.y()) / res));
  EXO_ASSIGN_OR_RETURN(core::GridMap fused,
                       core::GridMap::Create(res, std::max(nx, 1), std::max(ny, 1), origin));

  // Every (fused cell, height) sample: each fused cell inside a submap's placed valid box looks
  // up the submap cell under its centre.
  struct Sample {
    uint32_t cell;
    float height;
  };
  std::vector<Sample> samples;
  for (size_t k = 0; k < submaps.size(); ++k) {
    const core::GridMap& g = *submaps[k].submap;
    const Eigen::Vector4i& box = valid_box[k];
    if (box[0] > box[2]) continue;
    const Placement& p = placements[k];
    const double r = g.resolution_m();
    Eigen::Vector2d blo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector2d bhi = -blo;
    for (int corner = 0; corner < 4; ++corner) {
      const Eigen::Vector2d local(g.origin_m().x() + r * (corner & 1 ? box[2] + 1 : box[0]),
                                  g.origin_m().y() + r * (corner & 2 ? box[3] + 1 : box[1]));
      const Eigen::Vector2d w = p.t + p.R * local;
      blo = blo.cwiseMin(w);
      bhi = bhi.cwiseMax(w);
    }
    const int i0 = std::max(0, static_cast<int>(std::floor((blo.x() - origin.x()) / res)));
    const int i1 = std::min(fused.size_x() - 1, static_cast<int>((bhi.x() - origin.x()) / res));
    const int j0 = std::max(0, static_cast<int>(std::floor((blo.y() - origin.y()) / res)));
    const int j1 = std::min(fused.size_y() - 1, static_cast<int>((bhi.y() - origin.y()) / res));
    const core::GridMap::Layer& h = g.layer(kElevation);
    const Eigen::Matrix2d Rt = p.R.transpose();
    const float z0 = static_cast<float>(p.z);
    for (int i = i0; i <= i1; ++i) {
      for (int j = j0; j <= j1; ++j) {
        const Eigen::Vector2d local = Rt * (fused.CellCenter({i, j}) - p.t) - g.origin_m();
        const int si = static_cast<int>(std::floor(local.x() / r));
        const int sj = static_cast<int>(std::floor(local.y() / r));
        if (si < box[0] || si > box[2] || sj < box[1] || sj > box[3] || !valid(g, si, sj)) continue;
        samples.push_back({static_cast<uint32_t>(j * fused.size_x() + i), h(si, sj) + z0});
      }
    }
  }

  // Counting sort by cell, then the median of each cell's run.
  const size_t cells = static_cast<size_t>(fused.size_x()) * fused.size_y();
  std::vector<uint32_t> start(cells + 1, 0);
  for (const Sample& s : samples) ++start[s.cell + 1];
  for (size_t c = 0; c < cells; ++c) start[c + 1] += start[c];
  std::vector<float> heights(samples.size());
  {
    std::vector<uint32_t> next(start.begin(), start.end() - 1);
    for (const Sample& s : samples) heights[next[s.cell]++] = s.height;
  }
  fused.AddLayer(kElevation);
  fused.AddLayer(kCount, 0.0f);
  core::GridMap::Layer& out = fused.layer(kElevation);
  core::GridMap::Layer& count = fused.layer(kCount);
  for (size_t c = 0; c < cells; ++c) {
    const uint32_t n = start[c + 1] - start[c];
    const int i = static_cast<int>(c % fused.size_x());
    const int j = static_cast<int>(c / fused.size_x());
    count(i, j) = static_cast<float>(n);
    if (n < static_cast<uint32_t>(options.min_count)) continue;
    float* run = heights.data() + start[c];
    std::nth_element(run, run + n / 2, run + n);
    out(i, j) = run[n / 2];
  }
  return fused;
}

}  // namespace exo::pipeline::terrain
