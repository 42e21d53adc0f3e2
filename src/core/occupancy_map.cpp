#include "propeml/occupancy_map.h"

#include "propeml/param_table.h"

#include <Eigen/Eigenvalues>
#include <stdexcept>

#include <algorithm>
#include <limits>
#include <optional>
#include <sstream>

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
        const octomap::OcTreeKey k = *coder_.keyOf(pd);  // addressable: checked above
        const std::uint64_t id = keyId(k);
        HitStats& h = hit_stats_[id];
        if (h.last_scan != scan_count_) {
          h.last_scan = scan_count_;
          touched_.push_back({id, k, &h});
        }
        h.add(pd - coder_.centre(k), (sensor_origin - pd) / std::sqrt(range_sq));
      }
      if (params_.one_ray_per_end_voxel) {
        if (!end_keys_.insert(*coder_.keyOf(pd)).second) {  // addressable: checked above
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
    if (const auto plane = t.hits->fit(params_.surface_max_thickness_m, params_.resolution_m)) {
      fresh_planes_[t.id] = *plane;
      plane_updates_.emplace_back(t.id, *plane);
    }
  }
  for (const Touched& t : touched_) {
    if (fresh_planes_.count(t.id)) continue;
    if (const auto plane = extendNeighbourPlane(t.key, *t.hits)) {
      plane_updates_.emplace_back(t.id, *plane);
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

std::optional<SurfacePlane> OccupancyMap::extendNeighbourPlane(const octomap::OcTreeKey& k, const HitStats& h) const {
  // Too few or too spread hits for a plane of their own (a floor voxel that
  // holds a few hits of a LiDAR ring): the surface of a neighbour continues
  // into this voxel if these hits lie on it. Of the planes of its 18 face and
  // edge neighbours (this scan's own fits, else the earlier ones), the one
  // they fit best. A corner's hits fit neither
  // wall's plane: the voxel stays solid. Only writers touch planes_, and
  // writers are serialised: no lock needed here.
  double best = params_.surface_max_thickness_m;
  std::optional<SurfacePlane> found;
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
      SurfacePlane out;
      out.normal = p->normal;
      out.offset_m = static_cast<float>(offset);
      out.oriented = p->oriented;
      found = out;
    }
  }
  return found;
}

Expected<void> OccupancyMap::setVoxel(const Eigen::Vector3d& p, VoxelClass c) {
  // OctoMap 1.9's deleteNode corrupts the tree when a deletion empties a
  // parent (its destructor asserts), so a voxel cannot be made unknown again.
  if (c == VoxelClass::kUnknown) {
    return Expected<void>::failure("setVoxel: a voxel cannot be set to unknown (use clear())");
  }
  const std::optional<octomap::OcTreeKey> key = coder_.keyOf(p);
  if (!key) {
    std::ostringstream os;
    os << "setVoxel: (" << p.x() << ", " << p.y() << ", " << p.z()
       << ") is not finite or outside the addressable map";
    return Expected<void>::failure(os.str());
  }
  const octomap::OcTreeKey& k = *key;
  std::lock_guard<std::mutex> writer(write_mutex_);
  switch (c) {
    case VoxelClass::kUnknown:
      break;  // refused above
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
  return Expected<void>::success();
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

Expected<void> OccupancyMap::writeBinary(const std::string& path) const {
  std::lock_guard<std::mutex> writer(write_mutex_);
  if (!tree_->writeBinaryConst(path)) return Expected<void>::failure(path + ": cannot write the OctoMap binary file");
  return Expected<void>::success();
}

}  // namespace propeml
