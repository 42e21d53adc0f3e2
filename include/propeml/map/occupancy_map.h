#pragma once
/// @file propeml/map/occupancy_map.h
/// The PropEM occupancy map: OctoMap's occupancy model fed with registered
/// LiDAR scans (log-odds Bayesian updates along each ray, the same rays,
/// updates and clamping as octomap::OcTree::insertPointCloud, voxel for
/// voxel), kept in dense blocks (block_grid.h) instead of an OcTree, plus
/// a dense cache of the four voxel classes that line-of-sight queries read.
/// toOcTree() / writeBinary() give the OcTree for OctoMap's tools.
///
/// Concurrency (the node integrates scans and answers link queries at once):
/// - `insertScan()` / `setVoxel()` / `clear()` are serialised by a writer
///   mutex. The expensive part (ray casting and the OcTree update) runs without
///   blocking readers: readers never touch the log-odds.
/// - The voxel-class cache is guarded by a reader/writer lock. A writer takes
///   it exclusively only to apply the voxels its scan changed (O(changed
///   voxels), well under a millisecond for a 16k-point scan); a `MapReadView`
///   holds it shared for its whole lifetime, so one link query sees one
///   consistent map.
/// - Do not call a writer method from a thread that holds a MapReadView: it
///   would wait for itself. A thread holds one view of a map at a time (views
///   must not nest): what it needs of the map while it holds one (classes,
///   surfaces, the known bounds and counts) it asks that view.
///
/// The map's types, one header each (this header includes them all):
/// voxel_class.h (VoxelClass, kKeyCentre), map_params.h (MapParams,
/// ScanStats), key_coder.h (KeyCoder, keyId), class_grid.h (ClassGrid),
/// surface_plane.h (SurfacePlane, HitStats), writer_preferring_mutex.h,
/// map_read_view.h (MapReadView, ClassTally); the sweep over the map is
/// map_iterator.h.

#include <octomap/OcTree.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "propeml/map/block_grid.h"
#include "propeml/map/class_grid.h"
#include "propeml/common/expected.h"
#include "propeml/map/key_coder.h"
#include "propeml/map/map_params.h"
#include "propeml/map/map_read_view.h"
#include "propeml/map/surface_plane.h"
#include "propeml/map/voxel_class.h"
#include "propeml/common/writer_preferring_mutex.h"

namespace propeml {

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

  /// Block ids (BlockGrid::blockId) of the map's 16^3-voxel blocks, sorted.
  using BlockIds = std::vector<std::uint64_t>;
  /// insertScan(), and the blocks its rays and hits visited into
  /// `touched_blocks` (every block whose voxels it updated, sorted; unchanged on a failure).
  Expected<ScanStats> insertScan(const Eigen::Vector3d& sensor_origin, const std::vector<Eigen::Vector3f>& points,
                                 BlockIds* touched_blocks);
  /// The blocks insertScan(sensor_origin, points) would visit, changing
  /// nothing (a superset with one_ray_per_end_voxel: every ray counted).
  /// Takes the write mutex (waits for a scan being integrated). The
  /// reference blocksReached is tested against (corrections use that).
  Expected<BlockIds> blocksTouched(const Eigen::Vector3d& sensor_origin, const std::vector<Eigen::Vector3f>& points);
  /// A superset of blocksTouched(sensor_origin, points), found a block at a
  /// time instead of a voxel at a time (~16x fewer steps per ray): the
  /// blocks each ray's segment passes through, with the ray arithmetic of
  /// insertScan; where a ray leaves a block within 1 um of one of its edges
  /// or corners, the blocks of either order; a block entered at the ray's
  /// end (insertScan stops in the voxel before it). A few blocks more than
  /// blocksTouched, never one fewer (tested). Reads only the map's key
  /// arithmetic: no lock, callable from any thread while the map is written.
  /// Fails as blocksTouched on an origin the map cannot address.
  Expected<BlockIds> blocksReached(const Eigen::Vector3d& sensor_origin,
                                   const std::vector<Eigen::Vector3f>& points) const;

