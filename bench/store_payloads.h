// Realistic keyframe payloads for the store benchmarks (issue 4): a real 7-Scenes RedKitchen frame
// encoded as the pipeline stores it, plus synthetic stand-ins of the sizes the later pipeline
// stages will send (ORB features, bag-of-words, a terrain submap, a room embedding, IMU).
#ifndef EXO_BENCH_STORE_PAYLOADS_H_
#define EXO_BENCH_STORE_PAYLOADS_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/map_sink.h"
#include "core/rgbd_frame.h"
#include "storage/map_store.h"

namespace exo::bench {

// Frame 0 of ../shared/data/7scenes-redkitchen, loaded once; empty images when the data is absent.
const core::RgbdFrame& RedKitchenFrame();

struct PayloadOptions {
  // Colour and depth only (what the walking skeleton writes) or every payload of a keyframe.
  bool full = false;
  // Depth is padded with random bytes up to this size [bytes] when its PNG is smaller: the
  // simulated D435i depth (noisy) is larger than 7-Scenes' Kinect depth. Default: 150 KB.
  size_t min_depth_bytes = 150'000;
  int imu_samples_per_keyframe = 64;  // 200 Hz at ~3 keyframes/s. Only when `full`.
};

// The payloads of one keyframe, made distinct per call of Stamp (every blob gets new bytes, so
// content addressing stores each one: no sharing flatters the write path).
class KeyframeFactory {
 public:
  // Fails (returns nullptr) when the 7-Scenes frame is missing.
  static std::unique_ptr<KeyframeFactory> Create(const PayloadOptions& options);

  // Overwrites `kf` (and `submap` when full) for sequence number `seq`: fresh poses, and the last
  // 8 bytes of every blob / one submap cell set from `seq`. `kf` is reused across calls so that
  // no payload is copied in the timed loop.
  void Stamp(int32_t seq, core::KeyframeData* kf, core::SubmapData* submap) const;
  // A keyframe with every payload, ready to Stamp.
  core::KeyframeData Prototype() const { return prototype_; }
  core::SubmapData SubmapPrototype() const { return submap_; }
  // IMU samples between keyframe seq-1 and seq (empty when not full).
  void ImuFor(int32_t seq, std::vector<core::ImuSample>* samples) const;

  // Payload bytes a keyframe sends: images, features, BoW, encoded embedding, raw submap floats
  // and raw IMU samples (what crosses the MapSink interface; the store re-encodes grids and IMU).
  size_t BytesPerKeyframe() const { return bytes_per_keyframe_; }
  const PayloadOptions& options() const { return options_; }

 private:
  explicit KeyframeFactory(const PayloadOptions& options) : options_(options) {}
  PayloadOptions options_;
  core::KeyframeData prototype_;
  core::SubmapData submap_;
  size_t bytes_per_keyframe_ = 0;
};

// A synthetic walk: body pose of keyframe `seq`, 0.3 m apart along a loop through a 10 x 8 m home.
core::SE3 WalkPose(int32_t seq);

// A terrain grid like the pipeline's submaps and rooms will carry: `size_x` x `size_y` cells at
// 2 cm with "elevation" and "variance" layers (+ "traversability"): a noisy floor (4 mm sigma)
// with furniture inside a ~90 degree view wedge, NaN (unknown) outside it.
core::GridMap MakeTerrain(int size_x, int size_y, bool traversability, uint32_t seed);

// A file store in a fresh temporary directory, removed (with its WAL) on destruction.
class TempStore {
 public:
  static std::unique_ptr<TempStore> Create(const std::string& name);
  ~TempStore();
  storage::MapStore* store() { return store_.get(); }
  const std::string& path() const { return path_; }

 private:
  TempStore() = default;
  std::string dir_;
  std::string path_;
  std::unique_ptr<storage::MapStore> store_;
};

}  // namespace exo::bench

#endif  // EXO_BENCH_STORE_PAYLOADS_H_
