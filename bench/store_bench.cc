// Hot paths of the walking skeleton: encoding a keyframe's images and writing keyframes to the
// store, on a real 7-Scenes frame. Run: build/bench/exo_bench (see BENCHMARKS.md).
#include <benchmark/benchmark.h>

#include <filesystem>

#include "pipeline/dataset/sequence.h"
#include "pipeline/keyframe_encoder.h"
#include "storage/map_store.h"

namespace exo {
namespace {

const std::string kRedKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";

const core::RgbdFrame& Frame() {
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

void BM_EncodeColorJpeg(benchmark::State& state) {
  const core::RgbdFrame& frame = Frame();
  if (frame.color.empty()) return state.SkipWithError("7-Scenes data missing");
  pipeline::ImageEncoderOptions options;
  for (auto _ : state) benchmark::DoNotOptimize(pipeline::EncodeColorJpeg(frame.color, options));
}
BENCHMARK(BM_EncodeColorJpeg)->Unit(benchmark::kMillisecond);

void BM_EncodeDepthPng16(benchmark::State& state) {
  const core::RgbdFrame& frame = Frame();
  if (frame.depth.empty()) return state.SkipWithError("7-Scenes data missing");
  pipeline::ImageEncoderOptions options;
  options.png_compression = static_cast<int>(state.range(0));
  size_t bytes = 0;
  for (auto _ : state) {
    auto encoded = pipeline::EncodeDepthPng16(frame.depth, options);
    bytes = encoded->bytes.size();
  }
  state.counters["bytes"] = static_cast<double>(bytes);
}
BENCHMARK(BM_EncodeDepthPng16)->Arg(1)->Arg(3)->Arg(6)->Unit(benchmark::kMillisecond);

// Writes chunks of state.range(0) keyframes (each a distinct JPEG + PNG of a real frame) in one
// transaction each, with synchronous=FULL: the store's write path as the mapper uses it.
void BM_StoreAddKeyframes(benchmark::State& state) {
  const core::RgbdFrame& frame = Frame();
  if (frame.color.empty()) return state.SkipWithError("7-Scenes data missing");
  const std::string path = (std::filesystem::temp_directory_path() / "exo_bench_store.db").string();
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  auto store = storage::OpenSqliteMapStore(path);
  auto session = (*store)->BeginSession("bench", {});
  pipeline::ImageEncoderOptions options;
  core::KeyframeData kf;
  kf.intrinsics = frame.intrinsics;
  kf.color = *pipeline::EncodeColorJpeg(frame.color, options);
  kf.depth = *pipeline::EncodeDepthPng16(frame.depth, options);
  const auto chunk_size = static_cast<size_t>(state.range(0));
  int seq = 0;
  for (auto _ : state) {
    core::SessionChunk chunk{.chunk_id = "c" + std::to_string(seq),
                             .keyframes = std::vector<core::KeyframeData>(chunk_size, kf)};
    for (auto& k : chunk.keyframes) {
      k.seq = seq++;
      k.color.bytes += std::to_string(k.seq);  // Distinct content: no blob sharing.
    }
    if (!(*store)->AppendChunk(*session, chunk).ok()) return state.SkipWithError("write failed");
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations() * chunk_size));
  store->reset();
  std::filesystem::remove(path);
  std::filesystem::remove(path + "-wal");
  std::filesystem::remove(path + "-shm");
}
BENCHMARK(BM_StoreAddKeyframes)->Arg(1)->Arg(16)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace exo

BENCHMARK_MAIN();
