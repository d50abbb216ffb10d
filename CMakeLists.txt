cmake_minimum_required(VERSION 3.25)
project(exosense VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(EXO_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(EXO_BUILD_BENCHMARKS "Build the benchmarks in bench/" ON)
# RelWithDebInfo's debug information is line tables only (-g1, after CMake's -g): enough for
# backtraces, perf and the sanitizers' reports, and the template-heavy files (Ceres, Eigen) compile
# ~1/3 faster with objects ~8x smaller. ON for variables in a debugger.
option(EXO_FULL_DEBUG_INFO "Full debug information (-g) in RelWithDebInfo builds" OFF)
if(NOT EXO_FULL_DEBUG_INFO)
  add_compile_options($<$<CONFIG:RelWithDebInfo>:-g1>)
endif()
# The long end-to-end runs (whole simulated walks through the CLI, the server and the browser)
# exercise code the unit, security and store tests already run under the sanitizers; there they
# would take ~10x longer, so a sanitizer build leaves them out unless asked.
if(EXO_SANITIZE)
  set(EXO_LONG_TESTS_DEFAULT OFF)
else()
  set(EXO_LONG_TESTS_DEFAULT ON)
endif()
option(EXO_LONG_TESTS "Build and register the long simulated end-to-end tests" ${EXO_LONG_TESTS_DEFAULT})

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

if(EXO_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

include(cmake/exo_helpers.cmake)

# Third-party dependencies: Debian 12 packages only (see scripts/setup.sh).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d)
find_package(Ceres REQUIRED)
find_package(TBB REQUIRED)  # Tasks within one request (ORB's pyramid levels, decoding).
find_package(SQLite3 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(Protobuf REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)

enable_testing()
include(GoogleTest)

# Module order follows DESIGN.md's module table: each depends only on those above it.
add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(eval)
add_subdirectory(pipeline)
add_subdirectory(storage)
add_subdirectory(api)
add_subdirectory(server)
add_subdirectory(clients)
add_subdirectory(tests)
if(EXO_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
