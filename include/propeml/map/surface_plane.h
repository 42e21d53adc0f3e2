#pragma once
/// @file propeml/map/surface_plane.h
/// The surface plane of a voxel and the running sums of its LiDAR hits it
/// is fitted to (part of occupancy_map.h; docs/propem.md "Surfaces").

#include <Eigen/Core>
#include <cstdint>
#include <optional>

namespace propeml {

/// A plane fitted to the LiDAR hits of one voxel: the surface inside it.
/// s(p) = normal . (p - voxel centre) - offset_m is the signed distance of p
/// from the plane. When `oriented`, the normal points to the side the hits
/// were seen from (air, s > 0) and s < 0 is solid; otherwise (seen from both
/// sides: a thin panel) only the plane itself is solid.
struct SurfacePlane {
  Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();
  float offset_m = 0.0f;
  bool oriented = false;
};

/// Running sums of the hits of one voxel (positions relative to its centre).
struct HitStats {
  std::uint32_t n = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sum_outer = Eigen::Matrix3d::Zero();
  Eigen::Vector3d sum_view = Eigen::Vector3d::Zero();  ///< unit vectors hit -> sensor
  Eigen::Matrix3d sum_view_outer = Eigen::Matrix3d::Zero();
  std::uint64_t last_scan = 0;  ///< the map's scan counter when last hit (bookkeeping)
  void add(const Eigen::Vector3d& rel, const Eigen::Vector3d& to_sensor_unit);
  /// The plane of the hits: none if they are not a surface (fewer than 5
  /// hits, RMS thickness above `max_thickness_m`, or spread along a line so
  /// the plane is ambiguous).
  std::optional<SurfacePlane> fit(double max_thickness_m, double resolution_m) const;
  /// RMS distance of the hits from the plane normal . rel = offset (+inf without hits).
  double rmsDistance(const Eigen::Vector3d& normal, double offset) const;
};

}  // namespace propeml
