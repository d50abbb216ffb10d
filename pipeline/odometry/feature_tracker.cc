#include "pipeline/odometry/feature_tracker.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "pipeline/odometry/internal/klt.h"

namespace exo::pipeline {
namespace {

using internal::BuildPyramid;
using internal::CheckImage;
using internal::CheckKlt;
using internal::ToEigen;
using internal::TrackForwardBackward;

bool IsRotation(const Eigen::Matrix3d& R) {
  return R.allFinite() && (R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-6 &&
         R.determinant() > 0;
}

}  // namespace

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

}  // namespace exo::pipeline
