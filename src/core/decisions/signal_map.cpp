#include "propeml/decisions/signal_map.h"

#include "propeml/common/cancel.h"
#include "propeml/common/param_table.h"

#include "propeml/io/io.h"
#include "propeml/map/map_iterator.h"
#include "propeml/features/radio.h"
#include "propeml/features/link_field.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <fstream>
#include <iomanip>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>
#include <unordered_map>

namespace propeml {

/// The one reader and writer of SignalMapCache's data.
struct SignalMapCacheAccess {
  static SignalMapCache::Data& data(SignalMapCache& c) { return c.data; }
  static const std::function<double()>& clock(const SignalMapCache& c) { return c.clock_; }
};

template <>
const ParamTable<SignalMapParams>& paramTable<SignalMapParams>() {
  using P = SignalMapParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"resolution_m", &P::resolution_m, R::leftOpen(0.0, 20.0), "m", "Cell edge (>= map.resolution_m)", ""},
      {"antenna_height_m", &P::antenna_height_m, R::leftOpen(0.0, 5.0), "m",
       "Receiver antenna height above the floor", ""},
      {"floor_search_m", &P::floor_search_m, R::leftOpen(0.0, 20.0), "m",
       "The floor is searched this far below a free voxel", ""},
      {"min_clearance_m", &P::min_clearance_m, R::closed(0.0, 10.0), "m",
       "Headroom a cell needs above its floor (no occupied voxel); 0 = no check", ""},
      {"refresh_period_s", &P::refresh_period_s, R::closed(0.5, 3600.0), "s",
       "Recomputed this often (worker thread), and at once when an announcement adds or moves a static radio", ""},
      {"connectivity_threshold_dbm", &P::connectivity_threshold_dbm, R::closed(-200.0, 50.0), "dBm",
       "A cell at least this strong has a link", ""},
      {"max_cells", &P::max_cells, R::atLeast(1), "", "Bound on the cells of one refresh", ""},
      {"threads", &P::threads, R::closed(1, 64), "", "Worker threads of one refresh", ""},
      {"max_refresh_s", &P::max_refresh_s, R::closed(0.0, 3600.0), "s",
       "Time budget of one refresh; 0 = none. A refresh at its budget keeps the previous values of the cells it did "
       "not reach, and the next one starts there (round-robin)",
       ""},
      {"link_field", &P::link_field, R::any(), "",
       "Features from link fields: one traversal per link, the Fresnel search read from distances computed once "
       "per refresh (see docs/propem.md \"Link fields\"); every refresh is then a full one",
       ""},
  };
  return t;
}

void SignalMapParams::validate() const { checkRanges(*this, "signal_map."); }

