# kinetrace::calib — boards, intrinsic and multi-camera calibration (Ceres bundle adjustment).
# Depends on kinetrace::core, kinetrace::vision (footage, AprilTag detection), Eigen, OpenCV
# (aruco, calib3d) and Ceres.
kt_add_library(calib)
target_link_libraries(kt_calib PUBLIC kinetrace::core kinetrace::vision Eigen3::Eigen
  Threads::Threads
  PRIVATE opencv_core opencv_imgproc opencv_calib3d opencv_aruco Ceres::ceres
  tomlplusplus::tomlplusplus $<BUILD_INTERFACE:kt_warnings> $<BUILD_INTERFACE:kt_json>)

