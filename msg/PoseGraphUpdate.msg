# Corrected poses of some keyframes of one robot, as a pose-graph back end
# publishes them after a loop closure (incremental: only the keyframes whose
# poses changed, as LAMP's pose_graph_msgs/PoseGraph incremental updates).
# Each keyframe's scan (propeml/KeyedScan) leaves the map at its old pose and
# enters it at the new one. A key whose scan has not been integrated is an
# error: the whole update is refused (counted).
Header header                   # stamp: when the back end optimised; frame_id: the map frame (empty: the map frame)
string robot_id                 # the robot (empty: the robot of the topic); must be the topic's robot otherwise
uint64[] keys                   # keyframe keys
geometry_msgs/Pose[] poses      # their corrected poses in the map frame, one per key
