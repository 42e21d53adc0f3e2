# propeml_node parameters: every key, with its type, default and unit.
# These values ARE the defaults (the Params structs of the core library);
# a key left out keeps its default. A bad value or an unknown key stops the
# node with a message naming the key and the value.
# Subscribed topics are relative names, not parameters: rss, relays and each
# robot's cloud_topics / pose_topic; remap them in the launch file, e.g.
# <remap from="rss" to="/mesh/rss"/>.

map_frame: map              # string. REP-105 frame of every position (clouds, poses, radios, queries)
transform_timeout_s: 0.5    # double [s], (0, 10]. A cloud waits this long for its transform/pose, then is dropped
scan_queue_size: 10         # int, [1, 1000]. Clouds waiting for integration; when full the oldest is dropped
keyed_queue_size: 2000      # int, [1, 100000]. Keyed scans and pose-graph updates waiting for integration (bursts);
                            #       when full the oldest keyed scan is dropped
correction_batch_window_s: 0.05 # double [s], [0, 10]. A pose-graph update waits this long for more (a team's, sent at
                            #       once; a keyed scan ends the wait): one rebuild for them all
pose_sample_hz: 20.0        # double [Hz], [1, 200]. tf robots: how often their pose is sampled for the radio tracks
query_margin_m: 100.0       # double [m], [0, 1e5]. Service queries farther than this outside the mapped box are refused
status_hz: 1.0              # double [Hz], [0.1, 100]. Rate of ~status

map:                        # the OctoMap (core: MapParams)
  resolution_m: 0.5         # double [m], [0.2, 1.5]. Voxel edge
  prob_hit: 0.7             # double, (0.5, 1). Occupancy probability of a scan end point's voxel
  prob_miss: 0.4            # double, (0, 0.5). ... of a voxel a ray passes through
  clamping_min: 0.12        # double, (0, 0.5). Log-odds clamping bounds, as probabilities
  clamping_max: 0.97        # double, (0.5, 1)
  max_range_m: 40.0         # double [m], (0, 1000]. Longer rays clear free space up to here and mark nothing
  free_threshold: 0.45      # double, (0, 1). p <= this: free
  occupied_threshold: 0.65  # double, (0, 1). p >= this: occupied (between: maybe occupied)
  one_ray_per_end_voxel: false  # bool. Cast one ray per end voxel instead of per point (dense LiDARs: several x faster;
                                #       every hit kept, a few free voxels miss an update). See README "Speed".
  surface_planes: true      # bool. A plane fitted to each voxel's hits: a line of sight is blocked only where it meets
                            #       the surface (antennas near floors, walls, ceilings). See docs/propem.md "Surfaces"
  surface_max_thickness_m: 0.06  # double [m], [0.005, 1]. Hits farther than this (RMS) from their plane: no surface, solid
  integration_threads: 2    # int, [1, 2]. Threads of one scan's integration: 2 fits the surface planes beside the ray
                            #       casting (the same map)

scan_store:                 # the scans pose-graph corrections move (core: ScanStoreParams); kept only when a robot has a
                            #   keyed_scan_topic or pose_graph_topic (then its clouds too: the scans without a keyframe)
  max_memory_mb: 2048.0     # double [MB], [1, 1e6]. Bound of the stored scans (points, block lists); past it the oldest
                            #       scans are evicted and their keyframes fixed
  point_quantum_m: 0.005    # double [m], [0.001, 0.05]. Quantum of a keyed scan's stored coordinates (int16 offsets in the
                            #       keyframe frame; 32767 quanta must exceed map.max_range_m)

features:                   # link features (core: FeatureParams)
  carrier_frequency_hz: 2.4e+9    # double [Hz], (1e6, 1e12). Write exponents with a sign (rosparam reads 2.4e9 as a string)
  min_link_distance_m: 0.05       # double [m], (0, 10]. Shorter links (tx == rx) are refused
  max_link_distance_m: 2000.0     # double [m], [1, 1e5]. Longer links are refused
  reflection_floor_db: -40.0      # double [dB], [-200, 0). Two-ray: lowest reflection term
  floor_search_m: 10.0            # double [m], (0, 1000]. Two-ray: floor searched this far below an antenna
  default_antenna_height_m: 0.5   # double [m], (0, 100]. Two-ray: height when no floor is found
  min_antenna_height_m: 0.05      # double [m], (0, 100]
  sweep_step_voxels: 1.0          # double [voxels], (0, 10]. Fresnel-zone sweep step
  fresnel_search_factor: 1.0      # double, (0, 10]. Sweep radius in first-Fresnel-zone radii
  max_edge_search_m: 10.0         # double [m], (0, 1000]. Deepest knife edge searched through occupied voxels
  end_clearance_m: 0.5            # double [m], [0, 5]. Unknown voxels this close to an antenna count as free (0: off)

