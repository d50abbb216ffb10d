#include "core/camera_model.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include "core/status_testing.h"

namespace exo::core {
namespace {

using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// EuRoC MAV cam0 (sensor.yaml of the V1_01 sequences).
CameraIntrinsics EurocCam0() {
  CameraIntrinsics k;
  k.model = CameraModelType::kPinholeRadTan;
  k.width = 752;
  k.height = 480;
  k.fx = 458.654;
  k.fy = 457.296;
  k.cx = 367.215;
  k.cy = 248.375;
  k.distortion = {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05};
  return k;
}

// A ~126 x 92 degree fisheye with Kalibr-like equidistant coefficients.
CameraIntrinsics WideFisheye() {
  CameraIntrinsics k;
  k.model = CameraModelType::kEquidistant;
  k.width = 640;
  k.height = 480;
  k.fx = 285.0;
  k.fy = 285.0;
  k.cx = 320.0;
  k.cy = 240.0;
  k.distortion = {-0.005, 0.04, -0.04, 0.01};
  return k;
}

std::unique_ptr<CameraModel> MakeCamera(const CameraIntrinsics& k) {
  StatusOr<std::unique_ptr<CameraModel>> camera = CreateCameraModel(k);
  EXO_EXPECT_OK(camera);
  return camera.ok() ? std::move(camera).value() : nullptr;
}

// A point at incidence angle theta, azimuth phi and distance range.
Eigen::Vector3d PointAtAngle(double theta, double phi, double range) {
  return range * Eigen::Vector3d(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                                 std::cos(theta));
}

Eigen::Matrix<double, 2, 3> NumericJacobian(const CameraModel& camera, const Eigen::Vector3d& p) {
  Eigen::Matrix<double, 2, 3> J;
  const double h = 1e-6 * std::max(1.0, p.norm());
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d d = h * Eigen::Vector3d::Unit(k);
    Eigen::Vector2d plus;
    Eigen::Vector2d minus;
    EXPECT_TRUE(camera.Project(p + d, &plus));
    EXPECT_TRUE(camera.Project(p - d, &minus));
    J.col(k) = (plus - minus) / (2 * h);
  }
  return J;
}

// Unprojects a grid of pixels covering the whole image and projects the bearings back.
void ExpectPixelRoundTrip(const CameraModel& camera, double step_px) {
  int count = 0;
  for (double v = 0.0; v <= camera.height() - 1; v += step_px) {
    for (double u = 0.0; u <= camera.width() - 1; u += step_px) {
      const Eigen::Vector2d uv(u, v);
      Eigen::Vector3d bearing;
      ASSERT_TRUE(camera.Unproject(uv, &bearing)) << uv.transpose();
      EXPECT_NEAR(bearing.norm(), 1.0, 1e-12);
      Eigen::Vector2d back;
      ASSERT_TRUE(camera.Project(3.0 * bearing, &back)) << uv.transpose();
      EXPECT_LT((back - uv).norm(), 1e-6) << uv.transpose();
      ++count;
    }
  }
  EXPECT_GT(count, 1000);
}

TEST(CameraModelTest, TypeNamesAndAliases) {
  EXPECT_EQ(CameraModelTypeName(CameraModelType::kPinholeRadTan), "pinhole-radtan");
  EXPECT_EQ(CameraModelTypeName(CameraModelType::kEquidistant), "equidistant");
  for (const char* name :
       {"pinhole-radtan", "pinhole", "radtan", "radial-tangential", "Pinhole_RadTan"}) {
    const StatusOr<CameraModelType> type = ParseCameraModelType(name);
    EXO_ASSERT_OK(type) << name;
    EXPECT_EQ(*type, CameraModelType::kPinholeRadTan) << name;
  }
  for (const char* name : {"equidistant", "fisheye", "kannala-brandt", "Kannala_Brandt"}) {
    const StatusOr<CameraModelType> type = ParseCameraModelType(name);
    EXO_ASSERT_OK(type) << name;
    EXPECT_EQ(*type, CameraModelType::kEquidistant) << name;
  }
  const StatusOr<CameraModelType> bad = ParseCameraModelType("omni");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("'omni'"));
  EXPECT_FALSE(ParseCameraModelType("").ok());
}

