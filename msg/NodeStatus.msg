# Counters of the node (published on ~status at 1 Hz).
Header header
uint64 scans_received
uint64 scans_integrated
uint64 scans_dropped_no_transform   # no transform / pose within the timeout
uint64 scans_dropped_queue_full     # integration could not keep up
uint64 scans_dropped_bad            # malformed cloud (missing x/y/z, bad sizes)
uint64 scans_dropped_bad_stamp      # cloud with a zero stamp or one more than 2 s ahead of ROS time
uint64 points_integrated
float64 integration_lag_s           # (ROS time of integration) - (stamp) of the last scan integrated
float64 integration_lag_max_s
uint64 rss_received
uint64 samples_measured
uint64 samples_augmented
uint64 rss_dropped_unknown_radio
uint64 rss_dropped_unknown_position
uint64 rss_dropped_degenerate       # rss_dbm not finite or outside [-200, 50] dBm, tx = rx, or no features for the link
uint64 rss_dropped_bad_stamp        # report stamped more than 2 s ahead of ROS time
uint64 updates
uint64 signal_map_refreshes
uint32 signal_map_cells             # cells of the last signal map
uint32 signal_map_radios            # static radios of the last signal map
float64 signal_map_compute_s        # wall time of the last signal-map refresh
uint64 signal_map_links             # (cell, radio) links of the last signal map
uint64 signal_map_links_reused      # ... whose features it took over from the refresh before (no changed map block
                                    # within what they read)
uint64 signal_map_predictions_reused  # ... whose prediction too (the same model revision, radio power, threshold)
uint64 signal_map_means_reused      # ... else (predicted anew) whose mean (the same meanRevision: e.g. only the std
                                    # was calibrated since)
uint64 signal_map_novelties_reused  # ... else whose novelty term (the same novelty references)
uint64 signal_map_novelties_updated # ... else whose novelty search was brought up to date with the references taken
                                    # since (the nearest one then still held)
uint32 signal_map_blocks_changed    # map blocks (16^3 voxels) whose classes or planes changed since the refresh before
uint32 signal_map_sub_blocks_changed  # ... of their 4^3-voxel sub-blocks, those that changed (a link is computed again
                                    # only where one is within what its features read)
uint64 map_known_voxels
uint32 robots_with_pose             # robots whose pose (tf or topic) has been received at least once
uint32 radios_known                 # radios (robots, bases, relays) the node knows
uint64 relays_refused               # relay announcements refused (bad kind, id, position, power or frame; a stamp
                                    # more than 2 s ahead of ROS time or older than the radio's last announcement)
uint64 relays_moved                 # announcements that moved an announced radio by more than 1 cm (accepted)
uint64 poses_refused                # robot poses (pose / odometry topics) refused: non-finite, non-unit quaternion,
                                    # another frame, zero stamp or one more than 2 s ahead of ROS time
uint64 poses_out_of_order           # robot poses not newer than the robot's last one (ignored)
uint64 transforms_refused           # /tf, /tf_static transforms kept out of the tf buffer: non-finite, non-unit
                                    # quaternion, more than 2 s ahead of ROS time, or refused by tf2 (empty or
                                    # self frame, older than the buffer, a repeated stamp)
uint32 time_jumps                   # times ROS time went backwards (a looped bag, a restarted simulator)
uint64 keyed_scans_received         # propeml/KeyedScan messages (robots[i].keyed_scan_topic)
uint64 keyed_scans_integrated       # ... integrated at their keyframe pose (no tf lookup)
uint64 keyed_scans_refused          # ... refused: another robot's id or frame, bad pose, malformed cloud, key repeated
uint64 keyed_scans_dropped_queue_full  # ... dropped: keyed_queue_size waiting (integration far behind a burst)
uint64 pose_updates_received        # propeml/PoseGraphUpdate messages (robots[i].pose_graph_topic)
uint64 pose_updates_applied         # ... applied (their keyframes' scans moved, the map blocks they touch rebuilt)
uint64 pose_updates_refused         # ... refused, nothing changed: another robot or frame, bad pose, unknown key
uint64 keyframes_moved              # keyframes moved by the updates applied
uint64 keyframes_frozen             # keyframes an update could not move: evicted past scan_store/max_memory_mb, or
                                    # touching the blocks of an evicted scan
uint64 stored_scans                 # scans the scan store keeps (keyed and the clouds without a keyframe; 0: no store)
uint64 stored_scans_evicted         # scans evicted past scan_store/max_memory_mb (oldest first)
float64 stored_scans_mb             # memory of the stored scans [MB] (<= scan_store/max_memory_mb)
uint64 sample_refreshes             # times the stored samples followed the corrections (at a learning update after one)
uint64 samples_replaced             # ... samples placed again: a radio of them follows keyframes a correction moved
uint64 samples_refeaturised         # ... samples whose features were computed again (replaced, or their link may read
                                    # a rebuilt map block)
bool samples_refresh_pending        # a correction was applied since the last refresh (done at the next learning update)