sampling:                   # RSS reports -> training samples (core: ReplayParams, the "Missions" rules)
  max_pose_gap_s: 1.0       # double [s], (0, 60]. A robot's position is unknown without a pose within this
  static_outlier_m: 3.0     # double [m], (0, 1000]. Mission files only: static radio rows this far off their median
  augment: true             # bool. Noise-floor samples for links that went silent
  augment_silence_s: 120.0  # double [s], (0, 3600]. ... silent (no report either way) for this long
  augment_period_s: 1.0     # double [s], (0, 60]. ... one per pair per this period
  noise_floor_dbm: -94.0    # double [dBm], [-200, 0]. RSS of an augmented sample
  max_keyframe_gap_s: 10.0  # double [s], (0, 600]. Keyframe robots: a report is placed between the keyframes around
                            #   it if at most this far apart (and waits this long past its stamp for the one after it)

learning:                   # online learning (core: LearningParams)
  models_directory: ""      # string. Starting models (propeml_eval --save-models DIR); "" = untrained (log-distance prior)
  default_model: nn_all     # string, a model name. Model of predict_rss with no model name, and of the signal map:
                            #   simple_path_loss, visibility, shadowing_heuristic, two_ray, knife_edge,
                            #   reflection_diffraction, nn_vis, nn_vox, nn_ref, nn_diff, nn_all
  update_period_s: 60.0     # double [s], [1, 3600]. Online update period (sample time from the first sample,
                            #   as propeml_eval --online)
  epochs: 100               # int, [1, 1000]. Most MLP epochs of an update (the held-back newest samples choose how many)
  window_s: 60.0            # double [s], [1, 3600]. MLPs train on the samples of the last window_s
  max_samples: 200000       # int, [100, 1e7]. Samples kept for the conventional refits (oldest dropped)
  threads: 1                # int, [1, 64]. Threads of an update (the models train side by side) and of scoring
                            #   waiting samples; the results do not depend on it
  mlp:                      # the MLPs (core: MlpParams; must match saved models' shape)
    hidden: 16              # int, [1, 1024]. Units per hidden layer
    layers: 1               # int, [1, 8]
    learning_rate: 0.01     # double, (0, 1]. Adam step size
    beta1: 0.9              # double, [0, 1)
    beta2: 0.999            # double, [0, 1)
    epsilon: 1.0e-8         # double, (0, 1)
    batch_size: 2048        # int, [1, 1e6]
    max_epochs: 100         # int, [1, 1e5]. Offline training only
    validation_fraction: 0.2  # double, [0, 0.9]. Offline early stopping
    patience: 10            # int, [1, 1e5]
    seed: 1                 # int, >= 0. Weights, shuffling, validation split
    online_holdout_fraction: 0.25  # double, [0, 0.9]. Online update: newest share of the recent samples held back to
                                   #   judge it; 0: no check, always applied
    online_min_gain_db: 0.3        # double [dB], [0, 100]. Online update: applied only if it lowers the held-back MAE
                                   #   by more than this
    online_rehearsal: 1.0          # double, [0, 100]. Online update: older samples of the mission trained on per recent
                                   #   sample (keeps what was learned)
  uncertainty:              # the predictive distribution of every model (core: UncertaintyParams; docs/propem.md
                            #   "The predictive distribution"); p_link is recalibrated at signal_map/connectivity_threshold_dbm
    prior_std_db: 8.0       # double [dB], (0, 100]. Std of an untrained model or of a model file without one
    min_std_db: 0.5         # double [dB], (0, 50]. The smallest std ever predicted
    aci_step_global: 0.02   # double, [0, 1]. Online calibration of the std (adaptive conformal inference): step of the
                            #   global log scale per measured sample; 0: the offline scale only
    aci_step_bin: 0.02      # double, [0, 1]. ... step of a bin's own log scale (line-of-sight class x distance band)
    shrinkage_examples: 50.0  # double, [0, 1e6]. Offline: a bin's std is shrunk to the global one
    max_log_scale: 3.0      # double, (0, 10]. The online log scales stay within +- this (3: 20x)
    link_step: 0.03         # double, [0, 1]. Online recalibration of p_link, step per sample; 0: the Gaussian's probability
    link_step_unknown: 0.05  # double, [0, 1]. ... step of its own offset and slope for the links whose std is mostly
                             #   unseen space or novelty (weighted by that share of the variance); 0: every link shares one
    max_waveguide_gain_db: 10.0  # double [dB], [0, 100]. No model predicts a path loss below free space
                                 #   (features/carrier_frequency_hz) minus this: the most a tunnel gives over free space
    unknown_std_db_per_m: 0.5    # double [dB/m], [0, 100]. Std added in quadrature per metre of the line of sight in
                                 #   unknown or maybe-occupied voxels; 0: none
    novelty_std_db: 30.0         # double [dB], [0, 100]. Std added per unit of feature-space distance (z-scored) to
                                 #   the nearest link learned from, beyond novelty_free; 0: none
    novelty_free: 0.5            # double, [0, 100]. ... the distance that adds nothing
    max_unknown_std_db: 20.0     # double [dB], [0, 100]. The std added for unseen space and novelty together is at
                                 #   most this
    aci_step_unknown: 0.05       # double, [0, 1]. Online: step of that part's own log scale (<= 0, weighted by its
                                 #   share of the variance); 0: as the map says

