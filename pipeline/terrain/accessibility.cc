#include "pipeline/terrain/accessibility.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <utility>

#include "pipeline/terrain/reachability.h"

namespace exo::pipeline::terrain {
namespace {

// One room's grids while the report is built. Cells are indexed j * size_x + i (column-major,
// as GridMap's layers are stored).
struct RoomGrids {
  const AccessibilityRoom* room = nullptr;
  core::GridMap patient;       // kTraversability, kStepHeight for the patient's s*, h*.
  std::vector<uint8_t> walk;   // Reachable from the walked positions with steps up to the max.
  std::vector<uint8_t> reach;  // The patient's reach from the start.
  size_t reached = 0;
  bool has_grid() const { return room->terrain.size_x() > 0 && room->terrain.size_y() > 0; }
};

std::vector<uint8_t> ReachableMask(const core::GridMap& grid) {
  const core::GridMap::Layer& r = grid.layer(kReachable);
  std::vector<uint8_t> mask(static_cast<size_t>(r.size()));
  for (size_t k = 0; k < mask.size(); ++k) mask[k] = r.data()[k] == 1.0f;
  return mask;
}

bool Inside(const core::GridMap& g, const Eigen::Vector2d& xy) { return g.CellAt(xy).has_value(); }

// Is a cell of `mask` within 0.5 m in x-y of `position` (a body position), at a height within 1 m
// below it (where Reachability seeds from a walked position)?
bool MaskNear(const core::GridMap& terrain, const std::vector<uint8_t>& mask,
              const Eigen::Vector3d& position) {
  const std::optional<Eigen::Vector2i> c = terrain.CellAt(position.head<2>());
  if (!c) return false;
  const int r = static_cast<int>(std::ceil(0.5 / terrain.resolution_m()));
  const core::GridMap::Layer& h = terrain.layer(kElevation);
  for (int dj = -r; dj <= r; ++dj) {
    for (int di = -r; di <= r; ++di) {
      const int i = c->x() + di, j = c->y() + dj;
      if (i < 0 || j < 0 || i >= terrain.size_x() || j >= terrain.size_y() ||
          di * di + dj * dj > r * r) {
        continue;
      }
      const float z = h(i, j);
      if (mask[static_cast<size_t>(j) * terrain.size_x() + i] && z <= position.z() &&
          z >= position.z() - 1.0) {
        return true;
      }
    }
  }
  return false;
}

// Where the walker went, bucketed by 1 m squares in x-y, to find whose place a cell is.
class WalkedIndex {
 public:
  explicit WalkedIndex(const std::vector<AccessibilityRoom>& rooms) {
    for (const AccessibilityRoom& r : rooms) {
      for (const Eigen::Vector3d& p : r.walked)
        buckets_[Key(p.x(), p.y())].push_back({p, r.room_id});
    }
  }
  // The room of the nearest walked position within 1.5 m in x-y whose body stands at most 1 m
  // above `cell` (and not below it); nullopt when none.
  std::optional<int32_t> Owner(const Eigen::Vector3d& cell) const {
    std::optional<int32_t> owner;
    double best = 1.5 * 1.5;
    const auto [bx, by] = Key(cell.x(), cell.y());
    for (int64_t dx = -2; dx <= 2; ++dx) {
      for (int64_t dy = -2; dy <= 2; ++dy) {
        auto it = buckets_.find({bx + dx, by + dy});
        if (it == buckets_.end()) continue;
        for (const auto& [p, room] : it->second) {
          const double d2 = (p.head<2>() - cell.head<2>()).squaredNorm();
          if (d2 < best && cell.z() <= p.z() && cell.z() >= p.z() - 1.0) {
            best = d2;
            owner = room;
          }
        }
      }
    }
    return owner;
  }

