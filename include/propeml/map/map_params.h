#pragma once
/// @file propeml/map/map_params.h
/// Parameters of the occupancy map and the statistics of one scan insertion
/// (part of occupancy_map.h).

#include <cstddef>

namespace propeml {

/// Parameters of the occupancy map. Defaults are those of the node.
struct MapParams {
  /// Voxel edge length [m]; allowed [0.2, 1.5] (the paper used up to 1.5 m).
  /// 0.5 m resolves 2-3 m wide corridors and keeps integration fast.
  double resolution_m = 0.5;
  /// Occupancy probability of a voxel holding a scan end point, (0.5, 1).
  double prob_hit = 0.7;
  /// Occupancy probability of a voxel a ray passes through, (0, 0.5).
  double prob_miss = 0.4;
  /// Log-odds clamping bounds as probabilities: (0, 0.5) and (0.5, 1).
  double clamping_min = 0.12;
  double clamping_max = 0.97;
  /// Rays longer than this [m] clear free space up to max_range_m and mark
  /// nothing occupied (a "no return" or a far, unreliable return). (0, 1000].
  double max_range_m = 40.0;
  /// p <= free_threshold: free. One miss on a new voxel (p = 0.4) is free.
  double free_threshold = 0.45;
  /// p >= occupied_threshold: occupied. One hit on a new voxel (0.7) is occupied.
  double occupied_threshold = 0.65;
  /// Cast one ray per end voxel of a scan (the first point falling in it)
  /// instead of one per point. Every end voxel is still marked occupied; a
  /// few free voxels crossed only by the skipped rays miss this scan's
  /// update. A dense LiDAR (30k points, most of them in a few thousand wall
  /// voxels) integrates several times faster. Off: exactly insertPointCloud.
  bool one_ray_per_end_voxel = false;
  /// Keep a plane fitted to the LiDAR hits of every voxel (sub-voxel surface
  /// positions): a line of sight through an occupied voxel counts as blocked
  /// only if it meets the voxel's surface, so antennas near a floor, a wall
  /// or a ceiling (a relay 0.3 m above the floor in a 0.5 m voxel) are not
  /// blocked by the surface beside them. Voxels whose hits are not planar
  /// (corners, rubble, too few hits) stay solid. Off: every occupied voxel is
  /// solid (the paper's features). See docs/propem.md "Surfaces".
  bool surface_planes = true;
  /// Hits of a voxel whose RMS distance from their fitted plane exceeds this
  /// [m] are not a surface (the voxel stays solid). [0.005, 1]. The default
  /// covers 3 cm LiDAR range noise; a corner of two walls in a 0.5 m voxel
  /// spreads ~0.1 m.
  double surface_max_thickness_m = 0.06;
  /// Threads of one scan's integration, [1, 2]: with 2 the surface planes
  /// are fitted on a second thread while the rays are cast (the same map
  /// either way). 1 keeps the integration on the caller's thread.
  int integration_threads = 2;

  /// Throws ParamError naming the key (`map.<field>`) and the value.
  void validate() const;
};

/// What one scan insertion did.
struct ScanStats {
  std::size_t points_in = 0;              ///< points given
  std::size_t points_used = 0;            ///< finite, addressable points (ray-cast or merged)
  std::size_t rays_merged = 0;            ///< points not ray-cast: their end voxel had a ray (one_ray_per_end_voxel)
  std::size_t dropped_nonfinite = 0;      ///< NaN / Inf points, dropped
  std::size_t dropped_out_of_bounds = 0;  ///< outside the addressable map, dropped
  std::size_t beyond_max_range = 0;       ///< rays truncated at max_range_m (free only)
  std::size_t voxels_updated = 0;         ///< voxels updated (free + hit), each once per scan
};

}  // namespace propeml