  /// A scan of Rebuild::replay: its origin, the blocks it touches (sorted
  /// ids; a superset will do: they decide which side of a split replays it)
  /// and its number of points (what the split weighs). Null blocks: it may
  /// reach any block (the replay then runs on one ray-casting thread).
  struct ReplayScan {
    Eigen::Vector3d origin;
    const BlockIds* blocks = nullptr;
    std::size_t points = 0;
  };
  /// What a replay did.
  struct ReplayStats {
    std::size_t integrated = 0;  ///< scans integrated (an origin the map cannot address is skipped)
    int sides = 1;               ///< 2: the blocks were split between two ray-casting threads
    std::size_t straddling = 0;  ///< scans that reach both sides (cast by both threads)
  };
  /// A rebuild of some blocks (map/scan_store.h drives it): rebuild(blocks)
  /// clears their log-odds and surface sums, Rebuild::replay() integrates
  /// scans into those blocks only (their updates elsewhere are dropped), and
  /// commit() (or the destructor) publishes the blocks' classes and planes
  /// to the readers in one exclusive lock of the class cache. Replaying, in
  /// their original order, every scan that touched the blocks gives them the
  /// log-odds a map built from scratch from those scans has, voxel for voxel
  /// (a voxel's log-odds depend only on the updates it got, in their order).
  /// The Rebuild holds the write mutex for its lifetime: other writers wait;
  /// readers keep seeing the map as it was until commit().
  class Rebuild {
   public:
    Rebuild(Rebuild&& other) noexcept;
    Rebuild(const Rebuild&) = delete;
    Rebuild& operator=(const Rebuild&) = delete;
    Rebuild& operator=(Rebuild&&) = delete;
    ~Rebuild();
    /// OccupancyMap::insertScan restricted to the rebuilt blocks on each
    /// scan in turn (an origin it cannot address skipped; nothing once
    /// committed), the same map voxel for voxel and plane for plane, on up
    /// to three threads when params().integration_threads is 2: the
    /// rebuilt blocks split in two by a plane across x, y or z
    /// (where the scans' blocks put the least ray casting on the busier side),
    /// each side's log-odds cast by its own thread from the scans that reach
    /// it (a scan across the plane by both: each updates only its side's
    /// voxels, which is exact: a voxel's log-odds depend only on its own
    /// updates, in their order) while the caller's thread fits the surfaces
    /// of every scan in turn (they read no log-odds). One thread casts
    /// everything when no plane would save a tenth of the work.
    /// `points_of(i)` gives scan i's points; it is called from the threads
    /// at once (once per thread that needs scan i).
    ReplayStats replay(const std::vector<ReplayScan>& scans,
                       const std::function<std::vector<Eigen::Vector3f>(std::size_t)>& points_of);
    /// Publishes the rebuilt blocks (once; the destructor calls it if needed).
    void commit();

   private:
    friend class OccupancyMap;
    Rebuild(OccupancyMap& map, const BlockIds& blocks);
    OccupancyMap* map_;
    std::unique_lock<std::mutex> writer_;
  };
  /// Starts a rebuild of `blocks` (see Rebuild). Do not call another writer
  /// method of this map while the Rebuild lives: it would wait for itself.
  Rebuild rebuild(const BlockIds& blocks) { return Rebuild(*this, blocks); }

  /// Sets the voxel holding p to a class (a representative log-odds value:
  /// free -> clamping_min, occupied -> clamping_max, maybe -> between the
  /// thresholds). For fixtures and prior maps. Fails (and changes nothing)
  /// if p is not finite or not addressable, or if c is unknown (an observed
  /// voxel cannot be forgotten; use clear()).
  Expected<void> setVoxel(const Eigen::Vector3d& p, VoxelClass c);

  /// Removes everything.
  void clear();

  /// A read view (shared lock) for queries.
  MapReadView read() const {
    return MapReadView(grid_mutex_, grid_, coder_, params_.surface_planes ? &planes_ : nullptr, version_);
  }
  /// The version of what read views see (the voxel classes and surface
  /// planes): it changes whenever a writer changes either (a scan or a
  /// rebuild that changed a class or a plane, setVoxel, clear) and is
  /// unique across the maps of the process (never 0), so an equal version
  /// means the same content of the same map (SignalMapCache skips its
  /// sweep then). Takes a read view for this one call (a thread holding a
  /// view asks the view).
  std::uint64_t version() const { return read().version(); }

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

