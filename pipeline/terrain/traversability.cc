#include "pipeline/terrain/traversability.h"

#include <cmath>
#include <limits>
#include <numbers>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace exo::pipeline::terrain {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

Status CheckLayer(const core::GridMap& grid, const std::string& layer) {
  if (!grid.HasLayer(layer)) return InvalidArgumentError("grid has no layer '" + layer + "'");
  if (grid.size_x() <= 0 || grid.size_y() <= 0) return InvalidArgumentError("grid is empty");
  return Status::Ok();
}

// A view of an Eigen layer (column-major, size_x rows) as a cv::Mat: the transpose, with
// size_y rows and size_x columns, sharing the memory.
cv::Mat AsMat(core::GridMap::Layer& layer) {
  return cv::Mat(static_cast<int>(layer.cols()), static_cast<int>(layer.rows()), CV_32F,
                 layer.data());
}

// The cells whose centres lie within `radius_cells` of the centre cell (eq. 2's neighbourhood).
cv::Mat DiskKernel(int radius_cells, double radius) {
  const int side = 2 * radius_cells + 1;
  cv::Mat kernel(side, side, CV_8U, cv::Scalar(0));
  for (int dy = -radius_cells; dy <= radius_cells; ++dy) {
    for (int dx = -radius_cells; dx <= radius_cells; ++dx) {
      if (dx * dx + dy * dy <= radius * radius + 1e-9) {
        kernel.at<uint8_t>(dy + radius_cells, dx + radius_cells) = 1;
      }
    }
  }
  return kernel;
}

}  // namespace

Status StepTraversabilityOptions::Validate() const {
  if (!(stride_m >= 0.0 && stride_m <= 5.0)) {
    return InvalidArgumentError("stride must be in [0, 5] m, got " + std::to_string(stride_m));
  }
  if (!(step_height_m > 0.0 && step_height_m <= 2.0)) {
    return InvalidArgumentError("step height must be in (0, 2] m, got " +
                                std::to_string(step_height_m));
  }
  if (!(shadow_margin_m >= 0.0 && shadow_margin_m <= 1.0)) {
    return InvalidArgumentError("shadow margin must be in [0, 1] m, got " +
                                std::to_string(shadow_margin_m));
  }
  if (!(height_sigma_m > 0.0 && height_sigma_m <= 1.0)) {
    return InvalidArgumentError("height sigma must be in (0, 1] m, got " +
                                std::to_string(height_sigma_m));
  }
  return Status::Ok();
}

const char* StepScoreName(StepScore score) {
  return score == StepScore::kMargin ? "margin" : "probability";
}

StatusOr<StepScore> ParseStepScore(const std::string& name) {
  if (name == "probability") return StepScore::kProbability;
  if (name == "margin") return StepScore::kMargin;
  return InvalidArgumentError("unknown step score '" + name + "' (probability or margin)");
}

Status NormalsTraversabilityOptions::Validate() const {
  if (!(normal_radius_m > 0.0 && normal_radius_m <= 1.0)) {
    return InvalidArgumentError("normal radius must be in (0, 1] m");
  }
  if (!(critical_slope_deg > 0.0 && critical_slope_deg <= 90.0)) {
    return InvalidArgumentError("critical slope must be in (0, 90] degrees");
  }
  if (min_cells < 3) return InvalidArgumentError("a plane fit needs min_cells >= 3");
  return Status::Ok();
}

StatusOr<core::GridMap> StepTraversability(const core::GridMap& grid,
                                           const StepTraversabilityOptions& options,
                                           const std::string& layer) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_RETURN_IF_ERROR(CheckLayer(grid, layer));
  core::GridMap out(grid.resolution_m(), grid.size_x(), grid.size_y(), grid.origin_m());
  out.AddLayer(kTraversability);
  out.AddLayer(kStepHeight);

  // h_max = max(max_j h_j - h_i, h_i - min_j h_j): a dilation and an erosion over the disk, with
  // unknown cells as -inf (dilation) and +inf (erosion) so that they never win.
  core::GridMap::Layer heights = grid.layer(layer);
  core::GridMap::Layer low = heights;
  core::GridMap::Layer high = heights;
  for (Eigen::Index k = 0; k < heights.size(); ++k) {
    if (!std::isfinite(heights.data()[k])) {
      low.data()[k] = kInf;
      high.data()[k] = -kInf;
    }
  }
  const double radius = options.stride_m / grid.resolution_m();
  const cv::Mat kernel = DiskKernel(static_cast<int>(std::floor(radius + 1e-9)), radius);
  cv::Mat high_mat = AsMat(high);
  cv::Mat low_mat = AsMat(low);
  // Border cells: outside the grid is unknown, which the default border value of dilate/erode
  // (the neutral element) already means.
  cv::dilate(high_mat, high_mat, kernel);
  cv::erode(low_mat, low_mat, kernel);
  // The lowest free-space bound of the unknown cells within the stride: a cell standing more
  // than the shadow margin above it borders a drop whose depth nobody has seen.
  core::GridMap::Layer shadow;
  if (grid.HasLayer(kHeightBound)) {
    shadow = grid.layer(kHeightBound);
    for (Eigen::Index k = 0; k < shadow.size(); ++k) {
      if (std::isfinite(heights.data()[k]) || !std::isfinite(shadow.data()[k])) {
        shadow.data()[k] = kInf;
      }
    }
    cv::Mat shadow_mat = AsMat(shadow);
    cv::erode(shadow_mat, shadow_mat, kernel);
  }
  const float margin = static_cast<float>(options.shadow_margin_m);

  core::GridMap::Layer& t = out.layer(kTraversability);
  core::GridMap::Layer& step = out.layer(kStepHeight);
  const float h_star = static_cast<float>(options.step_height_m);
  const float inv_h = 1.0f / h_star;
  // Phi(x) = erfc(-x / sqrt(2)) / 2.
  const float inv_sigma_sqrt2 = static_cast<float>(1.0 / (options.height_sigma_m * std::sqrt(2.0)));
  for (Eigen::Index k = 0; k < heights.size(); ++k) {
    const float h = heights.data()[k];
    if (!std::isfinite(h)) continue;  // NaN stays.
    float h_max = std::max(high.data()[k] - h, h - low.data()[k]);
    const bool beside_shadow = shadow.size() > 0 && shadow.data()[k] < h - margin;
    if (beside_shadow) h_max = std::max(h_max, h - shadow.data()[k]);  // At least that deep.
    step.data()[k] = h_max;
    if (beside_shadow) {
      t.data()[k] = 0.0f;
      continue;
    }
    t.data()[k] = options.score == StepScore::kMargin
                      ? 1.0f - std::min(h_max * inv_h, 1.0f)
                      : 0.5f * std::erfc((h_max - h_star) * inv_sigma_sqrt2);
  }
  return out;
}

