#include "pipeline/keyframe_encoder.h"

#include <cmath>
#include <cstring>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "core/status_testing.h"
#include "pipeline/dataset/sequence.h"

namespace exo::pipeline {
namespace {

constexpr double kScale = 0.001;  // 1 mm depth units.

double Sigma(const DepthNoise& noise, double z) {
  return noise.sigma_a_m + noise.sigma_b_per_m * z * z;
}

// A slanted plane from 1 to 4 m across the rows (0.4-1.4% of the depth per row) with the noise
// model's noise, 3% invalid pixels, and the exact depth beside it.
struct NoisyDepth {
  cv::Mat units;  // CV_16UC1, noisy, 0 = invalid.
  cv::Mat exact;  // CV_64FC1 [m].
};

NoisyDepth MakeRamp(const DepthNoise& noise, int width = 320, int height = 240) {
  std::mt19937 rng(7);
  std::normal_distribution<double> gauss;
  std::uniform_real_distribution<double> uniform;
  NoisyDepth d{cv::Mat(height, width, CV_16UC1), cv::Mat(height, width, CV_64FC1)};
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const double z = 1.0 + 3.0 * v / (height - 1);
      d.exact.at<double>(v, u) = z;
      const double noisy = z + Sigma(noise, z) * gauss(rng);
      d.units.at<uint16_t>(v, u) =
          uniform(rng) < 0.03 ? 0 : static_cast<uint16_t>(std::lround(noisy / kScale));
    }
  }
  return d;
}

TEST(KeyframeEncoderTest, StoredDepthIsHalfSizeAndCloserToTheTruthThanOnePixel) {
  const DepthNoise noise;  // Kinect-like: 1.2 mm + 1.9 mm z^2.
  const NoisyDepth d = MakeRamp(noise);
  const ImageEncoderOptions options;  // Half resolution, step sigma / 2.
  auto encoded = EncodeKeyframeDepth(d.units, kScale, noise, options);
  EXO_ASSERT_OK(encoded);
  EXPECT_EQ(encoded->codec, "depth-vst16");
  EXPECT_EQ(encoded->width, 160);
  EXPECT_EQ(encoded->height, 120);
  auto decoded = DecodeImage(*encoded);
  EXO_ASSERT_OK(decoded);
  ASSERT_EQ(decoded->type(), CV_16UC1);
  ASSERT_EQ(decoded->cols, 160);
  // Error against the exact depth at the block centre, in units of sigma(z): one noisy pixel has
  // rms 1; the mean of a block's (about) 4 pixels 0.5; quantisation adds (sigma / 6.9)^2.
  double sum_sq = 0.0;
  int valid = 0, invalid = 0;
  for (int v = 0; v < decoded->rows; ++v) {
    for (int u = 0; u < decoded->cols; ++u) {
      const uint16_t x = decoded->at<uint16_t>(v, u);
      if (x == 0) {
        ++invalid;
        continue;
      }
      const double z =
          0.5 * (d.exact.at<double>(2 * v, 2 * u) + d.exact.at<double>(2 * v + 1, 2 * u));
      const double e = (x * kScale - z) / Sigma(noise, z);
      sum_sq += e * e;
      ++valid;
    }
  }
  // A block is invalid only when all 4 pixels are: 0.03^4 of 19200 blocks, so none.
  EXPECT_EQ(invalid, 0);
  const double rms = std::sqrt(sum_sq / valid);
  // Measured 0.54: sqrt(0.25 + 1/48) = 0.52 for blocks of 4 pixels, 11% of blocks have 3.
  EXPECT_GT(rms, 0.45);  // Not better than the mean of 4 can be.
  EXPECT_LT(rms, 0.60);
}

TEST(KeyframeEncoderTest, QuantisationErrorIsBoundedByHalfAStep) {
  const DepthNoise noise;
  const NoisyDepth d = MakeRamp(noise);
  ImageEncoderOptions options;
  options.depth_downsample = 1;
  for (const double step : {0.5, 1.0, 2.0}) {
    options.depth_step_sigmas = step;
    auto encoded = EncodeKeyframeDepth(d.units, kScale, noise, options);
    EXO_ASSERT_OK(encoded);
    auto decoded = DecodeImage(*encoded);
    EXO_ASSERT_OK(decoded);
    for (int v = 0; v < d.units.rows; v += 7) {
      for (int u = 0; u < d.units.cols; u += 5) {
        const uint16_t in = d.units.at<uint16_t>(v, u), out = decoded->at<uint16_t>(v, u);
        if (in == 0) {
          ASSERT_EQ(out, 0);
          continue;
        }
        const double z = in * kScale;
        // Half a step of sigma at z (the step varies across it; 10% slack) plus 1 unit rounding.
        ASSERT_LE(std::abs(out - in) * kScale, 0.55 * step * Sigma(noise, z) + kScale)
            << "step " << step << " at z " << z;
      }
    }
  }
}