TEST(CameraModelTest, EurocCalibrationValidates) {
  EXO_EXPECT_OK(EurocCam0().Validate());
  EXO_EXPECT_OK(WideFisheye().Validate());
  CameraIntrinsics five = EurocCam0();
  five.distortion.push_back(0.001);  // k3.
  EXO_EXPECT_OK(five.Validate());
  const CameraIntrinsics ideal = CameraIntrinsics::Pinhole(640, 480, 525.0, 525.0, 319.5, 239.5);
  EXO_EXPECT_OK(ideal.Validate());
  EXPECT_EQ(ideal.model, CameraModelType::kPinholeRadTan);
  EXPECT_TRUE(ideal.distortion.empty());
  EXPECT_DOUBLE_EQ(ideal.cy, 239.5);
}

TEST(CameraModelTest, BadIntrinsicsRejectedNamingTheField) {
  struct Case {
    CameraIntrinsics k;
    const char* field;
  };
  std::vector<Case> cases;
  auto with = [](auto edit) {
    CameraIntrinsics k = EurocCam0();
    edit(k);
    return k;
  };
  cases.push_back({with([](CameraIntrinsics& k) { k.width = 0; }), "width"});
  cases.push_back({with([](CameraIntrinsics& k) { k.height = -480; }), "height"});
  cases.push_back({with([](CameraIntrinsics& k) { k.fx = -458.0; }), "fx"});
  cases.push_back({with([](CameraIntrinsics& k) { k.fx = 0.0; }), "fx"});
  cases.push_back({with([](CameraIntrinsics& k) { k.fy = std::nan(""); }), "fy"});
  cases.push_back({with([](CameraIntrinsics& k) { k.cx = INFINITY; }), "cx"});
  cases.push_back({with([](CameraIntrinsics& k) { k.cy = std::nan(""); }), "cy"});
  cases.push_back({with([](CameraIntrinsics& k) { k.distortion.resize(3); }), "distortion"});
  cases.push_back({with([](CameraIntrinsics& k) { k.distortion.resize(8); }), "distortion"});
  cases.push_back(
      {with([](CameraIntrinsics& k) { k.distortion[1] = std::nan(""); }), "distortion[1]"});
  CameraIntrinsics fisheye5 = WideFisheye();
  fisheye5.distortion.push_back(0.0);
  cases.push_back({fisheye5, "distortion"});
  for (const Case& c : cases) {
    const Status status = c.k.Validate();
    ASSERT_FALSE(status.ok()) << c.field;
    EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(status.message(), HasSubstr(c.field));
    EXPECT_FALSE(CreateCameraModel(c.k).ok()) << c.field;
  }
  // The message shows the offending value.
  EXPECT_THAT(with([](CameraIntrinsics& k) { k.fx = -458.0; }).Validate().message(),
              HasSubstr("-458"));
  EXPECT_THAT(with([](CameraIntrinsics& k) { k.distortion.resize(3); }).Validate().message(),
              HasSubstr("got 3"));
}

TEST(CameraModelTest, IdealPinholeProjectsHandComputedPixel) {
  const auto camera = MakeCamera(CameraIntrinsics::Pinhole(640, 480, 500.0, 400.0, 320.0, 240.0));
  ASSERT_NE(camera, nullptr);
  Eigen::Vector2d uv;
  ASSERT_TRUE(camera->Project({1.0, 2.0, 10.0}, &uv));
  EXPECT_TRUE(uv.isApprox(Eigen::Vector2d(370.0, 320.0), 1e-15));
  Eigen::Vector3d bearing;
  ASSERT_TRUE(camera->Unproject({370.0, 320.0}, &bearing));
  EXPECT_TRUE(bearing.isApprox(Eigen::Vector3d(1.0, 2.0, 10.0).normalized(), 1e-15));
  ASSERT_TRUE(camera->Unproject({320.0, 240.0}, &bearing));
  EXPECT_TRUE(bearing.isApprox(Eigen::Vector3d::UnitZ(), 1e-15));
}

TEST(CameraModelTest, PinholeRejectsPointsBehind) {
  const auto camera = MakeCamera(EurocCam0());
  ASSERT_NE(camera, nullptr);
  Eigen::Vector2d uv;
  EXPECT_FALSE(camera->Project({0.1, 0.1, 0.0}, &uv));
  EXPECT_FALSE(camera->Project({0.1, 0.1, -1.0}, &uv));
  EXPECT_FALSE(camera->Project({0.0, 0.0, 0.0}, &uv));
  EXPECT_FALSE(camera->Project({std::nan(""), 0.0, 1.0}, &uv));
  EXPECT_TRUE(camera->Project({0.1, 0.1, 1.0}, &uv));
}

