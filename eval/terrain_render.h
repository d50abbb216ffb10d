// PNG renders of one layer of a core::GridMap (after the Exosense paper's terrain figures): top
// view with x to the right and y up -- image rows are flipped, so cell (i, j) is drawn at column
// block i and row block size_y - 1 - j -- each cell a square of `pixels_per_cell` pixels,
// unknown (NaN) cells light grey, with an optional colour bar (legend) right of the map and a
// scale bar in metres below it. Colourings:
//   elevation       viridis (perceptually uniform) from min to max height [m];
//   traversability  the paper's red (RGB 192, 26, 38) at 0 through light yellow (255, 255, 191)
//                   at 0.5 to blue (49, 54, 149) at 1, linearly in RGB (fixed range 0..1);
//   error           inferno from 0 to e_max [m] (dark = small);
//   outcome         a traversability classification (eval::CellOutcome 0..3: true negative red,
//                   false positive orange, false negative light blue, true positive blue), with
//                   a legend of four swatches instead of a colour bar.
// Values outside the range are clamped. Rendering uses OpenCV; no OpenCV type in this header.
#ifndef EXO_EVAL_TERRAIN_RENDER_H_
#define EXO_EVAL_TERRAIN_RENDER_H_

#include <optional>
#include <string>

#include <Eigen/Core>

#include "core/grid_map.h"
#include "core/status.h"
#include "eval/trajectory_plot.h"  // Rgb.

namespace exo::eval {

enum class TerrainColouring { kElevation, kTraversability, kError, kOutcome };

inline constexpr Rgb kUnknownCellRgb{211, 211, 211};
inline constexpr Rgb kUntraversableRgb{192, 26, 38};
inline constexpr Rgb kTraversabilityMidRgb{255, 255, 191};
inline constexpr Rgb kTraversableRgb{49, 54, 149};
inline constexpr Rgb kFalsePositiveRgb{255, 150, 0};    // Called traversable, is not: dangerous.
inline constexpr Rgb kFalseNegativeRgb{140, 200, 255};  // Traversable, called not: lost space.

// Colour of a value normalised to [0, 1] (clamped; NaN gives kUnknownCellRgb) in a colouring;
// for kOutcome the value is the outcome / 3.
Rgb TerrainColour(TerrainColouring colouring, double normalised);

struct TerrainRenderOptions {
  TerrainColouring colouring = TerrainColouring::kElevation;
  // Colour range of elevation and error. Unset: elevation uses the finite minimum and maximum of
  // the layer, error uses 0 and the finite maximum; traversability is always 0..1 and outcome
  // 0..3. A degenerate
  // range (max <= min) is widened to min + 1 mm. Default: automatic.
  std::optional<double> min_value, max_value;
  int pixels_per_cell = 4;  // Side of a cell's square [px], 1..64. Default: 4.
  bool legend = true;       // Colour bar with min, middle and max labels. Default: yes.
  bool scale_bar = true;    // A 1/2/5 x 10^k metre bar of at most a third of the map. Default: yes.
  std::string label;        // Colour bar title; empty = the layer name with its unit.

  // InvalidArgument for pixels_per_cell out of range or non-finite range values.
  Status Validate() const;
};

// Where the map lies in the image: cell (i, j)'s square has its top-left pixel at
// (map_left_px + i * ppc, map_top_px + (size_y - 1 - j) * ppc).
struct TerrainRenderLayout {
  int width_px = 0, height_px = 0;
  int map_left_px = 0, map_top_px = 0;
  int pixels_per_cell = 1;
  int size_y = 0;
  // Centre pixel (column, row) of a cell's square.
  Eigen::Vector2i CellCentrePixel(int i, int j) const;
};
TerrainRenderLayout ComputeTerrainRenderLayout(const core::GridMap& grid,
                                               const TerrainRenderOptions& options = {});

// An overlay for a map viewer: one RGBA pixel per cell, row 0 the cell row of largest y (north
// up), unknown cells transparent, values coloured over [lo, hi] (traversability: 0..1). Whoever
// draws it places it at the grid's origin and size. InvalidArgument for a missing layer or
// hi <= lo.
StatusOr<std::string> RenderGridOverlayPng(const core::GridMap& grid, const std::string& layer,
                                           TerrainColouring colouring, double lo, double hi);

// PNG bytes of the render. InvalidArgument for bad options, a missing layer, or an image larger
// than 16384 px on a side (lower pixels_per_cell).
StatusOr<std::string> RenderGridPng(const core::GridMap& grid, const std::string& layer,
                                    const TerrainRenderOptions& options = {});

// RenderGridPng written to `path` (created or truncated). InvalidArgument naming the path when it
// cannot be opened, DataLoss when writing fails.
Status WriteGridPng(const std::string& path, const core::GridMap& grid, const std::string& layer,
                    const TerrainRenderOptions& options = {});

}  // namespace exo::eval

#endif  // EXO_EVAL_TERRAIN_RENDER_H_
