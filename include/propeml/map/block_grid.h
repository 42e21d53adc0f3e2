#pragma once
/// @file propeml/map/block_grid.h
/// The occupancy map's writer-side voxel stores (part of occupancy_map.h):
/// dense blocks of 16^3 voxels of any small type, addressed by OctoMap keys
/// through an open-addressing table. The map keeps OctoMap's log-odds here
/// (LogOddsVoxel) instead of in an OcTree, so that a scan's update of a voxel
/// is an array access instead of a descent of the 16-level tree, and the
/// surface bookkeeping (SurfaceVoxel) likewise.
///
/// Not thread-safe: only the map's writer (under its write mutex) uses them
/// (a rebuild's replay makes its blocks first; its threads then only look
/// them up and write the voxels of disjoint blocks).

#include <octomap/octomap_types.h>  // first: OcTreeKey.h needs its includes (vector, uint16_t)
#include <octomap/OcTreeKey.h>

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

namespace propeml {

/// Dense blocks of 16^3 `Voxel`s; a new block holds value-initialised
/// voxels (`Voxel{}`: its default member initialisers).
template <class Voxel>
class BlockGrid {
 public:
  static constexpr int kBlockBits = 4;
  static constexpr int kBlockSize = 1 << kBlockBits;
  static constexpr int kBlockVoxels = kBlockSize * kBlockSize * kBlockSize;
  using Block = std::array<Voxel, kBlockVoxels>;

  /// The block holding k, created if missing.
  Block& blockOf(const octomap::OcTreeKey& k) {
    const std::uint64_t id = blockId(k);
    if (Block* b = find(id)) return *b;
    return insert(id);
  }
  /// The block of a blockId(), created if missing.
  Block& blockOfId(std::uint64_t id) {
    if (Block* b = find(id)) return *b;
    return insert(id);
  }
  /// The block holding k, or nullptr.
  const Block* findBlock(const octomap::OcTreeKey& k) const { return find(blockId(k)); }
  /// The block of a blockId(), or nullptr.
  const Block* findBlockById(std::uint64_t id) const { return find(id); }
  Block* findBlockById(std::uint64_t id) { return find(id); }
  /// Voxel k (created with its block if missing).
  Voxel& at(const octomap::OcTreeKey& k) { return blockOf(k)[localIndex(k)]; }
  /// Voxel k, or Voxel{} if its block does not exist.
  Voxel get(const octomap::OcTreeKey& k) const {
    const Block* b = findBlock(k);
    return b ? (*b)[localIndex(k)] : Voxel{};
  }

  /// Calls f(key, voxel) for every voxel of block `id` (nothing if it does not exist).
  template <class F>
  void forEachOfBlock(std::uint64_t id, F&& f) {
    if (Block* block = find(id)) forEachVoxel(id, *block, f);
  }

  /// Removes everything.
  void clear() {
    storage_.clear();
    slot_ids_.clear();
    slot_blocks_.clear();
    hash_shift_ = 64;
  }

  /// Calls f(key, voxel) for every voxel of every block.
  template <class F>
  void forEach(F&& f) const {
    for (const auto& [id, block] : storage_) forEachVoxel(id, *block, f);
  }

  static std::uint64_t blockId(const octomap::OcTreeKey& k) {
    return (std::uint64_t{k[0]} >> kBlockBits) | ((std::uint64_t{k[1]} >> kBlockBits) << 16) |
           ((std::uint64_t{k[2]} >> kBlockBits) << 32);
  }
  static std::size_t localIndex(const octomap::OcTreeKey& k) {
    constexpr unsigned m = kBlockSize - 1;
    return (k[0] & m) | ((k[1] & m) << kBlockBits) | ((k[2] & m) << (2 * kBlockBits));
  }

  /// Walks keys mostly inside one block: remembers the last block, so most
  /// steps of a ray (or most neighbours of a voxel) skip the hash lookup.
  class Cursor {
   public:
    explicit Cursor(BlockGrid& g) : grid_(&g) {}
    /// Voxel k, created with its block if missing.
    Voxel& at(const octomap::OcTreeKey& k) {
      const std::uint64_t id = blockId(k);
      if (id != id_ || !block_) {
        id_ = id;
        block_ = &grid_->blockOf(k);
      }
      return (*block_)[localIndex(k)];
    }

