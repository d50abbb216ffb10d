#include "pipeline/odometry/stereo_matcher.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/odometry/epipolar.h"
#include "pipeline/odometry/internal/klt.h"

namespace exo::pipeline {
namespace {

using internal::BuildPyramid;
using internal::CheckImage;
using internal::CheckKlt;
using internal::ToEigen;
using internal::TrackForwardBackward;

// ---------------------------------------------------------------------------------------------
// Zero-mean normalised cross-correlation (ZNCC) of 9 x 9 patches: invariant to the gain and
// offset differences between two cameras, unlike KLT's sum of squared differences.

constexpr int kPatchHalf = 4;
constexpr int kPatchSize = 2 * kPatchHalf + 1;
constexpr int kPatchArea = kPatchSize * kPatchSize;

// A patch normalised to zero mean and unit norm, for ZNCC by one dot product.
struct NormalisedPatch {
  float value[kPatchArea];
  float mean = 0, rms = 0;  // Of the grey levels before normalisation.
};

// Samples the patch centred at `centre` (bilinear); false when it leaves the image or is flat.
bool SamplePatch(const cv::Mat& image, const cv::Point2f& centre, NormalisedPatch* patch) {
  const float x0 = centre.x - kPatchHalf, y0 = centre.y - kPatchHalf;
  if (!(x0 >= 0 && y0 >= 0 && x0 + kPatchSize < image.cols && y0 + kPatchSize < image.rows)) {
    return false;
  }
  const int ix = static_cast<int>(x0), iy = static_cast<int>(y0);
  const float ax = x0 - ix, ay = y0 - iy;
  const float w00 = (1 - ax) * (1 - ay), w01 = ax * (1 - ay), w10 = (1 - ax) * ay, w11 = ax * ay;
  double sum = 0;
  for (int r = 0; r < kPatchSize; ++r) {
    const uchar* row0 = image.ptr<uchar>(iy + r) + ix;
    const uchar* row1 = image.ptr<uchar>(iy + r + 1) + ix;
    for (int c = 0; c < kPatchSize; ++c) {
      const float v = w00 * row0[c] + w01 * row0[c + 1] + w10 * row1[c] + w11 * row1[c + 1];
      patch->value[r * kPatchSize + c] = v;
      sum += v;
    }
  }
  const float mean = static_cast<float>(sum / kPatchArea);
  double norm2 = 0;
  for (float& v : patch->value) {
    v -= mean;
    norm2 += static_cast<double>(v) * v;
  }
  if (norm2 < kPatchArea * 1.0) return false;  // Flat: below 1 grey level RMS.
  patch->mean = mean;
  patch->rms = static_cast<float>(std::sqrt(norm2 / kPatchArea));
  const float scale = static_cast<float>(1.0 / std::sqrt(norm2));
  for (float& v : patch->value) v *= scale;
  return true;
}

// ZNCC of a normalised patch with the patch of `image` centred at integer pixel (x, y); -1 when
// it leaves the image or is flat.
float Zncc(const NormalisedPatch& patch, const cv::Mat& image, int x, int y) {
  if (x < kPatchHalf || y < kPatchHalf || x + kPatchHalf >= image.cols ||
      y + kPatchHalf >= image.rows) {
    return -1.0f;
  }
  float cross = 0;
  int sum = 0, sum2 = 0;  // Exact: at most 81 * 255^2.
  for (int r = 0; r < kPatchSize; ++r) {
    const uchar* row = image.ptr<uchar>(y - kPatchHalf + r) + (x - kPatchHalf);
    const float* p = patch.value + r * kPatchSize;
    for (int c = 0; c < kPatchSize; ++c) {
      const int v = row[c];
      cross += p[c] * static_cast<float>(v);
      sum += v;
      sum2 += v * v;
    }
  }
  // sum_i p_i (v_i - mean) = sum_i p_i v_i, as the patch has zero mean.
  const double var = sum2 - static_cast<double>(sum) * sum / kPatchArea;
  return var > kPatchArea * 1.0 ? static_cast<float>(cross / std::sqrt(var)) : -1.0f;
}

struct EpipolarSearch {
  bool ok = false;
  cv::Point2f pixel;       // Best position on the curve, full-resolution pixels.
  cv::Point2f pixel_half;  // The same on the half-resolution image.
  float best = -1.0f;      // Its ZNCC.
  float second = -1.0f;    // Best other local maximum more than 2 half-resolution px away.
};

// Scans the epipolar curve of a left bearing over the half-resolution right image, from inverse
// depth 1/min_depth_m to 0 (infinity) in steps of about one pixel there. The curve is p(rho) =
// project(R b + rho t); it is projected at knots 8 px apart and interpolated linearly between
// them (smooth enough for a coarse search that KLT refines).
EpipolarSearch SearchEpipolarCurve(const NormalisedPatch& patch, const cv::Mat& right_half,
                                   const core::CameraModel& right, const Eigen::Vector3d& bearing,
                                   const core::SE3& T_right_left, double min_depth_m) {
  EpipolarSearch result;
  const Eigen::Vector3d ray = T_right_left.RotationMatrix() * bearing;
  const Eigen::Vector3d& t = T_right_left.translation();
  const double rho_max = 1.0 / min_depth_m;
  Eigen::Vector2d near_uv, far_uv;
  const bool far_ok = right.Project(ray, &far_uv);
  const bool near_ok = right.Project(ray + rho_max * t, &near_uv);
  // With an end outside the model's valid angle, bound the length by the image diagonal.
  const double length_half = 0.5 * (far_ok && near_ok ? (near_uv - far_uv).norm()
                                                      : std::hypot(right.width(), right.height()));
  const int steps = std::clamp(static_cast<int>(std::ceil(length_half)), 1, 4096);
  constexpr int kKnotSpacing = 8;
  const int knots = (steps + kKnotSpacing - 1) / kKnotSpacing;
  std::vector<cv::Point> position;
  std::vector<float> score;
  position.reserve(static_cast<size_t>(steps) + 1);
  score.reserve(static_cast<size_t>(steps) + 1);
  Eigen::Vector2d previous;
  bool previous_ok = right.Project(ray + rho_max * t, &previous);
  for (int k = 1; k <= knots; ++k) {
    const int i_end = std::min(steps, k * kKnotSpacing);
    Eigen::Vector2d next;
    const bool next_ok = right.Project(ray + (rho_max * (steps - i_end) / steps) * t, &next);
    if (previous_ok && next_ok) {
      const int i_begin = (k - 1) * kKnotSpacing;
      for (int i = i_begin; i <= i_end; ++i) {
        const double a =
            i_end == i_begin ? 0.0 : static_cast<double>(i - i_begin) / (i_end - i_begin);
        const Eigen::Vector2d uv = 0.5 * ((1 - a) * previous + a * next);
        const cv::Point p(static_cast<int>(std::lround(uv.x())),
                          static_cast<int>(std::lround(uv.y())));
        if (!position.empty() && position.back() == p) continue;
        position.push_back(p);
        score.push_back(Zncc(patch, right_half, p.x, p.y));
      }
    }
    previous = next;
    previous_ok = next_ok;
  }
  size_t best = 0;
  for (size_t i = 0; i < score.size(); ++i) {
    if (score[i] > score[best]) best = i;
  }
  if (score.empty() || score[best] <= -1.0f) return result;
  for (size_t i = 0; i < score.size(); ++i) {
    const bool local_max =
        (i == 0 || score[i] >= score[i - 1]) && (i + 1 == score.size() || score[i] >= score[i + 1]);
    const cv::Point d = position[i] - position[best];
    if (local_max && d.dot(d) > 4) result.second = std::max(result.second, score[i]);
  }
  result.ok = true;
  result.pixel_half =
      cv::Point2f(static_cast<float>(position[best].x), static_cast<float>(position[best].y));
  result.pixel = 2.0f * result.pixel_half;
  result.best = score[best];
  return result;
}

}  // namespace

Status StereoMatchOptions::Validate() const {
  EXO_RETURN_IF_ERROR(CheckKlt("stereo", klt_window_px, klt_pyramid_levels, klt_max_iterations,
                               klt_epsilon_px, fb_threshold_px));
  if (!std::isfinite(epipolar_threshold_rad) || epipolar_threshold_rad <= 0) {
    return InvalidArgumentError("stereo: epipolar_threshold_rad must be finite and > 0");
  }
  if (!std::isfinite(prior_depth_m) || prior_depth_m <= 0) {
    return InvalidArgumentError("stereo: prior_depth_m must be finite and > 0");
  }
  if (border_px < 0) return InvalidArgumentError("stereo: border_px must be >= 0");
  if (!std::isfinite(min_depth_m) || min_depth_m <= 0) {
    return InvalidArgumentError("stereo: min_depth_m must be finite and > 0");
  }
  if (!std::isfinite(min_zncc) || min_zncc < -1 || min_zncc > 1) {
    return InvalidArgumentError("stereo: min_zncc must be in [-1, 1]");
  }
  if (!std::isfinite(ambiguity_margin) || ambiguity_margin < 0) {
    return InvalidArgumentError("stereo: ambiguity_margin must be finite and >= 0");
  }
  return Status::Ok();
}

StatusOr<std::vector<StereoMatch>> MatchStereo(const std::vector<TrackedFeature>& left_features,
                                               const cv::Mat& left_grey, const cv::Mat& right_grey,
                                               const core::SE3& T_left_right,
                                               const core::CameraIntrinsics& right_intrinsics,
                                               const StereoMatchOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<core::CameraModel> right,
                       core::CreateCameraModel(right_intrinsics));
  EXO_RETURN_IF_ERROR(CheckImage("MatchStereo: left", left_grey, 0, 0));
  EXO_RETURN_IF_ERROR(
      CheckImage("MatchStereo: right", right_grey, right->width(), right->height()));
  const Eigen::Vector3d t_lr = T_left_right.translation();
  if (!(t_lr.norm() > 1e-9)) return InvalidArgumentError("MatchStereo: zero baseline");
  const Eigen::Matrix3d R_lr = T_left_right.RotationMatrix();
  const core::SE3 T_right_left = T_left_right.Inverse();
  const Eigen::Matrix3d E_lr = SkewMatrix(t_lr.normalized()) * R_lr;

