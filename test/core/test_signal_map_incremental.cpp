// Incremental refreshes of the signal map: with a
// SignalMapCache, computeSignalMap gives what a refresh without it gives,
// after scans, voxel changes, new radios, another model and other
// parameters, and reuses the features of the links far from the changes.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "propeml/features/radio.h"
#include "propeml/models/models.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/io/synthetic.h"

namespace propeml {
namespace {

/// Examples on several features (n_free, n_occupied, visibility, distance).
std::vector<Example> mlpExamples(double wall_db) {
  std::vector<Example> ex;
  for (int i = 0; i < 200; ++i) {
    Example e;
    e.features.log10_distance = 0.1 + 0.01 * i;
    e.features.n_free = i % 17;
    e.features.n_occupied = i % 5;
    e.features.strictly_visible = i % 5 == 0;
    e.path_loss_db = 40 + 22 * e.features.log10_distance + wall_db * e.features.n_occupied;
    ex.push_back(e);
  }
  return ex;
}

/// An MLP fitted on mlpExamples: its predictions change when the map does.
std::unique_ptr<PathLossModel> mlpModel(double wall_db) {
  MlpParams mp;
  mp.max_epochs = 20;
  auto nn = makeModel("nn_all", mp);
  EXPECT_TRUE(nn) << nn.error();
  EXPECT_TRUE(nn.value()->fit(mlpExamples(wall_db)));
  return std::move(nn.value());
}

void expectSameMap(const SignalMap& got, const SignalMap& want) {
  ASSERT_EQ(got.cells.size(), want.cells.size());
  EXPECT_EQ(got.links, want.links);
  EXPECT_EQ(got.candidate_cells, want.candidate_cells);
  for (std::size_t i = 0; i < want.cells.size(); ++i) {
    const SignalCell &a = got.cells[i], &b = want.cells[i];
    ASSERT_EQ(a.position, b.position) << "cell " << i;
    EXPECT_EQ(a.rss_dbm, b.rss_dbm) << "cell " << i;
    EXPECT_EQ(a.best_radio, b.best_radio) << "cell " << i;
    EXPECT_EQ(a.connected, b.connected) << "cell " << i;
    EXPECT_EQ(a.rss_std_db, b.rss_std_db) << "cell " << i;
    EXPECT_EQ(a.p_link, b.p_link) << "cell " << i;
  }
}

/// A knife-edge model fitted on synthetic links: it reads max_v, so a
/// link whose Fresnel clearance changed shows in the map.
std::unique_ptr<PathLossModel> knifeModel() {
  auto knife = makeModel("knife_edge", MlpParams());
  EXPECT_TRUE(knife) << knife.error();
  if (!knife) return nullptr;
  std::vector<Example> ex;
  for (int i = 0; i < 50; ++i) {
    Example e;
    e.features.log10_distance = 0.1 + 0.04 * i;
    e.features.distance_m = std::pow(10.0, e.features.log10_distance);
    e.features.max_v = 0.2 * (i % 10) - 0.5;
    e.features.diffraction_loss_db = knifeEdgeLoss_db(e.features.max_v);
    e.path_loss_db = 40 + 20 * e.features.log10_distance + e.features.diffraction_loss_db + (i % 3);
    ex.push_back(e);
  }
  EXPECT_TRUE(knife.value()->fit(ex));
  return std::move(knife.value());
}

/// The box [m] of the cube of 2^bits voxels a side of the map's key grid
/// (a map block: 4, a sub-block: 2) that holds p, widened by half a voxel.
Eigen::AlignedBox3d alignedCube(const OccupancyMap& map, const Eigen::Vector3d& p, int bits) {
  const KeyCoder& keys = map.keys();
  const octomap::OcTreeKey k = *keys.keyOf(p);
  octomap::OcTreeKey lo, hi;
  for (int i = 0; i < 3; ++i) {
    lo[i] = static_cast<octomap::key_type>(k[i] & ~((1 << bits) - 1));
    hi[i] = static_cast<octomap::key_type>(lo[i] + (1 << bits) - 1);
  }
  return Eigen::AlignedBox3d(keys.centre(lo).array() - map.resolution(), keys.centre(hi).array() + map.resolution());
}

/// The least max-norm distance from the segment a - b (sampled every 5 cm) to the box.
double segmentGap(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::AlignedBox3d& box) {
  const double d = (b - a).norm();
  double nearest = std::numeric_limits<double>::infinity();
  for (double t = 0.0; t <= 1.0; t += 0.05 / d) {
    const Eigen::Vector3d p = a + t * (b - a);
    nearest = std::min(nearest, (box.min() - p).cwiseMax(p - box.max()).cwiseMax(0.0).maxCoeff());
  }
  return nearest;
}

/// How far from its segment the features of a link read (the refresh's
/// reach of it, before its two-voxel margin), and that margin with 0.1 m
/// to spare for segmentGap's sampling.
double linkReach(const LinkFeatureExtractor& ex, const LinkFeatureSet& f) {
  const double d = f.distance_m;
  return std::max({ex.params().end_clearance_m,
                   ex.params().fresnel_search_factor * fresnelRadius_m(0.5 * d, 0.5 * d, ex.params().wavelength_m()),
                   f.read_reach_m});
}
double linkMargin(const OccupancyMap& map) { return 2 * map.resolution() + 0.1; }

class IncrementalSignalMap : public ::testing::Test {
 protected:
  void SetUp() override {
    route_ = straightAndLTunnelRoute(4.0);
    lidar_.azimuth_steps = 256;
    params_.threads = 2;
  }
  void scan(std::size_t from, std::size_t to) {
    for (std::size_t i = from; i < to && i < route_.size(); ++i) {
      ASSERT_TRUE(map_.insertScan(route_[i], simulateScan(world_, route_[i], lidar_, 100 + i)));
    }
  }
  SignalMap full(const PathLossModel& model, const std::vector<StaticRadio>& radios) {
    auto m = computeSignalMap(map_, extractor_, model, radios, params_);
    EXPECT_TRUE(m) << m.error();
    return m ? m.value() : SignalMap();
  }
  SignalMap incremental(const PathLossModel& model, const std::vector<StaticRadio>& radios,
                        const LinkFeatureExtractor* extractor = nullptr) {
    auto m = computeSignalMap(map_, extractor ? *extractor : extractor_, model, radios, params_, nullptr, &cache_);
    EXPECT_TRUE(m) << m.error();
    return m ? m.value() : SignalMap();
  }

