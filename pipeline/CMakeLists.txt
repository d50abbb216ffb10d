exo_library(exo_pipeline
  SOURCES
    dataset/euroc_sequence.cc
    dataset/exosense_sequence.cc
    dataset/internal/text_index.cc
    dataset/sequence.cc
    dataset/tum_sequence.cc
    graph/loop_closer.cc
    graph/odometry_edges.cc
    graph/pose_graph.cc
    keyframe_selector.cc
    live/internal/frame_sets.cc
    live/live_loop.cc
    live/sensor_source.cc
    merge/internal/merge_terrain.cc
    merge/session_merge.cc
    keyframe_encoder.cc
    odometry/epipolar.cc
    odometry/feature_tracker.cc
    odometry/imu_factor.cc
    odometry/imu_preintegration.cc
    odometry/internal/klt.cc
    odometry/internal/observation_cost.cc
    odometry/odometry.cc
    odometry/stereo_matcher.cc
    odometry/window_estimator.cc
    offline_mapper.cc
    room_prototypes.cc
    session_writer.cc
    terrain/depth_projector.cc
    terrain/elevation_map.cc
    terrain/accessibility.cc
    terrain/reachability.cc
    terrain/room_fusion.cc
    terrain/terrain_mapper.cc
    terrain/traversability.cc
  PUBLIC_DEPS exo_core exo_rooms
  PRIVATE_DEPS exo_place opencv_imgcodecs opencv_imgproc opencv_video nlohmann_json::nlohmann_json Ceres::ceres)

exo_test(pipeline_test
  SOURCES
    dataset/euroc_sequence_test.cc
    dataset/exosense_sequence_test.cc
    dataset/sequence_test.cc
    keyframe_encoder_test.cc
    keyframe_selector_test.cc
    live/internal/frame_sets_test.cc
    odometry/epipolar_test.cc
    odometry/feature_tracker_test.cc
    odometry/stereo_matcher_test.cc
  DEPS exo_pipeline exo_sim opencv_calib3d opencv_imgcodecs)

# IMU preintegration and factor: its own binary so it runs in ~1 s without the dataset tests.
exo_test(imu_preintegration_test
  SOURCES
    odometry/imu_preintegration_test.cc
  DEPS exo_pipeline exo_sim Ceres::ceres)

exo_test(odometry_test
  SOURCES odometry/window_estimator_test.cc odometry/internal/observation_cost_test.cc
  DEPS exo_pipeline exo_sim exo_eval Ceres::ceres)

# The whole odometry on damaged inputs: one simulated walk shared by all its tests. Long (see
# EXO_LONG_TESTS): the tracker's and the estimator's own tests cover the same code under the
# sanitizers.
if(EXO_LONG_TESTS)
  exo_test(odometry_frontend_test ONE_PROCESS
    SOURCES odometry/odometry_test.cc
    DEPS exo_pipeline exo_sim exo_eval opencv_imgcodecs)
endif()

# Terrain: elevation map, room fusion, traversability, accessibility on hand-made grids.
exo_test(terrain_test
  SOURCES terrain/terrain_test.cc terrain/accessibility_test.cc
  DEPS exo_pipeline opencv_core)

# Pose graph (issue 7): hand-made graphs, runs in well under a second.
exo_test(pose_graph_test
  SOURCES graph/pose_graph_test.cc
  DEPS exo_pipeline)

# Loop closer on 7-Scenes images: a drifted revisit closed, an aliased one dropped.
exo_test(loop_closer_test
  SOURCES graph/loop_closer_test.cc
  DEPS exo_pipeline exo_place opencv_core)

# Merge terrain change detection (issue 9) on hand-made room grids.
exo_test(merge_terrain_test
  SOURCES merge/merge_terrain_test.cc
  DEPS exo_pipeline)

add_subdirectory(place)
add_subdirectory(rooms)
