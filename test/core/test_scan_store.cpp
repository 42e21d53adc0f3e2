// The scan store: keyed scans, late keyframes, scans without a keyframe,
// pose-graph corrections rebuilt exactly, the memory bound, bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include "keyframe_fixture.h"
#include "propeml/io/synthetic.h"
#include "propeml/map/scan_store.h"

namespace propeml {
namespace {

using VoxelMap = std::map<std::uint64_t, float>;  // keyId -> log-odds of every known voxel

/// Every known voxel of the map with its log-odds (from toOcTree, expanded).
VoxelMap voxelsOf(const OccupancyMap& map) {
  const std::unique_ptr<octomap::OcTree> tree = map.toOcTree();
  tree->expand();
  VoxelMap out;
  for (auto it = tree->begin_leafs(), end = tree->end_leafs(); it != end; ++it) {
    out[keyId(it.getKey())] = it->getLogOdds();
  }
  return out;
}

/// The same voxels with the same log-odds (exact), and the class cache agreeing.
void expectSameMap(const OccupancyMap& a, const OccupancyMap& b) {
  const VoxelMap va = voxelsOf(a), vb = voxelsOf(b);
  ASSERT_FALSE(va.empty());
  EXPECT_EQ(va.size(), vb.size());
  std::size_t differing = 0;
  for (const auto& [id, lo] : va) {
    const auto it = vb.find(id);
    if (it == vb.end() || it->second != lo) ++differing;
  }
  EXPECT_EQ(differing, 0u) << "of " << va.size() << " voxels";
  EXPECT_EQ(a.numKnownVoxels(), b.numKnownVoxels());
  EXPECT_EQ(a.numKnownVoxels(), va.size());  // the class cache holds what the log-odds say
  MapReadView view = a.read();
  std::size_t wrong_class = 0;
  for (const auto& [id, lo] : va) wrong_class += view.classAt(keyOfId(id)) != a.classify(lo);
  EXPECT_EQ(wrong_class, 0u);
}

/// The surface planes of these voxels (nullopt: none), read through one view
/// (taken after toOcTree: a thread holding a view must not call the writer).
std::vector<std::optional<SurfacePlane>> planesOf(const OccupancyMap& map, const VoxelMap& voxels) {
  std::vector<std::optional<SurfacePlane>> out;
  MapReadView view = map.read();
  for (const auto& entry : voxels) {
    const SurfacePlane* p = view.surfaceOf(keyOfId(entry.first));
    out.push_back(p ? std::optional<SurfacePlane>(*p) : std::nullopt);
  }
  return out;
}

/// The same surface plane on every known voxel (bit for bit), and as many planes.
void expectSamePlanes(const OccupancyMap& a, const OccupancyMap& b) {
  EXPECT_EQ(a.numSurfacePlanes(), b.numSurfacePlanes());
  const VoxelMap voxels = voxelsOf(a);
  const std::vector<std::optional<SurfacePlane>> pa = planesOf(a, voxels), pb = planesOf(b, voxels);
  std::size_t planes = 0, differing = 0;
  for (std::size_t i = 0; i < pa.size(); ++i) {
    planes += pa[i].has_value();
    if (!pa[i] || !pb[i]) {
      differing += pa[i].has_value() != pb[i].has_value();
      continue;
    }
    differing += pa[i]->normal != pb[i]->normal || pa[i]->offset_m != pb[i]->offset_m ||
                 pa[i]->oriented != pb[i]->oriented;
  }
  EXPECT_GT(planes, 0u);
  EXPECT_EQ(differing, 0u) << "of " << planes << " planes";
}

Eigen::Isometry3d isometry(const KeyframePose& p) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = p.orientation.toRotationMatrix();
  t.translation() = p.position;
  return t;
}

/// A robot in the L tunnel: keyframes every 2 m, each keyframe's frame yawed
/// along the route (and a little more), its scan in that frame.
const test::KeyframedRoute& mission() {
  static const test::KeyframedRoute m = test::keyframedLTunnel(360, [](std::size_t i, const Eigen::Vector3d& p) {
    return (p.y() > 0.5 ? M_PI / 2 : 0.0) + 0.05 * std::sin(double(i));
  });
  return m;
}

/// Keyframe i's pose drifted: 1.5 % of the distance along the route and a yaw
/// random walk of about 0.2 deg a keyframe (deterministic).
KeyframePose drifted(std::size_t i) {
  const KeyframePose& t = mission().truth[i];
  KeyframePose d;
  const double s = 2.0 * double(i);
  const double yaw = 0.0035 * double(i) + 0.002 * std::sin(0.7 * double(i));
  d.position = t.position + Eigen::Vector3d(0.015 * s * 0.3, 0.015 * s, 0.002 * s);
  d.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())) * t.orientation;
  return d;
}

