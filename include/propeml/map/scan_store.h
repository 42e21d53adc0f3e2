#pragma once
/// @file propeml/map/scan_store.h
/// Keyed scans and pose-graph corrections: the map follows a SLAM back end.
///
/// A pose-graph SLAM (LAMP, hdl_graph_slam, voxgraph's submaps) sends each
/// keyframe's cloud in the keyframe's own frame with the keyframe's pose, and
/// later moves keyframes when a loop closes. The ScanStore integrates every
/// scan into an OccupancyMap and keeps it, so that a correction can move it:
///
/// - Each scan is kept in its own frame (keyed scans: the keyframe's; scans
///   without a keyframe, registered by tf: the map frame, at their origin),
///   with its robot, key, pose, integration order and the map blocks
///   (16^3 voxels) its rays and hits touched. Keyed scans are stored as int16
///   offsets of `point_quantum_m` (6 bytes a point; the map integrates the
///   quantised points, so a rebuild replays exactly what was integrated);
///   scans without a keyframe as floats (the map gets them unchanged).
/// - A correction (new poses for some keyframes of one robot) clears the
///   blocks the moved scans touched at their old or their new pose (log-odds,
///   surface sums, then the class cache and planes at the commit) and
///   re-integrates into those blocks only every stored scan that touched
///   them, in the original integration order, at its current pose.
///
/// Exactness: the rebuilt map equals, voxel for voxel (log-odds), the map
/// built from scratch by integrating the same scans in the same order at the
/// corrected poses. A voxel's log-odds depend only on its own updates and
/// their order; the blocks outside the cleared set get the same updates
/// either way. Subtracting a scan instead (a reversible update) is not exact:
/// log-odds are clamped to [clamping_min, clamping_max], and a clamped update
/// loses what it would have added, so removal cannot undo it; for the same
/// reason the order matters (hit, hit, miss and miss, hit, hit end apart when
/// a bound is reached), which is why the replay keeps the integration order.
/// A late keyframe (older than keyframes already integrated) is integrated
/// when it arrives and keeps that place in the order.
/// The surface planes: each voxel's hit sums, and the planes fitted to them,
/// are rebuilt exactly; a voxel without a plane of its own that borrowed a
/// neighbour's plane (MapParams::surface_planes) reads, for a neighbour
/// outside the rebuilt blocks, that neighbour's current plane, which may
/// differ from the one it had when the scan was first integrated.
///
/// Memory bound: the stored points and block lists are at most
/// `max_memory_mb`. Past it the oldest scans (in integration order) are
/// evicted: their points are dropped, their blocks become sealed (a rebuild
/// can no longer reproduce them), and their keyframes fixed. A later
/// correction leaves a keyframe where it is (counted as `frozen`) if it is
/// evicted or if its old or new footprint touches a sealed block: the map
/// stays exactly the map of the poses it applied.
///
/// Thread safety: the store's methods are serialised by its own mutex. Every
/// scan of the map must go through the store (a scan given to
/// OccupancyMap::insertScan directly is lost by a rebuild of its blocks).
/// The map's contract holds: readers never wait for the ray casting; a
/// correction holds the map's writer mutex while it replays (other writers
/// wait) and publishes the rebuilt blocks in one exclusive lock of the class
/// cache (O(rebuilt voxels)).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_set>
#include <utility>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/map/occupancy_map.h"

namespace propeml {

/// Parameters of the scan store (section `scan_store`).
struct ScanStoreParams {
  /// Bound of the stored points and block lists [MB]; past it the oldest
  /// scans are evicted (fixed). [1, 1e6].
  double max_memory_mb = 2048.0;
  /// Quantum of a keyed scan's stored coordinates [m] (int16 offsets in the
  /// keyframe frame: +-32767 quanta). [0.001, 0.05]. Points farther than
  /// 32767 quanta are pulled along their ray to that range (it must exceed
  /// map.max_range_m, so they stay beyond it).
  double point_quantum_m = 0.005;

  /// Throws ParamError naming the key (`scan_store.<field>`) and the value.
  void validate() const;
  /// validate(), and the quantum's reach against the map's max range.
  void validateFor(const MapParams& map) const;
};

/// A keyframe's pose in the map frame.
struct KeyframePose {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();  ///< unit (within 1e-3), normalised on use
};

/// A keyed scan: the cloud in the keyframe frame (whose origin is the
/// sensor), the keyframe's pose.
struct KeyframeScan {
  std::string robot;
  std::uint64_t key = 0;
  KeyframePose pose;
  std::vector<Eigen::Vector3f> points;  ///< keyframe frame
};

/// A corrected pose of one keyframe.
struct KeyPoseUpdate {
  std::uint64_t key = 0;
  KeyframePose pose;
};

/// What one correction did.
struct CorrectionStats {
  std::size_t moved = 0;           ///< keyframes given a new pose
  std::size_t unchanged = 0;       ///< given their current pose: nothing to do
  std::size_t frozen = 0;          ///< evicted, or their footprint touches a sealed block: not moved
  std::size_t blocks_rebuilt = 0;  ///< map blocks cleared and re-integrated
  std::size_t scans_replayed = 0;  ///< stored scans re-integrated into them
  int replay_sides = 1;            ///< 2: the blocks split between two ray-casting threads (Rebuild::replay)
  std::size_t scans_straddling = 0;  ///< scans replayed on both sides of that split
  OccupancyMap::BlockIds rebuilt;  ///< the blocks rebuilt (sorted; blocks_rebuilt of them)
};

/// The store's state.
struct ScanStoreStats {
  std::size_t keyed_scans = 0;    ///< stored keyed scans
  std::size_t fixed_scans = 0;    ///< stored scans without a keyframe
  std::size_t evicted_scans = 0;  ///< evicted past the memory bound (their blocks sealed)
  std::size_t sealed_blocks = 0;
  std::size_t bytes = 0;          ///< stored points and block lists
  std::size_t corrections = 0;    ///< correct() calls that moved something
};

/// See the file comment.
class ScanStore {
 public:
  /// Throws ParamError if `params` is invalid or its quantum cannot reach
  /// the map's max range. `map` must outlive the store.
  ScanStore(OccupancyMap& map, const ScanStoreParams& params = ScanStoreParams());

