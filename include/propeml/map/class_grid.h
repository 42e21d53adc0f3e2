#pragma once
/// @file propeml/map/class_grid.h
/// The dense cache of voxel classes that line-of-sight queries read (part
/// of occupancy_map.h).

#include <octomap/octomap_types.h>  // first: OcTreeKey.h needs its includes (vector, uint16_t)
#include <octomap/OcTreeKey.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "propeml/map/block_grid.h"
#include "propeml/map/voxel_class.h"

namespace propeml {

/// Dense cache of voxel classes, in blocks of 16^3 voxels addressed by
/// OctoMap keys (a BlockGrid of bytes). Not thread-safe by itself:
/// OccupancyMap guards it.
class ClassGrid {
 public:
  using Blocks = BlockGrid<std::uint8_t>;  // 0: VoxelClass::kUnknown
  static constexpr int kBlockBits = Blocks::kBlockBits;
  static constexpr int kBlockSize = Blocks::kBlockSize;
  static constexpr int kBlockVoxels = Blocks::kBlockVoxels;
  using Block = Blocks::Block;
  static_assert(static_cast<std::uint8_t>(VoxelClass::kUnknown) == 0, "a new block's bytes are unknown voxels");

  VoxelClass get(const octomap::OcTreeKey& k) const { return static_cast<VoxelClass>(blocks_.get(k)); }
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
      const std::uint64_t id = Blocks::blockId(k);
      if (id != id_) {
        id_ = id;
        block_ = grid_->blocks_.findBlockById(id);
      }
      index_ = static_cast<unsigned>(Blocks::localIndex(k));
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
        id_ = Blocks::blockId(k);
        block_ = grid_->blocks_.findBlockById(id_);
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
  Blocks blocks_;
  std::size_t num_known_ = 0;
  octomap::OcTreeKey min_key_{0, 0, 0};
  octomap::OcTreeKey max_key_{0, 0, 0};
};

}  // namespace propeml
