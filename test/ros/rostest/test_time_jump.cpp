// rostest of propeml_node under simulated time (test/ros/rostest/time_jump.test):
// the test is the clock (/clock, /use_sim_time). It feeds the first feed_s of
// the bag through /tf (robot1, robot2), then the next feed_s of the mission's
// scans through two robots whose pose comes from a topic (posebot:
// geometry_msgs/PoseStamped, odombot: nav_msgs/Odometry), then moves the clock
// back to the bag start (as `rosbag play -l` does) and feeds both again. The
// node's map must equal a core map of the same scans in the same order after
// every part: a cloud placed through a pose topic lands where the core (and
// /tf, test_node_interface.cpp) puts it, and after the jump every cloud still
// finds its transform. No sleeps: every wait is on a condition with a
// wall-time deadline, the simulated clock running on meanwhile.
#include <geometry_msgs/PoseStamped.h>
#include <gtest/gtest.h>
#include <nav_msgs/Odometry.h>
#include <propeml/GetLinkFeatures.h>
#include <propeml/NodeStatus.h>
#include <propeml/PredictRss.h>
#include <propeml/RadioNetwork.h>
#include <propeml/RelayAnnouncement.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <rosgraph_msgs/Clock.h>
#include <sensor_msgs/PointCloud2.h>
#include <sensor_msgs/point_cloud2_iterator.h>
#include <tf2_eigen/tf2_eigen.h>
#include <tf2_msgs/TFMessage.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <sstream>

#include "propeml/io/io.h"
#include "propeml/features/link_features.h"
#include "propeml/io/mission.h"
#include "propeml/map/occupancy_map.h"
#include "rostest_util.h"

namespace propeml {
namespace {

std::string g_bag, g_mission;
double g_feed_s = 10.0;


// ---- the node


/// The next ~status (published after `now`): counters that include
/// everything the node received before.
propeml::NodeStatus freshStatus() {
  const ros::Time after = simClock().now;
  propeml::NodeStatus st;
  waitSim(
      [&] {
        st = status();
        return st.header.stamp > after;
      },
      30.0);
  return st;
}

geometry_msgs::PointStamped pt(const Eigen::Vector3d& v, const std::string& frame = "",
                               const ros::Time& stamp = ros::Time()) {
  geometry_msgs::PointStamped p;
  p.header.frame_id = frame;
  p.header.stamp = stamp;
  p.point.x = v.x();
  p.point.y = v.y();
  p.point.z = v.z();
  return p;
}

template <typename Srv>
bool call(const std::string& name, Srv& srv) {
  return ros::service::call(name, srv);
}

/// True if the node's tf2 buffer places `frame` at `stamp` (0: the latest)
/// into the map frame: a query in a frame it cannot transform names it.
bool nodeResolves(const std::string& frame, const ros::Time& stamp = ros::Time()) {
  propeml::GetLinkFeatures srv;
  srv.request.tx = pt(Eigen::Vector3d::Zero(), frame, stamp);
  srv.request.rx = pt(Eigen::Vector3d(5.0, 0.0, 0.0));
  if (!call("/propeml/get_link_features", srv)) return false;
  return srv.response.message.find("is in frame '" + frame + "'") == std::string::npos;
}

/// Voxel counts and classes exactly, continuous values to float precision
/// (the node receives float points in the LiDAR frame; see
/// test_node_interface.cpp).
void expectSameFeatures(const propeml::LinkFeatures& m, const LinkFeatureSet& f) {
  constexpr double kFloat = 1e-4;
  EXPECT_DOUBLE_EQ(m.distance_m, f.distance_m);
  EXPECT_EQ(m.n_free, f.n_free);
  EXPECT_EQ(m.n_occupied, f.n_occupied);
  EXPECT_EQ(m.n_maybe, f.n_maybe);
  EXPECT_EQ(m.n_unknown, f.n_unknown);
  EXPECT_EQ(m.strictly_visible, f.strictly_visible);
  EXPECT_EQ(m.strictly_not_visible, f.strictly_not_visible);
  EXPECT_NEAR(m.reflection_loss_db, f.reflection_loss_db, kFloat);
  EXPECT_NEAR(m.diffraction_loss_db, f.diffraction_loss_db, kFloat);
  EXPECT_NEAR(m.max_v, f.max_v, kFloat);
}

// ---- the pose robots: their base frame turned and shifted from the lidar,
// so a pose or a static transform applied wrongly moves the cloud. The turns
// are exact (half turns: quaternion components 0 and 1, rotation matrices of
// 0 and +-1): the mission's walls lie on voxel boundaries, where a rotation
// off by 1e-16 (e.g. a quarter turn, sqrt(0.5) components) moves hits into
// the neighbour voxel (measured: 88 of ~8000 known voxels), so the node's map
// could not be compared voxel for voxel with the core's.

struct PoseRobot {
  std::string id;
  Eigen::Quaterniond q;           ///< base orientation in the map
  Eigen::Vector3d lidar_in_base;  ///< static base_link -> lidar translation
};

const PoseRobot kPosebot{"posebot", Eigen::Quaterniond(0.0, 1.0, 0.0, 0.0),  // half turn about x (upside down)
                         Eigen::Vector3d(0.3, -0.1, -0.2)};
const PoseRobot kOdombot{"odombot", Eigen::Quaterniond(0.0, 0.0, 0.0, 1.0),  // half turn about z
                         Eigen::Vector3d(-0.25, 0.05, 0.4)};

class TimeJumpFixture : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { setupImpl(); }
  void SetUp() override { ASSERT_EQ(setup_error_, "") << "the fixture failed"; }

#define REQUIRE(cond, msg)         \
  do {                             \
    if (!(cond)) {                 \
      std::ostringstream os_;      \
      os_ << #cond << ": " << msg; \
      setup_error_ = os_.str();    \
      return;                      \
    }                              \
  } while (0)