  /// Integrates a keyed scan (quantised) at its pose and keeps it. Fails, and
  /// changes nothing, on an empty robot id, a pose that is not finite or not
  /// a unit quaternion, a key of that robot already integrated, or an origin
  /// the map cannot address.
  Expected<ScanStats> addKeyed(const KeyframeScan& scan);
  /// Integrates a scan registered in the map frame (no keyframe: it never
  /// moves) and keeps it for the rebuilds of its blocks. Fails as
  /// OccupancyMap::insertScan.
  Expected<ScanStats> addFixed(const Eigen::Vector3d& sensor_origin, const std::vector<Eigen::Vector3f>& points);

  /// Moves keyframes of `robot` to new poses and rebuilds the map blocks
  /// this changes. Fails, and changes nothing, on an unknown robot or key
  /// (named), or a pose that is not finite or not a unit quaternion.
  Expected<CorrectionStats> correct(const std::string& robot, const std::vector<KeyPoseUpdate>& poses);
  /// The pose-graph updates of several robots (or several of one) at once,
  /// as a team's optimisation sends them: each is applied as by correct(),
  /// in order (a later pose of a keyframe wins), and refused alone (named,
  /// changing nothing of it) as correct() refuses it; the map is the same
  /// as after correct() of each in turn, but rebuilt once: a scan that the
  /// blocks of several updates touch is replayed once. Per update its
  /// result: moved, unchanged and frozen its own; blocks_rebuilt,
  /// scans_replayed and rebuilt those of the one rebuild.
  struct RobotPoses {
    std::string robot;
    std::vector<KeyPoseUpdate> poses;
  };
  std::vector<Expected<CorrectionStats>> correctAll(const std::vector<RobotPoses>& updates);

  /// The pose the map holds for a stored keyframe (nullopt: never integrated, or evicted).
  std::optional<KeyframePose> poseOf(const std::string& robot, std::uint64_t key) const;
  ScanStoreStats stats() const;
  const ScanStoreParams& params() const { return params_; }

 private:
  struct Stored {
    std::string robot;        ///< "" for a fixed scan
    std::uint64_t key = 0;
    bool keyed = false;
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    std::vector<std::int16_t> quantised;  ///< keyed: x, y, z per point, in quanta
    std::vector<Eigen::Vector3f> raw;     ///< fixed: map-frame points
    OccupancyMap::BlockIds blocks;        ///< touched at `pose`
    std::size_t bytes() const;
    std::size_t numPoints() const { return keyed ? quantised.size() / 3 : raw.size(); }
  };
  /// The scan's points in the map frame and its origin at pose `pose`.
  std::vector<Eigen::Vector3f> mapPoints(const Stored& s, const Eigen::Isometry3d& pose) const;
  Expected<ScanStats> integrate(Stored s);
  void enforceBound();
  /// The stored index of (robot, key), or nullopt (evicted: -1).
  std::optional<long long> indexOf(const std::string& robot, std::uint64_t key) const;
  /// The moves of `poses` (index, new pose) and their new footprints, or the error.
  struct Move {
    std::size_t index;
    Eigen::Isometry3d pose;
    OccupancyMap::BlockIds blocks;
  };
  Expected<std::vector<Move>> planMoves(const std::string& robot, const std::vector<KeyPoseUpdate>& poses,
                                        CorrectionStats* st);
  bool touchesSealed(const OccupancyMap::BlockIds& blocks) const;

  OccupancyMap* map_;
  ScanStoreParams params_;
  mutable std::mutex mutex_;
  std::deque<Stored> scans_;   ///< integration order; scans_[i] has sequence number first_seq_ + i
  std::uint64_t first_seq_ = 0;
  std::map<std::pair<std::string, std::uint64_t>, std::uint64_t> seq_of_;  ///< keyframe -> sequence number
  std::unordered_set<std::uint64_t> sealed_;
  std::size_t bytes_ = 0;
  std::size_t evicted_ = 0;
  std::size_t corrections_ = 0;
};

}  // namespace propeml
