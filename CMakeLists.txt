cmake_minimum_required(VERSION 3.16)
# C is enabled because the tests' PCL -> VTK -> MPI::MPI_C looks for an MPI C compiler.
project(propeml LANGUAGES C CXX)

# ----------------------------------------------------------------------------
# Build settings
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  # OctoMap in Debug is ~10x slower: Release unless asked otherwise.
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

set(PROPEML_SANITIZE "" CACHE STRING
    "Sanitizers for every target, e.g. 'address,undefined' or 'thread' (empty: none)")
option(PROPEML_BUILD_BENCH "Build propeml_bench (Google Benchmark)" ON)
option(PROPEML_WERROR "Treat warnings of propeml's own code as errors" OFF)

option(PROPEML_BUILD_FUZZ "Build the libFuzzer targets of test/fuzz (clang; every target gets ASan + UBSan + coverage)" OFF)
if(PROPEML_BUILD_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "PROPEML_BUILD_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang")
  endif()
  set(PROPEML_SANITIZE address,undefined)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

if(PROPEML_SANITIZE)
  # Line tables only: a report's stack names every function and line, and the
  # debug information costs a fraction of -g's compile time.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    set(PROPEML_SANITIZE_DEBUG -gline-tables-only)
  else()
    set(PROPEML_SANITIZE_DEBUG -g1)
  endif()
  add_compile_options(-fsanitize=${PROPEML_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all
                      ${PROPEML_SANITIZE_DEBUG})
  add_link_options(-fsanitize=${PROPEML_SANITIZE})
endif()

# The test files' own optimisation (the code they test keeps the build
# type's): scripts/test.sh uses -O1 in its ASan stage (a test file under
# ASan + UBSan compiles in ~0.6x the CPU time of -O2) and its Release stage
# (the wrapper's unit tests, the rostests, the mission_to_bag tests).
set(PROPEML_TEST_OPTIMIZATION "" CACHE STRING "Optimisation flag of the test files, e.g. -O1 (empty: the build type's)")
# Unity builds (CMake's UNITY_BUILD) of the ROS wrapper and its unit tests:
# scripts/test.sh's Release stage compiles them so, a few files per unit.
option(PROPEML_UNITY_BUILD "Compile the ROS wrapper and its unit tests as unity builds" OFF)

set(PROPEML_WARNINGS -Wall -Wextra -Wpedantic)
if(PROPEML_WERROR)
  list(APPEND PROPEML_WARNINGS -Werror)
endif()

# ----------------------------------------------------------------------------
# Dependencies (all from Debian's own packages)
# ROS 1 (only the wrapper, the node and mission_to_bag use these; the core does not)
option(PROPEML_WITH_ROS "Build the ROS wrapper, the node, its tools and tests (OFF: the ROS-free core, its tools, tests, benchmarks and fuzz targets, with no ROS package needed)" ON)
if(PROPEML_WITH_ROS)
  find_package(catkin REQUIRED COMPONENTS
    roscpp message_generation std_msgs geometry_msgs sensor_msgs nav_msgs
    visualization_msgs tf2 tf2_ros tf2_msgs tf2_eigen diagnostic_updater rosbag_storage)
else()
  # Plain CMake, laid out as catkin lays out a devel space, so that the
  # scripts find the binaries in the same places.
  set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/devel/lib/propeml)
  set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/devel/lib)
  set(CATKIN_PACKAGE_LIB_DESTINATION lib)
  set(CATKIN_PACKAGE_BIN_DESTINATION lib/propeml)
  set(CATKIN_GLOBAL_BIN_DESTINATION bin)
  set(CATKIN_PACKAGE_INCLUDE_DESTINATION include/propeml)
  set(BUILD_SHARED_LIBS ON)  # as catkin builds them
  option(CATKIN_ENABLE_TESTING "Build the tests" ON)
endif()
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)  # the top view's drawing and PNG
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(octomap REQUIRED)
find_package(Ceres REQUIRED)
find_package(ZLIB REQUIRED)  # the model files' CRC-32
find_package(CLI11 REQUIRED)  # the command-line tools' argument parsing (header-only)
find_package(nlohmann_json 3.11 REQUIRED)  # the command-line tools' JSON (header-only)
# src/tools/cli.h: what every command-line tool includes
add_library(propeml_cli INTERFACE)
target_link_libraries(propeml_cli INTERFACE CLI11::CLI11 nlohmann_json::nlohmann_json)

