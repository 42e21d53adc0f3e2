# The radio graph of the team (docs/connectivity.md): the bases, the static relays and the
# robots at their latest positions, every pair's link and each radio's path to a base.
# Published on ~radio_graph at every signal-map refresh.
Header header                  # frame_id: the map frame
float64 connectivity_threshold_dbm
propeml/RadioNode[] vertices
propeml/RadioLink[] edges      # pairs with a prediction or a recent measurement
