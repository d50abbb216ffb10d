# Room labels and rooms (paper III-C, issue 7 item 3): labellers (ONNX image encoder via OpenCV
# DNN, device-supplied embeddings, built-in appearance prototypes, clinician overrides) and the
# segmentation of labelled keyframes into rooms split by floor and spatial connectivity.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc dnn)

exo_library(exo_rooms
  SOURCES
    clinician_labels.cc
    onnx_room_labeler.cc
    prototype_room_labeler.cc
    room_classes.cc
    room_labeler.cc
    room_segmentation.cc
  PUBLIC_DEPS exo_core
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_dnn nlohmann_json::nlohmann_json)

exo_test(rooms_test
  SOURCES
    onnx_room_labeler_test.cc
    prototype_room_labeler_test.cc
    room_classes_test.cc
    room_segmentation_test.cc
  DEPS exo_rooms opencv_core opencv_imgproc)

# Accuracy of the built-in labeller on a simulated home (BENCHMARKS.md "Rooms (issue 7)").
add_executable(exo_room_label_eval room_label_eval.cc)
set_target_properties(exo_room_label_eval PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
target_link_libraries(exo_room_label_eval PRIVATE exo_rooms exo_pipeline exo_place opencv_core opencv_imgcodecs)
exo_warnings(exo_room_label_eval)