StatusOr<core::GridMap> NormalsTraversability(const core::GridMap& grid,
                                              const NormalsTraversabilityOptions& options,
                                              const std::string& layer) {
  EXO_RETURN_IF_ERROR(options.Validate());
  EXO_RETURN_IF_ERROR(CheckLayer(grid, layer));
  core::GridMap out(grid.resolution_m(), grid.size_x(), grid.size_y(), grid.origin_m());
  out.AddLayer(kTraversability);

  // Least-squares plane z = a x + b y + c over the known cells of a square window of half-width
  // r (cells), from integral images of the moments; x, y in cells relative to the window centre.
  const int nx = grid.size_x();
  const int ny = grid.size_y();
  const int r =
      std::max(1, static_cast<int>(std::lround(options.normal_radius_m / grid.resolution_m())));
  const core::GridMap::Layer& h = grid.layer(layer);
  // Moments per cell in absolute cell coordinates (i, j): 1, i, j, ii, ij, jj, z, iz, jz.
  constexpr int kMoments = 9;
  std::vector<cv::Mat> moments(kMoments);
  for (cv::Mat& m : moments) m = cv::Mat(ny, nx, CV_64F, cv::Scalar(0));
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      const double z = h(i, j);
      if (!std::isfinite(z)) continue;
      const double v[kMoments] = {
          1, double(i), double(j), double(i) * i, double(i) * j, double(j) * j, z, i * z, j * z};
      for (int m = 0; m < kMoments; ++m) moments[m].at<double>(j, i) = v[m];
    }
  }
  std::vector<cv::Mat> sums(kMoments);
  for (int m = 0; m < kMoments; ++m) cv::integral(moments[m], sums[m], CV_64F);
  const auto box = [&](int m, int i0, int j0, int i1, int j1) {  // Sum over [i0,i1) x [j0,j1).
    const cv::Mat& s = sums[m];
    return s.at<double>(j1, i1) - s.at<double>(j0, i1) - s.at<double>(j1, i0) +
           s.at<double>(j0, i0);
  };
  const double res = grid.resolution_m();
  const double critical = options.critical_slope_deg * std::numbers::pi / 180.0;
  core::GridMap::Layer& t = out.layer(kTraversability);
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) {
      if (!std::isfinite(h(i, j))) continue;
      const int i0 = std::max(0, i - r), i1 = std::min(nx, i + r + 1);
      const int j0 = std::max(0, j - r), j1 = std::min(ny, j + r + 1);
      const double n = box(0, i0, j0, i1, j1);
      if (n < options.min_cells) continue;
      // Centred moments (shifting by the means keeps the 3x3 system well conditioned).
      const double mi = box(1, i0, j0, i1, j1) / n, mj = box(2, i0, j0, i1, j1) / n;
      const double mz = box(6, i0, j0, i1, j1) / n;
      const double sii = box(3, i0, j0, i1, j1) / n - mi * mi;
      const double sij = box(4, i0, j0, i1, j1) / n - mi * mj;
      const double sjj = box(5, i0, j0, i1, j1) / n - mj * mj;
      const double siz = box(7, i0, j0, i1, j1) / n - mi * mz;
      const double sjz = box(8, i0, j0, i1, j1) / n - mj * mz;
      const double det = sii * sjj - sij * sij;
      if (!(det > 1e-9)) continue;                           // Cells on a line: no plane.
      const double a = (siz * sjj - sjz * sij) / det / res;  // dz/dx [m/m]
      const double b = (sjz * sii - siz * sij) / det / res;  // dz/dy
      const double slope = std::atan(std::hypot(a, b));
      t(i, j) = static_cast<float>(1.0 - std::min(slope / critical, 1.0));
    }
  }
  return out;
}

}  // namespace exo::pipeline::terrain
