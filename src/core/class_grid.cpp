#include "propeml/class_grid.h"

#include <algorithm>

namespace propeml {

// ---------------------------------------------------------------------------
// ClassGrid

void ClassGrid::rehash(std::size_t slots) {
  slot_ids_.assign(slots, kEmptySlot);
  slot_blocks_.assign(slots, nullptr);
  int bits = 0;
  while ((std::size_t{1} << bits) < slots) ++bits;
  hash_shift_ = 64 - bits;
  const std::size_t mask = slots - 1;
  for (auto& [id, block] : storage_) {
    std::size_t i = slotOf(id);
    while (slot_ids_[i] != kEmptySlot) i = (i + 1) & mask;
    slot_ids_[i] = id;
    slot_blocks_[i] = block.get();
  }
}

ClassGrid::Block* ClassGrid::insertBlock(std::uint64_t id) {
  auto block = std::make_unique<Block>();
  block->fill(static_cast<std::uint8_t>(VoxelClass::kUnknown));
  Block* raw = block.get();
  storage_.emplace_back(id, std::move(block));
  if (2 * storage_.size() > slot_ids_.size()) {
    rehash(std::max<std::size_t>(64, 2 * slot_ids_.size()));  // re-inserts the new block too
  } else {
    const std::size_t mask = slot_ids_.size() - 1;
    std::size_t i = slotOf(id);
    while (slot_ids_[i] != kEmptySlot) i = (i + 1) & mask;
    slot_ids_[i] = id;
    slot_blocks_[i] = raw;
  }
  return raw;
}

void ClassGrid::set(const octomap::OcTreeKey& k, VoxelClass c) {
  const std::uint64_t id = blockId(k);
  Block* block = const_cast<Block*>(findBlock(id));
  if (!block) {
    if (c == VoxelClass::kUnknown) return;
    block = insertBlock(id);
  }
  std::uint8_t& cell = (*block)[localIndex(k)];
  const bool was_known = cell != static_cast<std::uint8_t>(VoxelClass::kUnknown);
  const bool is_known = c != VoxelClass::kUnknown;
  cell = static_cast<std::uint8_t>(c);
  if (is_known && !was_known) {
    if (num_known_ == 0) {
      min_key_ = max_key_ = k;
    } else {
      for (int i = 0; i < 3; ++i) {
        min_key_[i] = std::min(min_key_[i], k[i]);
        max_key_[i] = std::max(max_key_[i], k[i]);
      }
    }
    ++num_known_;
  } else if (!is_known && was_known) {
    --num_known_;  // bounds stay conservative (they may over-cover)
  }
}

void ClassGrid::clear() {
  storage_.clear();
  slot_ids_.clear();
  slot_blocks_.clear();
  hash_shift_ = 64;
  num_known_ = 0;
}

}  // namespace propeml
