exo_library(exo_core
  SOURCES
    camera_model.cc
    grid_map.cc
    grid_mesh.cc
    image_header.cc
    internal/equidistant_camera.cc
    internal/pinhole_radtan_camera.cc
    json_forms.cc
    map_sink.cc
    se3.cc
    status.cc
    trajectory.cc
  PUBLIC_DEPS Eigen3::Eigen opencv_core nlohmann_json::nlohmann_json)

exo_test(core_test
  SOURCES
    camera_model_test.cc
    grid_map_test.cc
    grid_mesh_test.cc
    json_forms_test.cc
    se3_test.cc
    status_test.cc
    trajectory_test.cc
  DEPS exo_core opencv_calib3d)
