// Top-view (x-y) plot of a ground-truth trajectory and an estimate aligned to it, written as PNG:
// equal scale on both axes, metre ticks and grid, a scale bar, a legend, start (circle) and end
// (square) markers, and optionally the estimate coloured by its per-pose error with a colour bar.
// Rendering uses OpenCV (an implementation detail: no OpenCV type in this header).
#ifndef EXO_EVAL_TRAJECTORY_PLOT_H_
#define EXO_EVAL_TRAJECTORY_PLOT_H_

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/status.h"

namespace exo::eval {

struct Rgb {
  uint8_t r = 0, g = 0, b = 0;
};
inline constexpr Rgb kPlotBackgroundRgb{255, 255, 255};
inline constexpr Rgb kPlotGroundTruthRgb{30, 30, 30};
inline constexpr Rgb kPlotEstimateRgb{31, 119, 180};
// Colour of an estimate segment whose error is unknown (NaN) in colour-by-error mode.
inline constexpr Rgb kPlotUnknownErrorRgb{170, 170, 170};

// Colour of a normalised error in [0, 1] (clamped): blue, cyan, green, yellow, red.
Rgb ErrorColour(double normalised_error);

struct TrajectoryPlotOptions {
  int width_px = 900;   // Whole image. Default: 900.
  int height_px = 800;  // Default: 800.
  std::string title;    // Top line; empty = none. Default: none.
  // Line thickness of both trajectories [px]. Default: 2.
  int line_thickness_px = 2;

  // InvalidArgument when the image is smaller than 400 x 300 or larger than 8000 x 8000, or the
  // thickness is outside [1, 10].
  Status Validate() const;
};

struct TrajectoryPlotInput {
  std::vector<Eigen::Vector3d>
      groundtruth_m;                        // Positions in the ground-truth world frame; z unused.
  std::vector<Eigen::Vector3d> estimate_m;  // Positions aligned into the same frame.
  // Empty, or one error [m] per estimate position: the estimate is then drawn in ErrorColour of
  // error / max error (segments take the mean of their two ends; NaN ends draw in
  // kPlotUnknownErrorRgb) and a colour bar is added.
  std::vector<double> estimate_error_m;
  std::string error_label = "error [m]";              // Colour bar title.
  std::string estimate_label = "estimate (aligned)";  // The estimate's legend entry.
  // Positions drawn as orange triangles (e.g. accepted relocalisation fixes), in the same frame;
  // when there are any, the legend lists them as `markers_label`.
  std::vector<Eigen::Vector3d> markers_m;
  std::string markers_label = "fixes";
};

// World x-y [m] to image pixels (column right, row down), equal scale on both axes.
class PlotLayout {
 public:
  Eigen::Vector2d ToPixel(const Eigen::Vector2d& xy_m) const;
  Eigen::Vector2d ToMetres(const Eigen::Vector2d& pixel) const;
  double pixels_per_metre() const { return pixels_per_metre_; }
  // The data area, in pixels: [left, right) x [top, bottom).
  int left_px() const { return left_; }
  int top_px() const { return top_; }
  int right_px() const { return right_; }
  int bottom_px() const { return bottom_; }

 private:
  friend PlotLayout ComputePlotLayout(const TrajectoryPlotInput&, const TrajectoryPlotOptions&);
  int left_ = 0, top_ = 0, right_ = 0, bottom_ = 0;
  double pixels_per_metre_ = 1.0;
  Eigen::Vector2d centre_m_ = Eigen::Vector2d::Zero();
};

// The layout WriteTrajectoryPlot uses: all finite positions of both trajectories and the markers
// fit the data area with 5% padding, centred; a degenerate extent (one point, nothing finite) shows
// 1 m around it.
PlotLayout ComputePlotLayout(const TrajectoryPlotInput& input,
                             const TrajectoryPlotOptions& options = {});

// Renders and writes the PNG (creating or truncating `path`, whatever its extension). Non-finite
// positions break the line. Fails with InvalidArgument for bad options, an error vector of the
// wrong size, no finite ground-truth position or a file that cannot be opened for writing (the
// message names it), and with DataLoss when writing fails part-way.
Status WriteTrajectoryPlot(const std::string& path, const TrajectoryPlotInput& input,
                           const TrajectoryPlotOptions& options = {});

}  // namespace exo::eval

#endif  // EXO_EVAL_TRAJECTORY_PLOT_H_
