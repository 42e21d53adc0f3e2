#include "propeml/occupancy_map.h"

#include "propeml/param_table.h"

#include <Eigen/Eigenvalues>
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
bool WriterPreferringMutex::try_lock() { return pthread_rwlock_trywrlock(&rw_) == 0; }
bool WriterPreferringMutex::try_lock_shared() { return pthread_rwlock_tryrdlock(&rw_) == 0; }

void MapParams::validate() const {
  checkRanges(*this, "map.");  // the ranges of param_table.cpp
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
// Surface planes

void HitStats::add(const Eigen::Vector3d& rel, const Eigen::Vector3d& to_sensor_unit) {
  ++n;
  sum += rel;
  sum_outer.noalias() += rel * rel.transpose();
  sum_view += to_sensor_unit;
  sum_view_outer.noalias() += to_sensor_unit * to_sensor_unit.transpose();
}

bool HitStats::fit(double max_thickness_m, double resolution_m, SurfacePlane& out) const {
  if (n < 5) return false;
  const double inv = 1.0 / double(n);
  const Eigen::Vector3d mean = sum * inv;
  const Eigen::Matrix3d cov = sum_outer * inv - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(cov);
  const Eigen::Vector3d lambda = es.eigenvalues().cwiseMax(0.0);  // ascending
  const double thickness = std::sqrt(lambda[0]);
  const double spread = std::sqrt(lambda[1]);
  // Not a surface: too thick (a corner, rubble), or the hits lie along a line
  // (one LiDAR ring through the voxel: the plane's tilt is undetermined).
  if (thickness > max_thickness_m || spread < 0.05 * resolution_m || thickness > 0.5 * spread) return false;
  Eigen::Vector3d normal = es.eigenvectors().col(0).normalized();
  if (!normal.allFinite()) return false;
  // Orientation: towards the side the hits were seen from. Consistent when
  // the mean of n . v (v: unit vector hit -> sensor) is most of its RMS: the
  // hits were seen from one side. A panel seen from both sides is unoriented.
  const double mean_dot = normal.dot(sum_view) * inv;
  const double rms_dot = std::sqrt(std::max(normal.dot(sum_view_outer * normal) * inv, 0.0));
  if (mean_dot < 0.0) normal = -normal;
  out.normal = normal.cast<float>();
  out.offset_m = static_cast<float>(normal.dot(mean));
  out.oriented = rms_dot > 0.0 && std::abs(mean_dot) >= 0.5 * rms_dot;
  return true;
}

double HitStats::rmsDistance(const Eigen::Vector3d& normal, double offset) const {
  if (n == 0) return std::numeric_limits<double>::infinity();
  const double ms = (normal.dot(sum_outer * normal) - 2.0 * offset * normal.dot(sum)) / double(n) + offset * offset;
  return std::sqrt(std::max(ms, 0.0));
}

const SurfacePlane* MapReadView::surfaceOf(const octomap::OcTreeKey& k) const {
  if (!planes_) return nullptr;
  const auto it = planes_->find(keyId(k));
  return it == planes_->end() ? nullptr : &it->second;
}

double MapReadView::signedDistance(const octomap::OcTreeKey& k, const SurfacePlane& s, const Eigen::Vector3d& from,
                                   const Eigen::Vector3d& dir, double t) const {
  return s.normal.cast<double>().dot(from + t * dir - coder_.centre(k)) - double(s.offset_m);
}

double MapReadView::obstacleEntry(const octomap::OcTreeKey& k, const Eigen::Vector3d& from,
                                  const Eigen::Vector3d& dir, double t0, double t1) const {
  const SurfacePlane* s = surfaceOf(k);
  if (!s) return t0;
  constexpr double kNone = std::numeric_limits<double>::infinity();
  const double s0 = signedDistance(k, *s, from, dir, t0);
  const double s1 = signedDistance(k, *s, from, dir, t1);
  auto crossing = [&] { return s0 == s1 ? t0 : t0 + (t1 - t0) * s0 / (s0 - s1); };
  if (s->oriented) {
    if (s0 < 0.0) return t0;
    return s1 < 0.0 ? crossing() : kNone;
  }
  return (s0 <= 0.0) != (s1 <= 0.0) || s0 == 0.0 ? crossing() : kNone;
}

double MapReadView::airEntry(const octomap::OcTreeKey& k, const Eigen::Vector3d& from, const Eigen::Vector3d& dir,
                             double t0, double t1) const {
  const SurfacePlane* s = surfaceOf(k);
  constexpr double kNone = std::numeric_limits<double>::infinity();
  if (!s) return kNone;
  if (!s->oriented) return t0;  // only the plane itself is solid
  const double s0 = signedDistance(k, *s, from, dir, t0);
  if (s0 >= 0.0) return t0;
  const double s1 = signedDistance(k, *s, from, dir, t1);
  return s1 > 0.0 ? t0 + (t1 - t0) * s0 / (s0 - s1) : kNone;
}

bool MapReadView::insideObstacle(const Eigen::Vector3d& p) {
  octomap::OcTreeKey k;
  if (!coder_.keyOf(p, k) || cursor_.get(k) != VoxelClass::kOccupied) return false;
  const SurfacePlane* s = surfaceOf(k);
  if (!s) return true;
  return s->oriented && signedDistance(k, *s, p, Eigen::Vector3d::Zero(), 0.0) < 0.0;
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

ClassTally MapReadView::tally(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double end_clearance_m) {
  // Accumulate runs of one class: the tally arrays are touched only where
  // the class changes, so the per-voxel work is one well-predicted compare
  // (a switch per voxel mispredicts at every wall; an array indexed per
  // voxel chains each step on a store-to-load round trip).
  ClassTally t;
  VoxelClass run_class = VoxelClass::kUnknown;
  int run_count = 0;
  double run_start = 0.0, run_end = 0.0;
  const double length = (to - from).norm();
  const Eigen::Vector3d dir = length > 0.0 ? Eigen::Vector3d((to - from) / length) : Eigen::Vector3d::UnitX();
  traverse(from, to, [&](const octomap::OcTreeKey& k, VoxelClass c, double t0, double t1) {
    // A surface voxel the segment does not meet is air for this segment.
    if (planes_ && (c == VoxelClass::kOccupied || c == VoxelClass::kMaybeOccupied) &&
        obstacleEntry(k, from, dir, t0, t1) == std::numeric_limits<double>::infinity()) {
      c = VoxelClass::kFree;
    } else if (c == VoxelClass::kUnknown && (t1 <= end_clearance_m || t0 >= length - end_clearance_m)) {
      c = VoxelClass::kFree;  // beside an antenna: air
    }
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
  touched_.clear();
  ++scan_count_;
  for (const Eigen::Vector3f& p : points) {
    const Eigen::Vector3d pd = p.cast<double>();
    if (!pd.allFinite()) {
      ++st.dropped_nonfinite;
    } else if (!coder_.addressable(pd)) {
      ++st.dropped_out_of_bounds;
    } else {
      const double range_sq = (pd - sensor_origin).squaredNorm();
      if (range_sq > max_range_sq) {
        ++st.beyond_max_range;
      } else if (params_.surface_planes && range_sq > 0.0) {
        // A hit: its position inside its voxel feeds the voxel's surface plane.
        octomap::OcTreeKey k;
        coder_.keyOf(pd, k);
        const std::uint64_t id = keyId(k);
        HitStats& h = hit_stats_[id];
        if (h.last_scan != scan_count_) {
          h.last_scan = scan_count_;
          touched_.push_back({id, k, &h});
        }
        h.add(pd - coder_.centre(k), (sensor_origin - pd) / std::sqrt(range_sq));
      }
      if (params_.one_ray_per_end_voxel) {
        octomap::OcTreeKey k;
        coder_.keyOf(pd, k);
        if (!end_keys_.insert(k).second) {
          ++st.rays_merged;
          continue;
        }
      }
      if (range_sq < 1e-6) {
        // Within 1 mm of the origin: a ray of length 0, ending in the origin's
        // voxel. OctoMap's computeRayKeys divides by the float ray length: a
        // point 1e-29 m across a voxel border from the origin (length 0 in
        // float) walked its ray buffer off the end (heap overflow, fuzzing).
        cloud_.push_back(float(sensor_origin.x()), float(sensor_origin.y()), float(sensor_origin.z()));
      } else {
        cloud_.push_back(p.x(), p.y(), p.z());
      }
    }
  }
  st.points_used = cloud_.size() + st.rays_merged;
  if (cloud_.size() == 0) return st;
  plane_updates_.clear();
  plane_removals_.clear();
  // Own planes first, then the voxels without one try their neighbours'
  // (this scan's new planes included).
  fresh_planes_.clear();
  for (const Touched& t : touched_) {
    SurfacePlane plane;
    if (t.hits->fit(params_.surface_max_thickness_m, params_.resolution_m, plane)) {
      fresh_planes_[t.id] = plane;
      plane_updates_.emplace_back(t.id, plane);
    }
  }
  for (const Touched& t : touched_) {
    if (fresh_planes_.count(t.id)) continue;
    SurfacePlane plane;
    if (extendNeighbourPlane(t.key, *t.hits, plane)) {
      plane_updates_.emplace_back(t.id, plane);
    } else {
      plane_removals_.push_back(t.id);
    }
  }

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
  for (const auto& [id, plane] : plane_updates_) planes_[id] = plane;
  for (const std::uint64_t id : plane_removals_) planes_.erase(id);
  return st;
}

namespace {
/// The neighbours whose planes may continue into a voxel: its 6 faces and 12 edges.
constexpr int kNeighbourOffsets[18][3] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},  {0, -1, 0}, {0, 0, 1},   {0, 0, -1},
                                          {1, 1, 0},  {1, -1, 0}, {-1, 1, 0}, {-1, -1, 0}, {1, 0, 1},  {1, 0, -1},
                                          {-1, 0, 1}, {-1, 0, -1}, {0, 1, 1}, {0, 1, -1}, {0, -1, 1}, {0, -1, -1}};
}  // namespace

bool OccupancyMap::extendNeighbourPlane(const octomap::OcTreeKey& k, const HitStats& h, SurfacePlane& out) const {
  // Too few or too spread hits for a plane of their own (a floor voxel that
  // holds a few hits of a LiDAR ring): the surface of a neighbour continues
  // into this voxel if these hits lie on it. Of the planes of its 18 face and
  // edge neighbours (this scan's own fits, else the earlier ones), the one
  // they fit best. A corner's hits fit neither
  // wall's plane: the voxel stays solid. Only writers touch planes_, and
  // writers are serialised: no lock needed here.
  double best = params_.surface_max_thickness_m;
  bool found = false;
  for (const auto& d : kNeighbourOffsets) {
    const int dx = d[0], dy = d[1], dz = d[2];
    const octomap::OcTreeKey nk(static_cast<octomap::key_type>(k[0] + dx), static_cast<octomap::key_type>(k[1] + dy),
                                static_cast<octomap::key_type>(k[2] + dz));
    const std::uint64_t nid = keyId(nk);
    const SurfacePlane* p = nullptr;
    const auto fresh = fresh_planes_.find(nid);
    if (fresh != fresh_planes_.end()) {
      p = &fresh->second;
    } else {
      const auto it = planes_.find(nid);
      if (it != planes_.end()) p = &it->second;
    }
    if (!p) continue;
    const Eigen::Vector3d n = p->normal.cast<double>();
    const Eigen::Vector3d delta = params_.resolution_m * Eigen::Vector3d(dx, dy, dz);  // centre(nk) - centre(k)
    const double offset = double(p->offset_m) + n.dot(delta);
    const double rms = h.rmsDistance(n, offset);
    if (rms <= best) {
      best = rms;
      out.normal = p->normal;
      out.offset_m = static_cast<float>(offset);
      out.oriented = p->oriented;
      found = true;
    }
  }
  return found;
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
  hit_stats_.erase(keyId(k));  // a voxel set by hand has no surface: solid or free throughout
  std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
  grid_.set(k, c);
  planes_.erase(keyId(k));
  return true;
}

void OccupancyMap::clear() {
  std::lock_guard<std::mutex> writer(write_mutex_);
  tree_->clear();
  hit_stats_.clear();
  std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
  grid_.clear();
  planes_.clear();
}

HitStats OccupancyMap::hitStatsOf(const octomap::OcTreeKey& k) const {
  std::lock_guard<std::mutex> writer(write_mutex_);
  const auto it = hit_stats_.find(keyId(k));
  return it == hit_stats_.end() ? HitStats() : it->second;
}

std::size_t OccupancyMap::numSurfacePlanes() const {
  std::shared_lock<WriterPreferringMutex> lock(grid_mutex_);
  return planes_.size();
}

std::size_t OccupancyMap::numKnownVoxels() const {
  std::shared_lock<WriterPreferringMutex> lock(grid_mutex_);
  return grid_.numKnown();
}

bool OccupancyMap::writeBinary(const std::string& path) const {
  std::lock_guard<std::mutex> writer(write_mutex_);
  return tree_->writeBinaryConst(path);
}

}  // namespace propeml
