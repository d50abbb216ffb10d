#include "pipeline/terrain/room_fusion.h"

#include <algorithm>
#include <array>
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

// A submap layer read in place; a cell is valid when its value is known and its variance (when
// there is one) within the bound.
struct View {
  const float* h;
  const float* v;  // May be null.
  int rows;
  float At(int i, int j, float max_var) const {
    const size_t k = static_cast<size_t>(j) * rows + i;
    return v != nullptr && v[k] > max_var ? std::numeric_limits<float>::quiet_NaN() : h[k];
  }
};

// The bounding box (i0, j0, i1, j1, inclusive; i0 > i1 when none) of a view's valid cells.
Eigen::Vector4i ValidBox(const View& view, const core::GridMap& g, float max_var) {
  Eigen::Vector4i box(g.size_x(), g.size_y(), -1, -1);
  for (int j = 0; j < g.size_y(); ++j) {  // Column-major: i is contiguous.
    int first = -1, last = -1;
    for (int i = 0; i < g.size_x(); ++i) {
      if (std::isnan(view.At(i, j, max_var))) continue;
      if (first < 0) first = i;
      last = i;
    }
    if (first < 0) continue;
    box = Eigen::Vector4i(std::min(box[0], first), std::min(box[1], j), std::max(box[2], last),
                          std::max(box[3], j));
  }
  return box;
}

// The placed corners of a submap's box of cells, in the map frame.
std::array<Eigen::Vector2d, 4> PlacedCorners(const core::GridMap& g, const Eigen::Vector4i& box,
                                             const Placement& p) {
  std::array<Eigen::Vector2d, 4> corners;
  const double r = g.resolution_m();
  for (int corner = 0; corner < 4; ++corner) {
    const Eigen::Vector2d local(g.origin_m().x() + r * (corner & 1 ? box[2] + 1 : box[0]),
                                g.origin_m().y() + r * (corner & 2 ? box[3] + 1 : box[1]));
    corners[corner] = p.t + p.R * local;
  }
  return corners;
}

