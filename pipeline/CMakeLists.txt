# kinetrace::pipeline — the pipeline's stages over the artefacts of an output folder (calibrate,
# reconstruct, diagnose + fix, smooth, fit, report) and RunPipeline. Above the stage libraries,
# below the command line. Depends on kinetrace::core, calib, reconstruct, smoothing, skeleton and
# report; nlohmann_json at build time only.
file(GLOB_RECURSE KT_PIPELINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(kt_pipeline STATIC ${KT_PIPELINE_SOURCES})
add_library(kinetrace::pipeline ALIAS kt_pipeline)
set_target_properties(kt_pipeline PROPERTIES EXPORT_NAME pipeline OUTPUT_NAME kinetrace_pipeline
  POSITION_INDEPENDENT_CODE ON)
target_include_directories(kt_pipeline PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(kt_pipeline PUBLIC kinetrace::core kinetrace::calib kinetrace::reconstruct
  kinetrace::smoothing kinetrace::skeleton
  PRIVATE kinetrace::report $<BUILD_INTERFACE:kt_json>
  $<BUILD_INTERFACE:kt_warnings>)
target_compile_definitions(kt_pipeline PRIVATE KT_VERSION="${PROJECT_VERSION}")

install(TARGETS kt_pipeline EXPORT kinetraceTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
