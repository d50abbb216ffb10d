// Deterministic session content for the map store's reliability tests (store_reliability_test and
// its child process store_ingest_child): every payload and pose is a pure function of the session
// id and the keyframe's sequence number, so a resent chunk has exactly the content of the first
// send (the store's idempotency compares content digests), and a reader can tell from a stored
// keyframe alone whether it is the one that was written.
#ifndef EXO_TESTS_STORE_TEST_DATA_H_
#define EXO_TESTS_STORE_TEST_DATA_H_

#include <cstdint>
#include <string>

#include <Eigen/Geometry>

#include "core/camera_model.h"
#include "core/map_sink.h"
#include "core/se3.h"

namespace exo::testing {

// Shape of the chunks a test writes. Small on purpose: the tests also run under ASan+UBSan.
struct ChunkShape {
  int keyframes_per_chunk = 3;
  size_t color_bytes = 2048;  // [bytes] per colour image (opaque "jpeg" payload).
  size_t depth_bytes = 1024;  // [bytes] per depth image (opaque "png16" payload).
};

// Payload bytes: a readable marker ("exo-color s=12 q=3|") followed by splitmix64 noise. The
// marker lets the byte-flip test find one blob's bytes in the database file.
inline std::string PayloadBytes(const std::string& kind, int64_t session_id, int32_t seq,
                                size_t size) {
  std::string bytes =
      "exo-" + kind + " s=" + std::to_string(session_id) + " q=" + std::to_string(seq) + "|";
  uint64_t state = (static_cast<uint64_t>(session_id) << 32) ^ static_cast<uint64_t>(seq) ^
                   (kind == "color" ? 0x9E3779B97F4A7C15ull : 0xD1B54A32D192ED03ull);
  while (bytes.size() < size) {
    state += 0x9E3779B97F4A7C15ull;
    uint64_t z = state;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    for (int i = 0; i < 8 && bytes.size() < size; ++i)
      bytes.push_back(static_cast<char>(z >> (8 * i)));
  }
  return bytes;
}

// The odometry pose of keyframe `seq` of `session_id`: x walks 0.1 m per keyframe, y names the
// session, yaw turns 0.01 rad per keyframe.
inline core::SE3 ExpectedPose(int64_t session_id, int32_t seq) {
  return core::SE3(Eigen::Quaterniond(Eigen::AngleAxisd(0.01 * seq, Eigen::Vector3d::UnitZ())),
                   Eigen::Vector3d(0.1 * seq, static_cast<double>(session_id), 0.0));
}

inline core::KeyframeData MakeKeyframe(int64_t session_id, int32_t seq, const ChunkShape& shape) {
  core::KeyframeData kf;
  kf.seq = seq;
  kf.timestamp_s = 0.1 * seq;
  kf.T_world_body = ExpectedPose(session_id, seq);
  kf.intrinsics = core::CameraIntrinsics::Pinhole(64, 48, 50.0, 50.0, 32.0, 24.0);
  kf.color = {"jpeg", PayloadBytes("color", session_id, seq, shape.color_bytes), 64, 48};
  kf.depth = {"png16", PayloadBytes("depth", session_id, seq, shape.depth_bytes), 64, 48};
  return kf;
}

inline std::string ChunkId(int chunk_index) { return "c" + std::to_string(chunk_index); }

// Chunk `chunk_index` of a session: keyframes chunk_index * K .. chunk_index * K + K - 1.
inline core::SessionChunk MakeChunk(int64_t session_id, int chunk_index, const ChunkShape& shape) {
  core::SessionChunk chunk;
  chunk.chunk_id = ChunkId(chunk_index);
  for (int i = 0; i < shape.keyframes_per_chunk; ++i) {
    chunk.keyframes.push_back(
        MakeKeyframe(session_id, chunk_index * shape.keyframes_per_chunk + i, shape));
  }
  return chunk;
}

}  // namespace exo::testing

#endif  // EXO_TESTS_STORE_TEST_DATA_H_
