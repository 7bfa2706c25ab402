# kinetrace::smoothing — filters, cutoff selectors, GCV splines, parametric fits.
# Depends on kinetrace::core and Eigen only (no OpenCV).
kt_add_library(smoothing)
target_link_libraries(kt_smoothing PUBLIC kinetrace::core Eigen3::Eigen Threads::Threads
  PRIVATE $<BUILD_INTERFACE:kt_warnings>)