  /// Writes the map as an OctoMap binary file (.bt, for octovis); fails
  /// with "<path>: cannot write the OctoMap binary file".
  Expected<void> writeBinary(const std::string& path) const;

  /// The map as an OcTree (the same leaf log-odds as OcTree::insertPointCloud
  /// of the same scans would give, pruned), for callers that need OctoMap
  /// itself: export, benchmarks, tests. Built on each call (O(known voxels)),
  /// under the write mutex: it waits for a scan being integrated.
  std::unique_ptr<octomap::OcTree> toOcTree() const;

  /// Log-odds of voxel k (NaN if never observed), for diagnostics and tests.
  float logOddsOf(const octomap::OcTreeKey& k) const;

  /// Class of a log-odds value under this map's thresholds.
  VoxelClass classify(float log_odds) const {
    if (log_odds >= occupied_log_odds_) return VoxelClass::kOccupied;
    if (log_odds <= free_log_odds_) return VoxelClass::kFree;
    return VoxelClass::kMaybeOccupied;
  }
  /// classify(), and unknown for a voxel never observed (NaN log-odds).
  VoxelClass classOf(float log_odds) const {
    return log_odds != log_odds ? VoxelClass::kUnknown : classify(log_odds);
  }

 private:
  struct Update {
    octomap::OcTreeKey key;
    VoxelClass cls;
  };
  /// What one integration may touch and records: only the blocks in `only`
  /// (all if null), the blocks visited into `seen` (if not null); `publish`:
  /// class changes and planes go to the readers (false in a rebuild or a dry run).
  struct Gate {
    const std::unordered_set<std::uint64_t>* only = nullptr;
    BlockIds* seen = nullptr;
    bool publish = true;
    bool surfaces = true;
  };
  class GatedCursor;  // occupancy_map.cpp: the log-odds voxels one integration may update
  /// One integration's ray-casting scratch (each thread its own in a replay).
  struct RayScratch {
    std::vector<Update> updates;              // the scan's class changes
    std::vector<octomap::point3d> ray_ends;   // its rays (their end voxels are not free-updated)
    octomap::KeySet far_keys;                 // one_ray_per_end_voxel: end voxels of rays beyond max range
    octomap::KeySet gated_end_keys;           // one_ray_per_end_voxel: end voxels outside a rebuild's blocks
  };
  /// Pass 1 of an integration's ray casting: the end voxels (hits, stamped
  /// hit_stamp) and the rays into scratch.ray_ends; st's point counts.
  void castHits(const Eigen::Vector3d& sensor_origin, const octomap::OcTreeKey& key_origin,
                const std::vector<Eigen::Vector3f>& points, std::uint32_t hit_stamp, GatedCursor& cursor,
                RayScratch& scratch, ScanStats& st) const;
  /// The keys [from, to) along one axis that a replay's side holds.
  struct KeySpan {
    int axis;
    int from, to;
  };
  /// Pass 2: the voxels the rays cross, each updated once as a miss (stamped
  /// free_stamp); with `span`, the rays that cannot reach it are not cast.
  void castMisses(const Eigen::Vector3d& sensor_origin, const octomap::OcTreeKey& key_origin,
                  std::uint32_t free_stamp, GatedCursor& cursor, RayScratch& scratch, ScanStats& st,
                  const KeySpan* span = nullptr) const;
  /// Rebuild::replay's work (writer mutex held, a rebuild begun).
  ReplayStats replayLocked(const std::vector<ReplayScan>& scans,
                           const std::function<std::vector<Eigen::Vector3f>(std::size_t)>& points_of);
  /// insertScan's work under the write mutex (held by the caller).
  ScanStats integrateLocked(const Eigen::Vector3d& sensor_origin, const octomap::OcTreeKey& key_origin,
                            const std::vector<Eigen::Vector3f>& points, const Gate& gate);
  /// A scan's class changes and planes to the readers (gate.publish), or
  /// its planes to the rebuild's; the surface flags (writer mutex held).
  void publishScan(const Gate& gate);
  /// Validates the origin: its float point's key, or the error.
  Expected<octomap::OcTreeKey> originKey(const Eigen::Vector3d& sensor_origin) const;
  /// The rebuild's start and end (writer mutex held).
  void beginRebuild(const BlockIds& blocks);
  void commitRebuild();
  /// The plane of voxel id `nid` a neighbour search sees (a rebuilt block's
  /// own staged planes during a rebuild), or nullptr.
  const SurfacePlane* committedPlane(std::uint64_t nid, const octomap::OcTreeKey& nk) const;
  /// This scan's hits into hit_stats_, then the planes they give
  /// (plane_updates_, plane_removals_). Reads no log-odds: may run beside
  /// the ray casting (writers only).
  /// `only`: a rebuild's blocks (hits elsewhere are skipped), or null.
  void fitSurfaces(const Eigen::Vector3d& sensor_origin, const std::vector<Eigen::Vector3f>& points,
                   const std::unordered_set<std::uint64_t>* only);
  /// A neighbour's plane that the hits h of voxel k lie on (writers only).
  std::optional<SurfacePlane> extendNeighbourPlane(const octomap::OcTreeKey& k, const HitStats& h) const;