  std::vector<StereoMatch> matches(left_features.size());
  // 1. Initial guesses: the best ZNCC along the epipolar curve at half resolution (gain-invariant,
  //    any disparity in the depth range) when it is distinct; else KLT's pyramid from the prior
  //    depth.
  cv::Mat left_half, right_half;
  cv::pyrDown(left_grey, left_half);
  cv::pyrDown(right_grey, right_half);
  std::vector<cv::Point2f> origin, guess, coarse_origin, coarse_guess;
  std::vector<size_t> which, coarse_which;
  std::vector<float> gains;                    // Right over left patch contrast...
  std::vector<std::pair<float, float>> means;  // ...and (left, right) patch means.
  for (size_t i = 0; i < left_features.size(); ++i) {
    const TrackedFeature& f = left_features[i];
    NormalisedPatch patch;
    if (SamplePatch(left_half, 0.5f * f.pixel, &patch)) {
      const EpipolarSearch search = SearchEpipolarCurve(patch, right_half, *right, f.bearing,
                                                        T_right_left, options.min_depth_m);
      if (!search.ok || search.best < options.min_zncc) continue;  // Not seen by the right one.
      if (search.second > search.best - options.ambiguity_margin) continue;  // Repetitive.
      NormalisedPatch right_patch;
      if (SamplePatch(right_half, search.pixel_half, &right_patch)) {
        gains.push_back(right_patch.rms / patch.rms);
        means.emplace_back(patch.mean, right_patch.mean);
      }
      origin.push_back(f.pixel);
      guess.push_back(search.pixel);
      which.push_back(i);
      continue;
    }
    Eigen::Vector2d uv;
    if (!right->Project(T_right_left * (options.prior_depth_m * f.bearing), &uv) ||
        !right->IsInImage(uv)) {
      // A near point's prediction may leave the image: try infinity.
      if (!right->Project(T_right_left.RotationMatrix() * f.bearing, &uv) ||
          !right->IsInImage(uv)) {
        continue;
      }
    }
    coarse_origin.push_back(f.pixel);
    coarse_guess.emplace_back(static_cast<float>(uv.x()), static_cast<float>(uv.y()));
    coarse_which.push_back(i);
  }
  if (which.empty() && coarse_which.empty()) return matches;

