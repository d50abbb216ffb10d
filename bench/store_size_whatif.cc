// exo_store_whatif: what would the map store hold per metre walked under other keyframe rules and
// image encodings? Emulates the offline mapper (pipeline/offline_mapper.cc) on a recorded sequence:
// poses from groundtruth at the RGB-D frame times, a keyframe rule, then the pipeline's own
// encoders (pipeline/keyframe_encoder.h) with the variant's settings, and sums the payload bytes
// the store would keep (colour + depth blobs; keyframe rows are < 1% of them).
//
//   exo_store_whatif --dataset DIR [--db FILE] [--rgbd-sensor NAME] [--json]
//
// With --db (a store written by `exosense map` with default settings from the same dataset), the
// default rule and encoding must reproduce the store's blob bytes exactly: a check of the
// emulation. Used by bench/store_size.sh; see BENCHMARKS.md "Map store (issue 4)".
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/keyframe_encoder.h"
#include "pipeline/keyframe_selector.h"
#include "storage/map_store.h"

namespace exo::bench {
namespace {

// A keyframe rule. `heading` counts turning about the world's up axis (+z) instead of the whole
// rotation, so thigh swing (pitch) does not make keyframes.
struct Rule {
  std::string name;
  double distance_m = 0.30;
  double angle_deg = 15.0;
  bool heading = false;
};

// An encoding: the pipeline's image options (JPEG quality, depth resolution and quantisation).
struct Encoding {
  std::string name;
  pipeline::ImageEncoderOptions images;
  bool depth = true;  // False: no depth stored.
};

const std::vector<Rule>& Rules() {
  static const std::vector<Rule> rules = {
      {"0.3 m / 15 deg heading (default)", 0.30, 15.0, true},
      {"0.3 m / 15 deg rotation", 0.30, 15.0, false},
      {"0.3 m / 30 deg rotation", 0.30, 30.0, false},
      {"0.3 m only", 0.30, 1000.0, false},
      {"0.5 m / 15 deg heading", 0.50, 15.0, true},
      {"0.5 m only", 0.50, 1000.0, false},
  };
  return rules;
}

pipeline::ImageEncoderOptions Images(int jpeg_quality, int depth_downsample, double step_sigmas) {
  pipeline::ImageEncoderOptions images;
  images.jpeg_quality = jpeg_quality;
  images.depth_downsample = depth_downsample;
  images.depth_step_sigmas = step_sigmas;
  return images;
}

const std::vector<Encoding>& Encodings() {
  static const std::vector<Encoding> encodings = {
      {"jpeg75, depth 1/2 vst sigma/2 (default)", {}},
      {"jpeg90, depth full png16 (before)", Images(90, 1, 0.0)},
      {"jpeg75, depth full png16", Images(75, 1, 0.0)},
      {"jpeg75, depth 1/2 png16", Images(75, 2, 0.0)},
      {"jpeg75, depth full vst sigma/2", Images(75, 1, 0.5)},
      {"jpeg75, depth 1/2 vst sigma", Images(75, 2, 1.0)},
      {"jpeg75, no depth", Images(75, 2, 0.5), false},
  };
  return encodings;
}

// Frame indices of the keyframes under `rule`, among frames with a pose (as the mapper skips
// frames without one).
std::vector<size_t> SelectFrames(const std::vector<std::optional<core::SE3>>& poses,
                                 const Rule& rule) {
  pipeline::KeyframeSelectorOptions options{.min_distance_m = rule.distance_m,
                                            .min_angle_rad = rule.angle_deg * M_PI / 180.0};
  if (rule.heading) options.up_world = Eigen::Vector3d::UnitZ();
  pipeline::KeyframeSelector selector(options);
  std::vector<size_t> frames;
  for (size_t i = 0; i < poses.size(); ++i) {
    if (poses[i] && selector.Consider(*poses[i])) frames.push_back(i);
  }
  return frames;
}

struct EncodedSizes {
  size_t color = 0;
  size_t depth = 0;
};

StatusOr<EncodedSizes> Encode(const core::RgbdFrame& frame, const pipeline::DepthNoise& noise,
                              const Encoding& encoding) {
  EncodedSizes sizes;
  EXO_ASSIGN_OR_RETURN(core::EncodedImage color,
                       pipeline::EncodeColorJpeg(frame.color, encoding.images));
  sizes.color = color.bytes.size();
  if (frame.depth.empty() || !encoding.depth) return sizes;
  EXO_ASSIGN_OR_RETURN(
      core::EncodedImage depth,
      pipeline::EncodeKeyframeDepth(frame.depth, frame.depth_scale_m, noise, encoding.images));
  sizes.depth = depth.bytes.size();
  return sizes;
}

// Length of the ground-truth body path in the horizontal plane [m] (bounce and sway excluded
// only as far as they are vertical) and in 3D.
std::pair<double, double> PathLength(const core::Trajectory& trajectory) {
  double horizontal = 0.0, full = 0.0;
  for (size_t i = 1; i < trajectory.size(); ++i) {
    const Eigen::Vector3d d =
        trajectory[i].T_world_body.translation() - trajectory[i - 1].T_world_body.translation();
    horizontal += d.head<2>().norm();
    full += d.norm();
  }
  return {horizontal, full};
}

int Usage() {
  std::cerr << "usage: exo_store_whatif --dataset DIR [--db FILE] [--rgbd-sensor NAME] [--json]\n";
  return 2;
}

int Run(int argc, char** argv) {
  std::string dataset, db, rgbd_sensor;
  bool json = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--json") {
      json = true;
    } else if (i + 1 < argc && (arg == "--dataset" || arg == "--db" || arg == "--rgbd-sensor")) {
      (arg == "--dataset" ? dataset : arg == "--db" ? db : rgbd_sensor) = argv[++i];
    } else {
      return Usage();
    }
  }
  if (dataset.empty()) return Usage();

