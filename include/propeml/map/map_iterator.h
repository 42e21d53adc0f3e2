#pragma once
/// @file propeml/map/map_iterator.h
/// The one way to sweep the voxels of the map: tiles of 16 x 16 voxel
/// columns over the map's known bounds, in the style of grid_map's
/// iterators (`for (it; !it.isPastEnd(); ++it)`). The signal map's cells,
/// the top view's occupancy and the occupied-voxel markers all sweep with it.
///
/// Why tiles: the voxel classes are stored in blocks of 16^3 voxels
/// (ClassGrid). A tile is one block column (16 x 16 columns, clipped to the
/// swept box); ColumnTile::forEachVoxel visits it z outermost, so
/// consecutive lookups stay in one block and the read view hashes once per
/// block, not once per voxel.
///
/// Locking: the iterator holds a read view (the map's shared lock) and
/// renews it at the start of every row of tiles (tiles with the same x), so
/// scan integration goes on between rows; a column is always read under one
/// view. The bounds are those of the first view: voxels learnt later outside
/// them are not swept. While iterating, use it.view() for any other lookup:
/// a thread must not take a second view of the same map (readers must not
/// nest, see WriterPreferringMutex).
///
///   for (MapTileIterator it(map); !it.isPastEnd(); ++it) {
///     std::array<int, ColumnTile::kMaxColumns> occupied{};
///     it->forEachVoxel(it.view(), [&](const octomap::OcTreeKey& k, VoxelClass c, std::size_t col) {
///       if (c == VoxelClass::kOccupied) ++occupied[col];
///     });
///     it->forEachColumn([&](const octomap::OcTreeKey& k, std::size_t col) { ... occupied[col] ... });
///   }

#include <Eigen/Geometry>
#include <cstddef>
#include <optional>
#include <type_traits>
#include <utility>
#include <vector>

#include "propeml/map/occupancy_map.h"

namespace propeml {

/// One tile of a sweep: the columns (x, y) of [minKey()[0], maxKey()[0]] x
/// [minKey()[1], maxKey()[1]] (at most 16 x 16, inside one block column) and
/// the voxels z in [minKey()[2], maxKey()[2]] of each. Keys are inclusive.
class ColumnTile {
 public:
  static constexpr int kSide = ClassGrid::kBlockSize;                   ///< 16
  static constexpr std::size_t kMaxColumns = std::size_t(kSide) * kSide;  ///< 256

  ColumnTile() = default;
  ColumnTile(const octomap::OcTreeKey& lo, const octomap::OcTreeKey& hi) : lo_(lo), hi_(hi) {}

  const octomap::OcTreeKey& minKey() const { return lo_; }
  const octomap::OcTreeKey& maxKey() const { return hi_; }
  /// Columns in the tile (x count times y count).
  std::size_t numColumns() const { return std::size_t(hi_[0] - lo_[0] + 1) * std::size_t(hi_[1] - lo_[1] + 1); }

  /// Index in [0, kMaxColumns) of the column of key k (which must lie in the
  /// tile): for per-column state in a std::array<T, kMaxColumns>. The same
  /// for every z; distinct for distinct columns of the tile.
  std::size_t column(const octomap::OcTreeKey& k) const {
    return std::size_t(k[1] & (kSide - 1)) * kSide + std::size_t(k[0] & (kSide - 1));
  }

  /// Calls visit(key, cls, column) for every voxel of the tile, z outermost,
  /// then y, then x; cls as `view` sees it. If visit returns bool, false
  /// stops the sweep of this tile; forEachVoxel returns false then (true
  /// when every voxel was visited).
  template <typename Visit>
  bool forEachVoxel(MapReadView& view, Visit&& visit) const {
    octomap::OcTreeKey k = lo_;
    for (int z = lo_[2]; z <= int(hi_[2]); ++z) {
      k[2] = static_cast<octomap::key_type>(z);
      for (int y = lo_[1]; y <= int(hi_[1]); ++y) {
        k[1] = static_cast<octomap::key_type>(y);
        for (int x = lo_[0]; x <= int(hi_[0]); ++x) {
          k[0] = static_cast<octomap::key_type>(x);
          if (!call(visit, k, view.classAt(k), column(k))) return false;
        }
      }
    }
    return true;
  }

