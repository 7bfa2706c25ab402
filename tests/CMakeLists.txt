include(GoogleTest)

# One test program per library folder; every *_test.cc in the folder belongs to it.
function(kt_add_test_suite name folder)
  file(GLOB _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cc)
  if(NOT _srcs)
    return()
  endif()
  add_executable(${name} ${_srcs})
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main kt_warnings kt_test_support)
  # Sanitized builds: LeakSanitizer ignores the leaks inside system libraries listed in
  # lsan.supp (also for the kinetrace processes the tests start, which inherit it).
  set(_lsan "")
  if(KT_SANITIZE MATCHES "address")
    set(_lsan "LSAN_OPTIONS=set:suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp")
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "KT_SHARED_DATA_DIR=${KT_SHARED_DATA_DIR}"
    ENVIRONMENT_MODIFICATION "${_lsan}")
endfunction()

add_library(kt_test_support INTERFACE)
target_include_directories(kt_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(kt_test_support INTERFACE
  KT_SHARED_DATA_DIR="${KT_SHARED_DATA_DIR}"
  KT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  KT_KINETRACE_BINARY="$<TARGET_FILE:kinetrace>")
# Sanitized builds run ~10x slower: the long statistical suites then run fewer seeded runs
# with the same per-run assertions (tests read KT_SANITIZER_BUILD).
if(KT_SANITIZE)
  target_compile_definitions(kt_test_support INTERFACE KT_SANITIZER_BUILD=1)
endif()

kt_add_test_suite(kt_core_tests core kinetrace::core)
kt_add_test_suite(kt_smoothing_tests smoothing kinetrace::smoothing)
kt_add_test_suite(kt_skeleton_tests skeleton kinetrace::skeleton Ceres::ceres)
kt_add_test_suite(kt_vision_tests vision kinetrace::vision kinetrace::synthetic apriltag::apriltag
  apriltag::apriltag-utils opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio
  avformat avcodec avutil)  # video_encoder_test.cc reads the written files' codec
kt_add_test_suite(kt_calib_tests calib kinetrace::calib nlohmann_json::nlohmann_json apriltag::apriltag apriltag::apriltag-utils
  opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio opencv_calib3d opencv_aruco Ceres::ceres)
kt_add_test_suite(kt_reconstruct_tests reconstruct kinetrace::reconstruct kinetrace::synthetic)
kt_add_test_suite(kt_report_tests report kinetrace::report nlohmann_json::nlohmann_json)
kt_add_test_suite(kt_synthetic_tests synthetic kinetrace::synthetic apriltag::apriltag
  apriltag::apriltag-utils opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio)
kt_add_test_suite(kt_apps_tests apps kinetrace::core kinetrace::smoothing kinetrace::skeleton kinetrace::reconstruct kinetrace::synthetic
  kinetrace::calib nlohmann_json::nlohmann_json)
add_dependencies(kt_apps_tests kinetrace)
kt_add_test_suite(kt_pipeline_tests pipeline kinetrace::pipeline kinetrace::synthetic)

# cmake --install + find_package(kinetrace) from a separate project (plain builds only: a
# sanitized or fuzzing static library needs the same flags in the consumer).
if(NOT KT_SANITIZE AND NOT KT_FUZZ)
add_test(NAME install.find_package
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/check-install.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(install.find_package PROPERTIES TIMEOUT 300)
endif()