signal_map:                 # the predicted-RSS map over the explored space (core: SignalMapParams)
  resolution_m: 1.0         # double [m], (0, 20]. Cell edge (>= map.resolution_m)
  antenna_height_m: 0.5     # double [m], (0, 5]. Receiver antenna height above the floor
  floor_search_m: 3.0       # double [m], (0, 20]. The floor is searched this far below a free voxel
  min_clearance_m: 1.5      # double [m], [0, 10]. Headroom a cell needs above its floor (no occupied voxel); 0 = no check
  refresh_period_s: 10.0    # double [s], [0.5, 3600]. Recomputed this often (worker thread), and at once when an
                            #   announcement adds or moves a static radio
  connectivity_threshold_dbm: -85.0  # double [dBm], [-200, 50]. A cell at least this strong has a link
  max_cells: 100000         # int, >= 1. Bound on the cells of one refresh
  threads: 1                # int, [1, 64]. Worker threads of one refresh
  max_refresh_s: 0.0        # double [s], [0, 3600]. Time budget of one refresh; 0 = none. A refresh at its budget
                            #   keeps the previous values of the cells it did not reach, and the next one starts there
                            #   (round-robin)
  link_field: false         # bool. Features from link fields: one traversal per link, the Fresnel search read from
                            #   distances computed once per refresh (see docs/propem.md "Link fields"); every refresh is
                            #   then a full one

top_view:                   # colours of the signal map (rviz markers, cloud rgb) and the PNG of save_signal_map
  pixels_per_m: 8.0         # double [px/m], (0, 100]
  rss_min_dbm: -100.0       # double [dBm], [-300, 100]. Colour scale: weakest
  rss_max_dbm: -30.0        # double [dBm], [-300, 100]. ... strongest (> rss_min_dbm)
  max_image_px: 4096        # int [px], [512, 16384]. Larger side of the PNG
  title: ""                 # string. Title of the PNG

radio_graph:                # the radio graph (~radio_graph; docs/connectivity.md); links at signal_map/connectivity_threshold_dbm
  measurement_window_s: 10.0  # double [s], [0, 3600]. RSS reports of a pair newer than this count for its edge
  measurement_std_db: 3.0   # double [dB], (0, 50]. Noise of one RSS report
  min_p_link: 1.0e-6        # double, [0, 1). Edges less probable than this are left out of paths

planning:                   # paths through the explored free space (the signal map's cells, signal_map/resolution_m apart)
  max_step_m: 0.6           # double [m], (0, 10]. Largest height difference between neighbouring cells a robot drives
  snap_distance_m: 2.0      # double [m], (0, 100]. A query position is snapped to the nearest cell within this