// Tile by tile (so that the samples of a tile stay in cache and no buffer grows with the
// room): every (cell, value) sample of the submaps covering the tile, each fused cell looking
// up the submap cell under its centre; then a counting sort by cell and each cell's median into
// `out` (the upper middle value for an even count: a measured one), the counts into `count`
// when given. Values are relative to the node and placed at its height.
struct PlacedView {
  const core::GridMap* grid;
  View view;
  Eigen::Vector4i valid_box;  // ValidBox of the view.
  Placement placement;
};
void FuseMedian(const std::vector<PlacedView>& placed, float max_var, int min_count,
                const core::GridMap& fused, core::GridMap::Layer* out,
                core::GridMap::Layer* count) {
  const double res = fused.resolution_m();
  const Eigen::Vector2d& origin = fused.origin_m();
  // The placed valid box of each submap in fused cells [i0, i1] x [j0, j1].
  std::vector<Eigen::Vector4i> cover;
  for (const PlacedView& pv : placed) {
    cover.emplace_back(1, 1, 0, 0);
    if (pv.valid_box[0] > pv.valid_box[2]) continue;
    Eigen::Vector2d blo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector2d bhi = -blo;
    for (const Eigen::Vector2d& w : PlacedCorners(*pv.grid, pv.valid_box, pv.placement)) {
      blo = blo.cwiseMin(w);
      bhi = bhi.cwiseMax(w);
    }
    cover.back() = Eigen::Vector4i(
        std::max(0, static_cast<int>(std::floor((blo.x() - origin.x()) / res))),
        std::max(0, static_cast<int>(std::floor((blo.y() - origin.y()) / res))),
        std::min(fused.size_x() - 1, static_cast<int>((bhi.x() - origin.x()) / res)),
        std::min(fused.size_y() - 1, static_cast<int>((bhi.y() - origin.y()) / res)));
  }

  constexpr int kTile = 64;
  struct Sample {
    uint16_t cell;  // (i - ti) + kTile * (j - tj).
    float height;
  };
  std::vector<Sample> samples;
  std::vector<float> heights;
  std::vector<uint32_t> start(kTile * kTile + 1);
  for (int ti = 0; ti < fused.size_x(); ti += kTile) {
    for (int tj = 0; tj < fused.size_y(); tj += kTile) {
      const int ti1 = std::min(fused.size_x(), ti + kTile) - 1;
      const int tj1 = std::min(fused.size_y(), tj + kTile) - 1;
      samples.clear();
      for (size_t k = 0; k < placed.size(); ++k) {
        const Eigen::Vector4i& c = cover[k];
        const int i0 = std::max(ti, c[0]), i1 = std::min(ti1, c[2]);
        const int j0 = std::max(tj, c[1]), j1 = std::min(tj1, c[3]);
        if (i0 > i1 || j0 > j1) continue;
        const core::GridMap& g = *placed[k].grid;
        const Eigen::Vector4i& box = placed[k].valid_box;
        const Placement& p = placed[k].placement;
        const double r = g.resolution_m();
        const View& h = placed[k].view;
        // Submap cell coordinates of fused cell centres: affine in (i, j), stepped along j.
        const Eigen::Matrix2d A = p.R.transpose() / r;
        const Eigen::Vector2d step_j = A * Eigen::Vector2d(0, res);
        const float z0 = static_cast<float>(p.z);
        for (int i = i0; i <= i1; ++i) {
          const Eigen::Vector2d base = A * (fused.CellCenter({i, j0}) - p.t) - g.origin_m() / r;
          // The j range whose submap coordinates fall inside the valid box: the row's line
          // clipped against the box on each axis (then bounds-checked, for rounding).
          double lo_j = 0, hi_j = j1 - j0;
          for (int axis = 0; axis < 2; ++axis) {
            const double lo_box = box[axis], hi_box = box[axis + 2] + 1.0;
            if (std::abs(step_j[axis]) < 1e-12) {
              if (base[axis] < lo_box || base[axis] >= hi_box) hi_j = -1;
              continue;
            }
            double a0 = (lo_box - base[axis]) / step_j[axis];
            double a1 = (hi_box - base[axis]) / step_j[axis];
            if (a0 > a1) std::swap(a0, a1);
            lo_j = std::max(lo_j, std::floor(a0));
            hi_j = std::min(hi_j, std::ceil(a1));
          }
          if (lo_j > hi_j) continue;
          Eigen::Vector2d local = base + lo_j * step_j;
          for (int j = j0 + static_cast<int>(lo_j); j <= j0 + static_cast<int>(hi_j);
               ++j, local += step_j) {
            const int si = static_cast<int>(std::floor(local.x()));
            const int sj = static_cast<int>(std::floor(local.y()));
            if (si < box[0] || si > box[2] || sj < box[1] || sj > box[3]) continue;
            const float height = h.At(si, sj, max_var);
            if (std::isnan(height)) continue;
            samples.push_back({static_cast<uint16_t>((i - ti) + kTile * (j - tj)), height + z0});
          }
        }
      }
      std::fill(start.begin(), start.end(), 0u);
      for (const Sample& smp : samples) ++start[smp.cell + 1u];
      for (int c = 0; c < kTile * kTile; ++c) start[c + 1] += start[c];
      heights.resize(samples.size());
      for (const Sample& smp : samples) heights[start[smp.cell]++] = smp.height;
      // start[c] now ends cell c's run; cell c begins where cell c - 1 ends.
      for (int c = 0; c < kTile * kTile; ++c) {
        const int i = ti + c % kTile, j = tj + c / kTile;
        if (i > ti1 || j > tj1) continue;
        const uint32_t begin = c == 0 ? 0u : start[c - 1];
        const uint32_t n = start[c] - begin;
        if (count != nullptr) (*count)(i, j) = static_cast<float>(n);
        if (n == 0 || n < static_cast<uint32_t>(min_count)) continue;
        float* run = heights.data() + begin;
        std::nth_element(run, run + n / 2, run + n);
        (*out)(i, j) = run[n / 2];
      }
    }
  }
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

core::GridMap FusionInput(const core::GridMap& submap, double max_variance_m2) {
  core::GridMap out(submap.resolution_m(), submap.size_x(), submap.size_y(), submap.origin_m());
  if (!submap.HasLayer(kElevation)) {
    out.AddLayer(kElevation);
    return out;
  }
  core::GridMap::Layer h = submap.layer(kElevation);
  if (submap.HasLayer(kVariance)) {
    const core::GridMap::Layer& v = submap.layer(kVariance);
    const float max_var = static_cast<float>(max_variance_m2);
    for (Eigen::Index k = 0; k < h.size(); ++k) {
      if (v.data()[k] > max_var) h.data()[k] = std::numeric_limits<float>::quiet_NaN();
    }
  }
  (void)out.SetLayer(kElevation, std::move(h));
  if (submap.HasLayer(kHeightBound)) (void)out.SetLayer(kHeightBound, submap.layer(kHeightBound));
  return out;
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
  // Each submap's layers, read in place; a cell is valid when its height is known and its
  // variance (when the submap has one) within the bound.
  const float max_var = static_cast<float>(options.max_variance_m2);
  std::vector<View> views;
  for (const PlacedSubmap& s : submaps) {
    const core::GridMap& g = *s.submap;
    views.push_back({g.layer(kElevation).data(),
                     g.HasLayer(kVariance) ? g.layer(kVariance).data() : nullptr, g.size_x()});
  }

  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  std::vector<PlacedView> placed, bounds;  // Heights; free-space bounds (submaps with them).
  for (size_t k = 0; k < submaps.size(); ++k) {
    const core::GridMap& g = *submaps[k].submap;
    const Placement placement = Place(submaps[k].T_map_node);
    placed.push_back({&g, views[k], ValidBox(views[k], g, max_var), placement});
    if (g.HasLayer(kHeightBound)) {
      const View view{g.layer(kHeightBound).data(), nullptr, g.size_x()};
      bounds.push_back({&g, view, ValidBox(view, g, max_var), placement});
    }
  }
  // Extent: the placed corners of each submap's valid heights and free-space bounds (the shadow
  // beyond a room's last known cell is where its drops are).
  for (const std::vector<PlacedView>* views_of : {&placed, &bounds}) {
    for (const PlacedView& pv : *views_of) {
      if (pv.valid_box[0] > pv.valid_box[2]) continue;
      for (const Eigen::Vector2d& w : PlacedCorners(*pv.grid, pv.valid_box, pv.placement)) {
        lo = lo.cwiseMin(w);
        hi = hi.cwiseMax(w);
      }
    }
  }
  if (std::none_of(placed.begin(), placed.end(),
                   [](const PlacedView& pv) { return pv.valid_box[0] <= pv.valid_box[2]; })) {
    return FailedPreconditionError("no submap has a valid cell");
  }
  const Eigen::Vector2d origin((lo / res).array().floor() * res);
  const int nx = static_cast<int>(std::ceil((hi.x() - origin.x()) / res));
  const int ny = static_cast<int>(std::ceil((hi.y() - origin.y()) / res));
  EXO_ASSIGN_OR_RETURN(core::GridMap fused,
                       core::GridMap::Create(res, std::max(nx, 1), std::max(ny, 1), origin));
  fused.AddLayer(kElevation);
  fused.AddLayer(kCount, 0.0f);
  FuseMedian(placed, max_var, options.min_count, fused, &fused.layer(kElevation),
             &fused.layer(kCount));

  // Free-space bounds, the median over the submaps that have one, where no height is known.
  if (!bounds.empty()) {
    core::GridMap::Layer bound(fused.size_x(), fused.size_y());
    bound.setConstant(std::numeric_limits<float>::quiet_NaN());
    FuseMedian(bounds, max_var, 1, fused, &bound, nullptr);
    const core::GridMap::Layer& h = fused.layer(kElevation);
    for (Eigen::Index k = 0; k < bound.size(); ++k) {
      if (!std::isnan(h.data()[k])) bound.data()[k] = std::numeric_limits<float>::quiet_NaN();
    }
    (void)fused.SetLayer(kHeightBound, std::move(bound));
  }
  return fused;
}

}  // namespace exo::pipeline::terrain
