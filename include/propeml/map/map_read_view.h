#pragma once
/// @file propeml/map/map_read_view.h
/// A consistent read-only view of the map's voxel classes and surface
/// planes: voxel lookups, line-of-sight traversal and tallies, the known
/// bounds as the view sees them (part of occupancy_map.h, which documents
/// the locking; OccupancyMap::read() makes one).

#include <octomap/octomap_types.h>  // first: OcTreeKey.h needs its includes (vector, uint16_t)
#include <octomap/OcTreeKey.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <optional>
#include <shared_mutex>
#include <type_traits>
#include <unordered_map>

#include "propeml/map/class_grid.h"
#include "propeml/map/key_coder.h"
#include "propeml/map/plane_table.h"
#include "propeml/map/surface_plane.h"
#include "propeml/map/voxel_class.h"
#include "propeml/common/writer_preferring_mutex.h"

namespace propeml {

/// Voxel counts and segment lengths per class along a line of sight,
/// indexed by VoxelClass.
struct ClassTally {
  std::array<int, 4> count{};
  std::array<double, 4> length_m{};
  int of(VoxelClass c) const { return count[static_cast<std::size_t>(c)]; }
  double lengthOf(VoxelClass c) const { return length_m[static_cast<std::size_t>(c)]; }
};

/// A ClassTally built from a line's voxels in order ([t0, t1] each), one run
/// of a class at a time: the tally's arrays are touched only where the class
/// changes, so the work per voxel is one well-predicted compare (a switch per
/// voxel mispredicts at every wall; an array indexed per voxel chains each
/// step on a store-to-load round trip). MapReadView::tally and the link
/// field's walk share it.
class ClassTallyRuns {
 public:
  void add(VoxelClass c, double t0, double t1) {
    if (c != run_class_) {
      flush();
      run_class_ = c;
      run_count_ = 0;
      run_start_ = t0;
    }
    ++run_count_;
    run_end_ = t1;
  }
  /// The tally of every voxel added; call once, after the last add().
  ClassTally finish() {
    flush();
    return tally_;
  }

 private:
  void flush() {
    tally_.count[static_cast<std::size_t>(run_class_)] += run_count_;
    tally_.length_m[static_cast<std::size_t>(run_class_)] += run_end_ - run_start_;
  }
  ClassTally tally_;
  VoxelClass run_class_ = VoxelClass::kUnknown;
  int run_count_ = 0;
  double run_start_ = 0.0, run_end_ = 0.0;
};

class OccupancyMap;

/// A consistent, read-only view of the voxel classes. Holds the map's shared
/// lock while it lives: keep it for one query (or one batch), not forever.
/// Not to be shared between threads (each thread takes its own).
class MapReadView {
 public:
  double resolution() const { return coder_.resolution(); }

  /// Class of the voxel holding p; unknown outside the addressable map.
  VoxelClass classAt(const Eigen::Vector3d& p);
  VoxelClass classAt(const octomap::OcTreeKey& k) { return cursor_.get(k); }

  /// Traverses the voxels of the segment from -> to with a 3D DDA
  /// (Amanatides & Woo, the same arithmetic as OcTree::computeRayKeys, so the
  /// same voxels), both end voxels included. For each voxel calls
  /// `visit(key, cls, t_enter_m, t_exit_m)` where t is the distance from
  /// `from` along the segment, clipped to [0, length]; `visit` returns false
  /// to stop early. Returns false (and visits nothing) if an end is not
  /// finite or outside the addressable map.
  template <typename Visit>
  bool traverse(const Eigen::Vector3d& from, const Eigen::Vector3d& to, Visit&& visit) {
    return traverse(traversalStart(from), to, visit);
  }

  /// Where traversals from one point start: its key (none if not
  /// addressable) and its float coordinates. Several traversals from the
  /// same point (the sweep's four directions) compute it once.
  struct TraversalStart {
    std::optional<octomap::OcTreeKey> key;
    octomap::point3d origin;
  };
  TraversalStart traversalStart(const Eigen::Vector3d& from) const {
    return {coder_.keyOf(from), octomap::point3d(static_cast<float>(from.x()), static_cast<float>(from.y()),
                                                 static_cast<float>(from.z()))};
  }
  /// traverse(from, to, visit) with start = traversalStart(from): the same voxels, the same t.
  template <typename Visit>
  bool traverse(const TraversalStart& start, const Eigen::Vector3d& to, Visit&& visit);

