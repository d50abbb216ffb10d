#include "eval/terrain_render.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "eval/internal/plot_util.h"

namespace exo::eval {
namespace {

constexpr int kMarginPx = 10;
constexpr int kLegendTitlePx = 22;  // Above the map, when there is a legend.
constexpr int kLegendGapPx = 20;    // Map to colour bar.
constexpr int kBarWidthPx = 16;
constexpr int kLegendWidthPx = 110;  // Gap, bar and labels.
constexpr int kMinBarHeightPx = 100;
constexpr int kScaleBarBlockPx = 36;  // Below the map.
constexpr int kMaxSidePx = 16384;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kFontScale = 0.4;
const cv::Scalar kTextColour(40, 40, 40);
const cv::Scalar kFrameColour(120, 120, 120);

cv::Scalar ToScalar(Rgb c) { return cv::Scalar(c.b, c.g, c.r); }

Rgb Mix(Rgb a, Rgb b, double w) {
  const auto lerp = [w](uint8_t x, uint8_t y) {
    return static_cast<uint8_t>(std::lround(x + w * (static_cast<double>(y) - x)));
  };
  return {lerp(a.r, b.r), lerp(a.g, b.g), lerp(a.b, b.b)};
}

// 256-entry lookup table of an OpenCV colour map, as RGB.
std::vector<Rgb> ColourMapTable(int map) {
  cv::Mat ramp(256, 1, CV_8UC1), colours;
  for (int k = 0; k < 256; ++k) ramp.at<uint8_t>(k) = static_cast<uint8_t>(k);
  cv::applyColorMap(ramp, colours, map);
  std::vector<Rgb> table(256);
  for (int k = 0; k < 256; ++k) {
    const cv::Vec3b bgr = colours.at<cv::Vec3b>(k);
    table[k] = {bgr[2], bgr[1], bgr[0]};
  }
  return table;
}

// 1, 2 or 5 times a power of ten, the largest not above `value`.
double NiceLengthBelow(double value) {
  const double power = std::pow(10.0, std::floor(std::log10(value)));
  for (double m : {5.0, 2.0, 1.0}) {
    if (m * power <= value * (1 + 1e-9)) return m * power;
  }
  return power;
}

std::string Format(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.3g", std::abs(value) < 1e-12 ? 0.0 : value);
  return buffer;
}

void PutText(cv::Mat& image, const std::string& text, cv::Point origin) {
  cv::putText(image, text, origin, kFont, kFontScale, kTextColour, 1, cv::LINE_AA);
}

int TextWidth(const std::string& text) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, kFontScale, 1, &baseline).width;
}

std::string DefaultLabel(TerrainColouring colouring, const std::string& layer) {
  switch (colouring) {
    case TerrainColouring::kElevation:
    case TerrainColouring::kError:
      return layer + " [m]";
    case TerrainColouring::kTraversability:
      return layer + " [0..1]";
    case TerrainColouring::kOutcome:
      return layer;
  }
  return layer;
}

}  // namespace

Rgb TerrainColour(TerrainColouring colouring, double normalised) {
  if (std::isnan(normalised)) return kUnknownCellRgb;
  const double v = std::clamp(normalised, 0.0, 1.0);
  if (colouring == TerrainColouring::kOutcome) {
    static constexpr Rgb kOutcomes[] = {kUntraversableRgb, kFalsePositiveRgb, kFalseNegativeRgb,
                                        kTraversableRgb};
    return kOutcomes[std::lround(v * 3)];
  }
  if (colouring == TerrainColouring::kTraversability) {
    return v < 0.5 ? Mix(kUntraversableRgb, kTraversabilityMidRgb, 2 * v)
                   : Mix(kTraversabilityMidRgb, kTraversableRgb, 2 * v - 1);
  }
  static const std::vector<Rgb> viridis = ColourMapTable(cv::COLORMAP_VIRIDIS);
  static const std::vector<Rgb> inferno = ColourMapTable(cv::COLORMAP_INFERNO);
  const std::vector<Rgb>& table = colouring == TerrainColouring::kElevation ? viridis : inferno;
  return table[static_cast<size_t>(std::lround(v * 255))];
}

Status TerrainRenderOptions::Validate() const {
  if (pixels_per_cell < 1 || pixels_per_cell > 64) {
    return InvalidArgumentError("pixels_per_cell must be in [1, 64], got " +
                                std::to_string(pixels_per_cell));
  }
  if ((min_value && !std::isfinite(*min_value)) || (max_value && !std::isfinite(*max_value))) {
    return InvalidArgumentError("min_value and max_value must be finite");
  }
  return Status::Ok();
}

