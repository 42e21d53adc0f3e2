#include "propeml/occupancy_map.h"

#include <stdexcept>

#include <algorithm>
#include <limits>

namespace propeml {

const char* toString(VoxelClass c) {
  switch (c) {
    case VoxelClass::kUnknown:
      return "unknown";
    case VoxelClass::kFree:
      return "free";
    case VoxelClass::kMaybeOccupied:
      return "maybe_occupied";
    case VoxelClass::kOccupied:
      return "occupied";
  }
  return "invalid";
}

namespace {
void requireOpen(const char* key, double v, double lo, double hi) {
  if (!(v > lo && v < hi)) {
    throw paramError(std::string("map.") + key, v,
                     "must be in (" + std::to_string(lo) + ", " + std::to_string(hi) + ")");
  }
}
}  // namespace

WriterPreferringMutex::WriterPreferringMutex() {
  pthread_rwlockattr_t attr;
  pthread_rwlockattr_init(&attr);
  pthread_rwlockattr_setkind_np(&attr, PTHREAD_RWLOCK_PREFER_WRITER_NONRECURSIVE_NP);
  if (pthread_rwlock_init(&rw_, &attr) != 0) throw std::runtime_error("pthread_rwlock_init failed");
  pthread_rwlockattr_destroy(&attr);
}
WriterPreferringMutex::~WriterPreferringMutex() { pthread_rwlock_destroy(&rw_); }
void WriterPreferringMutex::lock() { pthread_rwlock_wrlock(&rw_); }
void WriterPreferringMutex::unlock() { pthread_rwlock_unlock(&rw_); }
void WriterPreferringMutex::lock_shared() { pthread_rwlock_rdlock(&rw_); }
void WriterPreferringMutex::unlock_shared() { pthread_rwlock_unlock(&rw_); }

void MapParams::validate() const {
  if (!(resolution_m >= 0.2 && resolution_m <= 1.5)) {
    throw paramError("map.resolution_m", resolution_m, "must be in [0.2, 1.5] m");
  }
  requireOpen("prob_hit", prob_hit, 0.5, 1.0);
  requireOpen("prob_miss", prob_miss, 0.0, 0.5);
  requireOpen("clamping_min", clamping_min, 0.0, 0.5);
  requireOpen("clamping_max", clamping_max, 0.5, 1.0);
  if (!(max_range_m > 0.0 && max_range_m <= 1000.0)) {
    throw paramError("map.max_range_m", max_range_m, "must be in (0, 1000] m");
  }
  requireOpen("free_threshold", free_threshold, 0.0, 1.0);
  requireOpen("occupied_threshold", occupied_threshold, 0.0, 1.0);
  if (!(free_threshold < occupied_threshold)) {
    throw paramError("map.free_threshold", free_threshold,
                     "must be below map.occupied_threshold = " + std::to_string(occupied_threshold));
  }
  if (free_threshold < clamping_min) {
    throw paramError("map.free_threshold", free_threshold,
                     "must be >= map.clamping_min = " + std::to_string(clamping_min) +
                         " (otherwise no voxel can ever be free)");
  }
  if (occupied_threshold > clamping_max) {
    throw paramError("map.occupied_threshold", occupied_threshold,
                     "must be <= map.clamping_max = " + std::to_string(clamping_max) +
                         " (otherwise no voxel can ever be occupied)");
  }
}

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

// ---------------------------------------------------------------------------
// MapReadView

VoxelClass MapReadView::classAt(const Eigen::Vector3d& p) {
  octomap::OcTreeKey k;
  return coder_.keyOf(p, k) ? cursor_.get(k) : VoxelClass::kUnknown;
}

ClassTally MapReadView::tally(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  // Accumulate runs of one class: the tally arrays are touched only where
  // the class changes, so the per-voxel work is one well-predicted compare
  // (a switch per voxel mispredicts at every wall; an array indexed per
  // voxel chains each step on a store-to-load round trip).
  ClassTally t;
  VoxelClass run_class = VoxelClass::kUnknown;
  int run_count = 0;
  double run_start = 0.0, run_end = 0.0;
  traverse(from, to, [&](const octomap::OcTreeKey&, VoxelClass c, double t0, double t1) {
    if (c != run_class) {
      t.count[static_cast<std::size_t>(run_class)] += run_count;
      t.length_m[static_cast<std::size_t>(run_class)] += run_end - run_start;
      run_class = c;
      run_count = 0;
      run_start = t0;
    }
    ++run_count;
    run_end = t1;
    return true;
  });
  t.count[static_cast<std::size_t>(run_class)] += run_count;
  t.length_m[static_cast<std::size_t>(run_class)] += run_end - run_start;
  return t;
}

// ---------------------------------------------------------------------------
// OccupancyMap

namespace {
const MapParams& validated(const MapParams& p) {
  p.validate();
  return p;
}
}  // namespace

OccupancyMap::OccupancyMap(const MapParams& params) : params_(validated(params)), coder_(params_.resolution_m) {
  free_log_odds_ = octomap::logodds(params_.free_threshold);
  occupied_log_odds_ = octomap::logodds(params_.occupied_threshold);
  tree_ = std::make_unique<octomap::OcTree>(params_.resolution_m);
  tree_->setProbHit(params_.prob_hit);
  tree_->setProbMiss(params_.prob_miss);
  tree_->setClampingThresMin(params_.clamping_min);
  tree_->setClampingThresMax(params_.clamping_max);
  tree_->setOccupancyThres(params_.occupied_threshold);
}

OccupancyMap::~OccupancyMap() = default;

Expected<ScanStats> OccupancyMap::insertScan(const Eigen::Vector3d& sensor_origin,
                                             const std::vector<Eigen::Vector3f>& points) {
  if (!coder_.addressable(sensor_origin)) {
    return Expected<ScanStats>::failure(
        "sensor origin (" + std::to_string(sensor_origin.x()) + ", " + std::to_string(sensor_origin.y()) + ", " +
        std::to_string(sensor_origin.z()) + ") is not finite or outside the addressable map");
  }
  std::lock_guard<std::mutex> writer(write_mutex_);
  ScanStats st;
  st.points_in = points.size();
  cloud_.clear();
  cloud_.reserve(points.size());
  const double max_range_sq = params_.max_range_m * params_.max_range_m;
  end_keys_.clear();
  for (const Eigen::Vector3f& p : points) {
    const Eigen::Vector3d pd = p.cast<double>();
    if (!pd.allFinite()) {
      ++st.dropped_nonfinite;
    } else if (!coder_.addressable(pd)) {
      ++st.dropped_out_of_bounds;
    } else {
      if ((pd - sensor_origin).squaredNorm() > max_range_sq) ++st.beyond_max_range;
      if (params_.one_ray_per_end_voxel) {
        octomap::OcTreeKey k;
        coder_.keyOf(pd, k);
        if (!end_keys_.insert(k).second) {
          ++st.rays_merged;
          continue;
        }
      }
      cloud_.push_back(p.x(), p.y(), p.z());
    }
  }
  st.points_used = cloud_.size() + st.rays_merged;
  if (cloud_.size() == 0) return st;

  const octomap::point3d origin(static_cast<float>(sensor_origin.x()), static_cast<float>(sensor_origin.y()),
                                static_cast<float>(sensor_origin.z()));
  free_keys_.clear();
  hit_keys_.clear();
  // The same work as OcTree::insertPointCloud (computeUpdate + updateNode per
  // key), keeping the updated nodes' log-odds for the class cache.
  tree_->computeUpdate(cloud_, origin, free_keys_, hit_keys_, params_.max_range_m);
  updates_.clear();
  updates_.reserve(free_keys_.size() + hit_keys_.size());
  for (const octomap::OcTreeKey& k : free_keys_) {
    const octomap::OcTreeNode* n = tree_->updateNode(k, false, false);
    updates_.push_back({k, classify(n->getLogOdds())});
  }
  for (const octomap::OcTreeKey& k : hit_keys_) {
    const octomap::OcTreeNode* n = tree_->updateNode(k, true, false);
    updates_.push_back({k, classify(n->getLogOdds())});
  }
  st.voxels_updated = updates_.size();
  std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
  for (const Update& u : updates_) grid_.set(u.key, u.cls);
  return st;
}

bool OccupancyMap::setVoxel(const Eigen::Vector3d& p, VoxelClass c) {
  octomap::OcTreeKey k;
  // OctoMap 1.9's deleteNode corrupts the tree when a deletion empties a
  // parent (its destructor asserts), so a voxel cannot be made unknown again.
  if (c == VoxelClass::kUnknown || !coder_.keyOf(p, k)) return false;
  std::lock_guard<std::mutex> writer(write_mutex_);
  switch (c) {
    case VoxelClass::kUnknown:
      return false;
    case VoxelClass::kFree:
      tree_->setNodeValue(k, octomap::logodds(params_.clamping_min));
      break;
    case VoxelClass::kMaybeOccupied:
      tree_->setNodeValue(k, 0.5f * (free_log_odds_ + occupied_log_odds_));
      break;
    case VoxelClass::kOccupied:
      tree_->setNodeValue(k, octomap::logodds(params_.clamping_max));
      break;
  }
  std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
  grid_.set(k, c);
  return true;
}

void OccupancyMap::clear() {
  std::lock_guard<std::mutex> writer(write_mutex_);
  tree_->clear();
  std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
  grid_.clear();
}

std::size_t OccupancyMap::numKnownVoxels() const {
  std::shared_lock<WriterPreferringMutex> lock(grid_mutex_);
  return grid_.numKnown();
}

Eigen::AlignedBox3d OccupancyMap::knownBounds() const {
  std::shared_lock<WriterPreferringMutex> lock(grid_mutex_);
  Eigen::AlignedBox3d box;  // empty
  if (grid_.numKnown() == 0) return box;
  const double h = 0.5 * params_.resolution_m;
  box.extend(coder_.centre(grid_.minKey()) - Eigen::Vector3d::Constant(h));
  box.extend(coder_.centre(grid_.maxKey()) + Eigen::Vector3d::Constant(h));
  return box;
}

bool OccupancyMap::writeBinary(const std::string& path) const {
  std::lock_guard<std::mutex> writer(write_mutex_);
  return tree_->writeBinaryConst(path);
}

}  // namespace propeml