namespace {

using Clock = std::chrono::steady_clock;

/// Checks the params and their fit to the map (a ParamError's message as an
/// error: computeSignalMap takes params from a service request too).
Expected<void> checkParams(const OccupancyMap& map, const SignalMapParams& p) {
  if (const auto valid = validateParams(p); !valid) return Expected<void>::failure(valid.error());
  // A small tolerance: 0.5 must accept a map resolution stored as 0.5000000001.
  if (p.resolution_m < map.resolution() * (1.0 - 1e-9)) {
    std::ostringstream req;
    req << "must be >= the map resolution (" << map.resolution() << " m)";
    return Expected<void>::failure(paramError("signal_map.resolution_m", p.resolution_m, req.str()).what());
  }
  return Expected<void>::success();
}

using BinIndex = std::array<std::int64_t, 3>;

struct BinnedPoint {
  BinIndex bin;
  Eigen::Vector3d point;
};

std::uint64_t mix64(std::uint64_t x) {  // splitmix64's finaliser
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

std::uint64_t blockIdOf(const octomap::OcTreeKey& k) {
  constexpr int b = ClassGrid::kBlockBits;
  return (std::uint64_t{k[0]} >> b) | ((std::uint64_t{k[1]} >> b) << 16) | ((std::uint64_t{k[2]} >> b) << 32);
}

using BlockPrint = SignalMapCache::Data::BlockPrint;
using BlockPrints = std::unordered_map<std::uint64_t, BlockPrint>;
static_assert(ClassGrid::kBlockBits == 4, "BlockPrint counts its sub-blocks in a 16^3 block");

/// The slot of the sub-block of k in its block's BlockPrint.
std::size_t subBlockOf(const octomap::OcTreeKey& k) {
  constexpr unsigned kMask = ClassGrid::kBlockSize - 1, kB = BlockPrint::kSubBits;
  constexpr unsigned kN = BlockPrint::kSubsPerAxis;
  return ((k[0] & kMask) >> kB) + kN * (((k[1] & kMask) >> kB) + kN * ((k[2] & kMask) >> kB));
}

/// Fingerprint of one known voxel: its key, class and surface plane (what
/// the link features read of it). Summed over a sub-block (order-free).
std::uint64_t voxelPrint(MapReadView& view, const octomap::OcTreeKey& k, VoxelClass cls) {
  std::uint64_t h = mix64(keyId(k) * 4 + std::uint64_t(cls));
  if (cls == VoxelClass::kOccupied || cls == VoxelClass::kMaybeOccupied) {
    if (const SurfacePlane* s = view.surfaceOf(k)) {
      std::uint32_t b[4];
      std::memcpy(&b[0], &s->normal.x(), 4);
      std::memcpy(&b[1], &s->normal.y(), 4);
      std::memcpy(&b[2], &s->normal.z(), 4);
      std::memcpy(&b[3], &s->offset_m, 4);
      h = mix64(h ^ (std::uint64_t{b[0]} | std::uint64_t{b[1]} << 32));
      h = mix64(h ^ (std::uint64_t{b[2]} | std::uint64_t{b[3]} << 32) ^ std::uint64_t(s->oriented));
    }
  }
  return h;
}

/// Cells without the max_cells bound (every bin, sorted). With `blocks`:
/// also the fingerprints of every block with a known voxel (SignalMapCache).
Expected<std::vector<Eigen::Vector3d>> allCells(const OccupancyMap& map, const SignalMapParams& p,
                                                BlockPrints* blocks = nullptr,
                                                const CancelToken* cancel = nullptr) {
  // Sweep the known voxels tile by tile (map_iterator.h): z outermost inside
  // a tile, so consecutive lookups stay in one 16^3 block; the iterator takes
  // a fresh read view per row of tiles, so the map's shared lock is held
  // briefly (scan integration waits for it), and a column is always read
  // under one view. A scan integrated meanwhile only means this refresh
  // misses some of its voxels.
  const KeyCoder& keys = map.keys();
  const double half = 0.5 * map.resolution();
  struct Column {
    int floor_kz = -1;  // key z of the nearest non-free voxel below, -1: none seen (unknown)
    VoxelClass floor_cls = VoxelClass::kUnknown;
    bool done = true;   // this floor already gave its point (or cannot)
  };
  std::array<Column, ColumnTile::kMaxColumns> col;
  std::vector<BinnedPoint> points;
  const double r = p.resolution_m;
  auto binOf = [r](double v) { return static_cast<std::int64_t>(std::floor(v / r)); };

  // a tile is one block column swept z outermost: its blocks come one after the other
  std::uint64_t print_block = ~std::uint64_t{0};
  BlockPrint print;
  bool print_any = false;
  auto flushPrint = [&] {
    if (blocks && print_any) (*blocks)[print_block] = print;
    print = BlockPrint();
    print_any = false;
  };
  for (MapTileIterator it(map); !it.isPastEnd(); ++it) {
    if (isCancelled(cancel)) return Expected<std::vector<Eigen::Vector3d>>::failure(kCancelledError);
    MapReadView& view = it.view();
    col.fill(Column());
    it->forEachVoxel(view, [&](const octomap::OcTreeKey& k, VoxelClass cls, std::size_t ci) {
      if (blocks && cls != VoxelClass::kUnknown) {
        const std::uint64_t id = blockIdOf(k);
        if (id != print_block) {
          flushPrint();
          print_block = id;  // each block lies in one tile
        }
        print.sub[subBlockOf(k)] += voxelPrint(view, k, cls);
        print_any = true;
      }
      Column& c = col[ci];
      if (cls != VoxelClass::kFree) {
        c.floor_kz = k[2];
        c.floor_cls = cls;
        c.done = cls == VoxelClass::kUnknown;  // free space above unknown: no floor
        return;
      }
      if (c.done) return;
      c.done = true;  // the lowest free voxel above a floor decides for the whole column part
      // Distance from this voxel's centre down to the floor's top face;
      // the free voxels above are farther, so if this one is out of
      // reach, so are they.
      octomap::OcTreeKey floor_key = k;
      floor_key[2] = static_cast<octomap::key_type>(c.floor_kz);
      const double floor_top = keys.centre(floor_key).z() + half;
      const Eigen::Vector3d centre = keys.centre(k);
      if (centre.z() - floor_top > p.floor_search_m + 1e-9) return;
      const Eigen::Vector3d q(centre.x(), centre.y(), floor_top + p.antenna_height_m);
      if (view.classAt(q) != VoxelClass::kFree) return;
      bool clear = true;  // headroom: nothing (maybe) occupied up to min_clearance_m above the floor
      for (double dz = half; clear && dz < p.min_clearance_m; dz += 2.0 * half) {
        const VoxelClass above = view.classAt(Eigen::Vector3d(centre.x(), centre.y(), floor_top + dz));
        clear = above == VoxelClass::kFree || above == VoxelClass::kUnknown;
      }
      if (!clear) return;
      points.push_back({BinIndex{binOf(q.x()), binOf(q.y()), binOf(q.z())}, q});
    });
    flushPrint();
    print_block = ~std::uint64_t{0};
  }
  std::vector<Eigen::Vector3d> cells;
  if (points.empty()) return cells;

  MapReadView view = map.read();
  std::stable_sort(points.begin(), points.end(),
                   [](const BinnedPoint& a, const BinnedPoint& b) { return a.bin < b.bin; });
  for (std::size_t i = 0; i < points.size();) {
    std::size_t j = i;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (; j < points.size() && points[j].bin == points[i].bin; ++j) sum += points[j].point;
    const Eigen::Vector3d mean = sum / double(j - i);
    if (view.classAt(mean) == VoxelClass::kFree) {
      cells.push_back(mean);
    } else {
      // A stepped or sloped floor: the mean may sit in the floor. Take the
      // bin's own point nearest to it (free when it was found).
      std::size_t best = i;
      for (std::size_t m = i + 1; m < j; ++m) {
        if ((points[m].point - mean).squaredNorm() < (points[best].point - mean).squaredNorm()) best = m;
      }
      cells.push_back(points[best].point);
    }
    i = j;
  }
  return cells;
}

}  // namespace

namespace {

/// Keeps `max` of the sorted `cells`: the first, or with `near` (non-empty)
/// the nearest to any of its points (ties: the lower index), in their order.
void boundCells(std::vector<Eigen::Vector3d>& cells, std::size_t max, const std::vector<Eigen::Vector3d>* near) {
  if (cells.size() <= max) return;
  if (!near || near->empty()) {
    cells.resize(max);
    return;
  }
  std::vector<std::pair<double, std::size_t>> by_distance(cells.size());
  for (std::size_t i = 0; i < cells.size(); ++i) {
    double d2 = std::numeric_limits<double>::infinity();
    for (const Eigen::Vector3d& q : *near) d2 = std::min(d2, (cells[i] - q).squaredNorm());
    by_distance[i] = {d2, i};
  }
  std::nth_element(by_distance.begin(), by_distance.begin() + long(max), by_distance.end());
  std::vector<std::size_t> keep(max);
  for (std::size_t k = 0; k < max; ++k) keep[k] = by_distance[k].second;
  std::sort(keep.begin(), keep.end());
  std::vector<Eigen::Vector3d> kept(max);
  for (std::size_t k = 0; k < max; ++k) kept[k] = cells[keep[k]];
  cells = std::move(kept);
}

}  // namespace

Expected<std::vector<Eigen::Vector3d>> signalMapCells(const OccupancyMap& map, const SignalMapParams& p,
                                                      bool* truncated, const std::vector<Eigen::Vector3d>* near) {
  using Result = Expected<std::vector<Eigen::Vector3d>>;
  if (truncated) *truncated = false;
  if (const Expected<void> st = checkParams(map, p); !st) return Result::failure(st.error());
  auto cells = allCells(map, p);
  if (!cells) return cells;
  if (cells->size() > p.max_cells) {
    boundCells(cells.value(), p.max_cells, near);
    if (truncated) *truncated = true;
  }
  return cells;
}

namespace {

/// How long the workers of computeSignalMap read under their views before
/// they all release them together. A view holds the map's shared lock, and
/// a scan integration waits for it (exclusively, to apply its voxels). The
/// map's lock is a WriterPreferringMutex: once a writer waits, no new view
/// gets the lock, so the writer waits only for the views already held. A
/// worker holds its view for one round, so the writer waits about one round
/// (plus one cell); at the rendezvous ending a round every worker has
/// released its view, and the next round's views queue behind the writer.
constexpr std::chrono::milliseconds kRound{5};

/// A reusable barrier (C++17 has no std::barrier). The last thread to arrive
/// decides, for everyone, whether to go on.
class Rendezvous {
 public:
  explicit Rendezvous(std::size_t n) : n_(n) {}
  /// Waits for all n threads; returns the decision `last()` of the last one.
  template <typename Decide>
  bool arriveAndWait(Decide&& last) {
    std::unique_lock<std::mutex> lock(m_);
    const std::size_t gen = generation_;
    if (++arrived_ == n_) {
      arrived_ = 0;
      go_on_ = last();
      ++generation_;
      cv_.notify_all();
      return go_on_;
    }
    cv_.wait(lock, [&] { return generation_ != gen; });
    return go_on_;  // stays until every thread of this generation has read it: none can arrive again before
  }

