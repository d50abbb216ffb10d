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
    if (!std::isfinite(m.x) || !std::isfinite(m.y) || !std::isfinite(m.z) ||
        !(std::abs(m.x) < 1e6f && std::abs(m.y) < 1e6f)) {
      continue;  // Not a measurement (and outside any window).
    }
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

size_t ElevationMap::AddFreeSpace(const Eigen::Vector3f& origin,
                                  const std::vector<Eigen::Vector3f>& ends) {
  if (!origin.allFinite() || !(origin.head<2>().cwiseAbs().maxCoeff() < 1e6f)) return 0;
  const double inv_res = 1.0 / options_.resolution_m;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  size_t updated = 0;
  for (const Eigen::Vector3f& end : ends) {
    if (!end.allFinite() || !(end.head<2>().cwiseAbs().maxCoeff() < 1e6f)) continue;
    const double dz = end.z() - origin.z();
    if (!(dz < 0)) continue;
    // Amanatides-Woo traversal in cell units; t runs from 0 (origin) to 1 (end).
    const double x = origin.x() * inv_res, y = origin.y() * inv_res;
    const double dx = (end.x() - origin.x()) * inv_res, dy = (end.y() - origin.y()) * inv_res;
    int64_t gx = static_cast<int64_t>(std::floor(x)), gy = static_cast<int64_t>(std::floor(y));
    const int64_t ex = static_cast<int64_t>(std::floor(end.x() * inv_res));
    const int64_t ey = static_cast<int64_t>(std::floor(end.y() * inv_res));
    const int sx = dx > 0 ? 1 : -1, sy = dy > 0 ? 1 : -1;
    double t_x = dx != 0 ? ((gx + (dx > 0)) - x) / dx : kInf;
    double t_y = dy != 0 ? ((gy + (dy > 0)) - y) / dy : kInf;
    const double step_x = dx != 0 ? 1.0 / std::abs(dx) : kInf;
    const double step_y = dy != 0 ? 1.0 / std::abs(dy) : kInf;
    if (!InWindow(gx, gy)) continue;  // The sensor outside its own window: nothing to bound.
    // Buffer indices follow the global ones incrementally; the ray stops where it leaves the
    // window (it cannot come back: the window is convex).
    int wx = Wrap(gx), wy = Wrap(gy);
    int64_t left_x = sx > 0 ? start_x_ + n_ - gx : gx - start_x_ + 1;  // Steps until outside.
    int64_t left_y = sy > 0 ? start_y_ + n_ - gy : gy - start_y_ + 1;
    const float z0 = origin.z(), slope = static_cast<float>(dz);
    while (gx != ex || gy != ey) {
      const double t_exit = std::min(t_x, t_y);
      if (!(t_exit < 1.0)) break;
      // The ray descends, so its lowest height over the cell is where it leaves it.
      const float low = z0 + static_cast<float>(t_exit) * slope;
      float& bound = cells_[static_cast<size_t>(wx) * n_ + wy].bound;
      if (!(bound <= low)) {
        bound = low;
        ++updated;
      }
      if (t_x < t_y) {
        gx += sx;
        t_x += step_x;
        wx += sx;
        wx = wx == n_ ? 0 : wx < 0 ? n_ - 1 : wx;
        if (--left_x == 0) break;
      } else {
        gy += sy;
        t_y += step_y;
        wy += sy;
        wy = wy == n_ ? 0 : wy < 0 ? n_ - 1 : wy;
        if (--left_y == 0) break;
      }
    }
  }
  return updated;
}

const ElevationMap::Cell* ElevationMap::Slot(const Eigen::Vector2d& xy) const {
  const int64_t gx = GlobalIndex(xy.x());
  const int64_t gy = GlobalIndex(xy.y());
  if (!InWindow(gx, gy)) return nullptr;
  return &cells_[static_cast<size_t>(Wrap(gx)) * n_ + Wrap(gy)];
}

const ElevationMap::Cell* ElevationMap::Find(const Eigen::Vector2d& xy) const {
  const Cell* c = Slot(xy);
  return c == nullptr || c->scan == 0 ? nullptr : c;
}

float ElevationMap::HeightAt(const Eigen::Vector2d& xy) const {
  const Cell* c = Find(xy);
  return c ? c->height : kNaN;
}

float ElevationMap::VarianceAt(const Eigen::Vector2d& xy) const {
  const Cell* c = Find(xy);
  return c ? c->variance : kNaN;
}

float ElevationMap::HeightBoundAt(const Eigen::Vector2d& xy) const {
  const Cell* c = Slot(xy);
  return c ? c->bound : kNaN;
}

core::GridMap ElevationMap::Snapshot() const {
  const double res = options_.resolution_m;
  core::GridMap grid(res, n_, n_, Eigen::Vector2d(start_x_ * res, start_y_ * res));
  grid.AddLayer(kElevation);
  grid.AddLayer(kVariance);
  grid.AddLayer(kHeightBound);
  core::GridMap::Layer& h = grid.layer(kElevation);
  core::GridMap::Layer& v = grid.layer(kVariance);
  core::GridMap::Layer& b = grid.layer(kHeightBound);
  for (int i = 0; i < n_; ++i) {
    const Cell* row = &cells_[static_cast<size_t>(Wrap(start_x_ + i)) * n_];
    for (int j = 0; j < n_; ++j) {
      const Cell& c = row[Wrap(start_y_ + j)];
      if (c.scan == 0) {
        b(i, j) = c.bound;
        continue;
      }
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
  grid.AddLayer(kHeightBound);
  core::GridMap::Layer& h = grid.layer(kElevation);
  core::GridMap::Layer& v = grid.layer(kVariance);
  core::GridMap::Layer& b = grid.layer(kHeightBound);
  const core::SE3 T = GravityAligned(T_map_node);
  const Eigen::Matrix2d R = T.RotationMatrix().topLeftCorner<2, 2>();
  const Eigen::Vector2d t = T.translation().head<2>();
  const float z0 = static_cast<float>(T.translation().z());
  for (int i = 0; i < side; ++i) {
    for (int j = 0; j < side; ++j) {
      const Cell* c = Slot(t + R * grid.CellCenter({i, j}));
      if (c == nullptr) continue;
      if (c->scan == 0) {
        b(i, j) = c->bound - z0;  // NaN stays NaN.
        continue;
      }
      if (c->height - z0 > max_above_node_m) continue;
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