Eigen::Vector2i TerrainRenderLayout::CellCentrePixel(int i, int j) const {
  return {map_left_px + i * pixels_per_cell + pixels_per_cell / 2,
          map_top_px + (size_y - 1 - j) * pixels_per_cell + pixels_per_cell / 2};
}

TerrainRenderLayout ComputeTerrainRenderLayout(const core::GridMap& grid,
                                               const TerrainRenderOptions& options) {
  TerrainRenderLayout layout;
  layout.pixels_per_cell = options.pixels_per_cell;
  layout.size_y = grid.size_y();
  layout.map_left_px = kMarginPx;
  layout.map_top_px = kMarginPx + (options.legend ? kLegendTitlePx : 0);
  const int map_w = grid.size_x() * options.pixels_per_cell;
  const int map_h = grid.size_y() * options.pixels_per_cell;
  layout.width_px = kMarginPx + std::max(map_w, options.scale_bar ? 90 : 0) +
                    (options.legend ? kLegendWidthPx : 0) + kMarginPx;
  layout.height_px = layout.map_top_px + std::max(map_h, options.legend ? kMinBarHeightPx : 0) +
                     (options.scale_bar ? kScaleBarBlockPx : 0) + kMarginPx;
  return layout;
}

StatusOr<std::string> RenderGridPng(const core::GridMap& grid, const std::string& layer,
                                    const TerrainRenderOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  if (!grid.HasLayer(layer)) {
    return InvalidArgumentError("terrain render: the grid has no layer '" + layer + "'");
  }
  const TerrainRenderLayout layout = ComputeTerrainRenderLayout(grid, options);
  if (layout.width_px > kMaxSidePx || layout.height_px > kMaxSidePx) {
    return InvalidArgumentError("terrain render: " + std::to_string(layout.width_px) + " x " +
                                std::to_string(layout.height_px) +
                                " px exceeds 16384 px a side; lower pixels_per_cell");
  }
  const core::GridMap::Layer& values = grid.layer(layer);

  // Colour range.
  double lo = 0.0, hi = options.colouring == TerrainColouring::kOutcome ? 3.0 : 1.0;
  if (options.colouring == TerrainColouring::kElevation ||
      options.colouring == TerrainColouring::kError) {
    double finite_min = std::numeric_limits<double>::infinity(), finite_max = -finite_min;
    for (int i = 0; i < grid.size_x(); ++i) {
      for (int j = 0; j < grid.size_y(); ++j) {
        if (!std::isfinite(values(i, j))) continue;
        finite_min = std::min<double>(finite_min, values(i, j));
        finite_max = std::max<double>(finite_max, values(i, j));
      }
    }
    if (!std::isfinite(finite_min)) finite_min = finite_max = 0.0;  // Nothing known.
    lo = options.min_value.value_or(options.colouring == TerrainColouring::kError ? 0.0
                                                                                  : finite_min);
    hi = options.max_value.value_or(finite_max);
    if (!(hi > lo)) hi = lo + 1e-3;
  }

  cv::Mat image(layout.height_px, layout.width_px, CV_8UC3, cv::Scalar(255, 255, 255));
  const int ppc = options.pixels_per_cell;
  for (int i = 0; i < grid.size_x(); ++i) {
    for (int j = 0; j < grid.size_y(); ++j) {
      const float v = values(i, j);
      const Rgb c = TerrainColour(
          options.colouring,
          std::isfinite(v) ? (v - lo) / (hi - lo) : std::numeric_limits<double>::quiet_NaN());
      const int col = layout.map_left_px + i * ppc;
      const int row = layout.map_top_px + (grid.size_y() - 1 - j) * ppc;
      image(cv::Rect(col, row, ppc, ppc)).setTo(ToScalar(c));
    }
  }
  const int map_w = grid.size_x() * ppc, map_h = grid.size_y() * ppc;

  if (options.legend) {
    const int left = layout.map_left_px + map_w + kLegendGapPx;
    const int top = layout.map_top_px;
    if (options.colouring == TerrainColouring::kOutcome) {  // Four swatches.
      static constexpr const char* kNames[] = {"true neg.", "false pos.", "false neg.",
                                               "true pos."};
      for (int k = 0; k < 4; ++k) {
        const int row = top + k * 20;
        cv::rectangle(image, {left, row}, {left + kBarWidthPx - 1, row + 13},
                      ToScalar(TerrainColour(options.colouring, k / 3.0)), cv::FILLED);
        cv::rectangle(image, {left - 1, row - 1}, {left + kBarWidthPx, row + 14}, kFrameColour, 1);
        PutText(image, kNames[k], {left + kBarWidthPx + 5, row + 11});
      }
    } else {  // Colour bar with min, middle and max.
      const int bottom = top + std::max(map_h, kMinBarHeightPx) - 1;
      for (int row = top; row <= bottom; ++row) {
        const double fraction = static_cast<double>(bottom - row) / std::max(1, bottom - top);
        cv::line(image, {left, row}, {left + kBarWidthPx - 1, row},
                 ToScalar(TerrainColour(options.colouring, fraction)), 1);
      }
      cv::rectangle(image, {left - 1, top - 1}, {left + kBarWidthPx, bottom + 1}, kFrameColour, 1);
      for (double fraction : {0.0, 0.5, 1.0}) {
        const int row = bottom - static_cast<int>(std::lround(fraction * (bottom - top)));
        cv::line(image, {left + kBarWidthPx, row}, {left + kBarWidthPx + 4, row}, kFrameColour, 1);
        PutText(image, Format(lo + fraction * (hi - lo)), {left + kBarWidthPx + 7, row + 4});
      }
    }
    const std::string label =
        options.label.empty() ? DefaultLabel(options.colouring, layer) : options.label;
    // Right-aligned to the image when it is wider than the legend column.
    const int label_left =
        std::max(kMarginPx, std::min(left - 4, layout.width_px - kMarginPx - TextWidth(label)));
    PutText(image, label, {label_left, top - 8});
  }

  if (options.scale_bar) {
    const double map_width_m = grid.size_x() * grid.resolution_m();
    const double length_m = NiceLengthBelow(std::max(map_width_m / 3, grid.resolution_m()));
    const int length_px =
        std::max(1, static_cast<int>(std::lround(length_m / grid.resolution_m() * ppc)));
    const int row = layout.map_top_px + std::max(map_h, options.legend ? kMinBarHeightPx : 0) + 14;
    const int left = layout.map_left_px;
    cv::rectangle(image, {left, row - 2}, {left + length_px - 1, row + 2}, kTextColour, cv::FILLED);
    PutText(image, Format(length_m) + " m", {left, row + 18});
  }

  return internal::EncodePng(image, "terrain render");
}

