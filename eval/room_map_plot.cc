#include "eval/room_map_plot.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "eval/internal/plot_util.h"

namespace exo::eval {
namespace {

using internal::PutText;
using internal::TextSize;
using internal::ToScalar;

// Matplotlib's tab10, one colour per room type in alphabetical order (repeating past ten).
constexpr Rgb kTypeColours[] = {{31, 119, 180},  {255, 127, 14}, {44, 160, 44},   {214, 39, 40},
                                {148, 103, 189}, {140, 86, 75},  {227, 119, 194}, {127, 127, 127},
                                {188, 189, 34},  {23, 190, 207}};

struct Bounds {
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  double z_lo = std::numeric_limits<double>::infinity();
  double z_hi = -std::numeric_limits<double>::infinity();
};

}  // namespace

Status WriteRoomMapPlot(const std::string& path, const std::vector<RoomMapEntry>& rooms,
                        const RoomMapPlotOptions& options) {
  if (rooms.empty()) return InvalidArgumentError("room map plot: no room to draw");
  if (options.panel_px < 100 || options.panel_px > 4000) {
    return InvalidArgumentError("room map plot: panel size " + std::to_string(options.panel_px) +
                                " px outside [100, 4000]");
  }
  std::map<int, Bounds> floors;
  std::map<std::string, Rgb> colour_of;
  for (const RoomMapEntry& room : rooms) {
    if (room.grid == nullptr || !room.grid->HasLayer(room.layer)) {
      return InvalidArgumentError("room map plot: a room of type '" + room.type +
                                  "' has no layer '" + room.layer + "'");
    }
    colour_of[room.type] = {};
    Bounds& b = floors[room.floor];
    const core::GridMap& g = *room.grid;
    const auto& layer = g.layer(room.layer);
    for (int j = 0; j < g.size_y(); ++j) {
      for (int i = 0; i < g.size_x(); ++i) {
        const float z = layer(i, j);
        if (!std::isfinite(z)) continue;
        const Eigen::Vector2d c = g.CellCenter({i, j});
        b.lo = b.lo.cwiseMin(c);
        b.hi = b.hi.cwiseMax(c);
        b.z_lo = std::min<double>(b.z_lo, z);
        b.z_hi = std::max<double>(b.z_hi, z);
      }
    }
  }
  size_t k = 0;
  for (auto& [type, colour] : colour_of) colour = kTypeColours[k++ % std::size(kTypeColours)];
  for (auto it = floors.begin(); it != floors.end();) {
    it = it->second.lo.x() <= it->second.hi.x() ? std::next(it) : floors.erase(it);
  }
  if (floors.empty()) return InvalidArgumentError("room map plot: no known terrain cell");

  // One scale for every panel: the largest floor fills its panel with 5% free on each side.
  double extent_m = 1.0;
  for (const auto& [floor, b] : floors) extent_m = std::max(extent_m, (b.hi - b.lo).maxCoeff());
  const int panel = options.panel_px, gap = 20, top = options.title.empty() ? 30 : 60;
  const double px_per_m = panel / (1.1 * extent_m);
  const int legend_rows = 50;
  cv::Mat image(top + panel + legend_rows, gap + static_cast<int>(floors.size()) * (panel + gap),
                CV_8UC3, ToScalar(kPlotBackgroundRgb));
  int panel_left = gap;
  for (const auto& [floor, b] : floors) {
    const Eigen::Vector2d centre = 0.5 * (b.lo + b.hi);
    cv::rectangle(image, {panel_left, top}, {panel_left + panel - 1, top + panel - 1},
                  cv::Scalar(245, 245, 245), cv::FILLED);
    cv::rectangle(image, {panel_left, top}, {panel_left + panel - 1, top + panel - 1},
                  internal::kFrameColour, 1);
    const std::string caption = "floor " + std::to_string(floor);
    PutText(image, caption, {panel_left + (panel - TextSize(caption).width) / 2, top - 8});
    for (const RoomMapEntry& room : rooms) {
      if (room.floor != floor) continue;
      const core::GridMap& g = *room.grid;
      const auto& layer = g.layer(room.layer);
      const Rgb base = colour_of.at(room.type);
      const int side = std::max(1, static_cast<int>(std::ceil(g.resolution_m() * px_per_m)));
      for (int j = 0; j < g.size_y(); ++j) {
        for (int i = 0; i < g.size_x(); ++i) {
          const float z = layer(i, j);
          if (!std::isfinite(z)) continue;
          // Darker low, lighter high: steps and stairs stay visible inside a room's colour.
          const double shade =
              0.65 + 0.35 * (b.z_hi > b.z_lo ? (z - b.z_lo) / (b.z_hi - b.z_lo) : 1.0);
          const Rgb c{static_cast<uint8_t>(base.r * shade), static_cast<uint8_t>(base.g * shade),
                      static_cast<uint8_t>(base.b * shade)};
          const Eigen::Vector2d p = (g.CellCenter({i, j}) - centre) * px_per_m;
          const cv::Point at(
              panel_left + panel / 2 + static_cast<int>(std::lround(p.x())) - side / 2,
              top + panel / 2 - static_cast<int>(std::lround(p.y())) - side / 2);
          cv::rectangle(image, at, at + cv::Point(side - 1, side - 1), ToScalar(c), cv::FILLED);
        }
      }
    }
    panel_left += panel + gap;
  }
  // Legend of the types, then a scale bar of a round length.
  int x = gap;
  const int row = top + panel + 30;
  for (const auto& [type, colour] : colour_of) {
    cv::rectangle(image, {x, row - 10}, {x + 14, row + 4}, ToScalar(colour), cv::FILLED);
    PutText(image, type, {x + 20, row + 2});
    x += 20 + TextSize(type).width + 24;
  }
  const double bar_m = internal::NiceStep(extent_m / 6.0);
  const int bar_px = static_cast<int>(std::lround(bar_m * px_per_m));
  const int bar_right = image.cols - gap;
  cv::line(image, {bar_right - bar_px, row}, {bar_right, row}, cv::Scalar(0, 0, 0), 3);
  const std::string bar_label = internal::FormatTick(bar_m, bar_m) + " m";
  PutText(image, bar_label, {bar_right - bar_px / 2 - TextSize(bar_label).width / 2, row - 8});
  if (!options.title.empty()) internal::PutTitle(image, options.title, 28);
  return internal::WritePng(path, image, "room map plot");
}

}  // namespace exo::eval
