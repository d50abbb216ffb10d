// The alignment of a map's frame to the truth's from fixes: a short walk's positions alone leave
// the rotation loose, so each fix's full pose counts, and a wrong fix is left out.
#include "clients/cli/truth_alignment.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::cli {
namespace {

TEST(TruthAlignmentTest, FixesGiveTheMapFrameOrientationIncludedAndAWrongFixIsLeftOut) {
  const core::SE3 T_map_truth(
      Eigen::Quaterniond(Eigen::AngleAxisd(1.2, Eigen::Vector3d(0.2, 0.1, 1.0).normalized())),
      Eigen::Vector3d(3.0, -1.0, 0.5));
  std::mt19937 rng(7);
  std::normal_distribution<double> noise_m(0.0, 0.01), noise_rad(0.0, 0.005);
  std::vector<std::pair<core::SE3, core::SE3>> pairs;
  for (int i = 0; i < 20; ++i) {
    // A short straight walk: 2 cm a step, turning slowly.
    const core::SE3 T_truth_body(
        Eigen::Quaterniond(Eigen::AngleAxisd(0.01 * i, Eigen::Vector3d::UnitZ())),
        Eigen::Vector3d(0.02 * i, 0.0, 1.0));
    const core::SE3 error(
        Eigen::Quaterniond(Eigen::AngleAxisd(noise_rad(rng), Eigen::Vector3d::UnitX())),
        Eigen::Vector3d(noise_m(rng), noise_m(rng), noise_m(rng)));
    pairs.emplace_back(T_map_truth * T_truth_body * error, T_truth_body);
  }
  pairs[7].first = pairs[7].first * core::SE3(Eigen::Quaterniond::Identity(),
                                              Eigen::Vector3d(1.0, 0.0, 0.0));  // Wrong by 1 m.
  StatusOr<TruthAlignment> fit = FitFixesToTruth(pairs);
  EXO_ASSERT_OK(fit);
  EXPECT_EQ(fit->basis, "fixes");
  EXPECT_EQ(fit->pairs, 19u);  // The wrong one is not in the mean.
  const core::SE3 d = fit->T_map_truth.Inverse() * T_map_truth;
  EXPECT_LT(d.translation().norm(), 0.02);
  EXPECT_LT(core::RotationAngle(d.rotation()) * 180 / M_PI, 0.5);
  EXPECT_LT(fit->rms_m, 0.03);

  // Positions alone along that walk (nearly a line) would leave the rotation about it free; the
  // keyframe fit is for maps whose keyframes span the home.
  EXPECT_FALSE(FitFixesToTruth({pairs[0], pairs[1]}).ok());
}

}  // namespace
}  // namespace exo::cli
