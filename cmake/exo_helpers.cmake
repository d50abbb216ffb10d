# Warnings for the project's own targets (third-party and generated code stay quiet).
function(exo_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow=local -Wnon-virtual-dtor -Wcast-align
    # Designated initializers leave the other members at their defaults on purpose; GCC 12 warns.
    -Wno-missing-field-initializers
    -Werror=return-type -Werror=uninitialized -Werror=maybe-uninitialized
    -Werror=delete-non-virtual-dtor -Werror=format-security -Werror=array-bounds
    -Werror=dangling-pointer -Werror=suggest-override)
endfunction()

# exo_library(name SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
function(exo_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  exo_warnings(${name})
endfunction()

# exo_test(name SOURCES ... DEPS ...): one gtest binary, each TEST registered with ctest.
# ONE_PROCESS: one ctest entry running every test of the binary in one process, for suites whose
# shared fixture (SetUpTestSuite) is expensive; else one ctest entry per test.
function(exo_test name)
  cmake_parse_arguments(ARG "ONE_PROCESS" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    EXO_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    EXO_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
    EXO_BINARY_DIR="${CMAKE_BINARY_DIR}")
  exo_warnings(${name})
  if(ARG_ONE_PROCESS)
    add_test(NAME ${name} COMMAND ${name})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()