 private:
  std::mutex m_;
  std::condition_variable cv_;
  std::size_t n_, arrived_ = 0, generation_ = 0;
  bool go_on_ = true;
};

}  // namespace

namespace {

bool sameFeatureParams(const FeatureParams& a, const FeatureParams& b) {
  return a.carrier_frequency_hz == b.carrier_frequency_hz && a.min_link_distance_m == b.min_link_distance_m &&
         a.max_link_distance_m == b.max_link_distance_m && a.reflection_floor_db == b.reflection_floor_db &&
         a.floor_search_m == b.floor_search_m && a.default_antenna_height_m == b.default_antenna_height_m &&
         a.min_antenna_height_m == b.min_antenna_height_m && a.sweep_step_voxels == b.sweep_step_voxels &&
         a.fresnel_search_factor == b.fresnel_search_factor && a.max_edge_search_m == b.max_edge_search_m &&
         a.end_clearance_m == b.end_clearance_m;
}

/// The parameters the cells depend on.
bool sameCellParams(const SignalMapParams& a, const SignalMapParams& b) {
  return a.resolution_m == b.resolution_m && a.antenna_height_m == b.antenna_height_m &&
         a.floor_search_m == b.floor_search_m && a.min_clearance_m == b.min_clearance_m && a.max_cells == b.max_cells;
}

/// Exact bits of a point (a hash key: the same cell or radio position).
struct PointBits {
  std::uint64_t v[3];
  bool operator==(const PointBits& o) const { return v[0] == o.v[0] && v[1] == o.v[1] && v[2] == o.v[2]; }
};
PointBits bitsOf(const Eigen::Vector3d& p) {
  PointBits b;
  for (int i = 0; i < 3; ++i) std::memcpy(&b.v[i], &p[i], sizeof(double));
  return b;
}
struct PointBitsHash {
  std::size_t operator()(const PointBits& b) const { return std::size_t(mix64(b.v[0] ^ mix64(b.v[1] ^ mix64(b.v[2])))); }
};

/// Does the segment a -> b meet the box? (slab test)
bool segmentMeetsBox(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::AlignedBox3d& box) {
  double t0 = 0.0, t1 = 1.0;
  const Eigen::Vector3d d = b - a;
  for (int i = 0; i < 3; ++i) {
    if (std::fabs(d[i]) < 1e-12) {
      if (a[i] < box.min()[i] || a[i] > box.max()[i]) return false;
      continue;
    }
    double u = (box.min()[i] - a[i]) / d[i], v = (box.max()[i] - a[i]) / d[i];
    if (u > v) std::swap(u, v);
    t0 = std::max(t0, u);
    t1 = std::min(t1, v);
    if (t0 > t1) return false;
  }
  return true;
}

/// The changed blocks of an incremental refresh, as boxes [m], each with
/// its changed sub-blocks (`subs[j]`: those of `boxes[j]`), and the union
/// of the changed sub-blocks.
struct ChangedBlocks {
  std::vector<Eigen::AlignedBox3d> boxes;
  std::vector<std::vector<Eigen::AlignedBox3d>> subs;
  std::size_t num_subs = 0;
  Eigen::AlignedBox3d all;  // empty: nothing changed
};

ChangedBlocks changedBlocks(const BlockPrints& before, const BlockPrints& now, const KeyCoder& keys) {
  ChangedBlocks c;
  const BlockPrint none;  // a block with no known voxel
  const Eigen::Vector3d h = Eigen::Vector3d::Constant(0.5 * keys.resolution());
  // the box of the voxels [lo, lo + side) of each axis
  auto box = [&](const octomap::OcTreeKey& lo, int side) {
    octomap::OcTreeKey hi;
    for (int i = 0; i < 3; ++i) hi[i] = static_cast<octomap::key_type>(lo[i] + side - 1);
    return Eigen::AlignedBox3d(keys.centre(lo) - h, keys.centre(hi) + h);
  };
  auto compare = [&](std::uint64_t id, const BlockPrint& a, const BlockPrint& b) {
    constexpr int kB = ClassGrid::kBlockBits, kN = BlockPrint::kSubsPerAxis, kSide = 1 << BlockPrint::kSubBits;
    std::vector<Eigen::AlignedBox3d> subs;
    octomap::OcTreeKey lo;
    for (int i = 0; i < 3; ++i) lo[i] = static_cast<octomap::key_type>(((id >> (16 * i)) & 0xFFFF) << kB);
    for (std::size_t s = 0; s < a.sub.size(); ++s) {
      if (a.sub[s] == b.sub[s]) continue;
      const int sx = int(s) % kN, sy = (int(s) / kN) % kN, sz = int(s) / (kN * kN);
      const octomap::OcTreeKey sub_lo(static_cast<octomap::key_type>(lo[0] + sx * kSide),
                                      static_cast<octomap::key_type>(lo[1] + sy * kSide),
                                      static_cast<octomap::key_type>(lo[2] + sz * kSide));
      subs.push_back(box(sub_lo, kSide));
    }
    if (subs.empty()) return;
    c.num_subs += subs.size();
    c.boxes.push_back(box(lo, ClassGrid::kBlockSize));
    for (const Eigen::AlignedBox3d& b : subs) c.all.extend(b);
    c.subs.push_back(std::move(subs));
  };
  for (const auto& [id, print] : now) {
    const auto it = before.find(id);
    compare(id, it == before.end() ? none : it->second, print);
  }
  for (const auto& [id, print] : before) {
    if (now.find(id) == now.end()) compare(id, print, none);
  }
  return c;
}

/// Could the features of a -> b have read a changed block? `reach`: how far
/// from the segment the extractor reads.
bool touchesChange(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double reach, const ChangedBlocks& c) {
  if (c.boxes.empty()) return false;
  const Eigen::Vector3d r = Eigen::Vector3d::Constant(reach);
  Eigen::AlignedBox3d link(a.cwiseMin(b) - r, a.cwiseMax(b) + r);
  if (!link.intersects(c.all)) return false;
  auto meets = [&](const Eigen::AlignedBox3d& box) {
    return link.intersects(box) && segmentMeetsBox(a, b, Eigen::AlignedBox3d(box.min() - r, box.max() + r));
  };
  for (std::size_t j = 0; j < c.boxes.size(); ++j) {
    if (!meets(c.boxes[j])) continue;
    for (const Eigen::AlignedBox3d& sub : c.subs[j]) {
      if (meets(sub)) return true;
    }
  }
  return false;
}

}  // namespace

namespace {

/// Runs `work(model)` on `n_threads` threads, each with a clone of the model
/// (PathLossModel does not promise a thread-safe predict()), or on the
/// calling thread with the model itself when n_threads is 1.
/// A cell's connectivity through the graph from its p_link to each vertex
/// (NaN: no link); first_radio: the radio of the first vertex (-1: none).
void setConnectivity(const RadioGraph& graph, const std::vector<double>& p_to_vertex,
                     const std::vector<int>& vertex_of, SignalCell& cell) {
  const CellConnectivity c = connectCell(graph, p_to_vertex);
  cell.p_connected = c.p_connected;
  cell.hops = c.hops;
  cell.first_radio = -1;
  for (std::size_t r = 0; r < vertex_of.size(); ++r) {
    if (c.first_radio >= 0 && vertex_of[r] == c.first_radio) cell.first_radio = int(r);
  }
}

template <class Work>
void runWithModelClones(std::size_t n_threads, const PathLossModel& model, Work& work) {
  if (n_threads == 1) {
    work(model);
    return;
  }
  std::vector<std::unique_ptr<PathLossModel>> clones;
  for (std::size_t t = 0; t < n_threads; ++t) clones.push_back(model.clone());
  std::vector<std::thread> pool;
  for (std::size_t t = 0; t < n_threads; ++t) pool.emplace_back(std::ref(work), std::cref(*clones[t]));
  for (auto& th : pool) th.join();
}

/// computeSignalMap's cells from link fields: the radios are shared out to
/// the threads (each sweeps whole radios and predicts its links with its
/// own clone of the model), then each cell takes its best radio as the
/// per-link path does. The same result for any number of threads.
Expected<void> fieldSignalMap(const OccupancyMap& map, const LinkField& field, const PathLossModel& model,
                              const std::vector<StaticRadio>& radios, const SignalMapParams& p,
                              const RadioGraph* graph, const std::vector<int>& vertex_of, SignalMap& out,
                              const CancelToken* cancel) {
  const std::size_t n_cells = field.numCells(), n_radios = radios.size();
  struct LinkPrediction {
    double rss_dbm, std_db, p_link;
    unsigned char state;  // 0: no features, 1: a prediction, 2: predicted but not finite
  };
  std::vector<LinkPrediction> pred(n_cells * n_radios, LinkPrediction{0.0, 0.0, 0.0, 0});
  std::atomic<std::size_t> next_radio{0};
  std::mutex error_mutex;
  std::string error;
  auto work = [&](const PathLossModel& m) {
    try {
      std::vector<LinkFeatureSet> features;
      std::vector<unsigned char> ok;
      for (std::size_t r = next_radio++; r < n_radios; r = next_radio++) {
        if (!field.compute(map, r, features, ok, cancel)) break;
        for (std::size_t i = 0; i < n_cells; ++i) {
          if (i % 256 == 0 && isCancelled(cancel)) break;
          if (!ok[i]) continue;
          const Prediction pr = m.predictDistribution(features[i]);
          LinkPrediction& lp = pred[i * n_radios + r];
          lp.rss_dbm = radios[r].tx_power_dbm - pr.mean_db;
          lp.std_db = pr.std_db;
          lp.state = std::isfinite(lp.rss_dbm) ? 1 : 2;
          if (lp.state == 1) lp.p_link = pr.linkProbability(radios[r].tx_power_dbm, p.connectivity_threshold_dbm);
        }
      }
    } catch (const std::exception& e) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (error.empty()) error = std::string("signal map: ") + e.what();
      next_radio = n_radios;
    }
  };
  const std::size_t n_threads = std::max<std::size_t>(1, std::min<std::size_t>(std::size_t(p.threads), n_radios));
  runWithModelClones(n_threads, model, work);
  if (!error.empty()) return Expected<void>::failure(error);
  if (isCancelled(cancel)) return Expected<void>::failure(kCancelledError);