  auto sequence = pipeline::OpenSequence(dataset);
  if (!sequence.ok()) {
    std::cerr << "exo_store_whatif: " << sequence.status().message() << "\n";
    return 1;
  }
  const pipeline::SensorStream* stream = rgbd_sensor.empty()
                                             ? sequence->FindFirst(pipeline::SensorKind::kRgbd)
                                             : sequence->Find(rgbd_sensor);
  if (stream == nullptr || sequence->groundtruth.empty()) {
    std::cerr << "exo_store_whatif: " << dataset << " needs an RGB-D stream and groundtruth\n";
    return 1;
  }
  std::vector<std::optional<core::SE3>> poses;
  for (const pipeline::FrameRecord& frame : stream->frames) {
    auto T = core::InterpolatePose(sequence->groundtruth, frame.timestamp_s);
    poses.push_back(T.ok() ? std::optional<core::SE3>(*T) : std::nullopt);
  }
  const auto [walked_m, walked_3d_m] = PathLength(sequence->groundtruth);

  // Encode each frame any rule picks once per encoding.
  std::map<size_t, std::vector<EncodedSizes>> sizes;
  std::vector<std::vector<size_t>> selections;
  for (const Rule& rule : Rules()) selections.push_back(SelectFrames(poses, rule));
  for (const auto& frames : selections) {
    for (size_t index : frames) {
      if (sizes.count(index) > 0) continue;
      auto frame = pipeline::LoadRgbdFrame(*stream, index);
      if (!frame.ok()) {
        std::cerr << "exo_store_whatif: frame " << index << ": " << frame.status().message()
                  << "\n";
        return 1;
      }
      for (const Encoding& encoding : Encodings()) {
        auto encoded = Encode(*frame, stream->sensor.depth_noise, encoding);
        if (!encoded.ok()) {
          std::cerr << "exo_store_whatif: " << encoded.status().message() << "\n";
          return 1;
        }
        sizes[index].push_back(*encoded);
      }
    }
  }

