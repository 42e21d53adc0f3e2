# mission_to_bag: a propeml-mission/1 directory -> a rosbag for the node
# (+ its rosparam yaml), and its test. Included from CMakeLists.txt after
# generate_messages() and catkin_package().

add_executable(mission_to_bag src/tools/mission_to_bag.cpp)
# propeml_ros: pointsToCloud
target_link_libraries(mission_to_bag PRIVATE propeml_ros propeml_cli ${catkin_LIBRARIES})
target_include_directories(mission_to_bag SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
target_compile_options(mission_to_bag PRIVATE ${PROPEML_WARNINGS})
# the generated message headers (devel/include/propeml/*.h)
add_dependencies(mission_to_bag ${${PROJECT_NAME}_EXPORTED_TARGETS})
install(TARGETS mission_to_bag RUNTIME DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

if(CATKIN_ENABLE_TESTING)
# Test (gtest, no roscore): converts a window of a bundled mission, reads the bag back.
enable_testing()
find_package(GTest REQUIRED)
include(GoogleTest)
add_executable(test_mission_to_bag test/ros/test_mission_to_bag.cpp)
target_include_directories(test_mission_to_bag PRIVATE test)
target_include_directories(test_mission_to_bag SYSTEM PRIVATE ${catkin_INCLUDE_DIRS})
target_link_libraries(test_mission_to_bag PRIVATE propeml_core ${catkin_LIBRARIES}
  GTest::gtest GTest::gtest_main pthread)
target_compile_options(test_mission_to_bag PRIVATE ${PROPEML_WARNINGS} ${PROPEML_TEST_OPTIMIZATION})
target_compile_definitions(test_mission_to_bag PRIVATE
  MISSION_TO_BAG_EXE="$<TARGET_FILE:mission_to_bag>"
  PROPEML_MISSIONS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data/missions")
add_dependencies(test_mission_to_bag mission_to_bag ${${PROJECT_NAME}_EXPORTED_TARGETS})
gtest_discover_tests(test_mission_to_bag DISCOVERY_MODE PRE_TEST TEST_PREFIX "ros.")
endif()  # CATKIN_ENABLE_TESTING
