#include "storage/internal/payload_codec.h"

#include <cstring>
#include <random>

#include <cmath>

#include <gtest/gtest.h>

#include "core/status_testing.h"

namespace exo::storage::internal {
namespace {

core::GridMap SampleGrid() {
  core::GridMap grid(0.02, 30, 20, Eigen::Vector2d(1.0, -2.0));
  grid.AddLayer("elevation");
  grid.AddLayer("variance", 0.01f);
  for (int i = 0; i < 30; ++i) {
    for (int j = 0; j < 10; ++j) grid.layer("elevation")(i, j) = 0.01f * i - 0.02f * j;
  }
  return grid;
}

TEST(PayloadCodecTest, GridRoundTripsExactlyIncludingUnknownCells) {
  const core::GridMap grid = SampleGrid();
  EXO_ASSERT_OK(ValidateGrid(grid));
  const core::Blob blob = EncodeGrid(grid);
  EXPECT_EQ(blob.codec, kGridCodec);
  // Mostly-unknown layers compress: 2 x 600 floats = 4800 bytes raw.
  EXPECT_LT(blob.bytes.size(), 4800u);
  auto decoded = DecodeGrid(blob.bytes);
  EXO_ASSERT_OK(decoded);
  EXPECT_EQ(decoded->LayerNames(), grid.LayerNames());
  EXPECT_EQ(decoded->origin_m(), grid.origin_m());
  EXPECT_DOUBLE_EQ(decoded->resolution_m(), 0.02);
  for (const std::string& name : grid.LayerNames()) {
    const auto& a = grid.layer(name);
    const auto& b = decoded->layer(name);
    for (int k = 0; k < a.size(); ++k) {
      if (std::isnan(a.data()[k])) {
        EXPECT_TRUE(std::isnan(b.data()[k]));
      } else {
        EXPECT_EQ(a.data()[k], b.data()[k]);
      }
    }
  }
}

// Stores written before v2 hold grid-f32-zlib-v1 blobs: they still decode, to the same grid.
TEST(PayloadCodecTest, V1GridsStillDecode) {
  core::GridMap grid = SampleGrid();
  for (int i = 0; i < 30; ++i) grid.layer("variance")(i, 15) = 1e-4f * static_cast<float>(i);
  const core::Blob v1 = EncodeGrid(grid, GridCodec::kV1);
  EXPECT_EQ(v1.codec, kGridCodecV1);
  const core::Blob v2 = EncodeGrid(grid);
  EXPECT_NE(v1.bytes, v2.bytes);
  auto a = DecodeGrid(v1.bytes);
  auto b = DecodeGrid(v2.bytes);
  ASSERT_TRUE(a.ok() && b.ok());
  for (const std::string& name : grid.LayerNames()) {
    EXPECT_EQ(std::memcmp(a->layer(name).data(), b->layer(name).data(),
                          sizeof(float) * a->layer(name).size()),
              0)
        << name;
  }
}

// Bytes from disk may be anything: every truncation and random damage decodes or fails cleanly.
TEST(PayloadCodecTest, QuantisedGridsKeepHeightsToHalfAMillimetre) {
  core::GridMap grid(0.02, 40, 30, Eigen::Vector2d(-0.4, -0.3));
  grid.AddLayer("elevation");
  grid.AddLayer("variance");
  grid.AddLayer("count", 3.0f);
  grid.AddLayer("height_bound");
  for (int i = 0; i < 40; ++i) {
    for (int j = 0; j < 30; ++j) {
      if ((i + j) % 7 == 0) {  // Unknown cells stay unknown; some have a free-space bound.
        if (i % 2) grid.layer("height_bound")(i, j) = 0.01f * i - 0.3f;
        continue;
      }
      grid.layer("elevation")(i, j) = 0.16f * (i > 20) + 0.0003f * j - 0.5f;
      grid.layer("variance")(i, j) = 1e-6f * (1 + i);
    }
  }
  const core::Blob blob = EncodeGrid(grid, GridCodec::kQuantised);
  EXPECT_EQ(blob.codec, kGridCodecQuantised);
  EXPECT_LT(blob.bytes.size(), EncodeGrid(grid).bytes.size());
  auto decoded = DecodeGrid(blob.bytes);
  EXO_ASSERT_OK(decoded);
  for (int i = 0; i < 40; ++i) {
    for (int j = 0; j < 30; ++j) {
      const float h = grid.layer("elevation")(i, j);
      const float d = decoded->layer("elevation")(i, j);
      const float bound = grid.layer("height_bound")(i, j);
      if (std::isnan(bound)) {
        EXPECT_TRUE(std::isnan(decoded->layer("height_bound")(i, j)));
      } else {
        EXPECT_NEAR(decoded->layer("height_bound")(i, j), bound, 0.0005f + 1e-6f);  // 1 mm steps.
      }
      if (std::isnan(h)) {
        EXPECT_TRUE(std::isnan(d) && std::isnan(decoded->layer("variance")(i, j)));
        continue;
      }
      EXPECT_NEAR(d, h, 0.0005f + 1e-6f);
      const float v = grid.layer("variance")(i, j);
      EXPECT_NEAR(decoded->layer("variance")(i, j), v, 0.0055f * v);
    }
  }
  EXPECT_EQ(decoded->layer("count"), grid.layer("count"));  // Other layers: exact.
  // Heights beyond the int16 range of 1 mm steps (+-32.7 m) fall back to exact floats.
  grid.layer("elevation")(1, 1) = 100.0f;
  auto far = DecodeGrid(EncodeGrid(grid, GridCodec::kQuantised).bytes);
  EXO_ASSERT_OK(far);
  const auto& a = far->layer("elevation").array();
  const auto& b = grid.layer("elevation").array();
  EXPECT_TRUE((a == b || (a.isNaN() && b.isNaN())).all());
  // Damaged bytes: DataLoss, never a crash.
  for (size_t n = 0; n < blob.bytes.size(); n += 17) {
    EXPECT_EQ(DecodeGrid(std::string_view(blob.bytes).substr(0, n)).status().code(),
              StatusCode::kDataLoss);
  }
}

TEST(PayloadCodecTest, DamagedGridsFailWithDataLossNeverCrash) {
  const std::string bytes = EncodeGrid(SampleGrid()).bytes;
  for (size_t n = 0; n < bytes.size(); ++n) {
    EXPECT_EQ(DecodeGrid(std::string_view(bytes).substr(0, n)).status().code(),
              StatusCode::kDataLoss)
        << n;
  }
  std::mt19937 rng(7);
  for (int trial = 0; trial < 300; ++trial) {
    std::string damaged = bytes;
    damaged[rng() % damaged.size()] ^= static_cast<char>(1 + rng() % 255);
    StatusOr<core::GridMap> decoded = DecodeGrid(damaged);
    if (!decoded.ok()) {
      EXPECT_EQ(decoded.status().code(), StatusCode::kDataLoss);
    }
  }
  EXPECT_EQ(DecodeGrid(bytes + "x").status().code(), StatusCode::kDataLoss);
}

TEST(PayloadCodecTest, ValidateGridNamesTheProblem) {
  core::GridMap no_layers(0.02, 4, 4, Eigen::Vector2d::Zero());
  EXPECT_NE(ValidateGrid(no_layers).message().find("layers"), std::string::npos);
  core::GridMap bad_name = no_layers;
  bad_name.AddLayer("with space");
  EXPECT_NE(ValidateGrid(bad_name).message().find("with space"), std::string::npos);
}

TEST(PayloadCodecTest, ImuFloatsAndInformationRoundTripAndCheckSizes) {
  std::vector<core::ImuSample> samples = {{1.0, {0.1, 0.2, 0.3}, {1, 2, 9.81}},
                                          {1.005, {0, 0, 0}, {0, 0, 0}}};
  auto imu = DecodeImu(EncodeImu(samples).bytes);
  EXO_ASSERT_OK(imu);
  ASSERT_EQ(imu->size(), 2u);
  EXPECT_EQ((*imu)[0].gyro_rad_s, samples[0].gyro_rad_s);
  EXPECT_EQ((*imu)[1].timestamp_s, 1.005);
  const std::string imu_bytes = EncodeImu(samples).bytes;
  EXPECT_EQ(DecodeImu(imu_bytes.substr(0, imu_bytes.size() - 1)).status().code(),
            StatusCode::kDataLoss);

  const std::vector<float> floats = {1.5f, -2.0f};
  EXPECT_EQ(*DecodeFloats(EncodeFloats(floats)), floats);
  EXPECT_EQ(DecodeFloats("abc").status().code(), StatusCode::kDataLoss);

  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Random();
  EXPECT_EQ(*DecodeInformation(EncodeInformation(information)), information);
  EXPECT_EQ(DecodeInformation("short").status().code(), StatusCode::kDataLoss);
}

}  // namespace
}  // namespace exo::storage::internal
