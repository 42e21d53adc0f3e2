// Samples that follow a pose-graph correction: KeyframeTracks (a robot's
// positions from its keyframes, in any order, corrected in place),
// LinkSampler::replace, MapChanges (which links may read a rebuilt block),
// OnlineLearner::refreshSamples, and the whole path on the L tunnel: samples
// made at drifted keyframes, a correction, the refresh, and the samples equal
// those made at the true keyframes on the true map.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "keyframe_fixture.h"
#include "propeml/features/link_features.h"
#include "propeml/learning/keyframe_tracks.h"
#include "propeml/learning/link_sampler.h"
#include "propeml/learning/online_learner.h"
#include "propeml/map/block_grid.h"
#include "propeml/map/key_coder.h"
#include "propeml/map/scan_store.h"

namespace propeml {
namespace {

KeyframePose at(double x, double y, double yaw = 0.0) {
  KeyframePose p;
  p.position = Eigen::Vector3d(x, y, 0.0);
  p.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  return p;
}

TEST(KeyframeTracks, InterpolatesBetweenKeyframesInAnyOrderAndFollowsCorrections) {
  KeyframeTracks k(5.0, 1.0);
  k.addRadio("r1", "husky1", Eigen::Vector3d(1.0, 0.0, 0.5));  // antenna 1 m ahead, 0.5 m up
  EXPECT_TRUE(k.has("r1"));
  EXPECT_FALSE(k.has("husky1"));
  EXPECT_FALSE(k.at("r1", 10.0).known());  // no keyframe yet
  // late first: the keyframe of t = 14 comes before the one of t = 10
  ASSERT_TRUE(k.addKeyframe("husky1", 2, 14.0, at(4.0, 0.0)).ok());
  ASSERT_TRUE(k.addKeyframe("husky1", 1, 10.0, at(0.0, 0.0, M_PI / 2)).ok());
  EXPECT_DOUBLE_EQ(k.newestStamp("r1"), 14.0);
  // at a keyframe: its antenna (the offset turned with the keyframe)
  const RadioPosition p10 = k.at("r1", 10.0);
  ASSERT_TRUE(p10.known());
  EXPECT_NEAR((p10.position - Eigen::Vector3d(0.0, 1.0, 0.5)).norm(), 0.0, 1e-12);
  // between: linear between the two antennas
  const RadioPosition p12 = k.at("r1", 12.0);
  ASSERT_TRUE(p12.known());
  EXPECT_NEAR((p12.position - Eigen::Vector3d(2.5, 0.5, 0.5)).norm(), 0.0, 1e-12);
  // held within max_hold_s of the ends, unknown beyond
  EXPECT_TRUE(k.at("r1", 14.9).known());
  EXPECT_FALSE(k.at("r1", 15.2).known());
  EXPECT_FALSE(k.at("r1", 8.5).known());
  // a gap wider than max_keyframe_gap_s: only held near its ends
  ASSERT_TRUE(k.addKeyframe("husky1", 3, 24.0, at(10.0, 0.0)).ok());
  EXPECT_FALSE(k.at("r1", 19.0).known());
  EXPECT_TRUE(k.at("r1", 23.5).known());
  // a correction moves every position that depends on the keyframe
  ASSERT_TRUE(k.setPose("husky1", 2, at(4.0, 2.0)));
  EXPECT_NEAR((k.at("r1", 12.0).position - Eigen::Vector3d(2.5, 1.5, 0.5)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((k.at("r1", 10.0).position - Eigen::Vector3d(0.0, 1.0, 0.5)).norm(), 0.0, 1e-12);
  // bad input changes nothing
  EXPECT_FALSE(k.addKeyframe("husky1", 2, 30.0, at(0, 0)).ok());  // key again
  EXPECT_FALSE(k.addKeyframe("spot2", 9, 30.0, at(0, 0)).ok());   // no radio follows spot2
  EXPECT_FALSE(k.addKeyframe("husky1", 9, std::nan(""), at(0, 0)).ok());
  EXPECT_FALSE(k.addKeyframe("husky1", 9, 30.0, at(std::nan(""), 0)).ok());
  EXPECT_FALSE(k.setPose("husky1", 77, at(0, 0)));
  EXPECT_EQ(k.numKeyframes("husky1"), 3u);
  EXPECT_THROW(KeyframeTracks(0.0, 1.0), ParamError);
  EXPECT_THROW(KeyframeTracks(5.0, -1.0), ParamError);
}

TEST(LinkSampler, AKeyframeRobotIsPlacedFromItsKeyframesAndReplacedAfterACorrection) {
  ReplayParams p;
  p.augment = false;
  LinkSampler s(p, -94.0);
  s.setRadio({"base", RadioKind::kBase, 20.0});
  s.setRadio({"r1", RadioKind::kRobot, 17.0});
  s.keyframes().addRadio("r1", "husky1", Eigen::Vector3d::Zero());
  ASSERT_TRUE(s.tracks().addSample("base", {0.0, Eigen::Vector3d(0, 0, 1.5)}));
  Sample out;
  // no keyframe: unknown (a pose track of r1 is not used)
  ASSERT_TRUE(s.tracks().addSample("r1", {100.0, Eigen::Vector3d(50, 0, 0)}));
  EXPECT_EQ(s.onReport({100.0, "base", "r1", -60.0, 0}, out), LinkSampler::Outcome::kUnknownPosition);
  ASSERT_TRUE(s.keyframes().addKeyframe("husky1", 1, 98.0, at(10.0, 0.0)).ok());
  ASSERT_TRUE(s.keyframes().addKeyframe("husky1", 2, 102.0, at(14.0, 0.0)).ok());
  ASSERT_EQ(s.onReport({100.0, "base", "r1", -60.0, 0}, out), LinkSampler::Outcome::kSample);
  EXPECT_NEAR((out.rx - Eigen::Vector3d(12.0, 0.0, 0.0)).norm(), 0.0, 1e-12);
  Sample again = out;
  EXPECT_FALSE(s.replace(again));  // nothing moved
  ASSERT_TRUE(s.keyframes().setPose("husky1", 2, at(14.0, 4.0)));
  EXPECT_TRUE(s.replace(again));
  EXPECT_NEAR((again.rx - Eigen::Vector3d(12.0, 2.0, 0.0)).norm(), 0.0, 1e-12);
  EXPECT_EQ(again.tx, out.tx);  // the base does not follow keyframes
}

/// Distance from a point to an axis-aligned box.
double boxDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  return (p.cwiseMax(lo).cwiseMin(hi) - p).norm();
}

// Never misses a link within the features' reach of a rebuilt block (checked
// against the exact distance, segment sampled finely), and does not flag
// links far from every rebuilt block.
TEST(MapChanges, FlagsEveryLinkWithinReachOfARebuiltBlock) {
  const FeatureParams f;
  const double res = 0.1;
  MapChanges c(f, res);
  EXPECT_TRUE(c.empty());
  EXPECT_FALSE(c.linkTouches(Eigen::Vector3d::Zero(), Eigen::Vector3d(10, 0, 0)));
  // the block of (20.05, 0.05, 0.05) and one of (-30.05, 40.05, 0.05)
  const KeyCoder coder(res);
  OccupancyMap::BlockIds blocks;
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> boxes;
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(20.05, 0.05, 0.05), Eigen::Vector3d(-30.05, 40.05, 0.05)}) {
    const octomap::OcTreeKey k = *coder.keyOf(p);
    blocks.push_back(BlockGrid<float>::blockId(k));
    octomap::OcTreeKey k0 = k;
    for (int i = 0; i < 3; ++i) k0[i] = octomap::key_type(k[i] & ~15);
    const Eigen::Vector3d lo = coder.centre(k0) - Eigen::Vector3d::Constant(res / 2);
    boxes.push_back({lo, lo + Eigen::Vector3d::Constant(16 * res)});
  }
  c.addRebuilt(blocks);
  EXPECT_EQ(c.numBlocks(), 2u);
  const double reach = std::max(f.floor_search_m, f.max_edge_search_m) +
                       f.fresnel_search_factor * 0.5 * std::sqrt(f.wavelength_m() * f.max_link_distance_m);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-80.0, 80.0);
  int near = 0, far_unflagged = 0, far = 0;
  for (int l = 0; l < 3000; ++l) {
    const Eigen::Vector3d a(u(rng), u(rng), 0.3 * u(rng)), b(u(rng), u(rng), 0.3 * u(rng));
    double d = 1e9;
    for (int i = 0; i <= 400; ++i) {
      const Eigen::Vector3d p = a + (b - a) * (i / 400.0);
      for (const auto& [lo, hi] : boxes) d = std::min(d, boxDistance(p, lo, hi));
    }
    if (d <= reach) {
      ++near;
      EXPECT_TRUE(c.linkTouches(a, b)) << "a link " << d << " m from a rebuilt block";
    } else if (d > reach + 3.0 * MapChanges::kCell_m) {  // (cells: up to a cell diagonal of slack)
      ++far;
      far_unflagged += !c.linkTouches(a, b);
    }
  }
  EXPECT_GT(near, 100);
  EXPECT_GT(far, 50);
  EXPECT_EQ(far_unflagged, far);  // beyond the cells' slack nothing is flagged
  c.clear();
  EXPECT_TRUE(c.empty());
  EXPECT_FALSE(c.linkTouches(Eigen::Vector3d(20, 0, 0), Eigen::Vector3d(21, 0, 0)));
}

