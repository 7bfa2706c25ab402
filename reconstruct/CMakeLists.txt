# kinetrace::reconstruct — detection, triangulation, residuals, the systematic/random decision.
# Depends on kinetrace::core, kinetrace::vision, kinetrace::calib, Eigen, OpenCV and Ceres.
file(GLOB_RECURSE KT_RECONSTRUCT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(kt_reconstruct STATIC ${KT_RECONSTRUCT_SOURCES})
add_library(kinetrace::reconstruct ALIAS kt_reconstruct)
set_target_properties(kt_reconstruct PROPERTIES EXPORT_NAME reconstruct
  OUTPUT_NAME kinetrace_reconstruct POSITION_INDEPENDENT_CODE ON)
target_include_directories(kt_reconstruct PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kt_reconstruct PUBLIC kinetrace::core kinetrace::vision kinetrace::calib Eigen3::Eigen
  Threads::Threads
  PRIVATE opencv_core opencv_imgproc Ceres::ceres $<BUILD_INTERFACE:kt_json>
  $<BUILD_INTERFACE:kt_warnings>)

install(TARGETS kt_reconstruct EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