  nlohmann::json out{{"dataset", dataset},
                     {"rgbd_sensor", stream->sensor.name},
                     {"frames", stream->frames.size()},
                     {"walked_m", walked_m},
                     {"walked_3d_m", walked_3d_m}};
  for (size_t r = 0; r < Rules().size(); ++r) {
    for (size_t e = 0; e < Encodings().size(); ++e) {
      size_t color = 0, depth = 0;
      for (size_t index : selections[r]) {
        color += sizes[index][e].color;
        depth += sizes[index][e].depth;
      }
      out["variants"].push_back({{"rule", Rules()[r].name},
                                 {"encoding", Encodings()[e].name},
                                 {"keyframes", selections[r].size()},
                                 {"color_bytes", color},
                                 {"depth_bytes", depth},
                                 {"bytes_per_m", (color + depth) / walked_m}});
    }
  }
  if (!db.empty()) {
    storage::SqliteMapStoreOptions options;
    options.read_only = true;
    auto store = storage::OpenSqliteMapStore(db, options);
    auto stats = store.ok() ? (*store)->Stats() : StatusOr<storage::StoreStats>(store.status());
    if (!stats.ok()) {
      std::cerr << "exo_store_whatif: " << stats.status().message() << "\n";
      return 1;
    }
    const auto& default_variant = out["variants"][0];
    const int64_t emulated = default_variant["color_bytes"].get<int64_t>() +
                             default_variant["depth_bytes"].get<int64_t>();
    out["check"] = {{"store_blob_bytes", stats->blob_bytes},
                    {"emulated_default_bytes", emulated},
                    {"match", stats->blob_bytes == emulated}};
  }
  if (json) {
    std::cout << out.dump(2) << "\n";
    return 0;
  }
  // A matrix: one row per rule, one column per encoding, MB per ground-truth metre.
  std::printf("%s (%s, %zu frames), ground-truth path %.2f m horizontal (%.2f m 3D)\n\n",
              dataset.c_str(), stream->sensor.name.c_str(), stream->frames.size(), walked_m,
              walked_3d_m);
  const size_t columns = Encodings().size();
  for (size_t e = 0; e < columns; ++e) {
    const auto& v = out["variants"][e];  // Default rule: kB per keyframe of each encoding.
    std::printf("  E%zu = %-38s %6.1f kB/kf (colour %.1f + depth %.1f)\n", e,
                Encodings()[e].name.c_str(),
                (v["color_bytes"].get<double>() + v["depth_bytes"].get<double>()) / 1e3 /
                    v["keyframes"].get<double>(),
                v["color_bytes"].get<double>() / 1e3 / v["keyframes"].get<double>(),
                v["depth_bytes"].get<double>() / 1e3 / v["keyframes"].get<double>());
  }
  std::printf("\n%-28s %4s", "MB/m   keyframe rule", "kf");
  for (size_t e = 0; e < columns; ++e) std::printf("     E%zu", e);
  std::printf("\n");
  for (size_t r = 0; r < Rules().size(); ++r) {
    std::printf("%-28s %4zu", Rules()[r].name.c_str(), selections[r].size());
    for (size_t e = 0; e < columns; ++e) {
      std::printf(" %6.3f", out["variants"][r * columns + e]["bytes_per_m"].get<double>() / 1e6);
    }
    std::printf("\n");
  }
  if (out.contains("check")) {
    std::printf("check: store blobs %lld bytes, emulated default %lld bytes: %s\n",
                out["check"]["store_blob_bytes"].get<long long>(),
                out["check"]["emulated_default_bytes"].get<long long>(),
                out["check"]["match"].get<bool>() ? "match" : "MISMATCH");
  }
  return 0;
}

}  // namespace
}  // namespace exo::bench

int main(int argc, char** argv) { return exo::bench::Run(argc, argv); }
