// propeml_bench: each propeml operation side by side with the plain OctoMap
// calls a user would otherwise write, in the same run.
//
//   build-release/devel/lib/propeml/propeml_bench            (all)
//   build-release/devel/lib/propeml/propeml_bench --benchmark_filter=Insert
//
// Not part of the test run: speed is measured here, not asserted in tests.

#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <random>

#include "propeml/link_features.h"
#include "propeml/mlp.h"
#include "propeml/occupancy_map.h"
#include "propeml/synthetic.h"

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

void BM_InsertScan_OctoMap(benchmark::State& state) {
  const double res = state.range(0) / 10.0;
  const ScanSet& scans = tunnelScans();
  const propeml::MapParams p = mapParams(res);
  octomap::OcTree tree(res);
  tree.setProbHit(p.prob_hit);
  tree.setProbMiss(p.prob_miss);
  tree.setClampingThresMin(p.clamping_min);
  tree.setClampingThresMax(p.clamping_max);
  std::size_t i = 0, points = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % scans.origins.size();
    const Eigen::Vector3d& o = scans.origins[k];
    tree.insertPointCloud(scans.clouds[k], octomap::point3d(float(o.x()), float(o.y()), float(o.z())),
                          p.max_range_m);
    points += scans.clouds[k].size();
  }
  state.SetItemsProcessed(std::int64_t(points));
  state.counters["points_per_s"] = benchmark::Counter(double(points), benchmark::Counter::kIsRate);
}

// Same iteration count for both, so both build the same map.
BENCHMARK(BM_InsertScan_Propeml)->Arg(2)->Arg(5)->Iterations(kScanCycle)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_InsertScan_PropemlNoPlanes)->Arg(2)->Arg(5)->Iterations(kScanCycle)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_InsertScan_OctoMap)->Arg(2)->Arg(5)->Iterations(kScanCycle)->Unit(benchmark::kMillisecond);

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
