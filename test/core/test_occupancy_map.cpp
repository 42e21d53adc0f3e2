#include <gtest/gtest.h>

#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <functional>
#include <limits>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>

#include "propeml/features/link_features.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/io/synthetic.h"
#include "test_util.h"

namespace propeml {
namespace {

using test::kNaNf;
using test::kInff;

// --- parameters ------------------------------------------------------------

void expectParamError(const MapParams& p, const std::string& key) {
  try {
    p.validate();
    ADD_FAILURE() << "no error for " << key;
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(" = "), std::string::npos) << e.what();
  }
}

TEST(MapParams, DefaultsAreValid) { EXPECT_NO_THROW(MapParams().validate()); }

TEST(MapParams, EachBadValueNamesItsKey) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    const char* key;
    void (*set)(MapParams&, double);
    std::vector<double> bad;
  };
  const Case cases[] = {
      {"map.resolution_m", [](MapParams& p, double v) { p.resolution_m = v; }, {0.1, 1.6, 0.0, -1.0, nan}},
      {"map.prob_hit", [](MapParams& p, double v) { p.prob_hit = v; }, {0.5, 1.0, 0.3, nan}},
      {"map.prob_miss", [](MapParams& p, double v) { p.prob_miss = v; }, {0.5, 0.0, 0.7, nan}},
      {"map.clamping_min", [](MapParams& p, double v) { p.clamping_min = v; }, {0.0, 0.5, nan}},
      {"map.clamping_max", [](MapParams& p, double v) { p.clamping_max = v; }, {0.5, 1.0, nan}},
      {"map.max_range_m", [](MapParams& p, double v) { p.max_range_m = v; }, {0.0, -5.0, 2000.0, nan}},
      {"map.free_threshold", [](MapParams& p, double v) { p.free_threshold = v; }, {0.0, 0.05, 0.7, nan}},
      {"map.occupied_threshold", [](MapParams& p, double v) { p.occupied_threshold = v; }, {0.4, 0.99, 1.0, nan}},
  };
  for (const Case& c : cases) {
    for (double v : c.bad) {
      MapParams p;
      c.set(p, v);
      expectParamError(p, c.key);
    }
  }
  MapParams p;
  p.resolution_m = 0.05;
  EXPECT_THROW(OccupancyMap m(p), ParamError);
}

// --- scan integration ---------------------------------------------------------

TEST(OccupancyMap, OneRayMarksFreeThenOccupied) {
  OccupancyMap map;  // 0.5 m
  const Eigen::Vector3d o(0.1, 0.1, 0.1);
  auto st = map.insertScan(o, {Eigen::Vector3f(5.1f, 0.1f, 0.1f)});
  ASSERT_TRUE(st) << st.error();
  EXPECT_EQ(st->points_used, 1u);
  EXPECT_EQ(st->voxels_updated, 11u);  // 10 crossed (incl. the origin voxel) + the hit
  EXPECT_EQ(map.classAt(o), VoxelClass::kFree);
  EXPECT_EQ(map.classAt({2.6, 0.1, 0.1}), VoxelClass::kFree);
  EXPECT_EQ(map.classAt({5.1, 0.1, 0.1}), VoxelClass::kOccupied);
  EXPECT_EQ(map.classAt({5.6, 0.1, 0.1}), VoxelClass::kUnknown);
  EXPECT_EQ(map.classAt({2.6, 1.1, 0.1}), VoxelClass::kUnknown);
  EXPECT_EQ(map.numKnownVoxels(), 11u);
  // A later ray through the hit voxel lowers it to maybe-occupied (hit + miss:
  // p = 0.61), a second miss (p = 0.51) still maybe, then free.
  const Eigen::Vector3f beyond(8.1f, 0.1f, 0.1f);
  ASSERT_TRUE(map.insertScan(o, {beyond}));
  EXPECT_EQ(map.classAt({5.1, 0.1, 0.1}), VoxelClass::kMaybeOccupied);
  ASSERT_TRUE(map.insertScan(o, {beyond}));
  EXPECT_EQ(map.classAt({5.1, 0.1, 0.1}), VoxelClass::kMaybeOccupied);
  ASSERT_TRUE(map.insertScan(o, {beyond}));
  EXPECT_EQ(map.classAt({5.1, 0.1, 0.1}), VoxelClass::kFree);
}

