#include "propeml/map/map_iterator.h"

#include <algorithm>
#include <cmath>

namespace propeml {

MapTileIterator::MapTileIterator(const OccupancyMap& map) : map_(&map) { start(nullptr); }

MapTileIterator::MapTileIterator(const OccupancyMap& map, const Eigen::AlignedBox3d& region) : map_(&map) {
  start(&region);
}

void MapTileIterator::start(const Eigen::AlignedBox3d* region) {
  view_.emplace(map_->read());
  const std::optional<KeyBox> known = view_->knownKeyBounds();
  empty_ = !known;
  if (known) {
    lo_ = known->lo;
    hi_ = known->hi;
  }
  if (!empty_ && region) {
    if (region->isEmpty() || region->min().hasNaN() || region->max().hasNaN()) {
      empty_ = true;
    } else {
      // the keys whose voxel centre (k - kKeyCentre + 0.5) res lies in the region,
      // clamped to the known bounds in double (no overflow for huge regions)
      const double inv = 1.0 / map_->resolution();
      for (int i = 0; i < 3 && !empty_; ++i) {
        const double a = std::max(std::ceil(region->min()[i] * inv - 0.5) + kKeyCentre, double(lo_[i]));
        const double b = std::min(std::floor(region->max()[i] * inv - 0.5) + kKeyCentre, double(hi_[i]));
        if (!(a <= b)) {
          empty_ = true;
        } else {
          lo_[i] = static_cast<octomap::key_type>(a);
          hi_[i] = static_cast<octomap::key_type>(b);
        }
      }
    }
  }
  if (empty_) {
    past_end_ = true;
    view_.reset();
    return;
  }
  past_end_ = false;
  tx_ = lo_[0] / ColumnTile::kSide * ColumnTile::kSide;
  ty_ = lo_[1] / ColumnTile::kSide * ColumnTile::kSide;
  setTile();
}

void MapTileIterator::setTile() {
  constexpr int S = ColumnTile::kSide;
  const octomap::OcTreeKey a(static_cast<octomap::key_type>(std::max(tx_, int(lo_[0]))),
                             static_cast<octomap::key_type>(std::max(ty_, int(lo_[1]))), lo_[2]);
  const octomap::OcTreeKey b(static_cast<octomap::key_type>(std::min(tx_ + S - 1, int(hi_[0]))),
                             static_cast<octomap::key_type>(std::min(ty_ + S - 1, int(hi_[1]))), hi_[2]);
  tile_ = ColumnTile(a, b);
}

MapTileIterator& MapTileIterator::operator++() {
  if (past_end_) return *this;
  constexpr int S = ColumnTile::kSide;
  ty_ += S;
  if (ty_ > int(hi_[1])) {
    ty_ = lo_[1] / S * S;
    tx_ += S;
    view_.reset();  // the end of a row of tiles: release the lock before taking it again
    if (tx_ > int(hi_[0])) {
      past_end_ = true;
      return *this;
    }
    view_.emplace(map_->read());
  }
  setTile();
  return *this;
}

Eigen::AlignedBox3d MapTileIterator::bounds() const {
  Eigen::AlignedBox3d box;
  if (empty_) return box;
  const KeyCoder& keys = map_->keys();
  const Eigen::Vector3d h = Eigen::Vector3d::Constant(0.5 * keys.resolution());
  box.extend(keys.centre(lo_) - h);
  box.extend(keys.centre(hi_) + h);
  return box;
}

OccupiedVoxels occupiedVoxels(const OccupancyMap& map, std::size_t max_voxels, const Eigen::AlignedBox3d* region) {
  OccupiedVoxels out;
  std::optional<MapTileIterator> it;
  if (region) {
    it.emplace(map, *region);
  } else {
    it.emplace(map);
  }
  out.bounds = it->bounds();
  const KeyCoder& keys = map.keys();
  for (; !it->isPastEnd(); ++*it) {
    const bool all = (*it)->forEachVoxel(it->view(), [&](const octomap::OcTreeKey& k, VoxelClass c, std::size_t) {
      if (c != VoxelClass::kOccupied) return true;
      if (out.centres.size() >= max_voxels) {
        out.truncated = true;
        return false;
      }
      out.centres.push_back(keys.centre(k));
      return true;
    });
    if (!all) break;
  }
  return out;
}

}  // namespace propeml
