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
  target_compile_options(propeml_ros_unit_tests PRIVATE ${PROPEML_WARNINGS})
  target_compile_definitions(propeml_ros_unit_tests PRIVATE
    PROPEML_CONFIG_YAML="${CMAKE_CURRENT_SOURCE_DIR}/config/propeml.yaml"
    PROPEML_ROBOTS_EXAMPLE_YAML="${CMAKE_CURRENT_SOURCE_DIR}/config/robots.example.yaml"
    PROPEML_REFERENCE_MD="${CMAKE_CURRENT_SOURCE_DIR}/docs/reference.md")
  gtest_discover_tests(propeml_ros_unit_tests DISCOVERY_MODE PRE_TEST TEST_PREFIX "ros.")
endif()

# rostest: the node's interface end to end (a bag in, services and topics
# checked against the core). Registered with ctest; needs no running roscore.
find_package(rostest QUIET)
add_executable(propeml_node_interface_test test/ros/rostest/test_node_interface.cpp)
target_include_directories(propeml_node_interface_test PRIVATE test)
target_link_libraries(propeml_node_interface_test PRIVATE propeml_ros GTest::gtest)
target_compile_options(propeml_node_interface_test PRIVATE ${PROPEML_WARNINGS})
add_test(NAME ros.node_interface
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test/ros/rostest/run.sh ${CMAKE_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/rostest_node)
set_tests_properties(ros.node_interface PROPERTIES TIMEOUT 900)
set_tests_properties(ros.node_interface PROPERTIES RUN_SERIAL TRUE)

# rostest: the same bag with bad messages on every input interleaved; the
# node counts each cause and answers on the good data as the core does.
add_executable(propeml_bad_messages_test test/ros/rostest/test_bad_messages.cpp)
target_include_directories(propeml_bad_messages_test PRIVATE test)
target_link_libraries(propeml_bad_messages_test PRIVATE propeml_ros GTest::gtest)
target_compile_options(propeml_bad_messages_test PRIVATE ${PROPEML_WARNINGS})
add_test(NAME ros.bad_messages
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test/ros/rostest/run.sh ${CMAKE_BINARY_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/rostest_bad_messages bad_messages)
set_tests_properties(ros.bad_messages PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

# rostest under simulated time: the test publishes /clock, feeds part of the
# bag, moves the clock back (rosbag play -l) and feeds it again; clouds of a
# PoseStamped and an Odometry robot against the core map.
add_executable(propeml_time_jump_test test/ros/rostest/test_time_jump.cpp)
target_include_directories(propeml_time_jump_test PRIVATE test)
target_link_libraries(propeml_time_jump_test PRIVATE propeml_ros GTest::gtest)
target_compile_options(propeml_time_jump_test PRIVATE ${PROPEML_WARNINGS})
add_test(NAME ros.time_jump
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test/ros/rostest/run.sh ${CMAKE_BINARY_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/rostest_time_jump time_jump)
set_tests_properties(ros.time_jump PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

# rostest under simulated time (the node and the evaluator agree): starting models fitted by the
# core on the mine mission, a 40 s urban bag played into the node by rosbag
# play at rate 2; every model's whole-run online MAE (~online_scores) within
# 0.5 dB of the core's evaluator (onlineScore) on the same slice.
add_executable(propeml_online_scores_test test/ros/rostest/test_online_scores.cpp)
target_include_directories(propeml_online_scores_test PRIVATE test)
target_link_libraries(propeml_online_scores_test PRIVATE propeml_ros GTest::gtest)
target_compile_options(propeml_online_scores_test PRIVATE ${PROPEML_WARNINGS})
add_test(NAME ros.online_scores
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test/ros/rostest/run.sh ${CMAKE_BINARY_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/rostest_online_scores online_scores)
# The node agrees with the evaluator to ~1e-6 dB here: a report waits for the
# clouds of its instant (RobotInputs) and a sample that came while its
# period's update was due or training waits for it to be scored (OnlineLearner).
set_tests_properties(ros.online_scores PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

# rostest of the keyed inputs: a burst of five-minute-old keyed scans at
# drifted poses (no tf), a pose-graph update with the true poses; the node's
# map must be the core's of the true poses (voxel count, link features).
add_executable(propeml_keyed_scans_test test/ros/rostest/test_keyed_scans.cpp)
target_include_directories(propeml_keyed_scans_test PRIVATE test)
target_link_libraries(propeml_keyed_scans_test PRIVATE propeml_ros GTest::gtest)
target_compile_options(propeml_keyed_scans_test PRIVATE ${PROPEML_WARNINGS})
add_test(NAME ros.keyed_scans
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test/ros/rostest/run.sh ${CMAKE_BINARY_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/rostest_keyed_scans keyed_scans)
set_tests_properties(ros.keyed_scans PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

# rviz with rviz/propeml.rviz under Xvfb on a short bag: the screenshot
# (kept as a CI artifact in <build>/artifacts/) must show RSS-coloured cells.
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/artifacts)
add_test(NAME ros.rviz_screenshot
  COMMAND ${CMAKE_COMMAND} -E env PROPEML_BUILD_DIR=${CMAKE_BINARY_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/scripts/rviz_screenshot.sh ${CMAKE_BINARY_DIR}/artifacts/rviz_screenshot.png)
set_tests_properties(ros.rviz_screenshot PROPERTIES RUN_SERIAL TRUE TIMEOUT 600)
endif()  # CATKIN_ENABLE_TESTING
