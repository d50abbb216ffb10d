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

StatusOr<TerrainMapper> TerrainMapper::Create(const Sequence& sequence,
                                              const core::Trajectory& poses,
                                              const TerrainMapperOptions& options) {
  EXO_RETURN_IF_ERROR(options.Validate());
  TerrainMapper mapper(sequence, poses, options);
  for (const std::string& name : options.sensors) {
    const SensorStream* s = sequence.Find(name);
    if (s == nullptr || s->sensor.kind != SensorKind::kRgbd) {
      return InvalidArgumentError("terrain: no RGB-D stream named '" + name + "'");
    }
  }
  for (const SensorStream& s : sequence.streams) {
    if (s.sensor.kind != SensorKind::kRgbd) continue;
    if (!options.sensors.empty() && std::find(options.sensors.begin(), options.sensors.end(),
                                              s.sensor.name) == options.sensors.end()) {
      continue;
    }
    EXO_ASSIGN_OR_RETURN(DepthProjector projector,
                         DepthProjector::Create(s.sensor.intrinsics, s.sensor.depth_scale_m,
                                                s.sensor.depth_noise, options.depth));
    const size_t k = mapper.streams_.size();
    mapper.streams_.push_back(&s);
    mapper.projectors_.push_back(std::move(projector));
    for (size_t i = 0; i < s.frames.size(); ++i) {
      mapper.frames_.push_back({s.frames[i].timestamp_s, k, i});
    }
  }
  if (mapper.streams_.empty()) {
    return FailedPreconditionError(sequence.root + ": no RGB-D stream to map terrain from");
  }
  std::stable_sort(mapper.frames_.begin(), mapper.frames_.end(),
                   [](const Frame& a, const Frame& b) { return a.t < b.t; });
  return mapper;
}

Status TerrainMapper::AdvanceTo(double t_s) {
  for (; next_ < frames_.size() && frames_[next_].t <= t_s; ++next_) {
    const Frame& f = frames_[next_];
    StatusOr<core::SE3> T_world_body = core::InterpolatePose(*poses_, f.t);
    if (!T_world_body.ok()) {
      ++stats_.frames_without_pose;
      continue;
    }
    const SensorStream& stream = *streams_[f.stream];
    auto start = std::chrono::steady_clock::now();
    EXO_ASSIGN_OR_RETURN(cv::Mat depth, LoadDepthImage(stream, f.index));
    stats_.decode_s += Seconds(start);
    start = std::chrono::steady_clock::now();
    const core::SE3 T_world_camera = *T_world_body * stream.sensor.T_body_sensor;
    EXO_RETURN_IF_ERROR(projectors_[f.stream]
                            .Project(depth, T_world_camera, &scratch_, &free_space_scratch_)
                            .WithContext(stream.frames[f.index].depth_path));
    map_.MoveTo(T_world_body->translation().head<2>());
    const float ceiling = static_cast<float>(T_world_camera.translation().z() +
                                             options_.depth.max_height_above_sensor_m);
    stats_.measurements += map_.AddScan(scratch_, ceiling);
    map_.AddFreeSpace(T_world_camera.translation().cast<float>(), free_space_scratch_);
    stats_.integrate_s += Seconds(start);
    ++stats_.frames;
  }
  return Status::Ok();
}

core::GridMap TerrainMapper::Submap(const core::SE3& T_world_body) const {
  return map_.Submap(T_world_body, options_.submap_length_m,
                     options_.depth.max_height_above_sensor_m);
}

}  // namespace exo::pipeline::terrain
