#include "pipeline/terrain/terrain_mapper.h"

#include <algorithm>
#include <chrono>

#include <opencv2/core/mat.hpp>

namespace exo::pipeline::terrain {
namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace

Status TerrainMapperOptions::Validate() const {
  EXO_RETURN_IF_ERROR(map.Validate());
  EXO_RETURN_IF_ERROR(depth.Validate());
  if (!(submap_length_m >= map.resolution_m)) {
    return InvalidArgumentError("submap length must be at least one cell");
  }
  // A submap at any heading must fit the window around the body: half its diagonal.
  if (submap_length_m * 0.7072 > 0.5 * map.length_m) {
    return InvalidArgumentError("submap of " + std::to_string(submap_length_m) +
                                " m does not fit the rolling window of " +
                                std::to_string(map.length_m) + " m at every heading");
  }
  return Status::Ok();
}

Status TerrainMapper::AddStreams(const Sequence& sequence) {
  for (const std::string& name : options_.sensors) {
    const SensorStream* s = sequence.Find(name);
    if (s == nullptr || s->sensor.kind != SensorKind::kRgbd) {
      return InvalidArgumentError("terrain: no RGB-D stream named '" + name + "'");
    }
  }
  for (const SensorStream& s : sequence.streams) {
    if (s.sensor.kind != SensorKind::kRgbd) continue;
    if (!options_.sensors.empty() && std::find(options_.sensors.begin(), options_.sensors.end(),
                                               s.sensor.name) == options_.sensors.end()) {
      continue;
    }
    EXO_ASSIGN_OR_RETURN(DepthProjector projector,
                         DepthProjector::Create(s.sensor.intrinsics, s.sensor.depth_scale_m,
                                                s.sensor.depth_noise, options_.depth));
    streams_.push_back(&s);
    projectors_.push_back(std::move(projector));
  }
  if (streams_.empty()) {
    return FailedPreconditionError(sequence.root + ": no RGB-D stream to map terrain from");
  }
  return Status::Ok();
}

StatusOr<TerrainMapper> TerrainMapper::Create(const Sequence& sequence,
                                              const core::Trajectory& poses,
                                              const TerrainMapperOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  TerrainMapper mapper(&poses, options);
  EXO_RETURN_IF_ERROR(mapper.AddStreams(sequence));
  for (size_t k = 0; k < mapper.streams_.size(); ++k) {
    for (size_t i = 0; i < mapper.streams_[k]->frames.size(); ++i) {
      mapper.frames_.push_back({mapper.streams_[k]->frames[i].timestamp_s, k, i});
    }
  }
  std::stable_sort(mapper.frames_.begin(), mapper.frames_.end(),
                   [](const Frame& a, const Frame& b) { return a.t < b.t; });
  return mapper;
}

StatusOr<TerrainMapper> TerrainMapper::CreateLive(const Sequence& sequence,
                                                  const TerrainMapperOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  TerrainMapper mapper(nullptr, options);
  EXO_RETURN_IF_ERROR(mapper.AddStreams(sequence));
  return mapper;
}

int TerrainMapper::StreamIndex(const std::string& sensor_name) const {
  for (size_t k = 0; k < streams_.size(); ++k) {
    if (streams_[k]->sensor.name == sensor_name) return static_cast<int>(k);
  }
  return -1;
}

Status TerrainMapper::AdvanceTo(double t_s) {
  if (poses_ == nullptr) return FailedPreconditionError("terrain: a live mapper has no recording");
  for (; next_ < frames_.size() && frames_[next_].t <= t_s; ++next_) {
    const Frame& f = frames_[next_];
    StatusOr<core::SE3> T_world_body = core::InterpolatePose(*poses_, f.t);
    if (!T_world_body.ok()) {
      ++stats_.frames_without_pose;
      continue;
    }
    const SensorStream& stream = *streams_[f.stream];
    const auto start = std::chrono::steady_clock::now();
    EXO_ASSIGN_OR_RETURN(cv::Mat depth, LoadDepthImage(stream, f.index));
    stats_.decode_s += Seconds(start);
    EXO_RETURN_IF_ERROR(Integrate(static_cast<int>(f.stream), depth, *T_world_body)
                            .WithContext(stream.frames[f.index].depth_path));
  }
  return Status::Ok();
}

Status TerrainMapper::Integrate(int stream, const cv::Mat& depth, const core::SE3& T_world_body) {
  if (stream < 0 || stream >= static_cast<int>(streams_.size())) {
    return InvalidArgumentError("terrain: no integrated RGB-D stream " + std::to_string(stream));
  }
  const auto start = std::chrono::steady_clock::now();
  const SensorStream& s = *streams_[static_cast<size_t>(stream)];
  const core::SE3 T_world_camera = T_world_body * s.sensor.T_body_sensor;
  EXO_RETURN_IF_ERROR(projectors_[static_cast<size_t>(stream)].Project(
      depth, T_world_camera, &scratch_, &free_space_scratch_));
  map_.MoveTo(T_world_body.translation().head<2>());
  const float ceiling = static_cast<float>(T_world_camera.translation().z() +
                                           options_.depth.max_height_above_sensor_m);
  stats_.measurements += map_.AddScan(scratch_, ceiling);
  map_.AddFreeSpace(T_world_camera.translation().cast<float>(), free_space_scratch_);
  stats_.integrate_s += Seconds(start);
  ++stats_.frames;
  return Status::Ok();
}

core::GridMap TerrainMapper::Submap(const core::SE3& T_world_body) const {
  return map_.Submap(T_world_body, options_.submap_length_m,
                     options_.depth.max_height_above_sensor_m);
}

}  // namespace exo::pipeline::terrain