  /// Publishes one cloud and waits until the node has integrated it (or
  /// dropped it: then `setup_error_`). `frame` must resolve at `stamp` first.
  static void feedCloud(ros::Publisher& pub, const sensor_msgs::PointCloud2& cloud) {
    const std::string& frame = cloud.header.frame_id;
    const ros::Time stamp = cloud.header.stamp;
    REQUIRE(waitSim([&] { return nodeResolves(frame, stamp); }, 30.0),
            "the node cannot place " << frame << " at " << stamp);
    pub.publish(cloud);
    ++clouds_;
    REQUIRE(waitSim(
                [] {
                  const auto st = status();
                  return st.scans_integrated + st.scans_dropped_no_transform + st.scans_dropped_queue_full +
                             st.scans_dropped_bad >=
                         clouds_;
                },
                30.0),
            "cloud " << clouds_ << " not taken by the node");
    const auto st = status();
    REQUIRE(st.scans_integrated == clouds_, "cloud " << clouds_ << " of " << frame << " at " << stamp
                                                     << " dropped (no transform: " << st.scans_dropped_no_transform
                                                     << ")");
  }

  /// Part 1 (and 3): the bag's /tf and clouds of its first feed_s.
  static void feedBag() {
    for (const rosbag::MessageInstance* m : bag_order_) {
      if (m->getTime() > bag_start_ + ros::Duration(g_feed_s)) break;
      clockTo(m->getTime());
      if (auto tf = m->instantiate<tf2_msgs::TFMessage>()) {
        tf_pub_.publish(tf);
      } else if (auto cloud = m->instantiate<sensor_msgs::PointCloud2>()) {
        feedCloud(cloud_pubs_[m->getTopic()], *cloud);
        if (!setup_error_.empty()) return;
      }
    }
    for (const ScanRecord& s : mission_->scans) {
      if (s.t_s > mission_->startTime() + g_feed_s) break;
      coreInsert(s);
    }
  }

