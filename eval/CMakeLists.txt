# DESIGN.md lists eval as depending on core only. The plots (trajectory, line, room map) and the
# terrain renders (terrain_render.cc) also need OpenCV imgproc (drawing) and imgcodecs (PNG
# encoding); core already pulls in opencv_core, so these two are linked PRIVATE as an
# implementation detail and no OpenCV type appears in eval's headers.
exo_library(exo_eval
  SOURCES
    association.cc
    ate.cc
    internal/plot_util.cc
    line_plot.cc
    point_index.cc
    room_map_plot.cc
    rpe.cc
    terrain_eval.cc
    terrain_render.cc
    trajectory_plot.cc
    yaw_alignment.cc
  PUBLIC_DEPS exo_core
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs)

exo_test(eval_test
  SOURCES
    ate_test.cc
    line_plot_test.cc
    rpe_test.cc
    terrain_eval_test.cc
    terrain_render_test.cc
    trajectory_plot_test.cc
  DEPS exo_eval opencv_imgcodecs)
