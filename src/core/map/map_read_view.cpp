#include "propeml/map/map_read_view.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace propeml {

// ---------------------------------------------------------------------------
// MapReadView

double MapReadView::signedDistance(const octomap::OcTreeKey& k, const SurfacePlane& s, const Eigen::Vector3d& from,
                                   const Eigen::Vector3d& dir, double t) const {
  return s.normal.cast<double>().dot(from + t * dir - coder_.centre(k)) - double(s.offset_m);
}

double MapReadView::obstacleEntry(const octomap::OcTreeKey& k, const Eigen::Vector3d& from,
                                  const Eigen::Vector3d& dir, double t0, double t1) const {
  const SurfacePlane* s = surfaceOf(k);
  if (!s) return t0;
  constexpr double kNone = std::numeric_limits<double>::infinity();
  const double s0 = signedDistance(k, *s, from, dir, t0);
  const double s1 = signedDistance(k, *s, from, dir, t1);
  auto crossing = [&] { return s0 == s1 ? t0 : t0 + (t1 - t0) * s0 / (s0 - s1); };
  if (s->oriented) {
    if (s0 < 0.0) return t0;
    return s1 < 0.0 ? crossing() : kNone;
  }
  return (s0 <= 0.0) != (s1 <= 0.0) || s0 == 0.0 ? crossing() : kNone;
}

double MapReadView::airEntry(const octomap::OcTreeKey& k, const Eigen::Vector3d& from, const Eigen::Vector3d& dir,
                             double t0, double t1) const {
  const SurfacePlane* s = surfaceOf(k);
  constexpr double kNone = std::numeric_limits<double>::infinity();
  if (!s) return kNone;
  if (!s->oriented) return t0;  // only the plane itself is solid
  const double s0 = signedDistance(k, *s, from, dir, t0);
  if (s0 >= 0.0) return t0;
  const double s1 = signedDistance(k, *s, from, dir, t1);
  return s1 > 0.0 ? t0 + (t1 - t0) * s0 / (s0 - s1) : kNone;
}

bool MapReadView::insideObstacle(const Eigen::Vector3d& p) {
  const std::optional<octomap::OcTreeKey> k = coder_.keyOf(p);
  if (!k || cursor_.get(*k) != VoxelClass::kOccupied) return false;
  const SurfacePlane* s = surfaceOf(*k);
  if (!s) return true;
  return s->oriented && signedDistance(*k, *s, p, Eigen::Vector3d::Zero(), 0.0) < 0.0;
}


VoxelClass MapReadView::classAt(const Eigen::Vector3d& p) {
  const std::optional<octomap::OcTreeKey> k = coder_.keyOf(p);
  return k ? cursor_.get(*k) : VoxelClass::kUnknown;
}

ClassTally MapReadView::tally(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double end_clearance_m) {
  return planes_ ? tallyImpl<true>(from, to, end_clearance_m) : tallyImpl<false>(from, to, end_clearance_m);
}

template <bool kPlanes>
ClassTally MapReadView::tallyImpl(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double end_clearance_m) {
  // Without planes (kPlanes false) the visit has no plane test at all.
  ClassTallyRuns runs;
  const double length = (to - from).norm();
  const Eigen::Vector3d dir = length > 0.0 ? Eigen::Vector3d((to - from) / length) : Eigen::Vector3d::UnitX();
  const double far_clear = length - end_clearance_m;
  traverse(from, to, [&](const octomap::OcTreeKey& k, VoxelClass c, double t0, double t1) {
    // A surface voxel the segment does not meet is air for this segment.
    if (kPlanes && (c == VoxelClass::kOccupied || c == VoxelClass::kMaybeOccupied) &&
        obstacleEntry(k, from, dir, t0, t1) == std::numeric_limits<double>::infinity()) {
      c = VoxelClass::kFree;
    } else if (c == VoxelClass::kUnknown && (t1 <= end_clearance_m || t0 >= far_clear)) {
      c = VoxelClass::kFree;  // beside an antenna: air
    }
    runs.add(c, t0, t1);
    return true;
  });
  return runs.finish();
}

}  // namespace propeml
