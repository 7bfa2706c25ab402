# kinetrace::pipeline — the pipeline's stages over the artefacts of an output folder (calibrate,
# reconstruct, diagnose + fix, smooth, fit, report) and RunPipeline. Above the stage libraries,
# below the command line. Depends on kinetrace::core, vision, calib, reconstruct, smoothing, skeleton and
# report; nlohmann_json at build time only.
kt_add_library(pipeline PRIVATE_SOURCE_INCLUDES)
target_link_libraries(kt_pipeline PUBLIC kinetrace::core kinetrace::vision kinetrace::calib kinetrace::reconstruct
  kinetrace::smoothing kinetrace::skeleton
  PRIVATE kinetrace::report $<BUILD_INTERFACE:kt_json>
  $<BUILD_INTERFACE:kt_warnings>)
target_compile_definitions(kt_pipeline PRIVATE KT_VERSION="${PROJECT_VERSION}")

