#include "pipeline/odometry/feature_tracker.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <utility>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace exo::pipeline {
namespace {

// ---------------------------------------------------------------------------------------------
// Epipolar geometry on unit bearings: a^T E b = 0 with E = [t_a_b]x R_a_b.

// The larger of the two angles (as sines) between a bearing and the epipolar plane of the other:
// both share the numerator a^T E b; the plane normals are E b (frame a) and E^T a (frame b).
double EpipolarResidual(const Eigen::Matrix3d& E, const Eigen::Vector3d& a,
                        const Eigen::Vector3d& b) {
  const double numerator = std::abs(a.dot(E * b));
  const double norm = std::min((E * b).norm(), (E.transpose() * a).norm());
  // A bearing through the epipole lies in every epipolar plane.
  return norm > 1e-12 ? numerator / norm : 0.0;
}

Eigen::Matrix3d SkewMatrix(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

// Linear 8-point on bearings (least squares over `indices`), projected to an essential matrix.
bool SolveEightPoint(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b,
                     const std::vector<int>& indices, Eigen::Matrix3d* E) {
  Eigen::Matrix<double, 9, 9> AtA = Eigen::Matrix<double, 9, 9>::Zero();
  for (const int i : indices) {
    Eigen::Matrix<double, 9, 1> row;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) row(3 * r + c) = a[i][r] * b[i][c];
    }
    AtA.noalias() += row * row.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> solver(AtA);
  if (solver.info() != Eigen::Success) return false;
  const Eigen::Matrix<double, 9, 1> e = solver.eigenvectors().col(0);  // Smallest eigenvalue.
  Eigen::Matrix3d M;
  M << e(0), e(1), e(2), e(3), e(4), e(5), e(6), e(7), e(8);
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  *E = svd.matrixU() * Eigen::Vector3d(1, 1, 0).asDiagonal() * svd.matrixV().transpose();
  return E->allFinite();
}

// Translation given the rotation: every correspondence puts t in the plane orthogonal to
// n_i = (R b_i) x a_i; two give t = n_1 x n_2, more the least-squares direction.
bool SolveTranslation(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b,
                      const Eigen::Matrix3d& R, const std::vector<int>& indices,
                      Eigen::Matrix3d* E) {
  Eigen::Vector3d t;
  if (indices.size() == 2) {
    const Eigen::Vector3d n0 = (R * b[indices[0]]).cross(a[indices[0]]);
    const Eigen::Vector3d n1 = (R * b[indices[1]]).cross(a[indices[1]]);
    t = n0.cross(n1);
  } else {
    Eigen::Matrix3d NtN = Eigen::Matrix3d::Zero();
    for (const int i : indices) {
      const Eigen::Vector3d n = (R * b[i]).cross(a[i]);
      NtN.noalias() += n * n.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(NtN);
    t = solver.eigenvectors().col(0);
  }
  const double norm = t.norm();
  if (!(norm > 1e-12)) return false;
  *E = SkewMatrix(t / norm) * R;
  return true;
}

int CountInliers(const Eigen::Matrix3d& E, const std::vector<Eigen::Vector3d>& a,
                 const std::vector<Eigen::Vector3d>& b, double threshold,
                 std::vector<bool>* inliers) {
  int count = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const bool in = EpipolarResidual(E, a[i], b[i]) < threshold;
    if (inliers) (*inliers)[i] = in;
    count += in ? 1 : 0;
  }
  return count;
}

struct RansacResult {
  int inliers = -1;
  std::vector<bool> mask;
};

// RANSAC with `sample_size`-point samples; `solve` fits a model to indices. The best model is
// re-fit to its inliers once and kept when that does not lose inliers.
template <typename Solver>
RansacResult RunRansac(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b,
                       int sample_size, const EpipolarRansacOptions& options, const Solver& solve) {
  const int n = static_cast<int>(a.size());
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  RansacResult best;
  Eigen::Matrix3d best_E = Eigen::Matrix3d::Zero();
  std::vector<int> sample;
  int iterations = options.max_iterations;
  for (int it = 0; it < iterations; ++it) {
    sample.clear();
    while (static_cast<int>(sample.size()) < sample_size) {
      const int i = pick(rng);
      if (std::find(sample.begin(), sample.end(), i) == sample.end()) sample.push_back(i);
    }
    Eigen::Matrix3d E;
    if (!solve(sample, &E)) continue;
    const int count = CountInliers(E, a, b, options.threshold_rad, nullptr);
    if (count <= best.inliers) continue;
    best.inliers = count;
    best_E = E;
    // Adaptive stopping: enough samples to draw one all-inlier sample with `confidence`.
    const double w = static_cast<double>(count) / n;
    const double p_good = std::pow(w, sample_size);
    if (p_good >= 1.0 - 1e-12) break;
    if (p_good < 1e-9) continue;  // No better bound than max_iterations.
    const double needed = std::log(1.0 - options.confidence) / std::log(1.0 - p_good);
    iterations = std::min(options.max_iterations, static_cast<int>(std::ceil(needed)));
  }
  if (best.inliers < 0) return best;
  best.mask.assign(a.size(), false);
  CountInliers(best_E, a, b, options.threshold_rad, &best.mask);
  std::vector<int> inlier_indices;
  for (int i = 0; i < n; ++i) {
    if (best.mask[static_cast<size_t>(i)]) inlier_indices.push_back(i);
  }
  Eigen::Matrix3d refined;
  if (static_cast<int>(inlier_indices.size()) > sample_size && solve(inlier_indices, &refined)) {
    std::vector<bool> refined_mask(a.size(), false);
    const int count = CountInliers(refined, a, b, options.threshold_rad, &refined_mask);
    if (count >= best.inliers) {
      best.inliers = count;
      best.mask = std::move(refined_mask);
    }
  }
  return best;
}

// ---------------------------------------------------------------------------------------------
// Shared checks.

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

// Forward KLT from `from` into `to` starting at `guess` (updated in place), then back from the
// result starting at the origin. Returns, per point, 0 = ok, 1 = forward KLT failed, 2 = the
// backward track failed or ended farther than fb_threshold from the origin.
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

Eigen::Vector2d ToEigen(const cv::Point2f& p) { return {p.x, p.y}; }

bool IsRotation(const Eigen::Matrix3d& R) {
  return R.allFinite() && (R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-6 &&
         R.determinant() > 0;
}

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

// ---------------------------------------------------------------------------------------------

Status EpipolarRansacOptions::Validate() const {
  if (!std::isfinite(threshold_rad) || threshold_rad <= 0 || threshold_rad >= 0.5) {
    return InvalidArgumentError("ransac: threshold_rad must be in (0, 0.5)");
  }
  if (!std::isfinite(confidence) || confidence <= 0 || confidence >= 1) {
    return InvalidArgumentError("ransac: confidence must be in (0, 1)");
  }
  if (max_iterations < 1) return InvalidArgumentError("ransac: max_iterations must be >= 1");
  if (!std::isfinite(prior_min_inlier_fraction) || prior_min_inlier_fraction < 0 ||
      prior_min_inlier_fraction > 1) {
    return InvalidArgumentError("ransac: prior_min_inlier_fraction must be in [0, 1]");
  }
  return Status::Ok();
}

std::vector<bool> FindEpipolarInliers(const std::vector<Eigen::Vector3d>& bearing_a,
                                      const std::vector<Eigen::Vector3d>& bearing_b,
                                      const std::optional<Eigen::Matrix3d>& R_a_b_prior,
                                      const EpipolarRansacOptions& options) {
  assert(bearing_a.size() == bearing_b.size());
  const size_t n = bearing_a.size();
  const auto eight_point = [&](const std::vector<int>& indices, Eigen::Matrix3d* E) {
    return SolveEightPoint(bearing_a, bearing_b, indices, E);
  };
  RansacResult result;
  if (R_a_b_prior && n >= 2) {
    const Eigen::Matrix3d R = *R_a_b_prior;
    result = RunRansac(bearing_a, bearing_b, 2, options,
                       [&](const std::vector<int>& indices, Eigen::Matrix3d* E) {
                         return SolveTranslation(bearing_a, bearing_b, R, indices, E);
                       });
    if (result.inliers < options.prior_min_inlier_fraction * static_cast<double>(n) && n >= 8) {
      RansacResult free = RunRansac(bearing_a, bearing_b, 8, options, eight_point);
      if (free.inliers > result.inliers) result = std::move(free);
    }
  } else if (n >= 8) {
    result = RunRansac(bearing_a, bearing_b, 8, options, eight_point);
  }
  if (result.inliers < 0) return std::vector<bool>(n, true);  // Nothing to reject with.
  return result.mask;
}

// ---------------------------------------------------------------------------------------------

Status FeatureTrackerOptions::Validate() const {
  if (max_features < 1) return InvalidArgumentError("tracker: max_features must be >= 1");
  if (!std::isfinite(min_distance_px) || min_distance_px < 1) {
    return InvalidArgumentError("tracker: min_distance_px must be finite and >= 1");
  }
  if (grid_cell_px < 8) return InvalidArgumentError("tracker: grid_cell_px must be >= 8");
  if (!std::isfinite(min_eigenvalue) || min_eigenvalue < 0) {
    return InvalidArgumentError("tracker: min_eigenvalue must be finite and >= 0");
  }
  if (!std::isfinite(quality_level) || quality_level < 0 || quality_level >= 1) {
    return InvalidArgumentError("tracker: quality_level must be in [0, 1)");
  }
  if (border_px < 0) return InvalidArgumentError("tracker: border_px must be >= 0");
  if (!(redetect_fraction > 0.0 && redetect_fraction <= 1.0)) {
    return InvalidArgumentError("tracker: redetect_fraction must be in (0, 1]");
  }
  EXO_RETURN_IF_ERROR(CheckKlt("tracker", klt_window_px, klt_pyramid_levels, klt_max_iterations,
                               klt_epsilon_px, fb_threshold_px));
  if (!std::isfinite(ransac_threshold_px) || ransac_threshold_px <= 0) {
    return InvalidArgumentError("tracker: ransac_threshold_px must be finite and > 0");
  }
  EXO_RETURN_IF_ERROR(ransac_options.Validate());
  if (max_dropout_frames < 0)
    return InvalidArgumentError("tracker: max_dropout_frames must be >= 0");
  if (first_id < 0) return InvalidArgumentError("tracker: first_id must be >= 0");
  return Status::Ok();
}

struct FeatureTracker::State {
  FeatureTrackerOptions options;
  std::unique_ptr<core::CameraModel> camera;
  cv::Mat mask;         // The options' mask (may be empty): tracks under it are dropped.
  cv::Mat usable;       // CV_8UC1: 255 where new features may be (mask and border)...
  cv::Mat usable_half;  // ...and where their half-resolution corners may be.
  int grid_cols = 1, grid_rows = 1;

  // The reference frame: the last one that was not a dropout, and its features.
  std::vector<cv::Mat> pyramid;
  std::vector<TrackedFeature> features;
  // Rotation of the last frame seen (a dropout or the reference) relative to the reference;
  // nullopt when a prior was missing on the way.
  std::optional<Eigen::Matrix3d> R_ref_last = Eigen::Matrix3d::Identity();
  int dropouts = 0;

  std::vector<TrackedFeature> output;  // What features() returns.
  std::optional<double> last_timestamp_s;
  int64_t next_id = 0;
  uint64_t frames = 0;
  TrackStats stats;

  // New corners, away from the features already in `out` and appended to it: first up to a
  // quota per grid cell, then anywhere, until max_features.
  void Detect(const cv::Mat& grey, const cv::Mat& half, std::vector<TrackedFeature>* out);
};

void FeatureTracker::State::Detect(const cv::Mat& grey, const cv::Mat& half,
                                   std::vector<TrackedFeature>* out) {
  const int wanted = options.max_features - static_cast<int>(out->size());
  if (wanted <= 0 ||
      static_cast<double>(out->size()) >= options.redetect_fraction * options.max_features) {
    return;
  }
  // Corners of the half-resolution image (a quarter of the cost) are placed at the even pixel
  // below them: KLT tracks the patch there, the exact corner does not matter.
  const int scale = half.empty() ? 1 : 2;
  cv::Mat response;
  cv::cornerMinEigenVal(half.empty() ? grey : half, response, 3, 3);
  double best = 0.0;
  cv::minMaxLoc(response, nullptr, &best, nullptr, nullptr, scale == 1 ? usable : usable_half);
  const float threshold =
      static_cast<float>(std::max(options.min_eigenvalue, options.quality_level * best));
  if (!(best >= threshold)) return;
  cv::Mat dilated;
  cv::dilate(response, dilated, cv::Mat());

  struct Candidate {
    float score;
    int x, y;
  };
  std::vector<Candidate> candidates;
  for (int y = 0; y < response.rows; ++y) {
    const float* r = response.ptr<float>(y);
    const float* d = dilated.ptr<float>(y);
    const uchar* u = (scale == 1 ? usable : usable_half).ptr<uchar>(y);
    for (int x = 0; x < response.cols; ++x) {
      if (r[x] >= threshold && r[x] == d[x] && u[x]) {
        candidates.push_back({r[x], scale * x, scale * y});
      }
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& p, const Candidate& q) {
    return p.score != q.score ? p.score > q.score : (p.y != q.y ? p.y < q.y : p.x < q.x);
  });

  // Occupied: within min_distance_px of a feature. Cells count features for the first pass.
  cv::Mat occupied(grey.size(), CV_8UC1, cv::Scalar(0));
  // Conservative by the rounding of the tracked features' positions.
  const int radius = static_cast<int>(std::ceil(options.min_distance_px));
  std::vector<int> per_cell(static_cast<size_t>(grid_cols * grid_rows), 0);
  const auto cell_of = [&](int x, int y) {
    return std::min(y / options.grid_cell_px, grid_rows - 1) * grid_cols +
           std::min(x / options.grid_cell_px, grid_cols - 1);
  };
  const auto occupy = [&](int x, int y) {
    cv::circle(occupied, cv::Point(x, y), radius, cv::Scalar(255), cv::FILLED);
    ++per_cell[static_cast<size_t>(cell_of(x, y))];
  };
  for (const TrackedFeature& f : *out) {
    occupy(cvRound(f.pixel.x), cvRound(f.pixel.y));
  }
  const int quota = (options.max_features + grid_cols * grid_rows - 1) / (grid_cols * grid_rows);
  int added = 0;
  for (int pass = 0; pass < 2 && added < wanted; ++pass) {
    for (const Candidate& c : candidates) {
      if (added >= wanted) break;
      if (occupied.at<uchar>(c.y, c.x)) continue;
      if (pass == 0 && per_cell[static_cast<size_t>(cell_of(c.x, c.y))] >= quota) continue;
      TrackedFeature f;
      f.pixel = cv::Point2f(static_cast<float>(c.x), static_cast<float>(c.y));
      if (!camera->Unproject(ToEigen(f.pixel), &f.bearing)) {
        occupied.at<uchar>(c.y, c.x) = 255;  // Outside the calibrated field of view.
        continue;
      }
      f.id = next_id++;
      f.track_length = 1;
      out->push_back(f);
      occupy(c.x, c.y);
      ++added;
    }
  }
  stats.detected = added;
}

StatusOr<std::unique_ptr<FeatureTracker>> FeatureTracker::Create(
    const core::CameraIntrinsics& intrinsics, const FeatureTrackerOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_ASSIGN_OR_RETURN(std::unique_ptr<core::CameraModel> camera,
                       core::CreateCameraModel(intrinsics));
  auto state = std::make_unique<State>();
  const int width = intrinsics.width, height = intrinsics.height;
  if (!options.mask.empty()) {
    if (options.mask.type() != CV_8UC1 || options.mask.cols != width ||
        options.mask.rows != height) {
      return InvalidArgumentError("tracker: mask must be CV_8UC1 of the camera's size " +
                                  std::to_string(width) + "x" + std::to_string(height));
    }
    state->mask = options.mask.clone();
    state->usable = (options.mask != 0);
  } else {
    state->usable = cv::Mat(height, width, CV_8UC1, cv::Scalar(255));
  }
  const int b = options.border_px;
  if (2 * b >= width || 2 * b >= height) {
    return InvalidArgumentError("tracker: border_px leaves no image");
  }
  state->usable.rowRange(0, b).setTo(0);
  state->usable.rowRange(height - b, height).setTo(0);
  state->usable.colRange(0, b).setTo(0);
  state->usable.colRange(width - b, width).setTo(0);
  // Half-resolution pixel (x, y) becomes (2x, 2y).
  state->usable_half = cv::Mat((height + 1) / 2, (width + 1) / 2, CV_8UC1);
  for (int y = 0; y < state->usable_half.rows; ++y) {
    for (int x = 0; x < state->usable_half.cols; ++x) {
      state->usable_half.at<uchar>(y, x) = state->usable.at<uchar>(2 * y, 2 * x);
    }
  }
  state->options = options;
  state->options.mask.release();  // Held as `usable`.
  state->options.ransac_options.threshold_rad =
      options.ransac_threshold_px * 2.0 / (intrinsics.fx + intrinsics.fy);
  state->grid_cols = std::max(1, (width + options.grid_cell_px - 1) / options.grid_cell_px);
  state->grid_rows = std::max(1, (height + options.grid_cell_px - 1) / options.grid_cell_px);
  state->next_id = options.first_id;
  state->camera = std::move(camera);
  return std::unique_ptr<FeatureTracker>(new FeatureTracker(std::move(state)));
}

FeatureTracker::FeatureTracker(std::unique_ptr<State> state) : state_(std::move(state)) {}
FeatureTracker::~FeatureTracker() = default;

const std::vector<TrackedFeature>& FeatureTracker::features() const { return state_->output; }
const TrackStats& FeatureTracker::last_stats() const { return state_->stats; }
const core::CameraModel& FeatureTracker::camera() const { return *state_->camera; }

void FeatureTracker::Reset() {
  State& s = *state_;
  s.pyramid.clear();
  s.features.clear();
  s.output.clear();
  s.R_ref_last = Eigen::Matrix3d::Identity();
  s.dropouts = 0;
  s.last_timestamp_s.reset();
}

StatusOr<std::vector<TrackedFeature>> FeatureTracker::Track(
    const cv::Mat& grey, double timestamp_s, const std::optional<Eigen::Matrix3d>& R_prev_cur) {
  State& s = *state_;
  const FeatureTrackerOptions& o = s.options;
  const core::CameraModel& camera = *s.camera;
  EXO_RETURN_IF_ERROR(CheckImage("FeatureTracker::Track", grey, camera.width(), camera.height()));
  if (!std::isfinite(timestamp_s)) {
    return InvalidArgumentError("FeatureTracker::Track: timestamp is not finite");
  }
  if (s.last_timestamp_s && !(timestamp_s > *s.last_timestamp_s)) {
    return InvalidArgumentError("FeatureTracker::Track: timestamp " + std::to_string(timestamp_s) +
                                " does not follow " + std::to_string(*s.last_timestamp_s));
  }
  if (R_prev_cur && !IsRotation(*R_prev_cur)) {
    return InvalidArgumentError("FeatureTracker::Track: R_prev_cur is not a rotation matrix");
  }

  s.stats = TrackStats();
  s.stats.previous = static_cast<int>(s.features.size());
  std::optional<Eigen::Matrix3d> R_ref_cur;
  if (s.R_ref_last && R_prev_cur) R_ref_cur = *s.R_ref_last * *R_prev_cur;
  std::vector<cv::Mat> pyramid = BuildPyramid(grey, o.klt_window_px, o.klt_pyramid_levels);

  // Track: predict, KLT forward and back, unproject.
  std::vector<TrackedFeature> tracked;
  const size_t n = s.features.size();
  if (n > 0 && !s.pyramid.empty()) {
    std::vector<cv::Point2f> origin, guess;
    std::vector<size_t> which;
    for (size_t i = 0; i < n; ++i) {
      const TrackedFeature& f = s.features[i];
      cv::Point2f g = f.pixel;
      if (R_ref_cur) {
        Eigen::Vector2d uv;
        if (!camera.Project(R_ref_cur->transpose() * f.bearing, &uv) || !camera.IsInImage(uv)) {
          ++s.stats.lost_view;  // Rotated out of view.
          continue;
        }
        g = cv::Point2f(static_cast<float>(uv.x()), static_cast<float>(uv.y()));
      }
      origin.push_back(f.pixel);
      guess.push_back(g);
      which.push_back(i);
    }
    const std::vector<int> result = TrackForwardBackward(
        s.pyramid, pyramid, origin, &guess, o.klt_window_px, o.klt_pyramid_levels,
        o.klt_max_iterations, o.klt_epsilon_px, o.fb_threshold_px);
    std::vector<Eigen::Vector3d> bearing_ref, bearing_cur;
    const double track_border = 0.5 * o.border_px;
    for (size_t k = 0; k < which.size(); ++k) {
      if (result[k] == 1) {
        ++s.stats.lost_klt;
        continue;
      }
      if (result[k] == 2) {
        ++s.stats.lost_fb;
        continue;
      }
      TrackedFeature f = s.features[which[k]];
      f.pixel = guess[k];
      const Eigen::Vector2d uv = ToEigen(f.pixel);
      if (!camera.IsInImage(uv, track_border) ||
          (!s.mask.empty() && !s.mask.at<uchar>(cvRound(uv.y()), cvRound(uv.x()))) ||
          !camera.Unproject(uv, &f.bearing)) {
        ++s.stats.lost_view;
        continue;
      }
      bearing_ref.push_back(s.features[which[k]].bearing);
      bearing_cur.push_back(f.bearing);
      ++f.track_length;
      tracked.push_back(f);
    }

    if (o.ransac && !tracked.empty()) {
      EpipolarRansacOptions ransac = o.ransac_options;
      ransac.seed = o.ransac_options.seed + s.frames;
      const std::vector<bool> inlier =
          FindEpipolarInliers(bearing_ref, bearing_cur, R_ref_cur, ransac);
      size_t kept = 0;
      for (size_t k = 0; k < tracked.size(); ++k) {
        if (inlier[k]) tracked[kept++] = tracked[k];
      }
      s.stats.lost_ransac = static_cast<int>(tracked.size() - kept);
      tracked.resize(kept);
    }

    // Tracks that converged onto each other: keep the older one (longer track, then lower id).
    std::stable_sort(
        tracked.begin(), tracked.end(), [](const TrackedFeature& p, const TrackedFeature& q) {
          return p.track_length != q.track_length ? p.track_length > q.track_length : p.id < q.id;
        });
    const double cell = o.min_distance_px;
    const int cols = static_cast<int>(std::ceil(camera.width() / cell)) + 1;
    const int rows = static_cast<int>(std::ceil(camera.height() / cell)) + 1;
    std::vector<std::vector<cv::Point2f>> grid(static_cast<size_t>(cols * rows));
    size_t kept = 0;
    const double d2 = o.min_distance_px * o.min_distance_px;
    for (size_t k = 0; k < tracked.size(); ++k) {
      const cv::Point2f p = tracked[k].pixel;
      const int cx = static_cast<int>(p.x / cell), cy = static_cast<int>(p.y / cell);
      bool crowded = false;
      for (int y = std::max(0, cy - 1); y <= std::min(rows - 1, cy + 1) && !crowded; ++y) {
        for (int x = std::max(0, cx - 1); x <= std::min(cols - 1, cx + 1) && !crowded; ++x) {
          for (const cv::Point2f& q : grid[static_cast<size_t>(y * cols + x)]) {
            if ((p - q).dot(p - q) < d2) crowded = true;
          }
        }
      }
      if (crowded) continue;
      grid[static_cast<size_t>(cy * cols + cx)].push_back(p);
      tracked[kept++] = tracked[k];
    }
    s.stats.lost_crowded = static_cast<int>(tracked.size() - kept);
    tracked.resize(kept);
  }
  s.stats.tracked = static_cast<int>(tracked.size());
  s.last_timestamp_s = timestamp_s;
  ++s.frames;

  // pyramid = {level 0, its derivatives, level 1, ...}; small images may have fewer levels.
  const bool half = o.detect_at_half_resolution && pyramid.size() > 2;
  s.Detect(grey, half ? pyramid[2] : cv::Mat(), &tracked);

  if (tracked.empty() && !s.features.empty() && !s.pyramid.empty() &&
      s.dropouts < o.max_dropout_frames) {
    // Nothing usable in this frame: keep the reference for the next one.
    ++s.dropouts;
    s.R_ref_last = R_ref_cur;
    s.stats.dropout = true;
    s.output.clear();
    return s.output;
  }
  s.pyramid = std::move(pyramid);
  s.features = tracked;
  s.R_ref_last = Eigen::Matrix3d::Identity();
  s.dropouts = 0;
  s.output = std::move(tracked);
  return s.output;
}

// ---------------------------------------------------------------------------------------------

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
