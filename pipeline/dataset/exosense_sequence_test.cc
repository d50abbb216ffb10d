// The project's own layout (manifest.json): a round trip through a folder written here, and the
// strict manifest checks.
#include <cmath>
#include <filesystem>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/status_testing.h"
#include "pipeline/dataset/internal/test_util.h"
#include "pipeline/dataset/sequence.h"

namespace exo::pipeline {
namespace {

namespace fs = std::filesystem;
using ::exo::pipeline::testing::ReadFile;
using ::exo::pipeline::testing::TempDir;
using ::exo::pipeline::testing::WriteFile;
using ::testing::HasSubstr;

// A valid manifest with one sensor of each kind. Tests break it by replacing a unique substring.
constexpr const char* kManifest = R"({
  "format": "exosense-sequence",
  "version": 1,
  "sensors": [
    {"name": "rgbd_front", "kind": "rgbd", "rate_hz": 15,
     "camera": {"model": "pinhole-radtan", "width": 64, "height": 48,
                "fx": 60, "fy": 61, "cx": 32, "cy": 24, "distortion": [0.01, -0.002, 0, 0]},
     "T_body_sensor": {"translation": [0.1, 0, 0], "quaternion_xyzw": [0, 0, 0.7071067811865476, 0.7071067811865476]},
     "depth_factor": 1000, "depth_noise": {"sigma_a_m": 0.002, "sigma_b_per_m": 0.003},
     "frames": "rgbd_front/frames.txt"},
    {"name": "cam0", "kind": "camera",
     "camera": {"model": "equidistant", "width": 64, "height": 48,
                "fx": 30, "fy": 30, "cx": 32, "cy": 24, "distortion": [0.1, 0.01, 0.001, 0.0001]},
     "T_body_sensor": {"translation": [0, 0.2, 0], "quaternion_xyzw": [0, 0, 0, 2]},
     "frames": "cam0/frames.txt"},
    {"name": "imu0", "kind": "imu", "rate_hz": 200,
     "noise": {"gyro_noise_density": 0.001, "gyro_random_walk": 0.0001,
               "accel_noise_density": 0.01, "accel_random_walk": 0.002},
     "samples": "imu0/imu.csv"}
  ],
  "groundtruth": "groundtruth.txt"
})";

// Writes an own-layout folder: the manifest, 3 RGB-D frames, 3 camera frames, 5 IMU samples and a
// 3-pose ground truth.
void WriteExosenseFolder(const fs::path& dir, const std::string& manifest = kManifest) {
  WriteFile(dir / "manifest.json", manifest);
  std::string rgbd_frames = "# t color depth\n";
  std::string cam_frames = "# t path\n";
  for (int i = 0; i < 3; ++i) {
    const std::string n = std::to_string(i);
    cv::Mat color(48, 64, CV_8UC3, cv::Scalar(10 * i, 20, 30));
    cv::Mat depth(48, 64, CV_16UC1, cv::Scalar(1000 + 500 * i));  // 1.0, 1.5, 2.0 m.
    cv::Mat grey(48, 64, CV_8UC1, cv::Scalar(100 + i));
    fs::create_directories(dir / "rgbd_front");
    fs::create_directories(dir / "cam0");
    ASSERT_TRUE(cv::imwrite((dir / "rgbd_front" / ("color" + n + ".png")).string(), color));
    ASSERT_TRUE(cv::imwrite((dir / "rgbd_front" / ("depth" + n + ".png")).string(), depth));
    ASSERT_TRUE(cv::imwrite((dir / "cam0" / ("image" + n + ".png")).string(), grey));
    const std::string t = std::to_string(10.0 + i / 15.0);
    rgbd_frames += t + " rgbd_front/color" + n + ".png rgbd_front/depth" + n + ".png\n";
    cam_frames += t + " cam0/image" + n + ".png\n";
  }
  WriteFile(dir / "rgbd_front" / "frames.txt", rgbd_frames);
  WriteFile(dir / "cam0" / "frames.txt", cam_frames);
  WriteFile(dir / "imu0" / "imu.csv",
            "# t gx gy gz ax ay az\n"
            "10.000 0.01 0.02 0.03 0.1 0.2 9.81\n"
            "10.005,0.01,0.02,0.03,0.1,0.2,9.81\n"
            "\n"
            "10.010 0.01 0.02 0.03 0.1 0.2 9.81\n"
            "10.015 0.01 0.02 0.03 0.1 0.2 9.81\n"
            "10.020 -0.5 0.25 0.125 1.5 -2.5 9.75\n");
  WriteFile(dir / "groundtruth.txt",
            "# t tx ty tz qx qy qz qw\n"
            "10.0 0 0 0 0 0 0 1\n10.066667 0.1 0 0 0 0 0 1\n10.133333 0.2 0 0 0 0 0 1\n");
}

std::string Replace(std::string text, const std::string& from, const std::string& to) {
  const size_t pos = text.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) text.replace(pos, from.size(), to);
  return text;
}

