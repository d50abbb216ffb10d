# The device client library the exoskeleton links (issue 8).
exo_library(exo_device_client
  SOURCES device/device_client.cc
  PUBLIC_DEPS exo_core exo_api
  PRIVATE_DEPS PkgConfig::HTTPLIB Threads::Threads)

exo_library(exo_clients
  SOURCES
    cli/commands.cc
    cli/db_command.cc
    cli/eval_command.cc
    cli/eval_rooms_command.cc
    cli/eval_terrain_command.cc
    cli/eval_terrain_context.cc
    cli/eval_traversability_command.cc
    cli/flags.cc
    cli/map_command.cc
    cli/mapper_flags.cc
    cli/run_command.cc
    cli/merge_command.cc
    cli/odometry_command.cc
    cli/progress.cc
    cli/push_command.cc
    cli/relocalize_command.cc
    cli/report_command.cc
    cli/report_experiments.cc
    cli/report_service.cc
    cli/serve_command.cc
    cli/sim_command.cc
    cli/store_access.cc
    cli/truth_alignment.cc
    cli/rooms_command.cc
    cli/terrain_command.cc
    cli/token_command.cc
    cli/vocab_command.cc
  PUBLIC_DEPS exo_core
  PRIVATE_DEPS exo_pipeline exo_place exo_storage exo_server exo_sim exo_eval exo_device_client
    nlohmann_json::nlohmann_json Threads::Threads)

add_executable(exosense cli/main.cc)
target_link_libraries(exosense PRIVATE exo_clients)
exo_warnings(exosense)

exo_test(clients_test
  SOURCES
    cli/db_command_test.cc
    cli/eval_command_test.cc
    cli/eval_terrain_command_test.cc
    cli/flags_test.cc
    cli/relocalize_command_test.cc
    cli/truth_alignment_test.cc
  DEPS exo_clients exo_storage exo_sim exo_pipeline nlohmann_json::nlohmann_json SQLite::SQLite3
    opencv_imgcodecs)

# `exosense run`: one process, so its cases share one simulated walk.
exo_test(run_command_test ONE_PROCESS
  SOURCES cli/run_command_test.cc
  DEPS exo_clients exo_sim nlohmann_json::nlohmann_json opencv_imgcodecs)

exo_test(device_client_test
  SOURCES device/device_client_test.cc
  DEPS exo_device_client exo_server exo_storage)
