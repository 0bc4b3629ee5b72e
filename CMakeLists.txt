cmake_minimum_required(VERSION 3.18)
project(atcsim VERSION 0.1.0 LANGUAGES NONE)

# The C++ compiler and the libraries, each with the Debian 12 package that provides it. All are
# looked for before any is required, so that a machine lacking several gets one message naming
# every package to install (pip shows it when `pip install .` builds the server).
include(CheckLanguage)
check_language(CXX)
set(_missing_packages "")
if(CMAKE_CXX_COMPILER)
  enable_language(CXX)
else()
  set(_missing_packages " build-essential")
endif()
find_package(Eigen3 3.3 QUIET NO_MODULE)
find_package(nlohmann_json 3.2 QUIET)
if(CMAKE_CXX_COMPILER)
  find_package(Protobuf QUIET)
else()  # FindProtobuf needs a compiler: look for its header and protoc alone
  find_path(_protobuf_header google/protobuf/message.h)
  find_program(Protobuf_PROTOC_EXECUTABLE protoc)
  set(Protobuf_FOUND ${_protobuf_header})
endif()
find_package(cppzmq QUIET)
foreach(_check IN ITEMS "Eigen3_FOUND:libeigen3-dev" "nlohmann_json_FOUND:nlohmann-json3-dev"
                        "Protobuf_FOUND:libprotobuf-dev" "Protobuf_PROTOC_EXECUTABLE:protobuf-compiler"
                        "cppzmq_FOUND:libzmq3-dev cppzmq-dev")
  string(REPLACE ":" ";" _check "${_check}")
  list(GET _check 0 _variable)
  list(GET _check 1 _package)
  if(NOT ${_variable})
    string(APPEND _missing_packages " ${_package}")
  endif()
endforeach()
if(_missing_packages)
  message(FATAL_ERROR "atcsim cannot be built: its build packages are missing. On Debian or "
                      "Ubuntu install them with\n  sudo apt-get install${_missing_packages}\n"
                      "(scripts/setup.sh installs everything the project needs).")
endif()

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
# -fno-math-errno and -fno-trapping-math: nothing reads errno or the floating-point exception
# flags, and keeping them exact turns a sqrt into a call and every select into a branch, which the
# vectoriser must leave scalar. Neither changes a result: IEEE operations round the same.
add_compile_options(-Wall -Wextra -Wpedantic -ffp-contract=off -fno-math-errno -fno-trapping-math)
if(ATCSIM_WERROR)
  add_compile_options(-Werror)
endif()

# Sanitized builds (scripts/sanitize.sh): a -fsanitize= list such as "address,undefined" or
# "thread". Undefined behaviour aborts instead of printing and going on, so a test fails on it.
# gcc 12's -Wmaybe-uninitialized fires inside libstdc++'s std::function under the sanitizers'
# instrumentation (Catch2's regex code), a known false positive; it stays on everywhere else.
set(ATCSIM_SANITIZE "" CACHE STRING "-fsanitize= list for the whole build (empty: none)")
if(ATCSIM_SANITIZE)
  add_compile_options(-fsanitize=${ATCSIM_SANITIZE} -fno-omit-frame-pointer
                      -fno-sanitize-recover=all $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)
  add_link_options(-fsanitize=${ATCSIM_SANITIZE})
endif()

