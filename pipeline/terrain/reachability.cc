#include "pipeline/terrain/reachability.h"

#include <cmath>
#include <deque>
#include <limits>
#include <string>

#include "pipeline/terrain/traversability.h"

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
  const core::GridMap::Layer& h = terrain.layer(kElevation);
  const core::GridMap::Layer& t = traversability.layer(kTraversability);
  const core::GridMap::Layer* bound =
      terrain.HasLayer(kHeightBound) ? &terrain.layer(kHeightBound) : nullptr;
  const int nx = terrain.size_x(), ny = terrain.size_y();
  const auto steppable = [&](int i, int j) {
    return std::isfinite(h(i, j)) && t(i, j) > options.threshold;
  };

  core::GridMap out(terrain.resolution_m(), nx, ny, terrain.origin_m());
  out.AddLayer(kReachable);
  core::GridMap::Layer& reach = out.layer(kReachable);
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      if (std::isfinite(h(i, j)) && std::isfinite(t(i, j))) reach(i, j) = 0.0f;
    }
  }

  // Breadth-first over (cell, height of the last known cell, unknown cells left to bridge). An
  // unknown cell remembers the entries it was crossed with (height, steps left) and is crossed
  // again only by one at another height or with more steps left.
  struct Visit {
    int i, j;
    float entry_height;
    int steps_left;
  };
  struct Crossing {
    float height;
    int steps_left;
  };
  const double res = terrain.resolution_m();
  const int max_gap = static_cast<int>(std::floor(options.max_gap_m / res + 1e-9));
  const float h_star = static_cast<float>(options.step_height_m);
  std::vector<std::vector<Crossing>> crossed(static_cast<size_t>(nx) * ny);
  std::deque<Visit> queue;
  const auto reach_known = [&](int i, int j) {
    reach(i, j) = 1.0f;
    queue.push_back({i, j, h(i, j), max_gap});
  };
  const int r = static_cast<int>(std::ceil(options.seed_radius_m / res));
  for (const Eigen::Vector3d& p : walked_positions) {
    if (!p.allFinite()) continue;
    // The nearest steppable cell within the radius and the height band.
    const Eigen::Vector2d g = (p.head<2>() - terrain.origin_m()) / res;
    const int ci = static_cast<int>(std::floor(g.x())), cj = static_cast<int>(std::floor(g.y()));
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector2i seed(-1, -1);
    for (int i = std::max(0, ci - r); i <= std::min(nx - 1, ci + r); ++i) {
      for (int j = std::max(0, cj - r); j <= std::min(ny - 1, cj + r); ++j) {
        if (!steppable(i, j) || h(i, j) > p.z() + options.max_seed_above_m ||
            h(i, j) < p.z() - options.max_seed_below_m) {
          continue;
        }
        const double d2 = (terrain.CellCenter({i, j}) - p.head<2>()).squaredNorm();
        if (d2 <= options.seed_radius_m * options.seed_radius_m && d2 < best) {
          best = d2;
          seed = {i, j};
        }
      }
    }
    if (seed.x() >= 0 && reach(seed.x(), seed.y()) != 1.0f) reach_known(seed.x(), seed.y());
  }
  while (!queue.empty()) {
    const Visit v = queue.front();
    queue.pop_front();
    for (int di = -1; di <= 1; ++di) {
      for (int dj = -1; dj <= 1; ++dj) {
        const int i = v.i + di, j = v.j + dj;
        if (i < 0 || j < 0 || i >= nx || j >= ny || (di == 0 && dj == 0)) continue;
        if (std::isfinite(h(i, j))) {
          if (reach(i, j) == 1.0f || !steppable(i, j)) continue;
          if (v.steps_left < max_gap && std::abs(h(i, j) - v.entry_height) > h_star) continue;
          reach_known(i, j);
          continue;
        }
        if (v.steps_left == 0) continue;  // Unknown, and no bridge left.
        // A free-space bound far below the entry height: a drop hides there.
        if (bound != nullptr && (*bound)(i, j) < v.entry_height - h_star) continue;
        std::vector<Crossing>& seen = crossed[static_cast<size_t>(j) * nx + i];
        bool found = false, dominated = false;
        for (Crossing& c : seen) {
          if (std::abs(c.height - v.entry_height) > 0.25f * h_star) continue;
          found = true;
          dominated = c.steps_left >= v.steps_left - 1;
          if (!dominated) c.steps_left = v.steps_left - 1;
          break;
        }
        if (dominated) continue;
        if (!found) seen.push_back({v.entry_height, v.steps_left - 1});
        queue.push_back({i, j, v.entry_height, v.steps_left - 1});
      }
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

}  // namespace exo::pipeline::terrain
