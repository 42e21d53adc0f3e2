#include "propeml/map/surface_plane.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <limits>

namespace propeml {

// ---------------------------------------------------------------------------
// Surface planes

void HitStats::add(const Eigen::Vector3d& rel, const Eigen::Vector3d& to_sensor_unit) {
  ++n;
  sum += rel;
  sum_outer.noalias() += rel * rel.transpose();
  sum_view += to_sensor_unit;
  sum_view_outer.noalias() += to_sensor_unit * to_sensor_unit.transpose();
}

std::optional<SurfacePlane> HitStats::fit(double max_thickness_m, double resolution_m) const {
  if (n < 5) return std::nullopt;
  const double inv = 1.0 / double(n);
  const Eigen::Vector3d mean = sum * inv;
  const Eigen::Matrix3d cov = sum_outer * inv - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(cov);
  const Eigen::Vector3d lambda = es.eigenvalues().cwiseMax(0.0);  // ascending
  const double thickness = std::sqrt(lambda[0]);
  const double spread = std::sqrt(lambda[1]);
  // Not a surface: too thick (a corner, rubble), or the hits lie along a line
  // (one LiDAR ring through the voxel: the plane's tilt is undetermined).
  if (thickness > max_thickness_m || spread < 0.05 * resolution_m || thickness > 0.5 * spread) return std::nullopt;
  Eigen::Vector3d normal = es.eigenvectors().col(0).normalized();
  if (!normal.allFinite()) return std::nullopt;
  // Orientation: towards the side the hits were seen from. Consistent when
  // the mean of n . v (v: unit vector hit -> sensor) is most of its RMS: the
  // hits were seen from one side. A panel seen from both sides is unoriented.
  const double mean_dot = normal.dot(sum_view) * inv;
  const double rms_dot = std::sqrt(std::max(normal.dot(sum_view_outer * normal) * inv, 0.0));
  if (mean_dot < 0.0) normal = -normal;
  SurfacePlane out;
  out.normal = normal.cast<float>();
  out.offset_m = static_cast<float>(normal.dot(mean));
  out.oriented = rms_dot > 0.0 && std::abs(mean_dot) >= 0.5 * rms_dot;
  return out;
}

double HitStats::rmsDistance(const Eigen::Vector3d& normal, double offset) const {
  if (n == 0) return std::numeric_limits<double>::infinity();
  const double ms = (normal.dot(sum_outer * normal) - 2.0 * offset * normal.dot(sum)) / double(n) + offset * offset;
  return std::sqrt(std::max(ms, 0.0));
}

}  // namespace propeml
