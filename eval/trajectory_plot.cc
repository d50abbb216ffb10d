#include "eval/trajectory_plot.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "eval/internal/plot_util.h"

namespace exo::eval {
namespace {

// Margins around the data area [px]: room for the title and legend above, tick labels left and
// below, the colour bar right.
constexpr int kTitleHeightPx = 30;
constexpr int kLegendHeightPx = 30;
constexpr int kTopPadPx = 8;
constexpr int kLeftMarginPx = 70;
constexpr int kBottomMarginPx = 56;
constexpr int kRightMarginPx = 24;
constexpr int kColourBarMarginPx = 100;
constexpr double kPadding = 1.1;  // Data extent * 1.1 fits the area: 5% free on each side.

using internal::FormatTick;
using internal::kFrameColour;
using internal::kGridColour;
using internal::kTextColour;
using internal::NiceStep;
using internal::PutText;
using internal::TextSize;
using internal::ToScalar;

bool IsFinite(const Eigen::Vector3d& p) { return std::isfinite(p.x()) && std::isfinite(p.y()); }

cv::Point ToPoint(const Eigen::Vector2d& pixel) {
  return cv::Point(static_cast<int>(std::lround(pixel.x())),
                   static_cast<int>(std::lround(pixel.y())));
}

void DrawStartMarker(cv::Mat& image, cv::Point at, const cv::Scalar& colour) {
  cv::circle(image, at, 6, colour, 2, cv::LINE_AA);
}

void DrawEndMarker(cv::Mat& image, cv::Point at, const cv::Scalar& colour) {
  cv::rectangle(image, at - cv::Point(5, 5), at + cv::Point(5, 5), colour, 2, cv::LINE_AA);
}

void DrawPath(cv::Mat& image, const PlotLayout& layout, const std::vector<Eigen::Vector3d>& path,
              const std::vector<cv::Scalar>& segment_colours, int thickness) {
  for (size_t k = 1; k < path.size(); ++k) {
    if (!IsFinite(path[k - 1]) || !IsFinite(path[k])) continue;
    cv::line(image, ToPoint(layout.ToPixel(path[k - 1].head<2>())),
             ToPoint(layout.ToPixel(path[k].head<2>())), segment_colours[k - 1], thickness,
             cv::LINE_AA);
  }
}

void DrawEndpoints(cv::Mat& image, const PlotLayout& layout,
                   const std::vector<Eigen::Vector3d>& path, const cv::Scalar& colour) {
  const auto first = std::find_if(path.begin(), path.end(), IsFinite);
  const auto last = std::find_if(path.rbegin(), path.rend(), IsFinite);
  if (first == path.end()) return;
  DrawStartMarker(image, ToPoint(layout.ToPixel(first->head<2>())), colour);
  DrawEndMarker(image, ToPoint(layout.ToPixel(last->head<2>())), colour);
}

void DrawAxes(cv::Mat& image, const PlotLayout& layout) {
  const cv::Point top_left(layout.left_px(), layout.top_px());
  const cv::Point bottom_right(layout.right_px() - 1, layout.bottom_px() - 1);
  const Eigen::Vector2d min_m =
      layout.ToMetres(Eigen::Vector2d(layout.left_px(), layout.bottom_px()));
  const Eigen::Vector2d max_m =
      layout.ToMetres(Eigen::Vector2d(layout.right_px(), layout.top_px()));
  const double step = NiceStep(std::max(max_m.x() - min_m.x(), max_m.y() - min_m.y()) / 8.0);
  for (double x = std::ceil(min_m.x() / step) * step; x <= max_m.x(); x += step) {
    const int col = ToPoint(layout.ToPixel(Eigen::Vector2d(x, 0))).x;
    cv::line(image, {col, top_left.y}, {col, bottom_right.y}, kGridColour, 1);
    cv::line(image, {col, bottom_right.y}, {col, bottom_right.y + 5}, kFrameColour, 1);
    const std::string label = FormatTick(x, step);
    PutText(image, label, {col - TextSize(label).width / 2, bottom_right.y + 20});
  }
  for (double y = std::ceil(min_m.y() / step) * step; y <= max_m.y(); y += step) {
    const int row = ToPoint(layout.ToPixel(Eigen::Vector2d(0, y))).y;
    cv::line(image, {top_left.x, row}, {bottom_right.x, row}, kGridColour, 1);
    cv::line(image, {top_left.x - 5, row}, {top_left.x, row}, kFrameColour, 1);
    const std::string label = FormatTick(y, step);
    PutText(image, label, {top_left.x - 9 - TextSize(label).width, row + 5});
  }
  cv::rectangle(image, top_left, bottom_right, kFrameColour, 1);
  const std::string x_label = "x [m]";
  PutText(image, x_label,
          {(top_left.x + bottom_right.x - TextSize(x_label).width) / 2, bottom_right.y + 42});
  PutText(image, "y [m]", {8, top_left.y + 14});
}

// A bar of a round length in the bottom-right corner of the data area.
void DrawScaleBar(cv::Mat& image, const PlotLayout& layout) {
  const double width_m = (layout.right_px() - layout.left_px()) / layout.pixels_per_metre();
  const double length_m = NiceStep(width_m / 6.0);
  const int length_px = static_cast<int>(std::lround(length_m * layout.pixels_per_metre()));
  const int right = layout.right_px() - 16;
  const int row = layout.bottom_px() - 16;
  const int left = right - length_px;
  const std::string label = FormatTick(length_m, length_m) + " m";
  const cv::Size text = TextSize(label);
  cv::rectangle(image, {left - 6, row - text.height - 16}, {right + 6, row + 8},
                ToScalar(kPlotBackgroundRgb), cv::FILLED);
  cv::line(image, {left, row}, {right, row}, cv::Scalar(0, 0, 0), 3);
  cv::line(image, {left, row - 6}, {left, row + 6}, cv::Scalar(0, 0, 0), 2);
  cv::line(image, {right, row - 6}, {right, row + 6}, cv::Scalar(0, 0, 0), 2);
  PutText(image, label, {(left + right - text.width) / 2, row - 9});
}

constexpr Rgb kMarkerRgb{255, 127, 14};

void DrawTriangle(cv::Mat& image, cv::Point at, const cv::Scalar& colour) {
  const std::vector<cv::Point> corners = {at + cv::Point(0, -6), at + cv::Point(5, 4),
                                          at + cv::Point(-5, 4)};
  cv::fillConvexPoly(image, corners, colour, cv::LINE_AA);
  cv::polylines(image, corners, true, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
}

void DrawLegend(cv::Mat& image, int left, int row, bool by_error,
                const TrajectoryPlotInput& input) {
  int x = left;
  auto swatch = [&](const std::string& label, auto draw) {
    draw(cv::Point(x, row));
    x += 34;
    PutText(image, label, {x, row + 5});
    x += TextSize(label).width + 22;
  };
  swatch("ground truth", [&](cv::Point at) {
    cv::line(image, at, at + cv::Point(26, 0), ToScalar(kPlotGroundTruthRgb), 2, cv::LINE_AA);
  });
  swatch(by_error ? input.estimate_label + ", by error" : input.estimate_label, [&](cv::Point at) {
    if (!by_error) {
      cv::line(image, at, at + cv::Point(26, 0), ToScalar(kPlotEstimateRgb), 2, cv::LINE_AA);
      return;
    }
    for (int k = 0; k < 26; k += 2) {
      cv::line(image, at + cv::Point(k, 0), at + cv::Point(k + 2, 0),
               ToScalar(ErrorColour(k / 26.0)), 2);
    }
  });
  swatch("start",
         [&](cv::Point at) { DrawStartMarker(image, at + cv::Point(13, 0), kTextColour); });
  swatch("end", [&](cv::Point at) { DrawEndMarker(image, at + cv::Point(13, 0), kTextColour); });
  if (!input.markers_m.empty()) {
    swatch(input.markers_label,
           [&](cv::Point at) { DrawTriangle(image, at + cv::Point(13, 0), ToScalar(kMarkerRgb)); });
  }
}

void DrawColourBar(cv::Mat& image, const PlotLayout& layout, double max_error,
                   const std::string& label) {
  const int left = layout.right_px() + 22;
  const int width = 16;
  const int top = layout.top_px();
  const int bottom = layout.bottom_px() - 1;
  for (int row = top; row <= bottom; ++row) {
    const double value = static_cast<double>(bottom - row) / std::max(1, bottom - top);
    cv::line(image, {left, row}, {left + width, row}, ToScalar(ErrorColour(value)), 1);
  }
  cv::rectangle(image, {left, top}, {left + width, bottom}, kFrameColour, 1);
  char buffer[64];
  for (double fraction : {0.0, 0.5, 1.0}) {
    std::snprintf(buffer, sizeof(buffer), "%.3g", fraction * max_error);
    const int row = bottom - static_cast<int>(std::lround(fraction * (bottom - top)));
    cv::line(image, {left + width, row}, {left + width + 4, row}, kFrameColour, 1);
    PutText(image, buffer, {left + width + 7, row + 5});
  }
  PutText(image, label, {left - 10, bottom + 42});
}

}  // namespace

Rgb ErrorColour(double normalised_error) {
  // Piecewise linear through blue, cyan, green, yellow, red.
  static constexpr Rgb kStops[] = {
      {40, 60, 230}, {0, 200, 220}, {30, 190, 60}, {240, 210, 0}, {220, 30, 30}};
  double v = std::isfinite(normalised_error) ? std::clamp(normalised_error, 0.0, 1.0) : 0.0;
  v *= 4.0;
  const int k = std::min(3, static_cast<int>(v));
  const double a = v - k;
  auto mix = [a](uint8_t p, uint8_t q) {
    return static_cast<uint8_t>(std::lround((1.0 - a) * p + a * q));
  };
  return {mix(kStops[k].r, kStops[k + 1].r), mix(kStops[k].g, kStops[k + 1].g),
          mix(kStops[k].b, kStops[k + 1].b)};
}

Status TrajectoryPlotOptions::Validate() const {
  if (width_px < 400 || height_px < 300 || width_px > 8000 || height_px > 8000) {
    return InvalidArgumentError("trajectory plot: image size " + std::to_string(width_px) + " x " +
                                std::to_string(height_px) +
                                " px outside [400, 8000] x [300, 8000]");
  }
  if (line_thickness_px < 1 || line_thickness_px > 10) {
    return InvalidArgumentError("trajectory plot: line thickness " +
                                std::to_string(line_thickness_px) + " px outside [1, 10]");
  }
  return Status::Ok();
}

Eigen::Vector2d PlotLayout::ToPixel(const Eigen::Vector2d& xy_m) const {
  const Eigen::Vector2d centre_px(0.5 * (left_ + right_), 0.5 * (top_ + bottom_));
  const Eigen::Vector2d d = (xy_m - centre_m_) * pixels_per_metre_;
  return {centre_px.x() + d.x(), centre_px.y() - d.y()};  // Rows grow downwards, y upwards.
}

Eigen::Vector2d PlotLayout::ToMetres(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d centre_px(0.5 * (left_ + right_), 0.5 * (top_ + bottom_));
  return centre_m_ +
         Eigen::Vector2d(pixel.x() - centre_px.x(), centre_px.y() - pixel.y()) / pixels_per_metre_;
}

PlotLayout ComputePlotLayout(const TrajectoryPlotInput& input,
                             const TrajectoryPlotOptions& options) {
  PlotLayout layout;
  const bool by_error = !input.estimate_error_m.empty();
  layout.left_ = kLeftMarginPx;
  layout.top_ = kTopPadPx + (options.title.empty() ? 0 : kTitleHeightPx) + kLegendHeightPx;
  layout.right_ = options.width_px - kRightMarginPx - (by_error ? kColourBarMarginPx : 0);
  layout.bottom_ = options.height_px - kBottomMarginPx;

  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  for (const auto* path : {&input.groundtruth_m, &input.estimate_m, &input.markers_m}) {
    for (const Eigen::Vector3d& p : *path) {
      if (!IsFinite(p)) continue;
      lo = lo.cwiseMin(p.head<2>());
      hi = hi.cwiseMax(p.head<2>());
    }
  }
  if (!(lo.x() <= hi.x())) lo = hi = Eigen::Vector2d::Zero();  // Nothing finite.
  Eigen::Vector2d extent = hi - lo;
  if (extent.maxCoeff() < 1e-9) extent = Eigen::Vector2d::Ones();  // One point: show 1 m.
  extent = extent.cwiseMax(1e-9);
  layout.centre_m_ = 0.5 * (lo + hi);
  layout.pixels_per_metre_ = std::min((layout.right_ - layout.left_) / (kPadding * extent.x()),
                                      (layout.bottom_ - layout.top_) / (kPadding * extent.y()));
  return layout;
}

Status WriteTrajectoryPlot(const std::string& path, const TrajectoryPlotInput& input,
                           const TrajectoryPlotOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  const bool by_error = !input.estimate_error_m.empty();
  if (by_error && input.estimate_error_m.size() != input.estimate_m.size()) {
    return InvalidArgumentError(
        "trajectory plot: " + std::to_string(input.estimate_error_m.size()) + " errors for " +
        std::to_string(input.estimate_m.size()) + " estimate positions");
  }
  if (std::none_of(input.groundtruth_m.begin(), input.groundtruth_m.end(), IsFinite)) {
    return InvalidArgumentError("trajectory plot: no finite ground-truth position to draw");
  }
  const PlotLayout layout = ComputePlotLayout(input, options);
  cv::Mat image(options.height_px, options.width_px, CV_8UC3, ToScalar(kPlotBackgroundRgb));

  DrawAxes(image, layout);
  // Both trajectories fit the data area by construction of the layout.
  const std::vector<cv::Scalar> gt_colours(input.groundtruth_m.size(),
                                           ToScalar(kPlotGroundTruthRgb));
  DrawPath(image, layout, input.groundtruth_m, gt_colours, options.line_thickness_px);

  std::vector<cv::Scalar> est_colours(input.estimate_m.size(), ToScalar(kPlotEstimateRgb));
  double max_error = 0.0;
  if (by_error) {
    for (double e : input.estimate_error_m) {
      if (std::isfinite(e)) max_error = std::max(max_error, e);
    }
    for (size_t k = 1; k < input.estimate_m.size(); ++k) {
      const double e = 0.5 * (input.estimate_error_m[k - 1] + input.estimate_error_m[k]);
      est_colours[k - 1] = std::isfinite(e)
                               ? ToScalar(ErrorColour(max_error > 0 ? e / max_error : 0.0))
                               : ToScalar(kPlotUnknownErrorRgb);
    }
  }
  DrawPath(image, layout, input.estimate_m, est_colours, options.line_thickness_px);
  DrawEndpoints(image, layout, input.groundtruth_m, ToScalar(kPlotGroundTruthRgb));
  DrawEndpoints(image, layout, input.estimate_m, ToScalar(kPlotEstimateRgb));
  for (const Eigen::Vector3d& m : input.markers_m) {
    if (IsFinite(m))
      DrawTriangle(image, ToPoint(layout.ToPixel(m.head<2>())), ToScalar(kMarkerRgb));
  }
  DrawScaleBar(image, layout);

  int row = kTopPadPx;
  if (!options.title.empty()) {
    internal::PutTitle(image, options.title, row + 20);
    row += kTitleHeightPx;
  }
  DrawLegend(image, layout.left_px(), row + kLegendHeightPx / 2, by_error, input);
  if (by_error) DrawColourBar(image, layout, max_error, input.error_label);

  return internal::WritePng(path, image, "plot");
}

}  // namespace exo::eval
