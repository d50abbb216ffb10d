#include "pipeline/odometry/epipolar.h"

#include <cassert>
#include <cmath>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

namespace exo::pipeline {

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

namespace {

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

}  // namespace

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

}  // namespace exo::pipeline
