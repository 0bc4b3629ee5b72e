cmake_minimum_required(VERSION 3.18)
project(atcsim VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(ATCSIM_WERROR "Treat warnings as errors" ON)
option(ATCSIM_BUILD_TESTS "Build the Catch2 tests" ON)
option(ATCSIM_BUILD_BENCH "Build the benchmarks" ON)

# -ffp-contract=off: no fused multiply-add contraction, so -march flags cannot change the bits.
add_compile_options(-Wall -Wextra -Wpedantic -ffp-contract=off)
if(ATCSIM_WERROR)
  add_compile_options(-Werror)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.2 REQUIRED)
find_package(Threads REQUIRED)

# core: simulation, no I/O.
add_library(atcsim_core
  server/core/scenario.cc
  server/core/simulator.cc)
target_include_directories(atcsim_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(atcsim_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)

# env: the five environment variants over the core.
add_library(atcsim_env
  server/env/env.cc
  server/env/env_config.cc
  server/env/observation.cc
  server/env/priority_filter.cc
  server/env/reward.cc)
target_link_libraries(atcsim_env PUBLIC atcsim_core)

# Command-line tools over the core and envs.
add_executable(atcsim-baseline server/tools/atcsim_baseline.cc server/tools/flags.cc)
target_link_libraries(atcsim-baseline PRIVATE atcsim_env)
add_executable(atcsim-digest server/tools/atcsim_digest.cc)
target_link_libraries(atcsim-digest PRIVATE atcsim_env)

if(ATCSIM_BUILD_TESTS)
  find_package(Catch2 REQUIRED)
  include(CTest)
  include(Catch)
  add_library(atcsim_test_main STATIC tests/test_main.cc)
  target_link_libraries(atcsim_test_main PUBLIC Catch2::Catch2)
  foreach(name
      core/det_math_test core/rng_test core/scenario_test core/simulator_test
      env/priority_filter_test env/env_config_test env/observation_test env/reward_test
      env/env_test)
    string(REPLACE "/" "_" target ${name})
    add_executable(${target} tests/${name}.cc)
    target_link_libraries(${target} PRIVATE atcsim_env atcsim_test_main)
    catch_discover_tests(${target} TEST_PREFIX "${target}:")
  endforeach()
endif()

if(ATCSIM_BUILD_BENCH)
  add_executable(atcsim-bench-core bench/core_bench.cc)
  target_link_libraries(atcsim-bench-core PRIVATE atcsim_env)
endif()
