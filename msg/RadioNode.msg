# One radio of the radio graph (~radio_graph): a base station, a static relay or a robot.
string id                      # the radio id (RSS reports use it)
uint8 BASE=0
uint8 RELAY=1
uint8 ROBOT=2
uint8 kind
geometry_msgs/Point position   # antenna position, map frame [m]
float64 tx_power_dbm
# Its most probable path to a base (docs/connectivity.md):
float64 p_connected            # product of p_link over the path (1 for a base, 0: no path)
int32 hops                     # edges on the path (0: a base, -1: no path)
float64 bottleneck_rss_dbm     # RSS of the weakest hop [dBm] (+inf for a base, -inf: no path)
string[] path                  # radio ids from this radio to the base (empty: no path)
