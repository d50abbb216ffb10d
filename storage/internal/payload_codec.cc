#include "storage/internal/payload_codec.h"

#include <zlib.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

namespace exo::storage::internal {
namespace {

static_assert(std::endian::native == std::endian::little,
              "payload codecs write host floats as little-endian");

constexpr char kGridMagic[4] = {'E', 'X', 'G', '1'};
constexpr char kGridMagicV2[4] = {'E', 'X', 'G', '2'};
constexpr char kGridMagicV3[4] = {'E', 'X', 'G', '3'};
constexpr size_t kMaxLayers = 64;
constexpr size_t kMaxLayerName = 64;

template <typename T>
void Put(std::string* out, const T& value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof(T));
}

// Sequential reader over untrusted bytes.
class Reader {
 public:
  explicit Reader(std::string_view bytes) : bytes_(bytes) {}
  template <typename T>
  bool Get(T* value) {
    if (bytes_.size() - offset_ < sizeof(T)) return false;
    std::memcpy(value, bytes_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return true;
  }
  bool GetBytes(size_t n, std::string_view* out) {
    if (bytes_.size() - offset_ < n) return false;
    *out = bytes_.substr(offset_, n);
    offset_ += n;
    return true;
  }
  bool AtEnd() const { return offset_ == bytes_.size(); }

 private:
  std::string_view bytes_;
  size_t offset_ = 0;
};

Status Corrupt(std::string_view what, std::string_view detail) {
  return DataLossError(std::string(what) + " payload is corrupt: " + std::string(detail));
}

bool IsPrintableName(const std::string& name) {
  if (name.empty() || name.size() > kMaxLayerName) return false;
  for (unsigned char c : name) {
    if (c < 0x21 || c > 0x7e) return false;
  }
  return true;
}

}  // namespace

Status ValidateGrid(const core::GridMap& grid) {
  if (!(grid.resolution_m() > 0.0) || !std::isfinite(grid.resolution_m())) {
    return InvalidArgumentError("grid resolution must be positive and finite");
  }
  if (grid.size_x() < 1 || grid.size_y() < 1 || grid.size_x() > kMaxGridCells ||
      grid.size_y() > kMaxGridCells) {
    return InvalidArgumentError("grid must have 1 to " + std::to_string(kMaxGridCells) +
                                " cells per side, got " + std::to_string(grid.size_x()) + " x " +
                                std::to_string(grid.size_y()));
  }
  if (!grid.origin_m().allFinite()) return InvalidArgumentError("grid origin is not finite");
  const std::vector<std::string> names = grid.LayerNames();
  if (names.empty() || names.size() > kMaxLayers) {
    return InvalidArgumentError("grid must have 1 to " + std::to_string(kMaxLayers) + " layers");
  }
  for (const std::string& name : names) {
    if (!IsPrintableName(name)) {
      return InvalidArgumentError("grid layer name '" + name +
                                  "' must be 1-64 printable characters without spaces");
    }
  }
  return Status::Ok();
}

namespace {

// Byte planes of n floats: out[b * n + k] = byte b of value k (and back).
void Shuffle(const float* values, size_t n, unsigned char* out) {
  const auto* bytes = reinterpret_cast<const unsigned char*>(values);
  for (size_t k = 0; k < n; ++k) {
    for (size_t b = 0; b < 4; ++b) out[b * n + k] = bytes[4 * k + b];
  }
}

void Unshuffle(const unsigned char* planes, size_t n, float* values) {
  auto* bytes = reinterpret_cast<unsigned char*>(values);
  for (size_t k = 0; k < n; ++k) {
    for (size_t b = 0; b < 4; ++b) bytes[4 * k + b] = planes[b * n + k];
  }
}

// Deflate of `raw` in zlib format at `level` with `strategy`.
std::string Deflate(const unsigned char* raw, size_t size, int level, int strategy) {
  z_stream stream{};
  deflateInit2(&stream, level, Z_DEFLATED, 15, 8, strategy);
  std::string packed(deflateBound(&stream, static_cast<uLong>(size)), '\0');
  stream.next_in = const_cast<Bytef*>(raw);
  stream.avail_in = static_cast<uInt>(size);
  stream.next_out = reinterpret_cast<Bytef*>(packed.data());
  stream.avail_out = static_cast<uInt>(packed.size());
  deflate(&stream, Z_FINISH);  // deflateBound guarantees room for Z_STREAM_END in one call.
  packed.resize(stream.total_out);
  deflateEnd(&stream);
  return packed;
}

// v3 layer encodings.
enum LayerKind : uint8_t { kFloat = 0, kLinear = 1, kLog2 = 2 };
constexpr int16_t kUnknownQ = std::numeric_limits<int16_t>::min();  // NaN.
constexpr float kElevationStep = 0.001f;                            // [m]
constexpr float kLog2Step = 1.0f / 64.0f;

// Quantises a layer as `kind` with `step`, or returns false when a value does not fit.
bool Quantise(const core::GridMap::Layer& layer, LayerKind kind, float step,
              std::vector<int16_t>* q) {
  q->resize(static_cast<size_t>(layer.size()));
  for (Eigen::Index k = 0; k < layer.size(); ++k) {
    const float v = layer.data()[k];
    if (std::isnan(v)) {
      (*q)[k] = kUnknownQ;
      continue;
    }
    if (kind == kLog2 && !(v > 0.0f)) return false;
    const float x = std::round((kind == kLog2 ? std::log2(v) : v) / step);
    if (!(std::abs(x) <= 32767.0f)) return false;  // Also catches infinities.
    (*q)[k] = static_cast<int16_t>(x);
  }
  return true;
}

// Differences along memory order (wrapping), then low and high byte planes.
std::vector<unsigned char> DeltaPlanes(const std::vector<int16_t>& q) {
  const size_t n = q.size();
  std::vector<unsigned char> planes(2 * n);
  uint16_t prev = 0;
  for (size_t k = 0; k < n; ++k) {
    const uint16_t v = static_cast<uint16_t>(q[k]);
    const uint16_t d = static_cast<uint16_t>(v - prev);
    prev = v;
    planes[k] = static_cast<unsigned char>(d & 0xff);
    planes[n + k] = static_cast<unsigned char>(d >> 8);
  }
  return planes;
}

void Dequantise(const unsigned char* planes, size_t n, LayerKind kind, float step, float* out) {
  uint16_t prev = 0;
  for (size_t k = 0; k < n; ++k) {
    prev = static_cast<uint16_t>(prev + (planes[k] | (planes[n + k] << 8)));
    const int16_t v = static_cast<int16_t>(prev);
    if (v == kUnknownQ) {
      out[k] = std::numeric_limits<float>::quiet_NaN();
    } else {
      out[k] = kind == kLog2 ? std::exp2(v * step) : v * step;
    }
  }
}

}  // namespace

core::Blob EncodeGrid(const core::GridMap& grid, GridCodec codec) {
  const bool quantised = codec == GridCodec::kQuantised;
  const bool shuffled = codec == GridCodec::kShuffled || quantised;
  core::Blob blob;
  blob.codec = quantised ? kGridCodecQuantised : shuffled ? kGridCodec : kGridCodecV1;
  std::string& out = blob.bytes;
  out.append(quantised ? kGridMagicV3 : shuffled ? kGridMagicV2 : kGridMagic, sizeof(kGridMagic));
  Put(&out, grid.resolution_m());
  Put(&out, static_cast<int32_t>(grid.size_x()));
  Put(&out, static_cast<int32_t>(grid.size_y()));
  Put(&out, grid.origin_m().x());
  Put(&out, grid.origin_m().y());
  const std::vector<std::string> names = grid.LayerNames();
  Put(&out, static_cast<uint32_t>(names.size()));
  for (const std::string& name : names) {
    Put(&out, static_cast<uint16_t>(name.size()));
    out += name;
    const core::GridMap::Layer& layer = grid.layer(name);
    const size_t n = static_cast<size_t>(layer.size());
    std::string packed;
    if (quantised) {
      LayerKind kind = name == "elevation" || name == "height_bound" ? kLinear
                       : name == "variance"                          ? kLog2
                                                                     : kFloat;
      const float step = kind == kLinear ? kElevationStep : kLog2Step;
      std::vector<int16_t> q;
      if (kind != kFloat && !Quantise(layer, kind, step, &q)) kind = kFloat;
      Put(&out, static_cast<uint8_t>(kind));
      if (kind != kFloat) {
        Put(&out, step);
        const std::vector<unsigned char> planes = DeltaPlanes(q);
        packed = Deflate(planes.data(), planes.size(), 6, Z_DEFAULT_STRATEGY);
      }
    }
    if (!packed.empty()) {
      // Quantised above.
    } else if (shuffled) {
      std::vector<unsigned char> planes(4 * n);
      Shuffle(layer.data(), n, planes.data());
      packed = Deflate(planes.data(), planes.size(), 1, Z_RLE);
    } else {
      // Level 6 (zlib's default): NaN runs of unknown cells compress well at any level.
      packed = Deflate(reinterpret_cast<const unsigned char*>(layer.data()), 4 * n, 6,
                       Z_DEFAULT_STRATEGY);
    }
    Put(&out, static_cast<uint32_t>(packed.size()));
    out += packed;
  }
  return blob;
}

StatusOr<core::GridMap> DecodeGrid(std::string_view bytes) {
  Reader in(bytes);
  std::string_view magic;
  if (!in.GetBytes(sizeof(kGridMagic), &magic)) return Corrupt("grid", "bad magic");
  const bool quantised = magic == std::string_view(kGridMagicV3, sizeof(kGridMagicV3));
  const bool shuffled = quantised || magic == std::string_view(kGridMagicV2, sizeof(kGridMagicV2));
  if (!shuffled && magic != std::string_view(kGridMagic, sizeof(kGridMagic))) {
    return Corrupt("grid", "bad magic");
  }
  double resolution = 0.0, origin_x = 0.0, origin_y = 0.0;
  int32_t size_x = 0, size_y = 0;
  uint32_t layer_count = 0;
  if (!in.Get(&resolution) || !in.Get(&size_x) || !in.Get(&size_y) || !in.Get(&origin_x) ||
      !in.Get(&origin_y) || !in.Get(&layer_count)) {
    return Corrupt("grid", "truncated header");
  }
  if (size_x < 1 || size_y < 1 || size_x > kMaxGridCells || size_y > kMaxGridCells ||
      layer_count > kMaxLayers || !std::isfinite(origin_x) || !std::isfinite(origin_y)) {
    return Corrupt("grid", "header out of range");
  }
  StatusOr<core::GridMap> grid =
      core::GridMap::Create(resolution, size_x, size_y, Eigen::Vector2d(origin_x, origin_y));
  if (!grid.ok()) return Corrupt("grid", grid.status().message());
  const uLong raw_size = static_cast<uLong>(size_x) * static_cast<uLong>(size_y) * sizeof(float);
  for (uint32_t i = 0; i < layer_count; ++i) {
    uint16_t name_size = 0;
    std::string_view name;
    uint32_t packed_size = 0;
    std::string_view packed;
    uint8_t kind = kFloat;
    float step = 0.0f;
    if (!in.Get(&name_size) || name_size > kMaxLayerName || !in.GetBytes(name_size, &name) ||
        (quantised && !in.Get(&kind)) || (kind != kFloat && !in.Get(&step)) ||
        !in.Get(&packed_size) || !in.GetBytes(packed_size, &packed)) {
      return Corrupt("grid", "truncated layer " + std::to_string(i));
    }
    if (kind > kLog2 || (kind != kFloat && !(step > 0.0f && std::isfinite(step)))) {
      return Corrupt("grid", "layer '" + std::string(name) + "' has an unknown encoding");
    }
    core::GridMap::Layer layer(size_x, size_y);
    if (kind != kFloat) {
      const size_t n = static_cast<size_t>(size_x) * static_cast<size_t>(size_y);
      std::vector<unsigned char> planes(2 * n);
      uLongf unpacked_size = static_cast<uLongf>(planes.size());
      const int rc = uncompress(planes.data(), &unpacked_size,
                                reinterpret_cast<const Bytef*>(packed.data()), packed.size());
      if (rc != Z_OK || unpacked_size != planes.size()) {
        return Corrupt("grid", "layer '" + std::string(name) + "' does not decompress");
      }
      Dequantise(planes.data(), n, static_cast<LayerKind>(kind), step, layer.data());
      EXO_RETURN_IF_ERROR(grid->SetLayer(std::string(name), std::move(layer)));
      continue;
    }
    std::vector<unsigned char> planes(shuffled ? raw_size : 0);
    Bytef* target = shuffled ? planes.data() : reinterpret_cast<Bytef*>(layer.data());
    uLongf unpacked_size = raw_size;
    const int rc = uncompress(target, &unpacked_size, reinterpret_cast<const Bytef*>(packed.data()),
                              packed.size());
    if (rc != Z_OK || unpacked_size != raw_size) {
      return Corrupt("grid", "layer '" + std::string(name) + "' does not decompress");
    }
    if (shuffled) Unshuffle(planes.data(), raw_size / sizeof(float), layer.data());
    EXO_RETURN_IF_ERROR(grid->SetLayer(std::string(name), std::move(layer)));
  }
  if (!in.AtEnd()) return Corrupt("grid", "trailing bytes");
  return grid;
}

core::Blob EncodeImu(std::span<const core::ImuSample> samples) {
  core::Blob blob;
  blob.codec = kImuCodec;
  Put(&blob.bytes, static_cast<uint32_t>(samples.size()));
  for (const core::ImuSample& s : samples) {
    Put(&blob.bytes, s.timestamp_s);
    for (int k = 0; k < 3; ++k) Put(&blob.bytes, s.gyro_rad_s[k]);
    for (int k = 0; k < 3; ++k) Put(&blob.bytes, s.accel_m_s2[k]);
  }
  return blob;
}

StatusOr<std::vector<core::ImuSample>> DecodeImu(std::string_view bytes) {
  Reader in(bytes);
  uint32_t count = 0;
  if (!in.Get(&count) || bytes.size() != sizeof(uint32_t) + size_t{count} * 7 * sizeof(double)) {
    return Corrupt("IMU", "size does not match the sample count");
  }
  std::vector<core::ImuSample> samples(count);
  for (core::ImuSample& s : samples) {
    in.Get(&s.timestamp_s);
    for (int k = 0; k < 3; ++k) in.Get(&s.gyro_rad_s[k]);
    for (int k = 0; k < 3; ++k) in.Get(&s.accel_m_s2[k]);
  }
  return samples;
}

std::string EncodeFloats(std::span<const float> values) {
  return std::string(reinterpret_cast<const char*>(values.data()), values.size_bytes());
}

StatusOr<std::vector<float>> DecodeFloats(std::string_view bytes) {
  if (bytes.size() % sizeof(float) != 0) return Corrupt("float vector", "odd size");
  std::vector<float> values(bytes.size() / sizeof(float));
  std::memcpy(values.data(), bytes.data(), bytes.size());
  return values;
}

std::string EncodeInformation(const Eigen::Matrix<double, 6, 6>& information) {
  std::string out;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) Put(&out, information(r, c));
  }
  return out;
}

StatusOr<Eigen::Matrix<double, 6, 6>> DecodeInformation(std::string_view bytes) {
  if (bytes.size() != 36 * sizeof(double)) return Corrupt("information matrix", "wrong size");
  Reader in(bytes);
  Eigen::Matrix<double, 6, 6> information;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) in.Get(&information(r, c));
  }
  return information;
}

}  // namespace exo::storage::internal
