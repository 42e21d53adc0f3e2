#include "propeml/map/class_grid.h"

#include <algorithm>

namespace propeml {

void ClassGrid::set(const octomap::OcTreeKey& k, VoxelClass c) {
  const bool is_known = c != VoxelClass::kUnknown;
  if (!is_known && !blocks_.findBlock(k)) return;  // unknown already: no block for it
  std::uint8_t& cell = blocks_.at(k);
  const bool was_known = cell != static_cast<std::uint8_t>(VoxelClass::kUnknown);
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
  blocks_.clear();
  num_known_ = 0;
}

}  // namespace propeml
