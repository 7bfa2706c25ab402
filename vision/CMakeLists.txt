# kinetrace::vision — camera footage (frame reading and writing) and AprilTag marker detection:
# the libapriltag wrapper, full-resolution corner refinement, the whole-pattern template fit, the
# frame-to-frame tracker and the family table. Depends on kinetrace::core, Eigen, OpenCV (image
# and video I/O) and libapriltag.
file(GLOB_RECURSE KT_VISION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(kt_vision STATIC ${KT_VISION_SOURCES})
add_library(kinetrace::vision ALIAS kt_vision)
set_target_properties(kt_vision PROPERTIES EXPORT_NAME vision OUTPUT_NAME kinetrace_vision
  POSITION_INDEPENDENT_CODE ON)
target_include_directories(kt_vision PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kt_vision PUBLIC kinetrace::core Eigen3::Eigen Threads::Threads
  PRIVATE opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio apriltag::apriltag
  $<BUILD_INTERFACE:kt_warnings>)

install(TARGETS kt_vision EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# The whole-pattern tag fit's inner loops take square roots of non-negative values lane by lane:
# without errno (never read) the compiler can use vector square roots there. Results unchanged.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(src/tag_template_refine.cc PROPERTIES COMPILE_OPTIONS -fno-math-errno)
endif()
