// Terrain mapping over a recorded sequence: the depth of every RGB-D stream (both RealSense units
// of the rig, with their extrinsics) integrated in time order at sensor rate into one rolling
// elevation map that follows the body, and on request the submap around a keyframe.
#ifndef EXO_PIPELINE_TERRAIN_TERRAIN_MAPPER_H_
#define EXO_PIPELINE_TERRAIN_TERRAIN_MAPPER_H_

#include <string>

#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/grid_map.h"
#include "core/se3.h"
#include "core/status.h"
#include "core/trajectory.h"
#include "pipeline/dataset/sequence.h"
#include "pipeline/terrain/depth_projector.h"
#include "pipeline/terrain/elevation_map.h"

namespace exo::pipeline::terrain {

struct TerrainMapperOptions {
  ElevationMapOptions map;
  DepthProjectorOptions depth;
  double submap_length_m = 4.0;      // Side of each keyframe's submap [m]. Issue default: 4 m.
  std::vector<std::string> sensors;  // RGB-D streams to integrate, by name. Empty = all.
  Status Validate() const;
};

struct TerrainStats {
  size_t frames = 0;               // Depth frames integrated.
  size_t frames_without_pose = 0;  // Outside the trajectory: skipped.
  size_t measurements = 0;         // Height measurements fused.
  double decode_s = 0;             // Reading depth PNGs.
  double integrate_s = 0;          // Projection and fusion.
};

class TerrainMapper {
 public:
  // `poses`: T_world_body of the sequence (odometry or ground truth), interpolated per frame.
  // Fails when no selected stream is RGB-D.
  static StatusOr<TerrainMapper> Create(const Sequence& sequence, const core::Trajectory& poses,
                                        const TerrainMapperOptions& options = {});

  // For a live loop: the sequence's RGB-D streams (their sensor descriptions only), with depth
  // frames arriving through Integrate at the poses they come with.
  static StatusOr<TerrainMapper> CreateLive(const Sequence& sequence,
                                            const TerrainMapperOptions& options = {});

  // Integrates, in time order, every depth frame up to and including time `t_s` not yet
  // integrated. A frame that cannot be decoded fails naming its file. Not for a live mapper.
  Status AdvanceTo(double t_s);

  // The index of RGB-D stream `sensor_name` among those integrated, or -1 (not RGB-D, or not
  // selected by TerrainMapperOptions::sensors).
  int StreamIndex(const std::string& sensor_name) const;
  // Integrates one depth image (CV_16UC1) of stream `stream` (StreamIndex) taken at body pose
  // T_world_body. Frames in time order.
  Status Integrate(int stream, const cv::Mat& depth, const core::SE3& T_world_body);

  // The submap of a node at T_world_body (ElevationMap::Submap; cells more than the depth
  // options' max_height_above_sensor_m above the node are another floor's and left out).
  core::GridMap Submap(const core::SE3& T_world_body) const;

  const ElevationMap& map() const { return map_; }
  const TerrainStats& stats() const { return stats_; }

 private:
  struct Frame {
    double t;
    size_t stream;  // Index into streams_.
    size_t index;   // Frame of that stream.
  };
  TerrainMapper(const core::Trajectory* poses, const TerrainMapperOptions& options)
      : poses_(poses), options_(options), map_(options.map) {}
  Status AddStreams(const Sequence& sequence);

  const core::Trajectory* poses_;  // Null for a live mapper.
  TerrainMapperOptions options_;
  ElevationMap map_;
  std::vector<const SensorStream*> streams_;
  std::vector<DepthProjector> projectors_;
  std::vector<Frame> frames_;  // All depth frames, by time.
  size_t next_ = 0;
  std::vector<HeightMeasurement> scratch_;
  std::vector<Eigen::Vector3f> free_space_scratch_;
  TerrainStats stats_;
};

}  // namespace exo::pipeline::terrain

#endif  // EXO_PIPELINE_TERRAIN_TERRAIN_MAPPER_H_