# The x86-64 micro-architecture level. The hot loops (keys and counts, CPA features, drift)
# vectorise at any level; AVX2 (v3) makes them 4 doubles wide, ~15% faster than the baseline's
# SSE2 (README, benchmarks). The bits do not depend on it: no FMA contraction, and vector IEEE
# operations round like scalar ones (scripts/test.sh compares a v3 build's digest with a baseline
# one's). "auto" picks v3 when the configuring machine runs it; build portable binaries, e.g. a
# Docker image for other hosts, with -DATCSIM_X86_LEVEL=none.
set(ATCSIM_X86_LEVEL "auto" CACHE STRING "x86-64 level: auto, none, v2 or v3")
set_property(CACHE ATCSIM_X86_LEVEL PROPERTY STRINGS auto none v2 v3)
set(ATCSIM_X86_LEVEL_USED none)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  if(ATCSIM_X86_LEVEL STREQUAL "auto")
    set(_probe "${CMAKE_BINARY_DIR}/CMakeFiles/atcsim_x86_v3_probe.cc")
    file(WRITE "${_probe}"
         "int main() { __builtin_cpu_init(); return __builtin_cpu_supports(\"x86-64-v3\") ? 0 : 1; }\n")
    try_run(_v3_runs _v3_compiles "${CMAKE_BINARY_DIR}/CMakeFiles/atcsim_x86_v3_probe" "${_probe}")
    if(_v3_compiles AND _v3_runs EQUAL 0)
      set(ATCSIM_X86_LEVEL_USED v3)
    endif()
  elseif(ATCSIM_X86_LEVEL MATCHES "^v[23]$")
    set(ATCSIM_X86_LEVEL_USED ${ATCSIM_X86_LEVEL})
  elseif(ATCSIM_X86_LEVEL STREQUAL "v4")
    # Eigen refuses AVX-512 without FMA, and FMA would change the bits (-mno-fma below).
    message(FATAL_ERROR "ATCSIM_X86_LEVEL=v4 is not supported: Eigen needs FMA with AVX-512, "
                        "and fused multiply-adds would change results; use v3")
  elseif(NOT ATCSIM_X86_LEVEL STREQUAL "none")
    message(FATAL_ERROR "ATCSIM_X86_LEVEL must be auto, none, v2 or v3, not '${ATCSIM_X86_LEVEL}'")
  endif()
endif()
if(NOT ATCSIM_X86_LEVEL_USED STREQUAL "none")
  # -mno-fma: gcc 12's SLP vectoriser emits vfmaddsub despite -ffp-contract=off (seen in a test
  # here), and a fused multiply-add rounds once where the baseline rounds twice.
  add_compile_options(-march=x86-64-${ATCSIM_X86_LEVEL_USED} -mno-fma)
endif()
message(STATUS "atcsim: x86-64 level ${ATCSIM_X86_LEVEL_USED} (ATCSIM_X86_LEVEL=${ATCSIM_X86_LEVEL})")

find_package(Threads REQUIRED)

# core: simulation, no I/O.
add_library(atcsim_core
  server/core/scenario.cc
  server/core/simulator.cc
  server/core/spatial_grid.cc)
