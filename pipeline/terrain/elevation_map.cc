#include "pipeline/terrain/elevation_map.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "pipeline/terrain/traversability.h"

namespace exo::pipeline::terrain {
namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
}  // namespace

Status ElevationMapOptions::Validate() const {
  if (!(resolution_m >= 0.005 && resolution_m <= 1.0)) {
    return InvalidArgumentError("elevation map resolution must be in [0.005, 1] m");
  }
  if (!(length_m >= 4 * resolution_m && length_m / resolution_m <= 4000)) {
    return InvalidArgumentError("elevation map length must span 4 to 4000 cells");
  }
  if (!(mahalanobis_threshold > 0))
    return InvalidArgumentError("mahalanobis threshold must be > 0");
  if (!(multi_height_noise_m2 >= 0)) return InvalidArgumentError("multi-height noise must be >= 0");
  if (!(min_variance_m2 > 0 && max_variance_m2 > min_variance_m2)) {
    return InvalidArgumentError("variance bounds must satisfy 0 < min < max");
  }
  return Status::Ok();
}

ElevationMap::ElevationMap(const ElevationMapOptions& options)
    : options_(options),
      n_(static_cast<int>(std::lround(options.length_m / options.resolution_m))),
      cells_(static_cast<size_t>(n_) * n_, Cell{kNaN, kNaN, 0}) {
  start_x_ = -n_ / 2;
  start_y_ = -n_ / 2;
}

int64_t ElevationMap::GlobalIndex(double v) const {
  return static_cast<int64_t>(std::floor(v / options_.resolution_m));
}

int ElevationMap::Wrap(int64_t g) const {
  const int64_t m = g % n_;
  return static_cast<int>(m < 0 ? m + n_ : m);
}

void ElevationMap::Clear() { std::fill(cells_.begin(), cells_.end(), Cell{kNaN, kNaN, 0}); }

void ElevationMap::MoveTo(const Eigen::Vector2d& center_xy) {
  const int64_t new_x = GlobalIndex(center_xy.x()) - n_ / 2;
  const int64_t new_y = GlobalIndex(center_xy.y()) - n_ / 2;
  const int64_t dx = new_x - start_x_;
  const int64_t dy = new_y - start_y_;
  if (std::abs(dx) >= n_ || std::abs(dy) >= n_) {
    Clear();
  } else {
    // Rows (x indices) that left: [start_x_, new_x) when moving up, [new_x + n, start_x_ + n)
    // when moving down; the same buffer rows are where the entering cells go.
    const int64_t x_from = dx > 0 ? start_x_ : new_x + n_;
    for (int64_t g = x_from; g < x_from + std::abs(dx); ++g) {
      Cell* row = &cells_[static_cast<size_t>(Wrap(g)) * n_];
      std::fill(row, row + n_, Cell{kNaN, kNaN, 0});
    }
    const int64_t y_from = dy > 0 ? start_y_ : new_y + n_;
    for (int64_t g = y_from; g < y_from + std::abs(dy); ++g) {
      const int col = Wrap(g);
      for (int r = 0; r < n_; ++r) cells_[static_cast<size_t>(r) * n_ + col] = Cell{kNaN, kNaN, 0};
    }
  }
  start_x_ = new_x;
  start_y_ = new_y;
}

