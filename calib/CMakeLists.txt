# kinetrace::calib — boards, intrinsic and multi-camera calibration (Ceres bundle adjustment).
# Depends on kinetrace::core, kinetrace::vision (footage, AprilTag detection), Eigen, OpenCV
# (aruco, calib3d) and Ceres.
file(GLOB_RECURSE KT_CALIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(kt_calib STATIC ${KT_CALIB_SOURCES})
add_library(kinetrace::calib ALIAS kt_calib)
set_target_properties(kt_calib PROPERTIES EXPORT_NAME calib OUTPUT_NAME kinetrace_calib
  POSITION_INDEPENDENT_CODE ON)
target_include_directories(kt_calib PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kt_calib PUBLIC kinetrace::core kinetrace::vision Eigen3::Eigen
  Threads::Threads
  PRIVATE opencv_core opencv_imgproc opencv_calib3d opencv_aruco Ceres::ceres
  tomlplusplus::tomlplusplus $<BUILD_INTERFACE:kt_warnings> $<BUILD_INTERFACE:kt_json>)

install(TARGETS kt_calib EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
