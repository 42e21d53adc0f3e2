# Every PropEM feature of one tx -> rx link (docs/propem.md). Lengths [m], losses [dB].
float64 distance_m
float64 log10_distance
# line of sight: voxel counts by class (3D DDA, both end voxels included) and lengths
int32 n_free
int32 n_occupied
int32 n_maybe
int32 n_unknown
float64 free_length_m
float64 occupied_length_m
float64 maybe_length_m
float64 unknown_length_m
float64 not_free_length_m
bool strictly_visible       # every voxel on the line of sight is free
bool strictly_not_visible   # at least one voxel on it is occupied
# two-ray ground reflection
float64 tx_height_m
float64 rx_height_m
bool tx_floor_found
bool rx_floor_found
float64 reflection_loss_db  # + = gain
# knife-edge diffraction over the first Fresnel zone
float64 max_v
float64 max_v_distance_m
float64 diffraction_loss_db
float64 fresnel_radius_m
