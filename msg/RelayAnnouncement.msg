# A static radio (a relay a robot has just dropped, or a base station) and where it is.
# Announcing an id again moves it (e.g. a relay picked up and dropped elsewhere).
Header header                 # stamp: when it was put down; frame_id: frame of `position` (empty: the map frame)
string radio_id               # the id its RSS reports use
uint8 RELAY=0                 # a relay a robot has dropped (the default)
uint8 BASE=1                  # a base station
uint8 kind                    # RELAY or BASE; another value is refused (counted in ~status relays_refused)
geometry_msgs/Point position  # antenna position [m]
float32 tx_power_dbm          # transmit power [dBm]
