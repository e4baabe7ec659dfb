cmake_minimum_required(VERSION 3.18)
project(teamstack VERSION 0.1.0 LANGUAGES CXX)

option(TEAMSTACK_BUILD_PYTHON "Build the nanobind Python extension" OFF)
option(TEAMSTACK_BUILD_TESTS "Build the C++ unit tests (ctest)" ON)
option(TEAMSTACK_BUILD_BENCH "Build teamstack_bench, the C++ timing loops of bench/ (needs TEAMSTACK_BUILD_PYTHON)" OFF)
option(TEAMSTACK_WERROR "Treat compiler warnings of the core, its tests and the bindings as errors" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

# Eigen: a system Eigen found by CMake, or the one shipped by the cmeel-eigen wheel.
find_package(Eigen3 3.3 QUIET NO_MODULE)
if(NOT Eigen3_FOUND)
  find_package(Python 3.9 COMPONENTS Interpreter REQUIRED)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
      "import sys, os; print(next((os.path.join(p, 'cmeel.prefix') for p in sys.path if os.path.isdir(os.path.join(p, 'cmeel.prefix', 'include', 'eigen3'))), ''))"
    OUTPUT_VARIABLE TEAMSTACK_CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(TEAMSTACK_CMEEL_PREFIX)
    list(APPEND CMAKE_PREFIX_PATH "${TEAMSTACK_CMEEL_PREFIX}")
  endif()
  find_package(Eigen3 3.3 REQUIRED NO_MODULE)
endif()

# Link-time optimization of Release builds (the core's steps are split over several
# files; -DCMAKE_INTERPROCEDURAL_OPTIMIZATION=OFF turns it off).
if(NOT DEFINED CMAKE_INTERPROCEDURAL_OPTIMIZATION AND CMAKE_BUILD_TYPE STREQUAL "Release")
  include(CheckIPOSupported)
  check_ipo_supported(RESULT TEAMSTACK_IPO LANGUAGES CXX)
  if(TEAMSTACK_IPO)
    set(CMAKE_INTERPROCEDURAL_OPTIMIZATION ON)
  endif()
endif()

add_library(teamstack_core STATIC
  cpp/src/defaults.cpp
  cpp/src/errors.cpp
  cpp/src/path.cpp
  cpp/src/tasks.cpp
  cpp/src/gains.cpp
  cpp/src/solver.cpp
  cpp/src/solver_active_set.cpp
  cpp/src/solver_fast_path.cpp
  cpp/src/least_violation.cpp
  cpp/src/sparse_qp.cpp
  cpp/src/activation.cpp
  cpp/src/controller.cpp
  cpp/src/controller_edits.cpp
  cpp/src/controller_triggers.cpp
  cpp/src/controller_groups.cpp
  cpp/src/controller_dense.cpp
  cpp/src/controller_structured.cpp
  cpp/src/models.cpp
  cpp/src/simulator.cpp
  cpp/src/limits.cpp
  cpp/src/controller_constrained.cpp
  cpp/src/controller_fast.cpp
  cpp/src/controller_pairs.cpp
  cpp/src/block_qp.cpp
  cpp/src/sparse_ldlt.cpp
)
add_library(teamstack::core ALIAS teamstack_core)
target_include_directories(teamstack_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(teamstack_core PUBLIC Eigen3::Eigen)
set_source_files_properties(cpp/src/defaults.cpp PROPERTIES
  COMPILE_DEFINITIONS TEAMSTACK_VERSION="${PROJECT_VERSION}")
# Warning flags of teamstack's own code (core, C++ tests, bindings), errors with TEAMSTACK_WERROR.
set(TEAMSTACK_WARNINGS)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set(TEAMSTACK_WARNINGS -Wall -Wextra -Wpedantic)
  if(TEAMSTACK_WERROR)
    list(APPEND TEAMSTACK_WARNINGS -Werror)
  endif()
endif()
target_compile_options(teamstack_core PRIVATE ${TEAMSTACK_WARNINGS})
# The core is position-independent (linked into the Python modules): without this, GCC treats
# every exported function as interposable and neither inlines nor calls directly the named
# steps of one translation unit (LevelFactor::factor's steps, Controller::find_root); with
# it and link-time optimization (above) the small steps split over the controller_*.cpp
# files inline as v0.1's single large functions did (bench/README.md, before and after).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(teamstack_core PRIVATE -fno-semantic-interposition)
endif()

if(TEAMSTACK_BUILD_TESTS)
  enable_testing()
  add_subdirectory(cpp/tests)
endif()

if(TEAMSTACK_BUILD_PYTHON)
  find_package(Python 3.9 COMPONENTS Interpreter Development.Module REQUIRED)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
    OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
  find_package(nanobind CONFIG REQUIRED)
  nanobind_add_module(_core NB_STATIC NOMINSIZE bindings/module.cpp bindings/bind_tasks.cpp bindings/bind_gains.cpp
                    bindings/bind_solver.cpp bindings/bind_controller.cpp bindings/bind_sim.cpp)
  target_link_libraries(_core PRIVATE teamstack_core)
  target_compile_options(_core PRIVATE ${TEAMSTACK_WARNINGS})
  if(TEAMSTACK_BUILD_BENCH)
    nanobind_add_module(teamstack_bench NB_STATIC bench/ext/bench_ext.cpp)
    target_link_libraries(teamstack_bench PRIVATE teamstack_core)
    target_compile_options(teamstack_bench PRIVATE ${TEAMSTACK_WARNINGS})
    set_target_properties(teamstack_bench PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
  endif()
  install(TARGETS _core LIBRARY DESTINATION teamstack)
  # The type stub of the module (read by mypy, scripts/test.sh): private members too (teamstack._core._simulate),
  # the version string from bindings/stub_patterns.txt.
  nanobind_add_stub(_core_stub MODULE _core OUTPUT _core.pyi INCLUDE_PRIVATE
    PATTERN_FILE ${CMAKE_CURRENT_SOURCE_DIR}/bindings/stub_patterns.txt
    PYTHON_PATH $<TARGET_FILE_DIR:_core> DEPENDS _core
    MARKER_FILE py.typed)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/_core.pyi ${CMAKE_CURRENT_BINARY_DIR}/py.typed DESTINATION teamstack)
endif()
