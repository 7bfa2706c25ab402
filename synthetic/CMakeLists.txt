# kinetrace::synthetic — simulated rigs, motions and rendered footage with exact ground truth.
# Depends on kinetrace::core, kinetrace::skeleton, kinetrace::vision (footage writing, the AprilTag
# family table), Eigen and OpenCV.
file(GLOB_RECURSE KT_SYNTHETIC_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
if(NOT KT_SYNTHETIC_SOURCES)
  return()  # the library is being written; nothing to build yet
endif()
add_library(kt_synthetic STATIC ${KT_SYNTHETIC_SOURCES})
add_library(kinetrace::synthetic ALIAS kt_synthetic)
set_target_properties(kt_synthetic PROPERTIES EXPORT_NAME synthetic
  OUTPUT_NAME kinetrace_synthetic POSITION_INDEPENDENT_CODE ON)
target_include_directories(kt_synthetic PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kt_synthetic PUBLIC kinetrace::core kinetrace::skeleton kinetrace::vision kinetrace::calib Eigen3::Eigen
  Threads::Threads
  PRIVATE opencv_core opencv_imgproc opencv_aruco opencv_imgcodecs opencv_videoio
  tomlplusplus::tomlplusplus $<BUILD_INTERFACE:kt_json> $<BUILD_INTERFACE:kt_warnings>)

install(TARGETS kt_synthetic EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