KeyframeScan keyed(std::size_t i, const KeyframePose& pose, const std::string& robot = "husky1") {
  KeyframeScan s;
  s.robot = robot;
  s.key = 1000 + i;
  s.pose = pose;
  s.points = mission().local_points[i];
  return s;
}

std::vector<KeyPoseUpdate> truthOf(const std::vector<std::size_t>& indices) {
  std::vector<KeyPoseUpdate> out;
  for (const std::size_t i : indices) out.push_back({1000 + i, mission().truth[i]});
  return out;
}

std::vector<std::size_t> range(std::size_t from, std::size_t to) {
  std::vector<std::size_t> v;
  for (std::size_t i = from; i < to; ++i) v.push_back(i);
  return v;
}

/// A map built from scratch from keyframes `order` at their true poses.
void buildTrue(ScanStore& store, const std::vector<std::size_t>& order) {
  for (const std::size_t i : order) ASSERT_TRUE(store.addKeyed(keyed(i, mission().truth[i])).ok());
}

TEST(ScanStore, GlobalCorrectionEqualsTheMapOfTheTruePoses) {
  const std::size_t n = mission().truth.size();
  ASSERT_GE(n, 40u);
  OccupancyMap map, scratch;
  ScanStore store(map), truth(scratch);
  for (std::size_t i = 0; i < n; ++i) ASSERT_TRUE(store.addKeyed(keyed(i, drifted(i))).ok());
  buildTrue(truth, range(0, n));
  // The drifted map is another map (walls doubled where the drift is large).
  EXPECT_NE(voxelsOf(map), voxelsOf(scratch));
  const Expected<CorrectionStats> st = store.correct("husky1", truthOf(range(0, n)));
  ASSERT_TRUE(st.ok()) << st.error();
  EXPECT_EQ(st.value().moved, n - 1);  // keyframe 0 has no drift
  EXPECT_EQ(st.value().unchanged, 1u);
  EXPECT_EQ(st.value().scans_replayed, n);
  expectSameMap(map, scratch);
  EXPECT_EQ(map.numSurfacePlanes(), scratch.numSurfacePlanes());  // every block rebuilt: planes exact too
  const std::optional<KeyframePose> p = store.poseOf("husky1", 1005);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->position, mission().truth[5].position);
}

TEST(ScanStore, ATeamsUpdatesAtOnceGiveTheMapOfEachInTurnReplayingEachScanOnce) {
  // two robots sharing the tunnel (alternate keyframes), both drifted
  const std::size_t n = mission().truth.size();
  auto robot = [](std::size_t i) { return std::string(i % 2 ? "husky2" : "husky1"); };
  OccupancyMap at_once, in_turn, scratch;
  ScanStore a(at_once), b(in_turn), truth(scratch);
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_TRUE(a.addKeyed(keyed(i, drifted(i), robot(i))).ok());
    ASSERT_TRUE(b.addKeyed(keyed(i, drifted(i), robot(i))).ok());
  }
  buildTrue(truth, range(0, n));
  std::vector<std::size_t> even, odd;
  for (std::size_t i = 0; i < n; ++i) (i % 2 ? odd : even).push_back(i);
  // the same robot twice: its later poses win (a first, wrong update of husky1's last keyframes)
  std::vector<KeyPoseUpdate> wrong = truthOf({even[even.size() - 1], even[even.size() - 2]});
  for (KeyPoseUpdate& u : wrong) u.pose.position.x() += 3.0;
  std::vector<KeyPoseUpdate> bad = truthOf({odd[0]});
  bad.push_back({999999, mission().truth[0]});  // no such keyframe: this update alone is refused
  const std::vector<Expected<CorrectionStats>> r =
      a.correctAll({{"husky1", wrong}, {"husky2", bad}, {"husky1", truthOf(even)}, {"husky2", truthOf(odd)}});
  ASSERT_EQ(r.size(), 4u);
  EXPECT_TRUE(r[0].ok() && r[2].ok() && r[3].ok());
  ASSERT_FALSE(r[1].ok());
  EXPECT_NE(r[1].error().find("999999"), std::string::npos) << r[1].error();
  EXPECT_EQ(r[3].value().moved, odd.size());
  EXPECT_EQ(r[3].value().scans_replayed, n);  // one rebuild, every scan once
  EXPECT_EQ(r[2].value().rebuilt, r[3].value().rebuilt);
  const Expected<CorrectionStats> b1 = b.correct("husky1", truthOf(even));
  const Expected<CorrectionStats> b2 = b.correct("husky2", truthOf(odd));
  ASSERT_TRUE(b1.ok() && b2.ok());
  EXPECT_GT(b1->scans_replayed + b2->scans_replayed, n);  // in turn: replayed twice where both robots were
  expectSameMap(at_once, scratch);
  expectSameMap(in_turn, scratch);
  EXPECT_EQ(a.poseOf("husky1", 1000 + even.back())->position, mission().truth[even.back()].position);
  EXPECT_EQ(a.stats().corrections, 3u);  // the refused one not counted
}

