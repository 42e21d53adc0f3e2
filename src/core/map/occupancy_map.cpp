#include "propeml/map/occupancy_map.h"

#include "propeml/common/param_table.h"

#include <Eigen/Eigenvalues>
#include <future>
#include <stdexcept>
#include <system_error>

#include <algorithm>
#include <atomic>
#include <array>
#include <limits>
#include <optional>
#include <sstream>
#include <unordered_set>

namespace propeml {


template <>
const ParamTable<MapParams>& paramTable<MapParams>() {
  using P = MapParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"resolution_m", &P::resolution_m, R::closed(0.2, 1.5), "m", "Voxel edge", ""},
      {"prob_hit", &P::prob_hit, R::open(0.5, 1.0), "", "Occupancy probability of a scan end point's voxel", ""},
      {"prob_miss", &P::prob_miss, R::open(0.0, 0.5), "", "... of a voxel a ray passes through", ""},
      {"clamping_min", &P::clamping_min, R::open(0.0, 0.5), "", "Log-odds clamping bounds, as probabilities", ""},
      {"clamping_max", &P::clamping_max, R::open(0.5, 1.0), "", "", ""},
      {"max_range_m", &P::max_range_m, R::leftOpen(0.0, 1000.0), "m",
       "Longer rays clear free space up to here and mark nothing", ""},
      {"free_threshold", &P::free_threshold, R::open(0.0, 1.0), "",
       "p <= this: free (>= clamping_min, < occupied_threshold)", ""},
      {"occupied_threshold", &P::occupied_threshold, R::open(0.0, 1.0), "",
       "p >= this: occupied, between: maybe occupied (<= clamping_max)", ""},
      {"one_ray_per_end_voxel", &P::one_ray_per_end_voxel, R::any(), "",
       "Cast one ray per end voxel instead of per point (dense LiDARs: several x faster; every hit kept, a few free "
       "voxels miss an update). See README \"Speed\".",
       ""},
      {"surface_planes", &P::surface_planes, R::any(), "",
       "A plane fitted to each voxel's LiDAR hits: a line of sight is blocked only where it meets the surface "
       "(antennas near floors, walls, ceilings); off: every occupied voxel is solid. See docs/propem.md \"Surfaces "
       "inside voxels\"",
       ""},
      {"surface_max_thickness_m", &P::surface_max_thickness_m, R::closed(0.005, 1.0), "m",
       "Hits farther than this (RMS) from their fitted plane are no surface: the voxel stays solid", ""},
      {"integration_threads", &P::integration_threads, R::closed(1, 2), "",
       "Threads of one scan's integration: 2 fits the surface planes beside the ray casting (the same map)", ""},
  };
  return t;
}

