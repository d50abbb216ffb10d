// Line plots written as PNG: y against x for one or more named series (CPU use over time,
// precision / recall / F-score against a threshold), with ticks, a grid and a legend. Rendering
// uses OpenCV (an implementation detail: no OpenCV type in this header).
#ifndef EXO_EVAL_LINE_PLOT_H_
#define EXO_EVAL_LINE_PLOT_H_

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"
#include "eval/trajectory_plot.h"

namespace exo::eval {

struct LineSeries {
  std::string label;                    // Legend entry.
  std::vector<Eigen::Vector2d> points;  // (x, y); non-finite points break the line.
  Rgb colour{31, 119, 180};
  bool dashed = false;
};

struct LinePlotOptions {
  int width_px = 900;   // Whole image, [400, 8000]. Default: 900.
  int height_px = 500;  // [300, 8000]. Default: 500.
  std::string title;    // Empty = none.
  std::string x_label, y_label;
  // Axis ranges; unset = the finite extent of all series (a degenerate one widened by 1).
  std::optional<double> x_min, x_max, y_min, y_max;
};

// Renders and writes the PNG (created or truncated, whatever its extension). InvalidArgument for
// an image size out of range, no series, no finite point, or a file that cannot be opened (the
// message names it); DataLoss when writing fails part-way.
Status WriteLinePlot(const std::string& path, const std::vector<LineSeries>& series,
                     const LinePlotOptions& options = {});

}  // namespace exo::eval

#endif  // EXO_EVAL_LINE_PLOT_H_