  /// Calls visit(key, column) for every column of the tile (y, then x; key
  /// z = minKey()[2]). A bool visit stops early as in forEachVoxel.
  template <typename Visit>
  bool forEachColumn(Visit&& visit) const {
    octomap::OcTreeKey k = lo_;
    for (int y = lo_[1]; y <= int(hi_[1]); ++y) {
      k[1] = static_cast<octomap::key_type>(y);
      for (int x = lo_[0]; x <= int(hi_[0]); ++x) {
        k[0] = static_cast<octomap::key_type>(x);
        if (!call(visit, k, column(k))) return false;
      }
    }
    return true;
  }

 private:
  template <typename F, typename... A>
  static bool call(F& f, A&&... a) {
    if constexpr (std::is_same_v<std::invoke_result_t<F&, A...>, bool>) {
      return f(std::forward<A>(a)...);
    } else {
      f(std::forward<A>(a)...);
      return true;
    }
  }
  octomap::OcTreeKey lo_{0, 0, 0}, hi_{0, 0, 0};
};

/// Iterates over the tiles covering the map's known voxels (or those of
/// them inside a region), x tiles outermost, then y. See the file comment.
class MapTileIterator {
 public:
  /// Every known voxel (the known bounds of a first view). A map with no
  /// known voxel gives no tile.
  explicit MapTileIterator(const OccupancyMap& map);
  /// The known voxels whose centre lies in `region` (map frame, metres). An
  /// empty or non-finite region, or one outside the addressable map or the
  /// known bounds, gives no tile.
  MapTileIterator(const OccupancyMap& map, const Eigen::AlignedBox3d& region);
  MapTileIterator(const MapTileIterator&) = delete;
  MapTileIterator& operator=(const MapTileIterator&) = delete;

  bool isPastEnd() const { return past_end_; }
  /// The next tile; a new read view when it starts a new row of tiles.
  MapTileIterator& operator++();
  const ColumnTile& operator*() const { return tile_; }
  const ColumnTile* operator->() const { return &tile_; }

  /// The read view of the current tile (valid until the next ++; none once
  /// past the end).
  MapReadView& view() { return *view_; }
  /// The swept key box (inclusive); none if nothing is swept.
  std::optional<KeyBox> keyBounds() const {
    if (empty_) return std::nullopt;
    return KeyBox{lo_, hi_};
  }
  /// The swept box in metres (the outer faces of its voxels); empty if none.
  Eigen::AlignedBox3d bounds() const;
  /// Drops the read view early (also past the end): the lock is released.
  void releaseView() { view_.reset(); }

 private:
  void start(const Eigen::AlignedBox3d* region);
  void setTile();

  const OccupancyMap* map_;
  std::optional<MapReadView> view_;
  octomap::OcTreeKey lo_{0, 0, 0}, hi_{0, 0, 0};
  bool empty_ = true;
  bool past_end_ = true;
  int tx_ = 0, ty_ = 0;  ///< the current tile's block origin (multiples of 16)
  ColumnTile tile_;
};

/// The centres of the occupied voxels of the map (inside `region` if given,
/// else all), in sweep order, at most `max_voxels` of them; `truncated`
/// tells whether more were left out. `bounds` is the swept box (known
/// bounds, clipped to the region): e.g. for colouring by height. Reads the
/// map with a MapTileIterator (the node's occupied-voxel markers).
struct OccupiedVoxels {
  std::vector<Eigen::Vector3d> centres;
  Eigen::AlignedBox3d bounds;
  bool truncated = false;
};
OccupiedVoxels occupiedVoxels(const OccupancyMap& map, std::size_t max_voxels,
                              const Eigen::AlignedBox3d* region = nullptr);

}  // namespace propeml