// The map keeps OctoMap's occupancy model in its own blocks: after the same
// scans, every voxel has exactly the log-odds OcTree::insertPointCloud gives
// (the same rays, the same once-per-scan updates, the same clamping), at
// both resolutions, with rays beyond max range and voxels clamped by
// repeated scans, and it knows no voxel the tree does not.
TEST(OccupancyMap, LogOddsEqualInsertPointCloudVoxelForVoxel) {
  for (double res : {0.5, 0.2}) {
    MapParams p;
    p.resolution_m = res;
    p.max_range_m = 12.0;  // the L tunnel is longer: many rays are cut at max range
    OccupancyMap map(p);
    octomap::OcTree tree(res);
    tree.setProbHit(p.prob_hit);
    tree.setProbMiss(p.prob_miss);
    tree.setClampingThresMin(p.clamping_min);
    tree.setClampingThresMax(p.clamping_max);
    const BoxWorld world = straightAndLTunnel();
    LidarModel lidar;
    lidar.azimuth_steps = 256;
    lidar.range_noise_m = 0.03;
    std::uint64_t seed = 11;
    std::size_t beyond = 0;
    const std::vector<Eigen::Vector3d> route = straightAndLTunnelRoute(3.0);
    for (int pass = 0; pass < 2; ++pass) {  // the second pass clamps many voxels
      for (const Eigen::Vector3d& o : route) {
        const std::vector<Eigen::Vector3f> scan = simulateScan(world, o, lidar, seed++);
        const auto st = map.insertScan(o, scan);
        ASSERT_TRUE(st) << st.error();
        beyond += st->beyond_max_range;
        octomap::Pointcloud pc;
        for (const auto& q : scan) pc.push_back(q.x(), q.y(), q.z());
        tree.insertPointCloud(pc, octomap::point3d(float(o.x()), float(o.y()), float(o.z())), p.max_range_m);
      }
    }
    EXPECT_GT(beyond, 1000u);
    std::size_t voxels = 0, clamped = 0;
    const int depth = int(tree.getTreeDepth());
    for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
      const int span = 1 << (depth - int(it.getDepth()));
      const octomap::OcTreeKey base = it.getIndexKey();
      for (int dx = 0; dx < span; ++dx) {
        for (int dy = 0; dy < span; ++dy) {
          for (int dz = 0; dz < span; ++dz) {
            const octomap::OcTreeKey k(base[0] + dx, base[1] + dy, base[2] + dz);
            ASSERT_EQ(map.logOddsOf(k), it->getLogOdds()) << "resolution " << res;
            if (it->getLogOdds() <= tree.getClampingThresMinLog()) ++clamped;
            ++voxels;
          }
        }
      }
    }
    EXPECT_EQ(voxels, map.numKnownVoxels()) << "resolution " << res;
    EXPECT_GT(clamped, voxels / 4) << "resolution " << res;
    // And toOcTree() gives the same voxels back (the export path).
    const std::unique_ptr<octomap::OcTree> exported = map.toOcTree();
    std::size_t exported_voxels = 0;
    for (auto it = exported->begin_leafs(), end = exported->end_leafs(); it != end; ++it) {
      const int span = 1 << (depth - int(it.getDepth()));
      const octomap::OcTreeKey base = it.getIndexKey();
      for (int dx = 0; dx < span; ++dx) {
        for (int dy = 0; dy < span; ++dy) {
          for (int dz = 0; dz < span; ++dz) {
            const octomap::OcTreeNode* n = tree.search(octomap::OcTreeKey(base[0] + dx, base[1] + dy, base[2] + dz));
            ASSERT_NE(n, nullptr);
            ASSERT_EQ(n->getLogOdds(), it->getLogOdds());
            ++exported_voxels;
          }
        }
      }
    }
    EXPECT_EQ(exported_voxels, voxels);
  }
}

// With two integration threads the surface planes are fitted beside the ray
// casting: the map (log-odds, classes, planes, hit sums) is the same as with one.
TEST(OccupancyMap, TwoIntegrationThreadsGiveTheSameMapAsOne) {
  MapParams one_p, two_p;
  one_p.integration_threads = 1;
  two_p.integration_threads = 2;
  OccupancyMap one(one_p), two(two_p);
  const BoxWorld world = straightAndLTunnel();
  LidarModel lidar;
  lidar.range_noise_m = 0.03;
  std::uint64_t seed = 5;
  for (const Eigen::Vector3d& o : straightAndLTunnelRoute(3.0)) {
    const std::vector<Eigen::Vector3f> scan = simulateScan(world, o, lidar, seed++);
    const auto a = one.insertScan(o, scan), b = two.insertScan(o, scan);
    ASSERT_TRUE(a && b);
    EXPECT_EQ(a->voxels_updated, b->voxels_updated);
  }
  ASSERT_GT(one.numSurfacePlanes(), 100u);
  EXPECT_EQ(one.numSurfacePlanes(), two.numSurfacePlanes());
  ASSERT_EQ(one.numKnownVoxels(), two.numKnownVoxels());
  const std::unique_ptr<octomap::OcTree> tree = one.toOcTree();
  std::vector<octomap::OcTreeKey> keys;
  for (auto it = tree->begin_leafs(), end = tree->end_leafs(); it != end; ++it) {
    if (it.getDepth() != tree->getTreeDepth()) continue;  // pruned (free) blocks: no hits, no planes
    keys.push_back(it.getKey());
  }
  // logOddsOf / hitStatsOf take the write mutex: not while a read view is held.
  for (const octomap::OcTreeKey& k : keys) {
    ASSERT_EQ(one.logOddsOf(k), two.logOddsOf(k));
    EXPECT_EQ(one.hitStatsOf(k).n, two.hitStatsOf(k).n);
  }
  MapReadView va = one.read();
  MapReadView vb = two.read();
  std::size_t planes = 0;
  for (const octomap::OcTreeKey& k : keys) {
    ASSERT_EQ(va.classAt(k), vb.classAt(k));
    const SurfacePlane* pa = va.surfaceOf(k);
    const SurfacePlane* pb = vb.surfaceOf(k);
    ASSERT_EQ(pa == nullptr, pb == nullptr);
    if (pa) {
      ++planes;
      EXPECT_EQ(pa->normal, pb->normal);
      EXPECT_EQ(pa->offset_m, pb->offset_m);
    }
  }
  EXPECT_GT(planes, 100u);
}

/// The map of the block-walk tests: blocks of 3.2 m, rays of 12 m.
MapParams blockWalkParams() {
  MapParams p;
  p.resolution_m = 0.2;
  p.max_range_m = 12.0;
  return p;
}