TEST(ScanStore, AReplaySplitBetweenTwoThreadsGivesTheMapOfOneThreadVoxelForVoxelAndPlaneForPlane) {
  // A global correction of the L tunnel, replayed on one ray-casting thread
  // and split across a plane between two (the scans across it cast by both),
  // with rays merged per end voxel and without.
  const std::size_t n = mission().truth.size();
  for (const bool merge : {false, true}) {
    SCOPED_TRACE(merge ? "one ray per end voxel" : "every ray");
    MapParams one, two;
    one.integration_threads = 1;
    two.integration_threads = 2;
    one.one_ray_per_end_voxel = two.one_ray_per_end_voxel = merge;
    OccupancyMap serial(one), split(two), scratch(one);
    ScanStore a(serial), b(split), truth(scratch);
    for (std::size_t i = 0; i < n; ++i) {
      ASSERT_TRUE(a.addKeyed(keyed(i, drifted(i))).ok());
      ASSERT_TRUE(b.addKeyed(keyed(i, drifted(i))).ok());
    }
    buildTrue(truth, range(0, n));
    const Expected<CorrectionStats> sa = a.correct("husky1", truthOf(range(0, n)));
    const Expected<CorrectionStats> sb = b.correct("husky1", truthOf(range(0, n)));
    ASSERT_TRUE(sa.ok() && sb.ok());
    EXPECT_EQ(sa->replay_sides, 1);
    EXPECT_EQ(sa->scans_straddling, 0u);
    EXPECT_EQ(sb->replay_sides, 2);
    EXPECT_GT(sb->scans_straddling, 0u);  // the plane crosses scans: both threads cast them
    EXPECT_LT(sb->scans_straddling, n);  // but not every scan
    EXPECT_EQ(sb->scans_replayed, n);
    EXPECT_EQ(sb->rebuilt, sa->rebuilt);
    expectSameMap(split, serial);
    expectSameMap(split, scratch);
    expectSamePlanes(split, serial);
    expectSamePlanes(split, scratch);
    // and the map goes on from there as the serial one: the next scans' stamps are new
    ASSERT_TRUE(a.addKeyed(keyed(n - 1, mission().truth[n - 1], "husky9")).ok());
    ASSERT_TRUE(b.addKeyed(keyed(n - 1, mission().truth[n - 1], "husky9")).ok());
    expectSameMap(split, serial);
  }
}

TEST(ScanStore, ExactWithOneRayPerEndVoxel) {
  // Rays merged in their end voxel outside the rebuilt blocks stay merged in a rebuild.
  MapParams mp;
  mp.one_ray_per_end_voxel = true;
  const std::size_t n = 30;
  OccupancyMap map(mp), scratch(mp);
  ScanStore store(map), truth(scratch);
  for (std::size_t i = 0; i < n; ++i) ASSERT_TRUE(store.addKeyed(keyed(i, i < 20 ? mission().truth[i] : drifted(i))).ok());
  buildTrue(truth, range(0, n));
  const Expected<CorrectionStats> st = store.correct("husky1", truthOf(range(20, n)));
  ASSERT_TRUE(st.ok()) << st.error();
  EXPECT_EQ(st.value().moved, 10u);
  expectSameMap(map, scratch);
}