   private:
    BlockGrid* grid_;
    std::uint64_t id_ = ~std::uint64_t{0};
    Block* block_ = nullptr;
  };

 private:
  /// f(key, voxel) for every voxel of `block`, the block of id `id`.
  template <class B, class F>
  static void forEachVoxel(std::uint64_t id, B& block, F& f) {
    const int bx = int(id & 0xFFFF) << kBlockBits, by = int((id >> 16) & 0xFFFF) << kBlockBits,
              bz = int((id >> 32) & 0xFFFF) << kBlockBits;
    for (int i = 0; i < kBlockVoxels; ++i) {
      const octomap::OcTreeKey k(static_cast<octomap::key_type>(bx + (i & (kBlockSize - 1))),
                                 static_cast<octomap::key_type>(by + ((i >> kBlockBits) & (kBlockSize - 1))),
                                 static_cast<octomap::key_type>(bz + (i >> (2 * kBlockBits))));
      f(k, block[std::size_t(i)]);
    }
  }

  static constexpr std::uint64_t kEmptySlot = ~std::uint64_t{0};
  std::size_t slotOf(std::uint64_t id) const {
    return static_cast<std::size_t>((id * 0x9E3779B97F4A7C15ull) >> hash_shift_);
  }
  Block* find(std::uint64_t id) const {
    if (slot_ids_.empty()) return nullptr;
    const std::size_t mask = slot_ids_.size() - 1;
    for (std::size_t i = slotOf(id);; i = (i + 1) & mask) {
      if (slot_ids_[i] == id) return slot_blocks_[i];
      if (slot_ids_[i] == kEmptySlot) return nullptr;
    }
  }
  Block& insert(std::uint64_t id) {
    auto block = std::make_unique<Block>();
    block->fill(Voxel{});
    Block* raw = block.get();
    storage_.emplace_back(id, std::move(block));
    if (2 * storage_.size() > slot_ids_.size()) {
      rehash(std::max<std::size_t>(64, 2 * slot_ids_.size()));  // re-inserts the new block too
    } else {
      place(id, raw);
    }
    return *raw;
  }
  void place(std::uint64_t id, Block* b) {
    const std::size_t mask = slot_ids_.size() - 1;
    std::size_t i = slotOf(id);
    while (slot_ids_[i] != kEmptySlot) i = (i + 1) & mask;
    slot_ids_[i] = id;
    slot_blocks_[i] = b;
  }
  void rehash(std::size_t slots) {
    slot_ids_.assign(slots, kEmptySlot);
    slot_blocks_.assign(slots, nullptr);
    int bits = 0;
    while ((std::size_t{1} << bits) < slots) ++bits;
    hash_shift_ = 64 - bits;
    for (auto& [id, block] : storage_) place(id, block.get());
  }

  /// Blocks stay where they are (unique_ptr): Block references stay valid.
  std::vector<std::pair<std::uint64_t, std::unique_ptr<Block>>> storage_;
  std::vector<std::uint64_t> slot_ids_;
  std::vector<Block*> slot_blocks_;
  int hash_shift_ = 64;
};

/// A voxel of OctoMap's occupancy model: its log-odds (NaN: never observed)
/// and the stamp of the last scan that updated it (which replaces
/// OctoMap's per-scan key sets), side by side: one cache line per ray step.
struct LogOddsVoxel {
  float log_odds = std::numeric_limits<float>::quiet_NaN();
  std::uint32_t stamp = 0;
};

/// A voxel's surface bookkeeping: 1 + the index of its hit sums (0: never
/// hit) and whether it has a plane (in the map's planes or this scan's
/// fits), so that a neighbour search skips the plane tables where none is.
struct SurfaceVoxel {
  std::uint32_t hits = 0;
  bool plane = false;
};

}  // namespace propeml