/// Scans that make ties: origins on block corners and edges, rays along the
/// axes, the block diagonals and the block faces, points at the origin and
/// beyond max range, a NaN and an unaddressable point; and random ones.
std::vector<std::pair<Eigen::Vector3d, std::vector<Eigen::Vector3f>>> blockWalkScans(const MapParams& p) {
  const double block_m = 16 * p.resolution_m;
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1.0, 1.0), range(0.0, 1.6 * p.max_range_m);
  std::vector<std::pair<Eigen::Vector3d, std::vector<Eigen::Vector3f>>> out;
  for (int scan = 0; scan < 24; ++scan) {
    Eigen::Vector3d o;
    if (scan % 3 == 0) {
      o = block_m * Eigen::Vector3d(scan % 5 - 2, scan % 7 - 3, 1);  // a block corner
    } else if (scan % 3 == 1) {
      o = Eigen::Vector3d(block_m * (scan % 4), 7.0 * u(rng), block_m);  // on two block faces
    } else {
      o = Eigen::Vector3d(20.0 * u(rng), 20.0 * u(rng), 2.0 + u(rng));
    }
    std::vector<Eigen::Vector3f> pts;
    for (int i = 0; i < 1500; ++i) {
      Eigen::Vector3d d;
      switch (i % 6) {
        case 0: d = Eigen::Vector3d::Unit(i % 3) * (i % 2 ? 1.0 : -1.0); break;
        case 1: d = Eigen::Vector3d(i % 4 < 2 ? 1 : -1, i % 8 < 4 ? 1 : -1, i % 3 - 1.0); break;
        case 2: d = Eigen::Vector3d(u(rng), u(rng), 0.0); break;
        default: d = Eigen::Vector3d(u(rng), u(rng), u(rng)); break;
      }
      if (d.norm() < 1e-9) d = Eigen::Vector3d::UnitX();
      const double r = i % 97 == 0 ? 1e-4 : i % 5 == 0 ? block_m * (1 + i % 4) : range(rng);
      pts.push_back((o + r * d.normalized()).cast<float>());
    }
    pts.push_back(o.cast<float>());
    pts.push_back(Eigen::Vector3f(std::nanf(""), 0.f, 0.f));
    pts.push_back(Eigen::Vector3f(1e7f, 0.f, 0.f));
    out.emplace_back(o, pts);
  }
  return out;
}

TEST(OccupancyMap, BlocksReachedHoldEveryBlockAScanTouchesAndFewMore) {
  const MapParams p = blockWalkParams();
  OccupancyMap map(p);
  std::size_t touched_total = 0, reached_total = 0;
  for (const auto& [o, pts] : blockWalkScans(p)) {
    const Expected<OccupancyMap::BlockIds> touched = map.blocksTouched(o, pts);
    const Expected<OccupancyMap::BlockIds> reached = map.blocksReached(o, pts);
    ASSERT_TRUE(touched.ok() && reached.ok());
    ASSERT_TRUE(std::is_sorted(reached->begin(), reached->end()));
    ASSERT_TRUE(std::adjacent_find(reached->begin(), reached->end()) == reached->end());  // distinct
    EXPECT_TRUE(std::includes(reached->begin(), reached->end(), touched->begin(), touched->end()))
        << "origin " << o.transpose();
    // and ray by ray (in a whole scan the other rays hide a block one ray missed)
    for (const Eigen::Vector3f& pt : pts) {
      const Expected<OccupancyMap::BlockIds> t1 = map.blocksTouched(o, {pt});
      const Expected<OccupancyMap::BlockIds> r1 = map.blocksReached(o, {pt});
      ASSERT_TRUE(t1.ok() && r1.ok());
      ASSERT_TRUE(std::includes(r1->begin(), r1->end(), t1->begin(), t1->end()))
          << "origin " << o.transpose() << " point " << pt.transpose();
      touched_total += t1->size();
      reached_total += r1->size();
    }
    ASSERT_TRUE(map.insertScan(o, pts).ok());  // (neither depends on what the map holds)
  }
  ASSERT_GT(touched_total, 10000u);
  // the extra blocks: at ties and at the rays' ends
  EXPECT_LE(double(reached_total), 1.15 * double(touched_total));
  EXPECT_FALSE(map.blocksReached(Eigen::Vector3d(std::nan(""), 0, 0), {}).ok());
}

TEST(OccupancyMap, AScansTouchedBlocksHoldNoMoreMemoryThanTheirIds) {
  // (a ScanStore keeps them per scan and counts them by size: the visits
  // they are found from, one per block change of every ray, must not stay)
  const MapParams p = blockWalkParams();
  OccupancyMap map(p);
  const auto scans = blockWalkScans(p);
  OccupancyMap::BlockIds touched;
  ASSERT_TRUE(map.insertScan(scans[2].first, scans[2].second, &touched).ok());
  ASSERT_GT(touched.size(), 10u);
  EXPECT_EQ(touched.capacity(), touched.size());
  const Expected<OccupancyMap::BlockIds> again = map.blocksTouched(scans[2].first, scans[2].second);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again.value(), touched);
  EXPECT_EQ(again->capacity(), again->size());
}

TEST(OccupancyMap, BlocksReachedWhileScansAreIntegrated) {
  const MapParams p = blockWalkParams();
  OccupancyMap map(p);
  const auto scans = blockWalkScans(p);
  std::vector<OccupancyMap::BlockIds> alone;
  for (const auto& [o, pts] : scans) alone.push_back(map.blocksReached(o, pts).value());
  std::thread writer([&] {
    for (const auto& [o, pts] : scans) ASSERT_TRUE(map.insertScan(o, pts).ok());
  });
  for (std::size_t i = 0; i < scans.size(); ++i) {
    EXPECT_EQ(map.blocksReached(scans[i].first, scans[i].second).value(), alone[i]) << i;
  }
  writer.join();
}

