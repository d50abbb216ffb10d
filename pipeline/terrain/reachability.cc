#include "pipeline/terrain/reachability.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

namespace exo::pipeline::terrain {

Status ReachabilityOptions::Validate() const {
  if (!(threshold >= 0.0 && threshold < 1.0)) {
    return InvalidArgumentError("reachability threshold must be in [0, 1)");
  }
  if (!(seed_radius_m >= 0.0 && seed_radius_m <= 5.0)) {
    return InvalidArgumentError("seed radius must be in [0, 5] m");
  }
  if (!std::isfinite(max_seed_above_m) || !std::isfinite(max_seed_below_m) ||
      max_seed_below_m + max_seed_above_m < 0) {
    return InvalidArgumentError("the seed height band must be finite and not empty");
  }
  if (!(max_gap_m >= 0.0 && max_gap_m <= 10.0)) {
    return InvalidArgumentError("max gap must be in [0, 10] m");
  }
  if (!(step_height_m > 0.0 && step_height_m <= 2.0)) {
    return InvalidArgumentError("step height must be in (0, 2] m");
  }
  return Status::Ok();
}

StatusOr<core::GridMap> Reachability(const core::GridMap& terrain,
                                     const core::GridMap& traversability,
                                     const std::vector<Eigen::Vector3d>& walked_positions,
                                     const ReachabilityOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (!terrain.HasLayer(kElevation)) {
    return InvalidArgumentError("reachability: the terrain has no layer 'elevation'");
  }
  if (!traversability.HasLayer(kTraversability)) {
    return InvalidArgumentError("reachability: no layer 'traversability'");
  }
  if (terrain.size_x() != traversability.size_x() || terrain.size_y() != traversability.size_y() ||
      terrain.resolution_m() != traversability.resolution_m() ||
      terrain.origin_m() != traversability.origin_m()) {
    return InvalidArgumentError(
        "reachability: terrain and traversability grids differ in geometry");
  }
  const int nx = terrain.size_x(), ny = terrain.size_y();
  const size_t n = static_cast<size_t>(nx) * ny;
  // Flat views (column-major: cell (i, j) at j * nx + i).
  const float* h = terrain.layer(kElevation).data();
  const float* t = traversability.layer(kTraversability).data();
  const float* bound =
      terrain.HasLayer(kHeightBound) ? terrain.layer(kHeightBound).data() : nullptr;
  const float threshold = static_cast<float>(options.threshold);
  enum : uint8_t { kUnknown, kBlocked, kSteppable, kReached };
  std::vector<uint8_t> state(n);
  for (size_t k = 0; k < n; ++k) {
    state[k] = !std::isfinite(h[k]) ? kUnknown
               : t[k] > threshold   ? kSteppable
                                    : kBlocked;  // NaN traversability blocks too.
  }

  // Breadth-first (so that an unknown cell is first reached with the most steps left) over
  // (cell, height of the last known cell, unknown cells left to bridge). An unknown cell
  // remembers up to two crossings (entry height, steps left) and is crossed again only at
  // another height or with more steps left.
  struct Visit {
    int32_t k;
    float entry_height;
    int32_t steps_left;
  };
  struct Crossings {
    float height[2];
    int16_t steps_left[2] = {-1, -1};
  };
  const double res = terrain.resolution_m();
  const int max_gap = static_cast<int>(std::floor(options.max_gap_m / res + 1e-9));
  const float h_star = static_cast<float>(options.step_height_m);
  std::vector<Crossings> crossed(max_gap > 0 ? n : 0);
  std::vector<Visit> queue;  // FIFO: visits from `head` on are pending.
  queue.reserve(n);
  size_t head = 0;
  const auto reach_known = [&](size_t k) {
    state[k] = kReached;
    queue.push_back({static_cast<int32_t>(k), h[k], max_gap});
  };
  const int r = static_cast<int>(std::ceil(options.seed_radius_m / res));
  for (const Eigen::Vector3d& p : walked_positions) {
    if (!p.allFinite()) continue;
    // The nearest steppable cell within the radius and the height band.
    const Eigen::Vector2d g = (p.head<2>() - terrain.origin_m()) / res;
    if (!(g.cwiseAbs().maxCoeff() < 1e7)) continue;
    const int ci = static_cast<int>(std::floor(g.x())), cj = static_cast<int>(std::floor(g.y()));
    double best = std::numeric_limits<double>::infinity();
    int64_t seed = -1;
    for (int j = std::max(0, cj - r); j <= std::min(ny - 1, cj + r); ++j) {
      for (int i = std::max(0, ci - r); i <= std::min(nx - 1, ci + r); ++i) {
        const size_t k = static_cast<size_t>(j) * nx + i;
        if (state[k] < kSteppable || h[k] > p.z() + options.max_seed_above_m ||
            h[k] < p.z() - options.max_seed_below_m) {
          continue;
        }
        const double d2 = (terrain.CellCenter({i, j}) - p.head<2>()).squaredNorm();
        if (d2 <= options.seed_radius_m * options.seed_radius_m && d2 < best) {
          best = d2;
          seed = static_cast<int64_t>(k);
        }
      }
    }
    if (seed >= 0 && state[seed] != kReached) reach_known(static_cast<size_t>(seed));
  }
  while (head < queue.size()) {
    const Visit v = queue[head++];
    const int vi = v.k % nx, vj = v.k / nx;
    for (int dj = -1; dj <= 1; ++dj) {
      const int j = vj + dj;
      if (j < 0 || j >= ny) continue;
      for (int di = -1; di <= 1; ++di) {
        const int i = vi + di;
        if (i < 0 || i >= nx || (di == 0 && dj == 0)) continue;
        const size_t k = static_cast<size_t>(j) * nx + i;
        const uint8_t s = state[k];
        if (s == kReached || s == kBlocked) continue;
        if (s == kSteppable) {
          if (v.steps_left < max_gap && std::abs(h[k] - v.entry_height) > h_star) continue;
          reach_known(k);
          continue;
        }
        if (v.steps_left == 0) continue;  // Unknown, and no bridge left.
        // A free-space bound far below the entry height: a drop hides there.
        if (bound != nullptr && bound[k] < v.entry_height - h_star) continue;
        Crossings& c = crossed[k];
        const int16_t left = static_cast<int16_t>(v.steps_left - 1);
        int slot = -1;
        for (int m = 0; m < 2 && slot < 0; ++m) {
          if (c.steps_left[m] < 0 || std::abs(c.height[m] - v.entry_height) <= 0.25f * h_star) {
            slot = m;
          }
        }
        if (slot < 0 || c.steps_left[slot] >= left) continue;  // Dominated (or a third height).
        c.height[slot] = v.entry_height;
        c.steps_left[slot] = left;
        queue.push_back({static_cast<int32_t>(k), v.entry_height, left});
      }
    }
  }

  core::GridMap out(terrain.resolution_m(), nx, ny, terrain.origin_m());
  out.AddLayer(kReachable);
  float* reach = out.layer(kReachable).data();
  for (size_t k = 0; k < n; ++k) {
    if (state[k] == kReached) {
      reach[k] = 1.0f;
    } else if (state[k] != kUnknown && std::isfinite(t[k])) {
      reach[k] = 0.0f;
    }
  }
  return out;
}

StatusOr<size_t> ZeroUnreachable(const core::GridMap& terrain, core::GridMap* traversability,
                                 const std::vector<Eigen::Vector3d>& walked_positions,
                                 const ReachabilityOptions& options) {
  EXO_ASSIGN_OR_RETURN(const core::GridMap reach,
                       Reachability(terrain, *traversability, walked_positions, options));
  const core::GridMap::Layer& r = reach.layer(kReachable);
  core::GridMap::Layer& t = traversability->layer(kTraversability);
  size_t zeroed = 0;
  for (Eigen::Index k = 0; k < t.size(); ++k) {
    if (r.data()[k] == 0.0f && t.data()[k] > options.threshold) {
      t.data()[k] = 0.0f;
      ++zeroed;
    }
  }
  return zeroed;
}

StatusOr<core::GridMap> ReachableStepTraversability(
    const core::GridMap& terrain, const std::vector<Eigen::Vector3d>& walked_positions,
    const StepTraversabilityOptions& step, size_t* zeroed) {
  EXO_ASSIGN_OR_RETURN(core::GridMap t, StepTraversability(terrain, step));
  ReachabilityOptions options;
  options.step_height_m = step.step_height_m;
  EXO_ASSIGN_OR_RETURN(const size_t n, ZeroUnreachable(terrain, &t, walked_positions, options));
  if (zeroed != nullptr) *zeroed = n;
  return t;
}

}  // namespace exo::pipeline::terrain
