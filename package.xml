<?xml version="1.0"?>
<package format="3">
  <name>propeml</name>
  <version>0.1.0</version>
  <description>
    PropEM-L: predicts the radio signal strength between two points of an
    underground space from the 3D occupancy map that robots build with LiDAR.
    A ROS-free core library (OctoMap integration, link features, models) and
    ROS 1 tools around it.
  </description>
  <maintainer email="propeml@example.org">propeml developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <depend>eigen</depend>
  <depend>octomap</depend>
  <depend>libceres-dev</depend>
  <depend>libcairo2-dev</depend>
  <depend>zlib</depend>
  <build_depend>libcli11-dev</build_depend>
  <build_depend>nlohmann-json3-dev</build_depend>

  <build_depend>message_generation</build_depend>
  <exec_depend>message_runtime</exec_depend>
  <depend>roscpp</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_eigen</depend>
  <depend>diagnostic_updater</depend>
  <depend>tf2_msgs</depend>
  <depend>rosbag_storage</depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>rviz</exec_depend>

  <test_depend>gtest</test_depend>
  <test_depend>rostest</test_depend>
  <test_depend>libpcl-all-dev</test_depend>
  <test_depend>benchmark</test_depend>
</package>