if(PROPEML_WITH_ROS)
  add_message_files(FILES
    RssMeasurement.msg RelayAnnouncement.msg LinkFeatures.msg ModelPrediction.msg
    EnvironmentEstimate.msg NodeStatus.msg RadioNode.msg RadioLink.msg RadioNetwork.msg RelaySuggestion.msg
    KeyedScan.msg PoseGraphUpdate.msg)
  add_service_files(FILES
    GetLinkFeatures.srv PredictRss.srv SaveModels.srv LoadModels.srv SaveSignalMap.srv
    GetConnectivity.srv GetNearestConnected.srv SuggestRelay.srv GetOnlineScores.srv SaveMap.srv)
  generate_messages(DEPENDENCIES std_msgs geometry_msgs nav_msgs sensor_msgs)

  # What a package using propeml's headers and libraries needs: the ROS
  # packages the public headers include and the two system libraries of the
  # core's public headers (Eigen, OctoMap). Ceres and Cairo are private.
  catkin_package(
    INCLUDE_DIRS include
    LIBRARIES propeml_core propeml_ros
    CATKIN_DEPENDS message_runtime roscpp std_msgs geometry_msgs sensor_msgs nav_msgs
                   visualization_msgs tf2 tf2_ros tf2_msgs diagnostic_updater
    DEPENDS EIGEN3 OCTOMAP
  )
endif()

