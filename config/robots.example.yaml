# A team for propeml_node: its robots and its static radios. Copy this file,
# change the ids, frames, topics and positions to your team's, and pass it
# next to config/propeml.yaml:
#
#   roslaunch propeml propeml.launch robots_config:=my_robots.yaml
#
# roslaunch loads it into the node's namespace (~robots, ~static_radios).
# Every position is in the map frame (config/propeml.yaml map_frame, "map").
# Topics are relative names: remap them in the launch file, e.g.
#   <remap from="husky1/points" to="/husky1/velodyne_points"/>.
# docs/reference.md ("Parameters": robots and static radios) has every key and its
# default. test/ros/unit/test_node_params.cpp loads this file with the
# node's own parameter loader.

robots:
  # A robot whose pose comes from tf (map -> husky1/base_link), e.g. from a
  # SLAM or localisation node, with a LiDAR on its own topic.
  - id: husky1                  # unique; also the default radio id
    radio_id: husky1            # the id its RSS reports use (RssMeasurement tx_id / rx_id)
    tx_power_dbm: 20.0          # its radio's transmit power [dBm], [-30, 40]
    pose_source: tf             # tf, pose (geometry_msgs/PoseStamped) or odometry (nav_msgs/Odometry)
    frame: husky1/base_link     # tf: its pose is map_frame -> frame
    antenna_offset_m: [0.0, 0.0, 0.5]   # its antenna in `frame` [m]
    cloud_topics: [husky1/velodyne_points]  # sensor_msgs/PointCloud2 of its LiDARs (relative names)

  # A robot whose pose comes from an odometry topic (nav_msgs/Odometry in the
  # map frame); its clouds are in `frame` or related to it by a static tf.
  - id: spot1                   # unique
    radio_id: spot1_radio       # its RSS reports name it so
    tx_power_dbm: 17.0          # [dBm], [-30, 40]
    pose_source: odometry       # poses from pose_topic
    frame: spot1/body           # the frame its odometry describes
    pose_topic: spot1/odom      # nav_msgs/Odometry (default <id>/odom)
    antenna_offset_m: [0.0, 0.0, 0.3]   # its antenna in `frame` [m]
    cloud_topics: [spot1/points]        # its LiDAR (the default <id>/points)

static_radios:
  # The base station: the radio every connection leads to.
  - id: base                    # unique; the id its RSS reports use
    kind: base                  # base or relay
    position_m: [0.0, 0.0, 1.5] # its antenna in the map frame [m], required
    tx_power_dbm: 20.0          # [dBm], [-30, 40]

  # A relay placed before the run (relays dropped during it are announced on
  # the relays topic, propeml/RelayAnnouncement, and need no entry here).
  - id: relay1                  # unique
    kind: relay                 # base or relay
    position_m: [25.0, 4.0, 1.0]  # its antenna in the map frame [m], required
    tx_power_dbm: 17.0          # [dBm], [-30, 40]
