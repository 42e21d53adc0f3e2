# One link of the radio graph (~radio_graph): an unordered pair of radios.
string a                       # radio ids
string b
float64 rss_dbm                # RSS of the weaker direction [dBm]: min(P_a, P_b) - path loss
float64 rss_std_db             # its standard deviation [dB]
float64 p_link                 # P(RSS >= connectivity_threshold_dbm)
bool measured                  # recent RSS reports of the pair went into rss_dbm / rss_std_db
uint32 n_measurements          # how many (radio_graph/measurement_window_s)
