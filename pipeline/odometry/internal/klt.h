// What the feature tracker and the stereo matcher share: option and image checks, image pyramids
// and forward-backward checked pyramidal KLT (OpenCV's calcOpticalFlowPyrLK).
#ifndef EXO_PIPELINE_ODOMETRY_INTERNAL_KLT_H_
#define EXO_PIPELINE_ODOMETRY_INTERNAL_KLT_H_

#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

#include "core/status.h"

namespace exo::pipeline::internal {

// KLT options of `where` ("tracker", "stereo"): odd window >= 5, 0..6 levels, >= 1 iteration,
// positive finite epsilon and forward-backward threshold.
Status CheckKlt(const char* where, int window_px, int levels, int iterations, double epsilon,
                double fb_threshold);

// A non-empty CV_8UC1 image, of width x height unless width is 0.
Status CheckImage(const char* what, const cv::Mat& image, int width, int height);

// The KLT pyramid of `grey` with derivatives, owning its data.
std::vector<cv::Mat> BuildPyramid(const cv::Mat& grey, int window_px, int levels);

// Forward KLT from `from` into `to` starting at `guess` (updated in place), then back from the
// result starting at the origin. Returns, per point, 0 = ok, 1 = forward KLT failed, 2 = the
// backward track failed or ended farther than fb_threshold from the origin.
std::vector<int> TrackForwardBackward(const std::vector<cv::Mat>& from,
                                      const std::vector<cv::Mat>& to,
                                      const std::vector<cv::Point2f>& origin,
                                      std::vector<cv::Point2f>* guess, int window_px, int levels,
                                      int iterations, double epsilon, double fb_threshold);

inline Eigen::Vector2d ToEigen(const cv::Point2f& p) { return {p.x, p.y}; }

}  // namespace exo::pipeline::internal

#endif  // EXO_PIPELINE_ODOMETRY_INTERNAL_KLT_H_