  /// Part 2 (and 4): the mission's scans in (feed_s, 2 feed_s], robot1's
  /// through posebot (PoseStamped), robot2's through odombot (Odometry).
  static void feedPoseRobots() {
    const double t0 = mission_->startTime();
    for (const ScanRecord& s : mission_->scans) {
      if (s.t_s <= t0 + g_feed_s) continue;
      if (s.t_s > t0 + 2 * g_feed_s) break;
      const bool odom = s.robot_id == "robot2";
      const PoseRobot& r = odom ? kOdombot : kPosebot;
      const ros::Time stamp = bag_start_ + ros::Duration(s.t_s - t0);
      clockTo(stamp);
      // base pose: map -> base -> lidar is the scan origin, the lidar axes the base's
      const Eigen::Vector3d base = s.origin - r.q * r.lidar_in_base;
      geometry_msgs::Pose pose;
      pose.position.x = base.x();
      pose.position.y = base.y();
      pose.position.z = base.z();
      pose.orientation = tf2::toMsg(r.q);
      if (odom) {
        nav_msgs::Odometry o;
        o.header.stamp = stamp;
        o.header.frame_id = "map";
        o.child_frame_id = r.id + "/base_link";
        o.pose.pose = pose;
        odom_pub_.publish(o);
      } else {
        geometry_msgs::PoseStamped p;
        p.header.stamp = stamp;
        p.header.frame_id = "map";
        p.pose = pose;
        pose_pub_.publish(p);
      }
      // the cloud in the lidar frame: R^T (p - origin), float
      auto pts = loadPcd(s.path);
      REQUIRE(pts, pts.error());
      sensor_msgs::PointCloud2 cloud;
      cloud.header.stamp = stamp;
      cloud.header.frame_id = r.id + "/lidar";
      sensor_msgs::PointCloud2Modifier mod(cloud);
      mod.setPointCloud2FieldsByString(1, "xyz");
      mod.resize(pts->size());
      sensor_msgs::PointCloud2Iterator<float> x(cloud, "x"), y(cloud, "y"), z(cloud, "z");
      const Eigen::Matrix3d Rt = r.q.toRotationMatrix().transpose();
      for (const Eigen::Vector3f& p : pts.value()) {
        const Eigen::Vector3d q = Rt * (p.cast<double>() - s.origin);
        *x = float(q.x());
        *y = float(q.y());
        *z = float(q.z());
        ++x, ++y, ++z;
      }
      feedCloud(odom ? odombot_cloud_pub_ : posebot_cloud_pub_, cloud);
      if (!setup_error_.empty()) return;
      coreInsert(s);
      ++pose_clouds_;
    }
  }

  static void coreInsert(const ScanRecord& s) {
    auto pts = loadPcd(s.path);
    REQUIRE(pts, pts.error());
    REQUIRE(core_map_->insertScan(s.origin, pts.value()), "");
    ++core_scans_;
  }

  /// Node and core map agree: known voxels, features of random links.
  static void expectSameMap(const std::string& when) {
    SCOPED_TRACE(when);
    const auto st = freshStatus();
    EXPECT_EQ(st.map_known_voxels, core_map_->numKnownVoxels());
    EXPECT_EQ(st.scans_integrated, core_scans_);
    const Eigen::AlignedBox3d box = core_map_->knownBounds();
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    auto point = [&] { return Eigen::Vector3d(box.min() + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(box.sizes())); };
    const LinkFeatureExtractor ex{FeatureParams()};
    int compared = 0;
    for (int i = 0; i < 20; ++i) {
      const Eigen::Vector3d tx = point(), rx = point();
      propeml::GetLinkFeatures srv;
      srv.request.tx = pt(tx);
      srv.request.rx = pt(rx);
      ASSERT_TRUE(call("/propeml/get_link_features", srv));
      auto f = ex.compute(*core_map_, tx, rx);
      ASSERT_EQ(srv.response.success, f.ok()) << srv.response.message;
      if (!f) continue;
      expectSameFeatures(srv.response.features, f.value());
      ++compared;
    }
    EXPECT_GE(compared, 15);
  }

