#include "bench/store_payloads.h"

#include <stdlib.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <random>

#include "pipeline/dataset/sequence.h"
#include "pipeline/keyframe_encoder.h"

namespace exo::bench {
namespace {

const std::string kRedKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";

constexpr size_t kStampBytes = sizeof(int64_t);
constexpr size_t kOrbKeypoints = 1000;
constexpr size_t kOrbBytesPerKeypoint = 32 + 12 + 12;  // Descriptor, 2D keypoint, 3D point.
constexpr size_t kBowBytes = 4096;                     // ~500 (word id, weight) pairs.
constexpr size_t kEmbeddingSize = 512;
constexpr int kSubmapCells = 200;  // 4 x 4 m at 2 cm.

std::string RandomBytes(size_t n, std::mt19937_64* rng) {
  std::string bytes(n, '\0');
  for (size_t i = 0; i < n; i += sizeof(uint64_t)) {
    const uint64_t v = (*rng)();
    std::memcpy(bytes.data() + i, &v, std::min(sizeof(v), n - i));
  }
  return bytes;
}

// Reserves the last kStampBytes of a payload for the per-keyframe stamp.
void AppendStampSlot(std::string* bytes) { bytes->append(kStampBytes, '\0'); }

void WriteStamp(std::string* bytes, int64_t stamp) {
  std::memcpy(bytes->data() + bytes->size() - kStampBytes, &stamp, kStampBytes);
}

}  // namespace

const core::RgbdFrame& RedKitchenFrame() {
  static const core::RgbdFrame frame = [] {
    pipeline::SequenceOptions options;
    options.tum_depth_scale_m = 1e-3;
    auto sequence = pipeline::OpenSequence(kRedKitchen, options);
    if (!sequence.ok()) return core::RgbdFrame{};
    auto loaded = pipeline::LoadRgbdFrame(*sequence->FindFirst(pipeline::SensorKind::kRgbd), 0);
    return loaded.ok() ? *loaded : core::RgbdFrame{};
  }();
  return frame;
}

core::SE3 WalkPose(int32_t seq) {
  // Perimeter of a 10 x 8 m rectangle, walked anticlockwise at 0.3 m per keyframe.
  constexpr double kLengthX = 10.0, kLengthY = 8.0, kStep = 0.3;
  const double s = std::fmod(seq * kStep, 2.0 * (kLengthX + kLengthY));
  Eigen::Vector3d p(0.0, 0.0, 0.55);
  double yaw = 0.0;
  if (s < kLengthX) {
    p.x() = s;
  } else if (s < kLengthX + kLengthY) {
    p << kLengthX, s - kLengthX, 0.55;
    yaw = M_PI / 2;
  } else if (s < 2 * kLengthX + kLengthY) {
    p << kLengthX - (s - kLengthX - kLengthY), kLengthY, 0.55;
    yaw = M_PI;
  } else {
    p << 0.0, kLengthY - (s - 2 * kLengthX - kLengthY), 0.55;
    yaw = -M_PI / 2;
  }
  // Thigh pitch of the gait (~20 degrees peak) on top of the heading.
  const double pitch = 0.35 * std::sin(seq * 1.7);
  const Eigen::Quaterniond q = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY());
  return core::SE3(q, p);
}

core::GridMap MakeTerrain(int size_x, int size_y, bool traversability, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.004f);
  core::GridMap grid(0.02, size_x, size_y, Eigen::Vector2d(-0.5 * size_x * 0.02, 0.0));
  grid.AddLayer("elevation");
  grid.AddLayer("variance");
  auto& elevation = grid.layer("elevation");
  auto& variance = grid.layer("variance");
  core::GridMap::Layer traversable(size_x, size_y);
  traversable.setConstant(std::numeric_limits<float>::quiet_NaN());
  for (int i = 0; i < size_x; ++i) {
    for (int j = 0; j < size_y; ++j) {
      // Known inside a ~90 degree wedge in front of the sensor (j is forward), like one view.
      const double x = i - 0.5 * size_x, y = j;
      if (std::abs(x) > y + 10) continue;
      const bool furniture = (i / 40 + j / 50) % 4 == 3;
      const float height = furniture ? 0.45f : 0.0f;
      elevation(i, j) = height + noise(rng);
      variance(i, j) = 1e-5f * static_cast<float>(1.0 + 0.01 * y) + std::abs(noise(rng)) * 1e-3f;
      traversable(i, j) = furniture ? 0.0f : 1.0f;
    }
  }
  if (traversability) (void)grid.SetLayer("traversability", std::move(traversable));
  return grid;
}

