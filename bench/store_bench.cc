// Hot paths of the map store (issue 4) and of keyframe encoding, on a real 7-Scenes frame:
//  - encoding a keyframe's images (JPEG colour, 16-bit PNG depth),
//  - ingest through MapSink::AppendChunk on a file store with synchronous=FULL (target >= 500
//    keyframes/s), with images only and with every payload the pipeline will send,
//  - reads of a 1000-keyframe version: the map detail the server sends (target <= 20 ms) and one
//    keyframe image (target <= 1 ms).
// Run: build/bench/exo_bench (see BENCHMARKS.md, "Map store (issue 4)").
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <limits>
#include <random>

#include "bench/store_payloads.h"
#include "pipeline/keyframe_encoder.h"
#include "storage/map_store.h"

namespace exo::bench {
namespace {

// The fastest iteration's wall time. On a shared machine (other builds running on the 2 cores) the
// mean includes time the thread waited for a core; the minimum is the uncontended cost.
class FastestIteration {
 public:
  void Start() { start_ = std::chrono::steady_clock::now(); }
  void Stop() {
    const std::chrono::duration<double> elapsed = std::chrono::steady_clock::now() - start_;
    best_s_ = std::min(best_s_, elapsed.count());
  }
  double seconds() const { return best_s_; }
  // As counter "min_ms", or "min_us" for sub-millisecond operations.
  void Report(benchmark::State& state, bool microseconds = false) const {
    state.counters[microseconds ? "min_us" : "min_ms"] = best_s_ * (microseconds ? 1e6 : 1e3);
  }

