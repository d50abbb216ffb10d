#include "pipeline/merge/internal/merge_terrain.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <set>
#include <utility>

#include "pipeline/terrain/traversability.h"

namespace exo::pipeline::merge::internal {
namespace {

using core::KeyframeRef;
using core::SE3;

// A submap to fuse, with the pose of the node it rides on.
struct Contributor {
  KeyframeRef keyframe;
  SE3 T_map_node;
  bool incoming = false;
};

// Fusion inputs of the contributors that have a submap (flags: from an incoming keyframe).
struct Loaded {
  std::vector<core::GridMap> grids;
  std::vector<SE3> poses;
  std::vector<bool> incoming;
};

StatusOr<Loaded> LoadSubmaps(const MergeInput& input, const std::vector<Contributor>& contributors,
                             const MergeOptions& options) {
  Loaded loaded;
  for (const Contributor& c : contributors) {
    EXO_ASSIGN_OR_RETURN(std::optional<core::GridMap> submap, input.load_submap(c.keyframe));
    if (!submap) continue;
    loaded.grids.push_back(terrain::FusionInput(*submap, options.room_fusion.max_variance_m2));
    loaded.poses.push_back(c.T_map_node);
    loaded.incoming.push_back(c.incoming);
  }
  return loaded;
}

// The median fusion of the loaded submaps (all, or the incoming ones); nullopt: no valid cell.
StatusOr<std::optional<core::GridMap>> Fuse(const Loaded& loaded, bool incoming_only,
                                            const MergeOptions& options) {
  std::vector<terrain::PlacedSubmap> placed;
  for (size_t i = 0; i < loaded.grids.size(); ++i) {
    if (!incoming_only || loaded.incoming[i]) placed.push_back({&loaded.grids[i], loaded.poses[i]});
  }
  if (placed.empty()) return std::optional<core::GridMap>();
  StatusOr<core::GridMap> fused = terrain::FuseSubmaps(placed, options.room_fusion);
  if (fused.ok()) return std::optional<core::GridMap>(std::move(fused).value());
  if (fused.status().code() == StatusCode::kFailedPrecondition) {
    return std::optional<core::GridMap>();
  }
  return fused.status();
}

}  // namespace

std::vector<TerrainChange> ApplyTerrainChanges(const core::GridMap& base,
                                               const core::GridMap& incoming, int32_t room_id,
                                               const std::vector<Eigen::Vector3d>& base_bodies,
                                               const std::vector<Eigen::Vector3d>& incoming_bodies,
                                               const MergeOptions& options, core::GridMap* merged) {
  // The body height of the keyframe nearest (horizontally) to a point.
  auto nearest_body_z = [](const std::vector<Eigen::Vector3d>& bodies, const Eigen::Vector2d& xy) {
    double best = INFINITY, z = NAN;
    for (const Eigen::Vector3d& b : bodies) {
      const double d = (b.head<2>() - xy).squaredNorm();
      if (d < best) {
        best = d;
        z = b.z();
      }
    }
    return z;
  };
  const int nx = merged->size_x(), ny = merged->size_y();
  core::GridMap::Layer& height = merged->layer(terrain::kElevation);
  Eigen::MatrixXf incoming_height(nx, ny);
  std::vector<uint8_t> candidate(static_cast<size_t>(nx) * ny, 0);
  // A cell is comparable in a grid when enough heights were fused there and it lies on a level
  // surface (its 3x3 neighbourhood within change_flatness_m): wall and edge cells take whatever
  // height a view happened to see, and are no evidence of change.
  auto comparable = [&](const core::GridMap& g, const Eigen::Vector2d& c, float* h) {
    *h = g.ValueAt(terrain::kElevation, c);
    if (!std::isfinite(*h)) return false;
    if (g.HasLayer(terrain::kCount) && g.ValueAt(terrain::kCount, c) < options.min_change_count) {
      return false;
    }
    const double r = g.resolution_m();
    for (int di = -1; di <= 1; ++di) {
      for (int dj = -1; dj <= 1; ++dj) {
        const float n = g.ValueAt(terrain::kElevation, c + Eigen::Vector2d(di * r, dj * r));
        if (!std::isfinite(n) || std::abs(n - *h) > options.change_flatness_m) return false;
      }
    }
    return true;
  };
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      const Eigen::Vector2d c = merged->CellCenter({i, j});
      float hb = NAN, hn = NAN;
      const bool both = comparable(base, c, &hb) && comparable(incoming, c, &hn);
      incoming_height(i, j) = incoming.ValueAt(terrain::kElevation, c);
      // Heights more than max_change_m apart are two levels (a gallery over a stairwell's floor,
      // seen from above by one session and from below by the other), not a change: the median
      // of both would flip from cell to cell between them, so the base's surface stays.
      const float base_height = base.ValueAt(terrain::kElevation, c);
      if (std::abs(incoming_height(i, j) - base_height) > options.max_change_m) {
        height(i, j) = base_height;
      }
      const double change = std::abs(hn - hb);
      candidate[static_cast<size_t>(i) * ny + j] =
          both && change > options.change_threshold_m && change <= options.max_change_m;
    }
  }
  std::vector<TerrainChange> changes;
  std::vector<Eigen::Vector2i> stack, area;
  for (int i0 = 0; i0 < nx; ++i0) {
    for (int j0 = 0; j0 < ny; ++j0) {
      if (candidate[static_cast<size_t>(i0) * ny + j0] != 1) continue;
      area.clear();
      stack.assign(1, {i0, j0});
      candidate[static_cast<size_t>(i0) * ny + j0] = 2;
      while (!stack.empty()) {
        const Eigen::Vector2i cell = stack.back();
        stack.pop_back();
        area.push_back(cell);
        for (const Eigen::Vector2i& d : {Eigen::Vector2i(1, 0), Eigen::Vector2i(-1, 0),
                                         Eigen::Vector2i(0, 1), Eigen::Vector2i(0, -1)}) {
          const Eigen::Vector2i n = cell + d;
          if (!merged->IsInside(n)) continue;
          uint8_t& flag = candidate[static_cast<size_t>(n.x()) * ny + n.y()];
          if (flag == 1) {
            flag = 2;
            stack.push_back(n);
          }
        }
      }
      if (static_cast<int>(area.size()) < options.min_change_cells) continue;
      // Both sessions must have seen the area from the same level, and the lower of its two
      // heights must be within reach of that level: a platform seen from beneath by one session
      // (its underside) and from above by the other (its top) is no change.
      Eigen::Vector2d centre = Eigen::Vector2d::Zero();
      float lower = INFINITY;
      for (const Eigen::Vector2i& cell : area) {
        const Eigen::Vector2d c = merged->CellCenter(cell);
        centre += c;
        lower = std::min(lower, std::min(base.ValueAt(terrain::kElevation, c),
                                         incoming_height(cell.x(), cell.y())));
      }
      centre /= static_cast<double>(area.size());
      const double z_base = nearest_body_z(base_bodies, centre);
      const double z_incoming = nearest_body_z(incoming_bodies, centre);
      if (!(std::abs(z_base - z_incoming) <= options.redundant_height_m) ||
          !(lower <= std::min(z_base, z_incoming) + options.change_max_above_body_m)) {
        continue;
      }
      TerrainChange change;
      change.room_id = room_id;
      change.cells = static_cast<int>(area.size());
      change.area_m2 = area.size() * merged->resolution_m() * merged->resolution_m();
      change.min_xy = Eigen::Vector2d::Constant(INFINITY);
      change.max_xy = Eigen::Vector2d::Constant(-INFINITY);
      for (const Eigen::Vector2i& cell : area) {
        const float hb = base.ValueAt(terrain::kElevation, merged->CellCenter(cell));
        const float hn = incoming_height(cell.x(), cell.y());
        change.max_abs_change_m = std::max<double>(change.max_abs_change_m, std::abs(hn - hb));
        height(cell.x(), cell.y()) = hn;
        const Eigen::Vector2d c = merged->CellCenter(cell);
        change.min_xy = change.min_xy.cwiseMin(c);
        change.max_xy = change.max_xy.cwiseMax(c);
      }
      changes.push_back(change);
    }
  }
  return changes;
}