  static void setupImpl() {
    ros::NodeHandle nh;
    simClock().publisher = nh.advertise<rosgraph_msgs::Clock>("/clock", 10);
    REQUIRE(waitSim([] { return simClock().publisher.getNumSubscribers() > 0; }, 30.0), "nobody listens to /clock");
    status_sub_ = subscribeStatus(nh);

    rosbag::Bag bag(g_bag, rosbag::bagmode::Read);
    rosbag::View view(bag);
    for (const rosbag::MessageInstance& m : view) bag_messages_.push_back(m);
    REQUIRE(!bag_messages_.empty(), g_bag);
    bag_start_ = view.getBeginTime();
    // bag order, and at equal times: tf before clouds (as they happened)
    for (const auto& m : bag_messages_) {
      if (m.getDataType() == "tf2_msgs/TFMessage" || m.getDataType() == "sensor_msgs/PointCloud2") {
        bag_order_.push_back(&m);
      }
    }
    std::stable_sort(bag_order_.begin(), bag_order_.end(), [](const rosbag::MessageInstance* a, const rosbag::MessageInstance* b) {
      if (a->getTime() != b->getTime()) return a->getTime() < b->getTime();
      return (a->getDataType() == "tf2_msgs/TFMessage") > (b->getDataType() == "tf2_msgs/TFMessage");
    });
    setClock(bag_start_);

    // publishers, each connected to the node before anything is sent
    tf_pub_ = nh.advertise<tf2_msgs::TFMessage>("/tf", 1000);
    tf_static_pub_ = nh.advertise<tf2_msgs::TFMessage>("/tf_static", 10, true);
    pose_pub_ = nh.advertise<geometry_msgs::PoseStamped>("/posebot/pose", 100);
    odom_pub_ = nh.advertise<nav_msgs::Odometry>("/odombot/odom", 100);
    posebot_cloud_pub_ = nh.advertise<sensor_msgs::PointCloud2>("/posebot/points", 10);
    odombot_cloud_pub_ = nh.advertise<sensor_msgs::PointCloud2>("/odombot/points", 10);
    for (const auto& m : bag_messages_) {
      if (m.getDataType() == "sensor_msgs/PointCloud2" && !cloud_pubs_.count(m.getTopic())) {
        cloud_pubs_[m.getTopic()] = nh.advertise<sensor_msgs::PointCloud2>(m.getTopic(), 10);
      }
    }
    std::vector<ros::Publisher*> all = {&tf_pub_, &tf_static_pub_, &pose_pub_, &odom_pub_, &posebot_cloud_pub_,
                                        &odombot_cloud_pub_};
    for (auto& [topic, pub] : cloud_pubs_) all.push_back(&pub);
    for (ros::Publisher* p : all) {
      REQUIRE(waitSim([p] { return p->getNumSubscribers() > 0; }, 30.0), p->getTopic() << " has no subscriber");
    }
    REQUIRE(waitSim([] { return haveStatus(); }, 30.0), "no /propeml/status");

    // the static transforms: the bag's (robot1/2 base_link -> lidar), the pose
    // robots', and map -> fixture_static (a frame of the static buffer only)
    tf2_msgs::TFMessage statics;
    for (const auto& m : bag_messages_) {
      if (m.getTopic() != "/tf_static") continue;
      auto tf = m.instantiate<tf2_msgs::TFMessage>();
      REQUIRE(tf, m.getDataType());
      statics.transforms.insert(statics.transforms.end(), tf->transforms.begin(), tf->transforms.end());
    }
    REQUIRE(statics.transforms.size() == 2u, "the bag's /tf_static holds " << statics.transforms.size() << " transforms");
    for (const PoseRobot* r : {&kPosebot, &kOdombot}) {
      geometry_msgs::TransformStamped t = tf2::eigenToTransform(Eigen::Isometry3d(Eigen::Translation3d(r->lidar_in_base)));
      t.header.stamp = bag_start_;
      t.header.frame_id = r->id + "/base_link";
      t.child_frame_id = r->id + "/lidar";
      statics.transforms.push_back(t);
    }
    geometry_msgs::TransformStamped fixed =
        tf2::eigenToTransform(Eigen::Isometry3d(Eigen::Translation3d(1.0, 2.0, 3.0)));
    fixed.header.stamp = bag_start_;
    fixed.header.frame_id = "map";
    fixed.child_frame_id = "fixture_static";
    statics.transforms.push_back(fixed);
    tf_static_pub_.publish(statics);
    REQUIRE(waitSim([] { return nodeResolves("fixture_static"); }, 30.0), "the node never got /tf_static");

    auto mission = loadMission(g_mission);
    REQUIRE(mission, mission.error());
    mission_ = std::make_unique<Mission>(mission.value());
    core_map_ = std::make_unique<OccupancyMap>(MapParams());

    // 1. the bag through /tf, 2. the pose robots
    feedBag();
    if (!setup_error_.empty()) return;
    after_tf_ = freshStatus();
    voxels_after_tf_ = core_map_->numKnownVoxels();
    feedPoseRobots();
    if (!setup_error_.empty()) return;
    after_pose_ = freshStatus();
    voxels_after_pose_ = core_map_->numKnownVoxels();
    REQUIRE(nodeResolves("robot1/base_link"), "robot1 has no pose before the jump");

    // the jump: ROS time back to the bag start, as rosbag play -l does
    jumped_from_ = simClock().now;
    setClock(bag_start_);
    REQUIRE(waitSim([] { return status().time_jumps >= 1u && status().header.stamp < jumped_from_; }, 30.0),
            "the node did not notice ROS time going back from " << jumped_from_ << " to " << bag_start_);
    // before any new /tf: the buffer holds the static transforms only
    dynamic_resolves_after_jump_ = nodeResolves("robot1/base_link");
    static_resolves_after_jump_ = nodeResolves("fixture_static");

    // 3. the bag again, 4. the pose robots again (times repeat: the node
    // forgot them)
    feedBag();
    if (!setup_error_.empty()) return;
    feedPoseRobots();
    if (!setup_error_.empty()) return;
    after_all_ = freshStatus();
  }

