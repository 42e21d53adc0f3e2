// rostest of the node's keyed inputs (run.sh BUILD OUT keyed_scans, ctest
// ros.keyed_scans): a burst of keyed scans five minutes old at drifted poses
// (no tf at all), then a pose-graph update with the true poses; the node's
// map must then be the core's map of the true poses (the voxel count and the
// link features exactly), no keyed scan dropped, and bad keyed messages
// counted without changing the map. No sleeps: every wait is on the node's
// status with a deadline.
#include <gtest/gtest.h>
#include <propeml/GetLinkFeatures.h>
#include <propeml/KeyedScan.h>
#include <propeml/NodeStatus.h>
#include <propeml/PoseGraphUpdate.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>

#include <cmath>
#include <functional>
#include <mutex>
#include <random>

#include "propeml/features/link_features.h"
#include "propeml/io/synthetic.h"
#include "propeml/map/scan_store.h"
#include "propeml/ros/conversions.h"
#include "keyframe_fixture.h"
#include "rostest_util.h"

namespace propeml {
namespace {

/// The L tunnel driven by one robot: a keyframe every 2 m, yawed along the
/// route, its scan in its own frame; the drift: 1.5 % of the distance and a
/// yaw walk of ~0.2 deg a keyframe.
struct Keyframes {
  std::vector<KeyframePose> truth, drift;
  std::vector<std::vector<Eigen::Vector3f>> local;
};

const Keyframes& keyframes() {
  static const Keyframes k = [] {
    test::KeyframedRoute route =
        test::keyframedLTunnel(512, [](std::size_t, const Eigen::Vector3d& p) { return p.y() > 0.5 ? M_PI / 2 : 0.0; });
    Keyframes out;
    for (std::size_t i = 0; i < route.truth.size(); ++i) {
      const KeyframePose& t = route.truth[i];
      const double s = 2.0 * double(i);
      KeyframePose d;
      d.position = t.position + Eigen::Vector3d(0.0045 * s, 0.015 * s, 0.0);
      d.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(0.0035 * double(i), Eigen::Vector3d::UnitZ())) * t.orientation;
      out.drift.push_back(d);
    }
    out.truth = std::move(route.truth);
    out.local = std::move(route.local_points);
    return out;
  }();
  return k;
}

propeml::KeyedScan keyedMsg(std::size_t i, const ros::Time& stamp) {
  propeml::KeyedScan m;
  m.header.stamp = stamp;
  m.header.frame_id = "map";
  m.robot_id = "husky1";
  m.key = 5000 + i;
  m.pose = toPoseMsg(keyframes().drift[i].position, keyframes().drift[i].orientation);
  m.cloud = pointsToCloud(keyframes().local[i], "husky1/keyframe");
  return m;
}

class KeyedScansTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ros::NodeHandle nh;
    status_sub_ = subscribeStatus(nh);
    scans_ = nh.advertise<propeml::KeyedScan>("/husky1/keyed_scans", 1000);
    graph_ = nh.advertise<propeml::PoseGraphUpdate>("/husky1/pose_graph", 10);
  }
  static void TearDownTestSuite() {
    status_sub_.shutdown();
    scans_.shutdown();
    graph_.shutdown();
  }
  static inline ros::Subscriber status_sub_;
  static inline ros::Publisher scans_, graph_;
};