void MapParams::validate() const {
  checkRanges(*this, "map.");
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

namespace {
/// Map versions, unique across the process's maps (OccupancyMap::version).
std::uint64_t nextMapVersion() {
  static std::atomic<std::uint64_t> next{1};
  return next.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

OccupancyMap::OccupancyMap(const MapParams& params)
    : params_(validated(params)), coder_(params_.resolution_m), version_(nextMapVersion()) {
  free_log_odds_ = octomap::logodds(params_.free_threshold);
  occupied_log_odds_ = octomap::logodds(params_.occupied_threshold);
  // The same float values as OcTree's setClampingThresMin/Max, setProbHit/Miss.
  clamp_min_ = octomap::logodds(params_.clamping_min);
  clamp_max_ = octomap::logodds(params_.clamping_max);
  hit_log_odds_ = octomap::logodds(params_.prob_hit);
  miss_log_odds_ = octomap::logodds(params_.prob_miss);
}

OccupancyMap::~OccupancyMap() = default;

void OccupancyMap::apply(LogOddsVoxel& v, const octomap::OcTreeKey& k, float delta,
                         std::vector<Update>& updates) const {
  float& lo = v.log_odds;
  const VoxelClass before = classOf(lo);
  lo = updated(lo, delta);
  const VoxelClass after = classify(lo);
  if (after != before) updates.push_back({k, after});
}

namespace {

/// p rounded to float. Out of line on purpose: inlined, GCC 12.2's SLP
/// vectoriser (-O2 and -O3) dropped the rounding, and the rays started from
/// the double origin (a ray of 15.000000000000002 m crossed another voxel
/// than OctoMap's from 15 m; the test against insertPointCloud caught it).
[[gnu::noinline]] octomap::point3d floatPoint(const Eigen::Vector3d& p) {
  return octomap::point3d(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
}

/// OcTreeBaseImpl::coordToKeyChecked for a float point (the same formula).
bool keyOfPoint(const KeyCoder& coder, const octomap::point3d& p, octomap::OcTreeKey* key) {
  const std::optional<octomap::OcTreeKey> k = coder.keyOf(Eigen::Vector3d(p.x(), p.y(), p.z()));
  if (!k) return false;
  *key = *k;
  return true;
}

/// The voxels OcTreeBaseImpl::computeRayKeys(origin, end) returns, in its
/// order and with its arithmetic (Amanatides & Woo in float / double as
/// OctoMap 1.9 does it), so that a scan updates exactly the voxels
/// insertPointCloud updates: visit(key) for the origin's voxel and every
/// voxel crossed, the end voxel excluded. Nothing if the end is not
/// addressable or lies in the origin's voxel.
template <class Visit>
void castRayKeys(const KeyCoder& coder, const octomap::point3d& origin, const octomap::OcTreeKey& key_origin,
                 const octomap::point3d& end, Visit&& visit) {
  octomap::OcTreeKey key_end;
  if (!keyOfPoint(coder, end, &key_end)) return;
  if (key_origin == key_end) return;
  visit(key_origin);
  octomap::point3d direction = end - origin;
  const float length = static_cast<float>(direction.norm());
  direction /= length;
  const double resolution = coder.resolution();
  // Per axis: the step, the ray parameter of the next voxel border and the
  // parameter per voxel (OctoMap's tMax and tDelta), in scalars: arrays
  // indexed by the axis kept the loop waiting on memory.
  int step[3];
  double t_max[3], t_delta[3];
  for (unsigned i = 0; i < 3; ++i) {
    if (direction(i) > 0.0) {
      step[i] = 1;
    } else if (direction(i) < 0.0) {
      step[i] = -1;
    } else {
      step[i] = 0;
    }
    if (step[i] != 0) {
      double border = (double(int(key_origin[i]) - kKeyCentre) + 0.5) * resolution;  // keyToCoord
      border += static_cast<float>(step[i] * resolution * 0.5);
      t_max[i] = (border - origin(i)) / direction(i);
      t_delta[i] = resolution / std::fabs(direction(i));
    } else {
      t_max[i] = std::numeric_limits<double>::max();
      t_delta[i] = std::numeric_limits<double>::max();
    }
  }
  const int sx = step[0], sy = step[1], sz = step[2];
  const double dx = t_delta[0], dy = t_delta[1], dz = t_delta[2];
  double tx = t_max[0], ty = t_max[1], tz = t_max[2];
  int kx = key_origin[0], ky = key_origin[1], kz = key_origin[2];
  const int ex = key_end[0], ey = key_end[1], ez = key_end[2];
  const double len = length;
  for (;;) {
    // The axis of the smallest t_max, ties as OctoMap breaks them.
    if (tx < ty) {
      if (tx < tz) {
        kx += sx;
        tx += dx;
      } else {
        kz += sz;
        tz += dz;
      }
    } else if (ty < tz) {
      ky += sy;
      ty += dy;
    } else {
      kz += sz;
      tz += dz;
    }
    if (kx == ex && ky == ey && kz == ez) return;
    // Past the end point without meeting its voxel (rounding): stop, as OctoMap does.
    if (std::min(std::min(tx, ty), tz) > len) return;
    visit(octomap::OcTreeKey(static_cast<octomap::key_type>(kx), static_cast<octomap::key_type>(ky),
                             static_cast<octomap::key_type>(kz)));
  }
}

/// Calls block(bx, by, bz) for the blocks (BlockGrid's 16^3 voxels, block
/// coordinates: key >> kBlockBits) that the ray origin -> end passes
/// through, as castRayKeys parametrises it (t along the float direction,
/// the c-th voxel border of axis i at t_max[i] + c t_delta[i]), a block at
/// a time: a superset of the blocks of the voxels castRayKeys visits. Where
/// two or three axes leave the block within kTie of each other (castRayKeys'
/// order there rests on rounding), the blocks of either order are called
/// too; a block is entered while its entry lies within the ray (t <= length
/// + kTie: castRayKeys visits a voxel only if it leaves it by then). Blocks
/// may repeat. Nothing if the end is not addressable or in the origin's voxel.
template <class Block>
void castRayBlocks(const KeyCoder& coder, const octomap::point3d& origin, const octomap::OcTreeKey& key_origin,
                   const octomap::point3d& end, Block&& block) {
  octomap::OcTreeKey key_end;
  if (!keyOfPoint(coder, end, &key_end)) return;
  if (key_origin == key_end) return;
  constexpr int kBits = BlockGrid<LogOddsVoxel>::kBlockBits;
  constexpr int kMask = (1 << kBits) - 1;
  constexpr int kMaxBlock = (1 << (16 - kBits)) - 1;  // 16-bit keys
  auto call = [&block](int x, int y, int z) {
    if (x >= 0 && y >= 0 && z >= 0 && x <= kMaxBlock && y <= kMaxBlock && z <= kMaxBlock) block(x, y, z);
  };
  {
    // A short ray: castRayKeys' keys go from the origin's to the end's, axis
    // by axis (a voxel further where rounding takes it past the end), so
    // where that box, a voxel wider, holds one block or two side by side,
    // those are the blocks: no walk.
    int lo[3], hi[3], blocks = 1;
    for (int i = 0; i < 3; ++i) {
      lo[i] = (std::min<int>(key_origin[i], key_end[i]) - 1) >> kBits;
      hi[i] = (std::max<int>(key_origin[i], key_end[i]) + 1) >> kBits;
      blocks *= hi[i] - lo[i] + 1;
    }
    if (blocks <= 2) {
      for (int x = lo[0]; x <= hi[0]; ++x) {
        for (int y = lo[1]; y <= hi[1]; ++y) {
          for (int z = lo[2]; z <= hi[2]; ++z) call(x, y, z);
        }
      }
      return;
    }
  }
  octomap::point3d direction = end - origin;
  const float length = static_cast<float>(direction.norm());
  direction /= length;
  const double resolution = coder.resolution();
  constexpr double kTie = 1e-6;  // [m of t]: castRayKeys' sums drift by ~1e-11 over a ray
  int step[3], voxel[3], b[3];
  double t_max[3], t_delta[3];
  long crossed[3] = {0, 0, 0};
  for (unsigned i = 0; i < 3; ++i) {  // castRayKeys' set-up, the same arithmetic (kept apart: its loop is the hot one)
    step[i] = direction(i) > 0.0 ? 1 : direction(i) < 0.0 ? -1 : 0;
    if (step[i] != 0) {
      double border = (double(int(key_origin[i]) - kKeyCentre) + 0.5) * resolution;
      border += static_cast<float>(step[i] * resolution * 0.5);
      t_max[i] = (border - origin(i)) / direction(i);
      t_delta[i] = resolution / std::fabs(direction(i));
    } else {
      t_max[i] = std::numeric_limits<double>::infinity();
      t_delta[i] = std::numeric_limits<double>::infinity();
    }
    voxel[i] = int(key_origin[i]);
    b[i] = voxel[i] >> kBits;
  }
  const double len = length;
  call(b[0], b[1], b[2]);
  // (a bound on the steps: every step leaves a block along the ray)
  const int max_steps = 3 * (int(len / (resolution * (kMask + 1))) + 2);
  for (int n = 0; n < max_steps; ++n) {
    double t_exit[3];
    int to_border[3] = {0, 0, 0};
    for (int i = 0; i < 3; ++i) {
      if (step[i] == 0) {
        t_exit[i] = std::numeric_limits<double>::infinity();
        continue;
      }
      to_border[i] = step[i] > 0 ? kMask + 1 - (voxel[i] & kMask) : (voxel[i] & kMask) + 1;
      t_exit[i] = t_max[i] + double(crossed[i] + to_border[i] - 1) * t_delta[i];
    }
    const double t_min = std::min(std::min(t_exit[0], t_exit[1]), t_exit[2]);
    if (!(t_min <= len + kTie)) return;  // the ray ends in this block (NaN: no walk)
    int tied = 0;
    for (int i = 0; i < 3; ++i) tied |= (step[i] != 0 && t_exit[i] <= t_min + kTie) << i;
    // two or three axes at once: the blocks on the way of every order
    for (int sub = (tied - 1) & tied; sub > 0; sub = (sub - 1) & tied) {
      call(b[0] + ((sub & 1) ? step[0] : 0), b[1] + ((sub & 2) ? step[1] : 0), b[2] + ((sub & 4) ? step[2] : 0));
    }
    for (int i = 0; i < 3; ++i) {
      if (!(tied & (1 << i))) continue;
      crossed[i] += to_border[i];
      voxel[i] += step[i] * to_border[i];
      b[i] += step[i];
    }
    call(b[0], b[1], b[2]);
  }
}

/// The distinct blocks of one scan (block coordinates), flags in a dense
/// box around the origin's block (a hash set past it).
class BlockSet {
 public:
  BlockSet(const std::array<int, 3>& centre, int radius) : side_(2 * radius + 1) {
    for (int i = 0; i < 3; ++i) low_[i] = centre[i] - radius;
    const long cells = long(side_) * side_ * side_;
    if (cells <= kMaxDense) seen_.assign(std::size_t(cells), 0);
  }
  void add(int x, int y, int z) {
    const int u = x - low_[0], v = y - low_[1], w = z - low_[2];
    const std::uint64_t id = std::uint64_t(x) | (std::uint64_t(y) << 16) | (std::uint64_t(z) << 32);
    if (!seen_.empty() && u >= 0 && v >= 0 && w >= 0 && u < side_ && v < side_ && w < side_) {
      std::uint8_t& f = seen_[(std::size_t(w) * side_ + std::size_t(v)) * side_ + std::size_t(u)];
      if (!f) {
        f = 1;
        ids_.push_back(id);
      }
    } else if (other_.insert(id).second) {
      ids_.push_back(id);
    }
  }
  OccupancyMap::BlockIds sorted() && {
    std::sort(ids_.begin(), ids_.end());
    ids_.shrink_to_fit();
    return std::move(ids_);
  }
  /// The box's radius [blocks] for the rays of a map's scans (max range and a margin).
  static int radiusFor(const MapParams& p) {
    return int(std::ceil(p.max_range_m / (p.resolution_m * (1 << BlockGrid<LogOddsVoxel>::kBlockBits)))) + 2;
  }
  /// The block coordinates of key k.
  static std::array<int, 3> of(const octomap::OcTreeKey& k) {
    constexpr int b = BlockGrid<LogOddsVoxel>::kBlockBits;
    return {int(k[0] >> b), int(k[1] >> b), int(k[2] >> b)};
  }

 private:
  static constexpr long kMaxDense = 1L << 22;  // 4 MB of flags
  int side_;
  int low_[3];
  std::vector<std::uint8_t> seen_;
  std::unordered_set<std::uint64_t> other_;
  OccupancyMap::BlockIds ids_;
};

}  // namespace

/// The log-odds voxels one integration may update: only those of the gate's
/// blocks (all without a gate), recording the blocks visited. Remembers the
/// last block, so most steps of a ray skip the hash lookups. A gate's
/// blocks that exist are only looked up (a replay's threads share the grid).
class OccupancyMap::GatedCursor {
 public:
  using Grid = BlockGrid<LogOddsVoxel>;
  GatedCursor(Grid& grid, const std::unordered_set<std::uint64_t>* only, BlockSet* seen)
      : grid_(&grid), only_(only), seen_(seen) {}
  /// Voxel k (created with its block), or nullptr if outside the gate.
  LogOddsVoxel* at(const octomap::OcTreeKey& k) {
    const std::uint64_t id = Grid::blockId(k);
    if (id != id_) {
      id_ = id;
      if (seen_) {
        const std::array<int, 3> b = BlockSet::of(k);
        seen_->add(b[0], b[1], b[2]);
      }
      block_ = only_ && !only_->count(id) ? nullptr : &grid_->blockOf(k);
    }
    return block_ ? &(*block_)[Grid::localIndex(k)] : nullptr;
  }

 private:
  Grid* grid_;
  const std::unordered_set<std::uint64_t>* only_;
  BlockSet* seen_;
  std::uint64_t id_ = ~std::uint64_t{0};
  Grid::Block* block_ = nullptr;
};

namespace {

/// Sorted, each once, and no more capacity than that: a scan's visits (one
/// id per block change of every ray, megabytes) shrink to its blocks (a few
/// kilobytes), which a ScanStore keeps per scan and counts by size.
void sortUnique(OccupancyMap::BlockIds* ids) {
  std::sort(ids->begin(), ids->end());
  ids->erase(std::unique(ids->begin(), ids->end()), ids->end());
  ids->shrink_to_fit();
}

}  // namespace

Expected<octomap::OcTreeKey> OccupancyMap::originKey(const Eigen::Vector3d& sensor_origin) const {
  if (!coder_.addressable(sensor_origin)) {
    return Expected<octomap::OcTreeKey>::failure(
        "sensor origin (" + std::to_string(sensor_origin.x()) + ", " + std::to_string(sensor_origin.y()) + ", " +
        std::to_string(sensor_origin.z()) + ") is not finite or outside the addressable map");
  }
  // OctoMap takes the origin as a float point; so do the rays here.
  octomap::OcTreeKey key_origin;
  if (!keyOfPoint(coder_, floatPoint(sensor_origin), &key_origin)) {
    return Expected<octomap::OcTreeKey>::failure("sensor origin is outside the addressable map once rounded to float");
  }
  return key_origin;
}

Expected<ScanStats> OccupancyMap::insertScan(const Eigen::Vector3d& sensor_origin,
                                             const std::vector<Eigen::Vector3f>& points) {
  return insertScan(sensor_origin, points, nullptr);
}

Expected<ScanStats> OccupancyMap::insertScan(const Eigen::Vector3d& sensor_origin,
                                             const std::vector<Eigen::Vector3f>& points, BlockIds* touched_blocks) {
  const Expected<octomap::OcTreeKey> key_origin = originKey(sensor_origin);
  if (!key_origin.ok()) return Expected<ScanStats>::failure(key_origin.error());
  std::lock_guard<std::mutex> writer(write_mutex_);
  Gate gate;
  BlockIds seen;
  if (touched_blocks) gate.seen = &seen;
  const ScanStats st = integrateLocked(sensor_origin, key_origin.value(), points, gate);
  if (touched_blocks) {
    sortUnique(&seen);
    *touched_blocks = std::move(seen);
  }
  return st;
}

Expected<OccupancyMap::BlockIds> OccupancyMap::blocksTouched(const Eigen::Vector3d& sensor_origin,
                                                             const std::vector<Eigen::Vector3f>& points) {
  const Expected<octomap::OcTreeKey> key_origin = originKey(sensor_origin);
  if (!key_origin.ok()) return Expected<BlockIds>::failure(key_origin.error());
  std::lock_guard<std::mutex> writer(write_mutex_);
  const std::unordered_set<std::uint64_t> none;
  BlockIds seen;
  Gate gate;
  gate.only = &none;
  gate.seen = &seen;
  gate.publish = false;
  gate.surfaces = false;
  (void)integrateLocked(sensor_origin, key_origin.value(), points, gate);
  sortUnique(&seen);
  return seen;
}

Expected<OccupancyMap::BlockIds> OccupancyMap::blocksReached(const Eigen::Vector3d& sensor_origin,
                                                             const std::vector<Eigen::Vector3f>& points) const {
  const Expected<octomap::OcTreeKey> key_origin = originKey(sensor_origin);
  if (!key_origin.ok()) return Expected<BlockIds>::failure(key_origin.error());
  const octomap::OcTreeKey& ko = key_origin.value();
  const double max_range = params_.max_range_m;
  BlockSet blocks(BlockSet::of(ko), BlockSet::radiusFor(params_));
  auto add = [&blocks](int x, int y, int z) { blocks.add(x, y, z); };
  const octomap::point3d origin = floatPoint(sensor_origin);
  // integrateLocked's passes, every ray cast (none merged): its end voxel's
  // block (a hit) and the blocks on its way
  for (const Eigen::Vector3f& p : points) {
    const Eigen::Vector3d pd = p.cast<double>();
    if (!pd.allFinite() || !coder_.addressable(pd)) continue;
    const octomap::point3d pf(p.x(), p.y(), p.z());
    if ((pf - origin).norm() > max_range) {
      const octomap::point3d end = origin + (pf - origin).normalized() * static_cast<float>(max_range);
      castRayBlocks(coder_, origin, ko, end, add);
      continue;
    }
    const bool at_origin = (pd - sensor_origin).squaredNorm() < 1e-6;
    const octomap::OcTreeKey key_end = at_origin ? ko : *coder_.keyOf(pd);
    const std::array<int, 3> b = BlockSet::of(key_end);
    add(b[0], b[1], b[2]);
    if (!at_origin) castRayBlocks(coder_, origin, ko, pf, add);
  }
  return std::move(blocks).sorted();
}

ScanStats OccupancyMap::integrateLocked(const Eigen::Vector3d& sensor_origin, const octomap::OcTreeKey& key_origin,
                                        const std::vector<Eigen::Vector3f>& points, const Gate& gate) {
  ScanStats st;
  ++scan_count_;
  // This scan's stamps: a voxel stamped >= free_stamp was updated by it
  // (hit_stamp: as a hit). Stamps replace OctoMap's per-scan key sets.
  const std::uint32_t free_stamp = static_cast<std::uint32_t>(2 * scan_count_);
  // the blocks visited, each once (a rays' walk changes block ~10 times a ray)
  std::optional<BlockSet> seen;
  if (gate.seen) seen.emplace(BlockSet::of(key_origin), BlockSet::radiusFor(params_));
  GatedCursor cursor(log_odds_, gate.only, seen ? &*seen : nullptr);
  castHits(sensor_origin, key_origin, points, free_stamp + 1, cursor, scratch_, st);
  // The surface planes need none of what the ray casting writes (they read
  // the hits and the planes, never the log-odds): with two integration
  // threads they are fitted beside it.
  std::future<void> planes;
  plane_updates_.clear();
  plane_removals_.clear();
  if (params_.surface_planes && gate.surfaces && st.points_used > 0) {
    auto job = [this, &points, &sensor_origin, &gate] { fitSurfaces(sensor_origin, points, gate.only); };
    if (params_.integration_threads >= 2) {
      try {
        planes = std::async(std::launch::async, job);
      } catch (const std::system_error&) {
        job();  // no thread to be had: the same work, in turn
      }
    } else {
      job();
    }
  }
  castMisses(sensor_origin, key_origin, free_stamp, cursor, scratch_, st);
  if (planes.valid()) planes.get();  // rethrows what the surface job threw
  if (seen) *gate.seen = std::move(*seen).sorted();
  if (st.points_used > 0) publishScan(gate);
  return st;
}

void OccupancyMap::castHits(const Eigen::Vector3d& sensor_origin, const octomap::OcTreeKey& key_origin,
                            const std::vector<Eigen::Vector3f>& points, std::uint32_t hit_stamp,
                            GatedCursor& cursor_in, RayScratch& scratch, ScanStats& st_out) const {
  // Locals while the loop runs (through the references the compiler kept
  // storing them at every step: ~8 % of an integration).
  ScanStats st = st_out;
  GatedCursor cursor = cursor_in;
  const octomap::point3d origin = floatPoint(sensor_origin);
  st.points_in = points.size();
  scratch.updates.clear();  // a scan's scratch starts here (a replay's side reuses its own for every scan)
  scratch.ray_ends.clear();
  scratch.ray_ends.reserve(points.size());
  scratch.far_keys.clear();
  scratch.gated_end_keys.clear();
  const double max_range = params_.max_range_m;
  // The end voxels (hits) go first: a voxel both crossed and hit in one
  // scan counts as a hit (as insertPointCloud's computeUpdate).
  for (const Eigen::Vector3f& p : points) {
    const Eigen::Vector3d pd = p.cast<double>();
    if (!pd.allFinite()) {
      ++st.dropped_nonfinite;
      continue;
    }
    if (!coder_.addressable(pd)) {
      ++st.dropped_out_of_bounds;
      continue;
    }
    const octomap::point3d pf(p.x(), p.y(), p.z());
    if ((pf - origin).norm() > max_range) {  // OctoMap's test, in its arithmetic
      ++st.beyond_max_range;
      const octomap::point3d end = origin + (pf - origin).normalized() * static_cast<float>(max_range);
      if (params_.one_ray_per_end_voxel && !scratch.far_keys.insert(*coder_.keyOf(pd)).second) {
        ++st.rays_merged;
        continue;
      }
      scratch.ray_ends.push_back(end);
      continue;
    }
    const double range_sq = (pd - sensor_origin).squaredNorm();
    // Within 1 mm of the origin: a ray of length 0, ending in the origin's
    // voxel (a point 1e-29 m across a voxel border from the origin has
    // length 0 in float, and a ray walk would divide by it).
    const bool at_origin = range_sq < 1e-6;
    const octomap::OcTreeKey key_end = at_origin ? key_origin : *coder_.keyOf(pd);  // addressable: checked above
    if (LogOddsVoxel* v = cursor.at(key_end)) {
      if (v->stamp == hit_stamp) {
        if (params_.one_ray_per_end_voxel) {
          ++st.rays_merged;
          continue;
        }
      } else {
        v->stamp = hit_stamp;
        apply(*v, key_end, hit_log_odds_, scratch.updates);
        ++st.voxels_updated;
      }
    } else if (params_.one_ray_per_end_voxel && !scratch.gated_end_keys.insert(key_end).second) {
      ++st.rays_merged;  // outside the gate: the same rays merged as when the voxel is updated
      continue;
    }
    scratch.ray_ends.push_back(at_origin ? origin : pf);
  }
  st.points_used = scratch.ray_ends.size() + st.rays_merged;
  st_out = st;
  cursor_in = cursor;
}

namespace {
/// How far a walk may stray past its end key along an axis [voxels]
/// (rounding: a voxel; a block is far more than it can).
constexpr int kSpanMargin = 16;
}  // namespace

void OccupancyMap::castMisses(const Eigen::Vector3d& sensor_origin, const octomap::OcTreeKey& key_origin,
                              std::uint32_t free_stamp, GatedCursor& cursor_in, RayScratch& scratch,
                              ScanStats& st, const KeySpan* span) const {
  const octomap::point3d origin = floatPoint(sensor_origin);
  GatedCursor cursor = cursor_in;  // a local, as castHits'
  std::size_t updated = 0;
  for (const octomap::point3d& end : scratch.ray_ends) {
    if (span) {
      // A walk's keys go from the origin's to the end's, axis by axis, and
      // stop there (a rounding may take it a voxel further): a ray whose
      // two ends lie a block beyond the span cannot reach it.
      octomap::OcTreeKey key_end;
      if (!keyOfPoint(coder_, end, &key_end)) continue;  // (castRayKeys casts nothing either)
      const int a = span->axis;
      const int lo = std::min<int>(key_origin[a], key_end[a]), hi = std::max<int>(key_origin[a], key_end[a]);
      if (hi + kSpanMargin < span->from || lo >= span->to + kSpanMargin) continue;
    }
    castRayKeys(coder_, origin, key_origin, end, [&](const octomap::OcTreeKey& k) {
      LogOddsVoxel* v = cursor.at(k);
      if (!v || v->stamp >= free_stamp) return;  // outside the gate, or this scan's already (free or hit)
      v->stamp = free_stamp;
      ++updated;
      if (v->log_odds <= clamp_min_) return;  // free and clamped: a miss changes nothing
      apply(*v, k, miss_log_odds_, scratch.updates);
    });
  }
  st.voxels_updated += updated;
  cursor_in = cursor;
}

void OccupancyMap::publishScan(const Gate& gate) {
  if (gate.publish) {
    std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
    for (const Update& u : scratch_.updates) grid_.set(u.key, u.cls);
    for (const auto& [id, plane] : plane_updates_) planes_.set(id, plane);
    for (const std::uint64_t id : plane_removals_) planes_.erase(id);
    if (!scratch_.updates.empty() || !plane_updates_.empty() || !plane_removals_.empty()) version_ = nextMapVersion();
  } else if (rebuilding_) {  // the rebuild's classes are read from the log-odds at commit
    for (const auto& [id, plane] : plane_updates_) rebuild_planes_.set(id, plane);
    for (const std::uint64_t id : plane_removals_) rebuild_planes_.erase(id);
  }
  for (const auto& [id, plane] : plane_updates_) surfaces_.at(keyOfId(id)).plane = true;
  for (const std::uint64_t id : plane_removals_) surfaces_.at(keyOfId(id)).plane = false;
}

// ---------------------------------------------------------------------------
// Rebuild

OccupancyMap::Rebuild::Rebuild(OccupancyMap& map, const BlockIds& blocks) : map_(&map), writer_(map.write_mutex_) {
  map_->beginRebuild(blocks);
}

OccupancyMap::Rebuild::Rebuild(Rebuild&& other) noexcept : map_(other.map_), writer_(std::move(other.writer_)) {
  other.map_ = nullptr;
}

OccupancyMap::Rebuild::~Rebuild() { commit(); }

OccupancyMap::ReplayStats OccupancyMap::Rebuild::replay(
    const std::vector<ReplayScan>& scans, const std::function<std::vector<Eigen::Vector3f>(std::size_t)>& points_of) {
  if (!map_) return ReplayStats();  // committed: nothing to replay into
  return map_->replayLocked(scans, points_of);
}

namespace {

/// The block coordinate of a blockId() along axis a (0 x, 1 y, 2 z).
std::uint32_t blockCoordinate(std::uint64_t id, int axis) { return std::uint32_t((id >> (16 * axis)) & 0xFFFF); }

/// A split of a replay's blocks: those below `cut` along `axis`, the rest.
struct BlockSplit {
  int axis = 0;
  std::uint32_t cut = 0;
  std::vector<std::size_t> low, high;  // the scans that reach each side, in order
};

/// The plane across x, y or z that leaves the least ray casting (the scans'
/// points that reach a side) on the busier side, or nothing if that side
/// would keep more than 90 % of the whole (a second thread would not pay).
std::optional<BlockSplit> splitReplay(const std::vector<OccupancyMap::ReplayScan>& scans,
                                      const std::unordered_set<std::uint64_t>& blocks) {
  double total = 0.0;
  for (const auto& s : scans) {
    if (!s.blocks) return std::nullopt;  // a scan that may reach anywhere: one thread
    total += double(s.points);
  }
  // each scan's extent along x, y and z over the rebuilt blocks it reaches
  // (lo > hi: none of them)
  struct Extent {
    std::array<std::uint32_t, 3> lo{}, hi{};
  };
  std::vector<Extent> extents(scans.size());
  for (std::size_t i = 0; i < scans.size(); ++i) {
    Extent& e = extents[i];
    e.lo.fill(std::numeric_limits<std::uint32_t>::max());
    for (const std::uint64_t b : *scans[i].blocks) {
      if (!blocks.count(b)) continue;
      for (int axis = 0; axis < 3; ++axis) {
        e.lo[axis] = std::min(e.lo[axis], blockCoordinate(b, axis));
        e.hi[axis] = std::max(e.hi[axis], blockCoordinate(b, axis));
      }
    }
  }
  std::optional<BlockSplit> best;
  double best_cost = 0.9 * total;
  for (int axis = 0; axis < 3; ++axis) {
    std::vector<std::pair<std::uint32_t, double>> lows, highs;
    for (std::size_t i = 0; i < scans.size(); ++i) {
      if (extents[i].lo[axis] > extents[i].hi[axis]) continue;
      lows.emplace_back(extents[i].lo[axis], double(scans[i].points));
      highs.emplace_back(extents[i].hi[axis], double(scans[i].points));
    }
    if (lows.empty()) return std::nullopt;
    std::sort(lows.begin(), lows.end());
    std::sort(highs.begin(), highs.end());
    // cut at c: the low side's scans start below c, the high side's end at or above it
    double high_cost = 0.0;
    for (const auto& h : highs) high_cost += h.second;
    double low_cost = 0.0;
    std::size_t li = 0, hi = 0;
    for (const auto& candidate : lows) {
      const std::uint32_t c = candidate.first;
      while (li < lows.size() && lows[li].first < c) low_cost += lows[li++].second;
      while (hi < highs.size() && highs[hi].first < c) high_cost -= highs[hi++].second;
      const double cost = std::max(low_cost, high_cost);
      if (low_cost > 0.0 && cost < best_cost) {
        best_cost = cost;
        best = BlockSplit{axis, c, {}, {}};
      }
    }
  }
  if (!best) return std::nullopt;
  for (std::size_t i = 0; i < scans.size(); ++i) {
    const Extent& e = extents[i];
    if (e.lo[best->axis] > e.hi[best->axis]) continue;
    if (e.lo[best->axis] < best->cut) best->low.push_back(i);
    if (e.hi[best->axis] >= best->cut) best->high.push_back(i);
  }
  return best;
}

/// Whether a scan has a point the map takes (finite, addressable): what
/// makes an integration fit and publish surfaces.
bool hasUsablePoint(const KeyCoder& coder, const std::vector<Eigen::Vector3f>& points) {
  return std::any_of(points.begin(), points.end(), [&](const Eigen::Vector3f& p) {
    const Eigen::Vector3d pd = p.cast<double>();
    return pd.allFinite() && coder.addressable(pd);
  });
}

}  // namespace

OccupancyMap::ReplayStats OccupancyMap::replayLocked(
    const std::vector<ReplayScan>& scans, const std::function<std::vector<Eigen::Vector3f>(std::size_t)>& points_of) {
  ReplayStats rs;
  std::optional<BlockSplit> split;
  if (params_.integration_threads >= 2) split = splitReplay(scans, rebuild_blocks_);
  if (!split) {
    Gate gate;
    gate.only = &rebuild_blocks_;
    gate.publish = false;
    for (std::size_t i = 0; i < scans.size(); ++i) {
      const Expected<octomap::OcTreeKey> key_origin = originKey(scans[i].origin);
      if (!key_origin.ok()) continue;
      (void)integrateLocked(scans[i].origin, key_origin.value(), points_of(i), gate);
      ++rs.integrated;
    }
    return rs;
  }
  rs.sides = 2;
  std::unordered_set<std::uint64_t> low_blocks, high_blocks;
  for (const std::uint64_t b : rebuild_blocks_) {
    (blockCoordinate(b, split->axis) < split->cut ? low_blocks : high_blocks).insert(b);
    log_odds_.blockOfId(b);  // made now: the threads then only look blocks up
  }
  {
    std::vector<bool> in_low(scans.size(), false);
    for (const std::size_t i : split->low) in_low[i] = true;
    for (const std::size_t i : split->high) rs.straddling += in_low[i];
  }
  // each side's keys along the split's axis
  constexpr int kBlockVoxels1D = 1 << BlockGrid<LogOddsVoxel>::kBlockBits;
  const int cut_key = int(split->cut) * kBlockVoxels1D;
  const KeySpan low_span{split->axis, 0, cut_key};
  const KeySpan high_span{split->axis, cut_key, 1 << 16};
  // Scan i's stamps are those the i-th integration in turn would have had.
  const std::uint64_t first = scan_count_;
  auto cast = [&](const std::unordered_set<std::uint64_t>& side, const std::vector<std::size_t>& order,
                  KeySpan span) {
    RayScratch scratch;
    for (const std::size_t i : order) {
      const Expected<octomap::OcTreeKey> key_origin = originKey(scans[i].origin);
      if (!key_origin.ok()) continue;
      const std::vector<Eigen::Vector3f> points = points_of(i);
      const std::uint32_t free_stamp = static_cast<std::uint32_t>(2 * (first + i + 1));
      GatedCursor cursor(log_odds_, &side, nullptr);
      ScanStats st;
      castHits(scans[i].origin, key_origin.value(), points, free_stamp + 1, cursor, scratch, st);
      castMisses(scans[i].origin, key_origin.value(), free_stamp, cursor, scratch, st, &span);
    }
  };
  std::future<void> low, high;
  try {
    low = std::async(std::launch::async, cast, std::cref(low_blocks), std::cref(split->low), low_span);
    high = std::async(std::launch::async, cast, std::cref(high_blocks), std::cref(split->high), high_span);
  } catch (const std::system_error&) {  // no thread to be had: the same work, in turn
    if (!low.valid()) cast(low_blocks, split->low, low_span);
    if (!high.valid()) cast(high_blocks, split->high, high_span);
  }
  // The surfaces of every scan in turn, on this thread.
  Gate gate;
  gate.only = &rebuild_blocks_;
  gate.publish = false;
  for (std::size_t i = 0; i < scans.size(); ++i) {
    if (!originKey(scans[i].origin).ok()) continue;
    ++rs.integrated;
    scan_count_ = first + i + 1;
    if (!params_.surface_planes) continue;
    const std::vector<Eigen::Vector3f> points = points_of(i);
    if (!hasUsablePoint(coder_, points)) continue;
    plane_updates_.clear();
    plane_removals_.clear();
    fitSurfaces(scans[i].origin, points, &rebuild_blocks_);
    publishScan(gate);
  }
  scan_count_ = first + scans.size();
  if (low.valid()) low.get();  // rethrows what a side threw
  if (high.valid()) high.get();
  return rs;
}

void OccupancyMap::Rebuild::commit() {
  if (!map_) return;
  map_->commitRebuild();
  map_ = nullptr;
  writer_.unlock();
}

void OccupancyMap::beginRebuild(const BlockIds& blocks) {
  rebuilding_ = true;
  rebuild_blocks_.clear();
  rebuild_blocks_.insert(blocks.begin(), blocks.end());
  rebuild_planes_.clear();
  for (const std::uint64_t id : blocks) {
    if (auto* b = log_odds_.findBlockById(id)) b->fill(LogOddsVoxel{});
    // The surface sums start again (their slots are kept); the readers keep
    // their planes until the commit.
    surfaces_.forEachOfBlock(id, [&](const octomap::OcTreeKey&, SurfaceVoxel& sv) {
      if (sv.hits) hit_stats_[sv.hits - 1] = HitStats();
      sv.plane = false;
    });
  }
}

void OccupancyMap::commitRebuild() {
  // Only writers change grid_ and planes_, and this is the writer: the
  // changes are found without the readers' lock and applied under it.
  std::vector<Update>& updates = scratch_.updates;
  updates.clear();
  for (const std::uint64_t id : rebuild_blocks_) {
    log_odds_.forEachOfBlock(id, [&](const octomap::OcTreeKey& k, const LogOddsVoxel& v) {
      const VoxelClass c = classOf(v.log_odds);
      if (grid_.get(k) != c) updates.push_back({k, c});
    });
  }
  std::vector<std::uint64_t> stale;
  planes_.forEach([&](std::uint64_t id, const SurfacePlane&) {
    if (rebuild_blocks_.count(BlockGrid<SurfaceVoxel>::blockId(keyOfId(id)))) stale.push_back(id);
  });
  {
    std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
    for (const Update& u : updates) grid_.set(u.key, u.cls);
    for (const std::uint64_t id : stale) planes_.erase(id);
    rebuild_planes_.forEach([&](std::uint64_t id, const SurfacePlane& plane) { planes_.set(id, plane); });
    version_ = nextMapVersion();
  }
  updates.clear();
  rebuilding_ = false;
  rebuild_blocks_.clear();
  rebuild_planes_.clear();
}

const SurfacePlane* OccupancyMap::committedPlane(std::uint64_t nid, const octomap::OcTreeKey& nk) const {
  const MapReadView::PlaneMap& from =
      rebuilding_ && rebuild_blocks_.count(BlockGrid<SurfaceVoxel>::blockId(nk)) ? rebuild_planes_ : planes_;
  return from.find(nid);
}

void OccupancyMap::fitSurfaces(const Eigen::Vector3d& sensor_origin, const std::vector<Eigen::Vector3f>& points,
                               const std::unordered_set<std::uint64_t>* only) {
  const octomap::point3d origin = floatPoint(sensor_origin);
  const double max_range = params_.max_range_m;
  touched_.clear();
  BlockGrid<SurfaceVoxel>::Cursor surface_cursor(surfaces_);
  for (const Eigen::Vector3f& p : points) {
    const Eigen::Vector3d pd = p.cast<double>();
    if (!pd.allFinite() || !coder_.addressable(pd)) continue;
    if ((octomap::point3d(p.x(), p.y(), p.z()) - origin).norm() > max_range) continue;  // as insertScan
    const double range_sq = (pd - sensor_origin).squaredNorm();
    if (!(range_sq > 0.0)) continue;
    // A hit: its position inside its voxel feeds the voxel's surface plane.
    const octomap::OcTreeKey k = *coder_.keyOf(pd);  // addressable: checked above
    if (only && !only->count(BlockGrid<SurfaceVoxel>::blockId(k))) continue;  // a rebuild: outside its blocks
    const std::uint64_t id = keyId(k);
    SurfaceVoxel& sv = surface_cursor.at(k);
    if (sv.hits == 0) {
      hit_stats_.emplace_back();
      sv.hits = static_cast<std::uint32_t>(hit_stats_.size());
    }
    HitStats& h = hit_stats_[sv.hits - 1];
    if (h.last_scan != scan_count_) {
      h.last_scan = scan_count_;
      touched_.push_back({id, k, sv.hits - 1});
    }
    h.add(pd - coder_.centre(k), (sensor_origin - pd) / std::sqrt(range_sq));
  }
  // Own planes first, then the voxels without one try their neighbours'
  // (this scan's new planes included).
  // A plane goes to the readers only where it differs from theirs, and a
  // removal only where they have one: a scan that changed no plane (and no
  // class) leaves the map's version. The surface flag says whether there
  // is one (a fresh fit of this scan sets it only after this test).
  auto readers = [&](const Touched& t) { return surfaces_.get(t.key).plane ? committedPlane(t.id, t.key) : nullptr; };
  auto moved = [&](const Touched& t, const SurfacePlane& plane) {
    const SurfacePlane* committed = readers(t);
    return !committed || committed->normal != plane.normal || committed->offset_m != plane.offset_m ||
           committed->oriented != plane.oriented;
  };
  fresh_planes_.clear();
  for (const Touched& t : touched_) {
    if (const auto plane = hit_stats_[t.hits].fit(params_.surface_max_thickness_m, params_.resolution_m)) {
      fresh_planes_[t.id] = *plane;
      if (moved(t, *plane)) plane_updates_.emplace_back(t.id, *plane);
      surfaces_.at(t.key).plane = true;  // (false again at the end of the scan if it has none then)
    }
  }
  for (const Touched& t : touched_) {
    if (fresh_planes_.count(t.id)) continue;
    if (const auto plane = extendNeighbourPlane(t.key, hit_stats_[t.hits])) {
      if (moved(t, *plane)) plane_updates_.emplace_back(t.id, *plane);
    } else if (readers(t)) {
      plane_removals_.push_back(t.id);
    }
  }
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
    if (!surfaces_.get(nk).plane) continue;  // no plane there: skip the tables
    const std::uint64_t nid = keyId(nk);
    const auto fresh = fresh_planes_.find(nid);
    const SurfacePlane* p = fresh != fresh_planes_.end() ? &fresh->second : committedPlane(nid, nk);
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
  float& lo = log_odds_.at(k).log_odds;
  switch (c) {
    case VoxelClass::kUnknown:
      break;  // refused above
    case VoxelClass::kFree:
      lo = clamp_min_;
      break;
    case VoxelClass::kMaybeOccupied:
      lo = 0.5f * (free_log_odds_ + occupied_log_odds_);
      break;
    case VoxelClass::kOccupied:
      lo = clamp_max_;
      break;
  }
  // A voxel set by hand has no surface: solid or free throughout.
  if (const SurfaceVoxel sv = surfaces_.get(k); sv.hits || sv.plane) {
    if (sv.hits) hit_stats_[sv.hits - 1] = HitStats();  // its sums start again (the slot is kept)
    surfaces_.at(k).plane = false;
  }
  std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
  grid_.set(k, c);
  planes_.erase(keyId(k));
  version_ = nextMapVersion();
  return Expected<void>::success();
}

void OccupancyMap::clear() {
  std::lock_guard<std::mutex> writer(write_mutex_);
  log_odds_.clear();
  surfaces_.clear();
  hit_stats_.clear();
  std::unique_lock<WriterPreferringMutex> lock(grid_mutex_);
  grid_.clear();
  planes_.clear();
  version_ = nextMapVersion();
}

HitStats OccupancyMap::hitStatsOf(const octomap::OcTreeKey& k) const {
  std::lock_guard<std::mutex> writer(write_mutex_);
  const SurfaceVoxel sv = surfaces_.get(k);
  return sv.hits ? hit_stats_[sv.hits - 1] : HitStats();
}

std::size_t OccupancyMap::numSurfacePlanes() const {
  std::shared_lock<WriterPreferringMutex> lock(grid_mutex_);
  return planes_.size();
}

std::size_t OccupancyMap::numKnownVoxels() const {
  std::shared_lock<WriterPreferringMutex> lock(grid_mutex_);
  return grid_.numKnown();
}

std::unique_ptr<octomap::OcTree> OccupancyMap::toOcTree() const {
  auto tree = std::make_unique<octomap::OcTree>(params_.resolution_m);
  tree->setProbHit(params_.prob_hit);
  tree->setProbMiss(params_.prob_miss);
  tree->setClampingThresMin(params_.clamping_min);
  tree->setClampingThresMax(params_.clamping_max);
  tree->setOccupancyThres(params_.occupied_threshold);
  std::lock_guard<std::mutex> writer(write_mutex_);
  log_odds_.forEach([&](const octomap::OcTreeKey& k, const LogOddsVoxel& v) {
    if (v.log_odds == v.log_odds) tree->setNodeValue(k, v.log_odds, true);  // NaN: unknown
  });
  tree->updateInnerOccupancy();
  tree->prune();
  return tree;
}

float OccupancyMap::logOddsOf(const octomap::OcTreeKey& k) const {
  std::lock_guard<std::mutex> writer(write_mutex_);
  return log_odds_.get(k).log_odds;
}

Expected<void> OccupancyMap::writeBinary(const std::string& path) const {
  const std::unique_ptr<octomap::OcTree> tree = toOcTree();
  if (!tree->writeBinaryConst(path)) return Expected<void>::failure(path + ": cannot write the OctoMap binary file");
  return Expected<void>::success();
}

}  // namespace propeml
