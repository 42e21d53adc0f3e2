# Where a robot should drop its next relay (docs/connectivity.md "Where to drop the next relay").
# On ~relay_advice: one message per robot with a known position every relay_advice/publish_period_s;
# also the answer of ~suggest_relay.
Header header                  # frame_id: the map frame
string robot_id
uint8 KEEP_GOING=0             # well connected: keep exploring
uint8 DROP_NOW=1               # drop the relay here
uint8 GO_BACK=2                # go back to drop_position (path) and drop it there
uint8 NONE_KNOWN=3             # no reachable explored cell is connected well enough
uint8 action
string action_name             # keep_going, drop_now, go_back, none_known
geometry_msgs/Point drop_position  # the best drop cell (DROP_NOW: the robot's cell)
float64 drop_p_connected       # that cell's own probability of a connection to a base
float64 robot_p_connected      # the robot's cell's probability now
uint32 cells_gained            # target cells a relay there would connect (p >= p_min)
uint32 cells_target            # target cells not connected today
nav_msgs/Path path             # GO_BACK: from the robot's cell to drop_position (else empty)
string reason                  # one sentence for the operator
