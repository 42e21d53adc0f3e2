// propeml_bench: each propeml operation side by side with the plain OctoMap
// calls a user would otherwise write, in the same run.
//
//   build-release/devel/lib/propeml/propeml_bench            (all)
//   build-release/devel/lib/propeml/propeml_bench --benchmark_filter=Insert
//
// Not part of the test run: speed is measured here, not asserted in tests.

#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <random>
#include <thread>

#include "propeml/decisions/connectivity_map.h"
#include "propeml/ros/periodic_worker.h"
#include "propeml/features/link_features.h"
#include "propeml/models/mlp.h"
#include "propeml/models/models.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/map/scan_store.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/io/io.h"
#include "propeml/io/mission.h"
#include "propeml/io/synthetic.h"
#include "octree_leaves.h"

namespace {

using propeml::VoxelClass;

// --- scan insertion: 16 x 1024 rays in a 4 m x 3 m tunnel ------------------------

constexpr int kScanCycle = 100;  // origins 0.1 m apart, then repeated

struct ScanSet {
  std::vector<Eigen::Vector3d> origins;
  std::vector<std::vector<Eigen::Vector3f>> points;  // as propeml takes them
  std::vector<octomap::Pointcloud> clouds;           // as OctoMap takes them
};

const ScanSet& tunnelScans() {
  static const ScanSet set = [] {
    ScanSet s;
    const propeml::BoxWorld world = propeml::straightTunnel(200.0, 4.0, 3.0);
    propeml::LidarModel lidar;  // 16 x 1024, +-15 deg
    lidar.range_noise_m = 0.02;
    for (int i = 0; i < kScanCycle; ++i) {
      const Eigen::Vector3d o(50.0 + 0.1 * i, 0.3, 1.0);
      s.origins.push_back(o);
      s.points.push_back(propeml::simulateScan(world, o, lidar, std::uint64_t(i)));
      octomap::Pointcloud pc;
      for (const auto& p : s.points.back()) pc.push_back(p.x(), p.y(), p.z());
      s.clouds.push_back(pc);
    }
    return s;
  }();
  return set;
}

propeml::MapParams mapParams(double resolution) {
  propeml::MapParams p;
  p.resolution_m = resolution;
  return p;
}

void insertScans(benchmark::State& state, bool surface_planes) {
  const double res = state.range(0) / 10.0;
  const ScanSet& scans = tunnelScans();
  propeml::MapParams mp = mapParams(res);
  mp.surface_planes = surface_planes;
  propeml::OccupancyMap map(mp);
  std::size_t i = 0, points = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % scans.origins.size();
    auto st = map.insertScan(scans.origins[k], scans.points[k]);
    benchmark::DoNotOptimize(st);
    points += scans.points[k].size();
  }
  state.SetItemsProcessed(std::int64_t(points));
  state.counters["points_per_s"] = benchmark::Counter(double(points), benchmark::Counter::kIsRate);
}

/// propeml's integration (surface planes on, the default).
void BM_InsertScan_Propeml(benchmark::State& state) { insertScans(state, true); }
/// The same without the surface planes (map.surface_planes = false): their cost.
void BM_InsertScan_PropemlNoPlanes(benchmark::State& state) { insertScans(state, false); }

/// An OcTree with the map's occupancy model (hit, miss, clamping).
std::unique_ptr<octomap::OcTree> octreeLike(const propeml::MapParams& p) {
  auto tree = std::make_unique<octomap::OcTree>(p.resolution_m);
  tree->setProbHit(p.prob_hit);
  tree->setProbMiss(p.prob_miss);
  tree->setClampingThresMin(p.clamping_min);
  tree->setClampingThresMax(p.clamping_max);
  return tree;
}


/// Scan k of the tunnel's cycle into `tree` with OcTree::insertPointCloud; returns its points.
std::size_t insertOctoMapScan(octomap::OcTree& tree, const ScanSet& scans, std::size_t k, double max_range_m,
                              bool lazy) {
  const Eigen::Vector3d& o = scans.origins[k];
  tree.insertPointCloud(scans.clouds[k], octomap::point3d(float(o.x()), float(o.y()), float(o.z())), max_range_m,
                        lazy);
  return scans.clouds[k].size();
}

/// One scan per iteration into `tree`; lazy: one updateInnerOccupancy() per
/// cycle of kScanCycle scans (in the timed iteration of the cycle's last
/// scan). Returns the scans inserted.
std::size_t timeOctoMapInserts(benchmark::State& state, octomap::OcTree& tree, const ScanSet& scans,
                               double max_range_m, bool lazy) {
  std::size_t i = 0, points = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % scans.origins.size();
    points += insertOctoMapScan(tree, scans, k, max_range_m, lazy);
    if (lazy && k + 1 == scans.origins.size()) tree.updateInnerOccupancy();
  }
  state.SetItemsProcessed(std::int64_t(points));
  state.counters["points_per_s"] = benchmark::Counter(double(points), benchmark::Counter::kIsRate);
  return i;
}