Sample linkSample(double t, double d, const LinkFeatureExtractor& ex, const OccupancyMap& map) {
  Sample s;
  s.t_s = t;
  s.tx_id = "base";
  s.rx_id = "r1";
  s.tx = Eigen::Vector3d(0, 0, 1);
  s.rx = Eigen::Vector3d(d, 0.3 * std::sin(t), 1);
  s.features = ex.compute(map, s.tx, s.rx).value();
  s.rss_dbm = -40.0 - 20.0 * std::log10(d) - 0.05 * d;
  s.path_loss_db = 20.0 - s.rss_dbm;
  return s;
}

// A learner whose samples were refreshed trains as one that had the
// refreshed samples from the start.
TEST(OnlineLearner, RefreshedSamplesAreWhatTheNextUpdateTrainsOn) {
  OccupancyMap map;
  const LinkFeatureExtractor ex{FeatureParams()};
  LearningParams p;
  p.epochs = 5;
  auto stale = OnlineLearner::create(p);
  auto fresh = OnlineLearner::create(p);
  ASSERT_TRUE(stale.ok() && fresh.ok());
  for (int i = 0; i < 300; ++i) {
    const double t = 0.2 * i, d = 2.0 + 0.25 * i;
    Sample s = linkSample(t, d, ex, map);
    Sample wrong = s;  // placed 3 m off: its distance features are wrong
    wrong.rx.x() += 3.0;
    wrong.features = ex.compute(map, wrong.tx, wrong.rx).value();
    stale.value()->addSample(wrong);
    fresh.value()->addSample(s);
  }
  std::size_t calls = 0;
  const std::size_t replaced = stale.value()->refreshSamples([&](Sample& s) {
    ++calls;
    if (s.t_s < 20.0) return false;  // the first 100 are left as they are...
    s.rx.x() -= 3.0;
    s.features = ex.compute(map, s.tx, s.rx).value();
    return true;
  });
  EXPECT_EQ(calls, 300u);
  EXPECT_EQ(replaced, 200u);
  // ... in the fresh learner too
  fresh.value()->refreshSamples([&](Sample& s) {
    if (s.t_s >= 20.0) return false;
    s.rx.x() += 3.0;
    s.features = ex.compute(map, s.tx, s.rx).value();
    return true;
  });
  ASSERT_TRUE(stale.value()->update().ran);
  ASSERT_TRUE(fresh.value()->update().ran);
  const auto a = stale.value()->models(), b = fresh.value()->models();
  const LinkFeatureSet q = ex.compute(map, Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(37, 1, 1)).value();
  for (std::size_t i = 0; i < a->models().size(); ++i) {
    EXPECT_DOUBLE_EQ(a->models()[i]->predict(q), b->models()[i]->predict(q)) << a->models()[i]->name();
  }
}

