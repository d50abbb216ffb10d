// Nearest-neighbour distance queries over a large static point cloud (a ground-truth scan of
// millions of points) through a uniform voxel hash: points are bucketed by the cube of side
// `voxel_m` containing them, and a query searches shells of voxels around its own outwards until
// no unvisited voxel can hold a closer point. Exact (not approximate) within the search radius.
#ifndef EXO_EVAL_POINT_INDEX_H_
#define EXO_EVAL_POINT_INDEX_H_

#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace exo::eval {

class PointIndex {
 public:
  // Non-finite points are dropped. voxel_m > 0 is a programmer precondition; about the typical
  // query distance works best (the simulator's 2-5 cm point spacing: 5 cm). Default: 5 cm.
  explicit PointIndex(const std::vector<Eigen::Vector3f>& points, double voxel_m = 0.05);

  size_t size() const { return points_.size(); }
  double voxel_m() const { return voxel_m_; }

  // Euclidean distance [m] from `query` to the nearest indexed point, or +infinity when no point
  // lies within `max_distance_m` (the search stops there) or the index is empty. Thread-safe.
  double NearestDistance(const Eigen::Vector3f& query, double max_distance_m) const;

 private:
  static uint64_t Key(int64_t x, int64_t y, int64_t z);
  Eigen::Vector3i VoxelOf(const Eigen::Vector3f& p) const;

  double voxel_m_;
  std::vector<Eigen::Vector3f> points_;                                  // Sorted by voxel key.
  std::unordered_map<uint64_t, std::pair<uint32_t, uint32_t>> buckets_;  // [begin, end).
};

}  // namespace exo::eval

#endif  // EXO_EVAL_POINT_INDEX_H_