std::unique_ptr<KeyframeFactory> KeyframeFactory::Create(const PayloadOptions& options) {
  const core::RgbdFrame& frame = RedKitchenFrame();
  if (frame.color.empty() || frame.depth.empty()) return nullptr;
  std::unique_ptr<KeyframeFactory> factory(new KeyframeFactory(options));
  std::mt19937_64 rng(4);
  pipeline::ImageEncoderOptions encoder;  // The pipeline's defaults: JPEG 90, PNG level 3.
  core::KeyframeData& kf = factory->prototype_;
  kf.intrinsics = frame.intrinsics;
  kf.depth_scale_m = frame.depth_scale_m;
  kf.T_body_camera = core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.05, 0.0, 0.1));
  kf.color = *pipeline::EncodeColorJpeg(frame.color, encoder);
  kf.depth = *pipeline::EncodeDepthPng16(frame.depth, encoder);
  if (kf.depth.bytes.size() + kStampBytes < options.min_depth_bytes) {
    kf.depth.bytes +=
        RandomBytes(options.min_depth_bytes - kf.depth.bytes.size() - kStampBytes, &rng);
  }
  AppendStampSlot(&kf.color.bytes);
  AppendStampSlot(&kf.depth.bytes);
  size_t bytes = kf.color.bytes.size() + kf.depth.bytes.size();
  if (options.full) {
    kf.features = {"orb-v1", RandomBytes(kOrbKeypoints * kOrbBytesPerKeypoint, &rng)};
    kf.bow = {"bow-v1", RandomBytes(kBowBytes, &rng)};
    AppendStampSlot(&kf.features.bytes);
    AppendStampSlot(&kf.bow.bytes);
    std::normal_distribution<float> gauss;
    kf.room_embedding.resize(kEmbeddingSize);
    for (float& v : kf.room_embedding) v = gauss(rng) / std::sqrt(float{kEmbeddingSize});
    kf.room_labels = {
        {"kitchen", 0.71f}, {"living_room", 0.17f}, {"corridor", 0.08f}, {"bathroom", 0.04f}};
    factory->submap_.grid = MakeTerrain(kSubmapCells, kSubmapCells, /*traversability=*/false, 7);
    bytes += kf.features.bytes.size() + kf.bow.bytes.size() + kEmbeddingSize * sizeof(float) +
             2 * kSubmapCells * kSubmapCells * sizeof(float) +
             options.imu_samples_per_keyframe * sizeof(double) * 7;
  }
  factory->bytes_per_keyframe_ = bytes;
  return factory;
}

void KeyframeFactory::Stamp(int32_t seq, core::KeyframeData* kf, core::SubmapData* submap) const {
  kf->seq = seq;
  kf->timestamp_s = seq * (options_.imu_samples_per_keyframe * 0.005);
  kf->T_world_body = WalkPose(seq);
  WriteStamp(&kf->color.bytes, seq);
  WriteStamp(&kf->depth.bytes, seq);
  if (!options_.full) return;
  WriteStamp(&kf->features.bytes, seq);
  WriteStamp(&kf->bow.bytes, seq);
  submap->keyframe_seq = seq;
  submap->grid.layer("elevation")(kSubmapCells / 2, kSubmapCells - 1) = 1e-3f * seq;
}

void KeyframeFactory::ImuFor(int32_t seq, std::vector<core::ImuSample>* samples) const {
  if (!options_.full) return;
  const int n = options_.imu_samples_per_keyframe;
  for (int i = 0; i < n; ++i) {
    core::ImuSample s;
    s.timestamp_s = (seq * n + i) * 0.005;
    const double phase = s.timestamp_s * 2.0 * M_PI * 0.9;
    s.gyro_rad_s << 0.05 * std::cos(phase), 1.2 * std::sin(phase), 0.02;
    s.accel_m_s2 << 0.8 * std::sin(phase), 0.1, 9.81 + 2.0 * std::cos(2 * phase);
    samples->push_back(s);
  }
}

std::unique_ptr<TempStore> TempStore::Create(const std::string& name) {
  std::string pattern = (std::filesystem::temp_directory_path() / (name + "-XXXXXX")).string();
  if (mkdtemp(pattern.data()) == nullptr) return nullptr;
  std::unique_ptr<TempStore> temp(new TempStore());
  temp->dir_ = pattern;
  temp->path_ = pattern + "/store.db";
  auto store = storage::OpenSqliteMapStore(temp->path_);
  if (!store.ok()) return nullptr;
  temp->store_ = *std::move(store);
  return temp;
}

TempStore::~TempStore() {
  store_.reset();
  std::error_code error;
  std::filesystem::remove_all(dir_, error);
}

}  // namespace exo::bench