  /// Per-class voxel counts and lengths [m] of the segment from -> to (the
  /// voxels of traverse()); all zero if an end is not addressable. With
  /// surface planes (MapParams::surface_planes), an occupied or
  /// maybe-occupied voxel whose part of the segment stays on the air side of
  /// its surface counts as free (the radio sees past the surface beside it).
  /// Unknown voxels lying wholly within `end_clearance_m` of either end count
  /// as free: an antenna is in air (a robot's own voxel is often in its
  /// LiDAR's blind cone).
  ClassTally tally(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double end_clearance_m = 0.0);

  /// The surface plane of voxel k, or nullptr (no plane: an occupied voxel is
  /// solid throughout).
  const SurfacePlane* surfaceOf(const octomap::OcTreeKey& k) const {
    return planes_ ? planes_->find(keyId(k)) : nullptr;
  }

  /// The part [t0, t1] of the segment from + t dir (dir a unit vector) that
  /// lies in voxel k, known to be occupied: the first t at which it is inside
  /// the obstacle, or +infinity if it stays in air (only with a plane). No
  /// plane: t0.
  double obstacleEntry(const octomap::OcTreeKey& k, const Eigen::Vector3d& from, const Eigen::Vector3d& dir,
                       double t0, double t1) const;
  /// The reverse, for a segment starting inside an obstacle: the first t of
  /// [t0, t1] in air in voxel k (occupied), or +infinity (no plane: solid).
  double airEntry(const octomap::OcTreeKey& k, const Eigen::Vector3d& from, const Eigen::Vector3d& dir, double t0,
                  double t1) const;
  /// True if p is inside an obstacle: its voxel is occupied and p is not on
  /// the air side of the voxel's surface.
  bool insideObstacle(const Eigen::Vector3d& p);

  /// Key arithmetic of this map (addressable range, key of a point, centre).
  const KeyCoder& keys() const { return coder_; }

  /// A view of the same map state for another thread of one batch
  /// (LinkFeatureExtractor::computeBatch): its own lookup cursor, no lock of
  /// its own. It borrows this view's shared lock, so it is valid only while
  /// this view lives; destroy it first. Each thread uses its own.
  MapReadView share() const { return MapReadView(*grid_, coder_, planes_, version_); }

  /// The map's version as this view sees it (OccupancyMap::version): equal
  /// for two views only if they saw the same classes and surface planes of
  /// the same map.
  std::uint64_t version() const { return version_; }

  /// Number of known (observed) voxels, as this view sees the map.
  std::size_t numKnownVoxels() const { return grid_->numKnown(); }
  /// Key bounds (inclusive) of the known voxels as this view sees the map;
  /// none if no voxel is known.
  std::optional<KeyBox> knownKeyBounds() const {
    if (grid_->numKnown() == 0) return std::nullopt;
    return KeyBox{grid_->minKey(), grid_->maxKey()};
  }
  /// Axis-aligned box covering every known voxel (their outer faces) as
  /// this view sees the map; an empty box if none.
  Eigen::AlignedBox3d knownBounds() const {
    Eigen::AlignedBox3d box;  // empty
    const std::optional<KeyBox> keys = knownKeyBounds();
    if (!keys) return box;
    const Eigen::Vector3d h = Eigen::Vector3d::Constant(0.5 * coder_.resolution());
    box.extend(coder_.centre(keys->lo) - h);
    box.extend(coder_.centre(keys->hi) + h);
    return box;
  }

 private:
  friend class OccupancyMap;
  using PlaneMap = PlaneTable;
  MapReadView(WriterPreferringMutex& m, const ClassGrid& g, const KeyCoder& coder, const PlaneMap* planes,
              const std::uint64_t& version)
      : lock_(m), cursor_(g), grid_(&g), coder_(coder), planes_(planes), version_(version) {}
  /// share(): no lock (the parent view's is held).
  MapReadView(const ClassGrid& g, const KeyCoder& coder, const PlaneMap* planes, std::uint64_t version)
      : cursor_(g), grid_(&g), coder_(coder), planes_(planes), version_(version) {}
  /// tally() with (kPlanes) or without the surface planes.
  template <bool kPlanes>
  ClassTally tallyImpl(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double end_clearance_m);
  /// Signed distance of from + t dir from the plane of voxel k.
  double signedDistance(const octomap::OcTreeKey& k, const SurfacePlane& s, const Eigen::Vector3d& from,
                        const Eigen::Vector3d& dir, double t) const;

