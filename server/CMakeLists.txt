# The web viewer (issue 10), compiled into the server.
set(EXO_UI_FILES
  ${PROJECT_SOURCE_DIR}/clients/web/index.html
  ${PROJECT_SOURCE_DIR}/clients/web/app.js
  ${PROJECT_SOURCE_DIR}/clients/web/viewer.css)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/ui_assets.cc
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/ui_assets.cc "-DFILES=${EXO_UI_FILES}"
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${EXO_UI_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the web viewer's files"
  VERBATIM)

exo_library(exo_server
  SOURCES
    auth.cc
    internal/guarded_server.cc
    internal/http.cc
    internal/merge_worker.cc
    internal/records.cc
    internal/response_cache.cc
    map_routes.cc
    map_server.cc
    merge_routes.cc
    merge_job.cc
    metrics.cc
    relocalisation_index.cc
    relocalise_routes.cc
    relocaliser_cache.cc
    session_routes.cc
    version_routes.cc
    version_edit.cc
    viewer_routes.cc
    terrain_view.cc
    ${CMAKE_CURRENT_BINARY_DIR}/ui_assets.cc
  PUBLIC_DEPS exo_core exo_storage exo_place exo_pipeline
  PRIVATE_DEPS exo_api exo_eval PkgConfig::HTTPLIB Threads::Threads OpenSSL::Crypto
    nlohmann_json::nlohmann_json opencv_imgcodecs)

exo_test(server_test
  SOURCES map_server_test.cc server_security_test.cc server_connection_test.cc
    server_bad_input_test.cc viewer_routes_test.cc
  DEPS exo_server exo_api PkgConfig::HTTPLIB nlohmann_json::nlohmann_json opencv_imgcodecs)

# Relocalisation against a map the mapper stored (7-Scenes RedKitchen): one map for all tests.
exo_test(relocalisation_index_test ONE_PROCESS
  SOURCES relocalisation_index_test.cc
  DEPS exo_server exo_pipeline exo_place exo_storage opencv_core)