TEST(ExosenseSequenceTest, RoundTrip) {
  TempDir dir;
  WriteExosenseFolder(dir.path());
  const auto sequence = OpenSequence(dir.str());
  EXO_ASSERT_OK(sequence);
  EXPECT_EQ(sequence->format, "exosense");
  EXPECT_TRUE(sequence->warnings.empty());
  ASSERT_EQ(sequence->streams.size(), 3u);

  const SensorStream* rgbd = sequence->FindFirst(SensorKind::kRgbd);
  ASSERT_NE(rgbd, nullptr);
  EXPECT_EQ(rgbd->sensor.name, "rgbd_front");
  EXPECT_DOUBLE_EQ(rgbd->sensor.rate_hz, 15.0);
  EXPECT_DOUBLE_EQ(rgbd->sensor.depth_scale_m, 1.0 / 1000.0);
  EXPECT_DOUBLE_EQ(rgbd->sensor.depth_noise.sigma_a_m, 0.002);
  EXPECT_DOUBLE_EQ(rgbd->sensor.depth_noise.sigma_b_per_m, 0.003);
  const core::CameraIntrinsics& k = rgbd->sensor.intrinsics;
  EXPECT_EQ(k.model, core::CameraModelType::kPinholeRadTan);
  EXPECT_EQ(k.width, 64);
  EXPECT_DOUBLE_EQ(k.fy, 61.0);
  ASSERT_EQ(k.distortion.size(), 4u);
  EXPECT_DOUBLE_EQ(k.distortion[1], -0.002);
  // 90 degrees about z: body y is the sensor's x.
  const Eigen::Vector3d x_in_body =
      rgbd->sensor.T_body_sensor.rotation() * Eigen::Vector3d::UnitX();
  EXPECT_LT((x_in_body - Eigen::Vector3d::UnitY()).norm(), 1e-12);
  EXPECT_DOUBLE_EQ(rgbd->sensor.T_body_sensor.translation().x(), 0.1);
  ASSERT_EQ(rgbd->frames.size(), 3u);
  EXPECT_NEAR(rgbd->frames[2].timestamp_s, 10.0 + 2 / 15.0, 1e-6);
  EXPECT_THAT(rgbd->frames[2].depth_path, HasSubstr("rgbd_front/depth2.png"));

  const auto frame = LoadRgbdFrame(*rgbd, 1);
  EXO_ASSERT_OK(frame);
  EXPECT_FLOAT_EQ(frame->DepthAt(5, 5), 1.5f);
  EXPECT_EQ(frame->color.at<cv::Vec3b>(0, 0), cv::Vec3b(10, 20, 30));

  const SensorStream* cam0 = sequence->Find("cam0");
  ASSERT_NE(cam0, nullptr);
  EXPECT_EQ(cam0->sensor.kind, SensorKind::kCamera);
  EXPECT_EQ(cam0->sensor.intrinsics.model, core::CameraModelType::kEquidistant);
  EXPECT_TRUE(cam0->sensor.T_body_sensor.rotation().isApprox(Eigen::Quaterniond::Identity()));
  EXPECT_TRUE(cam0->frames[0].depth_path.empty());
  const auto grey = LoadGreyImage(*cam0, 2);
  EXO_ASSERT_OK(grey);
  EXPECT_EQ(grey->at<uint8_t>(3, 3), 102);
  // A colour image read as grey is converted.
  const auto rgbd_as_grey = LoadGreyImage(*rgbd, 0);
  EXO_ASSERT_OK(rgbd_as_grey);
  EXPECT_EQ(rgbd_as_grey->type(), CV_8UC1);

  const SensorStream* imu = sequence->FindFirst(SensorKind::kImu);
  ASSERT_NE(imu, nullptr);
  EXPECT_DOUBLE_EQ(imu->sensor.rate_hz, 200.0);
  EXPECT_DOUBLE_EQ(imu->sensor.imu_noise.accel_random_walk, 0.002);
  ASSERT_EQ(imu->imu.size(), 5u);
  EXPECT_DOUBLE_EQ(imu->imu[4].timestamp_s, 10.020);
  EXPECT_EQ(imu->imu[4].gyro_rad_s, Eigen::Vector3d(-0.5, 0.25, 0.125));
  EXPECT_EQ(imu->imu[4].accel_m_s2, Eigen::Vector3d(1.5, -2.5, 9.75));

  ASSERT_EQ(sequence->groundtruth.size(), 3u);
  EXPECT_DOUBLE_EQ(sequence->groundtruth[2].T_world_body.translation().x(), 0.2);
}

