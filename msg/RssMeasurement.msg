# One received-signal-strength report of a radio link, as the radio logged it.
Header header      # stamp: when the packet was received (the position of both radios is taken then); frame_id unused
string tx_id       # the transmitting radio (a radio_id of the node's parameters or of a relay announcement)
string rx_id       # the receiving radio
float32 rss_dbm    # received signal strength [dBm]
float32 noise_dbm  # noise floor the radio reported [dBm]; NaN when the radio does not report it
