#include "eval/line_plot.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "eval/internal/plot_util.h"

namespace exo::eval {
namespace {

using internal::FormatTick;
using internal::kFrameColour;
using internal::kGridColour;
using internal::NiceStep;
using internal::PutText;
using internal::TextSize;
using internal::ToScalar;

constexpr int kLeftMarginPx = 70, kRightMarginPx = 24, kBottomMarginPx = 56;

bool Finite(const Eigen::Vector2d& p) { return std::isfinite(p.x()) && std::isfinite(p.y()); }

// [lo, hi] of one coordinate over all series, or the given bounds.
void Range(const std::vector<LineSeries>& series, int axis, std::optional<double> min_given,
           std::optional<double> max_given, double* lo, double* hi) {
  *lo = std::numeric_limits<double>::infinity();
  *hi = -*lo;
  for (const LineSeries& s : series) {
    for (const Eigen::Vector2d& p : s.points) {
      if (!Finite(p)) continue;
      *lo = std::min(*lo, p[axis]);
      *hi = std::max(*hi, p[axis]);
    }
  }
  if (min_given) *lo = *min_given;
  if (max_given) *hi = *max_given;
  if (!(*hi > *lo)) *hi = *lo + 1.0;
}

}  // namespace

Status WriteLinePlot(const std::string& path, const std::vector<LineSeries>& series,
                     const LinePlotOptions& options) {
  if (options.width_px < 400 || options.height_px < 300 || options.width_px > 8000 ||
      options.height_px > 8000) {
    return InvalidArgumentError("line plot: image size " + std::to_string(options.width_px) +
                                " x " + std::to_string(options.height_px) +
                                " px outside [400, 8000] x [300, 8000]");
  }
  const bool any_finite = std::any_of(series.begin(), series.end(), [](const LineSeries& s) {
    return std::any_of(s.points.begin(), s.points.end(), Finite);
  });
  if (!any_finite) return InvalidArgumentError("line plot '" + path + "': no finite point to draw");

  double x_lo, x_hi, y_lo, y_hi;
  Range(series, 0, options.x_min, options.x_max, &x_lo, &x_hi);
  Range(series, 1, options.y_min, options.y_max, &y_lo, &y_hi);
  const int top = 8 + (options.title.empty() ? 0 : 30) + 30;  // Title, then the legend.
  const int left = kLeftMarginPx, right = options.width_px - kRightMarginPx;
  const int bottom = options.height_px - kBottomMarginPx;
  const auto to_pixel = [&](const Eigen::Vector2d& p) {
    return cv::Point(
        static_cast<int>(std::lround(left + (p.x() - x_lo) / (x_hi - x_lo) * (right - left))),
        static_cast<int>(std::lround(bottom - (p.y() - y_lo) / (y_hi - y_lo) * (bottom - top))));
  };

  cv::Mat image(options.height_px, options.width_px, CV_8UC3, ToScalar(kPlotBackgroundRgb));
  const double x_step = NiceStep((x_hi - x_lo) / 8.0), y_step = NiceStep((y_hi - y_lo) / 6.0);
  for (double x = std::ceil(x_lo / x_step) * x_step; x <= x_hi + 1e-9 * x_step; x += x_step) {
    const int col = to_pixel({x, y_lo}).x;
    cv::line(image, {col, top}, {col, bottom}, kGridColour, 1);
    const std::string label = FormatTick(x, x_step);
    PutText(image, label, {col - TextSize(label).width / 2, bottom + 20});
  }
  for (double y = std::ceil(y_lo / y_step) * y_step; y <= y_hi + 1e-9 * y_step; y += y_step) {
    const int row = to_pixel({x_lo, y}).y;
    cv::line(image, {left, row}, {right, row}, kGridColour, 1);
    const std::string label = FormatTick(y, y_step);
    PutText(image, label, {left - 9 - TextSize(label).width, row + 5});
  }
  cv::rectangle(image, {left, top}, {right, bottom}, kFrameColour, 1);
  PutText(image, options.x_label,
          {(left + right - TextSize(options.x_label).width) / 2, bottom + 42});
  PutText(image, options.y_label, {8, top - 8});

  // Lines clipped to the data area: a fixed range may cut a series.
  cv::Mat area = image(cv::Rect(left, top, right - left + 1, bottom - top + 1));
  const cv::Point shift(-left, -top);
  for (const LineSeries& s : series) {
    const cv::Scalar colour = ToScalar(s.colour);
    for (size_t k = 1; k < s.points.size(); ++k) {
      if (!Finite(s.points[k - 1]) || !Finite(s.points[k])) continue;
      const cv::Point a = to_pixel(s.points[k - 1]) + shift, b = to_pixel(s.points[k]) + shift;
      if (!s.dashed) {
        cv::line(area, a, b, colour, 2, cv::LINE_AA);
        continue;
      }
      const double length = std::hypot(b.x - a.x, b.y - a.y);
      for (double d = 0; d < length; d += 12) {
        const double e = std::min(length, d + 7);
        cv::line(area, a + (b - a) * (d / length), a + (b - a) * (e / length), colour, 2,
                 cv::LINE_AA);
      }
    }
    if (s.points.size() == 1 && Finite(s.points[0])) {
      cv::circle(area, to_pixel(s.points[0]) + shift, 4, colour, cv::FILLED, cv::LINE_AA);
    }
  }

  int row = 8;
  if (!options.title.empty()) {
    internal::PutTitle(image, options.title, row + 20);
    row += 30;
  }
  int x = std::max(left, 8 + TextSize(options.y_label).width + 24);  // Right of the y label.
  for (const LineSeries& s : series) {
    const cv::Point at(x, row + 15);
    for (int k = 0; k < 26; k += s.dashed ? 12 : 26) {
      cv::line(image, at + cv::Point(k, 0),
               at + cv::Point(std::min(26, k + (s.dashed ? 7 : 26)), 0), ToScalar(s.colour), 2,
               cv::LINE_AA);
    }
    x += 34;
    PutText(image, s.label, {x, row + 20});
    x += TextSize(s.label).width + 22;
  }
  return internal::WritePng(path, image, "line plot");
}

}  // namespace exo::eval
