# The thin ROS wrapper (params loader, message conversions, node class), the
# node executable and the wrapper's tests.
add_library(propeml_ros
  src/ros/connectivity_services.cpp
  src/ros/conversions.cpp
  src/ros/node_params.cpp
  src/ros/params_loader.cpp
  src/ros/cloud_integrator.cpp
  src/ros/diagnostics.cpp
  src/ros/keyed_inputs.cpp
  src/ros/learning_worker.cpp
  src/ros/markers.cpp
  src/ros/node_context.cpp
  src/ros/node.cpp
  src/ros/query_services.cpp
  src/ros/robot_inputs.cpp
  src/ros/signal_map_worker.cpp)
target_include_directories(propeml_ros PUBLIC include ${CATKIN_DEVEL_PREFIX}/${CATKIN_GLOBAL_INCLUDE_DESTINATION})
target_include_directories(propeml_ros SYSTEM PUBLIC ${catkin_INCLUDE_DIRS})
target_link_libraries(propeml_ros PUBLIC propeml_core ${catkin_LIBRARIES})
target_compile_options(propeml_ros PRIVATE ${PROPEML_WARNINGS})
add_dependencies(propeml_ros ${${PROJECT_NAME}_EXPORTED_TARGETS})
# two units of seven files (PROPEML_UNITY_BUILD)
set_target_properties(propeml_ros PROPERTIES UNITY_BUILD ${PROPEML_UNITY_BUILD} UNITY_BUILD_BATCH_SIZE 7)

add_executable(propeml_node src/propeml_node.cpp)
target_link_libraries(propeml_node PRIVATE propeml_ros)
target_compile_options(propeml_node PRIVATE ${PROPEML_WARNINGS})

install(TARGETS propeml_ros
  ARCHIVE DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION}
  LIBRARY DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
install(TARGETS propeml_node RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY launch config rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION} OPTIONAL)

if(CATKIN_ENABLE_TESTING)
# Unit tests of the wrapper (no roscore): parameter loading, conversions.
find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB PROPEML_ROS_UNIT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test/ros/unit/*.cpp)
if(PROPEML_ROS_UNIT_TEST_SOURCES)
  add_executable(propeml_ros_unit_tests ${PROPEML_ROS_UNIT_TEST_SOURCES})
  target_include_directories(propeml_ros_unit_tests PRIVATE test)
  target_link_libraries(propeml_ros_unit_tests PRIVATE propeml_ros GTest::gtest GTest::gtest_main)
  target_compile_options(propeml_ros_unit_tests PRIVATE ${PROPEML_WARNINGS} ${PROPEML_TEST_OPTIMIZATION})
  set_target_properties(propeml_ros_unit_tests PROPERTIES UNITY_BUILD ${PROPEML_UNITY_BUILD} UNITY_BUILD_BATCH_SIZE 5)
  target_compile_definitions(propeml_ros_unit_tests PRIVATE
    PROPEML_CONFIG_YAML="${CMAKE_CURRENT_SOURCE_DIR}/config/propeml.yaml"
    PROPEML_ROBOTS_EXAMPLE_YAML="${CMAKE_CURRENT_SOURCE_DIR}/config/robots.example.yaml"
    PROPEML_REFERENCE_MD="${CMAKE_CURRENT_SOURCE_DIR}/docs/reference.md")
  gtest_discover_tests(propeml_ros_unit_tests DISCOVERY_MODE PRE_TEST TEST_PREFIX "ros.")
endif()
# The unity-built folders (src/ros/, test/ros/unit/) compile in any batching:
# no namespace-scope name is defined in two files of one folder.
add_test(NAME ros.unity_names COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_unity_names.py
                                      ${CMAKE_CURRENT_SOURCE_DIR})

find_package(rostest QUIET)
# One rostest: test/ros/rostest/test_NAME.cpp built as propeml_NAME_test, run
# by run.sh (a bag of the bundled urban mission, then NAME.test under its own
# roscore) as ctest ros.NAME in OUT_DIR, one at a time.
function(propeml_rostest name out_dir timeout_s)
  add_executable(propeml_${name}_test test/ros/rostest/test_${name}.cpp)
  target_include_directories(propeml_${name}_test PRIVATE test)
  target_link_libraries(propeml_${name}_test PRIVATE propeml_ros GTest::gtest)
  target_compile_options(propeml_${name}_test PRIVATE ${PROPEML_WARNINGS} ${PROPEML_TEST_OPTIMIZATION})
  add_test(NAME ros.${name}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test/ros/rostest/run.sh ${CMAKE_BINARY_DIR}
            ${CMAKE_CURRENT_BINARY_DIR}/${out_dir} ${name})
  set_tests_properties(ros.${name} PROPERTIES TIMEOUT ${timeout_s} RUN_SERIAL TRUE)
endfunction()

# rostest: the node's interface end to end (a bag in, services and topics
# checked against the core). Registered with ctest; needs no running roscore.
propeml_rostest(node_interface rostest_node 900)

# rostest: the same bag with bad messages on every input interleaved; the
# node counts each cause and answers on the good data as the core does.
propeml_rostest(bad_messages rostest_bad_messages 600)

# rostest under simulated time: the test publishes /clock, feeds part of the
# bag, moves the clock back (rosbag play -l) and feeds it again; clouds of a
# PoseStamped and an Odometry robot against the core map.
propeml_rostest(time_jump rostest_time_jump 600)

# rostest under simulated time (the node and the evaluator agree): starting models fitted by the
# core on the mine mission, a 40 s urban bag played into the node by rosbag
# play at rate 2; every model's whole-run online MAE (~online_scores) within
# 0.5 dB of the core's evaluator (onlineScore) on the same slice.
# The node agrees with the evaluator to ~1e-6 dB here: a report waits for the
# clouds of its instant (RobotInputs) and a sample that came while its
# period's update was due or training waits for it to be scored (OnlineLearner).
propeml_rostest(online_scores rostest_online_scores 600)

# rostest of the keyed inputs: a burst of five-minute-old keyed scans at
# drifted poses (no tf), a pose-graph update with the true poses; the node's
# map must be the core's of the true poses (voxel count, link features).
propeml_rostest(keyed_scans rostest_keyed_scans 600)

# rostest of a mission with drift and loop closures (io/drift.h: planDrift, as
# mission_to_bag --keyed), under simulated time: keyed scans at drifted poses,
# a burst of late keyframes and reports, corrections at the loop closures; the
# node's map (~save_map) and link features against the core's of the true
# poses, the samples re-placed.
propeml_rostest(pose_graph rostest_pose_graph 300)

# rviz with rviz/propeml.rviz under Xvfb on a short bag: the screenshot
# (kept as a CI artifact in <build>/artifacts/) must show RSS-coloured cells.
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/artifacts)
add_test(NAME ros.rviz_screenshot
  COMMAND ${CMAKE_COMMAND} -E env PROPEML_BUILD_DIR=${CMAKE_BINARY_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/scripts/rviz_screenshot.sh ${CMAKE_BINARY_DIR}/artifacts/rviz_screenshot.png)
set_tests_properties(ros.rviz_screenshot PROPERTIES RUN_SERIAL TRUE TIMEOUT 600)
endif()  # CATKIN_ENABLE_TESTING
