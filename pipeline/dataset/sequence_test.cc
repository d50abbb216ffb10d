// Layout detection and the TUM RGB-D reader, on 7-Scenes RedKitchen (../shared/data) and on small
// broken copies of it made in temporary folders.
#include "pipeline/dataset/sequence.h"

#include <cmath>
#include <filesystem>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/status_testing.h"
#include "pipeline/dataset/internal/test_util.h"

namespace exo::pipeline {
namespace {

namespace fs = std::filesystem;
using ::exo::pipeline::testing::CopyFile;
using ::exo::pipeline::testing::ReadFile;
using ::exo::pipeline::testing::SharedDataDir;
using ::exo::pipeline::testing::TempDir;
using ::exo::pipeline::testing::WriteFile;
using ::testing::HasSubstr;

fs::path SevenScenes() { return SharedDataDir() / "7scenes-redkitchen"; }

SequenceOptions SevenScenesOptions() {
  SequenceOptions options;
  options.tum_depth_scale_m = 1.0 / 1000.0;
  return options;
}

std::string ColorName(int i) { return "rgb/frame-00000" + std::to_string(i) + ".color.jpg"; }
std::string DepthName(int i) { return "depth/frame-00000" + std::to_string(i) + ".depth.png"; }

// A 3-frame TUM folder copied from 7-Scenes: rgb.txt and depth.txt with 3 comment lines each (so
// frame i sits on line 4 + i), associations.txt only when `with_associations`.
void MakeSmallTum(const fs::path& dir, bool with_associations) {
  std::string rgb = "# color images\n# file: test copy\n# timestamp filename\n";
  std::string depth = "# depth maps\n# file: test copy\n# timestamp filename\n";
  std::string associations;
  for (int i = 0; i < 3; ++i) {
    CopyFile(SevenScenes() / ColorName(i), dir / ColorName(i));
    CopyFile(SevenScenes() / DepthName(i), dir / DepthName(i));
    const std::string t = std::to_string(i / 30.0);
    rgb += t + " " + ColorName(i) + "\n";
    depth += t + " " + DepthName(i) + "\n";
    associations += t + " " + ColorName(i) + " " + t + " " + DepthName(i) + "\n";
  }
  WriteFile(dir / "rgb.txt", rgb);
  WriteFile(dir / "depth.txt", depth);
  if (with_associations) WriteFile(dir / "associations.txt", associations);
  CopyFile(SevenScenes() / "camera-intrinsics.txt", dir / "camera-intrinsics.txt");
}

bool AnyWarningContains(const Sequence& sequence, const std::string& text) {
  for (const std::string& warning : sequence.warnings) {
    if (warning.find(text) != std::string::npos) return true;
  }
  return false;
}

TEST(SequenceTest, OpenSequenceNamesWhatItLookedFor) {
  TempDir dir;
  const auto empty = OpenSequence(dir.str());
  ASSERT_FALSE(empty.ok());
  EXPECT_EQ(empty.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(empty.status().message(), HasSubstr("manifest.json"));
  EXPECT_THAT(empty.status().message(), HasSubstr("mav0"));
  EXPECT_THAT(empty.status().message(), HasSubstr("rgb.txt"));

  const auto missing = OpenSequence((dir.path() / "no-such-folder").string());
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("no-such-folder"));
}

TEST(SequenceTest, FindByKindAndName) {
  Sequence sequence;
  sequence.streams.resize(2);
  sequence.streams[0].sensor.name = "cam0";
  sequence.streams[1].sensor.name = "imu0";
  sequence.streams[1].sensor.kind = SensorKind::kImu;
  EXPECT_EQ(sequence.FindFirst(SensorKind::kImu), &sequence.streams[1]);
  EXPECT_EQ(sequence.FindFirst(SensorKind::kRgbd), nullptr);
  EXPECT_EQ(sequence.Find("cam0"), &sequence.streams[0]);
  EXPECT_EQ(sequence.Find("cam1"), nullptr);
}

TEST(TumSequenceTest, SevenScenesOpensWithIntrinsicsAndGroundtruth) {
  EXO_REQUIRE_SHARED_DATA();
  const auto sequence = OpenSequence(SevenScenes().string(), SevenScenesOptions());
  EXO_ASSERT_OK(sequence);
  EXPECT_EQ(sequence->format, "tum");
  EXPECT_TRUE(sequence->warnings.empty()) << sequence->warnings.front();
  ASSERT_EQ(sequence->streams.size(), 1u);
  const SensorStream* rgbd = sequence->FindFirst(SensorKind::kRgbd);
  ASSERT_NE(rgbd, nullptr);
  EXPECT_EQ(rgbd->sensor.name, "rgbd");
  ASSERT_EQ(rgbd->frames.size(), 1000u);
  // camera-intrinsics.txt: fx = fy = 585, cx = 320, cy = 240; size from the depth PNG.
  EXPECT_DOUBLE_EQ(rgbd->sensor.intrinsics.fx, 585.0);
  EXPECT_DOUBLE_EQ(rgbd->sensor.intrinsics.fy, 585.0);
  EXPECT_DOUBLE_EQ(rgbd->sensor.intrinsics.cx, 320.0);
  EXPECT_EQ(rgbd->sensor.intrinsics.width, 640);
  EXPECT_EQ(rgbd->sensor.intrinsics.height, 480);
  EXPECT_DOUBLE_EQ(rgbd->sensor.depth_scale_m, 1.0 / 1000.0);
  // Synthetic timestamps: frame index / 30 s.
  EXPECT_NEAR(rgbd->frames[999].timestamp_s, 999.0 / 30.0, 1e-5);
  EXPECT_THAT(rgbd->frames[7].image_path, HasSubstr("frame-000007.color.jpg"));
  EXPECT_THAT(rgbd->frames[7].depth_path, HasSubstr("frame-000007.depth.png"));
  EXPECT_EQ(sequence->groundtruth.size(), 1000u);

  const auto frame = LoadRgbdFrame(*rgbd, 0);
  EXO_ASSERT_OK(frame);
  EXPECT_EQ(frame->color.type(), CV_8UC3);
  EXPECT_EQ(frame->depth.type(), CV_16UC1);
  EXPECT_EQ(frame->color.cols, 640);
  EXPECT_EQ(frame->color.rows, 480);
  EXPECT_EQ(frame->depth.size(), frame->color.size());
  // The first valid pixel along the centre row: a kitchen seen by a Kinect is 0.3-5 m away.
  float depth_m = NAN;
  for (int u = 320; u < 640 && std::isnan(depth_m); ++u) depth_m = frame->DepthAt(u, 240);
  ASSERT_FALSE(std::isnan(depth_m));
  EXPECT_GT(depth_m, 0.3f);
  EXPECT_LT(depth_m, 5.0f);

  EXPECT_EQ(LoadRgbdFrame(*rgbd, 1000).status().code(), StatusCode::kOutOfRange);
}

TEST(TumSequenceTest, AssociatesRgbAndDepthByNearestTimestamp) {
  EXO_REQUIRE_SHARED_DATA();
  TempDir dir;
  MakeSmallTum(dir.path(), /*with_associations=*/false);
  // Depth 10 ms after colour pairs; frame 2's depth 30 ms away does not (TUM's 0.02 s rule).
  WriteFile(dir.path() / "depth.txt", "0.010 " + DepthName(0) + "\n0.043 " + DepthName(1) +
                                          "\n0.0967 " + DepthName(2) + "\n");
  const auto sequence = OpenTumSequence(dir.str(), SevenScenesOptions());
  EXO_ASSERT_OK(sequence);
  const SensorStream& rgbd = sequence->streams.at(0);
  ASSERT_EQ(rgbd.frames.size(), 2u);
  EXPECT_THAT(rgbd.frames[1].depth_path, HasSubstr("frame-000001.depth.png"));
  EXPECT_DOUBLE_EQ(rgbd.frames[1].timestamp_s, std::stod(std::to_string(1 / 30.0)));
  EXPECT_TRUE(AnyWarningContains(*sequence, "rgb.txt:6")) << sequence->warnings.size();
  EXPECT_TRUE(AnyWarningContains(*sequence, "depth.txt:3"));
}

TEST(TumSequenceTest, MissingImageNamesIndexLineAndFile) {
  EXO_REQUIRE_SHARED_DATA();
  for (const bool with_associations : {false, true}) {
    SCOPED_TRACE(with_associations ? "associations.txt" : "rgb.txt + depth.txt");
    TempDir dir;
    MakeSmallTum(dir.path(), with_associations);
    fs::remove(dir.path() / ColorName(1));
    const auto sequence = OpenSequence(dir.str(), SevenScenesOptions());
    ASSERT_FALSE(sequence.ok());
    EXPECT_EQ(sequence.status().code(), StatusCode::kNotFound);
    EXPECT_THAT(sequence.status().message(),
                HasSubstr(with_associations ? "associations.txt:2" : "rgb.txt:5"));
    EXPECT_THAT(sequence.status().message(), HasSubstr("frame-000001.color.jpg"));

    SequenceOptions skip = SevenScenesOptions();
    skip.skip_missing_frames = true;
    const auto skipped = OpenSequence(dir.str(), skip);
    EXO_ASSERT_OK(skipped);
    EXPECT_EQ(skipped->streams.at(0).frames.size(), 2u);
    EXPECT_TRUE(AnyWarningContains(*skipped, "frame-000001.color.jpg"));
  }
}

TEST(TumSequenceTest, MalformedLinesNameFileAndLine) {
  EXO_REQUIRE_SHARED_DATA();
  struct Case {
    const char* file;
    const char* line;
    const char* expected;
  };
  for (const Case& c :
       {Case{"associations.txt", "0.1 onlyonefield", "associations.txt:2"},
        Case{"associations.txt", "abc rgb/x.jpg 0.1 depth/x.png", "associations.txt:2"},
        Case{"rgb.txt", "abc rgb/x.jpg", "rgb.txt:5"}, Case{"rgb.txt", "0.05", "rgb.txt:5"},
        Case{"depth.txt", "nan depth/x.png", "depth.txt:5"}}) {
    SCOPED_TRACE(std::string(c.file) + ": " + c.line);
    TempDir dir;
    MakeSmallTum(dir.path(), std::string(c.file) == "associations.txt");
    // Replace the second record (line 2 of associations.txt, line 5 of rgb.txt / depth.txt).
    std::string text = ReadFile(dir.path() / c.file);
    size_t start = 0;
    for (int skip = std::string(c.file) == "associations.txt" ? 1 : 4; skip > 0; --skip) {
      start = text.find('\n', start) + 1;
    }
    text.replace(start, text.find('\n', start) - start, c.line);
    WriteFile(dir.path() / c.file, text);
    const auto sequence = OpenSequence(dir.str(), SevenScenesOptions());
    ASSERT_FALSE(sequence.ok());
    EXPECT_EQ(sequence.status().code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(sequence.status().message(), HasSubstr(c.expected));
  }
}

TEST(TumSequenceTest, EightBitDepthIsRejectedOnLoad) {
  EXO_REQUIRE_SHARED_DATA();
  TempDir dir;
  MakeSmallTum(dir.path(), true);
  ASSERT_TRUE(cv::imwrite((dir.path() / DepthName(0)).string(),
                          cv::Mat(480, 640, CV_8UC3, cv::Scalar(10, 20, 30))));
  const auto sequence = OpenSequence(dir.str(), SevenScenesOptions());
  EXO_ASSERT_OK(sequence);
  const auto frame = LoadRgbdFrame(sequence->streams.at(0), 0);
  ASSERT_FALSE(frame.ok());
  EXPECT_THAT(frame.status().message(), HasSubstr("16-bit"));
  EXPECT_THAT(frame.status().message(), HasSubstr("got 8-bit 3-channel"));
  EXPECT_THAT(frame.status().message(), HasSubstr("frame-000000.depth.png"));
  EXO_EXPECT_OK(LoadRgbdFrame(sequence->streams.at(0), 1));
}

TEST(TumSequenceTest, CorruptImagesFailNamingTheFile) {
  EXO_REQUIRE_SHARED_DATA();
  TempDir dir;
  MakeSmallTum(dir.path(), true);
  const std::string jpeg = ReadFile(dir.path() / ColorName(0));
  WriteFile(dir.path() / ColorName(0), jpeg.substr(0, jpeg.size() / 2));  // Truncated.
  WriteFile(dir.path() / ColorName(1), "this is not a JPEG at all");      // Garbage.
  const std::string png = ReadFile(dir.path() / DepthName(2));
  WriteFile(dir.path() / DepthName(2), png.substr(0, png.size() / 3));  // Truncated PNG.
  const auto sequence = OpenSequence(dir.str(), SevenScenesOptions());
  EXO_ASSERT_OK(sequence);
  for (int i = 0; i < 3; ++i) {
    const auto frame = LoadRgbdFrame(sequence->streams.at(0), static_cast<size_t>(i));
    ASSERT_FALSE(frame.ok()) << "frame " << i;
    EXPECT_EQ(frame.status().code(), StatusCode::kDataLoss) << frame.status().ToString();
    EXPECT_THAT(frame.status().message(),
                HasSubstr(i < 2 ? "frame-00000" + std::to_string(i) + ".color.jpg"
                                : "frame-000002.depth.png"));
  }
}

TEST(TumSequenceTest, IntrinsicsFallbacksAndSizeCheck) {
  EXO_REQUIRE_SHARED_DATA();
  TempDir dir;
  MakeSmallTum(dir.path(), true);
  fs::remove(dir.path() / "camera-intrinsics.txt");
  const auto tum_default = OpenSequence(dir.str(), SevenScenesOptions());
  EXO_ASSERT_OK(tum_default);
  EXPECT_DOUBLE_EQ(tum_default->streams.at(0).sensor.intrinsics.fx, 525.0);
  EXPECT_DOUBLE_EQ(tum_default->streams.at(0).sensor.intrinsics.cx, 319.5);
  EXPECT_TRUE(AnyWarningContains(*tum_default, "525"));

  SequenceOptions options = SevenScenesOptions();
  options.tum_intrinsics = core::CameraIntrinsics::Pinhole(320, 240, 300, 300, 160, 120);
  const auto given = OpenSequence(dir.str(), options);
  EXO_ASSERT_OK(given);
  EXPECT_TRUE(given->warnings.empty());
  const auto frame = LoadRgbdFrame(given->streams.at(0), 0);
  ASSERT_FALSE(frame.ok());
  EXPECT_THAT(frame.status().message(), HasSubstr("intrinsics are for 320x240"));

  options.tum_intrinsics->fx = -1.0;
  const auto invalid = OpenSequence(dir.str(), options);
  ASSERT_FALSE(invalid.ok());
  EXPECT_THAT(invalid.status().message(), HasSubstr("tum_intrinsics"));
}

TEST(TumSequenceTest, OversizedIndexFileIsRefused) {
  EXO_REQUIRE_SHARED_DATA();
  TempDir dir;
  MakeSmallTum(dir.path(), true);
  SequenceOptions options = SevenScenesOptions();
  options.max_index_file_bytes = 16;
  const auto sequence = OpenSequence(dir.str(), options);
  ASSERT_FALSE(sequence.ok());
  EXPECT_EQ(sequence.status().code(), StatusCode::kResourceExhausted);
  EXPECT_THAT(sequence.status().message(), HasSubstr("associations.txt"));
}

}  // namespace
}  // namespace exo::pipeline
