// Binary forms of the store's structured payloads: terrain grids, IMU runs, float vectors and
// information matrices. Little-endian, versioned by codec name; every decoder checks sizes and
// fails with DataLoss instead of reading out of bounds, since the bytes come from disk.
#ifndef EXO_STORAGE_INTERNAL_PAYLOAD_CODEC_H_
#define EXO_STORAGE_INTERNAL_PAYLOAD_CODEC_H_

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "core/grid_map.h"
#include "core/imu_sample.h"
#include "core/map_sink.h"
#include "core/status.h"

namespace exo::storage::internal {

// Terrain grids: float32 layers, each byte-shuffled (the 4 bytes of every float in 4 planes, so
// the sign/exponent planes of nearby heights are near-constant runs) and deflated at level 1 with
// run-length matching: 5x faster to encode than v1 (zlib level 6 on raw floats) at about the
// same size (BENCHMARKS.md "Map store"). Decoding reads both.
inline constexpr char kGridCodec[] = "grid-f32-shuffle-v2";
// Terrain grids quantised where exactness buys nothing: a layer named "elevation" or
// "height_bound" in 1 mm steps
// (error <= 0.5 mm, a tenth of the terrain target), "variance" in steps of 1/64 of its log2
// (relative error <= 0.55%), both as int16 differences along the grid's columns, byte-planed and
// deflated; any other layer, or one whose values exceed the int16 range, as in v2. A 4 m submap
// shrinks ~4x (BENCHMARKS.md "Terrain").
inline constexpr char kGridCodecQuantised[] = "grid-q16-v3";
inline constexpr char kGridCodecV1[] = "grid-f32-zlib-v1";
inline constexpr char kImuCodec[] = "imu-f64-v1";
// Largest grid side the store accepts [cells]: 4096 cells = 82 m at 2 cm.
inline constexpr int kMaxGridCells = 4096;

// All layers of `grid` with its geometry, as kGridCodec (default), kGridCodecV1 or
// kGridCodecQuantised.
enum class GridCodec { kShuffled, kV1, kQuantised };
core::Blob EncodeGrid(const core::GridMap& grid, GridCodec codec = GridCodec::kShuffled);
// Any of the codecs; the bytes name which.
StatusOr<core::GridMap> DecodeGrid(std::string_view bytes);
// Checks what EncodeGrid needs: positive finite resolution, sides 1..kMaxGridCells, finite
// origin, 1-64 layers with names of 1-64 printable characters.
Status ValidateGrid(const core::GridMap& grid);

core::Blob EncodeImu(std::span<const core::ImuSample> samples);
StatusOr<std::vector<core::ImuSample>> DecodeImu(std::string_view bytes);

std::string EncodeFloats(std::span<const float> values);
StatusOr<std::vector<float>> DecodeFloats(std::string_view bytes);

std::string EncodeInformation(const Eigen::Matrix<double, 6, 6>& information);
StatusOr<Eigen::Matrix<double, 6, 6>> DecodeInformation(std::string_view bytes);

}  // namespace exo::storage::internal

#endif  // EXO_STORAGE_INTERNAL_PAYLOAD_CODEC_H_