TEST(CameraModelTest, RadTanRejectsPointsBeyondTheFold) {
  // r (1 + k1 r^2) with k1 = -0.5 peaks at r = sqrt(2/3) ~ 0.816, r_d ~ 0.544.
  CameraIntrinsics k = CameraIntrinsics::Pinhole(640, 480, 300.0, 300.0, 320.0, 240.0);
  k.distortion = {-0.5, 0.0, 0.0, 0.0};
  const auto camera = MakeCamera(k);
  ASSERT_NE(camera, nullptr);
  Eigen::Vector2d uv;
  EXPECT_TRUE(camera->Project({0.8, 0.0, 1.0}, &uv));
  EXPECT_FALSE(camera->Project({0.83, 0.0, 1.0}, &uv));
  EXPECT_FALSE(camera->Project({1.5, 0.0, 1.0}, &uv));
  Eigen::Vector3d bearing;
  EXPECT_TRUE(camera->Unproject({320.0 + 300.0 * 0.54, 240.0}, &bearing));
  EXPECT_FALSE(camera->Unproject({320.0 + 300.0 * 0.55, 240.0}, &bearing));
}

TEST(CameraModelTest, RadTanMatchesOpenCvProjectPoints) {
  for (const bool with_k3 : {false, true}) {
    CameraIntrinsics k = EurocCam0();
    if (with_k3) k.distortion.push_back(0.0123);
    const auto camera = MakeCamera(k);
    ASSERT_NE(camera, nullptr);
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> ux(-0.9, 0.9);
    std::uniform_real_distribution<double> uy(-0.6, 0.6);
    std::uniform_real_distribution<double> depth(0.3, 20.0);
    std::vector<cv::Point3d> points;
    for (int i = 0; i < 500; ++i) {
      const double z = depth(rng);
      points.emplace_back(ux(rng) * z, uy(rng) * z, z);
    }
    const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    std::vector<cv::Point2d> expected;
    cv::projectPoints(points, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, k.distortion, expected);
    for (size_t i = 0; i < points.size(); ++i) {
      Eigen::Vector2d uv;
      ASSERT_TRUE(camera->Project({points[i].x, points[i].y, points[i].z}, &uv));
      EXPECT_NEAR(uv.x(), expected[i].x, 1e-9);
      EXPECT_NEAR(uv.y(), expected[i].y, 1e-9);
    }
  }
}

TEST(CameraModelTest, EquidistantMatchesOpenCvFisheye) {
  const CameraIntrinsics k = WideFisheye();
  const auto camera = MakeCamera(k);
  ASSERT_NE(camera, nullptr);
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> theta(0.0, 85.0 * kDeg);  // OpenCV needs z > 0.
  std::uniform_real_distribution<double> phi(-kPi, kPi);
  std::uniform_real_distribution<double> range(0.2, 15.0);
  std::vector<cv::Point3d> points;
  for (int i = 0; i < 500; ++i) {
    const Eigen::Vector3d p = PointAtAngle(theta(rng), phi(rng), range(rng));
    points.emplace_back(p.x(), p.y(), p.z());
  }
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  std::vector<cv::Point2d> expected;
  cv::fisheye::projectPoints(
      points, expected, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K,
      cv::Vec4d(k.distortion[0], k.distortion[1], k.distortion[2], k.distortion[3]));
  for (size_t i = 0; i < points.size(); ++i) {
    Eigen::Vector2d uv;
    ASSERT_TRUE(camera->Project({points[i].x, points[i].y, points[i].z}, &uv));
    EXPECT_NEAR(uv.x(), expected[i].x, 1e-9);
    EXPECT_NEAR(uv.y(), expected[i].y, 1e-9);
  }
}

TEST(CameraModelTest, RadTanJacobianMatchesFiniteDifferences) {
  CameraIntrinsics k = EurocCam0();
  k.distortion.push_back(0.0123);
  const auto camera = MakeCamera(k);
  ASSERT_NE(camera, nullptr);
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> u(-0.9, 0.9);
  std::uniform_real_distribution<double> depth(0.5, 10.0);
  for (int i = 0; i < 200; ++i) {
    const double z = depth(rng);
    const Eigen::Vector3d p(u(rng) * z, u(rng) * z, z);
    Eigen::Vector2d uv;
    Eigen::Matrix<double, 2, 3> J;
    ASSERT_TRUE(camera->Project(p, &uv, &J));
    const Eigen::Matrix<double, 2, 3> numeric = NumericJacobian(*camera, p);
    EXPECT_LT((J - numeric).norm(), 1e-6 * (1.0 + J.norm())) << p.transpose();
  }
}

