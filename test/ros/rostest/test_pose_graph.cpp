// rostest of a mission with drift and loop closures (run.sh BUILD OUT
// pose_graph, ctest ros.pose_graph), under simulated time (the test is the
// clock). One robot drives the L tunnel out and back (a keyframe every 2 m,
// 2 s apart); its keyed scans carry drifted poses (planDrift: 1.5 % of the
// distance and a yaw walk of 0.3 deg / sqrt(m), seeded), the back end
// corrects them at its loop closures (the true poses of the keyframes up to
// then) and at the end; while the robot is in the branch it is out of range
// and its keyed scans and RSS reports come in a burst when it is back. Every
// message is published at its delivery time, as rosbag play would: the same
// data mission_to_bag --keyed writes, fed without a bag. After the last
// correction: the node's map (~save_map) against the core's map of the true
// poses, link features against the core's, no keyed scan dropped, memory
// bounded, and the samples re-placed. No sleeps: every wait is on the node's
// status with a deadline (the clock runs on meanwhile).
#include <gtest/gtest.h>
#include <octomap/OcTree.h>
#include <propeml/GetLinkFeatures.h>
#include <propeml/KeyedScan.h>
#include <propeml/NodeStatus.h>
#include <propeml/PoseGraphUpdate.h>
#include <propeml/RssMeasurement.h>
#include <propeml/SaveMap.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <rosgraph_msgs/Clock.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <mutex>
#include <random>
#include <unistd.h>

#include "node_fixture.h"
#include "propeml/features/link_features.h"
#include "propeml/io/drift.h"
#include "propeml/io/synthetic.h"
#include "propeml/map/scan_store.h"
#include "propeml/ros/conversions.h"