TEST(OccupancyMap, NanAndInfPointsAreDroppedAndCounted) {
  OccupancyMap map;
  const Eigen::Vector3d o(0.1, 0.1, 0.1);
  std::vector<Eigen::Vector3f> pts = {{kNaNf, 0, 0}, {3.1f, 0.1f, 0.1f}, {0, kInff, 0}, {0, 0, -kInff},
                                      {1e9f, 0, 0}};
  auto st = map.insertScan(o, pts);
  ASSERT_TRUE(st) << st.error();
  EXPECT_EQ(st->points_in, 5u);
  EXPECT_EQ(st->dropped_nonfinite, 3u);
  EXPECT_EQ(st->dropped_out_of_bounds, 1u);
  EXPECT_EQ(st->points_used, 1u);
  EXPECT_EQ(map.classAt({3.1, 0.1, 0.1}), VoxelClass::kOccupied);
  EXPECT_EQ(map.numKnownVoxels(), 7u);
}

TEST(OccupancyMap, EmptyScanChangesNothing) {
  OccupancyMap map;
  auto st = map.insertScan({0, 0, 0}, {});
  ASSERT_TRUE(st);
  EXPECT_EQ(st->points_used, 0u);
  EXPECT_EQ(map.numKnownVoxels(), 0u);
  EXPECT_TRUE(map.knownBounds().isEmpty());
}

TEST(OccupancyMap, TheVersionChangesWithEveryChangeAndOnlyThen) {
  OccupancyMap map, other;
  EXPECT_NE(map.version(), 0u);
  EXPECT_NE(map.version(), other.version());  // unique across maps
  std::uint64_t v = map.version();
  ASSERT_TRUE(map.insertScan({0, 0, 0}, {}));  // an empty scan, a bad origin: nothing changed
  EXPECT_FALSE(map.insertScan({std::nan(""), 0, 0}, {{1, 1, 1}}));
  EXPECT_EQ(map.version(), v);
  ASSERT_TRUE(map.insertScan({0, 0, 0}, {{3.1f, 0.1f, 0.1f}}));
  EXPECT_NE(map.version(), v);
  v = map.version();
  {
    const MapReadView view = map.read();
    EXPECT_EQ(view.version(), v);
    EXPECT_EQ(view.share().version(), v);
  }
  ASSERT_TRUE(map.setVoxel({5.1, 0.1, 0.1}, VoxelClass::kOccupied));
  EXPECT_NE(map.version(), v);
  v = map.version();
  EXPECT_FALSE(map.setVoxel({std::nan(""), 0.0, 0.0}, VoxelClass::kFree));
  EXPECT_EQ(map.version(), v);
  map.clear();
  EXPECT_NE(map.version(), v);
  EXPECT_NE(map.version(), other.version());
}

TEST(OccupancyMap, BadOriginIsAnErrorAndChangesNothing) {
  OccupancyMap map;
  const std::vector<Eigen::Vector3f> pts = {{1, 1, 1}};
  auto nan = map.insertScan({std::nan(""), 0, 0}, pts);
  EXPECT_FALSE(nan);
  EXPECT_NE(nan.error().find("sensor origin"), std::string::npos);
  EXPECT_FALSE(map.insertScan({1e7, 0, 0}, pts));
  EXPECT_EQ(map.numKnownVoxels(), 0u);
}

TEST(OccupancyMap, RayLongerThanMaxRangeClearsOnlyUpToMaxRange) {
  MapParams p;
  p.max_range_m = 10.0;
  OccupancyMap map(p);
  const Eigen::Vector3d o(0.1, 0.1, 0.1);
  // A return at 30 m (e.g. a far wall seen through dust) is beyond max range.
  auto st = map.insertScan(o, {Eigen::Vector3f(30.1f, 0.1f, 0.1f)});
  ASSERT_TRUE(st);
  EXPECT_EQ(st->beyond_max_range, 1u);
  EXPECT_EQ(map.classAt({9.6, 0.1, 0.1}), VoxelClass::kFree);       // inside max range: cleared
  EXPECT_EQ(map.classAt({10.4, 0.1, 0.1}), VoxelClass::kUnknown);   // past max range: untouched
  EXPECT_EQ(map.classAt({30.1, 0.1, 0.1}), VoxelClass::kUnknown);   // the far end: not marked occupied
  // An occupied voxel beyond max range is neither cleared nor confirmed.
  ASSERT_TRUE(map.setVoxel({20.1, 0.1, 0.1}, VoxelClass::kOccupied));
  ASSERT_TRUE(map.insertScan(o, {Eigen::Vector3f(30.1f, 0.1f, 0.1f)}));
  EXPECT_EQ(map.classAt({20.1, 0.1, 0.1}), VoxelClass::kOccupied);
}