  // each cell: its best radio, as the per-link path
  const std::vector<Eigen::Vector3d>& cells = field.cells();
  std::vector<double> p_to_vertex;
  std::size_t links = 0;
  out.cells.reserve(n_cells);
  for (std::size_t i = 0; i < n_cells; ++i) {
    SignalCell cell;
    bool valid = false;
    if (graph) p_to_vertex.assign(graph->vertices.size(), std::numeric_limits<double>::quiet_NaN());
    for (std::size_t r = 0; r < n_radios; ++r) {
      const LinkPrediction& lp = pred[i * n_radios + r];
      if (lp.state == 0) continue;
      ++links;
      if (lp.state != 1) continue;
      if (!valid || lp.rss_dbm > cell.rss_dbm) {
        cell.rss_dbm = lp.rss_dbm;
        cell.best_radio = int(r);
        cell.rss_std_db = lp.std_db;
      }
      cell.p_link = valid ? std::max(cell.p_link, lp.p_link) : lp.p_link;
      valid = true;
      if (graph && vertex_of[r] >= 0) p_to_vertex[std::size_t(vertex_of[r])] = lp.p_link;
    }
    if (!valid) continue;
    if (graph) setConnectivity(*graph, p_to_vertex, vertex_of, cell);
    cell.position = cells[i];
    cell.connected = cell.rss_dbm >= p.connectivity_threshold_dbm;
    out.cells.push_back(cell);
  }
  out.links = links;
  return Expected<void>::success();
}

}  // namespace

namespace {

/// computeSignalMap's radios: at least one, each with a finite position and
/// transmit power.
Expected<void> checkRadios(const std::vector<StaticRadio>& radios) {
  if (radios.empty()) return Expected<void>::failure("signal map: no static radio");
  for (const StaticRadio& r : radios) {
    if (!r.position.allFinite()) {
      return Expected<void>::failure("signal map: radio '" + r.id + "' has a non-finite position");
    }
    if (!std::isfinite(r.tx_power_dbm)) {
      return Expected<void>::failure("signal map: radio '" + r.id + "' has a non-finite transmit power");
    }
  }
  return Expected<void>::success();
}

/// With a graph: each radio's vertex (-1: not in the graph); without one, all -1.
std::vector<int> radioVertices(const std::vector<StaticRadio>& radios, const RadioGraph* graph) {
  std::vector<int> vertex_of(radios.size(), -1);
  if (graph) {
    for (std::size_t r = 0; r < radios.size(); ++r) vertex_of[r] = graph->find(radios[r].id);
  }
  return vertex_of;
}

/// The link field of the cells and the radios' positions (an error: e.g. a
/// box too big for a field).
Expected<LinkField> radioLinkField(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                   const std::vector<Eigen::Vector3d>& cells, const std::vector<StaticRadio>& radios,
                                   const CancelToken* cancel) {
  std::vector<Eigen::Vector3d> positions;
  for (const StaticRadio& r : radios) positions.push_back(r.position);
  return LinkField::build(map, extractor, cells, positions, LinkFieldParams(), cancel);
}

/// Incremental refresh: which links keep the features of the previous one.
/// The cells a refresh starts from: found by a sweep of the map, or taken
/// over from the previous refresh when the map's version is the one that
/// refresh swept (SignalMap::cells_reused).
struct Sweep {
  std::vector<Eigen::Vector3d> cells;  // every candidate cell, sorted (before the max_cells bound)
  BlockPrints blocks;  // a sweep with a cache: the fingerprints
  std::uint64_t version = 0;  // the map's version throughout the sweep (0: it changed meanwhile, or no cache)
  bool reused = false;        // taken over: the fingerprints are the previous refresh's (`before.blocks`)
};

/// The sweep of a refresh (see Sweep): with a cache whose sweep was of
/// this version of the map and with these cell parameters, its cells.
Expected<Sweep> sweepCells(const OccupancyMap& map, const SignalMapParams& p, const SignalMapCache::Data& before,
                           bool cached, const CancelToken* cancel) {
  Sweep sweep;
  const std::uint64_t version = cached ? map.version() : 0;
  if (cached && before.valid && before.map_version != 0 && before.map_version == version &&
      sameCellParams(before.cell_params, p) && before.map_resolution_m == map.resolution()) {
    sweep.cells = before.candidates_cut ? before.candidates : before.cells;
    sweep.version = version;
    sweep.reused = true;
    return sweep;
  }
  auto all = allCells(map, p, cached ? &sweep.blocks : nullptr, cancel);
  if (!all) return Expected<Sweep>::failure(all.error());
  sweep.cells = std::move(all.value());
  // the tiles were read under views of their own: only a version that held throughout names what was swept
  if (cached && map.version() == version) sweep.version = version;
  return sweep;
}

struct ReusePlan {
  bool reuse = false;  // the previous refresh's features fit (same params, map resolution)
  /// reuse, and the same cells and radios in the same order: a link's slot
  /// is its slot before, so the previous features are kept where they lie
  /// (no copy of the reused ones) and only the recomputed links are written.
  bool same_layout = false;
  std::vector<std::ptrdiff_t> old_cell, old_radio;  // index in the previous refresh, -1: none
  ChangedBlocks changed;
};

/// The reuse plan of a refresh against the cache's previous one (`cached`:
/// there is a cache); sets out.blocks_changed with a cache.
ReusePlan planReuse(const SignalMapCache::Data& before, bool cached, const Sweep& sweep,
                    const std::vector<Eigen::Vector3d>& cells, const std::vector<StaticRadio>& radios,
                    const OccupancyMap& map, const FeatureParams& fp, const SignalMapParams& p, SignalMap& out) {
  ReusePlan plan;
  plan.reuse = cached && before.valid && sameFeatureParams(before.features_params, fp) &&
               sameCellParams(before.cell_params, p) && before.map_resolution_m == map.resolution();
  plan.old_cell.assign(cells.size(), -1);
  plan.old_radio.assign(radios.size(), -1);
  if (plan.reuse) {
    // a sweep taken over: the map is as the previous refresh swept it, no block changed
    if (!sweep.reused) plan.changed = changedBlocks(before.blocks, sweep.blocks, map.keys());
    out.blocks_changed = plan.changed.boxes.size();
    out.sub_blocks_changed = plan.changed.num_subs;
    const bool same_cells =
        before.cells.size() == cells.size() &&
        std::equal(cells.begin(), cells.end(), before.cells.begin(),
                   [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return bitsOf(a) == bitsOf(b); });
    if (same_cells) {  // a stable map: each cell where it was (no index needed)
      for (std::size_t i = 0; i < cells.size(); ++i) plan.old_cell[i] = std::ptrdiff_t(i);
    } else {
      std::unordered_map<PointBits, std::size_t, PointBitsHash> index;
      for (std::size_t i = 0; i < before.cells.size(); ++i) index.emplace(bitsOf(before.cells[i]), i);
      for (std::size_t i = 0; i < cells.size(); ++i) {
        const auto it = index.find(bitsOf(cells[i]));
        if (it != index.end()) plan.old_cell[i] = std::ptrdiff_t(it->second);
      }
    }
    bool same_radios = before.radios.size() == radios.size();
    for (std::size_t r = 0; r < radios.size(); ++r) {
      for (std::size_t o = 0; o < before.radios.size(); ++o) {
        if (bitsOf(before.radios[o]) == bitsOf(radios[r].position)) plan.old_radio[r] = std::ptrdiff_t(o);
      }
      same_radios = same_radios && plan.old_radio[r] == std::ptrdiff_t(r);
    }
    out.cells_matched = std::size_t(std::count_if(plan.old_cell.begin(), plan.old_cell.end(),
                                                  [](std::ptrdiff_t o) { return o >= 0; }));
    const std::size_t links = cells.size() * radios.size();
    plan.same_layout = same_cells && same_radios && before.features.size() == links &&
                       before.features_ok.size() == links;
  } else if (cached) {  // (nothing to compare with: every block and sub-block with a known voxel)
    const BlockPrints& blocks = sweep.reused ? before.blocks : sweep.blocks;
    out.blocks_changed = blocks.size();
    for (const auto& [id, print] : blocks) {
      out.sub_blocks_changed += std::size_t(std::count_if(print.sub.begin(), print.sub.end(),
                                                          [](std::uint64_t h) { return h != 0; }));
    }
  }
  return plan;
}

/// A cell of the per-link path: valid once a radio predicted it; computed
/// once this refresh reached it (the time budget may stop it before).
struct Slot {
  SignalCell cell;
  bool valid = false, computed = false;
};

/// The time budget of a refresh (SignalMapParams::max_refresh_s): over()
/// once the clock advanced by the budget since the start.
class RefreshBudget {
 public:
  RefreshBudget() = default;
  RefreshBudget(double budget_s, std::function<double()> clock) : budget_s_(budget_s), clock_(std::move(clock)) {
    if (!clock_) clock_ = [] { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); };
    start_s_ = clock_();
  }
  bool limited() const { return budget_s_ > 0.0; }
  bool over() const { return limited() && clock_() - start_s_ >= budget_s_; }

