# A keyframe's scan as a pose-graph SLAM front end sends it: the cloud in the
# keyframe's own frame and the keyframe's pose in the map frame, so that the
# node needs no tf lookup (minutes-old scans of a burst are integrated) and
# can move the scan when the back end corrects the keyframe
# (propeml/PoseGraphUpdate). It carries what these publish:
# - LAMP (the SubT pose-graph SLAM): pose_graph_msgs/KeyedScan (key, scan:
#   a PointCloud2 in the keyframe frame) with the pose of the same key's
#   pose_graph_msgs/PoseGraphNode (in the map frame): one message here per
#   keyed scan, the key as LAMP publishes it (its gtsam symbol as a uint64);
# - hdl_graph_slam: a keyframe (its id, its optimised pose in the map frame,
#   its cloud in the sensor frame at the keyframe);
# - voxgraph: a submap's input cloud in the submap frame, with the submap's
#   pose-graph pose as the keyframe pose.
Header header                   # stamp: the keyframe's time; frame_id: the frame of `pose` (the map frame; empty: the map frame)
string robot_id                 # the robot (empty: the robot of the topic); must be the topic's robot otherwise
uint64 key                      # keyframe key, unique per robot
geometry_msgs/Pose pose         # keyframe pose in the map frame (unit quaternion)
sensor_msgs/PointCloud2 cloud   # the scan in the keyframe frame (x, y, z FLOAT32 or FLOAT64); the sensor at its origin