TEST(OccupancyMap, SetVoxelAndBounds) {
  OccupancyMap map;
  EXPECT_TRUE(map.setVoxel({1.2, -3.3, 0.7}, VoxelClass::kOccupied));
  EXPECT_TRUE(map.setVoxel({-2.2, 4.1, 2.9}, VoxelClass::kMaybeOccupied));
  EXPECT_TRUE(map.setVoxel({0.2, 0.2, 0.2}, VoxelClass::kFree));
  const Expected<void> nan = map.setVoxel({std::nan(""), 0, 0}, VoxelClass::kFree);
  EXPECT_FALSE(nan);
  EXPECT_NE(nan.error().find("not finite or outside the addressable map"), std::string::npos) << nan.error();
  EXPECT_FALSE(map.setVoxel({1e9, 0, 0}, VoxelClass::kFree));  // outside the 16-bit keys
  EXPECT_EQ(map.classAt({1.2, -3.3, 0.7}), VoxelClass::kOccupied);
  EXPECT_EQ(map.classAt({-2.2, 4.1, 2.9}), VoxelClass::kMaybeOccupied);
  EXPECT_EQ(map.classAt({0.2, 0.2, 0.2}), VoxelClass::kFree);
  EXPECT_EQ(map.numKnownVoxels(), 3u);
  const Eigen::AlignedBox3d b = map.knownBounds();
  EXPECT_DOUBLE_EQ(b.min().x(), -2.5);
  EXPECT_DOUBLE_EQ(b.max().x(), 1.5);
  EXPECT_DOUBLE_EQ(b.min().y(), -3.5);
  EXPECT_DOUBLE_EQ(b.max().z(), 3.0);
  const Expected<void> unknown = map.setVoxel({0.2, 0.2, 0.2}, VoxelClass::kUnknown);
  EXPECT_FALSE(unknown);
  EXPECT_NE(unknown.error().find("use clear()"), std::string::npos) << unknown.error();
  EXPECT_EQ(map.classAt({0.2, 0.2, 0.2}), VoxelClass::kFree);
  EXPECT_EQ(map.numKnownVoxels(), 3u);
  map.clear();
  EXPECT_EQ(map.numKnownVoxels(), 0u);
  EXPECT_EQ(map.classAt({1.2, -3.3, 0.7}), VoxelClass::kUnknown);
}

// --- the class cache against OctoMap itself ----------------------------------

OccupancyMap& tunnelMap(double resolution) {
  static std::map<double, std::unique_ptr<OccupancyMap>> maps;
  auto& m = maps[resolution];
  if (!m) {
    MapParams p;
    p.resolution_m = resolution;
    m = std::make_unique<OccupancyMap>(p);
    const BoxWorld world = straightAndLTunnel();
    LidarModel lidar;
    lidar.azimuth_steps = 360;
    lidar.range_noise_m = 0.03;
    std::uint64_t seed = 7;
    for (const auto& o : straightAndLTunnelRoute(3.0)) {
      EXPECT_TRUE(m->insertScan(o, simulateScan(world, o, lidar, seed++)));
    }
  }
  return *m;
}

VoxelClass treeClass(const OccupancyMap& map, const octomap::OcTree& tree, const octomap::OcTreeKey& k) {
  const octomap::OcTreeNode* n = tree.search(k);
  return n ? map.classify(n->getLogOdds()) : VoxelClass::kUnknown;
}

TEST(OccupancyMap, CacheAgreesWithTreeEverywhere) {
  for (double res : {0.5, 0.2}) {
    const OccupancyMap& map = tunnelMap(res);
    ASSERT_GT(map.numKnownVoxels(), 1000u);
    std::size_t counts[4] = {0, 0, 0, 0};
    // toOcTree() takes the write mutex: before the read view (views must not wait on writers).
    const std::unique_ptr<octomap::OcTree> tree = map.toOcTree();
    MapReadView view = map.read();
    // Every voxel of the tree (pruned nodes expanded) has the same class in the cache.
    std::size_t tree_voxels = 0;
    for (auto it = tree->begin_leafs(), end = tree->end_leafs(); it != end; ++it) {
      const VoxelClass expected = map.classify(it->getLogOdds());
      const int span = 1 << (tree->getTreeDepth() - it.getDepth());
      const octomap::OcTreeKey base = it.getIndexKey();
      for (int dx = 0; dx < span; ++dx) {
        for (int dy = 0; dy < span; ++dy) {
          for (int dz = 0; dz < span; ++dz) {
            const octomap::OcTreeKey k(base[0] + dx, base[1] + dy, base[2] + dz);
            ASSERT_EQ(view.classAt(k), expected);
            ++tree_voxels;
          }
        }
      }
      counts[static_cast<int>(expected)]++;
    }
    EXPECT_EQ(tree_voxels, map.numKnownVoxels()) << "resolution " << res;
    EXPECT_GT(counts[static_cast<int>(VoxelClass::kFree)], 0u);
    EXPECT_GT(counts[static_cast<int>(VoxelClass::kOccupied)], 0u);
    EXPECT_GT(counts[static_cast<int>(VoxelClass::kMaybeOccupied)], 0u);
  }
}

