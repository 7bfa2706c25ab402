# libFuzzer targets: one per parser, fuzz/<name>_fuzz.cc → kt_fuzz_<name>. Seed corpora live in
# fuzz/corpus/<name>/ (the malformed-input corpus, checked in).
# Targets whose parser is in kinetrace::core alone link only it (they build without the other
# libraries).
set(KT_FUZZ_CORE_TARGETS marker_csv signal_csv)
file(GLOB KT_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cc)
foreach(src ${KT_FUZZ_SOURCES})
  get_filename_component(stem ${src} NAME_WE)
  string(REGEX REPLACE "_fuzz$" "" name ${stem})
  add_executable(kt_fuzz_${name} ${src})
  if(name IN_LIST KT_FUZZ_CORE_TARGETS)
    target_link_libraries(kt_fuzz_${name} PRIVATE kinetrace::core kt_warnings)
  else()
    target_link_libraries(kt_fuzz_${name} PRIVATE kinetrace::core kinetrace::skeleton
      kinetrace::calib kinetrace::reconstruct kt_warnings)
  endif()
  target_link_options(kt_fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