TEST(ScanStore, LocalCorrectionRebuildsOnlyTheBlocksItMoves) {
  const std::size_t n = mission().truth.size(), first_moved = n - 12;
  OccupancyMap map, scratch, footprint;
  ScanStore store(map), truth(scratch);
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_TRUE(store.addKeyed(keyed(i, i < first_moved ? mission().truth[i] : drifted(i))).ok());
  }
  buildTrue(truth, range(0, n));
  // The blocks the moved scans touch at either pose (their footprints: the
  // stored points, quantised as the store keeps them, walked in a third map).
  std::set<std::uint64_t> moved_blocks;
  const double q = ScanStoreParams().point_quantum_m;
  for (std::size_t i = first_moved; i < n; ++i) {
    for (const bool old_pose : {true, false}) {
      const KeyframePose pose = old_pose ? drifted(i) : mission().truth[i];
      Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
      t.linear() = pose.orientation.normalized().toRotationMatrix();
      t.translation() = pose.position;
      std::vector<Eigen::Vector3f> w;
      for (const Eigen::Vector3f& p : mission().local_points[i]) {
        const Eigen::Vector3d quantised(q * double(std::lround(p.x() / q)), q * double(std::lround(p.y() / q)),
                                        q * double(std::lround(p.z() / q)));
        w.push_back((t * quantised).cast<float>());
      }
      // (the drifted pose's as it was integrated, the new one's as correct() finds it)
      const Expected<OccupancyMap::BlockIds> b =
          old_pose ? footprint.blocksTouched(pose.position, w) : footprint.blocksReached(pose.position, w);
      ASSERT_TRUE(b.ok());
      moved_blocks.insert(b.value().begin(), b.value().end());
    }
  }
  const VoxelMap before = voxelsOf(map);
  const Expected<CorrectionStats> st = store.correct("husky1", truthOf(range(first_moved, n)));
  ASSERT_TRUE(st.ok()) << st.error();
  EXPECT_EQ(st.value().moved, 12u);
  expectSameMap(map, scratch);
  // Only a part of the map was re-integrated, and nothing changed outside those blocks.
  EXPECT_LT(st.value().scans_replayed, n);
  EXPECT_GT(st.value().scans_replayed, 12u);  // scans of the earlier keyframes that saw the same blocks
  EXPECT_EQ(st.value().blocks_rebuilt, moved_blocks.size());
  const VoxelMap after = voxelsOf(map);
  std::size_t changed = 0, changed_outside = 0;
  for (const auto& [id, lo] : after) {
    const auto it = before.find(id);
    if (it != before.end() && it->second == lo) continue;
    ++changed;
    changed_outside += !moved_blocks.count(BlockGrid<LogOddsVoxel>::blockId(keyOfId(id)));
  }
  for (const auto& [id, lo] : before) {
    if (!after.count(id)) changed_outside += !moved_blocks.count(BlockGrid<LogOddsVoxel>::blockId(keyOfId(id)));
  }
  EXPECT_GT(changed, 100u);
  EXPECT_EQ(changed_outside, 0u);
}

TEST(ScanStore, LateKeyframesAreIntegratedInTheirArrivalOrder) {
  // A robot out of range: keyframes 20..29 arrive after 30..39 (a burst), drifted; then corrected.
  std::vector<std::size_t> order = range(0, 20);
  for (std::size_t i = 30; i < 40; ++i) order.push_back(i);
  for (std::size_t i = 20; i < 30; ++i) order.push_back(i);
  OccupancyMap map, scratch;
  ScanStore store(map), truth(scratch);
  for (const std::size_t i : order) ASSERT_TRUE(store.addKeyed(keyed(i, drifted(i))).ok()) << i;
  EXPECT_EQ(store.stats().keyed_scans, 40u);
  buildTrue(truth, order);
  const Expected<CorrectionStats> st = store.correct("husky1", truthOf(range(0, 40)));
  ASSERT_TRUE(st.ok()) << st.error();
  expectSameMap(map, scratch);
}

