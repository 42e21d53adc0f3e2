// Batches of links: computeBatch and the pruned sweep of
// compute() give the features of the straightforward extractor
// (computeReference), on scanned maps with and without surface planes, on
// one and several threads, and after the map changes.

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "propeml/features/link_features.h"
#include "propeml/io/synthetic.h"

namespace propeml {
namespace {

/// The L tunnel scanned every 4 m (surface planes as asked).
std::unique_ptr<OccupancyMap> scannedTunnel(bool surface_planes, double resolution_m = 0.5) {
  MapParams mp;
  mp.resolution_m = resolution_m;
  mp.surface_planes = surface_planes;
  auto map = std::make_unique<OccupancyMap>(mp);
  const BoxWorld world = straightAndLTunnel();
  LidarModel lidar;
  lidar.azimuth_steps = 256;
  std::uint64_t seed = 3;
  for (const auto& o : straightAndLTunnelRoute(4.0)) {
    EXPECT_TRUE(map->insertScan(o, simulateScan(world, o, lidar, seed++)));
  }
  return map;
}

/// Links of every kind: inside the drift (along it, near the walls), through
/// the rock around the corner, from a few radios to many receivers (the
/// floor cache's case), far outside the map, and degenerate ones.
std::vector<LinkQuery> mixedLinks(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> x(-1, 60), y(-1.9, 1.9), z(0.1, 2.9), any_x(-3, 62), any_y(-3, 42),
      any_z(-1, 4), branch_y(0, 40), branch_x(56.1, 59.9);
  std::vector<LinkQuery> q;
  for (int i = 0; i < 150; ++i) q.push_back({{x(rng), y(rng), z(rng)}, {x(rng), y(rng), z(rng)}});
  for (int i = 0; i < 100; ++i) q.push_back({{any_x(rng), any_y(rng), any_z(rng)}, {any_x(rng), any_y(rng), any_z(rng)}});
  const Eigen::Vector3d radios[3] = {{2.0, 0.0, 0.5}, {30.0, 1.5, 2.0}, {58.0, 20.0, 1.0}};
  for (int i = 0; i < 60; ++i) {
    const Eigen::Vector3d cell = i % 2 ? Eigen::Vector3d(x(rng), y(rng), 0.5) : Eigen::Vector3d(branch_x(rng), branch_y(rng), 0.5);
    for (const auto& r : radios) q.push_back({r, cell});
  }
  q.push_back({{2.0, 0.0, 1.0}, {2.0, 0.0, 1.0}});       // tx == rx: an error
  q.push_back({{2.0, 0.0, 1.0}, {2.0, 0.0, 1.01}});      // shorter than min_link_distance_m
  q.push_back({{2.0, 0.0, 1.0}, {NAN, 0.0, 1.0}});       // not finite
  q.push_back({{2.0, 0.0, 1.0}, {2.0, 0.0, 40.0}});      // vertical, out of the map
  q.push_back({{500.0, 500.0, 1.0}, {520.0, 500.0, 1.0}});  // unmapped space
  return q;
}

/// The same result: the same error, or every feature equal (counts exactly;
/// the losses within 0.01 dB, and in fact every value bit for bit).
void expectSame(const Expected<LinkFeatureSet>& got, const Expected<LinkFeatureSet>& want, std::size_t i) {
  ASSERT_EQ(got.ok(), want.ok()) << "link " << i;
  if (!want.ok()) {
    EXPECT_EQ(got.error(), want.error()) << "link " << i;
    return;
  }
  const LinkFeatureSet& a = got.value();
  const LinkFeatureSet& b = want.value();
  EXPECT_EQ(a.n_free, b.n_free) << "link " << i;
  EXPECT_EQ(a.n_occupied, b.n_occupied) << "link " << i;
  EXPECT_EQ(a.n_maybe, b.n_maybe) << "link " << i;
  EXPECT_EQ(a.n_unknown, b.n_unknown) << "link " << i;
  EXPECT_EQ(a.tx_floor_found, b.tx_floor_found) << "link " << i;
  EXPECT_EQ(a.rx_floor_found, b.rx_floor_found) << "link " << i;
  EXPECT_NEAR(a.reflection_loss_db, b.reflection_loss_db, 0.01) << "link " << i;
  EXPECT_NEAR(a.diffraction_loss_db, b.diffraction_loss_db, 0.01) << "link " << i;
  EXPECT_EQ(linkFeatureValues(a), linkFeatureValues(b)) << "link " << i;
}

std::vector<Expected<LinkFeatureSet>> reference(const OccupancyMap& map, const LinkFeatureExtractor& ex,
                                                const std::vector<LinkQuery>& q) {
  std::vector<Expected<LinkFeatureSet>> out;
  for (const LinkQuery& l : q) {
    MapReadView view = map.read();
    out.push_back(ex.computeReference(view, l.tx, l.rx));
  }
  return out;
}

TEST(LinkBatchParams, DefaultsAreValidAndBadThreadsNameTheKey) {
  EXPECT_NO_THROW(LinkBatchParams().validate());
  for (int t : {0, -1, 65}) {
    LinkBatchParams p;
    p.threads = t;
    try {
      p.validate();
      ADD_FAILURE() << "threads = " << t << " accepted";
    } catch (const ParamError& e) {
      EXPECT_NE(std::string(e.what()).find("link_batch.threads"), std::string::npos) << e.what();
    }
  }
  const OccupancyMap map;
  LinkBatchParams bad;
  bad.threads = 0;
  EXPECT_THROW(LinkFeatureExtractor().computeBatch(map, {}, bad), ParamError);
}

class LinkBatch : public ::testing::TestWithParam<bool> {};  // surface planes on / off

TEST_P(LinkBatch, EqualsTheReferenceExtractorOnOneAndTwoThreads) {
  const auto map = scannedTunnel(GetParam());
  const LinkFeatureExtractor ex;
  const std::vector<LinkQuery> q = mixedLinks(7);
  const auto want = reference(*map, ex, q);
  std::size_t ok = 0, blocked = 0, inside = 0;
  for (const auto& w : want) {
    if (!w) continue;
    ++ok;
    blocked += w->strictly_not_visible;
    inside += w->max_v > 0.0;
  }
  // a nontrivial mix: clear links, blocked ones, sweeps through obstacles
  EXPECT_GT(ok, 400u);
  EXPECT_GT(blocked, 50u);
  EXPECT_GT(inside, 50u);
  EXPECT_LT(blocked, ok - 100);

  for (int threads : {1, 2, 3}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    LinkBatchParams bp;
    bp.threads = threads;
    const auto got = ex.computeBatch(*map, q, bp);
    ASSERT_EQ(got.size(), q.size());
    for (std::size_t i = 0; i < q.size(); ++i) expectSame(got[i], want[i], i);
  }
  // one link at a time, with and without a cache
  MapReadView view = map->read();
  LinkFeatureExtractor::BatchCache cache;
  for (std::size_t i = 0; i < q.size(); ++i) {
    expectSame(ex.compute(view, q[i].tx, q[i].rx), want[i], i);
    expectSame(ex.compute(view, q[i].tx, q[i].rx, cache), want[i], i);
  }
  EXPECT_GT(cache.size(), 0u);
  EXPECT_LT(cache.size(), 2 * q.size() - 100);  // the radios' floors are found once
}

TEST_P(LinkBatch, OtherSweepParametersToo) {
  const auto map = scannedTunnel(GetParam(), 0.3);
  FeatureParams fp;
  fp.fresnel_search_factor = 2.5;
  fp.sweep_step_voxels = 0.7;
  fp.carrier_frequency_hz = 0.9e9;
  fp.max_edge_search_m = 3.0;
  const LinkFeatureExtractor ex(fp);
  const std::vector<LinkQuery> q = mixedLinks(21);
  const auto want = reference(*map, ex, q);
  LinkBatchParams bp;
  bp.threads = 2;
  const auto got = ex.computeBatch(*map, q, bp);
  for (std::size_t i = 0; i < q.size(); ++i) expectSame(got[i], want[i], i);
}

TEST_P(LinkBatch, FollowsTheMapAfterItChanges) {
  const auto map = scannedTunnel(GetParam());
  const LinkFeatureExtractor ex;
  const std::vector<LinkQuery> q = mixedLinks(9);
  LinkBatchParams bp;
  bp.threads = 2;
  const auto before = ex.computeBatch(*map, q, bp);
  // a wall across the drift at x = 20 and a floor slab under the first radio
  for (double y = -2.25; y < 2.3; y += 0.5) {
    for (double z = 0.25; z < 3.0; z += 0.5) ASSERT_TRUE(map->setVoxel({20.25, y, z}, VoxelClass::kOccupied));
  }
  for (double x = 0.25; x < 4.0; x += 0.5) ASSERT_TRUE(map->setVoxel({x, 0.25, 0.25}, VoxelClass::kOccupied));
  const auto want = reference(*map, ex, q);
  const auto after = ex.computeBatch(*map, q, bp);
  std::size_t changed = 0;
  for (std::size_t i = 0; i < q.size(); ++i) {
    expectSame(after[i], want[i], i);
    if (before[i] && after[i] && linkFeatureValues(*before[i]) != linkFeatureValues(*after[i])) ++changed;
  }
  EXPECT_GT(changed, 20u);
}

INSTANTIATE_TEST_SUITE_P(SurfacePlanes, LinkBatch, ::testing::Bool());

}  // namespace
}  // namespace propeml
