cmake_minimum_required(VERSION 3.25)
project(kinetrace VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(KT_BUILD_TESTS "Build the GoogleTest suites" ON)
option(KT_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(KT_FUZZ "Build libFuzzer targets (requires clang)" OFF)
set(KT_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")
set(KT_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with the shared test data (../shared/data beside the project)")

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
include(cmake/KtLibrary.cmake)

# Warnings: -Wall -Wextra -Wpedantic everywhere; errors when the CI environment variable is set.
add_library(kt_warnings INTERFACE)
target_compile_options(kt_warnings INTERFACE -Wall -Wextra -Wpedantic)
# GCC 12 reports -Wrestrict false positives inside libstdc++'s std::string operator+ at -O2
# (GCC bug 105329, fixed in 13); they are not in our code.
target_compile_options(kt_warnings INTERFACE
  $<$<AND:$<CXX_COMPILER_ID:GNU>,$<VERSION_LESS:$<CXX_COMPILER_VERSION>,13>>:-Wno-restrict>)
if(DEFINED ENV{CI} AND NOT "$ENV{CI}" STREQUAL "" AND NOT "$ENV{CI}" STREQUAL "false")
  message(STATUS "kinetrace: CI is set, warnings are errors")
  target_compile_options(kt_warnings INTERFACE -Werror)
endif()

if(KT_SANITIZE)
  message(STATUS "kinetrace: sanitizers ${KT_SANITIZE}")
  add_compile_options(-fsanitize=${KT_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  # Debug keeps its assertions and -g but optimises at -O1 (ASan's recommended level): Eigen's
  # templates at -O0 under ASan run ~50x slower than Release, ~7x slower than at -O1, which puts
  # the test suite out of reach of a person waiting.
  add_compile_options($<$<CONFIG:Debug>:-O1>)
  add_link_options(-fsanitize=${KT_SANITIZE})
  if(KT_SANITIZE MATCHES "address")
    # Eigen's aligned allocator must agree with Debian's prebuilt Ceres, which is not sanitized:
    # Eigen turns its handmade (offset-pointer) aligned malloc on when __SANITIZE_ADDRESS__ is
    # defined, and Eigen templates instantiated on both sides would then free each other's blocks
    # the wrong way. glibc's and ASan's malloc both return 16-byte-aligned memory on x86-64
    # (Eigen's debug assertion checks it), so plain malloc/free is correct here too.
    add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
  endif()
endif()

if(KT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "KT_FUZZ=ON needs clang (configure with -DCMAKE_CXX_COMPILER=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(Ceres 2.1 REQUIRED)
find_package(pugixml REQUIRED)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d aruco)
find_package(apriltag REQUIRED)

add_subdirectory(core)
add_subdirectory(vision)
add_subdirectory(smoothing)
add_subdirectory(skeleton)
add_subdirectory(calib)
add_subdirectory(reconstruct)
add_subdirectory(report)
add_subdirectory(pipeline)
add_subdirectory(synthetic)
add_subdirectory(apps)

if(KT_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(KT_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(KT_FUZZ)
  add_subdirectory(fuzz)
endif()

# Installation and the package config for find_package(kinetrace).
install(EXPORT kinetraceTargets NAMESPACE kinetrace:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/kinetrace)
configure_package_config_file(cmake/kinetraceConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/kinetraceConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/kinetrace)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/kinetraceConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/kinetraceConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/kinetraceConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/kinetrace)
