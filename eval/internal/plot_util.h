// Drawing helpers shared by eval's PNG plots (trajectory, line and room-map plots). Internal to
// eval: it includes OpenCV, which eval's public headers never do.
#ifndef EXO_EVAL_INTERNAL_PLOT_UTIL_H_
#define EXO_EVAL_INTERNAL_PLOT_UTIL_H_

#include <opencv2/core.hpp>
#include <string>

#include "core/status.h"
#include "eval/trajectory_plot.h"

namespace exo::eval::internal {

inline constexpr int kFont = 0;  // cv::FONT_HERSHEY_SIMPLEX
inline constexpr double kFontScale = 0.45;
inline const cv::Scalar kTextColour(60, 60, 60);
inline const cv::Scalar kGridColour(232, 232, 232);
inline const cv::Scalar kFrameColour(120, 120, 120);

inline cv::Scalar ToScalar(Rgb c) { return cv::Scalar(c.b, c.g, c.r); }  // OpenCV is BGR.

// 1, 2 or 5 times a power of ten, the smallest not below `value` (1 for a non-positive value).
double NiceStep(double value);

// `value` with as many decimals as `step` needs (values within half a step of 0 print as 0).
std::string FormatTick(double value, double step);

void PutText(cv::Mat& image, const std::string& text, cv::Point origin, double scale = kFontScale,
             const cv::Scalar& colour = kTextColour);
cv::Size TextSize(const std::string& text, double scale = kFontScale);

// `text` centred on the image's top row band, its start cut ("...") to fit the width.
void PutTitle(cv::Mat& image, const std::string& text, int baseline_row);

// `image` as PNG bytes; Internal naming `what` when encoding fails.
StatusOr<std::string> EncodePng(const cv::Mat& image, const std::string& what);

// Writes `bytes` to `path` (created or truncated). InvalidArgument naming `what` and the path when
// it cannot be opened, DataLoss when writing fails.
Status WriteFile(const std::string& path, const std::string& bytes, const std::string& what);

// EncodePng then WriteFile: PNG whatever the path's extension.
Status WritePng(const std::string& path, const cv::Mat& image, const std::string& what);

}  // namespace exo::eval::internal

#endif  // EXO_EVAL_INTERNAL_PLOT_UTIL_H_