 private:
  static std::pair<int64_t, int64_t> Key(double x, double y) {
    return {static_cast<int64_t>(std::floor(x)), static_cast<int64_t>(std::floor(y))};
  }
  std::map<std::pair<int64_t, int64_t>, std::vector<std::pair<Eigen::Vector3d, int32_t>>> buckets_;
};

// Area [m^2] of the patient's reach in `g`'s grid that is the room's own: cells whose nearest
// walked position (WalkedIndex::Owner) is one of the room's. Every 3rd cell each way is looked at.
double OwnReachedArea(const RoomGrids& g, const WalkedIndex& walked) {
  const core::GridMap& terrain = g.room->terrain;
  const core::GridMap::Layer& h = terrain.layer(kElevation);
  constexpr int kStride = 3;
  size_t own = 0;
  for (int j = 0; j < terrain.size_y(); j += kStride) {
    for (int i = 0; i < terrain.size_x(); i += kStride) {
      if (!g.reach[static_cast<size_t>(j) * terrain.size_x() + i]) continue;
      const Eigen::Vector2d xy = terrain.CellCenter({i, j});
      if (walked.Owner({xy.x(), xy.y(), h(i, j)}) == g.room->room_id) ++own;
    }
  }
  const double cell = kStride * terrain.resolution_m();
  return static_cast<double>(own) * cell * cell;
}

// Adds `more` (a reachability result) to `grids.reach`; returns whether anything was added.
bool AddReach(const core::GridMap& more, RoomGrids* grids) {
  const std::vector<uint8_t> mask = ReachableMask(more);
  bool added = false;
  for (size_t k = 0; k < mask.size(); ++k) {
    if (mask[k] && !grids->reach[k]) {
      grids->reach[k] = 1;
      ++grids->reached;
      added = true;
    }
  }
  return added;
}

// Seeds for room `to` from the cells of `from` the patient reaches: cells of `to`'s grid at the
// same place, steppable, within h* in height and not reached yet.
std::vector<Eigen::Vector3d> SeedsAcross(const RoomGrids& from, const RoomGrids& to, double h_star,
                                         double threshold) {
  std::vector<Eigen::Vector3d> seeds;
  const core::GridMap& a = from.room->terrain;
  const core::GridMap& b = to.room->terrain;
  const core::GridMap::Layer& ha = a.layer(kElevation);
  const core::GridMap::Layer& hb = b.layer(kElevation);
  const core::GridMap::Layer& tb = to.patient.layer(kTraversability);
  for (int j = 0; j < a.size_y(); j += 2) {
    for (int i = 0; i < a.size_x(); i += 2) {
      if (!from.reach[static_cast<size_t>(j) * a.size_x() + i]) continue;
      const Eigen::Vector2d xy = a.CellCenter({i, j});
      const std::optional<Eigen::Vector2i> c = b.CellAt(xy);
      if (!c) continue;
      const size_t k = static_cast<size_t>(c->y()) * b.size_x() + c->x();
      const float z = hb(c->x(), c->y());
      if (to.reach[k] || !(tb(c->x(), c->y()) > threshold) || !std::isfinite(z) ||
          std::abs(z - ha(i, j)) > h_star) {
        continue;
      }
      const Eigen::Vector2d centre = b.CellCenter(*c);
      seeds.emplace_back(centre.x(), centre.y(), z + 1e-3);
    }
  }
  return seeds;
}

bool Overlap(const core::GridMap& a, const core::GridMap& b) {
  const Eigen::Vector2d a_max =
      a.origin_m() + a.resolution_m() * Eigen::Vector2d(a.size_x(), a.size_y());
  const Eigen::Vector2d b_max =
      b.origin_m() + b.resolution_m() * Eigen::Vector2d(b.size_x(), b.size_y());
  return (a.origin_m().array() < b_max.array()).all() &&
         (b.origin_m().array() < a_max.array()).all();
}

// The blocking places of one room's grid (see the header).
std::vector<BlockingPlace> BlockingPlaces(const RoomGrids& g, const AccessibilityOptions& options) {
  const core::GridMap& terrain = g.room->terrain;
  const int nx = terrain.size_x(), ny = terrain.size_y();
  const size_t n = static_cast<size_t>(nx) * ny;
  const float* t = g.patient.layer(kTraversability).data();
  const float* step = g.patient.layer(kStepHeight).data();
  const float* h = terrain.layer(kElevation).data();
  const float threshold = static_cast<float>(options.threshold);
  enum : uint8_t { kOther, kBarrier, kReach, kUnreached };
  std::vector<uint8_t> kind(n, kOther);
  for (size_t k = 0; k < n; ++k) {
    if (g.reach[k]) {
      kind[k] = kReach;
    } else if (g.walk[k]) {
      kind[k] = t[k] > threshold ? kUnreached : kBarrier;
    }
  }
  std::vector<BlockingPlace> places;
  std::vector<uint8_t> seen(n, 0);
  std::vector<size_t> cluster, stack;
  for (size_t start = 0; start < n; ++start) {
    if (kind[start] != kBarrier || seen[start]) continue;
    cluster.clear();
    stack.assign(1, start);
    seen[start] = 1;
    bool touches_unreached = false;
    std::vector<float> heights;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Vector2i lo(nx, ny), hi(-1, -1);
    while (!stack.empty()) {
      const size_t k = stack.back();
      stack.pop_back();
      cluster.push_back(k);
      const int i = static_cast<int>(k % nx), j = static_cast<int>(k / nx);
      lo = lo.cwiseMin(Eigen::Vector2i(i, j));
      hi = hi.cwiseMax(Eigen::Vector2i(i, j));
      bool beside_reach = false;
      for (int dj = -1; dj <= 1; ++dj) {
        for (int di = -1; di <= 1; ++di) {
          const int ii = i + di, jj = j + dj;
          if ((di == 0 && dj == 0) || ii < 0 || jj < 0 || ii >= nx || jj >= ny) continue;
          const size_t m = static_cast<size_t>(jj) * nx + ii;
          beside_reach |= kind[m] == kReach;
          touches_unreached |= kind[m] == kUnreached;
          if (kind[m] == kBarrier && !seen[m]) {
            seen[m] = 1;
            stack.push_back(m);
          }
        }
      }
      if (beside_reach && std::isfinite(step[k])) {
        heights.push_back(step[k]);
        const Eigen::Vector2d xy = terrain.CellCenter({i, j});
        sum += Eigen::Vector3d(xy.x(), xy.y(), h[k]);
      }
    }
    // Specks of a few cells are noise, not a place.
    if (heights.size() < 3 || cluster.size() < 4 || !touches_unreached) continue;
    BlockingPlace place;
    place.room_id = g.room->room_id;
    place.floor = g.room->floor;
    place.center = sum / static_cast<double>(heights.size());
    const double res = terrain.resolution_m();
    place.min_xy = terrain.origin_m() + res * lo.cast<double>();
    place.max_xy = terrain.origin_m() + res * (hi.cast<double>() + Eigen::Vector2d::Ones());
    std::nth_element(heights.begin(), heights.begin() + heights.size() / 2, heights.end());
    place.height_m = heights[heights.size() / 2];
    place.cells = static_cast<int>(cluster.size());
    places.push_back(place);
  }
  return places;
}

// One place per blocking place: places of overlapping grids that overlap (within 0.2 m) on the
// same floor at a similar height are one; the largest stays.
std::vector<BlockingPlace> MergePlaces(std::vector<BlockingPlace> places) {
  std::sort(places.begin(), places.end(),
            [](const BlockingPlace& a, const BlockingPlace& b) { return a.cells > b.cells; });
  std::vector<BlockingPlace> kept;
  for (const BlockingPlace& p : places) {
    const bool duplicate = std::any_of(kept.begin(), kept.end(), [&](const BlockingPlace& q) {
      constexpr double kMargin = 0.2;
      return p.floor == q.floor && std::abs(p.center.z() - q.center.z()) < 0.3 &&
             (p.min_xy.array() - kMargin < q.max_xy.array()).all() &&
             (q.min_xy.array() - kMargin < p.max_xy.array()).all();
    });
    if (!duplicate) kept.push_back(p);
  }
  return kept;
}

}  // namespace

Status AccessibilityOptions::Validate() const {
  EXO_RETURN_IF_ERROR(step.Validate());
  if (!(threshold >= 0.0 && threshold < 1.0)) {
    return InvalidArgumentError("accessibility threshold must be in [0, 1)");
  }
  if (!(max_barrier_m >= step.step_height_m && max_barrier_m <= 2.0)) {
    return InvalidArgumentError("the highest reported step must be within [h*, 2] m");
  }
  if (!(min_room_area_m2 >= 0.0 && min_room_area_m2 <= 100.0)) {
    return InvalidArgumentError("the least reached room area must be within [0, 100] m^2");
  }
  return Status::Ok();
}

StatusOr<AccessibilityReport> Accessibility(const std::vector<AccessibilityRoom>& rooms,
                                            int32_t start_room_id,
                                            const AccessibilityOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  const double h_star = options.step.step_height_m;
  StepTraversabilityOptions generous = options.step;
  generous.step_height_m = options.max_barrier_m;
  ReachabilityOptions walk_options{.threshold = options.threshold,
                                   .step_height_m = options.max_barrier_m};
  ReachabilityOptions patient_options{.threshold = options.threshold, .step_height_m = h_star};

  std::vector<Eigen::Vector3d> all_walked;
  for (const AccessibilityRoom& r : rooms) {
    all_walked.insert(all_walked.end(), r.walked.begin(), r.walked.end());
  }
  std::vector<RoomGrids> grids(rooms.size());
  int start = -1;
  for (size_t r = 0; r < rooms.size(); ++r) {
    RoomGrids& g = grids[r];
    g.room = &rooms[r];
    if (rooms[r].room_id == start_room_id) start = static_cast<int>(r);
    if (!g.has_grid()) continue;
    const core::GridMap& terrain = rooms[r].terrain;
    if (!terrain.HasLayer(kElevation)) {
      return InvalidArgumentError("room " + std::to_string(rooms[r].room_id) +
                                  ": terrain without an elevation layer");
    }
    EXO_ASSIGN_OR_RETURN(g.patient, StepTraversability(terrain, options.step));
    EXO_ASSIGN_OR_RETURN(core::GridMap walk_t, StepTraversability(terrain, generous));
    std::vector<Eigen::Vector3d> inside;
    for (const Eigen::Vector3d& p : all_walked) {
      if (Inside(terrain, p.head<2>())) inside.push_back(p);
    }
    EXO_ASSIGN_OR_RETURN(core::GridMap walk, Reachability(terrain, walk_t, inside, walk_options));
    g.walk = ReachableMask(walk);
    g.reach.assign(g.walk.size(), 0);
  }
  if (start < 0) {
    return InvalidArgumentError("no room " + std::to_string(start_room_id) + " to start from");
  }
  if (!grids[start].has_grid()) {
    return InvalidArgumentError("room " + std::to_string(start_room_id) +
                                " has no terrain to start from");
  }

  // The start: the first place the walker stood in the start room that the patient can stand on
  // (none: the patient reaches nothing, and the report says so).
  const core::GridMap& start_terrain = rooms[start].terrain;
  if (std::none_of(rooms[start].walked.begin(), rooms[start].walked.end(),
                   [&](const Eigen::Vector3d& p) { return Inside(start_terrain, p.head<2>()); })) {
    return InvalidArgumentError("room " + std::to_string(start_room_id) +
                                ": no place the walker stood in it lies on its terrain");
  }
  bool started = false;
  for (const Eigen::Vector3d& p : rooms[start].walked) {
    EXO_ASSIGN_OR_RETURN(
        core::GridMap reach,
        Reachability(rooms[start].terrain, grids[start].patient, {p}, patient_options));
    if (AddReach(reach, &grids[start])) {
      started = true;
      break;
    }
  }
  // Carry the reach across overlapping grids until it stops growing.
  AccessibilityReport report;
  report.start_room_id = start_room_id;
  std::vector<uint8_t> changed(rooms.size(), 0);
  changed[start] = started;
  const int max_passes = 2 * static_cast<int>(rooms.size()) + 2;
  while (std::find(changed.begin(), changed.end(), 1) != changed.end() &&
         report.passes < max_passes) {
    ++report.passes;
    std::vector<uint8_t> next(rooms.size(), 0);
    for (size_t a = 0; a < rooms.size(); ++a) {
      if (!changed[a]) continue;
      for (size_t b = 0; b < rooms.size(); ++b) {
        if (a == b || !grids[b].has_grid() || !Overlap(rooms[a].terrain, rooms[b].terrain)) {
          continue;
        }
        const std::vector<Eigen::Vector3d> seeds =
            SeedsAcross(grids[a], grids[b], h_star, options.threshold);
        if (seeds.empty()) continue;
        ReachabilityOptions across = patient_options;
        across.seed_radius_m = 0.75 * rooms[b].terrain.resolution_m();
        across.max_seed_above_m = 0.0;
        across.max_seed_below_m = 0.01;
        EXO_ASSIGN_OR_RETURN(core::GridMap reach,
                             Reachability(rooms[b].terrain, grids[b].patient, seeds, across));
        if (AddReach(reach, &grids[b])) next[b] = 1;
      }
    }
    changed = std::move(next);
  }

  std::vector<BlockingPlace> places;
  const WalkedIndex walked(rooms);
  for (size_t r = 0; r < rooms.size(); ++r) {
    const RoomGrids& g = grids[r];
    RoomAccess access{
        .room_id = rooms[r].room_id, .label = rooms[r].label, .floor = rooms[r].floor};
    if (g.has_grid()) {
      access.reached_area_m2 = OwnReachedArea(g, walked);
      for (const Eigen::Vector3d& p : rooms[r].walked) {
        if (!MaskNear(rooms[r].terrain, g.walk, p)) continue;
        ++access.walked_places;
        if (MaskNear(rooms[r].terrain, g.reach, p)) ++access.reached_places;
      }
      access.reachable = access.reached_area_m2 >= options.min_room_area_m2;
      access.complete = access.reachable && access.reached_places == access.walked_places;
      if (g.reached > 0) {
        for (const BlockingPlace& p : BlockingPlaces(g, options)) places.push_back(p);
      }
    }
    report.rooms.push_back(std::move(access));
  }
  report.blocking = MergePlaces(std::move(places));
  return report;
}

}  // namespace exo::pipeline::terrain
