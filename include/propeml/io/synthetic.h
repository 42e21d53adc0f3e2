#pragma once
/// @file propeml/io/synthetic.h
/// Synthetic environments for the tools, tests and benchmarks: free space as
/// a union of axis-aligned boxes (everything else is rock), a ray-casting
/// LiDAR model, and the straight + L-shaped tunnel of `propeml_features`.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

namespace propeml {

/// Free space = union of axis-aligned boxes; the rest is solid.
class BoxWorld {
 public:
  explicit BoxWorld(std::vector<Eigen::AlignedBox3d> free_boxes);

  /// Distance from `origin` (in free space) along unit `dir` to the first
  /// solid surface, or +inf if there is none within `max_range_m` (or if the
  /// origin is not in free space).
  double castRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_range_m) const;

 private:
  std::vector<Eigen::AlignedBox3d> boxes_;
};

/// A spinning multi-beam LiDAR (Velodyne-like).
struct LidarModel {
  int beams = 16;              ///< vertical channels
  int azimuth_steps = 1024;    ///< columns per revolution
  double min_elevation_deg = -15.0;
  double max_elevation_deg = 15.0;
  double max_range_m = 100.0;  ///< no return beyond this (the ray is omitted)
  double range_noise_m = 0.0;  ///< standard deviation of Gaussian range noise
};

/// Returns of one revolution at `origin` (map frame). Rays without a return
/// within max_range_m are omitted, as a real driver does. Deterministic for
/// a given seed.
std::vector<Eigen::Vector3f> simulateScan(const BoxWorld& world, const Eigen::Vector3d& origin,
                                          const LidarModel& lidar, std::uint64_t seed);

/// The generated tunnel of `propeml_features`: a straight drift 4 m wide and
/// 3 m high along +x (x in [-2, 60]) and, at its far end, a branch of the
/// same section along +y (x in [56, 60], y up to 40): an L.
BoxWorld straightAndLTunnel();

/// Scan origins of a robot driving the L tunnel's centre line at 1 m height,
/// one scan every `spacing_m` metres: (0,0,1) -> (58,0,1) -> (58,38,1).
std::vector<Eigen::Vector3d> straightAndLTunnelRoute(double spacing_m);

/// A box tunnel of width x height along +x (x in [0, length]), floor at z = 0,
/// centred on y = 0: the benchmark's "4 m x 3 m tunnel".
BoxWorld straightTunnel(double length_m, double width_m, double height_m);

}  // namespace propeml