TEST(ScanStore, ScansWithoutAKeyframeSurviveARebuild) {
  // A second robot registered by tf (fixed scans, map frame) drives the same tunnel between the keyframes.
  const std::size_t n = 30;
  OccupancyMap map, scratch;
  ScanStore store(map), truth(scratch);
  auto addFixed = [&](ScanStore& s, std::size_t i) {
    const Eigen::Isometry3d t = isometry(mission().truth[i]);
    std::vector<Eigen::Vector3f> w;
    for (const Eigen::Vector3f& p : mission().local_points[i]) w.push_back((t * p.cast<double>()).cast<float>());
    return s.addFixed(mission().truth[i].position + Eigen::Vector3d(0.3, 0.1, 0.2), w).ok();
  };
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_TRUE(store.addKeyed(keyed(i, drifted(i))).ok());
    ASSERT_TRUE(truth.addKeyed(keyed(i, mission().truth[i])).ok());
    if (i % 3 == 0) {
      ASSERT_TRUE(addFixed(store, i));
      ASSERT_TRUE(addFixed(truth, i));
    }
  }
  EXPECT_EQ(store.stats().fixed_scans, 10u);
  const Expected<CorrectionStats> st = store.correct("husky1", truthOf(range(0, n)));
  ASSERT_TRUE(st.ok()) << st.error();
  EXPECT_EQ(st.value().scans_replayed, n + 10);
  expectSameMap(map, scratch);
}

TEST(ScanStore, MemoryBoundEvictsTheOldestAndFreezesThem) {
  OccupancyMap map;
  ScanStoreParams p;
  p.max_memory_mb = 0.5 * 1.0;
  ASSERT_THROW(ScanStore(map, p), ParamError);  // below the range [1, 1e6]
  p.max_memory_mb = 1.0;
  ScanStore store(map, p);
  const std::size_t n = 40;
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_TRUE(store.addKeyed(keyed(i, drifted(i))).ok());
    EXPECT_LE(double(store.stats().bytes), 1e6);
  }
  const ScanStoreStats s = store.stats();
  EXPECT_GT(s.evicted_scans, 0u);
  EXPECT_EQ(s.evicted_scans + s.keyed_scans, n);
  EXPECT_GT(s.sealed_blocks, 0u);
  EXPECT_FALSE(store.poseOf("husky1", 1000));  // evicted
  // Correcting an evicted keyframe: frozen, the map unchanged.
  const VoxelMap before = voxelsOf(map);
  const Expected<CorrectionStats> st = store.correct("husky1", truthOf({1}));
  ASSERT_TRUE(st.ok()) << st.error();
  EXPECT_EQ(st.value().frozen, 1u);
  EXPECT_EQ(st.value().moved, 0u);
  EXPECT_EQ(voxelsOf(map), before);
  EXPECT_EQ(store.stats().corrections, 0u);
}

TEST(ScanStore, BadInputIsRefusedAndChangesNothing) {
  OccupancyMap map;
  ScanStore store(map);
  ASSERT_TRUE(store.addKeyed(keyed(0, mission().truth[0])).ok());
  const VoxelMap before = voxelsOf(map);
  auto errorOf = [](const auto& e) { return e.ok() ? std::string() : e.error(); };
  KeyframeScan bad = keyed(1, mission().truth[1]);
  bad.pose.position.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(errorOf(store.addKeyed(bad)).find("not finite"), std::string::npos);
  bad = keyed(1, mission().truth[1]);
  bad.pose.orientation.coeffs() *= 1.1;
  EXPECT_NE(errorOf(store.addKeyed(bad)).find("not a unit quaternion"), std::string::npos);
  bad = keyed(1, mission().truth[1], "");
  EXPECT_NE(errorOf(store.addKeyed(bad)).find("robot id is empty"), std::string::npos);
  EXPECT_NE(errorOf(store.addKeyed(keyed(0, mission().truth[0]))).find("already integrated"), std::string::npos);
  bad = keyed(1, mission().truth[1]);
  bad.pose.position.x() = 1e9;
  EXPECT_NE(errorOf(store.addKeyed(bad)).find("addressable"), std::string::npos);
  // Corrections: an unknown key or robot is named; one bad pose refuses the whole update.
  std::vector<KeyPoseUpdate> u = truthOf({0});
  u.push_back({77, mission().truth[0]});
  EXPECT_NE(errorOf(store.correct("husky1", u)).find("key 77"), std::string::npos);
  EXPECT_NE(errorOf(store.correct("spot2", truthOf({0}))).find("robot 'spot2'"), std::string::npos);
  u = {{1000, drifted(3)}};
  u.push_back({1000, mission().truth[0]});
  u.back().pose.orientation = Eigen::Quaterniond(0.0, 0.0, 0.0, 0.0);
  EXPECT_NE(errorOf(store.correct("husky1", u)).find("not a unit quaternion"), std::string::npos);
  EXPECT_EQ(voxelsOf(map), before);
  EXPECT_EQ(store.stats().keyed_scans, 1u);
  EXPECT_EQ(store.stats().corrections, 0u);
  // A pose within 1e-3 of unit is accepted (normalised).
  KeyframeScan ok = keyed(1, mission().truth[1]);
  ok.pose.orientation.coeffs() *= 1.0005;
  EXPECT_TRUE(store.addKeyed(ok).ok());
}

