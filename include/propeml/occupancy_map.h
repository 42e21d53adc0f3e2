#pragma once
/// @file occupancy_map.h
/// The PropEM occupancy map: an octomap::OcTree fed with registered LiDAR
/// scans (log-odds Bayesian updates along each ray), plus a dense cache of the
/// four voxel classes that line-of-sight queries read.
///
/// Concurrency (the node integrates scans and answers link queries at once):
/// - `insertScan()` / `setVoxel()` / `clear()` are serialised by a writer
///   mutex. The expensive part (ray casting and the OcTree update) runs without
///   blocking readers: readers never touch the OcTree.
/// - The voxel-class cache is guarded by a reader/writer lock. A writer takes
///   it exclusively only to apply the voxels its scan changed (O(changed
///   voxels), well under a millisecond for a 16k-point scan); a `ReadView`
///   holds it shared for its whole lifetime, so one link query sees one
///   consistent map.
/// - Do not call a writer method from a thread that holds a ReadView: it
///   would wait for itself.

#include <octomap/OcTree.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <pthread.h>

#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "propeml/expected.h"

namespace propeml {

/// OctoMap's key of the voxel whose lower corner is the origin (16-bit keys).
constexpr int kKeyCentre = 32768;

/// Class of one voxel, by thresholding its occupancy probability p.
enum class VoxelClass : std::uint8_t {
  kUnknown = 0,        ///< never observed (no OcTree node)
  kFree = 1,           ///< p <= MapParams::free_threshold
  kMaybeOccupied = 2,  ///< free_threshold < p < occupied_threshold
  kOccupied = 3,       ///< p >= MapParams::occupied_threshold
};

/// "unknown", "free", "maybe_occupied", "occupied".
const char* toString(VoxelClass c);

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
  std::size_t voxels_updated = 0;         ///< OcTree voxels updated (free + hit)
};

/// Dense cache of voxel classes, in blocks of 16^3 voxels addressed by
/// OctoMap keys. Not thread-safe by itself: OccupancyMap guards it.
class ClassGrid {
 public:
  static constexpr int kBlockBits = 4;
  static constexpr int kBlockSize = 1 << kBlockBits;
  static constexpr int kBlockVoxels = kBlockSize * kBlockSize * kBlockSize;
  using Block = std::array<std::uint8_t, kBlockVoxels>;

  VoxelClass get(const octomap::OcTreeKey& k) const {
    const Block* b = findBlock(blockId(k));
    return b ? static_cast<VoxelClass>((*b)[localIndex(k)]) : VoxelClass::kUnknown;
  }
  void set(const octomap::OcTreeKey& k, VoxelClass c);
  void clear();

  /// Voxels whose class is not unknown.
  std::size_t numKnown() const { return num_known_; }
  /// Key bounds of the known voxels (valid when numKnown() > 0).
  const octomap::OcTreeKey& minKey() const { return min_key_; }
  const octomap::OcTreeKey& maxKey() const { return max_key_; }

  /// Sequential lookups along a ray mostly stay in one block: the cursor
  /// remembers the last block so most steps skip the hash lookup.
  class Cursor {
   public:
    explicit Cursor(const ClassGrid& g) : grid_(&g) {}
    VoxelClass get(const octomap::OcTreeKey& k) {
      const std::uint64_t id = blockId(k);
      if (id != id_) {
        id_ = id;
        block_ = grid_->findBlock(id);
      }
      index_ = static_cast<unsigned>(localIndex(k));
      return block_ ? static_cast<VoxelClass>((*block_)[index_]) : VoxelClass::kUnknown;
    }
    /// Class of k when the previous lookup was the key k - s e_D (a DDA step
    /// of s = +-1 along axis D): no hashing unless the step leaves the block.
    template <int D>
    VoxelClass stepped(const octomap::OcTreeKey& k, int s) {
      constexpr unsigned kShift = D * kBlockBits;
      constexpr unsigned kMask = kBlockSize - 1;
      const unsigned local = k[D] & kMask;
      index_ = (index_ & ~(kMask << kShift)) | (local << kShift);
      if (local == (s > 0 ? 0u : kMask)) {
        id_ = blockId(k);
        block_ = grid_->findBlock(id_);
      }
      return block_ ? static_cast<VoxelClass>((*block_)[index_]) : VoxelClass::kUnknown;
    }

   private:
    const ClassGrid* grid_;
    std::uint64_t id_ = ~std::uint64_t{0};
    const Block* block_ = nullptr;
    unsigned index_ = 0;
  };

