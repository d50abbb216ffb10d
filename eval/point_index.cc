#include "eval/point_index.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace exo::eval {

uint64_t PointIndex::Key(int64_t x, int64_t y, int64_t z) {
  // 21 bits per axis (+-10^6 voxels: +-50 km at 5 cm), offset to be non-negative.
  constexpr int64_t kOffset = int64_t{1} << 20;
  constexpr uint64_t kMask = (uint64_t{1} << 21) - 1;
  return (static_cast<uint64_t>(x + kOffset) & kMask) << 42 |
         (static_cast<uint64_t>(y + kOffset) & kMask) << 21 |
         (static_cast<uint64_t>(z + kOffset) & kMask);
}

Eigen::Vector3i PointIndex::VoxelOf(const Eigen::Vector3f& p) const {
  return {static_cast<int>(std::floor(p.x() / voxel_m_)),
          static_cast<int>(std::floor(p.y() / voxel_m_)),
          static_cast<int>(std::floor(p.z() / voxel_m_))};
}

PointIndex::PointIndex(const std::vector<Eigen::Vector3f>& points, double voxel_m)
    : voxel_m_(voxel_m) {
  std::vector<std::pair<uint64_t, uint32_t>> keyed;
  keyed.reserve(points.size());
  for (size_t k = 0; k < points.size(); ++k) {
    if (!points[k].allFinite()) continue;
    const Eigen::Vector3i v = VoxelOf(points[k]);
    keyed.emplace_back(Key(v.x(), v.y(), v.z()), static_cast<uint32_t>(k));
  }
  std::sort(keyed.begin(), keyed.end());
  points_.reserve(keyed.size());
  for (size_t k = 0; k < keyed.size(); ++k) {
    points_.push_back(points[keyed[k].second]);
    if (k == 0 || keyed[k].first != keyed[k - 1].first) {
      buckets_[keyed[k].first] = {static_cast<uint32_t>(k), static_cast<uint32_t>(k)};
    }
    buckets_[keyed[k].first].second = static_cast<uint32_t>(k + 1);
  }
}

double PointIndex::NearestDistance(const Eigen::Vector3f& query, double max_distance_m) const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (points_.empty() || !query.allFinite() || !(max_distance_m >= 0)) return kInf;
  const Eigen::Vector3i c = VoxelOf(query);
  double best_sq = kInf;
  // A point in a voxel of Chebyshev ring r around the query's voxel is at least (r - 1) voxels
  // away; after ring r every unvisited point is farther than r * voxel.
  const int max_ring = static_cast<int>(std::ceil(max_distance_m / voxel_m_)) + 1;
  for (int r = 0; r <= max_ring; ++r) {
    for (int dx = -r; dx <= r; ++dx) {
      for (int dy = -r; dy <= r; ++dy) {
        const bool on_face = std::abs(dx) == r || std::abs(dy) == r;
        // Inside the shell only the two z faces are new.
        for (int dz = -r; dz <= r; dz += (on_face || r == 0) ? 1 : 2 * r) {
          const auto it = buckets_.find(Key(c.x() + dx, c.y() + dy, c.z() + dz));
          if (it == buckets_.end()) continue;
          for (uint32_t k = it->second.first; k < it->second.second; ++k) {
            best_sq = std::min(best_sq, static_cast<double>((points_[k] - query).squaredNorm()));
          }
        }
      }
    }
    const double reach = r * voxel_m_;
    if (best_sq <= reach * reach) break;
  }
  const double best = std::sqrt(best_sq);
  return best <= max_distance_m ? best : kInf;
}

}  // namespace exo::eval