TEST(CameraModelTest, EquidistantJacobianMatchesFiniteDifferences) {
  const auto camera = MakeCamera(WideFisheye());
  ASSERT_NE(camera, nullptr);
  std::mt19937 rng(14);
  std::uniform_real_distribution<double> theta(0.0, 94.0 * kDeg);
  std::uniform_real_distribution<double> phi(-kPi, kPi);
  std::uniform_real_distribution<double> range(0.5, 10.0);
  std::vector<Eigen::Vector3d> points = {
      {0.0, 0.0, 2.0},                     // On the axis (series branch).
      PointAtAngle(1e-6, 0.7, 3.0),        // Series branch.
      PointAtAngle(2e-4, -2.0, 1.0),       // Closed form just past the switch.
      PointAtAngle(92.0 * kDeg, 1.0, 1.0)  // Behind the image plane (z < 0).
  };
  for (int i = 0; i < 200; ++i) points.push_back(PointAtAngle(theta(rng), phi(rng), range(rng)));
  for (const Eigen::Vector3d& p : points) {
    Eigen::Vector2d uv;
    Eigen::Matrix<double, 2, 3> J;
    ASSERT_TRUE(camera->Project(p, &uv, &J)) << p.transpose();
    const Eigen::Matrix<double, 2, 3> numeric = NumericJacobian(*camera, p);
    EXPECT_LT((J - numeric).norm(), 1e-6 * (1.0 + J.norm())) << p.transpose();
  }
}

TEST(CameraModelTest, RadTanPixelRoundTripOverWholeImage) {
  const auto camera = MakeCamera(EurocCam0());
  ASSERT_NE(camera, nullptr);
  ExpectPixelRoundTrip(*camera, 7.0);
}

TEST(CameraModelTest, EquidistantPixelRoundTripOverWholeImage) {
  const auto camera = MakeCamera(WideFisheye());
  ASSERT_NE(camera, nullptr);
  ExpectPixelRoundTrip(*camera, 7.0);
}

TEST(CameraModelTest, EquidistantPointRoundTripUpToValidLimit) {
  const auto camera = MakeCamera(WideFisheye());
  ASSERT_NE(camera, nullptr);
  std::mt19937 rng(15);
  std::uniform_real_distribution<double> theta(0.0, 94.9 * kDeg);
  std::uniform_real_distribution<double> phi(-kPi, kPi);
  std::uniform_real_distribution<double> range(0.1, 30.0);
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d p = PointAtAngle(theta(rng), phi(rng), range(rng));
    Eigen::Vector2d uv;
    ASSERT_TRUE(camera->Project(p, &uv)) << p.transpose();
    Eigen::Vector3d bearing;
    ASSERT_TRUE(camera->Unproject(uv, &bearing)) << uv.transpose();
    EXPECT_LT((bearing - p.normalized()).norm(), 1e-10) << p.transpose();
  }
}

TEST(CameraModelTest, EquidistantRejectsRaysBeyondValidAngle) {
  const auto camera = MakeCamera(WideFisheye());
  ASSERT_NE(camera, nullptr);
  Eigen::Vector2d uv;
  EXPECT_TRUE(camera->Project(PointAtAngle(90.0 * kDeg, 0.3, 1.0), &uv));
  EXPECT_TRUE(camera->Project(PointAtAngle(94.0 * kDeg, 0.3, 1.0), &uv));
  EXPECT_FALSE(camera->Project(PointAtAngle(96.0 * kDeg, 0.3, 1.0), &uv));
  EXPECT_FALSE(camera->Project(PointAtAngle(150.0 * kDeg, 0.3, 1.0), &uv));
  EXPECT_FALSE(camera->Project({0.0, 0.0, -1.0}, &uv));
  EXPECT_FALSE(camera->Project({0.0, 0.0, 0.0}, &uv));
  // A pixel whose theta_d is beyond the model's range does not unproject: theta_d(95 deg) is
  // about 1.66 rad, i.e. 473 px from the centre at f = 285.
  Eigen::Vector3d bearing;
  EXPECT_FALSE(camera->Unproject({320.0 + 285.0 * 1.8, 240.0}, &bearing));
  EXPECT_TRUE(camera->Unproject({320.0 + 285.0 * 1.5, 240.0}, &bearing));

  // Coefficients whose theta_d turns back before 95 degrees limit the valid range further:
  // theta (1 - 0.1 theta^2) peaks at theta = sqrt(1 / 0.3) ~ 1.826 > 95 deg, so use -0.2:
  // peak at sqrt(1 / 0.6) ~ 1.291 rad = 74 degrees.
  CameraIntrinsics folded = WideFisheye();
  folded.distortion = {-0.2, 0.0, 0.0, 0.0};
  const auto folded_camera = MakeCamera(folded);
  ASSERT_NE(folded_camera, nullptr);
  EXPECT_TRUE(folded_camera->Project(PointAtAngle(73.0 * kDeg, 0.0, 1.0), &uv));
  EXPECT_FALSE(folded_camera->Project(PointAtAngle(75.0 * kDeg, 0.0, 1.0), &uv));
}