TEST_F(KeyedScansTest, LateBurstThenCorrectionGivesTheMapOfTheTruePoses) {
  ASSERT_TRUE(waitFor([] { return haveStatus(); }, 30.0)) << "no /propeml/status";
  ASSERT_TRUE(waitFor([] { return scans_.getNumSubscribers() > 0 && graph_.getNumSubscribers() > 0; }, 30.0));
  const std::size_t n = keyframes().truth.size();
  // A burst of keyframes buffered while out of range: five minutes old, no tf ever.
  const ros::Time old = ros::Time::now() - ros::Duration(300.0);
  for (std::size_t i = 0; i < n; ++i) scans_.publish(keyedMsg(i, old + ros::Duration(2.0 * double(i))));
  ASSERT_TRUE(waitFor([n] { return status().keyed_scans_integrated >= n; }, 120.0))
      << status().keyed_scans_integrated << " of " << n << " integrated";
  // The back end's correction: every keyframe at its true pose.
  propeml::PoseGraphUpdate u;
  u.header.stamp = ros::Time::now();
  u.robot_id = "husky1";
  for (std::size_t i = 0; i < n; ++i) {
    u.keys.push_back(5000 + i);
    u.poses.push_back(toPoseMsg(keyframes().truth[i].position, keyframes().truth[i].orientation));
  }
  graph_.publish(u);
  ASSERT_TRUE(waitFor([] { return status().pose_updates_applied >= 1; }, 120.0));
  // The core: the same scans at the true poses, in the same order.
  OccupancyMap core;
  ScanStore store(core);
  for (std::size_t i = 0; i < n; ++i) {
    KeyframeScan k;
    k.robot = "husky1";
    k.key = 5000 + i;
    k.pose = keyframes().truth[i];
    k.points = keyframes().local[i];
    ASSERT_TRUE(store.addKeyed(k).ok());
  }
  // (the counter is raised after the rebuild's commit: this status has the corrected map)
  const propeml::NodeStatus st = status();
  EXPECT_EQ(st.keyed_scans_received, n);
  EXPECT_EQ(st.keyed_scans_integrated, n);
  EXPECT_EQ(st.keyed_scans_dropped_queue_full, 0u);
  EXPECT_EQ(st.keyed_scans_refused, 0u);
  EXPECT_EQ(st.keyframes_moved, n - 1);  // keyframe 0 has no drift
  EXPECT_EQ(st.keyframes_frozen, 0u);
  EXPECT_EQ(st.stored_scans, n);
  EXPECT_EQ(st.map_known_voxels, core.numKnownVoxels());
  // Link features along and across the tunnel: the same map, the same features.
  const LinkFeatureExtractor ex{FeatureParams()};
  std::mt19937 rng(3);
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  int compared = 0;
  for (int l = 0; l < 40; ++l) {
    const Eigen::Vector3d tx = keyframes().truth[pick(rng)].position, rx = keyframes().truth[pick(rng)].position;
    propeml::GetLinkFeatures srv;
    srv.request.tx = pt(tx);
    srv.request.rx = pt(rx);
    ASSERT_TRUE(ros::service::call("/propeml/get_link_features", srv));
    const auto f = ex.compute(core, tx, rx);
    ASSERT_EQ(srv.response.success, f.ok()) << srv.response.message;
    if (!f) continue;
    const propeml::LinkFeatures& m = srv.response.features;
    EXPECT_EQ(m.n_free, f->n_free);
    EXPECT_EQ(m.n_occupied, f->n_occupied);
    EXPECT_EQ(m.n_maybe, f->n_maybe);
    EXPECT_EQ(m.n_unknown, f->n_unknown);
    EXPECT_DOUBLE_EQ(m.not_free_length_m, f->not_free_length_m);
    EXPECT_DOUBLE_EQ(m.diffraction_loss_db, f->diffraction_loss_db);
    ++compared;
  }
  EXPECT_GE(compared, 30);
}

TEST_F(KeyedScansTest, BadKeyedMessagesAreCountedAndChangeNothing) {
  ASSERT_TRUE(waitFor([] { return haveStatus(); }, 30.0)) << "no /propeml/status";
  ASSERT_TRUE(waitFor([] { return scans_.getNumSubscribers() > 0 && graph_.getNumSubscribers() > 0; }, 30.0));
  const propeml::NodeStatus before = status();
  propeml::KeyedScan other = keyedMsg(0, ros::Time::now());
  other.key = 9000;
  other.robot_id = "spot2";  // another robot's scan on husky1's topic
  scans_.publish(other);
  propeml::KeyedScan repeated = keyedMsg(1, ros::Time::now());  // key 5001 is in (or an unknown key below)
  repeated.pose.orientation.w = 3.0;  // not a unit quaternion
  scans_.publish(repeated);
  propeml::PoseGraphUpdate u;
  u.keys = {123456};  // never integrated
  u.poses = {toPoseMsg(keyframes().truth[0].position, keyframes().truth[0].orientation)};
  graph_.publish(u);
  ASSERT_TRUE(waitFor(
      [&before] {
        const propeml::NodeStatus s = status();
        return s.keyed_scans_refused >= before.keyed_scans_refused + 2 &&
               s.pose_updates_refused >= before.pose_updates_refused + 1;
      },
      30.0));
  const propeml::NodeStatus st = status();
  EXPECT_EQ(st.keyed_scans_refused, before.keyed_scans_refused + 2);
  EXPECT_EQ(st.pose_updates_refused, before.pose_updates_refused + 1);
  EXPECT_EQ(st.keyed_scans_integrated, before.keyed_scans_integrated);
  EXPECT_EQ(st.map_known_voxels, before.map_known_voxels);
}

}  // namespace
}  // namespace propeml

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "propeml_keyed_scans_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
