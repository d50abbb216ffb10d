#include "eval/internal/plot_util.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace exo::eval::internal {

static_assert(kFont == cv::FONT_HERSHEY_SIMPLEX);

double NiceStep(double value) {
  if (!(value > 0.0) || !std::isfinite(value)) return 1.0;
  const double power = std::pow(10.0, std::floor(std::log10(value)));
  for (double m : {1.0, 2.0, 5.0}) {
    if (m * power >= value * (1 - 1e-9)) return m * power;
  }
  return 10.0 * power;
}

std::string FormatTick(double value, double step) {
  const int decimals = std::max(0, -static_cast<int>(std::floor(std::log10(step) + 1e-9)));
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals,
                std::abs(value) < 0.5 * step ? 0.0 : value);
  return buffer;
}

void PutText(cv::Mat& image, const std::string& text, cv::Point origin, double scale,
             const cv::Scalar& colour) {
  cv::putText(image, text, origin, kFont, scale, colour, 1, cv::LINE_AA);
}

cv::Size TextSize(const std::string& text, double scale) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, 1, &baseline);
}

void PutTitle(cv::Mat& image, const std::string& text, int baseline_row) {
  const double scale = 0.6;
  // A title wider than the image (long file paths) loses its start, marked by "...": the file
  // names at the end are what tells plots apart.
  std::string title = text;
  for (size_t cut = 1; TextSize(title, scale).width > image.cols - 20 && cut < text.size(); ++cut) {
    title = "..." + text.substr(cut);
  }
  PutText(image, title, {(image.cols - TextSize(title, scale).width) / 2, baseline_row}, scale,
          cv::Scalar(0, 0, 0));
}

StatusOr<std::string> EncodePng(const cv::Mat& image, const std::string& what) {
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", image, png)) return InternalError(what + ": PNG encoding failed");
  } catch (const cv::Exception& e) {
    return InternalError(what + ": PNG encoding failed: " + e.what());
  }
  return std::string(png.begin(), png.end());
}

Status WriteFile(const std::string& path, const std::string& bytes, const std::string& what) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    return InvalidArgumentError("cannot open " + what + " '" + path +
                                "' for writing: " + std::strerror(errno));
  }
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) return DataLossError("error writing " + what + " '" + path + "'");
  return Status::Ok();
}

Status WritePng(const std::string& path, const cv::Mat& image, const std::string& what) {
  EXO_ASSIGN_OR_RETURN(const std::string png, EncodePng(image, what));
  return WriteFile(path, png, what);
}

}  // namespace exo::eval::internal