TEST(ExosenseSequenceTest, ManifestErrorsNameTheKeyPath) {
  struct Case {
    const char* from;
    const char* to;
    const char* expected;
  };
  const Case cases[] = {
      {R"("fx": 30)", R"("fxx": 30)", "manifest.json: sensors[1].camera: unknown key 'fxx'"},
      {R"("groundtruth": )", R"("ground_truth": )", "manifest.json: unknown key 'ground_truth'"},
      {R"("fy": 61, )", "", "sensors[0].camera: missing required key 'fy'"},
      {R"("width": 64, "height": 48,
                "fx": 60)",
       R"("width": "64", "height": 48,
                "fx": 60)",
       "sensors[0].camera.width: expected an integer, got string"},
      {R"("name": "imu0")", R"("name": "cam0")", "sensors[2].name: duplicate sensor name 'cam0'"},
      {R"("depth_factor": 1000)", R"("depth_factor": 0)", "sensors[0].depth_factor: must be > 0"},
      {R"("fx": 60)", R"("fx": -60)", "sensors[0].camera: "},
      {R"([0, 0, 0, 2])", R"([0, 0, 0, 0])",
       "sensors[1].T_body_sensor.quaternion_xyzw: not a rotation"},
      {R"("translation": [0.1, 0, 0])", R"("translation": [0.1, 0])",
       "sensors[0].T_body_sensor.translation: expected 3 numbers, got 2"},
      {R"("samples": "imu0/imu.csv")", R"("samples": "imu0/imu.csv", "frames": "x")",
       "sensors[2]: key 'frames' is not allowed for kind 'imu'"},
      {R"("kind": "camera")", R"("kind": "lidar")", "sensors[1].kind: 'lidar' is not one of"},
      {R"("model": "equidistant")", R"("model": "omni")", "sensors[1].camera.model"},
      {R"("version": 1)", R"("version": 2)", "version: version 2 is not supported"},
      {R"("format": "exosense-sequence")", R"("format": "tum")",
       "format: expected 'exosense-sequence'"},
      {R"("rate_hz": 15,)", R"("rate_hz": 15, "rate_hz": 30,)", "duplicate key 'rate_hz'"},
      {R"("gyro_random_walk": 0.0001,)", "",
       "sensors[2].noise: missing required key 'gyro_random_walk'"},
      {R"("frames": "cam0/frames.txt")", R"("frames": "cam0/nope.txt")",
       "cam0/nope.txt: file not found"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.to);
    TempDir dir;
    WriteExosenseFolder(dir.path(), Replace(kManifest, c.from, c.to));
    const auto sequence = OpenSequence(dir.str());
    ASSERT_FALSE(sequence.ok());
    EXPECT_THAT(sequence.status().message(), HasSubstr(c.expected));
  }
}

TEST(ExosenseSequenceTest, InvalidJsonReportsTheByte) {
  TempDir dir;
  WriteExosenseFolder(dir.path(), R"({"format": "exosense-sequence", "version": 1,, })");
  const auto sequence = OpenSequence(dir.str());
  ASSERT_FALSE(sequence.ok());
  EXPECT_EQ(sequence.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(sequence.status().message(), HasSubstr("manifest.json: invalid JSON at byte 46"));

  WriteFile(dir.path() / "manifest.json", "[1, 2]");
  const auto array = OpenSequence(dir.str());
  ASSERT_FALSE(array.ok());
  EXPECT_THAT(array.status().message(), HasSubstr("expected an object, got array"));
}

TEST(ExosenseSequenceTest, FrameListErrorsNameFileAndLine) {
  TempDir dir;
  WriteExosenseFolder(dir.path());
  fs::remove(dir.path() / "cam0" / "image1.png");
  const auto missing = OpenSequence(dir.str());
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("cam0/frames.txt:3"));
  EXPECT_THAT(missing.status().message(), HasSubstr("image1.png"));

  SequenceOptions skip;
  skip.skip_missing_frames = true;
  const auto skipped = OpenSequence(dir.str(), skip);
  EXO_ASSERT_OK(skipped);
  EXPECT_EQ(skipped->Find("cam0")->frames.size(), 2u);
  ASSERT_EQ(skipped->warnings.size(), 1u);
  EXPECT_THAT(skipped->warnings[0], HasSubstr("image1.png"));

  WriteFile(dir.path() / "imu0" / "imu.csv", "10.0 1 2 3 4 5 6\n10.0 1 2 3 4 5 6\n");
  const auto repeated = OpenSequence(dir.str(), skip);
  ASSERT_FALSE(repeated.ok());
  EXPECT_THAT(repeated.status().message(), HasSubstr("imu.csv:2: timestamp"));

  const std::string frames = ReadFile(dir.path() / "rgbd_front" / "frames.txt");
  WriteFile(dir.path() / "rgbd_front" / "frames.txt", frames + "11.0 rgbd_front/color0.png\n");
  const auto short_line = OpenSequence(dir.str(), skip);
  ASSERT_FALSE(short_line.ok());
  EXPECT_THAT(short_line.status().message(), HasSubstr("rgbd_front/frames.txt:5"));
}

}  // namespace
}  // namespace exo::pipeline