  std::shared_lock<WriterPreferringMutex> lock_;  ///< empty for a share()d view
  ClassGrid::Cursor cursor_;
  const ClassGrid* grid_;
  KeyCoder coder_;
  const PlaneMap* planes_;  ///< nullptr: surface planes are off
  std::uint64_t version_;   ///< read under the lock (lock_ is initialised first)
};

// ---------------------------------------------------------------------------
// MapReadView::traverse (template)

template <typename Visit>
bool MapReadView::traverse(const TraversalStart& start, const Eigen::Vector3d& to, Visit&& visit) {
  if (!start.key) return false;
  const std::optional<octomap::OcTreeKey> to_key = coder_.keyOf(to);
  if (!to_key) return false;
  const octomap::OcTreeKey &key_from = *start.key, &key_to = *to_key;
  // Same float/double arithmetic as OcTreeBaseImpl::computeRayKeys.
  const octomap::point3d& o = start.origin;
  const octomap::point3d e(static_cast<float>(to.x()), static_cast<float>(to.y()),
                           static_cast<float>(to.z()));
  octomap::point3d dir = e - o;
  const float length = static_cast<float>(dir.norm());
  if (key_from == key_to) {
    visit(key_from, cursor_.get(key_from), 0.0, static_cast<double>(length));
    return true;
  }
  dir /= length;

  int step[3];
  double t_max[3];
  double t_delta[3];
  octomap::OcTreeKey key = key_from;
  for (int i = 0; i < 3; ++i) {
    if (dir(i) > 0.0f) {
      step[i] = 1;
    } else if (dir(i) < 0.0f) {
      step[i] = -1;
    } else {
      step[i] = 0;
    }
    if (step[i] != 0) {
      double border = (double(int(key[i]) - kKeyCentre) + 0.5) * resolution();
      border += static_cast<float>(step[i] * resolution() * 0.5);
      t_max[i] = (border - o(i)) / dir(i);
      t_delta[i] = resolution() / std::fabs(dir(i));
    } else {
      t_max[i] = std::numeric_limits<double>::max();
      t_delta[i] = std::numeric_limits<double>::max();
    }
  }
  const double len = length;
  auto clip = [len](double t) { return t < 0.0 ? 0.0 : (t > len ? len : t); };
  // Hot loop: t_max in scalars (registers) and a local copy of the block
  // cursor, so no step waits on a store to memory.
  ClassGrid::Cursor cursor = cursor_;
  double tx = t_max[0], ty = t_max[1], tz = t_max[2];
  const int sx = step[0], sy = step[1], sz = step[2];

  double t_enter = 0.0;
  double t_exit = std::min(std::min(tx, ty), tz);
  if (!visit(key, cursor.get(key), 0.0, clip(t_exit))) {
    cursor_ = cursor;
    return true;
  }
  // A segment crosses at most |dk0| + |dk1| + |dk2| voxel borders; the bound
  // only guards against a numerical surprise, it is never the normal exit.
  long budget = 4;
  for (int i = 0; i < 3; ++i) budget += std::labs(long(key_to[i]) - long(key_from[i])) + 1;
  VoxelClass c = VoxelClass::kUnknown;
  // One step across the border of axis A (t_a: that border's distance, s: the step's sign).
  auto cross = [&](auto axis, double& t_a, int s) {
    constexpr int kA = decltype(axis)::value;
    t_enter = t_a;
    key[kA] = static_cast<octomap::key_type>(key[kA] + s);
    t_a += t_delta[kA];
    c = cursor.template stepped<kA>(key, s);
  };
  using X = std::integral_constant<int, 0>;
  using Y = std::integral_constant<int, 1>;
  using Z = std::integral_constant<int, 2>;
  while (budget-- > 0) {
    // Same tie-breaking as computeRayKeys: x only if strictly smallest, then y, else z.
    if (tx < ty) {
      if (tx < tz) {
        cross(X{}, tx, sx);
      } else {
        cross(Z{}, tz, sz);
      }
    } else if (ty < tz) {
      cross(Y{}, ty, sy);
    } else {
      cross(Z{}, tz, sz);
    }
    if (key == key_to) break;
    t_exit = std::min(std::min(tx, ty), tz);
    if (t_exit > len) break;  // rounding missed key_to: finish there as OctoMap does
    if (!visit(key, c, clip(t_enter), clip(t_exit))) {
      cursor_ = cursor;
      return true;
    }
  }
  visit(key_to, key == key_to ? c : cursor.get(key_to), clip(t_enter), len);
  cursor_ = cursor;
  return true;
}

}  // namespace propeml
