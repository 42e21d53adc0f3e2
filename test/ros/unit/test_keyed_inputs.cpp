// Keyed scans and pose-graph updates: the messages as the core's keyframe
// scans and corrected poses (no roscore), and a message's scan in the store
// giving the map of the same scan given to the core directly; the
// integration thread's order of keyed jobs (corrections queued back to back
// run as one).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <future>
#include <limits>
#include <mutex>
#include <string>
#include <vector>

#include "propeml/io/synthetic.h"
#include "propeml/ros/cloud_integrator.h"
#include "propeml/ros/conversions.h"
#include "propeml/ros/node_context.h"

namespace propeml {
namespace {

const Eigen::Quaterniond kYaw(Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitZ()));

propeml::KeyedScan keyedMsg(std::uint64_t key, const std::vector<Eigen::Vector3f>& local) {
  propeml::KeyedScan m;
  m.header.frame_id = "map";
  m.header.stamp = ros::Time(100.0);
  m.robot_id = "husky1";
  m.key = key;
  m.pose = toPoseMsg(Eigen::Vector3d(10.0, 0.5, 1.0), kYaw);
  m.cloud = pointsToCloud(local, "husky1/keyframe");
  return m;
}

std::string errorOf(const Expected<KeyframeScan>& e) { return e.ok() ? "" : e.error(); }
std::string errorOf(const Expected<std::vector<KeyPoseUpdate>>& e) { return e.ok() ? "" : e.error(); }

TEST(KeyframeScanOf, CarriesTheKeyPoseAndThePointsInTheKeyframeFrame) {
  const std::vector<Eigen::Vector3f> local = {{1.0f, 2.0f, 0.5f}, {-3.0f, 0.25f, 1.5f}};
  const Expected<KeyframeScan> s = keyframeScanOf(keyedMsg(77, local), "husky1", "map");
  ASSERT_TRUE(s.ok()) << s.error();
  EXPECT_EQ(s->robot, "husky1");
  EXPECT_EQ(s->key, 77u);
  EXPECT_EQ(s->pose.position, Eigen::Vector3d(10.0, 0.5, 1.0));
  EXPECT_NEAR(s->pose.orientation.angularDistance(kYaw), 0.0, 1e-12);
  EXPECT_EQ(s->points, local);  // not transformed: the store places them
  // An empty robot id or frame is the topic's robot and the map frame.
  propeml::KeyedScan m = keyedMsg(78, local);
  m.robot_id.clear();
  m.header.frame_id.clear();
  EXPECT_TRUE(keyframeScanOf(m, "husky1", "map").ok());
}

TEST(KeyframeScanOf, BadMessagesAreNamed) {
  const std::vector<Eigen::Vector3f> local = {{1.0f, 2.0f, 0.5f}};
  propeml::KeyedScan m = keyedMsg(5, local);
  m.robot_id = "spot2";
  EXPECT_NE(errorOf(keyframeScanOf(m, "husky1", "map")).find("robot 'spot2'"), std::string::npos);
  m = keyedMsg(5, local);
  m.header.frame_id = "odom";
  EXPECT_NE(errorOf(keyframeScanOf(m, "husky1", "map")).find("frame 'odom'"), std::string::npos);
  m = keyedMsg(5, local);
  m.pose.position.y = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(errorOf(keyframeScanOf(m, "husky1", "map")).find("non-finite"), std::string::npos);
  m = keyedMsg(5, local);
  m.pose.orientation.w = 2.0;
  EXPECT_NE(errorOf(keyframeScanOf(m, "husky1", "map")).find("not a unit quaternion"), std::string::npos);
  m = keyedMsg(5, local);
  m.cloud.data.resize(3);
  EXPECT_NE(errorOf(keyframeScanOf(m, "husky1", "map")).find("keyed scan 5"), std::string::npos);
}

TEST(PoseUpdatesOf, KeysWithTheirPosesAndBadMessagesNamed) {
  propeml::PoseGraphUpdate u;
  u.robot_id = "husky1";
  u.keys = {3, 4};
  u.poses = {toPoseMsg(Eigen::Vector3d(1, 2, 3), kYaw), toPoseMsg(Eigen::Vector3d(4, 5, 6), Eigen::Quaterniond::Identity())};
  const Expected<std::vector<KeyPoseUpdate>> p = poseUpdatesOf(u, "husky1", "map");
  ASSERT_TRUE(p.ok()) << p.error();
  ASSERT_EQ(p->size(), 2u);
  EXPECT_EQ((*p)[1].key, 4u);
  EXPECT_EQ((*p)[1].pose.position, Eigen::Vector3d(4, 5, 6));
  u.poses.pop_back();
  EXPECT_NE(errorOf(poseUpdatesOf(u, "husky1", "map")).find("2 keys and 1 poses"), std::string::npos);
  u.poses.push_back(toPoseMsg(Eigen::Vector3d(4, 5, 6), Eigen::Quaterniond::Identity()));
  u.poses[1].orientation.w = 0.0;
  EXPECT_NE(errorOf(poseUpdatesOf(u, "husky1", "map")).find("key 4"), std::string::npos);
  u.poses[1].orientation.w = 1.0;
  u.header.frame_id = "world";
  EXPECT_NE(errorOf(poseUpdatesOf(u, "husky1", "map")).find("frame 'world'"), std::string::npos);
}

TEST(KeyframeScanOf, AMessagesScanMapsAsTheCoresAndMovesWithItsKeyframe) {
  // A scan simulated at a keyframe, sent in the keyframe frame at a drifted
  // pose, then corrected: the map equals the store fed the true pose directly.
  const BoxWorld world = straightTunnel(60.0, 4.0, 3.0);
  LidarModel lidar;
  lidar.azimuth_steps = 256;
  const Eigen::Vector3d at(20.0, 0.3, 1.0);
  Eigen::Isometry3d truth = Eigen::Isometry3d::Identity();
  truth.linear() = kYaw.toRotationMatrix();
  truth.translation() = at;
  std::vector<Eigen::Vector3f> local;
  for (const Eigen::Vector3f& p : simulateScan(world, at, lidar, 3)) {
    local.push_back((truth.inverse() * p.cast<double>()).cast<float>());
  }
  propeml::KeyedScan m = keyedMsg(9, local);
  m.pose = toPoseMsg(at + Eigen::Vector3d(0.4, 0.3, 0.0), kYaw);  // drifted
  OccupancyMap map, direct;
  ScanStore store(map), reference(direct);
  const Expected<KeyframeScan> s = keyframeScanOf(m, "husky1", "map");
  ASSERT_TRUE(s.ok()) << s.error();
  ASSERT_TRUE(store.addKeyed(s.value()).ok());
  propeml::PoseGraphUpdate u;
  u.keys = {9};
  u.poses = {toPoseMsg(at, kYaw)};
  const Expected<std::vector<KeyPoseUpdate>> p = poseUpdatesOf(u, "husky1", "map");
  ASSERT_TRUE(p.ok()) << p.error();
  const Expected<CorrectionStats> st = store.correct("husky1", p.value());
  ASSERT_TRUE(st.ok()) << st.error();
  EXPECT_EQ(st->moved, 1u);
  KeyframeScan k;
  k.robot = "husky1";
  k.key = 9;
  k.pose.position = at;
  k.pose.orientation = kYaw;
  k.points = local;
  ASSERT_TRUE(reference.addKeyed(k).ok());
  const auto a = map.toOcTree(), b = direct.toOcTree();
  ASSERT_GT(a->getNumLeafNodes(), 100u);
  EXPECT_EQ(a->getNumLeafNodes(), b->getNumLeafNodes());
  std::size_t differing = 0;
  for (auto it = a->begin_leafs(), end = a->end_leafs(); it != end; ++it) {
    const octomap::OcTreeNode* n = b->search(it.getKey(), it.getDepth());
    differing += !n || n->getLogOdds() != it->getLogOdds();
  }
  EXPECT_EQ(differing, 0u);
  EXPECT_EQ(map.numKnownVoxels(), direct.numKnownVoxels());
}

/// Keyed jobs that record what ran, in order: corrections (alone or
/// together) and scans; a promise kept when a given job has run.
struct KeyedJobLog {
  std::mutex m;
  std::vector<std::string> ran;
  std::promise<void> done, first;
  std::vector<std::string> get() {
    std::lock_guard<std::mutex> lock(m);
    return ran;
  }
};

/// A correction job of `log` for robot `robot` (its first batch keeps log.first).
CloudIntegrator::KeyedJob loggedCorrection(KeyedJobLog& log, std::size_t robot) {
  CloudIntegrator::KeyedJob j;
  j.scan = false;
  j.robot = robot;
  j.run = [] { ADD_FAILURE() << "a correction ran alone, not through run_batch"; };
  j.run_batch = [&log](const std::vector<CloudIntegrator::KeyedJob>& jobs) {
    std::string s = "together";
    for (const CloudIntegrator::KeyedJob& x : jobs) s += " " + std::to_string(x.robot);
    std::lock_guard<std::mutex> lock(log.m);
    if (log.ran.empty()) log.first.set_value();
    log.ran.push_back(s);
  };
  return j;
}

/// A keyed scan job of `log` named `name`; the `last` one keeps log.done.
CloudIntegrator::KeyedJob loggedScan(KeyedJobLog& log, const std::string& name = "scan", bool last = true) {
  CloudIntegrator::KeyedJob j;
  j.stamp_s = 1.0;
  j.run = [&log, name, last] {
    {
      std::lock_guard<std::mutex> lock(log.m);
      log.ran.push_back(name);
    }
    if (last) log.done.set_value();
  };
  return j;
}

TEST(CloudIntegratorKeyedJobs, CorrectionsQueuedBackToBackRunAsOneJobNeverPastAKeyedScan) {
  ros::Time::init();
  NodeContext ctx{NodeParams()};
  CloudIntegrator integrator(ctx);
  KeyedJobLog log;
  // queued before the thread starts: what it finds is known
  integrator.enqueueKeyed(loggedCorrection(log, 0));
  integrator.enqueueKeyed(loggedCorrection(log, 1));
  integrator.enqueueKeyed(loggedCorrection(log, 3));
  integrator.enqueueKeyed(loggedScan(log, "scan a", false));
  integrator.enqueueKeyed(loggedCorrection(log, 2));
  integrator.enqueueKeyed(loggedScan(log, "scan b", true));
  integrator.start();
  ASSERT_EQ(log.done.get_future().wait_for(std::chrono::seconds(60)), std::future_status::ready);
  integrator.stop();
  EXPECT_EQ(log.get(), (std::vector<std::string>{"together 0 1 3", "scan a", "together 2", "scan b"}));
}

TEST(CloudIntegratorKeyedJobs, ACorrectionWaitsItsWindowForMoreAndAKeyedScanEndsTheWait) {
  ros::Time::init();
  for (const double window_s : {30.0, 0.0}) {
    NodeParams p;
    p.correction_batch_window_s = window_s;
    NodeContext ctx(p);
    CloudIntegrator integrator(ctx);
    KeyedJobLog log;
    integrator.start();  // running: it may take the first correction at once
    integrator.enqueueKeyed(loggedCorrection(log, 0));
    if (window_s == 0.0) {  // no window: the first runs alone before the second comes
      ASSERT_EQ(log.first.get_future().wait_for(std::chrono::seconds(60)), std::future_status::ready);
    }
    integrator.enqueueKeyed(loggedCorrection(log, 1));
    integrator.enqueueKeyed(loggedScan(log));  // ends a window at once (the test takes no 30 s)
    ASSERT_EQ(log.done.get_future().wait_for(std::chrono::seconds(60)), std::future_status::ready);
    integrator.stop();
    const std::vector<std::string> want =
        window_s > 0 ? std::vector<std::string>{"together 0 1", "scan"}
                     : std::vector<std::string>{"together 0", "together 1", "scan"};
    EXPECT_EQ(log.get(), want) << "window " << window_s << " s";
  }
}

}  // namespace
}  // namespace propeml