relay_advice:               # ~suggest_relay, ~relay_advice, and p_min of ~nearest_connected
  p_drop: 0.98              # double, (0, 1]. A relay is dropped only where its own connection is at least this
  p_min: 0.8                # double, (0, 1]. A cell counts as connected at this probability
  p_keep: 0.995             # double, (0, 1]. Above this the robot's own connection is comfortable: keep exploring (>= p_drop)
  max_candidates: 40        # int, [1, 10000]. Candidate drop cells evaluated
  max_link_distance_m: 150.0  # double [m], (0, 10000]. Cells farther than this from a candidate are not counted as covered by it
  goal_radius_m: 10.0       # double [m], (0, 1000]. With goals: the cells within this of a goal are what should stay connected
  publish_period_s: 5.0     # double [s], [0.5, 3600]. ~relay_advice: each robot's advice is published this often (worker thread)
  min_static_spacing_m: 10.0  # double [m], [0, 1000]. No drop cell within this of a base or relay (it would connect little new)
  ahead_share: 0.75         # double, (0, 1]. With goals: drop now while still well connected when this share of the goal cells is not connected
  pace_share: 0.5           # double, [0, 10]. With a budget: an early drop waits pace_share x (time left / relays left) after the last
  retreat_p_lost: 0.5       # double, [0, 1]. The retreat: lost when a relay where the robot last measured would connect with p below this (0: off)
  route_place_radius_m: 1.0  # double [m], (0, 100]. The retreat's memory: reports within this of a place of the robot's route measure that place
  route_max_places: 2000    # int, [1, 1e5]. The retreat's memory: places kept per robot (the oldest forgotten first)
  measured_places: true     # bool. The cells of the places a robot measured take p from its measurements there, not the prediction

robots: []                  # list. One entry per robot (config/robots.example.yaml: a whole team):
#  - id: husky1                       # string, required, unique
#    radio_id: husky1                 # string, default: id. The id its RSS reports use
#    tx_power_dbm: 20.0               # double [dBm], [-30, 40], default 20
#    pose_source: tf                  # tf | pose | odometry, default tf
#    frame: husky1/base_link          # string, default <id>/base_link. tf: robot frame (map -> frame);
#                                     #   pose/odometry: the frame the pose describes
#    pose_topic: husky1/pose          # relative name, default <id>/pose (pose) or <id>/odom (odometry).
#                                     #   pose: geometry_msgs/PoseStamped, odometry: nav_msgs/Odometry (map frame)
#    antenna_offset_m: [0.0, 0.0, 0.2]  # [x, y, z] [m] in `frame`, default 0
#    cloud_topics: [husky1/points]    # relative names, default [<id>/points]. sensor_msgs/PointCloud2 topics
#                                     #   (any frame with a transform)
#    keyed_scan_topic: husky1/keyed_scans  # relative name, default "" (none). propeml/KeyedScan: a SLAM's keyframe
#                                     #   scans with their poses (no tf; late bursts integrated)
#    pose_graph_topic: husky1/pose_graph   # relative name, default "" (none). propeml/PoseGraphUpdate: corrected
#                                     #   keyframe poses; the map moves their scans

static_radios: []           # list. Radios known from the start (more come on relays):
#  - id: base                         # string, required, unique among all radios
#    kind: base                       # base | relay, default base
#    position_m: [0.0, 0.0, 1.5]      # [x, y, z] [m] in map_frame, required
#    tx_power_dbm: 20.0               # double [dBm], [-30, 40], default 20

diagnostics:                # health on /diagnostics (rqt_robot_monitor): WARN from *_warn_*, ERROR from *_error_*
  lag_warn_s: 2.0           # double [s], (0, 1e6]. Integration lag of the last scan: WARN from here
  lag_error_s: 10.0         # double [s], (0, 1e6]. ... ERROR from here (> lag_warn_s)
  drop_warn_fraction: 0.05  # double, (0, 1]. Scans dropped / received since the last diagnostics update: WARN
  drop_error_fraction: 0.5  # double, (0, 1]. ... ERROR (> drop_warn_fraction)
  learning_warn_periods: 3.0     # double, (0, 1e6]. No learning update for this many update periods while
                                 #   samples wait: WARN
  learning_error_periods: 10.0   # double, (0, 1e6]. ... ERROR (> learning_warn_periods)
  signal_map_warn_periods: 5.0   # double, (0, 1e6]. Signal map older than this many refresh periods: WARN
  signal_map_error_periods: 20.0 # double, (0, 1e6]. ... ERROR (> signal_map_warn_periods)

on_shutdown:                # written when the node stops ("" = not written)
  models_directory: ""      # string. The learned models (as save_models does)
  top_view_png: ""          # string. The last signal map as a PNG top view (as save_signal_map does)
  signal_map_csv: ""        # string. ... as CSV
