#include "pipeline/odometry/internal/klt.h"

#include <cmath>
#include <string>

#include <opencv2/video/tracking.hpp>

namespace exo::pipeline::internal {

Status CheckKlt(const char* where, int window_px, int levels, int iterations, double epsilon,
                double fb_threshold) {
  const std::string w = std::string(where) + ": ";
  if (window_px < 5 || window_px % 2 == 0) {
    return InvalidArgumentError(w + "klt_window_px must be odd and >= 5, got " +
                                std::to_string(window_px));
  }
  if (levels < 0 || levels > 6) {
    return InvalidArgumentError(w + "klt_pyramid_levels must be in 0..6, got " +
                                std::to_string(levels));
  }
  if (iterations < 1) return InvalidArgumentError(w + "klt_max_iterations must be >= 1");
  if (!std::isfinite(epsilon) || epsilon <= 0) {
    return InvalidArgumentError(w + "klt_epsilon_px must be finite and > 0");
  }
  if (!std::isfinite(fb_threshold) || fb_threshold <= 0) {
    return InvalidArgumentError(w + "fb_threshold_px must be finite and > 0");
  }
  return Status::Ok();
}

Status CheckImage(const char* what, const cv::Mat& image, int width, int height) {
  if (image.empty()) return InvalidArgumentError(std::string(what) + ": empty image");
  if (image.type() != CV_8UC1) {
    return InvalidArgumentError(
        std::string(what) + ": expected an 8-bit grey image (CV_8UC1), got " +
        std::to_string(image.channels()) + " channel(s) of depth " + std::to_string(image.depth()));
  }
  if (width > 0 && (image.cols != width || image.rows != height)) {
    return InvalidArgumentError(std::string(what) + ": image is " + std::to_string(image.cols) +
                                "x" + std::to_string(image.rows) + " but the camera is " +
                                std::to_string(width) + "x" + std::to_string(height));
  }
  return Status::Ok();
}

std::vector<cv::Mat> BuildPyramid(const cv::Mat& grey, int window_px, int levels) {
  std::vector<cv::Mat> pyramid;
  // Own copy (tryReuseInputImage = false): the pyramid outlives the caller's buffer.
  cv::buildOpticalFlowPyramid(grey, pyramid, cv::Size(window_px, window_px), levels,
                              /*withDerivatives=*/true, cv::BORDER_REFLECT_101, cv::BORDER_CONSTANT,
                              /*tryReuseInputImage=*/false);
  return pyramid;
}

std::vector<int> TrackForwardBackward(const std::vector<cv::Mat>& from,
                                      const std::vector<cv::Mat>& to,
                                      const std::vector<cv::Point2f>& origin,
                                      std::vector<cv::Point2f>* guess, int window_px, int levels,
                                      int iterations, double epsilon, double fb_threshold) {
  std::vector<int> result(origin.size(), 1);
  if (origin.empty()) return result;
  const cv::Size window(window_px, window_px);
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, iterations,
                                  epsilon);
  std::vector<uchar> status;
  std::vector<float> error;
  cv::calcOpticalFlowPyrLK(from, to, origin, *guess, status, error, window, levels, criteria,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  std::vector<cv::Point2f> forward, back;
  std::vector<size_t> index;
  for (size_t i = 0; i < origin.size(); ++i) {
    if (!status[i]) continue;
    index.push_back(i);
    forward.push_back((*guess)[i]);
    back.push_back(origin[i]);
  }
  if (index.empty()) return result;
  cv::calcOpticalFlowPyrLK(to, from, forward, back, status, error, window, levels, criteria,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  const double fb2 = fb_threshold * fb_threshold;
  for (size_t k = 0; k < index.size(); ++k) {
    const cv::Point2f d = back[k] - origin[index[k]];
    result[index[k]] = status[k] && d.dot(d) <= fb2 ? 0 : 2;
  }
  return result;
}

}  // namespace exo::pipeline::internal