  // 2. KLT refinement with the right-to-left check: one level above the image from the searched
  //    guesses (they are within a pixel), the full pyramid from the prior-depth guesses.
  // KLT compares grey levels, so the left image is first mapped to the right one's gain and
  // offset (right = gain * left + offset), measured on the searched patch pairs (medians).
  cv::Mat left_adjusted = left_grey;
  if (gains.size() >= 10) {
    std::nth_element(gains.begin(), gains.begin() + gains.size() / 2, gains.end());
    const float gain = std::clamp(gains[gains.size() / 2], 0.25f, 4.0f);
    std::vector<float> offsets;
    for (const auto& [left_mean, right_mean] : means) {
      offsets.push_back(right_mean - gain * left_mean);
    }
    std::nth_element(offsets.begin(), offsets.begin() + offsets.size() / 2, offsets.end());
    left_grey.convertTo(left_adjusted, CV_8U, gain, offsets[offsets.size() / 2]);
  }
  const std::vector<cv::Mat> left_pyramid =
      BuildPyramid(left_adjusted, options.klt_window_px, options.klt_pyramid_levels);
  const std::vector<cv::Mat> right_pyramid =
      BuildPyramid(right_grey, options.klt_window_px, options.klt_pyramid_levels);
  std::vector<int> result =
      TrackForwardBackward(left_pyramid, right_pyramid, origin, &guess, options.klt_window_px,
                           std::min(1, options.klt_pyramid_levels), options.klt_max_iterations,
                           options.klt_epsilon_px, options.fb_threshold_px);
  const std::vector<int> coarse_result = TrackForwardBackward(
      left_pyramid, right_pyramid, coarse_origin, &coarse_guess, options.klt_window_px,
      options.klt_pyramid_levels, options.klt_max_iterations, options.klt_epsilon_px,
      options.fb_threshold_px);
  guess.insert(guess.end(), coarse_guess.begin(), coarse_guess.end());
  which.insert(which.end(), coarse_which.begin(), coarse_which.end());
  result.insert(result.end(), coarse_result.begin(), coarse_result.end());

