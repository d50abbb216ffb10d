#include "core/json_forms.h"

#include <cmath>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include "core/status_testing.h"

namespace exo::core {
namespace {

TEST(JsonFormsTest, PoseRoundTripAndForm) {
  const SE3 T(Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY())),
              Eigen::Vector3d(1, -2, 0.5));
  const nlohmann::json j = PoseToJson(T);
  EXPECT_EQ(j["translation"][1].get<double>(), -2.0);
  EXPECT_NEAR(j["quaternion_xyzw"][1].get<double>(), std::sin(0.2), 1e-12);
  auto back = PoseFromJson(j);
  EXO_ASSERT_OK(back);
  EXPECT_TRUE(back->IsApprox(T, 1e-12));
  EXPECT_FALSE(PoseFromJson(nlohmann::json{{"translation", {1, 2}}}).ok());
  EXPECT_FALSE(
      PoseFromJson(nlohmann::json{{"translation", {0, 0, 0}}, {"quaternion_xyzw", {0, 0, 0, 0}}})
          .ok());
}

TEST(JsonFormsTest, IntrinsicsRoundTripAndValidation) {
  CameraIntrinsics c = CameraIntrinsics::Pinhole(640, 480, 585, 585, 320, 240);
  c.distortion = {0.1, -0.01, 0.001, 0.0};
  nlohmann::json j = IntrinsicsToJson(c);
  EXPECT_EQ(j["model"], "pinhole-radtan");
  auto back = IntrinsicsFromJson(j);
  EXO_ASSERT_OK(back);
  EXPECT_EQ(back->distortion, c.distortion);
  EXPECT_EQ(back->width, 640);
  j["fx"] = -1.0;
  EXPECT_EQ(IntrinsicsFromJson(j).status().code(), StatusCode::kInvalidArgument);
  j.erase("fy");
  EXPECT_FALSE(IntrinsicsFromJson(j).ok());
}

}  // namespace
}  // namespace exo::core