TEST(CameraModelTest, FieldOfView) {
  // Ideal pinhole: half-width 320 px at f = 500 on each side.
  const auto pinhole = MakeCamera(CameraIntrinsics::Pinhole(640, 480, 500.0, 500.0, 319.5, 239.5));
  ASSERT_NE(pinhole, nullptr);
  const Eigen::Vector2d fov = pinhole->FieldOfView();
  EXPECT_NEAR(fov.x(), 2 * std::atan(320.0 / 500.0), 1e-12);
  EXPECT_NEAR(fov.y(), 2 * std::atan(240.0 / 500.0), 1e-12);

  // Fisheye: solve theta_d(theta) = edge distance / f independently by bisection.
  const CameraIntrinsics k = WideFisheye();
  auto theta_for = [&k](double theta_d) {
    double lo = 0.0;
    double hi = 95.0 * kDeg;
    for (int i = 0; i < 200; ++i) {
      const double t = 0.5 * (lo + hi);
      const double t2 = t * t;
      const double d = t * (1 + k.distortion[0] * t2 + k.distortion[1] * t2 * t2 +
                            k.distortion[2] * t2 * t2 * t2 + k.distortion[3] * t2 * t2 * t2 * t2);
      (d < theta_d ? lo : hi) = t;
    }
    return lo;
  };
  const auto fisheye = MakeCamera(k);
  ASSERT_NE(fisheye, nullptr);
  const Eigen::Vector2d fisheye_fov = fisheye->FieldOfView();
  EXPECT_NEAR(fisheye_fov.x(), theta_for(320.5 / 285.0) + theta_for(319.5 / 285.0), 1e-9);
  EXPECT_NEAR(fisheye_fov.y(), theta_for(240.5 / 285.0) + theta_for(239.5 / 285.0), 1e-9);
  EXPECT_GT(fisheye_fov.x(), 120.0 * kDeg);
  EXPECT_LT(fisheye_fov.x(), 135.0 * kDeg);
  EXPECT_GT(fisheye_fov.y(), 88.0 * kDeg);
  EXPECT_LT(fisheye_fov.y(), 100.0 * kDeg);

  // EuRoC cam0 is the familiar ~ 79 x 56 degrees (wider than its f suggests: barrel distortion).
  const auto euroc = MakeCamera(EurocCam0());
  ASSERT_NE(euroc, nullptr);
  const Eigen::Vector2d euroc_fov = euroc->FieldOfView();
  EXPECT_GT(euroc_fov.x(), 2 * std::atan(376.0 / 458.654));
  EXPECT_GT(euroc_fov.y(), 2 * std::atan(240.0 / 457.296));
}

TEST(CameraModelTest, IsInImageUsesPixelCentreRange) {
  const auto camera = MakeCamera(CameraIntrinsics::Pinhole(640, 480, 500.0, 500.0, 320.0, 240.0));
  ASSERT_NE(camera, nullptr);
  EXPECT_TRUE(camera->IsInImage({0.0, 0.0}));
  EXPECT_TRUE(camera->IsInImage({639.0, 479.0}));
  EXPECT_FALSE(camera->IsInImage({639.5, 100.0}));
  EXPECT_FALSE(camera->IsInImage({-0.1, 100.0}));
  EXPECT_FALSE(camera->IsInImage({100.0, 480.0}));
  EXPECT_FALSE(camera->IsInImage({std::nan(""), 100.0}));
  EXPECT_TRUE(camera->IsInImage({10.0, 10.0}, 10.0));
  EXPECT_FALSE(camera->IsInImage({9.9, 10.0}, 10.0));
  EXPECT_FALSE(camera->IsInImage({629.5, 10.0}, 10.0));
}

}  // namespace
}  // namespace exo::core