target_include_directories(atcsim_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(atcsim_core PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json)

# env: the five environment variants over the core.
add_library(atcsim_env
  server/env/env.cc
  server/env/env_config.cc
  server/env/floor.cc
  server/env/geometric.cc
  server/env/mvp.cc
  server/env/observation.cc
  server/env/priority_filter.cc
  server/env/reward.cc)
target_link_libraries(atcsim_env PUBLIC atcsim_core)

# pool: batches of envs on worker threads.
add_library(atcsim_pool server/pool/pool.cc server/pool/thread_pool.cc)
target_link_libraries(atcsim_pool PUBLIC atcsim_env Threads::Threads)

# The wire protocol, generated by protoc at build time (proto/CMakeLists.txt).
add_subdirectory(proto)

# service: the only code that sees ZeroMQ and Protobuf.
add_library(atcsim_service server/service/affinity.cc server/service/codec.cc server/service/curve.cc
  server/service/log.cc server/service/service.cc server/service/server.cc
  server/service/shared_memory.cc)
target_link_libraries(atcsim_service PUBLIC atcsim_pool atcsim_proto cppzmq)

add_executable(atcsim-server server/main.cc server/tools/flags.cc server/tools/server_flags.cc)
target_link_libraries(atcsim-server PRIVATE atcsim_service)

# `pip install .` (scikit-build-core, pyproject.toml) builds the server and ships it inside the
# Python package, beside the protocol module generated by the same build (proto/CMakeLists.txt).
if(SKBUILD)
  install(TARGETS atcsim-server RUNTIME DESTINATION atcsim/bin)
  install(FILES ${ATCSIM_PY_PROTO_DIR}/atcsim_pb2.py ${ATCSIM_PY_PROTO_DIR}/PROTOC_VERSION
          DESTINATION atcsim/_proto)
endif()

# A trivial ROUTER echo server: the raw-ZeroMQ floor the client benchmark compares against.
add_executable(atcsim-echo bench/echo_server.cc)
target_link_libraries(atcsim-echo PRIVATE cppzmq)

# Command-line tools over the core and envs.
add_executable(atcsim-baseline server/tools/atcsim_baseline.cc server/tools/flags.cc)
target_link_libraries(atcsim-baseline PRIVATE atcsim_env)
add_executable(atcsim-rollout server/tools/atcsim_rollout.cc server/tools/flags.cc)
target_link_libraries(atcsim-rollout PRIVATE atcsim_env)
add_executable(atcsim-digest server/tools/atcsim_digest.cc)
target_link_libraries(atcsim-digest PRIVATE atcsim_pool)

if(ATCSIM_BUILD_TESTS)
  find_package(Catch2 REQUIRED)
  include(CTest)
  include(Catch)
  add_library(atcsim_test_main STATIC tests/test_main.cc)
  target_link_libraries(atcsim_test_main PUBLIC Catch2::Catch2)
  foreach(name
      core/det_math_test core/rng_test core/scenario_test core/simulator_test core/status_test
      core/spatial_grid_test core/state_io_test
      env/priority_filter_test env/env_config_test env/observation_test env/reward_test
      env/env_test env/floor_test env/geometric_test env/mvp_test pool/thread_pool_test pool/pool_test service/affinity_test service/codec_test service/log_test
      service/service_test service/shared_memory_test service/server_test service/curve_test
      tools/flags_test tools/server_flags_test)
    string(REPLACE "/" "_" target ${name})
    add_executable(${target} tests/${name}.cc)
    target_link_libraries(${target} PRIVATE atcsim_service atcsim_test_main)
    # --warn NoTests: a name ctest cuts (at a ';') matches no test case, which must fail, not
    # pass with nothing run.
    catch_discover_tests(${target} TEST_PREFIX "${target}:" EXTRA_ARGS --warn NoTests)
  endforeach()
  # The tools' flag parser is compiled into each tool, not into a library.
  target_sources(tools_flags_test PRIVATE server/tools/flags.cc)
  target_sources(tools_server_flags_test PRIVATE server/tools/flags.cc server/tools/server_flags.cc)
  # Every build steps the fixed episodes to the committed bits; a change of behaviour made on
  # purpose updates the file in the same commit (build/atcsim-digest > tests/reference_digest.txt).
  add_test(NAME digest_matches_reference
           COMMAND atcsim-digest --check ${CMAKE_CURRENT_SOURCE_DIR}/tests/reference_digest.txt)
endif()

# Fuzz targets of every parser of outside input (tests/fuzz). Each is built as a replayer that
# the tests run over its seed corpus and its regression inputs; with ATCSIM_FUZZ (clang, set by
# scripts/fuzz.sh with ATCSIM_SANITIZE=address,undefined,fuzzer-no-link) as a libFuzzer binary.
option(ATCSIM_FUZZ "Build the libFuzzer targets (clang)" OFF)
if(ATCSIM_BUILD_TESTS OR ATCSIM_FUZZ)
  foreach(fuzzer request env_config scenario_json server_flags state)
    set(sources tests/fuzz/${fuzzer}_fuzzer.cc)
    if(fuzzer STREQUAL "server_flags")
      list(APPEND sources server/tools/flags.cc server/tools/server_flags.cc)
    endif()
    if(ATCSIM_FUZZ)
      add_executable(fuzz_${fuzzer} ${sources})
      target_link_libraries(fuzz_${fuzzer} PRIVATE atcsim_service)
      target_link_options(fuzz_${fuzzer} PRIVATE -fsanitize=fuzzer)
    else()
      add_executable(fuzz_${fuzzer}_replay ${sources} tests/fuzz/replay_main.cc)
      target_link_libraries(fuzz_${fuzzer}_replay PRIVATE atcsim_service)
      set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/tests/fuzz/corpus/${fuzzer})
      if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tests/fuzz/regressions/${fuzzer})
        list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/tests/fuzz/regressions/${fuzzer})
      endif()
      add_test(NAME fuzz_${fuzzer}_inputs COMMAND fuzz_${fuzzer}_replay ${inputs})
    endif()
  endforeach()
endif()

if(ATCSIM_BUILD_BENCH)
  add_executable(atcsim-bench-core bench/core_bench.cc server/tools/flags.cc)
  target_link_libraries(atcsim-bench-core PRIVATE atcsim_pool)
  if(ATCSIM_BUILD_TESTS)
    # The benchmark's own code paths (every env, the grid and pool tables) run and exit 0, which
    # they do not if any env or pool fails to build or step; no timing is checked.
    add_test(NAME bench_core_smoke
             COMMAND atcsim-bench-core --seconds 0.01 --repeats 1 --aircraft 10
                     --neighbours 2 --grid-aircraft 10,200 --pool-envs 1,3)
  endif()
endif()