  MapParams params_;
  KeyCoder coder_;
  float free_log_odds_;
  float occupied_log_odds_;

  /// The update of a voxel's log-odds by one hit (delta > 0) or miss, as
  /// OccupancyOcTreeBase::updateNode: unknown starts at 0; no change once
  /// clamped in that direction; clamped to [clamp_min_, clamp_max_].
  float updated(float log_odds, float delta) const {
    if (log_odds != log_odds) log_odds = 0.0f;  // NaN: a new voxel
    if (delta >= 0 ? log_odds >= clamp_max_ : log_odds <= clamp_min_) return log_odds;
    log_odds += delta;
    if (log_odds < clamp_min_) return clamp_min_;
    if (log_odds > clamp_max_) return clamp_max_;
    return log_odds;
  }
  /// Applies one update to voxel v (key k): new log-odds, and the class
  /// change (if any) queued in `updates` for the class cache.
  void apply(LogOddsVoxel& v, const octomap::OcTreeKey& k, float delta, std::vector<Update>& updates) const;

  float clamp_min_, clamp_max_, hit_log_odds_, miss_log_odds_;

  mutable std::mutex write_mutex_;  // serialises writers; guards log_odds_ and what follows
  BlockGrid<LogOddsVoxel> log_odds_;
  RayScratch scratch_;                // the writer's (a replay's threads have their own)
  BlockGrid<SurfaceVoxel> surfaces_;  // guarded by write_mutex_, as what follows
  std::vector<HitStats> hit_stats_;   // SurfaceVoxel::hits - 1 indexes it
  std::uint64_t scan_count_ = 0;
  /// Voxels hit by this scan: id, key and the index of their sums.
  struct Touched {
    std::uint64_t id;
    octomap::OcTreeKey key;
    std::uint32_t hits;
  };
  std::vector<Touched> touched_;
  std::vector<std::pair<std::uint64_t, SurfacePlane>> plane_updates_;
  std::vector<std::uint64_t> plane_removals_;
  std::unordered_map<std::uint64_t, SurfacePlane> fresh_planes_;  // this scan's own fits

  /// The rebuild in progress (guarded by write_mutex_): its blocks and the
  /// planes of their voxels so far (published at commit).
  bool rebuilding_ = false;
  std::unordered_set<std::uint64_t> rebuild_blocks_;
  MapReadView::PlaneMap rebuild_planes_;

  mutable WriterPreferringMutex grid_mutex_;  // guards grid_, planes_ and version_
  ClassGrid grid_;
  MapReadView::PlaneMap planes_;
  std::uint64_t version_;  // version(): a new value of nextMapVersion() at every published change
};

}  // namespace propeml
