# One model's prediction for a link.
string model          # one of simple_path_loss, visibility, shadowing_heuristic, two_ray, knife_edge,
                      # reflection_diffraction, nn_vis, nn_vox, nn_ref, nn_diff, nn_all
bool fitted           # false: the model has not been trained yet (it predicts its prior)
float64 path_loss_db
float64 rss_dbm       # tx_power_dbm - path_loss_db
float64 std_db        # predictive standard deviation [dB]
float64 p_link        # P(RSS >= the request's link threshold)
