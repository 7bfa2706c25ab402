# kinetrace::report — the self-contained HTML report (report.html) with interactive uPlot plots.
# Depends on kinetrace::core and nlohmann_json (header-only, build-time only).
#
# Asset pipeline: report/web/package.json + package-lock.json pin uPlot; at build time
# `npm ci` installs it into the BUILD tree (never into the source tree), then
# cmake/embed_assets.cmake turns uPlot's minified IIFE + CSS and our report.js / report.css
# into char arrays in a generated .cc, so the written report needs no network at all.
find_program(KT_NPM_EXECUTABLE npm DOC "npm, used at build time to install uPlot for the report")
if(NOT KT_NPM_EXECUTABLE)
  message(FATAL_ERROR
    "kinetrace report: `npm` was not found. The HTML report inlines uPlot from the npm registry "
    "at build time. Run scripts/install-deps.sh (Debian packages nodejs and npm), or pass "
    "-DKT_NPM_EXECUTABLE=/path/to/npm.")
endif()

set(KT_REPORT_WEB_SRC ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(KT_REPORT_WEB_BIN ${CMAKE_CURRENT_BINARY_DIR}/web)
set(KT_REPORT_NPM_STAMP ${KT_REPORT_WEB_BIN}/npm-ci.stamp)
set(KT_REPORT_ASSETS_CC ${CMAKE_CURRENT_BINARY_DIR}/generated/report_assets.cc)
file(MAKE_DIRECTORY ${KT_REPORT_WEB_BIN})

# npm ci into the build tree; reruns when the pinned versions change.
add_custom_command(OUTPUT ${KT_REPORT_NPM_STAMP}
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${KT_REPORT_WEB_SRC}/package.json
          ${KT_REPORT_WEB_SRC}/package-lock.json ${KT_REPORT_WEB_BIN}
  COMMAND ${KT_NPM_EXECUTABLE} ci --ignore-scripts --no-audit --no-fund --loglevel=error
  COMMAND ${CMAKE_COMMAND} -E touch ${KT_REPORT_NPM_STAMP}
  WORKING_DIRECTORY ${KT_REPORT_WEB_BIN}
  DEPENDS ${KT_REPORT_WEB_SRC}/package.json ${KT_REPORT_WEB_SRC}/package-lock.json
  COMMENT "report: npm ci (uPlot for report.html)"
  VERBATIM)

# The generated source with every asset as a char array; reruns when any asset changes.
add_custom_command(OUTPUT ${KT_REPORT_ASSETS_CC}
  COMMAND ${CMAKE_COMMAND} -DKT_OUTPUT=${KT_REPORT_ASSETS_CC}
          -DKT_UPLOT_DIR=${KT_REPORT_WEB_BIN}/node_modules/uplot -DKT_WEB_DIR=${KT_REPORT_WEB_SRC}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_assets.cmake
  DEPENDS ${KT_REPORT_NPM_STAMP} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_assets.cmake
          ${KT_REPORT_WEB_SRC}/report.js ${KT_REPORT_WEB_SRC}/report.css
  COMMENT "report: embedding uPlot and the report scripts"
  VERBATIM)

kt_add_library(report PRIVATE_SOURCE_INCLUDES EXTRA_SOURCES ${KT_REPORT_ASSETS_CC})
target_link_libraries(kt_report PUBLIC kinetrace::core
  PRIVATE $<BUILD_INTERFACE:kt_json> $<BUILD_INTERFACE:kt_warnings>)

