#pragma once
/// @file propeml/map/plane_table.h
/// The surface planes of the map's voxels by voxel id (keyId), in a flat
/// open-addressing table (part of occupancy_map.h): a look-up is one
/// multiplicative hash and, mostly, one cache line, where an
/// std::unordered_map costs a modulo and a chase to a separately allocated
/// node. Line-of-sight queries and the Fresnel sweep look a plane up for
/// every occupied voxel they meet.
///
/// Linear probing, at most half full, deletion by backward shift (no
/// tombstones): a look-up stops at the first empty slot. Not thread-safe by
/// itself: OccupancyMap guards it. A pointer from find() is valid until the
/// table next changes.

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "propeml/map/surface_plane.h"

namespace propeml {

class PlaneTable {
 public:
  /// The plane of voxel `id`, or nullptr.
  const SurfacePlane* find(std::uint64_t id) const {
    if (size_ == 0) return nullptr;
    for (std::size_t i = slotOf(id);; i = (i + 1) & mask_) {
      const Slot& s = slots_[i];
      if (s.id == id) return &s.plane;
      if (s.id == kEmpty) return nullptr;
    }
  }
  bool contains(std::uint64_t id) const { return find(id) != nullptr; }

  /// Sets the plane of voxel `id` (inserted or replaced).
  void set(std::uint64_t id, const SurfacePlane& plane) {
    if (2 * (size_ + 1) > slots_.size()) grow();
    std::size_t i = slotOf(id);
    while (slots_[i].id != kEmpty && slots_[i].id != id) i = (i + 1) & mask_;
    if (slots_[i].id == kEmpty) ++size_;
    slots_[i].id = id;
    slots_[i].plane = plane;
  }

  /// Removes the plane of voxel `id`; false if it had none.
  bool erase(std::uint64_t id) {
    if (size_ == 0) return false;
    std::size_t i = slotOf(id);
    while (slots_[i].id != id) {
      if (slots_[i].id == kEmpty) return false;
      i = (i + 1) & mask_;
    }
    // Backward shift: move up every later entry of the probe run that may
    // fill the hole (its home slot is not in the cyclic range (hole, j]).
    std::size_t hole = i;
    for (std::size_t j = (i + 1) & mask_; slots_[j].id != kEmpty; j = (j + 1) & mask_) {
      const std::size_t home = slotOf(slots_[j].id);
      const bool stays = hole <= j ? (hole < home && home <= j) : (hole < home || home <= j);
      if (stays) continue;
      slots_[hole] = slots_[j];
      hole = j;
    }
    slots_[hole].id = kEmpty;
    --size_;
    return true;
  }

  void clear() {
    slots_.clear();
    size_ = 0;
    mask_ = 0;
    shift_ = 64;
  }
  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }

  /// Calls f(id, plane) for every plane, in no particular order.
  template <class F>
  void forEach(F&& f) const {
    for (const Slot& s : slots_) {
      if (s.id != kEmpty) f(s.id, s.plane);
    }
  }

 private:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};  ///< no keyId is all ones (48 bits used)
  struct Slot {
    std::uint64_t id = kEmpty;
    SurfacePlane plane;
  };
  std::size_t slotOf(std::uint64_t id) const {
    return static_cast<std::size_t>((id * 0x9E3779B97F4A7C15ull) >> shift_);
  }
  void grow() {
    std::vector<Slot> old;
    old.swap(slots_);
    const std::size_t n = old.empty() ? 64 : 2 * old.size();
    slots_.assign(n, Slot());
    mask_ = n - 1;
    int bits = 0;
    while ((std::size_t{1} << bits) < n) ++bits;
    shift_ = 64 - bits;
    for (const Slot& s : old) {
      if (s.id == kEmpty) continue;
      std::size_t i = slotOf(s.id);
      while (slots_[i].id != kEmpty) i = (i + 1) & mask_;
      slots_[i] = s;
    }
  }

  std::vector<Slot> slots_;
  std::size_t size_ = 0;
  std::size_t mask_ = 0;
  int shift_ = 64;
};

}  // namespace propeml