Status MergeRoomsAndTerrain(const MergeInput& input, const MergeOptions& options,
                            const std::map<KeyframeRef, SE3>& pose, MergeOutput* out) {
  MergeReport& report = out->report;
  std::map<KeyframeRef, int32_t> base_room_of;
  int32_t next_room = 0;
  for (const core::RoomData& room : input.base_rooms) {
    for (const KeyframeRef& r : room.keyframes) base_room_of[r] = room.room_id;
    next_room = std::max(next_room, room.room_id + 1);
  }
  std::set<KeyframeRef> absorbed;
  for (const AbsorbedKeyframe& a : out->absorbed) absorbed.insert(a.keyframe);

  // Each incoming room: the base room most of its keyframes lie nearest to, or a new one.
  std::vector<core::RoomData> rooms = input.base_rooms;
  std::map<int32_t, size_t> room_index;
  for (size_t i = 0; i < rooms.size(); ++i) room_index[rooms[i].room_id] = i;
  std::map<KeyframeRef, int32_t> merged_room_of = base_room_of;
  for (const core::RoomData& incoming_room : input.incoming_rooms) {
    std::map<int32_t, int> votes;
    int members = 0;
    for (const KeyframeRef& r : incoming_room.keyframes) {
      auto p = pose.find(r);
      if (p == pose.end() || base_room_of.count(r)) continue;
      ++members;
      const Eigen::Vector3d x = p->second.translation();
      double best = options.room_match_m;
      std::optional<int32_t> vote;
      for (const MergeKeyframe& b : input.base) {
        const Eigen::Vector3d y = b.T_world_body.translation();
        const double d = (x.head<2>() - y.head<2>()).norm();
        auto room = base_room_of.find(b.ref);
        if (room != base_room_of.end() && d <= best && std::abs(x.z() - y.z()) <= 1.0) {
          best = d;
          vote = room->second;
        }
      }
      if (vote) ++votes[*vote];
    }
    if (members == 0) continue;
    auto winner = std::max_element(votes.begin(), votes.end(), [](const auto& a, const auto& b) {
      return a.second < b.second;
    });
    int cast = 0;
    for (const auto& [room, n] : votes) cast += n;
    const auto same_label = [&](int32_t room) {
      return rooms[room_index.at(room)].label == incoming_room.label;
    };
    int32_t target;
    if (winner != votes.end() &&
        (winner->second >= options.room_match_fraction * members ||
         (same_label(winner->first) && winner->second >= options.room_match_fraction * cast))) {
      target = winner->first;
      ++report.rooms_matched;
    } else {
      target = next_room++;
      core::RoomData added;
      added.room_id = target;
      added.label = incoming_room.label;
      added.floor = incoming_room.floor;
      room_index[target] = rooms.size();
      rooms.push_back(std::move(added));
      ++report.rooms_added;
    }
    report.room_map.push_back({incoming_room.room_id, target});
    core::RoomData& merged = rooms[room_index.at(target)];
    for (const KeyframeRef& r : incoming_room.keyframes) {
      if (!pose.count(r) || base_room_of.count(r)) continue;
      merged_room_of[r] = target;
      if (!absorbed.count(r)) merged.keyframes.push_back(r);
    }
  }
  for (AbsorbedKeyframe& a : out->absorbed) {
    auto room = merged_room_of.find(a.keyframe);
    if (room != merged_room_of.end() && !base_room_of.count(a.keyframe)) a.room_id = room->second;
  }

  // Terrain: rooms the incoming keyframes reached are re-fused from every session's submaps.
  std::set<KeyframeRef> incoming_refs;
  std::vector<Eigen::Vector3d> base_bodies, incoming_bodies;
  for (const MergeKeyframe& kf : input.base) base_bodies.push_back(kf.T_world_body.translation());
  for (const MergeKeyframe& kf : input.incoming) {
    incoming_refs.insert(kf.ref);
    incoming_bodies.push_back(pose.at(kf.ref).translation());
  }
  for (size_t ri = 0; ri < rooms.size(); ++ri) {
    core::RoomData& room = rooms[ri];
    std::sort(room.keyframes.begin(), room.keyframes.end());
    std::vector<Contributor> contributors;
    for (const KeyframeRef& r : room.keyframes) {
      contributors.push_back({r, pose.at(r), incoming_refs.count(r) > 0});
    }
    for (const AbsorbedKeyframe& a : out->absorbed) {
      if (a.room_id != room.room_id) continue;
      auto anchor = pose.find(a.anchor);
      if (anchor == pose.end()) continue;  // Its anchor left the map (cannot happen: kept).
      // This merge's absorbed keyframes have merged poses; earlier ones ride on their anchor.
      auto own = pose.find(a.keyframe);
      contributors.push_back(
          {a.keyframe, own != pose.end() ? own->second : anchor->second * a.T_anchor_keyframe,
           incoming_refs.count(a.keyframe) > 0});
    }
    const bool touched = std::any_of(contributors.begin(), contributors.end(),
                                     [](const Contributor& c) { return c.incoming; });
    const bool in_base =
        std::any_of(input.base_rooms.begin(), input.base_rooms.end(),
                    [&](const core::RoomData& b) { return b.room_id == room.room_id; });
    std::optional<core::GridMap> base_terrain;
    if (in_base) {
      EXO_ASSIGN_OR_RETURN(base_terrain, input.load_room_terrain(room.room_id));
    }
    if (!touched) {
      room.terrain = std::move(base_terrain);
      continue;
    }
    const std::string where = "room " + std::to_string(room.room_id) + " '" + room.label + "'";
    StatusOr<Loaded> loaded = LoadSubmaps(input, contributors, options);
    if (!loaded.ok()) return loaded.status().WithContext(where);
    StatusOr<std::optional<core::GridMap>> fused = Fuse(*loaded, false, options);
    if (!fused.ok()) return fused.status().WithContext(where);
    room.terrain = std::move(fused).value();
    if (room.terrain && base_terrain) {
      StatusOr<std::optional<core::GridMap>> newest = Fuse(*loaded, true, options);
      if (!newest.ok()) return newest.status().WithContext(where);
      if (*newest) {
        for (TerrainChange& c :
             ApplyTerrainChanges(*base_terrain, **newest, room.room_id, base_bodies,
                                 incoming_bodies, options, &*room.terrain)) {
          report.changes.push_back(c);
        }
      }
    }
    if (input.progress) {
      input.progress("rooms and terrain", 0.75 + 0.25 * static_cast<double>(ri + 1) / rooms.size());
    }
  }
  out->content.rooms = std::move(rooms);
  return Status::Ok();
}

}  // namespace exo::pipeline::merge::internal
