# Google Benchmark programs: one executable, every *_bench.cc in this folder.
file(GLOB KT_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)
if(KT_BENCH_SOURCES)
  add_executable(kt_bench ${KT_BENCH_SOURCES})
  target_link_libraries(kt_bench PRIVATE kinetrace::core kinetrace::smoothing kinetrace::skeleton
    kinetrace::vision kinetrace::calib kinetrace::reconstruct kinetrace::synthetic
    apriltag::apriltag apriltag::apriltag-utils opencv_core opencv_imgproc benchmark::benchmark
    benchmark::benchmark_main kt_warnings)
  target_compile_definitions(kt_bench PRIVATE KT_SHARED_DATA_DIR="${KT_SHARED_DATA_DIR}")
endif()

# The Pezzack benchmark table (every smoothing method, automatic parameters).
add_executable(kt_pezzack_table pezzack_table.cc)
target_link_libraries(kt_pezzack_table PRIVATE kinetrace::core kinetrace::smoothing kt_warnings)
target_compile_definitions(kt_pezzack_table PRIVATE KT_SHARED_DATA_DIR="${KT_SHARED_DATA_DIR}")

# AprilGrid corner accuracy against the exact projections, by board distance and obliquity.
add_executable(kt_board_corner_table board_corner_table.cc)
target_link_libraries(kt_board_corner_table PRIVATE kinetrace::core kinetrace::calib
  kinetrace::synthetic kt_warnings)

# Corner accuracy on tags bent round a limb: libapriltag, the flat and the bent pattern fit.
add_executable(kt_bent_tag_table bent_tag_table.cc)
target_link_libraries(kt_bent_tag_table PRIVATE kinetrace::core kinetrace::vision
  kinetrace::synthetic apriltag::apriltag kt_warnings)

# Corner accuracy on tags smeared by their motion: libapriltag, the pattern fit with and without
# the tag's motion.
add_executable(kt_smear_tag_table smear_tag_table.cc)
target_link_libraries(kt_smear_tag_table PRIVATE kinetrace::core kinetrace::vision
  kinetrace::synthetic apriltag::apriltag kt_warnings)

# The sync benchmark: cameras started apart, at other rates, repeating frames (no rendering).
add_executable(kt_sync_table sync_table.cc)
target_link_libraries(kt_sync_table PRIVATE kinetrace::core kinetrace::reconstruct
  kinetrace::synthetic kt_warnings)

# The board-sync benchmark: calibration footage started apart, at other rates, offsets from the
# board alone (calib::EstimateBoardOffsets, no rendering).
add_executable(kt_board_sync_table board_sync_table.cc)
target_link_libraries(kt_board_sync_table PRIVATE kinetrace::core kinetrace::calib kt_warnings)
# The calibration tests' synthetic rig and board observations (header only).
target_include_directories(kt_board_sync_table PRIVATE ${PROJECT_SOURCE_DIR}/tests/calib)