  OccupancyMap map_;
  const BoxWorld world_ = straightAndLTunnel();
  std::vector<Eigen::Vector3d> route_;
  LidarModel lidar_;
  LinkFeatureExtractor extractor_;
  SignalMapParams params_;
  SignalMapCache cache_;
};

TEST_F(IncrementalSignalMap, EqualsAFullRefreshAfterEveryKindOfChange) {
  const auto model = mlpModel(3.0);
  std::vector<StaticRadio> radios = {{"base", {1.0, 0.0, 1.0}, 20.0}, {"relay", {40.0, 1.0, 0.8}, 10.0}};
  scan(0, 12);

  // first refresh: everything computed
  SignalMap a = incremental(*model, radios);
  expectSameMap(a, full(*model, radios));
  EXPECT_GT(a.links, 100u);
  EXPECT_EQ(a.links_reused, 0u);
  EXPECT_FALSE(cache_.empty());

  // a stable map: every link reused, nothing changed
  SignalMap b = incremental(*model, radios);
  expectSameMap(b, full(*model, radios));
  EXPECT_EQ(b.blocks_changed, 0u);
  EXPECT_EQ(b.links_reused, b.links);
  EXPECT_TRUE(b.cells_reused);                 // the map's version did not change: no sweep
  EXPECT_EQ(b.predictions_reused, b.links);    // nor did the model

  // a change that moves no cell (a beam across the drift just above every
  // cell's headroom, min_clearance_m): the same cells in the same order, so
  // the previous features are kept in place and only the links within the
  // beam's reach are computed anew and written in
  for (double y = -1.75; y < 2.0; y += 0.5) ASSERT_TRUE(map_.setVoxel({30.25, y, 1.75}, VoxelClass::kOccupied));
  SignalMap b2 = incremental(*model, radios);
  expectSameMap(b2, full(*model, radios));
  ASSERT_EQ(b2.cells.size(), b.cells.size());
  for (std::size_t i = 0; i < b.cells.size(); ++i) ASSERT_EQ(b2.cells[i].position, b.cells[i].position);
  EXPECT_GT(b2.blocks_changed, 0u);
  EXPECT_GT(b2.links_reused, 0u);
  EXPECT_LT(b2.links_reused, b2.links);
  EXPECT_FALSE(b2.cells_reused);
  EXPECT_EQ(b2.predictions_reused, b2.links_reused);
  std::size_t moved = 0;  // the beam changed predictions (else a stale cache would pass below)
  for (std::size_t i = 0; i < b.cells.size(); ++i) moved += b2.cells[i].rss_dbm != b.cells[i].rss_dbm;
  EXPECT_GT(moved, 0u);
  // the next refresh reuses every link, the ones written in included: still the full refresh's map
  SignalMap b3 = incremental(*model, radios);
  expectSameMap(b3, full(*model, radios));
  EXPECT_EQ(b3.links_reused, b3.links);

  // more scans (the drift's end and the branch): new cells, changed blocks near them
  scan(12, 24);
  SignalMap c = incremental(*model, radios);
  expectSameMap(c, full(*model, radios));
  EXPECT_GT(c.blocks_changed, 0u);
  EXPECT_GT(c.cells.size(), a.cells.size());
  EXPECT_LT(c.links_reused, c.links);

  // a wall set across the drift by hand (no scan)
  for (double y = -1.75; y < 2.0; y += 0.5) {
    for (double z = 0.25; z < 3.0; z += 0.5) ASSERT_TRUE(map_.setVoxel({20.25, y, z}, VoxelClass::kOccupied));
  }
  SignalMap d = incremental(*model, radios);
  expectSameMap(d, full(*model, radios));
  EXPECT_GT(d.blocks_changed, 0u);
  EXPECT_GT(d.links_reused, 0u);  // the relay's links beyond x = 34 m are out of the wall's reach
  EXPECT_LT(d.links_reused, d.links);

  // a new radio: only its links are computed
  radios.push_back({"relay2", {57.0, 20.0, 1.0}, 15.0});
  SignalMap e = incremental(*model, radios);
  expectSameMap(e, full(*model, radios));
  EXPECT_EQ(e.links_reused, d.links);

  // a moved radio and another model: the moved radio's links again, every prediction from the new model
  radios[1].position = Eigen::Vector3d(42.0, 1.0, 0.8);
  const auto other = mlpModel(8.0);
  SignalMap f = incremental(*other, radios);
  expectSameMap(f, full(*other, radios));
  EXPECT_GT(f.links_reused, 0u);
  EXPECT_LT(f.links_reused, f.links);
  EXPECT_EQ(f.predictions_reused, 0u);

  // other feature parameters: everything again
  FeatureParams fp;
  fp.fresnel_search_factor = 2.0;
  const LinkFeatureExtractor wider(fp);
  SignalMap g = incremental(*other, radios, &wider);
  auto want = computeSignalMap(map_, wider, *other, radios, params_);
  ASSERT_TRUE(want);
  expectSameMap(g, *want);
  EXPECT_EQ(g.links_reused, 0u);

  // a cleared map: no cell, and the cache starts afresh after it
  map_.clear();
  SignalMap h = incremental(*other, radios, &wider);
  EXPECT_TRUE(h.cells.empty());
  scan(0, 6);
  SignalMap i = incremental(*other, radios, &wider);
  auto want_i = computeSignalMap(map_, wider, *other, radios, params_);
  ASSERT_TRUE(want_i);
  expectSameMap(i, *want_i);
}

TEST_F(IncrementalSignalMap, ALinkIsComputedAgainWhereItsFeaturesReadAChangeAndOnlyThere) {
  // A solid block across the drift, x in [24, 32), 12 m wide and 10 m high:
  // the links through it have samples inside an obstacle, whose free edge is
  // searched up to max_edge_search_m (10 m) from the line; a link clear of
  // it reads only its Fresnel zone (here < 2 m). One radio: every link is
  // its cell's best, and the model reads max_v (a stale link shows in the map).
  const auto knife = knifeModel();
  ASSERT_TRUE(knife);
  const PathLossModel* model = knife.get();
  const std::vector<StaticRadio> radios = {{"base", {1.0, 0.0, 1.0}, 20.0}};
  scan(0, route_.size());
  for (double x = 24.25; x < 32.0; x += 0.5) {
    for (double y = -8.75; y < 9.0; y += 0.5) {
      for (double z = -7.75; z < 9.0; z += 0.5) ASSERT_TRUE(map_.setVoxel({x, y, z}, VoxelClass::kOccupied));
    }
  }
  const SignalMap a = incremental(*model, radios);
  expectSameMap(a, full(*model, radios));
  // a gallery of air through the block 7.25 m above the links (z in [8,
  // 8.5), too low for a cell): the nearest free edge of the links through
  // the block is now up there (their max_v changes); the map block of 8 m
  // that holds it (z in [8, 16)) is beyond the Fresnel reach of every link
  for (double x = 24.25; x < 32.0; x += 0.5) {
    for (double y = -1.75; y < 2.0; y += 0.5) ASSERT_TRUE(map_.setVoxel({x, y, 8.25}, VoxelClass::kFree));
  }
  const SignalMap b = incremental(*model, radios);
  expectSameMap(b, full(*model, radios));  // fails if a link through the block kept its features
  ASSERT_EQ(b.cells.size(), a.cells.size());
  std::size_t moved = 0;
  for (std::size_t i = 0; i < a.cells.size(); ++i) moved += b.cells[i].rss_dbm != a.cells[i].rss_dbm;
  EXPECT_GT(moved, 10u);  // the links through the block read the gallery
  // the drift's cells 4 m or more before the block are clear of it: kept (an
  // 11 m reach around every link, the edge search's, kept none from x = 13 m)
  std::size_t clear_far = 0;
  for (const SignalCell& c : b.cells) clear_far += c.position.y() < 2.0 && c.position.x() < 20.0;
  EXPECT_GT(clear_far, 50u);
  EXPECT_GE(b.links_reused, clear_far);
  EXPECT_LT(b.links_reused, b.links);
}

TEST_F(IncrementalSignalMap, ALinkThroughAnObstacleReadsOnlyAsFarAsItsSearchWent) {
  // A pillar in the drift, 1.5 x 1 m and 2.5 m high: the links from the base
  // behind it have samples inside it, whose search for the free edge stops
  // at the pillar's side, under a metre away (read_reach_m), not at
  // max_edge_search_m (10 m). A voxel of rock made occupied 6 m beside the
  // drift changes its 8 m map block; the links that read nothing within
  // reach of that block keep their features, the pillar's among them,
  // and the map is a full refresh's.
  const auto model = mlpModel(3.0);
  const std::vector<StaticRadio> radios = {{"base", {1.0, 0.0, 1.0}, 20.0}};
  scan(0, route_.size());
  for (double x = 24.25; x < 25.5; x += 0.5) {
    for (double y = -0.25; y < 0.5; y += 0.5) {
      for (double z = 0.25; z < 2.5; z += 0.5) ASSERT_TRUE(map_.setVoxel({x, y, z}, VoxelClass::kOccupied));
    }
  }
  const SignalMap a = incremental(*model, radios);
  expectSameMap(a, full(*model, radios));

  const Eigen::Vector3d change(30.25, -8.25, 1.25);
  ASSERT_EQ(map_.classAt(change), VoxelClass::kUnknown);  // rock no scan saw
  // the links whose every point is farther (max-norm) from its map block
  // (16 voxels a side; its sub-block of 4 is inside it) than what their
  // features read plus the refresh's margin: these have to be kept
  const Eigen::AlignedBox3d block = alignedCube(map_, change, 4);
  std::size_t keepable = 0, pillar_kept = 0;
  for (const SignalCell& c : a.cells) {
    auto f = extractor_.compute(map_, radios[0].position, c.position);
    ASSERT_TRUE(f) << f.error();
    const double reach = linkReach(extractor_, f.value());
    const double nearest = segmentGap(radios[0].position, c.position, block);
    if (!(nearest > reach + linkMargin(map_))) continue;
    ++keepable;
    // inside the pillar, read less than 2 m, within max_edge_search_m of the block
    if (f->max_v >= 0.0 && f->read_reach_m < 2.0 && nearest < extractor_.params().max_edge_search_m) ++pillar_kept;
  }
  EXPECT_GT(pillar_kept, 20u);  // (a reach of max_edge_search_m for them would compute them again)

  ASSERT_TRUE(map_.setVoxel(change, VoxelClass::kOccupied));
  const SignalMap b = incremental(*model, radios);
  expectSameMap(b, full(*model, radios));
  EXPECT_GE(b.blocks_changed, 1u);
  EXPECT_GE(b.links_reused, keepable);  // (with max_edge_search_m, not the pillar's links)

  // the pillar made 0.5 m wider on one side: its links read that, computed again
  for (double x = 24.25; x < 25.5; x += 0.5) {
    for (double z = 0.25; z < 2.5; z += 0.5) ASSERT_TRUE(map_.setVoxel({x, 0.75, z}, VoxelClass::kOccupied));
  }
  const SignalMap c = incremental(*model, radios);
  expectSameMap(c, full(*model, radios));
  EXPECT_LT(c.links_reused + pillar_kept / 2, c.links);
}

TEST_F(IncrementalSignalMap, AChangeRecomputesTheLinksNearItsSubBlockNotAcrossItsWholeBlock) {
  // Two voxels of one map block (8 m a side: x in [24, 32), y in [-8, 0),
  // z in [0, 8)) made occupied at its opposite corners: one of the drift's
  // air 0.75 m from its wall (x 30.25 m; its sub-block of 2 m: x in [30,
  // 32), y in [-2, 0), z in [0, 2)), one of rock no scan saw 5 m beside the
  // drift (x 24.25 m; x in [24, 26), y in [-8, -6)). The block reaches across
  // the drift's half and every link beside it; the two sub-blocks (and
  // the box around both, nearly the block) only the links that pass near
  // them. The links whose reach stays clear of both sub-blocks keep their
  // features (more than would with the whole block), those that read the
  // drift's voxel are computed again (the knife-edge model reads their
  // Fresnel clearance), and the map is a full refresh's.
  const auto model = knifeModel();
  ASSERT_TRUE(model);
  const std::vector<StaticRadio> radios = {{"base", {1.0, 0.0, 1.0}, 20.0}};
  scan(0, route_.size());
  const SignalMap a = incremental(*model, radios);
  const Eigen::Vector3d air(30.25, -1.25, 1.25), rock(24.25, -7.75, 1.25);
  ASSERT_EQ(map_.classAt(air), VoxelClass::kFree);
  ASSERT_EQ(map_.classAt(rock), VoxelClass::kUnknown);
  const Eigen::AlignedBox3d block = alignedCube(map_, air, 4), sub_air = alignedCube(map_, air, 2),
                            sub_rock = alignedCube(map_, rock, 2);
  ASSERT_TRUE(block.isApprox(alignedCube(map_, rock, 4)));  // one block
  std::size_t keep_sub = 0, keep_block = 0;
  std::vector<LinkFeatureSet> before;
  for (const SignalCell& c : a.cells) {
    auto f = extractor_.compute(map_, radios[0].position, c.position);
    ASSERT_TRUE(f) << f.error();
    const double need = linkReach(extractor_, f.value()) + linkMargin(map_);
    keep_sub += segmentGap(radios[0].position, c.position, sub_air) > need &&
                segmentGap(radios[0].position, c.position, sub_rock) > need;
    keep_block += segmentGap(radios[0].position, c.position, block) > need;
    before.push_back(f.value());
  }
  EXPECT_GT(keep_sub, keep_block + 10);

  ASSERT_TRUE(map_.setVoxel(air, VoxelClass::kOccupied));
  ASSERT_TRUE(map_.setVoxel(rock, VoxelClass::kOccupied));
  std::size_t read_it = 0;  // links whose features changed: they must be computed again
  for (std::size_t i = 0; i < a.cells.size(); ++i) {
    auto f = extractor_.compute(map_, radios[0].position, a.cells[i].position);
    ASSERT_TRUE(f) << f.error();
    read_it += f->max_v != before[i].max_v || f->n_occupied != before[i].n_occupied;
  }
  EXPECT_GT(read_it, 0u);
  const SignalMap b = incremental(*model, radios);
  expectSameMap(b, full(*model, radios));  // fails if a link that read the voxel kept its features
  EXPECT_EQ(b.blocks_changed, 1u);
  EXPECT_EQ(b.sub_blocks_changed, 2u);
  EXPECT_GE(b.links_reused, keep_sub);  // (fails with the whole block as the change: checked)
  EXPECT_LE(b.links_reused + read_it, b.links);
}

TEST_F(IncrementalSignalMap, AChangedModelPowerOrThresholdIsPredictedAgain) {
  const auto model = mlpModel(3.0);
  std::vector<StaticRadio> radios = {{"base", {1.0, 0.0, 1.0}, 20.0}, {"relay", {40.0, 1.0, 0.8}, 10.0}};
  scan(0, 12);
  const SignalMap a = incremental(*model, radios);
  ASSERT_GT(a.links, 100u);
  const SignalMap b = incremental(*model, radios);
  EXPECT_EQ(b.predictions_reused, b.links);

  // the model's std calibrated online (as every learner update does): every link predicted again
  Example surprise;
  surprise.features.log10_distance = 1.0;
  surprise.path_loss_db = 200.0;
  surprise.tx_power_dbm = 20.0;
  for (int k = 0; k < 20; ++k) model->calibrateOnline(surprise);
  const SignalMap c = incremental(*model, radios);
  expectSameMap(c, full(*model, radios));
  EXPECT_TRUE(c.cells_reused);
  EXPECT_EQ(c.links_reused, c.links);
  EXPECT_EQ(c.predictions_reused, 0u);
  std::size_t wider = 0;  // the new std is in the map (else a stale prediction would pass above)
  for (std::size_t i = 0; i < b.cells.size(); ++i) wider += c.cells[i].rss_std_db > b.cells[i].rss_std_db;
  EXPECT_GT(wider, b.cells.size() / 2);

  // another power for the relay: its links only
  radios[1].tx_power_dbm = 5.0;
  const SignalMap d = incremental(*model, radios);
  expectSameMap(d, full(*model, radios));
  EXPECT_GT(d.predictions_reused, 0u);
  EXPECT_LT(d.predictions_reused, d.links);
  EXPECT_EQ(d.predictions_reused + d.predictions_reused, d.links);  // one link to each radio per cell

  // another threshold (p_link reads it): every link
  params_.connectivity_threshold_dbm = -70.0;
  const SignalMap e = incremental(*model, radios);
  expectSameMap(e, full(*model, radios));
  EXPECT_EQ(e.predictions_reused, 0u);
  EXPECT_EQ(e.links_reused, e.links);
}

TEST_F(IncrementalSignalMap, AStdCalibrationAloneKeepsEachLinksMeanAndNoveltyTerm) {
  const auto model = mlpModel(3.0);
  const std::vector<StaticRadio> radios = {{"base", {1.0, 0.0, 1.0}, 20.0}, {"relay", {40.0, 1.0, 0.8}, 10.0}};
  scan(0, 12);
  const SignalMap a = incremental(*model, radios);
  ASSERT_GT(a.links, 100u);
  std::size_t novel = 0;  // links with a novelty term: else keeping it is not tested
  LinkFeatureSet unlike;  // one of them
  for (std::size_t i = 0; i < a.cells.size(); i += 7) {
    const auto f = extractor_.compute(map_, radios[0].position, a.cells[i].position);
    if (!f || !(model->uncertainty().noveltyPart(f.value()) > 0.0)) continue;
    ++novel;
    unlike = f.value();
  }
  ASSERT_GT(novel, 0u);

  // the link recalibration steps (the learner's between two updates): the
  // means and the novelty terms are the previous refresh's, the rest anew
  for (int k = 0; k < 40; ++k) model->mutableUncertainty().observeLink(1.5, 0.3, false);
  const SignalMap b = incremental(*model, radios);
  expectSameMap(b, full(*model, radios));
  EXPECT_EQ(b.links_reused, b.links);
  EXPECT_EQ(b.predictions_reused, 0u);
  EXPECT_EQ(b.means_reused, b.links);
  EXPECT_EQ(b.novelties_reused, b.links);
  std::size_t moved = 0;  // the recalibration is in the map (else stale predictions would pass above)
  for (std::size_t i = 0; i < a.cells.size(); ++i) moved += b.cells[i].p_link != a.cells[i].p_link;
  EXPECT_GT(moved, a.cells.size() / 2);

  // a sample of a link of the map that had a novelty term, which the
  // reservoir takes (the model has fewer than 400 references): the means,
  // and each link's novelty search brought up to date with that reference
  ASSERT_LT(model->uncertainty().noveltyReferences(), ResidualScale::kNoveltyReferences);
  Example e;
  e.features = unlike;
  e.path_loss_db = 95.0;
  e.tx_power_dbm = 20.0;
  model->calibrateOnline(e);
  ASSERT_EQ(model->uncertainty().noveltyPart(unlike), 0.0);
  const SignalMap c = incremental(*model, radios);
  expectSameMap(c, full(*model, radios));
  EXPECT_EQ(c.means_reused, c.links);
  EXPECT_EQ(c.novelties_reused, 0u);
  EXPECT_EQ(c.novelties_updated, c.links);  // (a reference added, none dropped)

  // a new mean (a fit): nothing of the predictions
  ASSERT_TRUE(model->fit(mlpExamples(6.0)));
  const SignalMap d = incremental(*model, radios);
  expectSameMap(d, full(*model, radios));
  EXPECT_EQ(d.links_reused, d.links);
  EXPECT_EQ(d.means_reused, 0u);
  EXPECT_EQ(d.novelties_reused, 0u);
  EXPECT_EQ(d.novelties_updated, 0u);  // (new references: every search made again)
}

TEST_F(IncrementalSignalMap, AnErrorEmptiesTheCache) {
  const auto model = mlpModel(3.0);
  scan(0, 6);
  (void)incremental(*model, {{"base", {1.0, 0.0, 1.0}, 20.0}});
  EXPECT_FALSE(cache_.empty());
  auto m = computeSignalMap(map_, extractor_, *model, {}, params_, nullptr, &cache_);
  EXPECT_FALSE(m);
  EXPECT_TRUE(cache_.empty());
}

}  // namespace
}  // namespace propeml
