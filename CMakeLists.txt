# conetrack: markerless motion capture (Knossow, Ronfard & Horaud, IJCV 2008).
#
# One library per module, dependencies pointing one way only:
#   calib/   -> (nothing of ours)
#   tracker/ -> calib
#   drivers/ -> calib, tracker (the synthetic source renders with the tracker's renderer)
#   daemon/  -> all of the above
#   tools/   -> command-line programs over the libraries (one `conetrack` binary with sub-commands)
#   tests/   -> integration tests; unit tests sit beside their sources as foo_test.cc
cmake_minimum_required(VERSION 3.25)
project(conetrack VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# The optimised builds use -O3, also RelWithDebInfo (CMake's default there is -O2; the later flag wins). The
# tracker's small fixed-size Eigen products and point loops take x0.90 of the instructions and x0.94-0.96 of the
# wall time at -O3, with bitwise-identical results: no -ffast-math, and no FMA contraction on the portable x86-64
# baseline (tracker/BENCHMARKS.md AI1).
add_compile_options("$<$<CONFIG:RelWithDebInfo,Release>:-O3>")
# Optional target CPU for a build that runs only where it was built (e.g. the capture PC): -march=native or
# x86-64-v3 (AVX2 + FMA). Empty (default): the compiler's portable baseline. FMA changes the last bits of the
# results. tools/bootstrap.sh (the quick start, CI) passes x86-64-v3 when the CPU has it (tracker/BENCHMARKS.md
# AI2: x0.84 of the tracking time).
set(CONETRACK_ARCH "" CACHE STRING "-march= value for conetrack's own code (e.g. native, x86-64-v3); empty: portable")
if(CONETRACK_ARCH)
  add_compile_options(-march=${CONETRACK_ARCH})
endif()

include(GNUInstallDirs)
find_package(PkgConfig REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d features2d)
find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(GTest REQUIRED)
find_package(Ceres QUIET)

# Real data used by some tests and benchmarks lives beside the repository, never in it.
set(CONETRACK_SHARED_DATA "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with motions/ and utrecht/ test data (optional; tests skip without it)")

enable_testing()

# conetrack_test(NAME name SOURCES a.cc b.cc LIBS lib... [LABELS l...] [TIMEOUT s] [RUN_SERIAL])
# One GoogleTest binary, one ctest entry. Tests find the shared data through
# the CONETRACK_DATA environment variable and skip with a message without it.
function(conetrack_test)
  cmake_parse_arguments(T "RUN_SERIAL" "NAME;TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  add_test(NAME ${T_NAME} COMMAND ${T_NAME})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set_tests_properties(${T_NAME} PROPERTIES TIMEOUT ${T_TIMEOUT}
    ENVIRONMENT "CONETRACK_DATA=${CONETRACK_SHARED_DATA};CONETRACK_SOURCE_DIR=${CMAKE_SOURCE_DIR}")
  if(T_LABELS)
    set_tests_properties(${T_NAME} PROPERTIES LABELS "${T_LABELS}")
  endif()
  if(T_RUN_SERIAL)
    set_tests_properties(${T_NAME} PROPERTIES RUN_SERIAL TRUE)
  endif()
endfunction()

add_subdirectory(calib)
add_subdirectory(tracker)
add_subdirectory(drivers)
add_subdirectory(daemon)
add_subdirectory(tools)
add_subdirectory(tests)
add_subdirectory(systemd)