 private:
  static std::uint64_t blockId(const octomap::OcTreeKey& k) {
    return (std::uint64_t{k[0]} >> kBlockBits) | ((std::uint64_t{k[1]} >> kBlockBits) << 16) |
           ((std::uint64_t{k[2]} >> kBlockBits) << 32);
  }
  static std::size_t localIndex(const octomap::OcTreeKey& k) {
    constexpr unsigned m = kBlockSize - 1;
    return (k[0] & m) | ((k[1] & m) << kBlockBits) | ((k[2] & m) << (2 * kBlockBits));
  }
  /// Open addressing, linear probing, power-of-two table (load <= 1/2): a
  /// lookup is a multiply, a shift and usually one compare.
  static constexpr std::uint64_t kEmptySlot = ~std::uint64_t{0};
  std::size_t slotOf(std::uint64_t id) const {
    return static_cast<std::size_t>((id * 0x9E3779B97F4A7C15ull) >> hash_shift_);
  }
  const Block* findBlock(std::uint64_t id) const {
    if (slot_ids_.empty()) return nullptr;
    const std::size_t mask = slot_ids_.size() - 1;
    for (std::size_t i = slotOf(id);; i = (i + 1) & mask) {
      if (slot_ids_[i] == id) return slot_blocks_[i];
      if (slot_ids_[i] == kEmptySlot) return nullptr;
    }
  }
  Block* insertBlock(std::uint64_t id);
  void rehash(std::size_t slots);

  std::vector<std::pair<std::uint64_t, std::unique_ptr<Block>>> storage_;
  std::vector<std::uint64_t> slot_ids_;
  std::vector<Block*> slot_blocks_;
  int hash_shift_ = 64;
  std::size_t num_known_ = 0;
  octomap::OcTreeKey min_key_{0, 0, 0};
  octomap::OcTreeKey max_key_{0, 0, 0};
};

/// OctoMap's key arithmetic for one resolution (same formulae as
/// OcTreeBaseImpl::coordToKey / keyToCoord).
class KeyCoder {
 public:
  explicit KeyCoder(double resolution) : resolution_(resolution), inv_resolution_(1.0 / resolution) {}
  double resolution() const { return resolution_; }
  /// p is addressable iff every coordinate c satisfies
  /// -32768 <= floor(c / resolution) < 32768 (OctoMap's 16-bit keys):
  /// +-16.4 km at 0.5 m. NaN / Inf are not addressable.
  bool addressable(const Eigen::Vector3d& p) const {
    for (int i = 0; i < 3; ++i) {
      // floor(s) in [-32768, 32768)  <=>  s in [-32768, 32768); false for NaN
      const double s = p[i] * inv_resolution_;
      if (!(s >= -kKeyCentre && s < kKeyCentre)) return false;
    }
    return true;
  }
  /// Key of the voxel holding p; false if p is not addressable.
  bool keyOf(const Eigen::Vector3d& p, octomap::OcTreeKey& key) const {
    if (!addressable(p)) return false;
    for (int i = 0; i < 3; ++i) {
      key[i] = static_cast<octomap::key_type>(static_cast<int>(std::floor(inv_resolution_ * p[i])) + kKeyCentre);
    }
    return true;
  }
  /// Centre of the voxel `key`.
  Eigen::Vector3d centre(const octomap::OcTreeKey& key) const {
    Eigen::Vector3d c;
    for (int i = 0; i < 3; ++i) c[i] = (double(int(key[i]) - kKeyCentre) + 0.5) * resolution_;
    return c;
  }

 private:
  double resolution_;
  double inv_resolution_;
};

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
  /// The plane of the hits: false if they are not a surface (fewer than 5
  /// hits, RMS thickness above `max_thickness_m`, or spread along a line so
  /// the plane is ambiguous).
  bool fit(double max_thickness_m, double resolution_m, SurfacePlane& out) const;
  /// RMS distance of the hits from the plane normal . rel = offset (+inf without hits).
  double rmsDistance(const Eigen::Vector3d& normal, double offset) const;
};

/// Voxel counts and segment lengths per class along a line of sight,
/// indexed by VoxelClass.
struct ClassTally {
  std::array<int, 4> count{};
  std::array<double, 4> length_m{};
  int of(VoxelClass c) const { return count[static_cast<std::size_t>(c)]; }
  double lengthOf(VoxelClass c) const { return length_m[static_cast<std::size_t>(c)]; }
};

class OccupancyMap;

/// A reader/writer lock that prefers writers (glibc's pthread rwlock with
/// PTHREAD_RWLOCK_PREFER_WRITER_NONRECURSIVE_NP): a waiting writer blocks new
/// readers, so a stream of overlapping queries (services, RSS callbacks, the
/// signal map) cannot starve scan integration, which std::shared_mutex on
/// glibc allows. Readers must not nest: a thread holding a view must not
/// take another lock of the same map (it could wait behind a writer that
/// waits for it). Meets the SharedMutex requirements (std::shared_lock).
class WriterPreferringMutex {
 public:
  WriterPreferringMutex();
  ~WriterPreferringMutex();
  WriterPreferringMutex(const WriterPreferringMutex&) = delete;
  WriterPreferringMutex& operator=(const WriterPreferringMutex&) = delete;
  void lock();
  void unlock();
  void lock_shared();
  void unlock_shared();
  /// Non-blocking: false if the lock is held exclusively, or held shared
  /// (try_lock); false if it is held exclusively or a writer waits for it
  /// (try_lock_shared: the writer preference).
  bool try_lock();
  bool try_lock_shared();

