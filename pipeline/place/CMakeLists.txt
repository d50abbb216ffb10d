# Place recognition and relocalisation (paper III-C, III-F): ORB features, bag of binary words,
# place database, PnP-verified relocaliser.
exo_library(exo_place
  SOURCES
    features.cc
    internal/relocaliser_gates.cc
    localiser.cc
    place_database.cc
    relocaliser.cc
    vocabulary.cc
  PUBLIC_DEPS exo_core
  PRIVATE_DEPS opencv_core opencv_features2d opencv_imgproc opencv_calib3d TBB::tbb)
# Hamming distances are most of the work (vocabulary descent, matching): without -mpopcnt GCC
# calls libgcc's software popcount (29% of a relocalisation in perf). Every x86-64 CPU since
# 2008 (Nehalem, K10) has POPCNT.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_compile_options(exo_place PRIVATE -mpopcnt)
endif()
target_compile_definitions(exo_place PRIVATE
  EXO_DEFAULT_VOCABULARY="${PROJECT_SOURCE_DIR}/data/vocabulary/orb-k10l4.voc")

exo_test(place_test
  SOURCES place_test.cc
  DEPS exo_place exo_pipeline opencv_core opencv_features2d opencv_imgcodecs)
# A binary of its own: linked into place_test it made LeakSanitizer's exit scan crash on a
# dynamic-TLS range (FeaturesTest.LevelByLevel..., which runs OpenCV's thread pool; layout-
# dependent, the test itself passes).
exo_test(relocaliser_gates_test
  SOURCES internal/relocaliser_gates_test.cc
  DEPS exo_place)
