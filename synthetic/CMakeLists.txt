# kinetrace::synthetic — simulated rigs, motions and rendered footage with exact ground truth.
# Depends on kinetrace::core, kinetrace::skeleton, kinetrace::vision (footage writing, the AprilTag
# family table), kinetrace::calib, kinetrace::reconstruct (the decision stage's error kinds that
# faults map to; reconstruct's library never links synthetic, only its tests do), Eigen and OpenCV.
kt_add_library(synthetic)
target_link_libraries(kt_synthetic PUBLIC kinetrace::core kinetrace::skeleton kinetrace::vision kinetrace::calib
  kinetrace::reconstruct Eigen3::Eigen
  Threads::Threads
  PRIVATE opencv_core opencv_imgproc opencv_aruco opencv_imgcodecs opencv_videoio
  tomlplusplus::tomlplusplus $<BUILD_INTERFACE:kt_json> $<BUILD_INTERFACE:kt_warnings>)

