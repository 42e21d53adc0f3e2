# the ROS wrapper library, the node and their tests (filled in by the node work)
