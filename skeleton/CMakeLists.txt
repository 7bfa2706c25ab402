# kinetrace::skeleton — body models, OpenSim import, forward kinematics, Ceres inverse kinematics.
# Depends on kinetrace::core, Eigen, Ceres (IK) and pugixml (.osim import).
file(GLOB_RECURSE KT_SKELETON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(kt_skeleton STATIC ${KT_SKELETON_SOURCES})
add_library(kinetrace::skeleton ALIAS kt_skeleton)
set_target_properties(kt_skeleton PROPERTIES EXPORT_NAME skeleton
  OUTPUT_NAME kinetrace_skeleton POSITION_INDEPENDENT_CODE ON)
target_include_directories(kt_skeleton PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kt_skeleton PUBLIC kinetrace::core Eigen3::Eigen Threads::Threads
  PRIVATE Ceres::ceres pugixml::pugixml tomlplusplus::tomlplusplus $<BUILD_INTERFACE:kt_warnings>)

install(TARGETS kt_skeleton EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