 private:
  double budget_s_ = 0.0, start_s_ = 0.0;
  std::function<double()> clock_;
};

/// What a refresh's predictions were made at: the model's revision (the
/// whole prediction), its meanRevision and its scale's noveltyRevision
/// (the parts, PathLossModel::PredictionParts).
struct Revisions {
  std::uint64_t whole = 0, mean = 0, novelty = 0;
  const ResidualScale* scale = nullptr;  // the model's (of() sets it)
  static Revisions of(const PathLossModel& m) {
    return {m.revision(), m.meanRevision(), m.uncertainty().noveltyRevision(), &m.uncertainty()};
  }
};

/// A worker's count of what its predictions took over: whole ones, means,
/// novelty terms, novelty searches brought up to date.
struct PredictionCounts {
  std::size_t whole = 0, means = 0, novelties = 0, novelties_updated = 0;
};

/// The per-link path of computeSignalMap: each link's features from the
/// extractor, or from the previous refresh where the map did not change
/// near the link; each cell takes its best radio. With `keep`, every link's
/// features are kept for the next refresh (kept_features, kept_ok: a row
/// per cell).
class PerLinkRefresh {
 public:
  using LinkPrediction = SignalMapCache::Data::LinkPrediction;
  /// `revisions`: the model's (Revisions::of). With the plan's
  /// same_layout, `in_place` is the previous refresh's predictions (those of
  /// `before`), written over where a link is predicted anew.
  PerLinkRefresh(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                 const std::vector<StaticRadio>& radios, const std::vector<Eigen::Vector3d>& cells,
                 const SignalMapParams& p, const RadioGraph* graph, const std::vector<int>& vertex_of,
                 const SignalMapCache::Data& before, const ReusePlan& plan, bool keep, const CancelToken* cancel,
                 const RefreshBudget& budget, std::size_t start, const Revisions& revisions,
                 std::vector<LinkPrediction>* in_place)
      : kept_features(keep && !plan.same_layout ? cells.size() * radios.size() : 0),
        kept_ok(keep ? cells.size() * radios.size() : 0, SignalMapCache::kNotComputed),
        map_(map), extractor_(extractor), fp_(extractor.params()), radios_(radios), cells_(cells), p_(p),
        graph_(graph), vertex_of_(vertex_of), before_(before), plan_(plan),
        margin_(2.0 * map.resolution()), wavelength_(fp_.wavelength_m()), keep_(keep), cancel_(cancel),
        budget_(budget), start_(cells.empty() ? 0 : start % cells.size()) {
    // the floor searches straight down from the antennas (a cell's for every
    // radio, a radio's for every cell): did one read a changed block? (Only
    // for the cells and radios of the refresh before: no other reuses.)
    if (plan.reuse && !plan.changed.boxes.empty()) {
      auto floorChanged = [&](const Eigen::Vector3d& a) {
        return touchesChange(a, a - Eigen::Vector3d(0.0, 0.0, fp_.floor_search_m), margin_, plan.changed);
      };
      cell_floor_changed_.resize(cells.size());
      for (std::size_t i = 0; i < cells.size(); ++i) {
        cell_floor_changed_[i] = plan.old_cell[i] >= 0 && floorChanged(cells[i]);
      }
      radio_floor_changed_.resize(radios.size());
      for (std::size_t r = 0; r < radios.size(); ++r) {
        radio_floor_changed_[r] = plan.old_radio[r] >= 0 && floorChanged(radios[r].position);
      }
    }
    const std::size_t links = cells.size() * radios.size();
    // the previous predictions hold for this model and threshold (per radio: for its power)
    const bool kept = plan.reuse && before.model_revision != 0 && before.predictions.size() == before.features_ok.size();
    reuse_predictions_ = kept && before.model_revision == revisions.whole &&
                         before.threshold_dbm == p.connectivity_threshold_dbm &&
                         before.tx_power_dbm.size() == before.radios.size();
    // (neither part reads the power nor the threshold)
    reuse_means_ = kept && before.mean_revision == revisions.mean;
    reuse_novelties_ = kept && before.novelty_revision == revisions.novelty;
    if (kept && !reuse_novelties_) added_refs_ = revisions.scale->referencesSince(before.novelty_state);
    same_power_.assign(radios.size(), 0);
    for (std::size_t r = 0; reuse_predictions_ && r < radios.size(); ++r) {
      const std::ptrdiff_t o = plan.old_radio[r];
      same_power_[r] = o >= 0 && before.tx_power_dbm[std::size_t(o)] == radios[r].tx_power_dbm;
    }
    if (!keep) return;
    if (plan.same_layout && in_place && in_place->size() == links) {
      predictions_ = in_place;
    } else {
      kept_predictions.assign(links, LinkPrediction());
      predictions_ = &kept_predictions;
    }
  }