 private:
  pthread_rwlock_t rw_;
};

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
  bool traverse(const Eigen::Vector3d& from, const Eigen::Vector3d& to, Visit&& visit);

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
  const SurfacePlane* surfaceOf(const octomap::OcTreeKey& k) const;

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

  /// Number of known (observed) voxels, as this view sees the map.
  std::size_t numKnownVoxels() const { return grid_->numKnown(); }
  /// Key bounds (inclusive) of the known voxels as this view sees the map;
  /// false (lo and hi untouched) if no voxel is known.
  bool knownKeyBounds(octomap::OcTreeKey& lo, octomap::OcTreeKey& hi) const {
    if (grid_->numKnown() == 0) return false;
    lo = grid_->minKey();
    hi = grid_->maxKey();
    return true;
  }
  /// Axis-aligned box covering every known voxel (their outer faces) as
  /// this view sees the map; an empty box if none.
  Eigen::AlignedBox3d knownBounds() const {
    Eigen::AlignedBox3d box;  // empty
    octomap::OcTreeKey lo(0, 0, 0), hi(0, 0, 0);
    if (!knownKeyBounds(lo, hi)) return box;
    const Eigen::Vector3d h = Eigen::Vector3d::Constant(0.5 * coder_.resolution());
    box.extend(coder_.centre(lo) - h);
    box.extend(coder_.centre(hi) + h);
    return box;
  }

 private:
  friend class OccupancyMap;
  using PlaneMap = std::unordered_map<std::uint64_t, SurfacePlane>;
  MapReadView(WriterPreferringMutex& m, const ClassGrid& g, const KeyCoder& coder, const PlaneMap* planes)
      : lock_(m), cursor_(g), grid_(&g), coder_(coder), planes_(planes) {}
  /// Signed distance of from + t dir from the plane of voxel k.
  double signedDistance(const octomap::OcTreeKey& k, const SurfacePlane& s, const Eigen::Vector3d& from,
                        const Eigen::Vector3d& dir, double t) const;

  std::shared_lock<WriterPreferringMutex> lock_;
  ClassGrid::Cursor cursor_;
  const ClassGrid* grid_;
  KeyCoder coder_;
  const PlaneMap* planes_;  ///< nullptr: surface planes are off
};

/// 64-bit id of an OctoMap key (hash-map key of per-voxel data).
inline std::uint64_t keyId(const octomap::OcTreeKey& k) {
  return std::uint64_t{k[0]} | (std::uint64_t{k[1]} << 16) | (std::uint64_t{k[2]} << 32);
}

/// The occupancy map. See the file comment for the thread-safety contract.
class OccupancyMap {
 public:
  /// Throws ParamError if `params` is invalid.
  explicit OccupancyMap(const MapParams& params = MapParams());
  ~OccupancyMap();
  OccupancyMap(const OccupancyMap&) = delete;
  OccupancyMap& operator=(const OccupancyMap&) = delete;

  const MapParams& params() const { return params_; }
  double resolution() const { return params_.resolution_m; }

  /// Integrates one registered scan: every point is a LiDAR return in the map
  /// frame, seen from `sensor_origin` (map frame). Each ray updates the voxels
  /// it crosses as misses and its end voxel as a hit (a voxel both crossed
  /// and hit in one scan counts as a hit); a ray longer than max_range_m
  /// updates free space up to max_range_m and marks nothing occupied.
  /// NaN/Inf points and points outside the addressable map are dropped and
  /// counted; an empty scan is fine (nothing changes). Fails (and changes
  /// nothing) only if the origin is not finite or not addressable.
  Expected<ScanStats> insertScan(const Eigen::Vector3d& sensor_origin,
                                 const std::vector<Eigen::Vector3f>& points);

  /// Sets the voxel holding p to a class (a representative log-odds value:
  /// free -> clamping_min, occupied -> clamping_max, maybe -> between the
  /// thresholds). For fixtures and prior maps. Returns false (and changes
  /// nothing) if p is not finite or not addressable, or if c is unknown (an
  /// observed voxel cannot be forgotten; use clear()).
  bool setVoxel(const Eigen::Vector3d& p, VoxelClass c);

  /// Removes everything.
  void clear();