TEST(KeyframeEncoderTest, BlocksAcrossADepthEdgeKeepTheNearSurface) {
  const DepthNoise noise;
  cv::Mat depth(4, 4, CV_16UC1, cv::Scalar(3000));  // 3 m behind ...
  depth.at<uint16_t>(0, 0) = 1000;                  // ... one pixel of a 1 m edge,
  depth.at<uint16_t>(2, 2) = 0;                     // one invalid pixel,
  depth.at<uint16_t>(2, 3) = 3010;                  // and noise within the limit.
  ImageEncoderOptions options;
  options.depth_step_sigmas = 0.0;  // Lossless: see the averaging alone.
  auto encoded = EncodeKeyframeDepth(depth, kScale, noise, options);
  EXO_ASSERT_OK(encoded);
  EXPECT_EQ(encoded->codec, "png16");
  auto decoded = DecodeImage(*encoded);
  EXO_ASSERT_OK(decoded);
  EXPECT_EQ(decoded->at<uint16_t>(0, 0), 1000);  // Not (1000 + 3 * 3000) / 4.
  EXPECT_EQ(decoded->at<uint16_t>(0, 1), 3000);
  EXPECT_EQ(decoded->at<uint16_t>(1, 1), 3003);  // (3000 + 3010 + 3000) / 3, rounded.
}

// Against lossless 16-bit PNG of the same half-resolution depth: the measured ratio on this ramp
// is 0.57 (the flat-small sequence: 0.50, BENCHMARKS.md "Map store"); 0.65 leaves room for zlib.
TEST(KeyframeEncoderTest, VstIsSmallerThanLosslessPng) {
  const DepthNoise noise;
  const NoisyDepth d = MakeRamp(noise, 640, 480);
  ImageEncoderOptions lossless;
  lossless.depth_step_sigmas = 0.0;
  auto png = EncodeKeyframeDepth(d.units, kScale, noise, lossless);
  auto vst = EncodeKeyframeDepth(d.units, kScale, noise, ImageEncoderOptions{});
  ASSERT_TRUE(png.ok() && vst.ok());
  EXPECT_EQ(png->width, vst->width);
  EXPECT_LT(static_cast<double>(vst->bytes.size()), 0.65 * static_cast<double>(png->bytes.size()))
      << vst->bytes.size() << " vs " << png->bytes.size();
}

TEST(KeyframeEncoderTest, NoiseModelsThatCannotBeIndexedFallBackToLossless) {
  DepthNoise tiny;
  tiny.sigma_a_m = 0.0;
  tiny.sigma_b_per_m = 1e-9;  // Would need far more than 65535 indices.
  const cv::Mat depth(8, 8, CV_16UC1, cv::Scalar(1234));
  auto encoded = EncodeKeyframeDepth(depth, kScale, tiny, ImageEncoderOptions{});
  EXO_ASSERT_OK(encoded);
  EXPECT_EQ(encoded->codec, "png16");
  auto decoded = DecodeImage(*encoded);
  EXO_ASSERT_OK(decoded);
  EXPECT_EQ(decoded->at<uint16_t>(3, 3), 1234);
}

TEST(KeyframeEncoderTest, BadInputAndCorruptBytesGiveClearErrors) {
  const DepthNoise noise;
  ImageEncoderOptions options;
  options.depth_downsample = 3;
  EXPECT_EQ(EncodeKeyframeDepth(cv::Mat(4, 4, CV_16UC1, cv::Scalar(1)), kScale, noise, options)
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      EncodeKeyframeDepth(cv::Mat(4, 4, CV_8UC1, cv::Scalar(1)), kScale, noise, {}).status().code(),
      StatusCode::kInvalidArgument);
  EXPECT_EQ(
      EncodeKeyframeDepth(cv::Mat(4, 4, CV_16UC1, cv::Scalar(1)), 0.0, noise, {}).status().code(),
      StatusCode::kInvalidArgument);

  auto good = EncodeKeyframeDepth(MakeRamp(noise).units, kScale, noise, {});
  EXO_ASSERT_OK(good);
  core::EncodedImage truncated = *good;
  truncated.bytes.resize(30);
  EXPECT_EQ(DecodeImage(truncated).status().code(), StatusCode::kDataLoss);
  core::EncodedImage bad_header = *good;
  bad_header.bytes[0] = 'X';  // Not the magic.
  EXPECT_EQ(DecodeImage(bad_header).status().code(), StatusCode::kDataLoss);
  core::EncodedImage bad_step = *good;
  const double negative = -1.0;
  std::memcpy(bad_step.bytes.data() + 24, &negative, sizeof(negative));
  EXPECT_EQ(DecodeImage(bad_step).status().code(), StatusCode::kDataLoss);
  core::EncodedImage bad_png = *good;
  bad_png.bytes.resize(bad_png.bytes.size() / 2);
  EXPECT_EQ(DecodeImage(bad_png).status().code(), StatusCode::kDataLoss);
  core::EncodedImage unknown = *good;
  unknown.codec = "webp";
  EXPECT_EQ(DecodeImage(unknown).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace exo::pipeline