  /// Computes every cell on n_threads threads, each with its own clone of
  /// the model: rounds of cells taken one at a time (dynamic load balance;
  /// the result of a cell does not depend on which thread computed it, nor
  /// under which view), each round under one read view. Sets out.links and
  /// out.links_reused, appends the valid cells to out.cells.
  Expected<void> run(const PathLossModel& model, SignalMap& out) {
    slots_.assign(cells_.size(), Slot());
    const std::size_t n_threads =
        std::max<std::size_t>(1, std::min<std::size_t>(std::size_t(p_.threads), cells_.size()));
    Rendezvous rendezvous(n_threads);
    auto work = [&](const PathLossModel& m) { worker(m, rendezvous); };
    runWithModelClones(n_threads, model, work);
    if (!error_.empty()) return Expected<void>::failure(error_);
    if (isCancelled(cancel_)) return Expected<void>::failure(kCancelledError);
    out.links = links_;
    out.links_reused = links_reused_;
    out.predictions_reused = predictions_reused_;
    out.means_reused = means_reused_;
    out.novelties_reused = novelties_reused_;
    out.novelties_updated = novelties_updated_;
    collect(out);
    return Expected<void>::success();
  }

  /// With keep: every link's features (a row per cell), or, with the plan's
  /// same_layout, empty: the previous refresh's features are kept in place
  /// and `fresh` holds the links computed anew (keepRefresh writes them in).
  std::vector<LinkFeatureSet> kept_features;
  std::vector<std::pair<std::size_t, LinkFeatureSet>> fresh;  // (slot, features)
  std::vector<unsigned char> kept_ok;
  /// With keep and without in_place: every link's prediction (a row per cell).
  std::vector<LinkPrediction> kept_predictions;
  /// Where this refresh's predictions are (kept_predictions or in_place; nullptr without keep).
  bool predictionsInPlace() const { return predictions_ && predictions_ != &kept_predictions; }
  std::vector<SignalCell> kept_results;      // with keep: per cell, its value in the map
  std::vector<unsigned char> kept_valid;     // with keep: per cell, in the map
  std::size_t next_start = 0;                // the cell the next refresh starts at