// The whole path on the L tunnel: a robot's keyframes at drifted poses, RSS
// samples of a base placed from them and featurised on the drifted map; the
// back end's correction (the true poses); the refresh (LinkSampler::replace,
// then the features again where a radio moved or the link reads a rebuilt
// block). The samples are then those made at the true poses on the true map.
TEST(SampleRefresh, SamplesAfterACorrectionEqualThoseOfTheTruePoses) {
  const test::KeyframedRoute route =
      test::keyframedLTunnel(180, [](std::size_t, const Eigen::Vector3d& p) { return p.y() > 0.5 ? M_PI / 2 : 0.0; });
  const std::size_t n = route.truth.size();
  std::vector<KeyframePose> drift;
  for (std::size_t i = 0; i < n; ++i) {
    KeyframePose d = route.truth[i];
    d.position += Eigen::Vector3d(0.006 * i, 0.02 * i, 0.0);
    d.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(0.004 * i, Eigen::Vector3d::UnitZ())) * d.orientation;
    drift.push_back(d);
  }
  const FeatureParams fp;
  const LinkFeatureExtractor ex(fp);
  ReplayParams rp;
  rp.augment = false;
  // one run: keyframes (stamp 2 s apart) into the store and the sampler, a
  // report every second between two keyframes
  struct Run {
    OccupancyMap map;
    ScanStore store{map};
    LinkSampler sampler;
    std::vector<Sample> samples;
    explicit Run(const ReplayParams& p) : sampler(p, -94.0) {}
  };
  auto run = [&](Run& r, const std::vector<KeyframePose>& poses) {
    r.sampler.setRadio({"base", RadioKind::kBase, 20.0});
    r.sampler.setRadio({"r1", RadioKind::kRobot, 17.0});
    r.sampler.keyframes().addRadio("r1", "husky1", Eigen::Vector3d(0.0, 0.0, -0.3));
    ASSERT_TRUE(r.sampler.tracks().addSample("base", {0.0, route.truth[0].position}).ok());
    for (std::size_t i = 0; i < n; ++i) {
      ASSERT_TRUE(r.store.addKeyed({"husky1", i, poses[i], route.local_points[i]}).ok());
      ASSERT_TRUE(r.sampler.keyframes().addKeyframe("husky1", i, 2.0 * i, poses[i]).ok());
      if (i == 0) continue;
      Sample s;
      ASSERT_EQ(r.sampler.onReport({2.0 * i - 1.0, "base", "r1", -70.0, -1}, s), LinkSampler::Outcome::kSample);
      auto f = ex.compute(r.map, s.tx, s.rx);
      if (!f) continue;
      s.features = f.value();
      r.samples.push_back(s);
    }
  };
  Run truth(rp), live(rp);
  run(truth, route.truth);
  run(live, drift);
  ASSERT_EQ(live.samples.size(), truth.samples.size());
  ASSERT_GT(live.samples.size(), 20u);
  // the correction, as the node applies it: the store, then the sampler's keyframes at the poses the map holds
  std::vector<KeyPoseUpdate> update;
  for (std::size_t i = 0; i < n; ++i) update.push_back({i, route.truth[i]});
  const Expected<CorrectionStats> st = live.store.correct("husky1", update);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->moved, n - 1);
  MapChanges changes(fp, live.map.resolution());
  changes.addRebuilt(st->rebuilt);
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_TRUE(live.sampler.keyframes().setPose("husky1", i, *live.store.poseOf("husky1", i)));
  }
  std::size_t moved = 0, refeaturised = 0;
  for (Sample& s : live.samples) {
    const bool m = live.sampler.replace(s);
    moved += m;
    if (m || changes.linkTouches(s.tx, s.rx)) {
      s.features = ex.compute(live.map, s.tx, s.rx).value();
      ++refeaturised;
    }
  }
  EXPECT_EQ(moved, live.samples.size());  // the drift moved every keyframe but the first
  EXPECT_EQ(refeaturised, live.samples.size());
  // the map of the true poses, and the samples made on it: the same samples
  // at the end (the live ones see the final map; compare with it)
  for (std::size_t j = 0; j < live.samples.size(); ++j) {
    const Sample& a = live.samples[j];
    const Sample& b = truth.samples[j];
    EXPECT_NEAR((a.rx - b.rx).norm(), 0.0, 1e-9) << "sample " << j;
    EXPECT_NEAR((a.tx - b.tx).norm(), 0.0, 1e-9);
    const LinkFeatureSet fb = ex.compute(truth.map, b.tx, b.rx).value();
    EXPECT_EQ(a.features.n_free, fb.n_free) << "sample " << j;
    EXPECT_EQ(a.features.n_occupied, fb.n_occupied);
    EXPECT_EQ(a.features.n_unknown, fb.n_unknown);
    EXPECT_NEAR(a.features.diffraction_loss_db, fb.diffraction_loss_db, 1e-9);
    EXPECT_NEAR(a.features.reflection_loss_db, fb.reflection_loss_db, 1e-9);
  }
}

}  // namespace
}  // namespace propeml
