// Terrain speed targets (issue 6), one core:
//  - integrating one 640x480 depth frame (7-Scenes RedKitchen, real Kinect depth, seen from a
//    camera 0.8 m up looking 30 degrees down) <= 3 ms, with and without free-space rays;
//  - fusing a 10 m x 10 m room at 2 cm from its submaps (100 submaps of 4 m) <= 100 ms;
//  - traversability of that room for new s*/h* <= 30 ms (with the free-space rule and
//    reachability too; normals baseline beside it).
// Run: build/bench/exo_terrain_bench (see BENCHMARKS.md, "Terrain (issue 6)").
#include <cmath>
#include <cstdlib>
#include <limits>
#include <random>

#include <benchmark/benchmark.h>
#include <opencv2/core/mat.hpp>

#include "pipeline/dataset/sequence.h"
#include "pipeline/terrain/depth_projector.h"
#include "pipeline/terrain/elevation_map.h"
#include "pipeline/terrain/reachability.h"
#include "pipeline/terrain/room_fusion.h"
#include "pipeline/terrain/traversability.h"

namespace exo {
namespace {

using pipeline::terrain::kElevation;
using pipeline::terrain::kVariance;

struct DepthFrame {
  cv::Mat depth;
  pipeline::SensorInfo sensor;
  core::SE3 T_world_camera;
};

const DepthFrame& RedKitchenFrame() {
  static const DepthFrame frame = [] {
    pipeline::SequenceOptions options;
    options.tum_depth_scale_m = 1e-3;
    auto seq = pipeline::OpenSequence(EXO_SHARED_DATA_DIR "/7scenes-redkitchen", options);
    if (!seq.ok()) {
      std::fprintf(stderr, "%s\n", seq.status().ToString().c_str());
      std::exit(1);
    }
    const pipeline::SensorStream& s = seq->streams.front();
    DepthFrame f;
    f.depth = pipeline::LoadDepthImage(s, 0).value();
    f.sensor = s.sensor;
    // 7-Scenes' world frame is not gravity-aligned; the depth is placed as the exoskeleton's
    // camera would see it: 0.8 m up, looking 30 degrees down in a z-up world (columns: camera
    // x right, y down, z forward in the world).
    const double a = 30.0 * M_PI / 180.0;
    Eigen::Matrix3d R;
    R.col(0) = Eigen::Vector3d(0, -1, 0);
    R.col(1) = Eigen::Vector3d(-std::sin(a), 0, -std::cos(a));
    R.col(2) = Eigen::Vector3d(std::cos(a), 0, -std::sin(a));
    f.T_world_camera = core::SE3(Eigen::Quaterniond(R), {0, 0, 0.8});
    return f;
  }();
  return frame;
}

void BM_TerrainIntegrateDepthFrame(benchmark::State& state) {
  const DepthFrame& f = RedKitchenFrame();
  auto projector = pipeline::terrain::DepthProjector::Create(
      f.sensor.intrinsics, f.sensor.depth_scale_m, f.sensor.depth_noise,
      {.pixel_stride = static_cast<int>(state.range(0))});
  pipeline::terrain::ElevationMap map;
  map.MoveTo(f.T_world_camera.translation().head<2>());
  std::vector<pipeline::terrain::HeightMeasurement> points;
  std::vector<Eigen::Vector3f> free_space;
  const bool carve = state.range(1) != 0;  // Free-space rays too, as the mapper does.
  size_t used = 0, carved = 0;
  bool first = true;
  for (auto _ : state) {
    (void)projector->Project(f.depth, f.T_world_camera, &points, carve ? &free_space : nullptr);
    used = map.AddScan(points);
    if (carve) {
      const size_t updated =
          map.AddFreeSpace(f.T_world_camera.translation().cast<float>(), free_space);
      if (first) carved = updated;  // Later frames find the same bounds already set.
      first = false;
    }
    benchmark::DoNotOptimize(used);
  }
  state.counters["points"] = static_cast<double>(used);
  state.counters["rays"] = static_cast<double>(free_space.size());
  state.counters["cells_carved"] = static_cast<double>(carved);
}
// Args: pixel stride, free-space rays (0/1).
BENCHMARK(BM_TerrainIntegrateDepthFrame)
    ->Args({1, 0})
    ->Args({1, 1})
    ->Args({2, 1})
    ->Unit(benchmark::kMillisecond);

// A 10 m x 10 m room with a 16 cm step, walked in a lawnmower pattern with a keyframe every
// 0.3 m (100 keyframes), each with a full 4 m x 4 m submap (noise 3 mm).
struct Room {
  std::vector<core::GridMap> submaps;
  std::vector<core::SE3> poses;
};

const Room& SyntheticRoom() {
  static const Room room = [] {
    Room r;
    std::mt19937 rng(7);
    std::normal_distribution<float> noise(0.0f, 0.003f);
    for (int k = 0; k < 100; ++k) {
      const int lane = k / 25;
      const double along = 0.3 * (k % 25) + 1.4;
      const double x = lane % 2 ? 10.0 - along : along, y = 1.25 + 2.5 * lane;
      const double yaw = (lane % 2 ? M_PI : 0.0) + 0.3 * std::sin(k);
      const core::SE3 pose(Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
                           {x, y, 0.5});
      core::GridMap g(0.02, 200, 200, {-2.0, -2.0});
      g.AddLayer(kElevation);
      g.AddLayer(kVariance, 1e-5f);
      for (int i = 0; i < 200; ++i) {
        for (int j = 0; j < 200; ++j) {
          const Eigen::Vector3d w =
              pose * Eigen::Vector3d(g.CellCenter({i, j}).x(), g.CellCenter({i, j}).y(), 0.0);
          g.layer(kElevation)(i, j) = (w.x() > 5.0 ? 0.16f : 0.0f) - 0.5f + noise(rng);
        }
      }
      r.submaps.push_back(std::move(g));
      r.poses.push_back(pose);
    }
    return r;
  }();
  return room;
}

// Arg 1: the submaps as the mapper keeps them for fusion (FusionInput: elevation with uncertain
// cells already NaN, computed once per submap when it is made); 0: raw, variance checked here.
void BM_TerrainFuseRoom(benchmark::State& state) {
  const Room& room = SyntheticRoom();
  std::vector<core::GridMap> inputs;
  for (const core::GridMap& g : room.submaps) {
    inputs.push_back(
        pipeline::terrain::FusionInput(g, pipeline::terrain::RoomFusionOptions{}.max_variance_m2));
  }
  const std::vector<core::GridMap>& used = state.range(0) ? inputs : room.submaps;
  std::vector<pipeline::terrain::PlacedSubmap> placed;
  for (size_t k = 0; k < used.size(); ++k) placed.push_back({&used[k], room.poses[k]});
  int known = 0;
  for (auto _ : state) {
    auto fused = pipeline::terrain::FuseSubmaps(placed);
    known = fused->CountKnown(kElevation);
    benchmark::DoNotOptimize(known);
  }
  state.counters["cells"] = known;
}
BENCHMARK(BM_TerrainFuseRoom)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

const core::GridMap& FusedRoom() {
  static const core::GridMap fused = [] {
    const Room& room = SyntheticRoom();
    std::vector<pipeline::terrain::PlacedSubmap> placed;
    for (size_t k = 0; k < room.submaps.size(); ++k) {
      placed.push_back({&room.submaps[k], room.poses[k]});
    }
    return pipeline::terrain::FuseSubmaps(placed).value();
  }();
  return fused;
}

void BM_TerrainStepTraversability(benchmark::State& state) {
  const core::GridMap& room = FusedRoom();
  const double stride = state.range(0) / 100.0;
  for (auto _ : state) {
    auto t =
        pipeline::terrain::StepTraversability(room, {.stride_m = stride, .step_height_m = 0.2});
    benchmark::DoNotOptimize(t->layer(pipeline::terrain::kTraversability).data());
  }
  state.counters["cells"] = room.size_x() * room.size_y();
}
BENCHMARK(BM_TerrainStepTraversability)->Arg(20)->Arg(40)->Unit(benchmark::kMillisecond);

// What the viewer asks for: step traversability with the free-space rule and reachability from
// the walked keyframes, on the room with a tenth of its cells unknown (stripes of shadow, their
// free-space bounds 5 cm above the floor).
void BM_TerrainStepTraversabilityAndReachability(benchmark::State& state) {
  static const core::GridMap room = [] {
    core::GridMap r = FusedRoom();
    r.AddLayer(pipeline::terrain::kHeightBound);
    for (int i = 0; i < r.size_x(); ++i) {
      if (i % 50 >= 5) continue;
      for (int j = 0; j < r.size_y(); ++j) {
        r.layer(pipeline::terrain::kHeightBound)(i, j) = r.layer(kElevation)(i, j) + 0.05f;
        r.layer(kElevation)(i, j) = std::numeric_limits<float>::quiet_NaN();
      }
    }
    return r;
  }();
  std::vector<Eigen::Vector3d> walked;
  for (const core::SE3& pose : SyntheticRoom().poses) walked.push_back(pose.translation());
  size_t zeroed = 0;
  for (auto _ : state) {
    auto t = pipeline::terrain::StepTraversability(room, {.stride_m = 0.2, .step_height_m = 0.2});
    zeroed = pipeline::terrain::ZeroUnreachable(room, &*t, walked).value();
    benchmark::DoNotOptimize(t->layer(pipeline::terrain::kTraversability).data());
  }
  state.counters["islands_zeroed"] = static_cast<double>(zeroed);
}
BENCHMARK(BM_TerrainStepTraversabilityAndReachability)->Unit(benchmark::kMillisecond);

void BM_TerrainNormalsTraversability(benchmark::State& state) {
  const core::GridMap& room = FusedRoom();
  for (auto _ : state) {
    auto t = pipeline::terrain::NormalsTraversability(room);
    benchmark::DoNotOptimize(t->layer(pipeline::terrain::kTraversability).data());
  }
}
BENCHMARK(BM_TerrainNormalsTraversability)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace exo

BENCHMARK_MAIN();
