# kinetrace::core — value types, units, errors and file formats. Depends on nothing of ours.
file(GLOB_RECURSE KT_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(kt_core STATIC ${KT_CORE_SOURCES})
add_library(kinetrace::core ALIAS kt_core)
set_target_properties(kt_core PROPERTIES EXPORT_NAME core OUTPUT_NAME kinetrace_core
  POSITION_INDEPENDENT_CODE ON)
target_include_directories(kt_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(kt_core PUBLIC Eigen3::Eigen PRIVATE tomlplusplus::tomlplusplus
  $<BUILD_INTERFACE:kt_warnings>)
target_compile_features(kt_core PUBLIC cxx_std_20)

install(TARGETS kt_core EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# kt_json: the internal JSON helper (kinetrace/core/json.h, nlohmann::json), linked PRIVATE by
# the libraries and the command line. Not installed: no public header exposes it.
add_library(kt_json INTERFACE)
target_include_directories(kt_json INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/json>)
target_link_libraries(kt_json INTERFACE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
