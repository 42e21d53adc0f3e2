#pragma once
/// @file propeml/map/key_coder.h
/// OctoMap's key arithmetic (key of a point, voxel centre, addressable
/// range) and a key's 64-bit id (part of occupancy_map.h).

#include <octomap/octomap_types.h>  // first: OcTreeKey.h needs its includes (vector, uint16_t)
#include <octomap/OcTreeKey.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <optional>

#include "propeml/map/voxel_class.h"

namespace propeml {

/// floor(s) as an int for |s| < 2^31 (every addressable coordinate over the
/// resolution): the truncation, one less for a negative non-integer; the
/// same as static_cast<int>(std::floor(s)) without a call to floor (x86-64
/// without SSE4.1 has no rounding instruction).
inline int floorToInt(double s) {
  const int t = static_cast<int>(s);
  return t - (static_cast<double>(t) > s ? 1 : 0);
}

/// OctoMap's key arithmetic for one resolution (same formulae as
/// OcTreeBaseImpl::coordToKey / keyToCoord).
class KeyCoder {
 public:
  explicit KeyCoder(double resolution) : resolution_(resolution), inv_resolution_(1.0 / resolution) {}
  double resolution() const { return resolution_; }
  /// 1 / resolution(), as keyOf() multiplies by it.
  double inverseResolution() const { return inv_resolution_; }
  /// p is addressable iff every coordinate c satisfies
  /// -32768 <= floor(c / resolution) < 32768 (OctoMap's 16-bit keys):
  /// +-16.4 km at 0.5 m. NaN / Inf are not addressable.
  bool addressable(const Eigen::Vector3d& p) const {
    for (int i = 0; i < 3; ++i) {
      // floor(s) in [-32768, 32768)  <=>  s in [-32768, 32768); false for NaN
      const double s = p[i] * inv_resolution_;
      if (!(s >= -kKeyCentre && s < kKeyCentre)) return false;
    }
    return true;
  }
  /// Key of the voxel holding p; none if p is not addressable.
  std::optional<octomap::OcTreeKey> keyOf(const Eigen::Vector3d& p) const {
    if (!addressable(p)) return std::nullopt;
    octomap::OcTreeKey key;
    for (int i = 0; i < 3; ++i) key[i] = static_cast<octomap::key_type>(floorToInt(inv_resolution_ * p[i]) + kKeyCentre);
    return key;
  }
  /// Centre of the voxel `key`.
  Eigen::Vector3d centre(const octomap::OcTreeKey& key) const {
    Eigen::Vector3d c;
    for (int i = 0; i < 3; ++i) c[i] = (double(int(key[i]) - kKeyCentre) + 0.5) * resolution_;
    return c;
  }

 private:
  double resolution_;
  double inv_resolution_;
};

/// An inclusive box of keys (lo[i] <= hi[i] on every axis).
struct KeyBox {
  octomap::OcTreeKey lo;
  octomap::OcTreeKey hi;
};

/// 64-bit id of an OctoMap key (hash-map key of per-voxel data).
inline std::uint64_t keyId(const octomap::OcTreeKey& k) {
  return std::uint64_t{k[0]} | (std::uint64_t{k[1]} << 16) | (std::uint64_t{k[2]} << 32);
}

/// The key of a keyId().
inline octomap::OcTreeKey keyOfId(std::uint64_t id) {
  return octomap::OcTreeKey(static_cast<octomap::key_type>(id & 0xFFFF), static_cast<octomap::key_type>((id >> 16) & 0xFFFF),
                            static_cast<octomap::key_type>((id >> 32) & 0xFFFF));
}

}  // namespace propeml