/// OcTree::insertPointCloud per scan, eager (lazy_eval = false): the
/// inner nodes are updated (and pruned) after every scan.
void BM_InsertScan_OctoMap(benchmark::State& state) {
  const ScanSet& scans = tunnelScans();
  const propeml::MapParams p = mapParams(state.range(0) / 10.0);
  const std::unique_ptr<octomap::OcTree> tree = octreeLike(p);
  timeOctoMapInserts(state, *tree, scans, p.max_range_m, false);
}

/// OctoMap's fastest equivalent path: insertPointCloud(..., lazy_eval =
/// true) per scan and one updateInnerOccupancy() per cycle of kScanCycle
/// scans. After timing, the tree's leaves are checked against an eager
/// tree of the same scans.
void BM_InsertScan_OctoMapLazy(benchmark::State& state) {
  const ScanSet& scans = tunnelScans();
  const propeml::MapParams p = mapParams(state.range(0) / 10.0);
  const std::unique_ptr<octomap::OcTree> tree = octreeLike(p);
  const std::size_t n = timeOctoMapInserts(state, *tree, scans, p.max_range_m, true);
  // The same scans, in the same order, eagerly (untimed): the same leaves.
  const std::unique_ptr<octomap::OcTree> eager = octreeLike(p);
  for (std::size_t j = 0; j < n; ++j) insertOctoMapScan(*eager, scans, j % scans.origins.size(), p.max_range_m, false);
  const std::size_t differ = propeml::bench::leafDifferences(*tree, *eager);
  state.counters["leaves_differing"] = double(differ);
  if (differ != 0 || tree->size() == 0) state.SkipWithError("the lazy tree's leaves differ from the eager tree's");
}

// Same iteration count for all, so all build the same map.
BENCHMARK(BM_InsertScan_Propeml)->Arg(2)->Arg(5)->Iterations(kScanCycle)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_InsertScan_PropemlNoPlanes)->Arg(2)->Arg(5)->Iterations(kScanCycle)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_InsertScan_OctoMap)->Arg(2)->Arg(5)->Iterations(kScanCycle)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_InsertScan_OctoMapLazy)->Arg(2)->Arg(5)->Iterations(kScanCycle)->Unit(benchmark::kMillisecond);

// --- line-of-sight class counts for 50 m and 150 m links --------------------------

/// A 200 m drift (4 m x 3 m) scanned every 2 m, at 0.5 m; with or without
/// surface planes (the same OcTree and voxel classes either way).
const propeml::OccupancyMap& driftMap(bool surface_planes) {
  static std::map<bool, std::unique_ptr<propeml::OccupancyMap>> maps;
  std::unique_ptr<propeml::OccupancyMap>& map = maps[surface_planes];
  if (!map) map = [surface_planes] {
    propeml::MapParams p = mapParams(0.5);
    p.surface_planes = surface_planes;
    auto m = std::make_unique<propeml::OccupancyMap>(p);
    const propeml::BoxWorld world = propeml::straightTunnel(200.0, 4.0, 3.0);
    propeml::LidarModel lidar;
    lidar.azimuth_steps = 512;
    for (int i = 0; i <= 100; ++i) {
      const Eigen::Vector3d o(2.0 * i, 0.0, 1.0);
      (void)m->insertScan(o, propeml::simulateScan(world, o, lidar, std::uint64_t(i)));
    }
    return m;
  }();
  return *map;
}

/// The drift map as an OcTree (built once): the plain OctoMap baseline.
const octomap::OcTree& driftTree() {
  static const std::unique_ptr<octomap::OcTree> tree = driftMap(false).toOcTree();
  return *tree;
}

struct Link {
  Eigen::Vector3d tx, rx;
};

/// 256 links of a given length, starting in the drift, pointing mostly
/// along it (some leave it through a wall).
const std::vector<Link>& links(int length_m) {
  static std::map<int, std::vector<Link>> cache;
  auto& v = cache[length_m];
  if (v.empty()) {
    std::mt19937 rng{static_cast<std::uint32_t>(length_m)};
    std::uniform_real_distribution<double> x(1.0, 199.0 - length_m), y(-1.8, 1.8), z(0.3, 2.7), dy(-0.02, 0.02),
        dz(-0.01, 0.01);
    for (int i = 0; i < 256; ++i) {
      const Eigen::Vector3d tx(x(rng), y(rng), z(rng));
      const Eigen::Vector3d dir = Eigen::Vector3d(1.0, dy(rng), dz(rng)).normalized();
      v.push_back({tx, tx + length_m * dir});
    }
  }
  return v;
}

struct Counts {
  int c[4] = {0, 0, 0, 0};
  bool operator==(const Counts& o) const {
    return c[0] == o.c[0] && c[1] == o.c[1] && c[2] == o.c[2] && c[3] == o.c[3];
  }
};

Counts countsPropeml(propeml::MapReadView& view, const Link& l) {
  const propeml::ClassTally t = view.tally(l.tx, l.rx);
  Counts n;
  for (int i = 0; i < 4; ++i) n.c[i] = t.count[std::size_t(i)];
  return n;
}

