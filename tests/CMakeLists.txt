exo_test(e2e_test
  SOURCES e2e_map_serve_test.cc
  DEPS exo_api exo_pipeline PkgConfig::HTTPLIB nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc)
# The end-to-end test runs the real CLI binary.
add_dependencies(e2e_test exosense)

exo_test(integration_test
  SOURCES offline_mapper_test.cc
  DEPS exo_pipeline exo_storage)

# Map store reliability (issue 4): crash loop, fault injection, byte flips, concurrent readers.
# store_ingest_child is the "device" the crash loop kills with SIGKILL. fault_vfs.cc is test-only
# infrastructure, so it is compiled into this test rather than into exo_storage.
add_executable(store_ingest_child store_ingest_child.cc)
set_target_properties(store_ingest_child PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
target_link_libraries(store_ingest_child PRIVATE exo_storage)
exo_warnings(store_ingest_child)

exo_test(store_reliability_test
  SOURCES
    store_byte_flip_test.cc
    store_concurrency_test.cc
    store_crash_loop_test.cc
    store_fault_injection_test.cc
    store_reliability.cc
    ${PROJECT_SOURCE_DIR}/storage/internal/fault_vfs.cc
  DEPS exo_storage SQLite::SQLite3 Threads::Threads)
target_compile_definitions(store_reliability_test PRIVATE
  EXO_INGEST_CHILD="$<TARGET_FILE:store_ingest_child>")
add_dependencies(store_reliability_test store_ingest_child)

# A client nobody on the C++ side wrote (issue 8): Python with protoc-generated classes and
# python3-requests, against the real binary. Debian's interpreter, where python3-protobuf lives.
add_test(NAME PythonClientFlowTest
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python/client_flow_test.py
          $<TARGET_FILE:exosense> ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/../shared/data)
set_tests_properties(PythonClientFlowTest PROPERTIES TIMEOUT 300)

# The server behind a real nginx with deploy/nginx/exosense.conf (issue 8).
add_test(NAME NginxDeployTest
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/nginx/nginx_test.py
          $<TARGET_FILE:exosense> ${PROJECT_SOURCE_DIR})
set_tests_properties(NginxDeployTest PROPERTIES TIMEOUT 120)

# The live loop (issue 24): live/batch equivalence, slow stages, a stream that stops, a server
# outage while streaming. One process: the simulated walk is shared; three cases run in real time
# (5 s each).
exo_test(live_loop_test ONE_PROCESS
  SOURCES live_loop_test.cc
  DEPS exo_pipeline exo_place exo_sim exo_storage exo_server exo_device_client)

# The long end-to-end runs (EXO_LONG_TESTS, off in a sanitizer build): whole simulated walks
# through the real binary. What they call is covered under the sanitizers by the unit, store,
# security and short end-to-end tests above.
if(EXO_LONG_TESTS)
  # The server flow (issue 8): a simulated session mapped, pushed, committed, relocalised against
  # over HTTP, browsed by a clinician.
  exo_test(server_flow_test ONE_PROCESS
    SOURCES e2e_server_flow_test.cc
    DEPS exo_api PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
  add_dependencies(server_flow_test exosense)

  exo_test(sim_integration_test
    SOURCES sim_map_test.cc
    DEPS exo_pipeline exo_storage nlohmann_json::nlohmann_json opencv_imgcodecs)
  add_dependencies(sim_integration_test exosense)

  # Merge jobs (issue 9): simulated sessions folded into a map through the CLI, the library and the
  # server; another home refused; a merge killed half-way. One process: the simulations are shared.
  exo_test(merge_test ONE_PROCESS
    SOURCES e2e_merge_test.cc
    DEPS exo_server exo_api exo_storage exo_place exo_pipeline PkgConfig::HTTPLIB
      nlohmann_json::nlohmann_json)
  add_dependencies(merge_test exosense)
  # Four simulations with the full rig: ~1 min in release.
  set_tests_properties(merge_test PROPERTIES TIMEOUT 900)

  # The clinician web viewer (issue 10) in Debian's chromium, driven by playwright-core from
  # clients/web/node_modules (scripts/setup.sh runs npm ci): a simulated two-floor home is mapped,
  # served, and browsed; screenshots go to tests/artefacts/viewer in the build folder.
  add_test(NAME ViewerBrowserTest
    COMMAND node ${CMAKE_CURRENT_SOURCE_DIR}/web/viewer_test.mjs $<TARGET_FILE:exosense>
            ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/artefacts/viewer)
  set_tests_properties(ViewerBrowserTest PROPERTIES TIMEOUT 600)

  # `exosense report --mode quick` (issue 11): every experiment of the paper through the real binary,
  # ~5 minutes in release.
  exo_test(report_test ONE_PROCESS
    SOURCES e2e_report_test.cc
    DEPS nlohmann_json::nlohmann_json opencv_imgcodecs)
  target_include_directories(report_test PRIVATE ${PROJECT_SOURCE_DIR})
  add_dependencies(report_test exosense)
  set_tests_properties(report_test PROPERTIES TIMEOUT 1200)
endif()