TEST(OccupancyMap, TraversalVisitsTheSameVoxelsAsComputeRayKeys) {
  const OccupancyMap& map = tunnelMap(0.5);
  const std::unique_ptr<octomap::OcTree> tree = map.toOcTree();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> x(-5, 65), y(-5, 45), z(-1, 4);
  octomap::KeyRay ray;
  int compared = 0;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d a(x(rng), y(rng), z(rng));
    const Eigen::Vector3d b = i % 3 == 0 ? Eigen::Vector3d(a.x() + 0.3, a.y(), a.z()) : Eigen::Vector3d(x(rng), y(rng), z(rng));
    const octomap::point3d oa(float(a.x()), float(a.y()), float(a.z())), ob(float(b.x()), float(b.y()), float(b.z()));
    ASSERT_TRUE(tree->computeRayKeys(oa, ob, ray));
    std::vector<octomap::OcTreeKey> expected(ray.begin(), ray.end());
    expected.push_back(tree->coordToKey(ob));  // computeRayKeys leaves out the end voxel
    std::vector<octomap::OcTreeKey> got;
    std::vector<VoxelClass> got_cls;
    double total = 0.0;
    double last_exit = 0.0;
    MapReadView view = map.read();
    ASSERT_TRUE(view.traverse(a, b, [&](const octomap::OcTreeKey& k, VoxelClass c, double t0, double t1) {
      got.push_back(k);
      got_cls.push_back(c);
      EXPECT_LE(t0, t1 + 1e-9);
      EXPECT_NEAR(t0, last_exit, 1e-4);  // contiguous
      last_exit = t1;
      total += t1 - t0;
      return true;
    }));
    ASSERT_EQ(got, expected) << "segment " << i;
    for (std::size_t j = 0; j < got.size(); ++j) ASSERT_EQ(got_cls[j], treeClass(map, *tree, got[j]));
    EXPECT_NEAR(total, (b - a).norm(), 1e-4);
    ++compared;
  }
  EXPECT_EQ(compared, 3000);
}

TEST(OccupancyMap, TraversalRefusesNonAddressableEnds) {
  OccupancyMap map;
  MapReadView view = map.read();
  int visits = 0;
  auto count = [&](const octomap::OcTreeKey&, VoxelClass, double, double) { return ++visits > 0; };
  EXPECT_FALSE(view.traverse({0, 0, 0}, {std::nan(""), 0, 0}, count));
  EXPECT_FALSE(view.traverse({0, 0, 0}, {1e6, 0, 0}, count));
  EXPECT_EQ(visits, 0);
  EXPECT_TRUE(view.traverse({0.1, 0.1, 0.1}, {0.2, 0.2, 0.2}, count));  // same voxel
  EXPECT_EQ(visits, 1);
}

// --- concurrency ---------------------------------------------------------------

// The writer preference of the map's lock, checked on the lock itself and
// through OccupancyMap::read() / setVoxel() / insertScan(). Deterministic: no
// sleep, no time limit. Every step waits (yielding) for a state the kernel
// reports, not for time to pass: a thread is "waiting for the lock" only when
// /proc/self/task/<tid>/syscall shows it asleep in a futex wait whose address
// lies inside the lock (or the map) object. A sleeping thread's syscall is
// only reported once it sleeps, and glibc's rwlock puts a thread to sleep
// only after it has registered as a waiter in the lock word (a writer sets
// WRLOCKED first), so from then on the lock knows a writer waits, whatever
// the scheduling. The outcome is then fixed by glibc's rules for
// PTHREAD_RWLOCK_PREFER_WRITER_NONRECURSIVE_NP (man pthread_rwlockattr_setkind_np;
// nptl/pthread_rwlock_common.c): while a writer waits, no new reader gets in
// (tryrdlock: EBUSY; rdlock: waits), and the last reader's unlock hands the
// lock to the writer. Should a thread block elsewhere for good (the lock
// moved out of the object), the wait never ends and ctest's timeout fails
// the test; it cannot pass. This replaces the signal-map test that measured
// wall times (see test_signal_map.cpp).

pid_t threadId() { return static_cast<pid_t>(::syscall(SYS_gettid)); }

enum class Seen { kWaitingOnTheLock, kReturned, kCannotTell };

/// Whether thread `tid` of this process sleeps in a futex wait on an address
/// in [lo, lo + size). nullopt: /proc has no such thread (it has exited).
std::optional<bool> sleepsInFutexWaitOn(pid_t tid, const void* lo, std::size_t size) {
  std::ifstream in("/proc/self/task/" + std::to_string(tid) + "/syscall");
  std::string nr, addr, op;
  if (!(in >> nr)) return std::nullopt;
  // "running" while on a CPU or runnable; "<nr> <arg0> <arg1> ..." while asleep in a syscall
  if (nr != std::to_string(SYS_futex) || !(in >> addr >> op)) return false;
  const std::uintptr_t a = std::stoull(addr, nullptr, 16), begin = reinterpret_cast<std::uintptr_t>(lo);
  const int cmd = int(std::stoul(op, nullptr, 16)) & FUTEX_CMD_MASK;
  return (cmd == FUTEX_WAIT || cmd == FUTEX_WAIT_BITSET) && a >= begin && a < begin + size;
}

/// Runs `f` on a thread of its own; the test waits until that thread sleeps
/// on a given lock, or has returned.
class Probe {
 public:
  template <typename F>
  explicit Probe(F f) : thread_([this, f] {
      tid_ = threadId();
      f();
      returned_ = true;
    }) {}
  ~Probe() { join(); }
  Probe(const Probe&) = delete;
  Probe& operator=(const Probe&) = delete;
  void join() {
    if (thread_.joinable()) thread_.join();
  }
  bool returned() const { return returned_; }

  /// Yields until the thread sleeps in a futex wait inside [lo, lo + size)
  /// or has returned (one of the two always happens).
  Seen waitUntilWaitingOn(const void* lo, std::size_t size) const {
    while (tid_ == 0) std::this_thread::yield();
    for (;;) {
      if (returned_) return Seen::kReturned;
      const std::optional<bool> waiting = sleepsInFutexWaitOn(tid_, lo, size);
      if (!waiting) return returned_ ? Seen::kReturned : Seen::kCannotTell;
      if (*waiting) return Seen::kWaitingOnTheLock;
      std::this_thread::yield();
    }
  }

