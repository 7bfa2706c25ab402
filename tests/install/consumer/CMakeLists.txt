# A separate project that uses an installed kinetrace through find_package.
cmake_minimum_required(VERSION 3.25)
project(kinetrace_consumer LANGUAGES CXX)
find_package(kinetrace REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE kinetrace::core)