TEST(ScanStore, ParamsNameTheirKeys) {
  ScanStoreParams p;
  p.point_quantum_m = 0.1;
  try {
    p.validate();
    ADD_FAILURE() << "no error";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("scan_store.point_quantum_m"), std::string::npos) << e.what();
  }
  // 32767 quanta of 1 mm do not reach a 40 m max range.
  OccupancyMap map;
  p.point_quantum_m = 0.001;
  try {
    ScanStore store(map, p);
    ADD_FAILURE() << "no error";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("map.max_range_m"), std::string::npos) << e.what();
  }
}

TEST(ScanStore, ReadersSeeTheOldMapOrTheNewDuringACorrection) {
  // The class cache changes in one exclusive lock at the commit: a view
  // taken during the replay sees the map before, one after sees the map
  // after, never a mix (its known-voxel count is one of the two).
  const std::size_t n = 30;
  OccupancyMap map, scratch;
  ScanStore store(map), truth(scratch);
  for (std::size_t i = 0; i < n; ++i) ASSERT_TRUE(store.addKeyed(keyed(i, drifted(i))).ok());
  buildTrue(truth, range(0, n));
  const std::size_t before = map.numKnownVoxels(), after = scratch.numKnownVoxels();
  ASSERT_NE(before, after);
  std::atomic<bool> done{false};
  std::atomic<std::size_t> views{0}, mixed{0};
  std::thread reader([&] {
    while (!done) {
      MapReadView view = map.read();
      const std::size_t k = view.numKnownVoxels();
      mixed += k != before && k != after;
      (void)view.classAt(mission().truth[5].position);
      ++views;
    }
  });
  const Expected<CorrectionStats> st = store.correct("husky1", truthOf(range(0, n)));
  done = true;
  reader.join();
  ASSERT_TRUE(st.ok()) << st.error();
  EXPECT_GT(views.load(), 0u);
  EXPECT_EQ(mixed.load(), 0u);
  expectSameMap(map, scratch);
}

TEST(ScanStore, ClampingMakesOrderMatter) {
  // Why the replay keeps the integration order (and a removal by subtraction
  // is not exact): the same hits and misses on one voxel in another order
  // give another log-odds once a clamping bound is reached.
  MapParams mp;
  OccupancyMap a(mp), b(mp);
  const Eigen::Vector3d origin(0.25, 0.25, 0.25);
  const std::vector<Eigen::Vector3f> hit = {Eigen::Vector3f(3.25f, 0.25f, 0.25f)};
  const std::vector<Eigen::Vector3f> pass = {Eigen::Vector3f(6.25f, 0.25f, 0.25f)};
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(a.insertScan(origin, hit).ok());
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(a.insertScan(origin, pass).ok());
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(b.insertScan(origin, pass).ok());
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(b.insertScan(origin, hit).ok());
  const octomap::OcTreeKey k = *a.keys().keyOf(Eigen::Vector3d(3.25, 0.25, 0.25));
  EXPECT_NE(a.logOddsOf(k), b.logOddsOf(k));
}

}  // namespace
}  // namespace propeml
