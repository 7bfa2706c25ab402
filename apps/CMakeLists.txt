# The kinetrace command line: thin — parse, call the libraries, report.
file(GLOB KT_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_executable(kinetrace ${KT_APP_SOURCES})
# glog, the logger of Ceres (Debian 12: libgoogle-glog-dev, CMake config glog::glog); main()
# initialises it so Ceres's messages go to stderr without glog's preamble or log files.
if(NOT TARGET glog::glog)
  find_package(glog 0.6 CONFIG REQUIRED)
endif()
target_link_libraries(kinetrace PRIVATE kinetrace::core kinetrace::smoothing kinetrace::skeleton kinetrace::calib kinetrace::reconstruct kinetrace::synthetic kinetrace::report kinetrace::pipeline CLI11::CLI11 kt_json
  glog::glog Threads::Threads kt_warnings)
target_compile_definitions(kinetrace PRIVATE KT_VERSION="${PROJECT_VERSION}"
  KT_DEFAULT_SHARED_DATA_DIR="${KT_SHARED_DATA_DIR}")
install(TARGETS kinetrace EXPORT kinetraceTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
