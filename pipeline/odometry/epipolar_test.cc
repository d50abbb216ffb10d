#include "pipeline/odometry/epipolar.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "core/se3.h"

namespace exo::pipeline {
namespace {

// Synthetic bearings all around the camera (up to 120 degrees off the optical axis, beyond any
// pinhole-normalised plane), a quarter of them outliers.
TEST(EpipolarRansacTest, FindsInliersOnWideBearingsWithAndWithoutPrior) {
  std::mt19937_64 rng(9);
  std::normal_distribution<double> gauss;
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const Eigen::Matrix3d R_a_b = core::ExpSO3(Eigen::Vector3d(0.05, -0.2, 0.1)).toRotationMatrix();
  const Eigen::Vector3d t_a_b(0.04, 0.01, 0.02);
  const double noise_rad = 1.0 / 290.0 / 3.0;  // A third of a pixel.
  int wide = 0;
  std::vector<Eigen::Vector3d> a, b;
  std::vector<bool> truth;
  while (a.size() < 200) {
    const Eigen::Vector3d dir = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
    if (std::acos(dir.z()) > 120.0 * M_PI / 180.0) continue;
    const Eigen::Vector3d p_b = dir * (0.5 + 4.0 * uniform(rng));
    const Eigen::Vector3d p_a = R_a_b * p_b + t_a_b;
    const auto noisy = [&](const Eigen::Vector3d& v) {
      return (v.normalized() + noise_rad * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)))
          .normalized();
    };
    const bool outlier = a.size() % 4 == 0;
    Eigen::Vector3d bearing_a = noisy(p_a);
    if (outlier) {  // A wrong match a few degrees away.
      bearing_a =
          (bearing_a + 0.08 * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng))).normalized();
    }
    wide += dir.z() < 0 ? 1 : 0;
    a.push_back(bearing_a);
    b.push_back(noisy(p_b));
    truth.push_back(!outlier);
  }
  ASSERT_GT(wide, 20);  // Rays beyond 90 degrees are part of the test.
  EpipolarRansacOptions options;
  options.threshold_rad = 1.5 / 290.0;
  const auto score = [&](const std::vector<bool>& found, int* missed, int* wrong) {
    *missed = *wrong = 0;
    for (size_t i = 0; i < truth.size(); ++i) {
      if (truth[i] && !found[i]) ++*missed;
      if (!truth[i] && found[i]) ++*wrong;
    }
  };
  int missed = 0, wrong = 0;
  score(FindEpipolarInliers(a, b, std::nullopt, options), &missed, &wrong);
  EXPECT_LE(missed, 4);  // Of 150 inliers (3-sigma threshold loses ~1%).
  EXPECT_LE(wrong, 3);   // Of 50 outliers; some land near their epipolar plane by chance.
  score(FindEpipolarInliers(a, b, R_a_b, options), &missed, &wrong);
  EXPECT_LE(missed, 4);
  EXPECT_LE(wrong, 3);
  // A prior that is off by 3 degrees explains little: the 8-point fallback takes over.
  const Eigen::Matrix3d R_off =
      R_a_b * core::ExpSO3(Eigen::Vector3d(0, 0.05, 0)).toRotationMatrix();
  score(FindEpipolarInliers(a, b, R_off, options), &missed, &wrong);
  EXPECT_LE(missed, 4);
  EXPECT_LE(wrong, 3);
  // Too few correspondences to reject anything.
  const std::vector<bool> few =
      FindEpipolarInliers({a[0], a[1]}, {b[0], b[1]}, std::nullopt, options);
  EXPECT_EQ(few, std::vector<bool>(2, true));
}

}  // namespace
}  // namespace exo::pipeline