Status WriteGridPng(const std::string& path, const core::GridMap& grid, const std::string& layer,
                    const TerrainRenderOptions& options) {
  EXO_ASSIGN_OR_RETURN(const std::string png, RenderGridPng(grid, layer, options));
  return internal::WriteFile(path, png, "terrain render");
}

StatusOr<std::string> RenderGridOverlayPng(const core::GridMap& grid, const std::string& layer,
                                           TerrainColouring colouring, double lo, double hi) {
  if (!grid.HasLayer(layer)) {
    return InvalidArgumentError("terrain overlay: no layer '" + layer + "'");
  }
  if (!(std::isfinite(lo) && std::isfinite(hi) && hi > lo)) {
    return InvalidArgumentError("terrain overlay: the colour range must be finite with max > min");
  }
  if (grid.size_x() < 1 || grid.size_y() < 1 || grid.size_x() > 16384 || grid.size_y() > 16384) {
    return InvalidArgumentError("terrain overlay: grid size out of range");
  }
  const core::GridMap::Layer& values = grid.layer(layer);
  cv::Mat image(grid.size_y(), grid.size_x(), CV_8UC4, cv::Scalar(0, 0, 0, 0));
  for (int j = 0; j < grid.size_y(); ++j) {
    cv::Vec4b* row = image.ptr<cv::Vec4b>(grid.size_y() - 1 - j);
    for (int i = 0; i < grid.size_x(); ++i) {
      const float v = values(i, j);
      if (!std::isfinite(v)) continue;
      const Rgb c = TerrainColour(colouring, std::clamp((v - lo) / (hi - lo), 0.0, 1.0));
      row[i] = cv::Vec4b(c.b, c.g, c.r, 255);
    }
  }
  return internal::EncodePng(image, "terrain overlay");
}

}  // namespace exo::eval