 private:
  /// The map's cells in their order: the computed ones and, for the others
  /// (the budget stopped the refresh before them), the previous refresh's
  /// values, one refresh older. Sets cells_computed, partial, next_start
  /// (the first cell not reached, in the order the refresh took them).
  void collect(SignalMap& out) {
    const std::size_t n = slots_.size();
    if (keep_) {
      kept_results.assign(n, SignalCell());
      kept_valid.assign(n, 0);
    }
    out.cells.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
      const Slot& s = slots_[i];
      const SignalCell* cell = s.valid ? &s.cell : nullptr;
      SignalCell carried;
      if (s.computed) {
        ++out.cells_computed;
      } else if (keep_) {
        carryFeatures(i);
      }
      if (!s.computed && plan_.reuse && plan_.old_cell[i] >= 0 && before_.result_valid.size() == before_.cells.size() &&
          before_.result_valid[std::size_t(plan_.old_cell[i])]) {
        carried = before_.results[std::size_t(plan_.old_cell[i])];
        carried.position = cells_[i];
        ++carried.age_refreshes;
        cell = &carried;
      }
      if (!cell) continue;
      out.cells.push_back(*cell);
      if (keep_) {
        kept_results[i] = *cell;
        kept_valid[i] = 1;
      }
    }
    out.partial = out.cells_computed < n;
    next_start = start_;
    for (std::size_t k = 0; k < n; ++k) {
      if (!slots_[(start_ + k) % n].computed) {
        next_start = (start_ + k) % n;
        break;
      }
    }
  }

  /// One worker thread: rounds of cells until none is left (or one failed,
  /// the token is set, the budget is over). The k-th cell taken is cell
  /// (start_ + k) mod n.
  void worker(const PathLossModel& m, Rendezvous& rendezvous) {
    std::size_t my_links = 0, my_reused = 0;
    PredictionCounts my_predictions;
    std::vector<std::pair<std::size_t, LinkFeatureSet>> my_fresh;  // same_layout: the links computed anew
    std::vector<double> p_to_vertex;  // a cell's p_link to each graph vertex (NaN: no link)
    bool go_on = true;
    while (go_on) {
      try {
        MapReadView view = map_.read();
        LinkFeatureExtractor::BatchCache link_cache;  // lives with this round's view only
        const auto round_end = Clock::now() + kRound;
        // the token and the budget are polled per cell (one cell: its links to every radio, ~1 ms)
        while (!failed_ && !isCancelled(cancel_) && !over_budget_) {
          const std::size_t k = next_cell_++;
          if (k >= cells_.size()) break;
          computeCell(view, link_cache, m, (start_ + k) % cells_.size(), p_to_vertex, my_fresh, my_links, my_reused,
                      my_predictions);
          if (budget_.over()) over_budget_ = true;
          if (Clock::now() >= round_end) break;
        }
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(error_mutex_);
        if (error_.empty()) error_ = std::string("signal map: ") + e.what();
        failed_ = true;
      }
      // every view is released here: a waiting scan integration gets in
      go_on = rendezvous.arriveAndWait(
          [&] { return !failed_ && !isCancelled(cancel_) && !over_budget_ && next_cell_ < cells_.size(); });
    }
    links_ += my_links;
    links_reused_ += my_reused;
    predictions_reused_ += my_predictions.whole;
    means_reused_ += my_predictions.means;
    novelties_reused_ += my_predictions.novelties;
    novelties_updated_ += my_predictions.novelties_updated;
    if (!my_fresh.empty()) {
      std::lock_guard<std::mutex> lock(error_mutex_);  // (it guards `fresh` too)
      fresh.insert(fresh.end(), std::make_move_iterator(my_fresh.begin()), std::make_move_iterator(my_fresh.end()));
    }
  }

  /// Cell i from each radio: its best radio, largest p_link, connectivity.
  void computeCell(MapReadView& view, LinkFeatureExtractor::BatchCache& link_cache, const PathLossModel& m,
                   std::size_t i, std::vector<double>& p_to_vertex,
                   std::vector<std::pair<std::size_t, LinkFeatureSet>>& my_fresh, std::size_t& my_links,
                   std::size_t& my_reused, PredictionCounts& my_predictions) {
    Slot& s = slots_[i];
    s.computed = true;
    for (std::size_t r = 0; keep_ && r < radios_.size(); ++r) kept_ok[i * radios_.size() + r] = 0;
    if (graph_) p_to_vertex.assign(graph_->vertices.size(), std::numeric_limits<double>::quiet_NaN());
    for (std::size_t r = 0; r < radios_.size(); ++r) {
      Expected<LinkFeatureSet> f = Expected<LinkFeatureSet>::failure("");
      std::size_t from = kNone;
      const LinkFeatureSet* features = linkFeatures(view, link_cache, i, r, f, my_fresh, my_reused, from);
      if (!features) continue;
      const LinkPrediction lp = linkPrediction(m, *features, r, from, my_predictions);
      if (predictions_) (*predictions_)[i * radios_.size() + r] = lp;
      const double rss = lp.rss_dbm;
      ++my_links;
      if (!std::isfinite(rss)) continue;
      const double p_link = lp.p_link;
      if (!s.valid || rss > s.cell.rss_dbm) {
        s.cell.rss_dbm = rss;
        s.cell.best_radio = int(r);
        s.cell.rss_std_db = lp.std_db;
      }
      s.cell.p_link = s.valid ? std::max(s.cell.p_link, p_link) : p_link;
      s.valid = true;
      if (graph_ && vertex_of_[r] >= 0) p_to_vertex[std::size_t(vertex_of_[r])] = p_link;
    }
    if (graph_ && s.valid) setConnectivity(*graph_, p_to_vertex, vertex_of_, s.cell);
    if (s.valid) {
      s.cell.position = cells_[i];
      s.cell.connected = s.cell.rss_dbm >= p_.connectivity_threshold_dbm;
    }
  }

  /// The prediction of radio r's link with these features: the previous
  /// refresh's (`from`: its index there, kNone if the features are new)
  /// while it holds (reuse_predictions_, the radio's power), else the model's.
  LinkPrediction linkPrediction(const PathLossModel& m, const LinkFeatureSet& features, std::size_t r,
                                std::size_t from, PredictionCounts& my_predictions) const {
    if (from != kNone && reuse_predictions_ && same_power_[r]) {
      ++my_predictions.whole;
      return before_.predictions[from];
    }
    // the costly parts from the previous refresh where they hold (the same values: the features are)
    PathLossModel::PredictionParts parts;
    const LinkPrediction* old = from != kNone ? &before_.predictions[from] : nullptr;
    if (old && reuse_means_) {
      parts.unbounded_db = old->unbounded_db;
      ++my_predictions.means;
    } else {
      parts.unbounded_db = m.meanPart(features);
    }
    LinkPrediction lp;
    if (old && reuse_novelties_) {
      lp.novelty = old->novelty;
      parts.novelty_past = m.uncertainty().noveltyPartOf(lp.novelty);
      ++my_predictions.novelties;
    } else if (old && added_refs_) {
      lp.novelty = old->novelty;
      bool searched_all = false;
      parts.novelty_past = m.uncertainty().noveltyPartUpdated(features, lp.novelty, *added_refs_, &searched_all);
      if (!searched_all) ++my_predictions.novelties_updated;
    } else {
      parts.novelty_past = m.uncertainty().noveltyPart(features, lp.novelty);
    }
    const Prediction pred = m.predictDistribution(features, parts);
    lp.unbounded_db = parts.unbounded_db;
    lp.rss_dbm = radios_[r].tx_power_dbm - pred.mean_db;
    lp.std_db = pred.std_db;
    lp.p_link = std::isfinite(lp.rss_dbm)
                    ? pred.linkProbability(radios_[r].tx_power_dbm, p_.connectivity_threshold_dbm)
                    : std::numeric_limits<double>::quiet_NaN();
    return lp;
  }

  /// The features of radio r -> cell i (nullptr: none): the previous
  /// refresh's (`from`: their index there) if the link could not have read
  /// a changed block, else the extractor's (into `f`; `from` kNone). Kept
  /// with `keep`.
  const LinkFeatureSet* linkFeatures(MapReadView& view, LinkFeatureExtractor::BatchCache& link_cache, std::size_t i,
                                     std::size_t r, Expected<LinkFeatureSet>& f,
                                     std::vector<std::pair<std::size_t, LinkFeatureSet>>& my_fresh,
                                     std::size_t& my_reused, std::size_t& from) {
    const LinkFeatureSet* features = nullptr;
    const std::size_t slot = i * radios_.size() + r;
    const std::size_t o = reusable(i, r);
    const bool reused = o != kNone;
    if (reused && before_.features_ok[o]) {
      features = &before_.features[o];
      from = o;
      ++my_reused;
    }
    if (!reused) {
      f = extractor_.compute(view, radios_[r].position, cells_[i], link_cache);
      if (f) features = &f.value();
    }
    if (keep_ && features) {
      if (!plan_.same_layout) {
        kept_features[slot] = *features;
      } else if (!reused) {  // (a reused link's features stay where they are: slot o is this slot)
        my_fresh.emplace_back(slot, *features);
      }
      kept_ok[slot] = 1;
    }
    return features;
  }

  static constexpr std::size_t kNone = std::size_t(-1);

  /// The previous refresh's link of radio r -> cell i (its index in
  /// before_.features) if its features still hold: the same cell and radio
  /// position, computed then (not stopped by its budget), and no changed
  /// block within what its features read; else kNone.
  ///
  /// What LinkFeatureExtractor reads of the map, two voxels added for the
  /// voxels a traversal meets: the segment (line of sight, the diffraction
  /// sweep's samples), within end_clearance_m of the antennas, the floor
  /// straight down from each antenna (floor_search_m), and around each
  /// sample of the sweep its Fresnel radius (fresnel_search_factor, largest
  /// at the middle) or, at a sample inside an obstacle, as far as its
  /// search used the map (LinkFeatureSet::read_reach_m, at most
  /// max_edge_search_m). The computation is the same function of the same
  /// voxels as long as none of those it read changed: what it reads next
  /// depends only on what it read so far. (A refused link: max_edge_search_m.)
  std::size_t reusable(std::size_t i, std::size_t r) const {
    if (!plan_.reuse || plan_.old_cell[i] < 0 || plan_.old_radio[r] < 0) return kNone;
    const std::size_t o = std::size_t(plan_.old_cell[i]) * before_.radios.size() + std::size_t(plan_.old_radio[r]);
    if (before_.features_ok[o] == SignalMapCache::kNotComputed) return kNone;
    if (plan_.changed.boxes.empty()) return o;
    if (cell_floor_changed_[i] || radio_floor_changed_[r]) return kNone;
    const double d = (cells_[i] - radios_[r].position).norm();
    double reach =
        std::max(fp_.end_clearance_m, fp_.fresnel_search_factor * fresnelRadius_m(0.5 * d, 0.5 * d, wavelength_));
    reach = std::max(reach, before_.features_ok[o] == 1 ? before_.features[o].read_reach_m : fp_.max_edge_search_m);
    return touchesChange(radios_[r].position, cells_[i], reach + margin_, plan_.changed) ? kNone : o;
  }

  /// With keep, for a cell this refresh did not reach: the previous
  /// features of its links that still hold (the others: kNotComputed).
  void carryFeatures(std::size_t i) {
    for (std::size_t r = 0; r < radios_.size(); ++r) {
      const std::size_t o = reusable(i, r), slot = i * radios_.size() + r;
      if (o == kNone) continue;
      kept_ok[slot] = before_.features_ok[o];
      if (kept_ok[slot] && !plan_.same_layout) kept_features[slot] = before_.features[o];
    }
  }

  const OccupancyMap& map_;
  const LinkFeatureExtractor& extractor_;
  const FeatureParams& fp_;
  const std::vector<StaticRadio>& radios_;
  const std::vector<Eigen::Vector3d>& cells_;
  const SignalMapParams& p_;
  const RadioGraph* graph_;
  const std::vector<int>& vertex_of_;
  const SignalMapCache::Data& before_;
  const ReusePlan& plan_;
  const double margin_, wavelength_;  // margin_: two voxels
  std::vector<unsigned char> cell_floor_changed_, radio_floor_changed_;  // with changed blocks: see the constructor
  const bool keep_;
  const CancelToken* cancel_;
  const RefreshBudget& budget_;
  const std::size_t start_;
  std::atomic<bool> over_budget_{false};
  std::vector<Slot> slots_;
  std::atomic<std::size_t> next_cell_{0};
  std::atomic<std::size_t> links_{0}, links_reused_{0}, predictions_reused_{0}, means_reused_{0},
      novelties_reused_{0}, novelties_updated_{0};
  bool reuse_predictions_ = false;
  bool reuse_means_ = false, reuse_novelties_ = false;  // the parts of a link predicted anew
  std::optional<std::vector<std::size_t>> added_refs_;  // else: the references taken since (noveltyPartUpdated)
  std::vector<unsigned char> same_power_;  // per radio: its power is the previous refresh's
  std::vector<LinkPrediction>* predictions_ = nullptr;
  std::atomic<bool> failed_{false};
  std::mutex error_mutex_;
  std::string error_;
};