 private:
  std::chrono::steady_clock::time_point start_;
  double best_s_ = std::numeric_limits<double>::infinity();
};

void BM_EncodeColorJpeg(benchmark::State& state) {
  const core::RgbdFrame& frame = RedKitchenFrame();
  if (frame.color.empty()) return state.SkipWithError("7-Scenes data missing");
  pipeline::ImageEncoderOptions options;
  for (auto _ : state) benchmark::DoNotOptimize(pipeline::EncodeColorJpeg(frame.color, options));
}
BENCHMARK(BM_EncodeColorJpeg)->Unit(benchmark::kMillisecond);

void BM_EncodeDepthPng16(benchmark::State& state) {
  const core::RgbdFrame& frame = RedKitchenFrame();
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

// --- Ingest --------------------------------------------------------------------------------------

// Appends chunks of state.range(0) keyframes, each chunk one AppendChunk (one transaction with
// synchronous=FULL, as the store configures itself) on a fresh file store. Every blob is distinct.
// range(1) = 1 adds features, BoW, a 200 x 200 two-layer submap, a 512-float embedding, room
// labels and 64 IMU samples per keyframe. Wall time: the fsyncs are most of a small chunk's cost.
void BM_StoreIngest(benchmark::State& state) {
  PayloadOptions payload;
  payload.full = state.range(1) != 0;
  const auto factory = KeyframeFactory::Create(payload);
  if (factory == nullptr) return state.SkipWithError("7-Scenes data missing");
  auto temp = TempStore::Create("exo-bench-ingest");
  if (temp == nullptr) return state.SkipWithError("cannot create a temporary store");
  auto session = temp->store()->BeginSession("bench", {.device = "bench"});
  if (!session.ok()) return state.SkipWithError(session.status().message().c_str());

  const auto chunk_size = static_cast<size_t>(state.range(0));
  core::SessionChunk chunk;
  chunk.keyframes.assign(chunk_size, factory->Prototype());
  if (payload.full) chunk.submaps.assign(chunk_size, factory->SubmapPrototype());
  int32_t seq = 0;
  FastestIteration fastest;
  for (auto _ : state) {
    fastest.Start();
    chunk.chunk_id = "c" + std::to_string(seq);
    chunk.imu.clear();
    for (size_t i = 0; i < chunk_size; ++i, ++seq) {
      factory->Stamp(seq, &chunk.keyframes[i], payload.full ? &chunk.submaps[i] : nullptr);
      factory->ImuFor(seq, &chunk.imu);
    }
    if (Status s = temp->store()->AppendChunk(*session, chunk); !s.ok()) {
      return state.SkipWithError(s.message().c_str());
    }
    fastest.Stop();
  }
  fastest.Report(state);
  state.counters["kf_per_s_best"] = static_cast<double>(chunk_size) / fastest.seconds();
  const auto keyframes = static_cast<int64_t>(state.iterations() * chunk_size);
  state.SetItemsProcessed(keyframes);
  state.SetBytesProcessed(keyframes * static_cast<int64_t>(factory->BytesPerKeyframe()));
  state.counters["kB_per_kf"] = static_cast<double>(factory->BytesPerKeyframe()) / 1e3;
}
BENCHMARK(BM_StoreIngest)
    ->ArgNames({"chunk", "full"})
    ->ArgsProduct({{1, 16, 64}, {0, 1}})
    ->MinTime(2.0)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// --- Reads of a 1000-keyframe version ------------------------------------------------------------

constexpr int kReadKeyframes = 1000;
constexpr int kReadLoopEdges = 100;  // Plus 999 odometry edges.
constexpr int kReadRooms = 10;

// One file store, built once for all read benchmarks: a session of 1000 keyframes with every
// payload, committed with an explicit version (optimised poses, 1099 edges, 10 rooms on two
// floors, each with a 250 x 250 three-layer terrain).
struct ReadStore {
  std::unique_ptr<TempStore> temp;
  int64_t map_id = 0;
  int64_t version_id = 0;
  std::vector<int64_t> keyframe_ids;
  double stored_bytes_per_keyframe = 0.0;
  std::string error;
};

ReadStore BuildReadStore() {
  ReadStore r;
  PayloadOptions payload;
  payload.full = true;
  const auto factory = KeyframeFactory::Create(payload);
  if (factory == nullptr) return {.error = "7-Scenes data missing"};
  r.temp = TempStore::Create("exo-bench-read");
  if (r.temp == nullptr) return {.error = "cannot create a temporary store"};
  storage::MapStore* store = r.temp->store();
  auto session = store->BeginSession("home", {.device = "bench"});
  if (!session.ok()) return {.error = session.status().message()};
  constexpr int kChunk = 16;  // The mapper's chunk size.
  core::SessionChunk chunk;
  for (int first = 0; first < kReadKeyframes; first += kChunk) {
    const int n = std::min(kChunk, kReadKeyframes - first);
    chunk.chunk_id = "c" + std::to_string(first);
    chunk.keyframes.assign(n, factory->Prototype());
    chunk.submaps.assign(n, factory->SubmapPrototype());
    chunk.imu.clear();
    for (int i = 0; i < n; ++i) {
      factory->Stamp(first + i, &chunk.keyframes[i], &chunk.submaps[i]);
      factory->ImuFor(first + i, &chunk.imu);
    }
    if (Status s = store->AppendChunk(*session, chunk); !s.ok()) return {.error = s.message()};
  }

  core::VersionContent content;
  std::mt19937 rng(11);
  std::normal_distribution<double> jitter(0.0, 0.01);
  for (int seq = 0; seq < kReadKeyframes; ++seq) {
    const core::SE3 T = WalkPose(seq);
    content.poses.push_back(
        {{*session, seq},
         core::SE3(T.rotation(),
                   T.translation() + Eigen::Vector3d(jitter(rng), jitter(rng), 0.0))});
  }
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Identity();
  information.topLeftCorner<3, 3>() *= 1e4;
  information.bottomRightCorner<3, 3>() *= 1e3;
  information(0, 1) = information(1, 0) = 12.5;
  for (int seq = 0; seq + 1 < kReadKeyframes; ++seq) {
    content.edges.push_back({core::EdgeKind::kOdometry,
                             {*session, seq},
                             {*session, seq + 1},
                             WalkPose(seq).Inverse() * WalkPose(seq + 1),
                             information});
  }
  // Loop closures: the walk repeats every 120 keyframes.
  for (int i = 0; i < kReadLoopEdges; ++i) {
    const int from = 120 + i * 8, to = from - 120;
    content.edges.push_back({core::EdgeKind::kLoop,
                             {*session, from},
                             {*session, to},
                             WalkPose(from).Inverse() * WalkPose(to),
                             0.5 * information});
  }
  static const char* kLabels[] = {"kitchen", "living_room", "corridor", "bathroom", "bedroom"};
  for (int room = 0; room < kReadRooms; ++room) {
    core::RoomData data;
    data.room_id = room;
    data.label = kLabels[room % 5];
    data.floor = room / 5;
    for (int seq = room; seq < kReadKeyframes; seq += kReadRooms) {
      data.keyframes.push_back({*session, seq});
    }
    data.terrain = MakeTerrain(250, 250, /*traversability=*/true, 100 + room);
    content.rooms.push_back(std::move(data));
  }
  core::VersionRequest request;
  request.description = "bench: optimised";
  request.content = std::move(content);
  auto version = store->CommitSession(*session, request);
  if (!version.ok()) return {.error = version.status().message()};
  r.version_id = *version;
  auto map = store->FindMap("home");
  if (!map.ok()) return {.error = map.status().message()};
  r.map_id = map->id;
  auto keyframes = store->ListKeyframes(r.map_id, r.version_id);
  if (!keyframes.ok()) return {.error = keyframes.status().message()};
  for (const auto& k : *keyframes) r.keyframe_ids.push_back(k.id);
  auto stats = store->Stats();
  if (stats.ok())
    r.stored_bytes_per_keyframe = static_cast<double>(stats->blob_bytes) / kReadKeyframes;
  return r;
}

ReadStore& SharedReadStore() {
  static ReadStore store = BuildReadStore();
  return store;
}

// What the server reads for GET /v1/maps/{id} (server/map_server.cc GetMap), plus the version's
// edges and rooms that the map detail will carry: one call each, as the server makes them.
void BM_StoreReadMapDetail(benchmark::State& state) {
  ReadStore& r = SharedReadStore();
  if (!r.error.empty()) return state.SkipWithError(r.error.c_str());
  storage::MapStore* store = r.temp->store();
  size_t items = 0;
  FastestIteration fastest;
  for (auto _ : state) {
    fastest.Start();
    auto summary = store->GetMap(r.map_id);
    auto versions = store->ListVersions(r.map_id);
    auto version = store->GetVersion(r.map_id, std::nullopt);
    auto keyframes = store->ListKeyframes(r.map_id, r.version_id);
    auto edges = store->ListEdges(r.map_id, r.version_id);
    auto rooms = store->ListRooms(r.map_id, r.version_id);
    if (!summary.ok() || !versions.ok() || !version.ok() || !keyframes.ok() || !edges.ok() ||
        !rooms.ok()) {
      return state.SkipWithError("read failed");
    }
    items = keyframes->size() + edges->size() + rooms->size();
    benchmark::DoNotOptimize(items);
    fastest.Stop();
  }
  fastest.Report(state);
  state.counters["records"] = static_cast<double>(items);
  state.counters["stored_kB_per_kf"] = r.stored_bytes_per_keyframe / 1e3;
}
BENCHMARK(BM_StoreReadMapDetail)->Unit(benchmark::kMillisecond);

// The parts of the map detail, one at a time: range(0) 0 = ListKeyframes, 1 = ListEdges,
// 2 = ListRooms.
void BM_StoreReadList(benchmark::State& state) {
  ReadStore& r = SharedReadStore();
  if (!r.error.empty()) return state.SkipWithError(r.error.c_str());
  storage::MapStore* store = r.temp->store();
  const int64_t what = state.range(0);
  state.SetLabel(what == 0 ? "ListKeyframes" : what == 1 ? "ListEdges" : "ListRooms");
  FastestIteration fastest;
  for (auto _ : state) {
    fastest.Start();
    bool ok = false;
    if (what == 0) {
      ok = store->ListKeyframes(r.map_id, r.version_id).ok();
    } else if (what == 1) {
      ok = store->ListEdges(r.map_id, r.version_id).ok();
    } else {
      ok = store->ListRooms(r.map_id, r.version_id).ok();
    }
    if (!ok) return state.SkipWithError("read failed");
    fastest.Stop();
  }
  fastest.Report(state, /*microseconds=*/what == 2);
}
BENCHMARK(BM_StoreReadList)->DenseRange(0, 2)->Unit(benchmark::kMillisecond);

// One keyframe image (range(0) 0 = colour JPEG, 1 = depth PNG), keyframes visited in a shuffled
// order so that consecutive reads do not hit the same pages.
void BM_StoreReadKeyframeImage(benchmark::State& state) {
  ReadStore& r = SharedReadStore();
  if (!r.error.empty()) return state.SkipWithError(r.error.c_str());
  storage::MapStore* store = r.temp->store();
  const storage::ImageKind kind =
      state.range(0) == 0 ? storage::ImageKind::kColor : storage::ImageKind::kDepth;
  state.SetLabel(state.range(0) == 0 ? "colour" : "depth");
  std::vector<int64_t> order = r.keyframe_ids;
  std::shuffle(order.begin(), order.end(), std::mt19937(3));
  size_t next = 0;
  int64_t bytes = 0;
  FastestIteration fastest;
  for (auto _ : state) {
    fastest.Start();
    auto image = store->GetKeyframeImage(r.map_id, order[next], kind);
    if (!image.ok()) return state.SkipWithError(image.status().message().c_str());
    bytes += static_cast<int64_t>(image->bytes.size());
    next = (next + 1) % order.size();
    fastest.Stop();
  }
  fastest.Report(state, /*microseconds=*/true);
  state.SetBytesProcessed(bytes);
}
BENCHMARK(BM_StoreReadKeyframeImage)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace exo::bench

BENCHMARK_MAIN();
