// The relocaliser's acceptance gates and its ambiguity rule on hand-made evidence (the defaults of
// RelocaliserOptions: 30 inliers, ratio 0.3, depth agreement 0.5 over at least 10 inliers with
// depth; ambiguity beyond 0.25 m or 5 degrees with 70% of the best's inliers).
#include "pipeline/place/internal/relocaliser_gates.h"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

namespace exo::pipeline::place::internal {
namespace {

TEST(RelocaliserGatesTest, AFixNeedsEnoughInliersAGoodRatioAndAgreeingDepth) {
  const RelocaliserOptions options;
  EXPECT_EQ(GateFailure(options, {100, 60, 40, 35}), "");
  EXPECT_EQ(GateFailure(options, {100, 30, 0, 0}), "");  // Exactly the limits: 30, 0.3.
  EXPECT_EQ(GateFailure(options, {100, 29, 0, 0}), "too few PnP inliers (29 < 30)");
  EXPECT_EQ(GateFailure(options, {101, 30, 0, 0}), "inlier ratio too low (30 of 101 matches)");
  EXPECT_EQ(GateFailure(options, {100, 60, 40, 19}),
            "the query's depth disagrees with the fix (19 of 40 inliers agree)");
  EXPECT_EQ(GateFailure(options, {100, 60, 40, 20}), "");  // Half agree: enough.
  // Fewer than 10 inliers with depth say nothing: no depth gate.
  EXPECT_EQ(GateFailure(options, {100, 60, 9, 0}), "");
  EXPECT_EQ(GateFailure(options, {100, 60, 10, 4}),
            "the query's depth disagrees with the fix (4 of 10 inliers agree)");
}

TEST(RelocaliserGatesTest, AnotherWellSupportedFixElsewhereMakesTheQueryAmbiguous) {
  const RelocaliserOptions options;
  const AcceptedFix best{core::SE3(), 100};
  const auto at = [](double x_m, double yaw_deg, int inliers) {
    const Eigen::Quaterniond q(Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()));
    return AcceptedFix{core::SE3(q, Eigen::Vector3d(x_m, 0, 0)), inliers};
  };
  EXPECT_EQ(AmbiguityReason(options, best, {}), "");
  // Near the best (within 0.25 m and 5 degrees): it confirms, whatever its support.
  EXPECT_EQ(AmbiguityReason(options, best, {at(0.2, 4.0, 100)}), "");
  // Far, with 70% of the best's inliers: ambiguous; with fewer, ignored.
  EXPECT_EQ(AmbiguityReason(options, best, {at(3.0, 0.0, 70)}),
            "ambiguous: two places fit (100 and 70 inliers, 3.000000 m apart)");
  EXPECT_EQ(AmbiguityReason(options, best, {at(3.0, 0.0, 69)}), "");
  // Turned away at the same spot is another place too.
  EXPECT_NE(AmbiguityReason(options, best, {at(0.0, 6.0, 90)}), "");
  // The first that makes it ambiguous is named.
  EXPECT_EQ(AmbiguityReason(options, best, {at(0.1, 0.0, 95), at(2.0, 0.0, 80)}),
            "ambiguous: two places fit (100 and 80 inliers, 2.000000 m apart)");
}

}  // namespace
}  // namespace exo::pipeline::place::internal
