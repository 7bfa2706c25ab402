# kinetrace::smoothing — filters, cutoff selectors, GCV splines, parametric fits.
# Depends on kinetrace::core and Eigen only (no OpenCV).
file(GLOB_RECURSE KT_SMOOTHING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(kt_smoothing STATIC ${KT_SMOOTHING_SOURCES})
add_library(kinetrace::smoothing ALIAS kt_smoothing)
set_target_properties(kt_smoothing PROPERTIES EXPORT_NAME smoothing
  OUTPUT_NAME kinetrace_smoothing POSITION_INDEPENDENT_CODE ON)
target_include_directories(kt_smoothing PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kt_smoothing PUBLIC kinetrace::core Eigen3::Eigen Threads::Threads
  PRIVATE $<BUILD_INTERFACE:kt_warnings>)

install(TARGETS kt_smoothing EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
