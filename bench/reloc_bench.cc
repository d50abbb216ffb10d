// Relocalisation latency in-process (issue 7: <= 10 ms median for one 640x480 query with 2,000
// keyframes in the map; 10,000 keyframes at most 2x the 1,000-keyframe time). The map: 7-Scenes
// RedKitchen frames 0-700, every 10th frame a keyframe (71) at its ground-truth pose, colour
// intrinsics 525 px; padded to N keyframes with copies placed 20 m away and more whose
// descriptors have 40 of 256 bits flipped (distinct places with a realistic word distribution).
// Queries: frames 922-966 (the revisit), which must still localise against the true copy, within
// 5 cm and 3 degrees of the ground truth; their depth at full, half or quarter resolution.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <memory>
#include <random>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/dataset/sequence.h"
#include "pipeline/place/relocaliser.h"

namespace exo::pipeline::place {
namespace {

const std::string kKitchen = std::string(EXO_SHARED_DATA_DIR) + "/7scenes-redkitchen";

struct Data {
  std::shared_ptr<const Vocabulary> vocabulary;
  std::vector<MapKeyframe> base;
  std::vector<core::RgbdFrame> queries;
  std::vector<core::SE3> truth;                    // Of each query.
  std::vector<cv::Mat> half_depth, quarter_depth;  // Every 2nd / 4th pixel of each query's.
};

const Data& LoadData() {
  static const Data data = [] {
    Data d;
    StatusOr<Vocabulary> v = Vocabulary::Load(DefaultVocabularyPath());
    if (!v.ok()) std::abort();
    d.vocabulary = std::make_shared<const Vocabulary>(std::move(*v));
    SequenceOptions so;
    so.tum_depth_scale_m = 1e-3;
    so.tum_intrinsics = core::CameraIntrinsics::Pinhole(640, 480, 525, 525, 320, 240);
    StatusOr<Sequence> sequence = OpenSequence(kKitchen, so);
    if (!sequence.ok()) std::abort();
    const SensorStream& stream = sequence->streams.front();
    auto camera = core::CreateCameraModel(*so.tum_intrinsics);
    for (size_t i = 0; i <= 700; i += 10) {
      StatusOr<core::RgbdFrame> frame = LoadRgbdFrame(stream, i);
      StatusOr<core::SE3> pose = core::InterpolatePose(sequence->groundtruth, frame->timestamp_s);
      StatusOr<std::vector<Feature>> features =
          ExtractFeatures(frame->color, frame->depth, frame->depth_scale_m, **camera, {});
      if (!frame.ok() || !pose.ok() || !features.ok()) std::abort();
      MapKeyframe kf;
      kf.ref = {1, static_cast<int32_t>(i)};
      kf.T_world_camera = *pose;
      kf.words = QuantiseFeatures(*d.vocabulary, *features);
      kf.features = std::move(*features);
      d.base.push_back(std::move(kf));
    }
    for (size_t i = 922; i <= 966; i += 4) {
      StatusOr<core::RgbdFrame> frame = LoadRgbdFrame(stream, i);
      if (!frame.ok()) std::abort();
      StatusOr<core::SE3> pose = core::InterpolatePose(sequence->groundtruth, frame->timestamp_s);
      if (!pose.ok()) std::abort();
      d.truth.push_back(*pose);
      for (auto [factor, out] : {std::pair{2, &d.half_depth}, std::pair{4, &d.quarter_depth}}) {
        cv::Mat small;
        cv::resize(frame->depth, small, frame->depth.size() / factor, 0, 0, cv::INTER_NEAREST);
        out->push_back(small);
      }
      d.queries.push_back(std::move(*frame));
    }
    return d;
  }();
  return data;
}

std::unique_ptr<Relocaliser> MakeMap(size_t keyframes) {
  const Data& d = LoadData();
  auto r = std::make_unique<Relocaliser>(d.vocabulary, RelocaliserOptions{});
  std::mt19937_64 rng(5);
  for (size_t k = 0; k < keyframes; ++k) {
    MapKeyframe kf = d.base[k % d.base.size()];
    const size_t copy = k / d.base.size();
    if (copy > 0) {
      kf.ref = {static_cast<int64_t>(copy + 1), kf.ref.seq};
      kf.T_world_camera =
          core::SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(20.0 * copy, 0.0, 0.0)) *
          kf.T_world_camera;
      for (Feature& f : kf.features) {
        for (int b = 0; b < 40; ++b) {
          const int bit = static_cast<int>(rng() % 256);
          f.descriptor[bit / 64] ^= 1ull << (bit % 64);
        }
      }
      kf.words = QuantiseFeatures(*d.vocabulary, kf.features);
    }
    if (!r->AddKeyframe(std::move(kf)).ok()) std::abort();
  }
  return r;
}

void BM_Relocalise(benchmark::State& state) {
  const Data& d = LoadData();
  const std::unique_ptr<Relocaliser> map = MakeMap(static_cast<size_t>(state.range(0)));
  const int depth_factor = static_cast<int>(state.range(1));
  size_t q = 0, localised = 0, queries = 0, accurate = 0;
  double extract = 0.0, search = 0.0, verify = 0.0, refine = 0.0, verified = 0.0;
  for (auto _ : state) {
    const size_t i = q++ % d.queries.size();
    const core::RgbdFrame& frame = d.queries[i];
    RelocalisationQuery query;
    query.color = &frame.color;
    query.depth = depth_factor == 4   ? &d.quarter_depth[i]
                  : depth_factor == 2 ? &d.half_depth[i]
                                      : &frame.depth;
    query.depth_scale_m = frame.depth_scale_m;
    query.intrinsics = frame.intrinsics;
    StatusOr<RelocalisationResult> r = map->Localise(query);
    if (!r.ok()) std::abort();
    localised += r->localised && r->keyframe.session_id == 1;  // The true copy.
    const core::SE3 error = d.truth[i].Inverse() * r->T_world_camera;
    accurate += r->localised && error.translation().norm() <= 0.05 &&
                core::RotationAngle(error.rotation()) <= 3.0 * M_PI / 180.0;
    ++queries;
    extract += r->extract_ms;
    search += r->search_ms;
    verify += r->verify_ms;
    refine += r->refine_ms;
    verified += r->candidates_verified;
  }
  state.counters["localised_true"] = static_cast<double>(localised) / queries;
  state.counters["within_5cm_3deg"] = static_cast<double>(accurate) / queries;
  state.counters["extract_ms"] = extract / queries;
  state.counters["search_ms"] = search / queries;
  state.counters["verify_ms"] = verify / queries;
  state.counters["refine_ms"] = refine / queries;
  state.counters["verified"] = verified / queries;  // Candidates through PnP per query.
}
// Arguments: keyframes, and the query's depth resolution (1 = 640x480, 2 = half, 4 = quarter).
BENCHMARK(BM_Relocalise)
    ->Args({1000, 1})
    ->Args({1000, 2})
    ->Args({1000, 4})
    ->Args({2000, 1})
    ->Args({10000, 1})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);

}  // namespace
}  // namespace exo::pipeline::place

BENCHMARK_MAIN();