namespace propeml {
namespace {

KeyframePose keyframePose(const Eigen::Isometry3d& T) {
  KeyframePose p;
  p.position = T.translation();
  p.orientation = Eigen::Quaterniond(T.linear());
  return p;
}

constexpr double kStart_s = 1000.0;  // mission time 0 in ROS time
const Eigen::Vector3d kBase(-1.0, 0.0, 1.5);
constexpr std::uint64_t kKey0 = 100;

/// The mission: the L tunnel out and back, a keyframe every 2 m at 1 m/s
/// (its frame along the route), a base report every second.
struct Mission {
  std::vector<TrueKeyframe> keyframes;
  std::vector<std::vector<Eigen::Vector3f>> local;  ///< each keyframe's scan in its frame
  std::vector<PlannedReport> reports;
  DriftPlan plan;
  std::vector<OutOfRange> out_of_range;
};

const Mission& mission() {
  static const Mission m = [] {
    Mission out;
    const BoxWorld world = straightAndLTunnel();
    LidarModel lidar;
    lidar.azimuth_steps = 512;
    lidar.range_noise_m = 0.02;
    std::vector<Eigen::Vector3d> route = straightAndLTunnelRoute(2.0);
    const std::size_t n_out = route.size();
    for (std::size_t i = n_out - 1; i-- > 0;) route.push_back(route[i]);  // and back
    for (std::size_t i = 0; i < route.size(); ++i) {
      const Eigen::Vector3d dir = i + 1 < route.size() ? route[i + 1] - route[i] : route[i] - route[i - 1];
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = Eigen::AngleAxisd(std::atan2(dir.y(), dir.x()), Eigen::Vector3d::UnitZ()).toRotationMatrix();
      T.translation() = route[i];
      out.keyframes.push_back({"husky1", 2.0 * double(i), T});
      std::vector<Eigen::Vector3f> local;
      const Eigen::Isometry3d to_local = T.inverse();
      for (const Eigen::Vector3f& w : simulateScan(world, route[i], lidar, i)) {
        local.push_back((to_local * w.cast<double>()).cast<float>());
      }
      out.local.push_back(std::move(local));
    }
    const double end_s = out.keyframes.back().t_s;
    for (double t = 1.0; t < end_s; t += 1.0) out.reports.push_back({t, {"husky1"}});
    out.out_of_range = {{"husky1", 50.0, 110.0}};  // the branch and back
    DriftParams dp;
    dp.seed = 5;
    out.plan = planDrift(out.keyframes, out.reports, dp, out.out_of_range);
    return out;
  }();
  return m;
}

/// The robot's true antenna position (the keyframes' positions, linear between them).
Eigen::Vector3d truePosition(double t) {
  const auto& k = mission().keyframes;
  const std::size_t i = std::min(k.size() - 2, std::size_t(t / 2.0));
  const double w = (t - k[i].t_s) / (k[i + 1].t_s - k[i].t_s);
  return (1.0 - w) * k[i].pose.translation() + w * k[i + 1].pose.translation();
}

propeml::KeyedScan keyedMsg(std::size_t i) {
  const Mission& m = mission();
  propeml::KeyedScan msg;
  msg.header.stamp = ros::Time(kStart_s + m.keyframes[i].t_s);
  msg.header.frame_id = "map";
  msg.robot_id = "husky1";
  msg.key = kKey0 + i;
  msg.pose = toPoseMsg(m.plan.drifted[i]);
  msg.cloud = pointsToCloud(m.local[i], "husky1/keyframe");
  return msg;
}

/// The core's map of the true poses, the keyframes integrated in `order`.
void coreMap(OccupancyMap& map, const std::vector<std::size_t>& order) {
  ScanStore store(map);
  for (const std::size_t i : order) {
    KeyframeScan k;
    k.robot = "husky1";
    k.key = kKey0 + i;
    k.pose = keyframePose(mission().keyframes[i].pose);
    k.points = mission().local[i];
    ASSERT_TRUE(store.addKeyed(k).ok());
  }
}

/// The core on the node's history: the keyed scans at their drifted poses in
/// delivery order, each correction applied where it came.
void coreReplay(OccupancyMap& map) {
  const Mission& m = mission();
  ScanStore store(map);
  for (const DriftEvent& e : m.plan.events) {
    if (e.kind == DriftEvent::Kind::kKeyframe) {
      KeyframeScan k;
      k.robot = "husky1";
      k.key = kKey0 + e.index;
      k.pose = keyframePose(m.plan.drifted[e.index]);
      k.points = m.local[e.index];
      ASSERT_TRUE(store.addKeyed(k).ok());
    } else if (e.kind == DriftEvent::Kind::kCorrection) {
      std::vector<KeyPoseUpdate> u;
      for (const std::size_t i : e.keyframes) u.push_back({kKey0 + i, keyframePose(m.keyframes[i].pose)});
      ASSERT_TRUE(store.correct("husky1", u).ok());
    }
  }
}

/// Leaf key -> occupied, of every known voxel (expanded).
std::map<std::uint64_t, bool> classes(octomap::OcTree& tree) {
  tree.expand();
  std::map<std::uint64_t, bool> out;
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    out[keyId(it.getKey())] = tree.isNodeOccupied(*it);
  }
  return out;
}

struct Agreement {
  std::size_t both = 0, same = 0;
  double fraction() const { return both ? double(same) / double(both) : 0.0; }
};
Agreement agreement(const std::map<std::uint64_t, bool>& a, const std::map<std::uint64_t, bool>& b) {
  Agreement g;
  for (const auto& [id, occ] : a) {
    const auto it = b.find(id);
    if (it == b.end()) continue;
    ++g.both;
    g.same += it->second == occ;
  }
  return g;
}

class PoseGraphTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ros::NodeHandle nh;
    simClock().publisher = nh.advertise<rosgraph_msgs::Clock>("/clock", 10);
    status_sub_ = subscribeStatus(nh);
    scans_ = nh.advertise<propeml::KeyedScan>("/husky1/keyed_scans", 1000);
    graph_ = nh.advertise<propeml::PoseGraphUpdate>("/husky1/pose_graph", 10);
    rss_ = nh.advertise<propeml::RssMeasurement>("/rss", 1000);
  }
  static void TearDownTestSuite() {
    status_sub_.shutdown();
    scans_.shutdown();
    graph_.shutdown();
    rss_.shutdown();
    simClock().publisher.shutdown();
  }
  static inline ros::Subscriber status_sub_;
  static inline ros::Publisher scans_, graph_, rss_;
};