 private:
  std::atomic<pid_t> tid_{0};
  std::atomic<bool> returned_{false};
  std::thread thread_;  // last: starts once the flags exist
};

/// f() on a short-lived thread of its own (a reader other than the test's).
template <typename F>
bool onAnotherThread(F f) {
  bool r = false;
  std::thread([&] { r = f(); }).join();
  return r;
}

TEST(WriterPreferringMutex, AWaitingWriterGoesBeforeANewReader) {
  WriterPreferringMutex m;
  std::mutex log_mutex;
  std::string order;  // "W" when the writer holds the lock, "R" when the late reader does
  auto note = [&](char c) {
    std::lock_guard<std::mutex> lock(log_mutex);
    order += c;
  };
  auto tryShared = [&] {
    if (!m.try_lock_shared()) return false;
    m.unlock_shared();
    return true;
  };
  auto tryExclusive = [&] {
    if (!m.try_lock()) return false;
    m.unlock();
    return true;
  };
  // No ASSERT until every thread is joined: a fatal failure would return
  // with the lock held and a thread blocked on it.
  EXPECT_TRUE(onAnotherThread(tryExclusive));  // free
  m.lock_shared();  // the reader holding its view
  // readers share, a writer is excluded
  EXPECT_TRUE(onAnotherThread(tryShared));
  EXPECT_FALSE(onAnotherThread(tryExclusive));

  Probe writer([&] {
    m.lock();
    note('W');
    m.unlock();
  });
  const Seen w = writer.waitUntilWaitingOn(&m, sizeof m);
  EXPECT_EQ(w, Seen::kWaitingOnTheLock) << (w == Seen::kReturned ? "the writer got in while a reader held the lock"
                                                                  : "no /proc/self/task/<tid>/syscall");
  // A writer waits: a new reader must not get in ahead of it ...
  EXPECT_FALSE(onAnotherThread(tryShared)) << "a new reader overtook the waiting writer";
  // ... nor one that blocks: it waits too, and gets in after the writer.
  Probe reader([&] {
    m.lock_shared();
    note('R');
    m.unlock_shared();
  });
  const Seen r = reader.waitUntilWaitingOn(&m, sizeof m);
  EXPECT_EQ(r, Seen::kWaitingOnTheLock) << (r == Seen::kReturned ? "a new reader overtook the waiting writer"
                                                                  : "no /proc/self/task/<tid>/syscall");
  EXPECT_FALSE(writer.returned());
  m.unlock_shared();  // the view is released: the writer first, then the reader
  writer.join();
  reader.join();
  EXPECT_EQ(order, "WR");
  EXPECT_TRUE(onAnotherThread(tryExclusive));  // free again
}

TEST(OccupancyMap, AWaitingWriterGoesBeforeANewReadView) {
  // The same through the map: a view (MapReadView) holds the lock shared,
  // setVoxel() and insertScan() take it exclusively. The map's only futexes
  // are its lock and its writer mutex, which no other thread holds here, so
  // a thread asleep on an address inside the map waits for the lock. The
  // late reader proves the order: it sees what the writer wrote.
  struct Writer {
    const char* name;
    std::function<bool(OccupancyMap&)> write;
    Eigen::Vector3d written;  // a voxel the write makes occupied
  };
  const std::vector<Writer> writers = {
      {"setVoxel", [](OccupancyMap& m) { return m.setVoxel({1.2, 3.4, 0.7}, VoxelClass::kOccupied).ok(); }, {1.2, 3.4, 0.7}},
      {"insertScan",
       [](OccupancyMap& m) { return bool(m.insertScan({0, 0, 1}, {Eigen::Vector3f(5.1f, 0.1f, 1.1f)})); },
       {5.1, 0.1, 1.1}},
  };
  for (const Writer& wr : writers) {
    SCOPED_TRACE(wr.name);
    OccupancyMap map;
    std::optional<MapReadView> view(map.read());  // the query in progress
    std::atomic<bool> wrote{false};
    Probe writer([&] { wrote = wr.write(map); });
    const Seen w = writer.waitUntilWaitingOn(&map, sizeof map);
    EXPECT_EQ(w, Seen::kWaitingOnTheLock) << (w == Seen::kReturned ? "the write got in while a view was held"
                                                                    : "no /proc/self/task/<tid>/syscall");
    VoxelClass late = VoxelClass::kUnknown;
    Probe reader([&] { late = map.read().classAt(wr.written); });
    const Seen r = reader.waitUntilWaitingOn(&map, sizeof map);
    EXPECT_EQ(r, Seen::kWaitingOnTheLock) << (r == Seen::kReturned ? "a new view overtook the waiting write"
                                                                    : "no /proc/self/task/<tid>/syscall");
    EXPECT_EQ(view->classAt(wr.written), VoxelClass::kUnknown);  // the held view is unchanged
    view.reset();
    writer.join();
    reader.join();
    EXPECT_TRUE(wrote);
    EXPECT_EQ(late, VoxelClass::kOccupied) << "the late view did not see the write: it got in first";
    EXPECT_EQ(map.classAt(wr.written), VoxelClass::kOccupied);
  }
}

