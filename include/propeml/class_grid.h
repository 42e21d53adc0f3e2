#pragma once
/// @file class_grid.h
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

#include "propeml/voxel_class.h"

namespace propeml {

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

}  // namespace propeml