/// What a user would write with OctoMap alone: computeRayKeys, the end voxel,
/// and a search per key.
Counts countsOctoMap(const propeml::OccupancyMap& map, const octomap::OcTree& tree, octomap::KeyRay& ray,
                     const Link& l) {
  Counts n;
  const octomap::point3d a(float(l.tx.x()), float(l.tx.y()), float(l.tx.z()));
  const octomap::point3d b(float(l.rx.x()), float(l.rx.y()), float(l.rx.z()));
  tree.computeRayKeys(a, b, ray);
  auto classify = [&](const octomap::OcTreeKey& k) {
    const octomap::OcTreeNode* node = tree.search(k);
    ++n.c[int(node ? map.classify(node->getLogOdds()) : VoxelClass::kUnknown)];
  };
  for (const auto& k : ray) classify(k);
  classify(tree.coordToKey(b));
  return n;
}

/// Times propeml's class counts over the links, one read view per link.
void timeLosCounts(benchmark::State& state, const propeml::OccupancyMap& map, const std::vector<Link>& ls) {
  std::size_t i = 0;
  for (auto _ : state) {
    auto view = map.read();
    Counts n = countsPropeml(view, ls[i++ % ls.size()]);
    benchmark::DoNotOptimize(n);
  }
  state.counters["links_per_s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

/// The raw voxel classes (no surface planes): exactly OctoMap's answer.
void BM_LosCounts_Propeml(benchmark::State& state) {
  const auto& map = driftMap(false);
  const auto& ls = links(int(state.range(0)));
  // Same answers as the OctoMap way, checked once before timing.
  {
    octomap::KeyRay ray;
    auto view = map.read();
    for (const Link& l : ls) {
      if (!(countsPropeml(view, l) == countsOctoMap(map, driftTree(), ray, l))) {
        state.SkipWithError("class counts differ from computeRayKeys + search");
        return;
      }
    }
  }
  timeLosCounts(state, map, ls);
}

void BM_LosCounts_OctoMap(benchmark::State& state) {
  const auto& map = driftMap(false);
  const auto& ls = links(int(state.range(0)));
  octomap::KeyRay ray;
  std::size_t i = 0;
  for (auto _ : state) {
    Counts n = countsOctoMap(map, driftTree(), ray, ls[i++ % ls.size()]);
    benchmark::DoNotOptimize(n);
  }
  state.counters["links_per_s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

/// With surface planes (the default): surface voxels a link does not meet count as free.
void BM_LosCounts_PropemlPlanes(benchmark::State& state) {
  timeLosCounts(state, driftMap(true), links(int(state.range(0))));
}

BENCHMARK(BM_LosCounts_Propeml)->Arg(50)->Arg(150)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LosCounts_PropemlPlanes)->Arg(50)->Arg(150)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LosCounts_OctoMap)->Arg(50)->Arg(150)->Unit(benchmark::kMicrosecond);

// --- the full feature set (line of sight, two-ray, Fresnel sweep) -----------------

void BM_LinkFeatures(benchmark::State& state) {
  const auto& map = driftMap(true);
  const auto& ls = links(int(state.range(0)));
  const propeml::LinkFeatureExtractor ex;
  std::size_t i = 0;
  for (auto _ : state) {
    const Link& l = ls[i++ % ls.size()];
    auto f = ex.compute(map, l.tx, l.rx);
    benchmark::DoNotOptimize(f);
  }
  state.counters["links_per_s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

BENCHMARK(BM_LinkFeatures)->Arg(50)->Arg(150)->Unit(benchmark::kMicrosecond);

// --- batches of links: the extractor before the pruned sweep, one
// link at a time, next to computeBatch on 1 and 2 threads, in the same run.

/// The straightforward sweep (every sample searched over its whole Fresnel
/// radius, no cache), one read view per link: the extractor as it was.
void BM_LinkFeaturesBatch_Reference(benchmark::State& state) {
  const auto& map = driftMap(true);
  const auto& ls = links(int(state.range(0)));
  const propeml::LinkFeatureExtractor ex;
  std::size_t i = 0;
  for (auto _ : state) {
    const Link& l = ls[i++ % ls.size()];
    auto view = map.read();
    auto f = ex.computeReference(view, l.tx, l.rx);
    benchmark::DoNotOptimize(f);
  }
  state.SetItemsProcessed(std::int64_t(state.iterations()));
  state.counters["links_per_s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

std::vector<propeml::LinkQuery> linkQueries(int length_m) {
  std::vector<propeml::LinkQuery> q;
  for (const Link& l : links(length_m)) q.push_back({l.tx, l.rx});
  return q;
}

/// computeBatch of the 256 links per iteration; Args: link length [m], threads.
void BM_LinkFeaturesBatch(benchmark::State& state) {
  const auto& map = driftMap(true);
  const std::vector<propeml::LinkQuery> q = linkQueries(int(state.range(0)));
  propeml::LinkBatchParams bp;
  bp.threads = int(state.range(1));
  const propeml::LinkFeatureExtractor ex;
  {  // the same features as the reference, checked once before timing
    auto view = map.read();
    const auto batch = ex.computeBatch(view, q);
    for (std::size_t i = 0; i < q.size(); ++i) {
      const auto ref = ex.computeReference(view, q[i].tx, q[i].rx);
      if (!batch[i] || !ref || propeml::linkFeatureValues(*batch[i]) != propeml::linkFeatureValues(*ref)) {
        state.SkipWithError("batch features differ from the reference extractor");
        return;
      }
    }
  }
  for (auto _ : state) {
    auto r = ex.computeBatch(map, q, bp);
    benchmark::DoNotOptimize(r);
  }
  const double n = double(state.iterations()) * double(q.size());
  state.SetItemsProcessed(std::int64_t(n));
  state.counters["links_per_s"] = benchmark::Counter(n, benchmark::Counter::kIsRate);
}

BENCHMARK(BM_LinkFeaturesBatch_Reference)->Arg(50)->Arg(150)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LinkFeaturesBatch)
    ->Args({50, 1})->Args({50, 2})->Args({150, 1})->Args({150, 2})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

/// Line-of-sight counts of the 256 links per iteration under one read view
/// (raw classes, as BM_LosCounts_Propeml), on `threads` threads (each a
/// share() of the view); next to BM_LosCounts_OctoMap.
void BM_LosCountsBatch(benchmark::State& state) {
  const auto& map = driftMap(false);
  const auto& ls = links(int(state.range(0)));
  const int threads = int(state.range(1));
  std::vector<Counts> out(ls.size());
  for (auto _ : state) {
    auto view = map.read();
    auto run = [&](propeml::MapReadView& v, std::size_t first) {
      for (std::size_t i = first; i < ls.size(); i += std::size_t(threads)) out[i] = countsPropeml(v, ls[i]);
    };
    std::vector<propeml::MapReadView> shares;
    for (int t = 1; t < threads; ++t) shares.push_back(view.share());
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(run, std::ref(shares[std::size_t(t - 1)]), std::size_t(t));
    run(view, 0);
    for (auto& th : pool) th.join();
    benchmark::DoNotOptimize(out.data());
  }
  const double n = double(state.iterations()) * double(ls.size());
  state.SetItemsProcessed(std::int64_t(n));
  state.counters["links_per_s"] = benchmark::Counter(n, benchmark::Counter::kIsRate);
}

BENCHMARK(BM_LosCountsBatch)
    ->Args({50, 1})->Args({50, 2})->Args({150, 1})->Args({150, 2})
    ->Unit(benchmark::kMicrosecond)->UseRealTime();

// --- the signal and connectivity map: 10 radios over a
// room-and-pillar mine set voxel by voxel (0.5 m voxels, 1 m cells, 5 m
// pillars every 15 m, 3 m high); a full refresh next to an incremental one
// of the stable map, in the same run. Arg: thousands of cells (10, 100).

struct MineFixture {
  std::unique_ptr<propeml::OccupancyMap> map;
  std::vector<propeml::StaticRadio> radios;
  std::unique_ptr<propeml::PathLossModel> model;
  std::unique_ptr<propeml::RadioGraph> graph;
  propeml::LinkFeatureExtractor extractor;
  propeml::SignalMapParams params;
};

const MineFixture& pillarMine(int cells_k) {
  static std::map<int, std::unique_ptr<MineFixture>> cache;
  auto& f = cache[cells_k];
  if (f) return *f;
  f = std::make_unique<MineFixture>();
  propeml::MapParams mp = mapParams(0.5);
  f->map = std::make_unique<propeml::OccupancyMap>(mp);
  // side such that the open floor (8/9 of the area, at 1 m cells) gives cells_k thousand cells
  const double side = std::floor(std::sqrt(cells_k * 1000.0 * 9.0 / 8.0));
  auto pillar = [](double v) { return std::fmod(v, 15.0) >= 10.0; };
  for (double x = 0.25; x < side; x += 0.5) {
    for (double y = 0.25; y < side; y += 0.5) {
      const bool solid = pillar(x) && pillar(y);
      for (double z = -0.25; z < 3.5; z += 0.5) {
        const bool rock = solid || z < 0.0 || z > 3.0;
        (void)f->map->setVoxel({x, y, z}, rock ? VoxelClass::kOccupied : VoxelClass::kFree);
      }
    }
  }
  for (int i = 0; i < 10; ++i) {  // a 4 x 3 grid of rooms' centres, less two
    const double x = 5.0 + 15.0 * std::floor(double(i % 4) * (side / 15.0 - 1.0) / 3.0);
    const double y = 5.0 + 15.0 * std::floor(double(i / 4) * (side / 15.0 - 1.0) / 2.0);
    f->radios.push_back({"r" + std::to_string(i), Eigen::Vector3d(x, y, 1.5), 20.0});
  }
  std::vector<propeml::Example> ex;
  for (double d = 1.0; d < 500.0; d *= 1.3) {
    propeml::Example e;
    e.features.distance_m = d;
    e.features.log10_distance = std::log10(d);
    e.path_loss_db = 40.0 + 25.0 * std::log10(d);
    ex.push_back(e);
  }
  auto m = propeml::makeModel("simple_path_loss");
  (void)m.value()->fit(ex);
  f->model = std::move(m.value());
  std::vector<propeml::RadioVertex> vertices;
  for (const auto& r : f->radios) {
    vertices.push_back({r.id, vertices.empty() ? propeml::RadioVertexKind::kBase : propeml::RadioVertexKind::kRelay,
                        r.position, r.tx_power_dbm});
  }
  auto g = propeml::predictRadioGraph(*f->map, f->extractor, *f->model, vertices, {}, 0.0,
                                      propeml::RadioGraphParams());
  if (g) f->graph = std::make_unique<propeml::RadioGraph>(std::move(g.value()));
  f->params.threads = 2;
  f->params.max_cells = 200000;
  return *f;
}

void signalMapCounters(benchmark::State& state, const propeml::SignalMap& m) {
  state.counters["cells"] = double(m.cells.size());
  state.counters["links"] = double(m.links);
  state.counters["links_reused"] = double(m.links_reused);
  state.counters["predictions_reused"] = double(m.predictions_reused);
  state.counters["means_reused"] = double(m.means_reused);
  state.counters["novelties_reused"] = double(m.novelties_reused);
  state.counters["novelties_updated"] = double(m.novelties_updated);
  state.counters["cells_reused"] = m.cells_reused ? 1.0 : 0.0;
  state.counters["links_per_s"] =
      benchmark::Counter(double(m.links) * double(state.iterations()), benchmark::Counter::kIsRate);
}

/// A full refresh (no cache) with the radio graph's connectivity, 2 threads.
void BM_SignalMap_Full(benchmark::State& state) {
  const MineFixture& f = pillarMine(int(state.range(0)));
  propeml::SignalMap last;
  for (auto _ : state) {
    auto m = propeml::computeSignalMap(*f.map, f.extractor, *f.model, f.radios, f.params, f.graph.get());
    if (!m) {
      state.SkipWithError(m.error().c_str());
      return;
    }
    last = std::move(m.value());
  }
  signalMapCounters(state, last);
}

/// An incremental refresh of the same map, which did not change since the
/// previous refresh (the cache is filled before timing).
void BM_SignalMap_IncrementalStable(benchmark::State& state) {
  const MineFixture& f = pillarMine(int(state.range(0)));
  propeml::SignalMapCache cache;
  auto first = propeml::computeSignalMap(*f.map, f.extractor, *f.model, f.radios, f.params, f.graph.get(), &cache);
  if (!first) {
    state.SkipWithError(first.error().c_str());
    return;
  }
  propeml::SignalMap last;
  for (auto _ : state) {
    auto m = propeml::computeSignalMap(*f.map, f.extractor, *f.model, f.radios, f.params, f.graph.get(), &cache);
    last = std::move(m.value());
  }
  signalMapCounters(state, last);
}

/// nn_all fitted on 2,000 of the mine's own links (random floor points to
/// the radios, 40 + 25 log10 d dB): a model as the node has after a
/// mission, with the full 400 novelty references (the fixture's model has 24).
std::unique_ptr<propeml::PathLossModel> missionModel(const MineFixture& f, int cells_k) {
  const double side = std::floor(std::sqrt(cells_k * 1000.0 * 9.0 / 8.0));
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.5, side - 0.5);
  std::vector<propeml::Example> ex;
  while (ex.size() < 2000) {
    const Eigen::Vector3d rx(u(rng), u(rng), 0.5);
    if (std::fmod(rx.x(), 15.0) >= 10.0 && std::fmod(rx.y(), 15.0) >= 10.0) continue;  // a pillar
    auto lf = f.extractor.compute(*f.map, f.radios[ex.size() % f.radios.size()].position, rx);
    if (!lf) continue;
    propeml::Example e;
    e.features = lf.value();
    e.path_loss_db = 40.0 + 25.0 * e.features.log10_distance + 3.0 * double(e.features.n_occupied > 0);
    ex.push_back(e);
  }
  propeml::MlpParams mp;
  mp.max_epochs = 30;
  auto m = propeml::makeModel("nn_all", mp);
  (void)m.value()->fit(ex);
  return std::move(m.value());
}

/// The same stable map, with a model that changed between the refreshes,
/// so that every link is predicted again (the features are still reused).
/// Args: thousands of cells; 1 = missionModel (else the fixture's model);
/// what changed: 0 = the std's calibration only (a new
/// PathLossModel::revision, as the learner publishes between its updates:
/// each link's mean and novelty term are taken over), 1 = the whole model
/// (with missionModel: two models fitted alike, one after the other: new
/// mean and novelty revisions, as after an update the guard applied), 2 =
/// the std's calibration with 20 samples of the mine's links observed
/// before each refresh (as the learner between two refreshes: each is
/// offered to the novelty reservoir, which takes some), 3 = a new mean
/// with the std, novelty references included, carried over (two models
/// fitted alike in turn, each given the other's scale: as after an update
/// the guard applied, whose snapshot the learner gives its live scales).
void BM_SignalMap_IncrementalStableNewModel(benchmark::State& state) {
  const MineFixture& f = pillarMine(int(state.range(0)));
  auto make = [&] { return state.range(1) ? missionModel(f, int(state.range(0))) : f.model->clone(); };
  std::unique_ptr<propeml::PathLossModel> model = make();
  const bool carry_scale = state.range(2) == 3;
  std::unique_ptr<propeml::PathLossModel> other = state.range(2) == 1 || carry_scale ? make() : nullptr;
  std::vector<propeml::LinkFeatureSet> observed;  // change 2: links of the mine, observed in turn
  {
    const double side = std::floor(std::sqrt(double(state.range(0)) * 1000.0 * 9.0 / 8.0));
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(0.5, side - 0.5);
    for (int k = 0; state.range(2) == 2 && k < 2000; ++k) {
      const Eigen::Vector3d rx(u(rng), u(rng), 0.5);
      auto lf = f.extractor.compute(*f.map, f.radios[std::size_t(k) % f.radios.size()].position, rx);
      if (lf) observed.push_back(lf.value());
    }
  }
  std::size_t next_observed = 0;
  state.counters["novelty_references"] = double(model->uncertainty().noveltyReferences());
  propeml::SignalMapCache cache;
  auto first = propeml::computeSignalMap(*f.map, f.extractor, *model, f.radios, f.params, f.graph.get(), &cache);
  if (!first) {
    state.SkipWithError(first.error().c_str());
    return;
  }
  propeml::SignalMap last;
  for (auto _ : state) {
    if (other) {
      std::swap(model, other);
      if (carry_scale) model->mutableUncertainty() = other->uncertainty();
    } else if (!observed.empty()) {
      for (int k = 0; k < 20; ++k) model->mutableUncertainty().observe(observed[next_observed++ % observed.size()], 1.0);
    } else {
      (void)model->mutableUncertainty();  // a new revision, the same predictions
    }
    auto m = propeml::computeSignalMap(*f.map, f.extractor, *model, f.radios, f.params, f.graph.get(), &cache);
    last = std::move(m.value());
  }
  if (last.predictions_reused != 0) state.SkipWithError("predictions were reused");
  if (other && !carry_scale && state.range(1) && (last.means_reused != 0 || last.novelties_reused != 0)) {
    state.SkipWithError("a part was reused");
  }
  if (carry_scale && state.range(1) && (last.means_reused != 0 || last.novelties_reused != last.links)) {
    state.SkipWithError("a mean was reused, or a novelty term computed again");
  }
  signalMapCounters(state, last);
}

/// A full refresh from link fields (SignalMapParams::link_field: one sweep
/// per radio), the same map, radios, graph and threads as BM_SignalMap_Full.
void BM_SignalMap_Field(benchmark::State& state) {
  const MineFixture& f = pillarMine(int(state.range(0)));
  propeml::SignalMapParams p = f.params;
  p.link_field = true;
  propeml::SignalMap last;
  for (auto _ : state) {
    auto m = propeml::computeSignalMap(*f.map, f.extractor, *f.model, f.radios, p, f.graph.get());
    if (!m || !m->link_field) {
      state.SkipWithError(m ? "the field was not used" : m.error().c_str());
      return;
    }
    last = std::move(m.value());
  }
  signalMapCounters(state, last);
}

/// The node's stop with a refresh in progress: a PeriodicWorker (as the
/// node's signal-map worker) runs a full refresh with the worker's cancel
/// token; after `delay` ms the worker is stopped, and the iteration's time
/// is stop()'s (until the refresh returned "cancelled" and the thread
/// joined). Args: thousands of cells, delay [ms] (500: while the cells are
/// found; 3000: while the links are computed), 1 = link fields.
void BM_SignalMap_StopLatency(benchmark::State& state) {
  const MineFixture& f = pillarMine(int(state.range(0)));
  propeml::SignalMapParams p = f.params;
  p.link_field = state.range(2) != 0;
  std::string outcome;
  std::unique_ptr<propeml::PeriodicWorker> worker;
  worker = std::make_unique<propeml::PeriodicWorker>([&] {
    auto m = propeml::computeSignalMap(*f.map, f.extractor, *f.model, f.radios, p, f.graph.get(), nullptr,
                                       &worker->cancelToken());
    outcome = m ? "finished before the stop" : m.error();
  });
  for (auto _ : state) {
    worker->start();
    worker->trigger();
    std::this_thread::sleep_for(std::chrono::milliseconds(state.range(1)));
    const auto t0 = std::chrono::steady_clock::now();
    worker->stop();
    state.SetIterationTime(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (outcome != propeml::kCancelledError) {
      state.SkipWithError(("the refresh was not cancelled: " + outcome).c_str());
      return;
    }
  }
}

BENCHMARK(BM_SignalMap_Full)->Arg(10)->Arg(100)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SignalMap_StopLatency)
    ->Args({100, 500, 0})->Args({100, 3000, 0})->Args({100, 500, 1})->Args({100, 3000, 1})
    ->Unit(benchmark::kMillisecond)->UseManualTime()->Iterations(1)->Repetitions(5);
BENCHMARK(BM_SignalMap_Field)->Arg(10)->Arg(100)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SignalMap_IncrementalStable)->Arg(10)->Arg(100)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SignalMap_IncrementalStableNewModel)
    ->Args({10, 0, 0})
    ->Args({100, 0, 0})
    ->Args({100, 1, 0})
    ->Args({100, 1, 1})
    ->Args({100, 1, 2})
    ->Args({100, 1, 3})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// --- pose-graph corrections: keyed scans moved and their blocks re-integrated ----

/// A robot along a 300 m tunnel: a keyframe every metre (250), 16 x 1024
/// rays each, stored in the keyframe frame; the drifted poses (1.5 % of the
/// distance, a yaw walk of 0.2 deg a keyframe) and the true ones.
struct CorrectionFixture {
  std::vector<propeml::KeyframeScan> scans;           // at the drifted poses
  std::vector<propeml::KeyframePose> truth, drift;
};

const CorrectionFixture& correctionFixture() {
  static const CorrectionFixture f = [] {
    CorrectionFixture out;
    const propeml::BoxWorld world = propeml::straightTunnel(300.0, 4.0, 3.0);
    propeml::LidarModel lidar;
    lidar.range_noise_m = 0.02;
    for (int i = 0; i < 250; ++i) {
      propeml::KeyframePose t;
      t.position = Eigen::Vector3d(20.0 + i, 0.3, 1.0);
      propeml::KeyframePose d;
      d.position = t.position + Eigen::Vector3d(0.0045 * i, 0.015 * i, 0.0);
      d.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(0.0035 * i, Eigen::Vector3d::UnitZ()));
      propeml::KeyframeScan s;
      s.robot = "husky1";
      s.key = std::uint64_t(i);
      s.pose = d;
      for (const auto& p : propeml::simulateScan(world, t.position, lidar, std::uint64_t(i))) {
        s.points.push_back((p.cast<double>() - t.position).cast<float>());  // the keyframe frame (not rotated)
      }
      out.scans.push_back(std::move(s));
      out.truth.push_back(t);
      out.drift.push_back(d);
    }
    return out;
  }();
  return f;
}

/// Corrects keyframes [250 - range(0), 250) of the tunnel, alternately to the
/// true and back to the drifted poses (each iteration one correction of that
/// many keyframes); scans_replayed and blocks are per correction.
void BM_Correction(benchmark::State& state) {
  const CorrectionFixture& f = correctionFixture();
  const std::size_t n = f.scans.size(), moved = std::size_t(state.range(0));
  propeml::OccupancyMap map;
  propeml::ScanStore store(map);
  for (const auto& s : f.scans) {
    if (!store.addKeyed(s).ok()) {
      state.SkipWithError("addKeyed failed");
      return;
    }
  }
  std::vector<propeml::KeyPoseUpdate> to_truth, to_drift;
  for (std::size_t i = n - moved; i < n; ++i) {
    to_truth.push_back({std::uint64_t(i), f.truth[i]});
    to_drift.push_back({std::uint64_t(i), f.drift[i]});
  }
  bool back = false;
  propeml::CorrectionStats last;
  for (auto _ : state) {
    auto st = store.correct("husky1", back ? to_drift : to_truth);
    if (!st) {
      state.SkipWithError(st.error().c_str());
      return;
    }
    last = st.value();
    back = !back;
  }
  state.counters["keyframes_moved"] = double(last.moved);
  state.counters["scans_replayed"] = double(last.scans_replayed);
  state.counters["blocks"] = double(last.blocks_rebuilt);
  state.counters["stored_MB"] = double(store.stats().bytes) / 1e6;
}

/// A local correction (one loop: 100 keyframes) and a global one (all 250).
BENCHMARK(BM_Correction)->Arg(100)->Arg(250)->Iterations(4)->Unit(benchmark::kMillisecond)->UseRealTime();

/// Integrating the same 250 keyed scans from scratch (the reference of a global correction).
void BM_Correction_FromScratch(benchmark::State& state) {
  const CorrectionFixture& f = correctionFixture();
  for (auto _ : state) {
    propeml::OccupancyMap map;
    propeml::ScanStore store(map);
    for (const auto& s : f.scans) benchmark::DoNotOptimize(store.addKeyed(s));
  }
}
BENCHMARK(BM_Correction_FromScratch)->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();

/// The process's peak resident memory so far [MB].
double peakMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) / 1024.0;
}