TEST(OccupancyMap, ConcurrentReadersWithAWriter) {
  // One writer integrates the tunnel scan by scan while two readers compute
  // link features. Readers must always see a consistent map (lengths add up,
  // the voxel count of a link is fixed by geometry) and, once the writer is
  // done, get exactly what a single thread gets. Run under ThreadSanitizer
  // with PROPEML_SANITIZE=thread.
  OccupancyMap map;
  const LinkFeatureExtractor ex;
  const BoxWorld world = straightAndLTunnel();
  LidarModel lidar;
  lidar.azimuth_steps = 256;
  const auto route = straightAndLTunnelRoute(4.0);
  std::vector<std::vector<Eigen::Vector3f>> scans;
  for (std::size_t i = 0; i < route.size(); ++i) scans.push_back(simulateScan(world, route[i], lidar, i));
  const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> links = {
      {{2, 0, 1}, {40, 0, 1}}, {{2, 0, 1}, {58, 20, 1}}, {{10, 1, 2}, {58, 35, 0.5}}};
  std::vector<int> n_voxels;
  {
    OccupancyMap empty;
    for (const auto& l : links) n_voxels.push_back(ex.compute(empty, l.first, l.second)->n_voxels());
  }

  std::atomic<bool> done{false};
  std::atomic<int> reads{0};
  std::atomic<int> bad{0};
  auto reader = [&]() {
    int iterations = 0;
    // Keep reading until the writer is done, and at least 50 times.
    while (!done.load() || iterations < 50) {
      for (std::size_t i = 0; i < links.size(); ++i) {
        auto f = ex.compute(map, links[i].first, links[i].second);
        const bool consistent = f && f->n_voxels() == n_voxels[i] &&
                                std::abs(f->free_length_m + f->not_free_length_m - f->distance_m) < 1e-3 &&
                                std::isfinite(f->diffraction_loss_db) && std::isfinite(f->reflection_loss_db);
        if (!consistent) bad.fetch_add(1);
      }
      ++iterations;
      reads.fetch_add(1);
    }
  };
  std::thread r1(reader), r2(reader);
  std::thread writer([&]() {
    for (std::size_t i = 0; i < scans.size(); ++i) EXPECT_TRUE(map.insertScan(route[i], scans[i]));
    done.store(true);
  });
  writer.join();
  r1.join();
  r2.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_GE(reads.load(), 100);

  OccupancyMap serial;
  for (std::size_t i = 0; i < scans.size(); ++i) ASSERT_TRUE(serial.insertScan(route[i], scans[i]));
  for (const auto& l : links) {
    const auto a = ex.compute(map, l.first, l.second);
    const auto b = ex.compute(serial, l.first, l.second);
    ASSERT_TRUE(a && b) << a.error() << b.error();
    EXPECT_EQ(linkFeatureValues(*a), linkFeatureValues(*b));
  }
}

// --- one ray per end voxel ---------------------------------------------------

TEST(OccupancyMap, OneRayPerEndVoxelKeepsEveryHitAndASubsetOfTheFreeVoxels) {
  const BoxWorld world = straightAndLTunnel();
  LidarModel lidar;  // 16 x 1024: many points per wall voxel
  const Eigen::Vector3d o = straightAndLTunnelRoute(3.0)[2];
  const std::vector<Eigen::Vector3f> scan = simulateScan(world, o, lidar, 3);
  MapParams exact_p, merged_p;
  merged_p.one_ray_per_end_voxel = true;
  OccupancyMap exact(exact_p), merged(merged_p);
  auto se = exact.insertScan(o, scan);
  auto sm = merged.insertScan(o, scan);
  ASSERT_TRUE(se && sm);
  EXPECT_EQ(se->rays_merged, 0u);
  EXPECT_GT(sm->rays_merged, scan.size() / 2);  // most points share an end voxel
  EXPECT_EQ(sm->points_used, se->points_used);
  // Single scan: every voxel the merged map knows, the exact one knows with
  // the same class; every occupied voxel of the exact map is occupied in both.
  // Over every voxel of the exact tree (pruned leaves expanded): the merged
  // map's known voxels found there must be all it knows.
  std::size_t occupied = 0, free_exact = 0, free_merged = 0, merged_known = 0;
  const std::unique_ptr<octomap::OcTree> exact_tree = exact.toOcTree();  // before the views (write mutex)
  MapReadView ve = exact.read(), vm = merged.read();
  const int depth = exact_tree->getTreeDepth();
  for (auto it = exact_tree->begin_leafs(), end = exact_tree->end_leafs(); it != end; ++it) {
    const int span = 1 << (depth - int(it.getDepth()));
    const octomap::OcTreeKey base = it.getIndexKey();
    for (int dx = 0; dx < span; ++dx) {
      for (int dy = 0; dy < span; ++dy) {
        for (int dz = 0; dz < span; ++dz) {
          const octomap::OcTreeKey k(base[0] + dx, base[1] + dy, base[2] + dz);
          const VoxelClass ce = ve.classAt(k), cm = vm.classAt(k);
          if (ce == VoxelClass::kOccupied) {
            ++occupied;
            EXPECT_EQ(cm, VoxelClass::kOccupied);
          }
          if (cm != VoxelClass::kUnknown) {
            ++merged_known;
            EXPECT_EQ(cm, ce);
          }
          if (ce == VoxelClass::kFree) ++free_exact;
          if (cm == VoxelClass::kFree) ++free_merged;
        }
      }
    }
  }
  EXPECT_EQ(merged_known, merged.numKnownVoxels());  // the merged map knows nothing the exact one does not
  EXPECT_LE(merged.numKnownVoxels(), exact.numKnownVoxels());
  EXPECT_GT(occupied, 100u);
  EXPECT_LE(free_merged, free_exact);
  EXPECT_GT(double(free_merged), 0.9 * double(free_exact));  // a few free voxels lost, not many
}

}  // namespace
}  // namespace propeml
