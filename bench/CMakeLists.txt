add_executable(exo_bench store_bench.cc store_payloads.cc)
set_target_properties(exo_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
target_link_libraries(exo_bench PRIVATE exo_pipeline exo_storage benchmark::benchmark opencv_imgcodecs)
target_compile_definitions(exo_bench PRIVATE EXO_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
exo_warnings(exo_bench)

# What-if sizes of the map store under other keyframe rules and encodings (bench/store_size.sh).
add_executable(exo_store_whatif store_size_whatif.cc)
set_target_properties(exo_store_whatif PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
target_link_libraries(exo_store_whatif PRIVATE exo_pipeline exo_storage nlohmann_json::nlohmann_json opencv_imgproc)
exo_warnings(exo_store_whatif)

# Terrain speed targets (issue 6): depth integration, room fusion, traversability.
add_executable(exo_terrain_bench terrain_bench.cc)
set_target_properties(exo_terrain_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
target_link_libraries(exo_terrain_bench PRIVATE exo_pipeline benchmark::benchmark opencv_core)
target_compile_definitions(exo_terrain_bench PRIVATE EXO_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
exo_warnings(exo_terrain_bench)

# Pose-graph optimisation (issue 7): 1,000- and 10,000-node chains with ~10% loop edges.
add_executable(exo_graph_bench graph_bench.cc)
set_target_properties(exo_graph_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
target_link_libraries(exo_graph_bench PRIVATE exo_pipeline benchmark::benchmark)
exo_warnings(exo_graph_bench)

# Relocalisation latency (issue 7): one 7-Scenes query against maps of 1,000 to 10,000 keyframes.
add_executable(exo_reloc_bench reloc_bench.cc)
set_target_properties(exo_reloc_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
target_link_libraries(exo_reloc_bench PRIVATE exo_pipeline exo_place benchmark::benchmark opencv_core opencv_imgproc)
target_compile_definitions(exo_reloc_bench PRIVATE EXO_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
exo_warnings(exo_reloc_bench)

# Server load (issue 8): relocalisation over HTTP/protobuf from 8 devices, browsing, a mixed load.
add_executable(exo_server_load server_load.cc)
set_target_properties(exo_server_load PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
target_link_libraries(exo_server_load PRIVATE exo_server exo_api exo_pipeline exo_place exo_storage
  PkgConfig::HTTPLIB nlohmann_json::nlohmann_json Threads::Threads opencv_imgcodecs opencv_imgproc)
target_compile_definitions(exo_server_load PRIVATE EXO_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data")
exo_warnings(exo_server_load)

# Merge accuracy (issue 9, bench/merge_targets.sh): a session's keyframes in a merged version
# against the simulator's ground truth.
add_executable(exo_merge_eval merge_eval.cc)
set_target_properties(exo_merge_eval PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
target_link_libraries(exo_merge_eval PRIVATE exo_server exo_storage exo_eval nlohmann_json::nlohmann_json)
exo_warnings(exo_merge_eval)