# ----------------------------------------------------------------------------
# Core library: ROS-free (Eigen, OctoMap, Ceres; PCD files are read by our
# own reader, as PCL 1.13's crashes on malformed files)
file(GLOB PROPEML_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/core/*/*.cpp)
add_library(propeml_core ${PROPEML_CORE_SOURCES})
target_include_directories(propeml_core PUBLIC include)
target_include_directories(propeml_core SYSTEM PUBLIC ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(propeml_core PUBLIC Eigen3::Eigen ${OCTOMAP_LIBRARIES} PRIVATE Ceres::ceres PkgConfig::CAIRO ZLIB::ZLIB)
target_compile_options(propeml_core PRIVATE ${PROPEML_WARNINGS})
set_target_properties(propeml_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

# ----------------------------------------------------------------------------
# Command-line tools (need no roscore; rosrun-able from devel/lib/propeml)
add_executable(propeml_features src/tools/propeml_features.cpp)
target_link_libraries(propeml_features PRIVATE propeml_core propeml_cli)
target_compile_options(propeml_features PRIVATE ${PROPEML_WARNINGS})

add_executable(propeml_eval src/tools/propeml_eval.cpp)
target_link_libraries(propeml_eval PRIVATE propeml_core propeml_cli PkgConfig::CAIRO)  # cairo: --plots
target_compile_options(propeml_eval PRIVATE ${PROPEML_WARNINGS})

add_executable(propeml_relays src/tools/propeml_relays.cpp)
target_link_libraries(propeml_relays PRIVATE propeml_core propeml_cli)
target_compile_options(propeml_relays PRIVATE ${PROPEML_WARNINGS})

# The paper-scale mission (scripts/scale_mission.sh): generated, not bundled
add_executable(propeml_scale_mission src/tools/propeml_scale_mission.cpp)
target_link_libraries(propeml_scale_mission PRIVATE propeml_core propeml_cli)
target_compile_options(propeml_scale_mission PRIVATE ${PROPEML_WARNINGS})

install(TARGETS propeml_core
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  RUNTIME DESTINATION ${CATKIN_GLOBAL_BIN_DESTINATION})
install(TARGETS propeml_features propeml_eval propeml_relays propeml_scale_mission RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
# The core's headers are its API; the node's (include/propeml/ros/) are internal.
install(DIRECTORY include/propeml/ DESTINATION ${CATKIN_PACKAGE_INCLUDE_DESTINATION}
  FILES_MATCHING PATTERN "*.h" PATTERN "ros" EXCLUDE)

# ----------------------------------------------------------------------------
# ROS wrapper, node and ROS tools
if(PROPEML_WITH_ROS)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/ros_node.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/mission_to_bag.cmake OPTIONAL)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/load_test.cmake OPTIONAL)
endif()
if(PROPEML_BUILD_FUZZ)
  include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/fuzz.cmake)
endif()

# ----------------------------------------------------------------------------
# Tests (catkin's CATKIN_ENABLE_TESTING, on by default; -DCATKIN_ENABLE_TESTING=OFF builds none)
if(CATKIN_ENABLE_TESTING)
enable_testing()
# Tests of the core (gtest, no roscore): `ctest` in the build folder.
# scripts/test.sh runs them once, under ASan + UBSan (build/asan), and turns
# them off in its Release build (build-release), which runs every other test.
option(PROPEML_CORE_TESTS "Build the core's test binaries (propeml_core_tests, propeml_concurrency_tests, propeml_pcl_tests)" ON)
if(PROPEML_CORE_TESTS)
find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB PROPEML_CORE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test/core/*.cpp)
add_executable(propeml_core_tests ${PROPEML_CORE_TEST_SOURCES})
target_include_directories(propeml_core_tests PRIVATE test)
# cairo: the top-view test decodes the PNG with cairo_image_surface_create_from_png
# ceres: test_eval_parallel solves the conventional models' least squares as they did before
# propeml_cli: test_evaluation checks the tools' JSON writer (src/tools/cli.h)
target_link_libraries(propeml_core_tests PRIVATE propeml_core propeml_cli PkgConfig::CAIRO Ceres::ceres GTest::gtest GTest::gtest_main
                      pthread)
target_compile_options(propeml_core_tests PRIVATE ${PROPEML_WARNINGS} ${PROPEML_TEST_OPTIMIZATION})
target_compile_definitions(propeml_core_tests PRIVATE
  PROPEML_FEATURES_EXE="$<TARGET_FILE:propeml_features>"
  PROPEML_EVAL_EXE="$<TARGET_FILE:propeml_eval>"
  PROPEML_SCALE_MISSION_EXE="$<TARGET_FILE:propeml_scale_mission>"
  PROPEML_MISSIONS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data/missions"
  PROPEML_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
add_dependencies(propeml_core_tests propeml_features propeml_eval propeml_scale_mission)
gtest_discover_tests(propeml_core_tests DISCOVERY_MODE PRE_TEST TEST_PREFIX "core.")

# The suites with threads (the map's lock, the map's integration threads, the
# online learner, the signal map's workers) in a binary of their own: what
# scripts/test.sh runs under ThreadSanitizer, without compiling every test.
add_executable(propeml_concurrency_tests EXCLUDE_FROM_ALL
  test/core/test_occupancy_map.cpp test/core/test_online_learner.cpp test/core/test_signal_map.cpp
  test/core/test_link_field.cpp test/core/test_scan_store.cpp test/core/test_signal_map_cancel.cpp
  test/ros/unit/test_worker_cancel.cpp)
target_include_directories(propeml_concurrency_tests PRIVATE test)
target_link_libraries(propeml_concurrency_tests PRIVATE propeml_core propeml_cli GTest::gtest GTest::gtest_main pthread)
target_compile_options(propeml_concurrency_tests PRIVATE ${PROPEML_WARNINGS} ${PROPEML_TEST_OPTIMIZATION})
target_compile_definitions(propeml_concurrency_tests PRIVATE
  PROPEML_MISSIONS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data/missions"
  PROPEML_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")

# Our PCD reader against files written by PCL (a binary of its own: PCL pulls
# in VTK and OpenNI2, which the core tests should not link).
find_package(PCL REQUIRED COMPONENTS common io)
add_executable(propeml_pcl_tests test/pcl/test_pcd_against_pcl.cpp)
target_include_directories(propeml_pcl_tests PRIVATE test)
target_include_directories(propeml_pcl_tests SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(propeml_pcl_tests PRIVATE propeml_core GTest::gtest GTest::gtest_main
  ${PCL_COMMON_LIBRARIES} ${PCL_IO_LIBRARIES})
target_compile_options(propeml_pcl_tests PRIVATE ${PROPEML_WARNINGS} ${PROPEML_TEST_OPTIMIZATION})
gtest_discover_tests(propeml_pcl_tests DISCOVERY_MODE PRE_TEST TEST_PREFIX "core.")
endif()  # PROPEML_CORE_TESTS

# The core's layout: each stage includes only itself and earlier stages, and no ROS.
add_test(NAME core.layout COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layout.py
                                  ${CMAKE_CURRENT_SOURCE_DIR})
# No function outside the tests over 120 lines (scripts/long_functions.py lists those over 100).
add_test(NAME core.function_length COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/long_functions.py
                                           --root ${CMAKE_CURRENT_SOURCE_DIR} --fail-over 120 src include)

# The mission simulator, once: install (Sionna RT into build/sim-venv), a
# --quick mission, its replay, determinism. Needs PyPI the first time.
option(PROPEML_SIM_SMOKE_TEST "Register the simulator smoke test" ON)
if(PROPEML_SIM_SMOKE_TEST)
  add_test(NAME sim.quick_smoke
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test/sim/quick_smoke.sh $<TARGET_FILE:propeml_features>
            ${CMAKE_CURRENT_BINARY_DIR}/sim_smoke)
  # COST: ctest starts it first (a fresh build has no timings of earlier runs)
  set_tests_properties(sim.quick_smoke PROPERTIES TIMEOUT 900 COST 1000)
endif()

endif()  # CATKIN_ENABLE_TESTING

# ----------------------------------------------------------------------------
# Benchmarks (Google Benchmark; built, never part of the test run)
if(PROPEML_BUILD_BENCH)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    add_executable(propeml_bench test/bench/propeml_bench.cpp)
    target_link_libraries(propeml_bench PRIVATE propeml_core benchmark::benchmark)
    target_compile_options(propeml_bench PRIVATE ${PROPEML_WARNINGS})
  endif()
  # The replay benchmark of scan integration (plain executable: prints a table).
  add_executable(propeml_bench_integration test/bench/bench_integration.cpp)
  target_link_libraries(propeml_bench_integration PRIVATE propeml_core propeml_cli)
  target_compile_options(propeml_bench_integration PRIVATE ${PROPEML_WARNINGS})
  if(NOT benchmark_FOUND)
    message(STATUS "Google Benchmark not found: propeml_bench is not built")
  endif()
endif()