  // 3. Geometry and appearance checks.
  for (size_t k = 0; k < which.size(); ++k) {
    if (result[k] != 0) continue;
    const Eigen::Vector2d uv = ToEigen(guess[k]);
    Eigen::Vector3d b_right;
    if (!right->IsInImage(uv, options.border_px) || !right->Unproject(uv, &b_right)) continue;
    const TrackedFeature& f = left_features[which[k]];
    const double residual = EpipolarResidual(E_lr, f.bearing, b_right);
    if (residual >= options.epipolar_threshold_rad) continue;
    // Depths along both rays: lambda_l b_l = t_lr + lambda_r R_lr b_r (least squares).
    const Eigen::Vector3d b_right_in_left = R_lr * b_right;
    const bool parallel =
        f.bearing.cross(b_right_in_left).norm() < options.epipolar_threshold_rad &&
        f.bearing.dot(b_right_in_left) > 0;
    if (!parallel) {
      Eigen::Matrix<double, 3, 2> A;
      A << f.bearing, -b_right_in_left;
      const Eigen::Vector2d lambda = (A.transpose() * A).ldlt().solve(A.transpose() * t_lr);
      if (!(lambda.x() > 0 && lambda.y() > 0)) continue;
    }
    NormalisedPatch left_patch, right_patch;
    if (SamplePatch(left_grey, f.pixel, &left_patch) &&
        SamplePatch(right_grey, guess[k], &right_patch)) {
      float zncc = 0;
      for (int p = 0; p < kPatchArea; ++p) zncc += left_patch.value[p] * right_patch.value[p];
      if (zncc < options.min_zncc) continue;
    }
    StereoMatch& m = matches[which[k]];
    m.found = true;
    m.pixel_right = guess[k];
    m.bearing_right = b_right;
    m.epipolar_angle_rad = residual;
  }
  return matches;
}

}  // namespace exo::pipeline
