# A static radio (a relay a robot has just dropped, or a base station) and where it is.
# Announcing an id again moves it (e.g. a relay picked up and dropped elsewhere).
Header header                 # stamp: when it was put down; frame_id: frame of `position` (empty: the map frame)
string radio_id               # the id its RSS reports use
string kind                   # "relay" or "base"
geometry_msgs/Point position  # antenna position [m]
float32 tx_power_dbm          # transmit power [dBm]
