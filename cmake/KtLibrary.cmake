# kt_add_library(<name> [PRIVATE_SOURCE_INCLUDES] [EXTRA_SOURCES file...]): the static library
# kt_<name> (alias kinetrace::<name>, file libkinetrace_<name>.a, exported as kinetrace::<name>)
# from every src/*.cc of the calling folder, with its public headers in include/ (installed).
# PRIVATE_SOURCE_INCLUDES adds src/ as a private include folder. The caller links the
# dependencies (and kt_warnings) itself.
function(kt_add_library name)
  cmake_parse_arguments(ARG "PRIVATE_SOURCE_INCLUDES" "" "EXTRA_SOURCES" ${ARGN})
  file(GLOB_RECURSE sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
  add_library(kt_${name} STATIC ${sources} ${ARG_EXTRA_SOURCES})
  add_library(kinetrace::${name} ALIAS kt_${name})
  set_target_properties(kt_${name} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME kinetrace_${name}
    POSITION_INDEPENDENT_CODE ON)
  target_include_directories(kt_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  if(ARG_PRIVATE_SOURCE_INCLUDES)
    target_include_directories(kt_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  endif()
  install(TARGETS kt_${name} EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endfunction()