/// Keeps this refresh in the cache for the next one.
/// With the plan's same_layout the previous refresh's features (`before`)
/// are taken over and the links computed anew written into them.
void keepRefresh(SignalMapCache& cache, const FeatureParams& fp, const SignalMapParams& p, const OccupancyMap& map,
                 Sweep&& sweep, const std::vector<Eigen::Vector3d>& cells, const std::vector<StaticRadio>& radios,
                 const ReusePlan& plan, SignalMapCache::Data& before, PerLinkRefresh& refresh,
                 const Revisions& revisions, bool partial) {
  SignalMapCache::Data& d = SignalMapCacheAccess::data(cache);
  d.valid = true;
  d.features_params = fp;
  d.cell_params = p;
  d.map_resolution_m = map.resolution();
  d.blocks = sweep.reused ? std::move(before.blocks) : std::move(sweep.blocks);
  d.map_version = sweep.version;
  d.candidates_cut = sweep.cells.size() != cells.size();
  if (d.candidates_cut) d.candidates = std::move(sweep.cells);
  d.cells = cells;
  d.radios.clear();
  for (const StaticRadio& r : radios) d.radios.push_back(r.position);
  if (plan.same_layout) {
    d.features = std::move(before.features);
    for (auto& [slot, f] : refresh.fresh) d.features[slot] = std::move(f);
  } else {
    d.features = std::move(refresh.kept_features);
  }
  d.features_ok = std::move(refresh.kept_ok);
  d.predictions = refresh.predictionsInPlace() ? std::move(before.predictions) : std::move(refresh.kept_predictions);
  // a refresh stopped at its budget left the cells it did not reach with older predictions
  d.model_revision = partial ? 0 : revisions.whole;
  d.mean_revision = partial ? 0 : revisions.mean;
  d.novelty_revision = partial ? 0 : revisions.novelty;
  d.novelty_state = partial ? ResidualScale::NoveltyState() : revisions.scale->noveltyState();
  d.threshold_dbm = p.connectivity_threshold_dbm;
  d.tx_power_dbm.clear();
  for (const StaticRadio& r : radios) d.tx_power_dbm.push_back(r.tx_power_dbm);
  d.results = std::move(refresh.kept_results);
  d.result_valid = std::move(refresh.kept_valid);
  d.next_start = refresh.next_start;
}

}  // namespace

namespace {

/// computeSignalMap once the cache's previous refresh is taken out of it
/// (`before`; the cache is empty meanwhile and is refilled on success,
/// when `before`'s features may be taken over: see keepRefresh).
Expected<SignalMap> refreshSignalMap(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                     const PathLossModel& model, const std::vector<StaticRadio>& radios,
                                     const SignalMapParams& p, const RadioGraph* graph, SignalMapCache* cache,
                                     SignalMapCache::Data& before, const CancelToken* cancel) {
  using Result = Expected<SignalMap>;
  const auto start = Clock::now();
  if (const Expected<void> st = checkParams(map, p); !st) return Result::failure(st.error());
  if (const Expected<void> st = checkRadios(radios); !st) return Result::failure(st.error());
  if (isCancelled(cancel)) return Result::failure(kCancelledError);
  // the budget needs the cache: the next refresh goes on where this one stopped
  const RefreshBudget budget = cache && p.max_refresh_s > 0.0
                                   ? RefreshBudget(p.max_refresh_s, SignalMapCacheAccess::clock(*cache))
                                   : RefreshBudget();
  const std::vector<int> vertex_of = radioVertices(radios, graph);

  SignalMap out;
  out.radios = radios;
  out.has_connectivity = graph != nullptr;
  out.connectivity_threshold_dbm = p.connectivity_threshold_dbm;
  out.resolution_m = p.resolution_m;
  Expected<Sweep> swept = sweepCells(map, p, before, cache != nullptr, cancel);
  if (!swept) return Result::failure(swept.error());
  Sweep& sweep = swept.value();
  out.cells_reused = sweep.reused;
  std::vector<Eigen::Vector3d> cells = sweep.cells;
  out.candidate_cells = cells.size();
  if (cells.size() > p.max_cells) {
    std::vector<Eigen::Vector3d> robots;  // the graph's robots: the cells around them are the ones advised from
    if (graph) {
      for (const RadioVertex& v : graph->vertices) {
        if (v.kind == RadioVertexKind::kRobot) robots.push_back(v.position_m);
      }
    }
    boundCells(cells, p.max_cells, &robots);
    out.truncated = true;
  }

  if (p.link_field) {
    const Expected<LinkField> field = radioLinkField(map, extractor, cells, radios, cancel);
    if (field) {
      const Expected<void> done = fieldSignalMap(map, field.value(), model, radios, p, graph, vertex_of, out, cancel);
      if (!done) return Result::failure(done.error());
      out.link_field = true;
      out.links_reused = 0;
      out.cells_computed = cells.size();
      out.compute_s = std::chrono::duration<double>(Clock::now() - start).count();
      return out;
    }
    if (field.error() == kCancelledError) return Result::failure(field.error());
    // else (a box too big for a field): the per-link features below
  }

  const FeatureParams& fp = extractor.params();
  const ReusePlan plan = planReuse(before, cache != nullptr, sweep, cells, radios, map, fp, p, out);
  PerLinkRefresh refresh(map, extractor, radios, cells, p, graph, vertex_of, before, plan, cache != nullptr, cancel,
                         budget, plan.reuse ? before.next_start : 0, Revisions::of(model), &before.predictions);
  if (const Expected<void> done = refresh.run(model, out); !done) {
    // (a cancelled refresh gives `before` back to the cache: its predictions may be partly this model's now)
    if (refresh.predictionsInPlace()) before.model_revision = 0;
    return Result::failure(done.error());
  }
  if (cache) {
    keepRefresh(*cache, fp, p, map, std::move(sweep), cells, radios, plan, before, refresh, Revisions::of(model),
                out.partial);
  }
  out.compute_s = std::chrono::duration<double>(Clock::now() - start).count();
  return out;
}

}  // namespace

Expected<SignalMap> computeSignalMap(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                     const PathLossModel& model, const std::vector<StaticRadio>& radios,
                                     const SignalMapParams& p, const RadioGraph* graph, SignalMapCache* cache,
                                     const CancelToken* cancel) {
  // the cache is rebuilt by the refresh; on an error it is left empty, on a
  // cancellation it gets the previous refresh back (the next one stays incremental)
  SignalMapCache::Data before;
  if (cache) {
    before = std::move(SignalMapCacheAccess::data(*cache));
    cache->clear();
  }
  Expected<SignalMap> out = refreshSignalMap(map, extractor, model, radios, p, graph, cache, before, cancel);
  if (!out && cache && out.error() == kCancelledError) SignalMapCacheAccess::data(*cache) = std::move(before);
  return out;
}

Expected<void> writeSignalMapCsv(const std::string& path, const SignalMap& m) {
  for (const StaticRadio& r : m.radios) {
    if (r.id.find_first_of(",\n\r") != std::string::npos) {
      return Expected<void>::failure(path + ": radio id '" + r.id +
                                     "' cannot be written to CSV (contains a comma or a line break)");
    }
  }
  std::ostringstream out;
  out << "x_m,y_m,z_m,rss_dbm,best_radio_id,connected,rss_std_db,p_link"
      << (m.has_connectivity ? ",p_connected,first_radio_id,hops" : "") << "\n"
      << std::fixed;
  for (const SignalCell& c : m.cells) {
    const std::string id = c.best_radio >= 0 && std::size_t(c.best_radio) < m.radios.size()
                               ? m.radios[std::size_t(c.best_radio)].id
                               : std::string();
    out << std::setprecision(3) << c.position.x() << "," << c.position.y() << "," << c.position.z() << ","
        << std::setprecision(2) << c.rss_dbm << "," << id << "," << (c.connected ? 1 : 0) << "," << c.rss_std_db
        << "," << std::setprecision(4) << c.p_link;
    if (m.has_connectivity) {
      const std::string first = c.first_radio >= 0 && std::size_t(c.first_radio) < m.radios.size()
                                    ? m.radios[std::size_t(c.first_radio)].id
                                    : std::string();
      out << "," << c.p_connected << "," << first << "," << c.hops;
    }
    out << "\n";
  }
  return writeFileAtomically(path, out.str());
}

}  // namespace propeml