  /// A read view (shared lock) for queries.
  MapReadView read() const {
    return MapReadView(grid_mutex_, grid_, coder_, params_.surface_planes ? &planes_ : nullptr);
  }

  /// Key arithmetic of this map.
  const KeyCoder& keys() const { return coder_; }

  /// Class of the voxel holding p (takes a read view for this one lookup).
  VoxelClass classAt(const Eigen::Vector3d& p) const { return read().classAt(p); }

  /// Number of known (observed) voxels.
  std::size_t numKnownVoxels() const;
  /// Number of voxels with a surface plane (0 when surface_planes is off).
  std::size_t numSurfacePlanes() const;
  /// The hit sums of voxel k (empty if none), for diagnostics and tests.
  HitStats hitStatsOf(const octomap::OcTreeKey& k) const;
  /// Axis-aligned box covering every known voxel; empty box if none. Takes
  /// a read view for this one call (a thread already holding a view asks
  /// the view: MapReadView::knownBounds()).
  Eigen::AlignedBox3d knownBounds() const { return read().knownBounds(); }

  /// Writes the OcTree as an OctoMap binary file (.bt, for octovis).
  bool writeBinary(const std::string& path) const;

  /// Class of a log-odds value under this map's thresholds.
  VoxelClass classify(float log_odds) const {
    if (log_odds >= occupied_log_odds_) return VoxelClass::kOccupied;
    if (log_odds <= free_log_odds_) return VoxelClass::kFree;
    return VoxelClass::kMaybeOccupied;
  }

  /// The underlying tree, for callers that need OctoMap itself (benchmarks,
  /// export). Only safe while no other thread writes to this map.
  const octomap::OcTree& tree() const { return *tree_; }

 private:
  struct Update {
    octomap::OcTreeKey key;
    VoxelClass cls;
  };
  /// A neighbour's plane that the hits h of voxel k lie on (writers only).
  bool extendNeighbourPlane(const octomap::OcTreeKey& k, const HitStats& h, SurfacePlane& out) const;

  MapParams params_;
  KeyCoder coder_;
  float free_log_odds_;
  float occupied_log_odds_;

  mutable std::mutex write_mutex_;  // serialises writers; guards tree_
  std::unique_ptr<octomap::OcTree> tree_;
  octomap::KeySet free_keys_, hit_keys_, end_keys_;  // reused between scans
  std::vector<Update> updates_;
  octomap::Pointcloud cloud_;
  std::unordered_map<std::uint64_t, HitStats> hit_stats_;  // guarded by write_mutex_
  std::uint64_t scan_count_ = 0;
  /// Voxels hit by this scan: id, key and their sums (unordered_map
  /// elements stay put while the map grows, so the pointers stay valid).
  struct Touched {
    std::uint64_t id;
    octomap::OcTreeKey key;
    const HitStats* hits;
  };
  std::vector<Touched> touched_;
  std::vector<std::pair<std::uint64_t, SurfacePlane>> plane_updates_;
  std::vector<std::uint64_t> plane_removals_;
  std::unordered_map<std::uint64_t, SurfacePlane> fresh_planes_;  // this scan's own fits

  mutable WriterPreferringMutex grid_mutex_;  // guards grid_ and planes_
  ClassGrid grid_;
  MapReadView::PlaneMap planes_;
};

// ---------------------------------------------------------------------------
// MapReadView::traverse (template)

template <typename Visit>
bool MapReadView::traverse(const Eigen::Vector3d& from, const Eigen::Vector3d& to, Visit&& visit) {
  octomap::OcTreeKey key_from, key_to;
  if (!coder_.keyOf(from, key_from) || !coder_.keyOf(to, key_to)) return false;
  // Same float/double arithmetic as OcTreeBaseImpl::computeRayKeys.
  const octomap::point3d o(static_cast<float>(from.x()), static_cast<float>(from.y()),
                           static_cast<float>(from.z()));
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
  while (budget-- > 0) {
    // Same tie-breaking as computeRayKeys: x only if strictly smallest, then y, else z.
    if (tx < ty) {
      if (tx < tz) {
        t_enter = tx;
        key[0] = static_cast<octomap::key_type>(key[0] + sx);
        tx += t_delta[0];
        c = cursor.template stepped<0>(key, sx);
      } else {
        t_enter = tz;
        key[2] = static_cast<octomap::key_type>(key[2] + sz);
        tz += t_delta[2];
        c = cursor.template stepped<2>(key, sz);
      }
    } else if (ty < tz) {
      t_enter = ty;
      key[1] = static_cast<octomap::key_type>(key[1] + sy);
      ty += t_delta[1];
      c = cursor.template stepped<1>(key, sy);
    } else {
      t_enter = tz;
      key[2] = static_cast<octomap::key_type>(key[2] + sz);
      tz += t_delta[2];
      c = cursor.template stepped<2>(key, sz);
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
