# CMake generated Testfile for 
# Source directory: /work/main
# Build directory: /work/main/build-debug
# 
# This file includes the relevant testing commands required for 
# testing this directory and lists subdirectories to be tested as well.
include("/work/main/build-debug/core_det_math_test_include-b12d07c.cmake")
include("/work/main/build-debug/core_rng_test_include-b12d07c.cmake")
include("/work/main/build-debug/core_scenario_test_include-b12d07c.cmake")
include("/work/main/build-debug/core_simulator_test_include-b12d07c.cmake")
include("/work/main/build-debug/env_priority_filter_test_include-b12d07c.cmake")
include("/work/main/build-debug/env_env_config_test_include-b12d07c.cmake")
include("/work/main/build-debug/env_observation_test_include-b12d07c.cmake")
include("/work/main/build-debug/env_reward_test_include-b12d07c.cmake")
include("/work/main/build-debug/env_env_test_include-b12d07c.cmake")
include("/work/main/build-debug/pool_thread_pool_test_include-b12d07c.cmake")
include("/work/main/build-debug/pool_pool_test_include-b12d07c.cmake")
include("/work/main/build-debug/service_codec_test_include-b12d07c.cmake")
include("/work/main/build-debug/service_service_test_include-b12d07c.cmake")
include("/work/main/build-debug/service_server_test_include-b12d07c.cmake")
subdirs("proto")
