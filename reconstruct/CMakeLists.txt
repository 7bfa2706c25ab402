# kinetrace::reconstruct — detection, triangulation, residuals, the systematic/random decision.
# Depends on kinetrace::core, kinetrace::vision, kinetrace::calib, Eigen, OpenCV and Ceres.
kt_add_library(reconstruct)
target_link_libraries(kt_reconstruct PUBLIC kinetrace::core kinetrace::vision kinetrace::calib Eigen3::Eigen
  Threads::Threads
  PRIVATE opencv_core opencv_imgproc Ceres::ceres $<BUILD_INTERFACE:kt_json>
  $<BUILD_INTERFACE:kt_warnings>)

