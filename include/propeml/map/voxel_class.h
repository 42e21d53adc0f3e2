#pragma once
/// @file propeml/map/voxel_class.h
/// The four classes of a voxel and OctoMap's key origin (part of
/// occupancy_map.h).

#include <cstdint>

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

}  // namespace propeml
