# kinetrace::skeleton — body models, OpenSim import, forward kinematics, Ceres inverse kinematics.
# Depends on kinetrace::core, Eigen, Ceres (IK) and pugixml (.osim import).
kt_add_library(skeleton)
target_link_libraries(kt_skeleton PUBLIC kinetrace::core Eigen3::Eigen Threads::Threads
  PRIVATE Ceres::ceres pugixml::pugixml tomlplusplus::tomlplusplus $<BUILD_INTERFACE:kt_warnings>)

