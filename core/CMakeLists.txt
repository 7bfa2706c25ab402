# kinetrace::core — value types, units, errors and file formats. Depends on nothing of ours.
kt_add_library(core)
target_link_libraries(kt_core PUBLIC Eigen3::Eigen PRIVATE tomlplusplus::tomlplusplus $<BUILD_INTERFACE:kt_json>
  $<BUILD_INTERFACE:kt_warnings>)
target_compile_features(kt_core PUBLIC cxx_std_20)

# kt_json: the internal JSON helper (kinetrace/core/json.h, nlohmann::json), linked PRIVATE by
# the libraries and the command line. Not installed: no public header exposes it.
add_library(kt_json INTERFACE)
target_include_directories(kt_json INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/json>)
target_link_libraries(kt_json INTERFACE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