/// A global correction of a whole mission's map: PROPEML_BENCH_MISSION names
/// a mission folder (e.g. build/scale-mission, the paper-scale mission of
/// docs/propem.md); skipped without it. Every scan becomes a keyframe (its
/// origin, the identity rotation; robot and index as the key) of a store
/// bound to hold them all; then one correction moves every keyframe: the
/// map turned by 0.5 deg about the first scan's origin and shifted 0.2 m
/// (the shape of a correction after a loop closure near the base), every
/// robot's update at once (/1: ScanStore::correctAll, one rebuild) or one
/// robot's after another (/0: correct() per robot, as separate messages).
/// Counters: the points, the seconds of reading and integrating the scans
/// (from scratch: the reference) and of the correction, its blocks and scans.
void BM_Correction_Mission(benchmark::State& state) {
  const char* dir = std::getenv("PROPEML_BENCH_MISSION");
  if (!dir || !*dir) {
    state.SkipWithError("set PROPEML_BENCH_MISSION to a mission folder (e.g. build/scale-mission)");
    return;
  }
  const propeml::Expected<propeml::Mission> mission = propeml::loadMission(dir);
  if (!mission) {
    state.SkipWithError(mission.error().c_str());
    return;
  }
  using Clock = std::chrono::steady_clock;
  auto seconds = [](Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  for (auto _ : state) {
    propeml::OccupancyMap map;
    propeml::ScanStoreParams sp;
    sp.max_memory_mb = 1e5;  // every scan kept: the whole map can move
    propeml::ScanStore store(map, sp);
    std::map<std::string, std::vector<propeml::KeyPoseUpdate>> moved;
    const Eigen::Vector3d pivot = mission->scans.empty() ? Eigen::Vector3d::Zero() : mission->scans.front().origin;
    Eigen::Isometry3d correction = Eigen::Isometry3d::Identity();
    correction.linear() = Eigen::AngleAxisd(0.5 * 3.14159265358979323846 / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    correction.translation() = pivot - correction.linear() * pivot + Eigen::Vector3d(0.2, 0.0, 0.0);
    double points = 0;
    const auto t_integrate = Clock::now();
    for (std::size_t i = 0; i < mission->scans.size(); ++i) {
      const propeml::ScanRecord& r = mission->scans[i];
      auto pts = propeml::loadPcd(r.path);
      if (!pts) {
        state.SkipWithError(pts.error().c_str());
        return;
      }
      propeml::KeyframeScan k;
      k.robot = r.robot_id;
      k.key = i;
      k.pose.position = r.origin;
      k.points.reserve(pts->size());
      for (const Eigen::Vector3f& p : pts.value()) k.points.push_back(p - r.origin.cast<float>());
      points += double(k.points.size());
      if (!store.addKeyed(k).ok()) continue;  // (an origin the map cannot address: as the node)
      propeml::KeyPoseUpdate u;
      u.key = i;
      u.pose.position = correction * r.origin;
      u.pose.orientation = Eigen::Quaterniond(correction.linear());
      moved[r.robot_id].push_back(u);
    }
    const double integrate_s = seconds(t_integrate);
    state.counters["peak_MB_integrated"] = peakMb();
    const auto t_correct = Clock::now();
    std::size_t blocks = 0, replayed = 0, keyframes = 0, straddling = 0;
    int sides = 1;
    std::vector<propeml::ScanStore::RobotPoses> updates;
    for (const auto& [robot, poses] : moved) updates.push_back({robot, poses});
    // range(0) 1: the robots' updates at once (correctAll: one rebuild); 0: one robot's after another
    std::vector<propeml::Expected<propeml::CorrectionStats>> results;
    if (state.range(0) == 1) {
      results = store.correctAll(updates);
    } else {
      for (const auto& u : updates) results.push_back(store.correct(u.robot, u.poses));
    }
    for (const auto& st : results) {
      if (!st) {
        state.SkipWithError(st.error().c_str());
        return;
      }
      keyframes += st->moved;
      if (state.range(0) == 0 || &st == &results.back()) {
        blocks += st->blocks_rebuilt;
        replayed += st->scans_replayed;
        straddling += st->scans_straddling;
        sides = std::max(sides, st->replay_sides);
      }
    }
    state.counters["correct_s"] = seconds(t_correct);
    state.counters["read_and_integrate_s"] = integrate_s;
    state.counters["points_M"] = points / 1e6;
    state.counters["keyframes_moved"] = double(keyframes);
    state.counters["scans_replayed"] = double(replayed);
    state.counters["blocks"] = double(blocks);
    state.counters["replay_sides"] = double(sides);
    state.counters["scans_straddling"] = double(straddling);
    state.counters["stored_MB"] = double(store.stats().bytes) / 1e6;
    state.counters["peak_MB_corrected"] = peakMb();
  }
}
BENCHMARK(BM_Correction_Mission)->Arg(1)->Arg(0)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

// --- one Adam step of the 16-unit MLP (test/bench/torch_adam_step.py: the same in PyTorch)

void BM_MlpAdamStep(benchmark::State& state) {
  const int batch = int(state.range(0));
  constexpr int kInputs = 8;  // nn_all's inputs
  propeml::Mlp mlp(kInputs, propeml::MlpParams());
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0.0f, 1.0f);
  propeml::Mlp::Matrix X(kInputs, batch);
  propeml::Mlp::Vector y(batch);
  for (Eigen::Index i = 0; i < X.size(); ++i) X.data()[i] = n(rng);
  for (int i = 0; i < batch; ++i) y(i) = X(0, i) - 0.5f * X(1, i) * X(1, i);
  for (auto _ : state) benchmark::DoNotOptimize(mlp.adamStep(X, y));
  state.counters["steps_per_s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

BENCHMARK(BM_MlpAdamStep)->Arg(32)->Arg(256)->Arg(2048)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