  static void TearDownTestSuite() {
    status_sub_.shutdown();
    core_map_.reset();
    mission_.reset();
  }

  static std::string setup_error_;
  static ros::Subscriber status_sub_;
  static ros::Publisher tf_pub_, tf_static_pub_, pose_pub_, odom_pub_, posebot_cloud_pub_, odombot_cloud_pub_;
  static std::map<std::string, ros::Publisher> cloud_pubs_;
  static std::vector<rosbag::MessageInstance> bag_messages_;
  static std::vector<const rosbag::MessageInstance*> bag_order_;
  static ros::Time bag_start_, jumped_from_;
  static std::unique_ptr<Mission> mission_;
  static std::unique_ptr<OccupancyMap> core_map_;
  static std::uint64_t clouds_, core_scans_, pose_clouds_, voxels_after_tf_, voxels_after_pose_;
  static propeml::NodeStatus after_tf_, after_pose_, after_all_;
  static bool dynamic_resolves_after_jump_, static_resolves_after_jump_;
};

std::string TimeJumpFixture::setup_error_;
ros::Subscriber TimeJumpFixture::status_sub_;
ros::Publisher TimeJumpFixture::tf_pub_, TimeJumpFixture::tf_static_pub_, TimeJumpFixture::pose_pub_,
    TimeJumpFixture::odom_pub_, TimeJumpFixture::posebot_cloud_pub_, TimeJumpFixture::odombot_cloud_pub_;
std::map<std::string, ros::Publisher> TimeJumpFixture::cloud_pubs_;
std::vector<rosbag::MessageInstance> TimeJumpFixture::bag_messages_;
std::vector<const rosbag::MessageInstance*> TimeJumpFixture::bag_order_;
ros::Time TimeJumpFixture::bag_start_, TimeJumpFixture::jumped_from_;
std::unique_ptr<Mission> TimeJumpFixture::mission_;
std::unique_ptr<OccupancyMap> TimeJumpFixture::core_map_;
std::uint64_t TimeJumpFixture::clouds_ = 0, TimeJumpFixture::core_scans_ = 0, TimeJumpFixture::pose_clouds_ = 0,
              TimeJumpFixture::voxels_after_tf_ = 0, TimeJumpFixture::voxels_after_pose_ = 0;
propeml::NodeStatus TimeJumpFixture::after_tf_, TimeJumpFixture::after_pose_, TimeJumpFixture::after_all_;
bool TimeJumpFixture::dynamic_resolves_after_jump_ = true, TimeJumpFixture::static_resolves_after_jump_ = false;

/// Clouds placed by a PoseStamped and an Odometry source (turned base
/// frames, a static base_link -> lidar each) land where the core puts the
/// scans: the map after them equals the core's.
TEST_F(TimeJumpFixture, PoseAndOdometryCloudsLandWhereTheCorePutsThem) {
  EXPECT_EQ(after_tf_.time_jumps, 0u);
  EXPECT_EQ(after_tf_.map_known_voxels, voxels_after_tf_);  // the /tf part, as test_node_interface.cpp checks
  EXPECT_GE(pose_clouds_, 4u);  // both robots, both rounds
  EXPECT_GT(after_pose_.map_known_voxels, after_tf_.map_known_voxels);  // the new scans added space
  EXPECT_EQ(after_pose_.map_known_voxels, voxels_after_pose_);
  EXPECT_EQ(after_pose_.scans_dropped_no_transform, 0u);
  EXPECT_EQ(after_pose_.robots_with_pose, 4u);
}

/// ROS time going back is counted once; the tf buffer was cleared (the
/// robots' transforms, not the static ones) and refilled: every cloud after
/// the jump found its transform, through /tf and through the pose topics.
TEST_F(TimeJumpFixture, AfterTheJumpTheNodeClearsTheTfBufferAndGoesOnIntegrating) {
  EXPECT_EQ(after_all_.time_jumps, 1u);
  EXPECT_FALSE(dynamic_resolves_after_jump_) << "robot1/base_link still known after the jump";
  EXPECT_TRUE(static_resolves_after_jump_) << "the static transforms were lost in the jump";
  EXPECT_EQ(after_all_.scans_integrated, clouds_);
  EXPECT_EQ(after_all_.scans_integrated, 2 * after_pose_.scans_integrated);
  EXPECT_EQ(after_all_.scans_dropped_no_transform, 0u);
  EXPECT_EQ(after_all_.scans_dropped_queue_full, 0u);
  EXPECT_EQ(after_all_.scans_dropped_bad, 0u);
  EXPECT_EQ(after_all_.robots_with_pose, 4u);
  // the same scans again: no new space, the map still the core's
  EXPECT_EQ(after_all_.map_known_voxels, voxels_after_pose_);
  expectSameMap("after the jump");
}

TEST_F(TimeJumpFixture, AfterTheJumpTheNodeStillPredicts) {
  const Eigen::AlignedBox3d box = core_map_->knownBounds();
  propeml::PredictRss srv;
  srv.request.tx = pt(box.center());
  srv.request.rx = pt(box.center() + Eigen::Vector3d(4.0, 1.0, 0.0));
  srv.request.tx_power_dbm = 20.0;
  ASSERT_TRUE(call("/propeml/predict_rss", srv));
  EXPECT_TRUE(srv.response.success) << srv.response.message;
  EXPECT_TRUE(std::isfinite(srv.response.rss_dbm));
  EXPECT_LT(srv.response.rss_dbm, 20.0);
  // a query in a robot frame at the latest transform: the refilled buffer
  propeml::PredictRss in_robot = srv;
  in_robot.request.tx = pt(Eigen::Vector3d::Zero(), "robot1/base_link");
  ASSERT_TRUE(call("/propeml/predict_rss", in_robot));
  EXPECT_EQ(in_robot.response.message.find("is in frame"), std::string::npos) << in_robot.response.message;
}

/// A relay announced is in the node's maps at once: its signal_map
/// refresh_period_s is 3600 s here, so only the announcement's trigger
/// refreshes them (the radio graph, published at every refresh, then has
/// the relay).
TEST_F(TimeJumpFixture, ARelayAnnouncedRefreshesTheMapsAtOnceNotAtTheNextPeriod) {
  ros::NodeHandle nh;
  std::mutex m;
  std::vector<propeml::RadioNetwork::ConstPtr> graphs;
  ros::Subscriber sub = nh.subscribe<propeml::RadioNetwork>(
      "/propeml/radio_graph", 10, [&](const propeml::RadioNetwork::ConstPtr& g) {
        std::lock_guard<std::mutex> lock(m);
        graphs.push_back(g);
      });
  ros::Publisher pub = nh.advertise<propeml::RelayAnnouncement>("/relays", 10);
  ASSERT_TRUE(waitSim([&] { return pub.getNumSubscribers() > 0; }, 30.0)) << "the node does not subscribe /relays";
  const Eigen::Vector3d c = core_map_->knownBounds().center();
  auto announce = [&](const std::string& id, std::uint8_t kind, const Eigen::Vector3d& at) {
    propeml::RelayAnnouncement a;
    a.header.frame_id = "map";
    a.header.stamp = simClock().now;
    a.radio_id = id;
    a.kind = kind;
    a.position.x = at.x();
    a.position.y = at.y();
    a.position.z = at.z();
    a.tx_power_dbm = 17.0;
    pub.publish(a);
  };
  auto has = [&](const std::string& id) {
    std::lock_guard<std::mutex> lock(m);
    for (const auto& g : graphs) {
      for (const auto& v : g->vertices) {
        if (v.id == id) return true;
      }
    }
    return false;
  };
  announce("trigger_base", propeml::RelayAnnouncement::BASE, c);
  announce("trigger_relay", propeml::RelayAnnouncement::RELAY, c + Eigen::Vector3d(3.0, 0.0, 0.0));
  ASSERT_TRUE(waitSim([&] { return has("trigger_relay"); }, 60.0)) << "no refresh after the announcement";
}

}  // namespace
}  // namespace propeml

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "propeml_time_jump_test");
  ros::NodeHandle pnh("~");
  pnh.getParam("bag", propeml::g_bag);
  pnh.getParam("mission", propeml::g_mission);
  pnh.getParam("feed_s", propeml::g_feed_s);
  return RUN_ALL_TESTS();
}
