// The EuRoC MAV reader, on the V1_01_easy micro copy (../shared/data) and on small broken copies
// of it made in temporary folders.
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "core/status_testing.h"
#include "pipeline/dataset/internal/test_util.h"
#include "pipeline/dataset/sequence.h"

namespace exo::pipeline {
namespace {

namespace fs = std::filesystem;
using ::exo::pipeline::testing::CopyFile;
using ::exo::pipeline::testing::ReadFile;
using ::exo::pipeline::testing::SharedDataDir;
using ::exo::pipeline::testing::TempDir;
using ::exo::pipeline::testing::WriteFile;
using ::testing::HasSubstr;

fs::path Euroc() { return SharedDataDir() / "euroc-v101-micro"; }

// The first `count` lines of a file (a header line counts).
std::string Head(const fs::path& path, int count) {
  const std::string text = ReadFile(path);
  size_t end = 0;
  for (int i = 0; i < count && end != std::string::npos; ++i) {
    end = text.find('\n', end);
    if (end != std::string::npos) ++end;
  }
  return text.substr(0, end);
}

// mav0/ with the first 3 stereo pairs and the first 40 IMU samples; cam1/data.csv additionally
// lists its 4 image-less timestamps, as the published sequence does.
void MakeSmallEuroc(const fs::path& dir) {
  const fs::path from = Euroc() / "mav0";
  const fs::path to = dir / "mav0";
  for (const char* cam : {"cam0", "cam1"}) {
    CopyFile(from / cam / "sensor.yaml", to / cam / "sensor.yaml");
    const std::string csv = Head(from / cam / "data.csv", 4);
    std::string listed = csv;
    if (std::string(cam) == "cam1") {
      const std::string all = ReadFile(from / cam / "data.csv");
      listed += all.substr(all.find("1403715278012143104"));
    }
    WriteFile(to / cam / "data.csv", listed);
    for (size_t pos = csv.find('\n') + 1; pos < csv.size(); pos = csv.find('\n', pos) + 1) {
      const std::string line = csv.substr(pos, csv.find('\n', pos) - pos);
      const std::string file = line.substr(line.find(',') + 1);
      CopyFile(from / cam / "data" / file, to / cam / "data" / file);
    }
  }
  CopyFile(from / "imu0" / "sensor.yaml", to / "imu0" / "sensor.yaml");
  WriteFile(to / "imu0" / "data.csv", Head(from / "imu0" / "data.csv", 41));
}

TEST(EurocSequenceTest, MicroDatasetOpens) {
  EXO_REQUIRE_SHARED_DATA();
  const auto sequence = OpenSequence(Euroc().string());
  EXO_ASSERT_OK(sequence);
  EXPECT_EQ(sequence->format, "euroc");
  const SensorStream* cam0 = sequence->Find("cam0");
  const SensorStream* cam1 = sequence->Find("cam1");
  const SensorStream* imu0 = sequence->Find("imu0");
  ASSERT_NE(cam0, nullptr);
  ASSERT_NE(cam1, nullptr);
  ASSERT_NE(imu0, nullptr);
  EXPECT_EQ(sequence->FindFirst(SensorKind::kImu), imu0);

  ASSERT_EQ(cam0->frames.size(), 95u);
  ASSERT_EQ(cam1->frames.size(), 95u);
  for (size_t i = 0; i < cam0->frames.size(); ++i) {
    ASSERT_EQ(cam0->frames[i].timestamp_s, cam1->frames[i].timestamp_s) << i;
  }
  EXPECT_NEAR(cam0->frames[0].timestamp_s, 1403715273.262142976, 1e-6);
  // The 4 image-less cam1 entries are warnings naming cam1/data.csv (lines 97-100).
  EXPECT_EQ(sequence->warnings.size(), 4u);
  for (const std::string& warning : sequence->warnings) {
    EXPECT_THAT(warning, HasSubstr("cam1/data.csv:"));
  }
  EXPECT_THAT(sequence->warnings.front(), HasSubstr("data.csv:97"));

  const SensorInfo& c0 = cam0->sensor;
  EXPECT_EQ(c0.kind, SensorKind::kCamera);
  EXPECT_DOUBLE_EQ(c0.intrinsics.fx, 458.654);
  EXPECT_DOUBLE_EQ(c0.intrinsics.cy, 248.375);
  EXPECT_EQ(c0.intrinsics.width, 752);
  EXPECT_EQ(c0.intrinsics.height, 480);
  EXPECT_EQ(c0.intrinsics.model, core::CameraModelType::kPinholeRadTan);
  ASSERT_EQ(c0.intrinsics.distortion.size(), 4u);
  EXPECT_DOUBLE_EQ(c0.intrinsics.distortion[0], -0.28340811);
  EXPECT_DOUBLE_EQ(c0.rate_hz, 20.0);
  const Eigen::Vector3d t_cam0(-0.0216401454975, -0.064676986768, 0.00981073058949);
  EXPECT_LT((c0.T_body_sensor.translation() - t_cam0).norm(), 1e-12);
  // T_BS's rotation: the camera's z axis (third column) is close to body x.
  EXPECT_NEAR(c0.T_body_sensor.RotationMatrix()(0, 1), -0.999880929698, 1e-6);
  EXPECT_DOUBLE_EQ(cam1->sensor.intrinsics.fx, 457.587);

  ASSERT_EQ(imu0->imu.size(), 29120u);
  EXPECT_DOUBLE_EQ(imu0->sensor.rate_hz, 200.0);
  const double span_s = imu0->imu.back().timestamp_s - imu0->imu.front().timestamp_s;
  EXPECT_NEAR((imu0->imu.size() - 1) / span_s, 200.0, 1.0);
  EXPECT_DOUBLE_EQ(imu0->imu[0].accel_m_s2.x(), 9.0874956666666655);
  EXPECT_DOUBLE_EQ(imu0->imu[0].gyro_rad_s.z(), 0.07749261878854824);
  EXPECT_DOUBLE_EQ(imu0->sensor.imu_noise.gyro_noise_density, 1.6968e-04);
  EXPECT_DOUBLE_EQ(imu0->sensor.imu_noise.accel_random_walk, 3.0e-3);
  EXPECT_TRUE(imu0->sensor.T_body_sensor.IsApprox(core::SE3::Identity()));

  EXPECT_EQ(sequence->groundtruth.size(), 95u);

  const auto image = LoadGreyImage(*cam0, 0);
  EXO_ASSERT_OK(image);
  EXPECT_EQ(image->type(), CV_8UC1);
  EXPECT_EQ(image->cols, 752);
  EXPECT_EQ(image->rows, 480);
  EXPECT_FALSE(LoadRgbdFrame(*cam0, 0).ok());
  EXPECT_FALSE(LoadGreyImage(*imu0, 0).ok());
}

TEST(EurocSequenceTest, SmallCopyOpensWithCam1Warnings) {
  EXO_REQUIRE_SHARED_DATA();
  TempDir dir;
  MakeSmallEuroc(dir.path());
  const auto sequence = OpenEurocSequence(dir.str());
  EXO_ASSERT_OK(sequence);
  EXPECT_EQ(sequence->Find("cam0")->frames.size(), 3u);
  EXPECT_EQ(sequence->Find("cam1")->frames.size(), 3u);
  EXPECT_EQ(sequence->Find("imu0")->imu.size(), 40u);
  EXPECT_EQ(sequence->warnings.size(), 4u);
  EXPECT_TRUE(sequence->groundtruth.empty());
}

TEST(EurocSequenceTest, CorruptImuLineNamesDataCsvLine) {
  EXO_REQUIRE_SHARED_DATA();
  for (const std::string bad :
       {"1403715273307142912,0.1,abc,0.1,9.0,0.1,-3.6", "1403715273307142912,0.1,0.2,0.3",
        "14037x5273307142912,1,2,3,4,5,6", "1403715273262142976,1,2,3,4,5,6"}) {
    SCOPED_TRACE(bad);
    TempDir dir;
    MakeSmallEuroc(dir.path());
    std::string text = ReadFile(dir.path() / "mav0/imu0/data.csv");
    size_t start = 0;
    for (int i = 0; i < 9; ++i) start = text.find('\n', start) + 1;  // Line 10.
    text.replace(start, text.find('\n', start) - start, bad);
    WriteFile(dir.path() / "mav0/imu0/data.csv", text);
    const auto sequence = OpenSequence(dir.str());
    ASSERT_FALSE(sequence.ok());
    EXPECT_EQ(sequence.status().code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(sequence.status().message(), HasSubstr("imu0/data.csv:10"));
  }
}

TEST(EurocSequenceTest, MissingCam0ImageIsAnErrorUnlessSkipped) {
  EXO_REQUIRE_SHARED_DATA();
  TempDir dir;
  MakeSmallEuroc(dir.path());
  fs::remove(dir.path() / "mav0/cam0/data/1403715273312143104.png");
  const auto sequence = OpenSequence(dir.str());
  ASSERT_FALSE(sequence.ok());
  EXPECT_EQ(sequence.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(sequence.status().message(), HasSubstr("cam0/data.csv:3"));
  EXPECT_THAT(sequence.status().message(), HasSubstr("1403715273312143104.png"));

  SequenceOptions skip;
  skip.skip_missing_frames = true;
  const auto skipped = OpenSequence(dir.str(), skip);
  EXO_ASSERT_OK(skipped);
  EXPECT_EQ(skipped->Find("cam0")->frames.size(), 2u);
  // cam1's image of that timestamp has no cam0 partner now: a warning, and cam1 stays paired.
  EXPECT_EQ(skipped->Find("cam1")->frames.size(), 2u);
  int naming_cam0 = 0;
  for (const std::string& warning : skipped->warnings) {
    if (warning.find("cam0/data.csv:3") != std::string::npos) ++naming_cam0;
  }
  EXPECT_EQ(naming_cam0, 1);
  EXPECT_EQ(skipped->warnings.size(), 1u + 1u + 4u);
}

TEST(EurocSequenceTest, BrokenSensorYamlFailsNamingIt) {
  EXO_REQUIRE_SHARED_DATA();
  struct Case {
    const char* replace;
    const char* with;
    const char* expected;
  };
  for (const Case& c : {Case{"intrinsics: [458.654, 457.296, 367.215, 248.375]",
                             "intrinsics: [458.654, 457.296]", "intrinsics: expected 4 numbers"},
                        Case{"camera_model: pinhole", "camera_model: omni", "'omni'"},
                        Case{"T_BS:", "T_XX:", "missing key 'T_BS'"},
                        Case{"rate_hz: 20", "rate_hz: [20", "sensor.yaml"}}) {
    SCOPED_TRACE(c.with);
    TempDir dir;
    MakeSmallEuroc(dir.path());
    const fs::path yaml = dir.path() / "mav0/cam0/sensor.yaml";
    std::string text = ReadFile(yaml);
    ASSERT_NE(text.find(c.replace), std::string::npos);
    text.replace(text.find(c.replace), std::string(c.replace).size(), c.with);
    WriteFile(yaml, text);
    const auto sequence = OpenSequence(dir.str());
    ASSERT_FALSE(sequence.ok());
    EXPECT_THAT(sequence.status().message(), HasSubstr("cam0/sensor.yaml"));
    EXPECT_THAT(sequence.status().message(), HasSubstr(c.expected));
  }
}

}  // namespace
}  // namespace exo::pipeline