size_t ElevationMap::AddScan(const std::vector<HeightMeasurement>& measurements, float ceiling_z) {
  ++scan_;
  const double inv_res = 1.0 / options_.resolution_m;
  const float threshold2 =
      static_cast<float>(options_.mahalanobis_threshold * options_.mahalanobis_threshold);
  const float min_var = static_cast<float>(options_.min_variance_m2);
  const float max_var = static_cast<float>(options_.max_variance_m2);
  const float multi = static_cast<float>(options_.multi_height_noise_m2);
  size_t used = 0;
  for (const HeightMeasurement& m : measurements) {
    const int64_t gx = static_cast<int64_t>(std::floor(m.x * inv_res));
    const int64_t gy = static_cast<int64_t>(std::floor(m.y * inv_res));
    if (!InWindow(gx, gy)) continue;
    ++used;
    Cell& c = cells_[static_cast<size_t>(Wrap(gx)) * n_ + Wrap(gy)];
    const float var_z = std::clamp(m.variance, min_var, max_var);
    if (c.scan == 0 || c.height > ceiling_z) {
      c = Cell{m.z, var_z, scan_};
      continue;
    }
    const float innovation = m.z - c.height;
    // The innovation's variance is the cell's plus the measurement's (elevation_mapping uses the
    // cell's alone, which after a few fused points of one scan rejects the scan's own noise).
    if (innovation * innovation > threshold2 * (c.variance + var_z)) {
      if (innovation > 0) {
        c = Cell{m.z, var_z, scan_};  // Clearly higher: a new top surface.
      } else if (c.scan != scan_) {
        c.variance = std::min(c.variance + multi, max_var);  // Clearly lower, later scan.
      }
      continue;
    }
    const float sum = c.variance + var_z;
    c.height = (c.variance * m.z + var_z * c.height) / sum;
    c.variance = std::max(c.variance * var_z / sum, min_var);
    c.scan = scan_;
  }
  return used;
}

const ElevationMap::Cell* ElevationMap::Find(const Eigen::Vector2d& xy) const {
  const int64_t gx = GlobalIndex(xy.x());
  const int64_t gy = GlobalIndex(xy.y());
  if (!InWindow(gx, gy)) return nullptr;
  const Cell& c = cells_[static_cast<size_t>(Wrap(gx)) * n_ + Wrap(gy)];
  return c.scan == 0 ? nullptr : &c;
}

float ElevationMap::HeightAt(const Eigen::Vector2d& xy) const {
  const Cell* c = Find(xy);
  return c ? c->height : kNaN;
}

float ElevationMap::VarianceAt(const Eigen::Vector2d& xy) const {
  const Cell* c = Find(xy);
  return c ? c->variance : kNaN;
}

core::GridMap ElevationMap::Snapshot() const {
  const double res = options_.resolution_m;
  core::GridMap grid(res, n_, n_, Eigen::Vector2d(start_x_ * res, start_y_ * res));
  grid.AddLayer(kElevation);
  grid.AddLayer(kVariance);
  core::GridMap::Layer& h = grid.layer(kElevation);
  core::GridMap::Layer& v = grid.layer(kVariance);
  for (int i = 0; i < n_; ++i) {
    const Cell* row = &cells_[static_cast<size_t>(Wrap(start_x_ + i)) * n_];
    for (int j = 0; j < n_; ++j) {
      const Cell& c = row[Wrap(start_y_ + j)];
      if (c.scan == 0) continue;
      h(i, j) = c.height;
      v(i, j) = c.variance;
    }
  }
  return grid;
}

core::GridMap ElevationMap::Submap(const core::SE3& T_map_node, double length_m,
                                   double max_above_node_m) const {
  const double res = options_.resolution_m;
  const int side = std::max(1, static_cast<int>(std::lround(length_m / res)));
  core::GridMap grid(res, side, side, Eigen::Vector2d::Constant(-0.5 * side * res));
  grid.AddLayer(kElevation);
  grid.AddLayer(kVariance);
  core::GridMap::Layer& h = grid.layer(kElevation);
  core::GridMap::Layer& v = grid.layer(kVariance);
  const core::SE3 T = GravityAligned(T_map_node);
  const Eigen::Matrix2d R = T.RotationMatrix().topLeftCorner<2, 2>();
  const Eigen::Vector2d t = T.translation().head<2>();
  const float z0 = static_cast<float>(T.translation().z());
  for (int i = 0; i < side; ++i) {
    for (int j = 0; j < side; ++j) {
      const Cell* c = Find(t + R * grid.CellCenter({i, j}));
      if (c == nullptr || c->height - z0 > max_above_node_m) continue;
      h(i, j) = c->height - z0;
      v(i, j) = c->variance;
    }
  }
  return grid;
}

core::SE3 GravityAligned(const core::SE3& T_map_node) {
  const Eigen::Quaterniond& q = T_map_node.rotation();
  // Swing-twist: the twist about z of q = (w, x, y, z) is the rotation by 2 atan2(z, w).
  const double yaw = 2.0 * std::atan2(q.z(), q.w());
  return core::SE3(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
                   T_map_node.translation());
}

}  // namespace exo::pipeline::terrain