TEST_F(PoseGraphTest, AfterTheLastCorrectionTheMapAndSamplesAreThoseOfTheTruePoses) {
  const Mission& m = mission();
  ASSERT_GE(m.plan.corrections, 3u);  // two loop closures on the way back and the end
  ASSERT_GT(m.plan.late_keyframes, 20u);
  ASSERT_GT(m.plan.late_reports, 50u);
  ASSERT_TRUE(waitSim([] { return simClock().publisher.getNumSubscribers() > 0; }, 30.0)) << "nobody listens to /clock";
  setClock(ros::Time(kStart_s - 1.0));
  ASSERT_TRUE(waitSim([] { return haveStatus(); }, 30.0)) << "no /propeml/status";
  ASSERT_TRUE(waitSim(
      [] {
        return scans_.getNumSubscribers() > 0 && graph_.getNumSubscribers() > 0 && rss_.getNumSubscribers() > 0;
      },
      30.0));
  // Every message at its delivery time, in delivery order. Before a report
  // or a correction, the node has received the keyframes delivered before it
  // (two topics: a small message can overtake a large one published just
  // before it; a correction naming a keyframe not yet integrated is refused,
  // and mission_to_bag --keyed writes a correction 0.5 s after its keyframe).
  std::size_t published = 0, corrections = 0;
  std::vector<std::size_t> order;  // the keyframes in delivery (= integration) order
  for (const DriftEvent& e : m.plan.events) {
    clockTo(ros::Time(kStart_s + e.deliver_s));
    switch (e.kind) {
      case DriftEvent::Kind::kKeyframe:
        scans_.publish(keyedMsg(e.index));
        order.push_back(e.index);
        ++published;
        break;
      case DriftEvent::Kind::kReport: {
        ASSERT_TRUE(waitSim([published] { return status().keyed_scans_received >= published; }, 60.0))
            << status().keyed_scans_received << " of " << published << " keyed scans received";
        const PlannedReport& r = m.reports[e.index];
        propeml::RssMeasurement msg;
        msg.header.stamp = ros::Time(kStart_s + r.t_s);
        msg.tx_id = "base";
        msg.rx_id = "husky1";
        const double d = (truePosition(r.t_s) - kBase).norm();
        msg.rss_dbm = float(std::max(-110.0, -30.0 - 25.0 * std::log10(std::max(d, 1.0))));
        msg.noise_dbm = std::nanf("");
        rss_.publish(msg);
        break;
      }
      case DriftEvent::Kind::kCorrection: {
        ASSERT_TRUE(waitSim([published] { return status().keyed_scans_received >= published; }, 60.0))
            << status().keyed_scans_received << " of " << published << " keyed scans received";
        propeml::PoseGraphUpdate u;
        u.header.stamp = ros::Time(kStart_s + e.stamp_s);
        u.header.frame_id = "map";
        u.robot_id = "husky1";
        for (const std::size_t i : e.keyframes) {
          u.keys.push_back(kKey0 + i);
          u.poses.push_back(toPoseMsg(m.keyframes[i].pose));
        }
        graph_.publish(u);
        ++corrections;
        break;
      }
    }
  }
  const std::size_t n = m.keyframes.size();
  ASSERT_EQ(published, n);
  ASSERT_EQ(corrections, m.plan.corrections);
  // the last correction applied, and the refresh after it (at the next
  // learning update: the clock runs on faster here) done
  ASSERT_TRUE(waitSim([n] { return status().keyed_scans_integrated >= n; }, 120.0));
  ASSERT_TRUE(waitSim(
      [corrections] {
        const propeml::NodeStatus s = status();
        return s.pose_updates_applied >= corrections && !s.samples_refresh_pending;
      },
      120.0, 0.05))
      << status().pose_updates_applied << " of " << corrections << " corrections applied ("
      << status().pose_updates_received << " received, " << status().pose_updates_refused << " refused); refresh pending "
      << int(status().samples_refresh_pending);
  const propeml::NodeStatus st = status();
  // no keyed scan dropped; memory bounded (scan_store/max_memory_mb: 64 in pose_graph.test)
  EXPECT_EQ(st.keyed_scans_received, n);
  EXPECT_EQ(st.keyed_scans_integrated, n);
  EXPECT_EQ(st.keyed_scans_dropped_queue_full, 0u);
  EXPECT_EQ(st.keyed_scans_refused, 0u);
  EXPECT_EQ(st.pose_updates_refused, 0u);
  EXPECT_EQ(st.keyframes_frozen, 0u);
  EXPECT_EQ(st.stored_scans, n);
  EXPECT_EQ(st.stored_scans_evicted, 0u);
  EXPECT_GT(st.stored_scans_mb, 0.0);
  EXPECT_LE(st.stored_scans_mb, 64.0);
  // every report a sample (none without a position: the late ones waited for their keyframes)
  EXPECT_EQ(st.rss_received, m.reports.size());
  EXPECT_EQ(st.rss_dropped_unknown_position, 0u);
  EXPECT_EQ(st.samples_measured, m.reports.size());
  // the samples followed: every drifted one re-placed at least once
  // (the first correction moves most of them, the later ones the rest)
  EXPECT_GE(st.sample_refreshes, 1u);
  EXPECT_GE(st.samples_replaced, m.reports.size() / 2);

  // The node's map against the core's of the true poses.
  OccupancyMap same_order, stamp_order;
  coreMap(same_order, order);
  std::vector<std::size_t> by_stamp(n);
  for (std::size_t i = 0; i < n; ++i) by_stamp[i] = i;
  coreMap(stamp_order, by_stamp);
  char dir[] = "/tmp/propeml_pose_graph_XXXXXX";
  ASSERT_NE(mkdtemp(dir), nullptr);
  const std::string bt = std::string(dir) + "/map.bt";
  propeml::SaveMap save;
  save.request.path = bt;
  ASSERT_TRUE(call("/propeml/save_map", save));  // (node_fixture.h: a persistent connection, one reconnect)
  ASSERT_TRUE(save.response.success) << save.response.message;
  EXPECT_EQ(save.response.known_voxels, same_order.numKnownVoxels());
  octomap::OcTree node_tree(same_order.resolution());
  ASSERT_TRUE(node_tree.readBinary(bt));
  std::remove(bt.c_str());
  rmdir(dir);
  const auto node_classes = classes(node_tree);
  const auto same_classes = classes(*same_order.toOcTree());
  const auto stamp_classes = classes(*stamp_order.toOcTree());
  const Agreement same = agreement(node_classes, same_classes), stamp = agreement(node_classes, stamp_classes);
  // the same scans in the same order at the true poses: the same map
  EXPECT_EQ(node_classes.size(), same_classes.size());
  EXPECT_EQ(same.same, same.both);
  // integrated in stamp order (the late burst in its place): >= 99 % of the voxels both know
  EXPECT_GE(stamp.fraction(), 0.99) << stamp.same << " of " << stamp.both;
  EXPECT_GT(stamp.both, node_classes.size() * 9 / 10);
  std::printf("[ pose_graph ] %zu keyframes (%zu late), %zu corrections; node map vs the true poses' map: %zu of %zu "
              "voxels agree (same order), %zu of %zu (stamp order); samples replaced %llu, refeaturised %llu\n",
              n, m.plan.late_keyframes, corrections, same.same, same.both, stamp.same, stamp.both,
              (unsigned long long)st.samples_replaced, (unsigned long long)st.samples_refeaturised);

  // Link features of 200 links between points of the route (and the base):
  // the core's on the node's history, every feature; the core's on the map
  // of the true poses, every feature of the line of sight and the diffraction
  // sweep (voxel classes: the same map), and the surface-plane features
  // (antenna heights, the two-ray term) on most links: a voxel with too few
  // hits for a plane of its own borrows a neighbour's plane as it is when the
  // voxel is integrated, so the planes next to a rebuilt block's edge depend
  // on what the map held then (docs/propem.md "Keyed scans and pose-graph
  // corrections"); measured: 195 of 200 links within the tolerance.
  OccupancyMap replay;
  coreReplay(replay);
  const LinkFeatureExtractor ex{FeatureParams()};
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> when(0.0, m.keyframes.back().t_s - 0.01);
  int compared = 0, planes_same = 0;
  constexpr double kFloat = 1e-4;  // expectSameFeatures' tolerance
  for (int l = 0; l < 200; ++l) {
    const Eigen::Vector3d tx = l % 4 == 0 ? kBase : truePosition(when(rng));
    const Eigen::Vector3d rx = truePosition(when(rng)) + Eigen::Vector3d(0.0, 0.0, 0.2);
    propeml::GetLinkFeatures srv;
    srv.request.tx = pt(tx);
    srv.request.rx = pt(rx);
    ASSERT_TRUE(call("/propeml/get_link_features", srv)) << "link " << l;
    const auto f = ex.compute(same_order, tx, rx);
    const auto r = ex.compute(replay, tx, rx);
    ASSERT_EQ(srv.response.success, f.ok()) << srv.response.message;
    ASSERT_EQ(srv.response.success, r.ok()) << srv.response.message;
    if (!f) continue;
    SCOPED_TRACE("link " + std::to_string(l));
    const propeml::LinkFeatures& n = srv.response.features;
    expectSameFeatures(n, r.value());
    EXPECT_DOUBLE_EQ(n.distance_m, f->distance_m);
    EXPECT_EQ(n.n_free, f->n_free);
    EXPECT_EQ(n.n_occupied, f->n_occupied);
    EXPECT_EQ(n.n_maybe, f->n_maybe);
    EXPECT_EQ(n.n_unknown, f->n_unknown);
    EXPECT_NEAR(n.not_free_length_m, f->not_free_length_m, 1e-9);
    EXPECT_EQ(n.strictly_visible, f->strictly_visible);
    EXPECT_EQ(n.strictly_not_visible, f->strictly_not_visible);
    EXPECT_NEAR(n.diffraction_loss_db, f->diffraction_loss_db, kFloat);
    EXPECT_NEAR(n.max_v, f->max_v, kFloat);
    planes_same += std::abs(n.reflection_loss_db - f->reflection_loss_db) <= kFloat &&
                   std::abs(n.tx_height_m - f->tx_height_m) <= kFloat && std::abs(n.rx_height_m - f->rx_height_m) <= kFloat;
    ++compared;
  }
  EXPECT_GE(compared, 190);
  EXPECT_GE(planes_same, compared * 95 / 100);
  std::printf("[ pose_graph ] link features: %d links; surface-plane features equal to the true poses' map on %d\n",
              compared, planes_same);
}

}  // namespace
}  // namespace propeml

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "propeml_pose_graph_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
