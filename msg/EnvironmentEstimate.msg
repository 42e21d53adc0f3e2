# What the node has learned about the environment (published latched on ~environment after every update).
Header header
float64 eta_los                  # path-loss exponent of line-of-sight links (visibility model)
float64 eta_nlos                 # path-loss exponent of non-line-of-sight links (visibility model)
float64 eta                      # path-loss exponent of the log-distance model
float64 shadowing_db_per_m       # extra loss per metre of not-free space (shadowing model)
uint32 samples_total             # samples of this mission so far (measured + augmented)
uint32 samples_measured
uint32 samples_augmented
uint32 updates                   # online updates done
string default_model
float64 online_mae_db            # prequential MAE of the default model over the last update period; NaN before any
float64 online_mae_total_db      # ... over the whole mission so far
string[] parameter_names         # every fitted parameter of the conventional models, "<model>.<name>"
float64[] parameter_values
