// rostest of propeml_node (test/ros/rostest/bad_messages.test): the bag of
// test_node_interface.cpp, and after each of its clouds typed-but-wrong
// messages on every input (clouds whose sizes lie, NaN/Inf poses and
// transforms, quaternions off unit, stamps zero, in the future and far in
// the past, RSS reports of unknown radios and absurd values, relay
// announcements that are bad or move a relay every time). The node must stay
// up, count each bad message by its cause in ~status, and answer on the good
// data as the core does on the bag's scans (a clean run).
#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/Odometry.h>

#include <boost/make_shared.hpp>
#include <cstring>
#include <iostream>

#include "node_fixture.h"
#include "propeml/ros/conversions.h"

namespace propeml {
namespace {

using test::kNaN;
using test::kInf;
using test::kNaNf;
using test::kInff;

/// The bad messages sent, by the status counter each must raise.
struct Sent {
  std::uint64_t clouds_bad = 0;        // scans_dropped_bad
  std::uint64_t clouds_bad_stamp = 0;  // scans_dropped_bad_stamp
  std::uint64_t clouds_no_tf = 0;      // scans_dropped_no_transform
  std::uint64_t clouds_empty = 0;      // integrated, nothing in them for the map
  std::uint64_t clouds_nan_points = 0; // bag clouds sent with NaN/Inf points added
  std::uint64_t nan_points = 0;        // ... how many
  std::uint64_t poses_good = 0, poses_refused = 0, poses_out_of_order = 0;
  std::uint64_t transforms_refused = 0;
  std::uint64_t rss_unknown_radio = 0, rss_degenerate = 0, rss_bad_stamp = 0, rss_far_past = 0;
  std::uint64_t relays_refused = 0, relays_moves = 0;
  std::uint64_t total = 0;
};
Sent g_sent;

std::string g_cloud_robot;  // the first robot of the bag: its base_link gets the bad transforms
std::map<std::string, ros::Publisher> g_pubs;

ros::Time stampAhead() { return ros::Time::now() + ros::Duration(1e5); }

/// Bag clouds with NaN/Inf points inserted (every 4th cloud, one point in
/// 10): the same finite points in the same order.
sensor_msgs::PointCloud2::ConstPtr withNanPoints(const sensor_msgs::PointCloud2::ConstPtr& c) {
  static int n = 0;
  if (n++ % 4 != 0 || c->height != 1) return c;
  auto out = boost::make_shared<sensor_msgs::PointCloud2>(*c);
  out->data.clear();
  const std::size_t step = c->point_step;
  std::uint32_t added = 0;
  for (std::size_t i = 0; i < c->width; ++i) {
    if (i % 10 == 0) {
      std::vector<std::uint8_t> bad(c->data.begin() + i * step, c->data.begin() + (i + 1) * step);
      const float v[3] = {i % 20 == 0 ? kNaNf : kInff, 1.0f, i % 30 == 0 ? -kInff : kNaNf};
      for (const auto& f : c->fields) {
        if (f.name.size() == 1 && f.name[0] >= 'x' && f.name[0] <= 'z') std::memcpy(&bad[f.offset], &v[f.name[0] - 'x'], 4);
      }
      out->data.insert(out->data.end(), bad.begin(), bad.end());
      ++added;
    }
    out->data.insert(out->data.end(), c->data.begin() + i * step, c->data.begin() + (i + 1) * step);
  }
  out->width = c->width + added;
  out->row_step = out->width * c->point_step;
  out->is_dense = false;
  ++g_sent.clouds_nan_points;
  g_sent.nan_points += added;
  return out;
}

/// A bad cloud made from a good one of `topic` (same frame and stamp: a transform exists).
void sendBadCloud(const std::string& topic, const sensor_msgs::PointCloud2& good, int k) {
  sensor_msgs::PointCloud2 c = good;
  auto field = [&c](const char* name) -> sensor_msgs::PointField* {
    for (auto& f : c.fields) {
      if (f.name == name) return &f;
    }
    return nullptr;
  };
  std::uint64_t* counter = &g_sent.clouds_bad;
  switch (k % 15) {
    case 0: c.data.resize(c.data.size() / 2); break;               // width * height more than the data
    case 1: c.point_step = 0; break;
    case 2: c.row_step = c.width * c.point_step - 1; break;       // rows overlap
    case 3: field("x")->offset = c.point_step; break;             // a field beyond point_step
    case 4: c.fields.erase(c.fields.begin() + (field("z") - c.fields.data())); break;  // no z
    case 5: field("x")->datatype = sensor_msgs::PointField::INT32; break;
    case 6: c.is_bigendian = true; break;
    case 7: c.width = 1; c.height = 4000000000u; c.row_step = c.point_step; break;
    case 8: c.width = c.height = std::numeric_limits<std::uint32_t>::max(); break;
    case 9: c.header.stamp = ros::Time(); counter = &g_sent.clouds_bad_stamp; break;
    case 10: c.header.stamp = stampAhead(); counter = &g_sent.clouds_bad_stamp; break;
    case 11: {  // every point NaN or Inf: integrated, nothing for the map
      for (std::size_t i = 0; i + 4 <= c.data.size(); i += 4) {
        const float v = (i / 4) % 2 ? kNaNf : -kInff;
        std::memcpy(&c.data[i], &v, 4);
      }
      c.is_dense = false;
      counter = &g_sent.clouds_empty;
      break;
    }
    case 12: c.width = 0; counter = &g_sent.clouds_empty; break;  // no point, data all the same
    case 13: c.header.stamp = ros::Time(1.0); counter = &g_sent.clouds_no_tf; break;  // far in the past
    case 14: c.header.frame_id = "no_such_lidar"; counter = &g_sent.clouds_no_tf; break;
  }
  // one at a time: the node's cloud subscription queues 5
  static std::uint64_t received = 0;
  if (k == 0) received = NodeFixture::status().scans_received;  // every cloud before it taken
  g_pubs[topic].publish(c);
  ++received;
  if (!waitFor([] { return NodeFixture::status().scans_received >= received; }, 30.0)) {
    ADD_FAILURE() << "bad cloud " << k << " not received";
  }
  ++*counter;
  ++g_interleave.clouds;
  if (counter == &g_sent.clouds_no_tf) ++g_interleave.clouds_no_transform;
}

/// Poses of the pose and odometry robots: one good in eleven, then each bad kind.
void sendPoses(int k, const ros::Time& good_t) {
  static double last_good = 0.0;
  std_msgs::Header h;
  h.frame_id = k % 2 ? "map" : "";
  h.stamp = good_t;
  geometry_msgs::Pose p;
  p.position.x = 5.0 + 0.01 * k;
  p.position.y = 2.0;
  p.position.z = 1.0;
  p.orientation.w = 1.0;
  std::uint64_t* counter = &g_sent.poses_refused;
  switch (k % 11) {
    case 0:
    case 10:
      if (good_t.toSec() > last_good) {
        counter = &g_sent.poses_good;
        last_good = good_t.toSec();
      } else {
        counter = &g_sent.poses_out_of_order;
      }
      break;
    case 1: p.position.x = kNaN; break;
    case 2: p.position.y = kInf; break;
    case 3: p.orientation.z = kNaN; break;
    case 4: p.orientation.w = 0.0; break;  // zero quaternion
    case 5: p.orientation.w = 2.0; break;  // norm 2
    case 6: h.frame_id = "odom"; break;
    case 7: h.stamp = ros::Time(); break;
    case 8: h.stamp = stampAhead(); break;
    case 9: h.stamp = ros::Time(1.0); counter = &g_sent.poses_out_of_order; break;  // far in the past
  }
  geometry_msgs::PoseStamped ps;
  ps.header = h;
  ps.pose = p;
  g_pubs["/posebot/pose"].publish(ps);
  nav_msgs::Odometry od;
  od.header = h;
  od.child_frame_id = "odombot/base_link";
  od.pose.pose = p;
  g_pubs["/odombot/odom"].publish(od);
  *counter += 2;
}

/// Transforms of the first robot's base_link that the node must keep out of tf.
void sendBadTransforms(int k, const ros::Time& good_t) {
  geometry_msgs::TransformStamped t;
  t.header.frame_id = "map";
  t.header.stamp = good_t;
  t.child_frame_id = g_cloud_robot + "/base_link";
  t.transform.translation.x = 1.0;
  t.transform.rotation.w = 1.0;
  tf2_msgs::TFMessage m;
  switch (k % 9) {
    case 0: t.transform.translation.x = kNaN; break;
    case 1: t.transform.translation.y = kInf; break;  // tf2 alone would take it
    case 2: t.transform.rotation.x = kNaN; break;
    case 3: t.transform.rotation.w = 0.0; break;
    case 4: t.transform.rotation.w = 2.0; break;
    case 5: t.header.stamp = stampAhead(); break;    // tf2 alone would drop the frame's data for it
    case 6: t.header.stamp = ros::Time(1.0); break;  // older than tf2's cache: tf2 refuses it
    case 7: t.header.frame_id = t.child_frame_id; break;  // a self transform: tf2 refuses it
    case 8: {  // two in one message: an empty child frame and an infinite one
      geometry_msgs::TransformStamped u = t;
      u.child_frame_id = "";
      m.transforms.push_back(u);
      t.transform.translation.z = -kInf;
      break;
    }
  }
  m.transforms.push_back(t);
  g_pubs["/tf"].publish(m);
  g_sent.transforms_refused += m.transforms.size();
}

void sendBadRss(int k, const ros::Time& good_t) {
  propeml::RssMeasurement r;
  r.header.stamp = good_t;
  r.tx_id = "robot1";
  r.rx_id = "robot2";
  r.rss_dbm = -60.0f;
  r.noise_dbm = kNaNf;
  std::uint64_t* counter = &g_sent.rss_degenerate;
  switch (k % 10) {
    case 0: r.tx_id = "ghost"; counter = &g_sent.rss_unknown_radio; break;
    case 1: r.rx_id = "ghost"; counter = &g_sent.rss_unknown_radio; break;
    case 2: r.tx_id = r.rx_id = ""; counter = &g_sent.rss_unknown_radio; break;
    case 3: r.rss_dbm = kNaNf; break;
    case 4: r.rss_dbm = 1000.0f; break;
    case 5: r.rss_dbm = -1e9f; break;
    case 6: r.rss_dbm = kInff; break;
    case 7: r.rx_id = r.tx_id; break;
    case 8: r.header.stamp = stampAhead(); counter = &g_sent.rss_bad_stamp; break;
    case 9: r.header.stamp = ros::Time(1.0); counter = &g_sent.rss_far_past; break;  // no position then
  }
  g_pubs["/rss"].publish(r);
  ++*counter;
  ++g_interleave.rss;
}

/// "jumpy", a relay announced somewhere else every time, and bad announcements.
void sendRelay(int k, const ros::Time& good_t) {
  static double jumpy_t = 0.0;
  static bool jumpy_known = false;
  propeml::RelayAnnouncement a;
  a.header.stamp = good_t;
  a.radio_id = "jumpy";
  a.kind = propeml::RelayAnnouncement::RELAY;
  a.position.x = 10.0 + (k % 7);
  a.position.y = 5.0 + 0.5 * (k % 3);
  a.position.z = 1.0;
  a.tx_power_dbm = 10.0f;
  bool refused = true;
  switch (k % 11) {
    case 0:
    case 6:
      refused = good_t.toSec() < jumpy_t;
      if (!refused) {
        if (jumpy_known) ++g_sent.relays_moves;
        jumpy_known = true;
        jumpy_t = good_t.toSec();
      }
      break;
    case 1: a.kind = 7; break;
    case 2: a.position.y = kNaN; break;
    case 3: a.position.x = 1e9; break;
    case 4: a.tx_power_dbm = kNaNf; break;
    case 5: a.tx_power_dbm = 1000.0f; break;
    case 7: a.radio_id = ""; break;
    case 8: a.radio_id = "robot1"; break;
    case 9: a.header.stamp = stampAhead(); break;
    case 10:
      a.header.frame_id = "nowhere";
      break;
  }
  if (k % 11 == 3 && jumpy_known) {
    // and once in a while an announcement older than jumpy's last
    propeml::RelayAnnouncement old = a;
    old.position.x = 12.0;
    old.header.stamp = ros::Time(jumpy_t - 5.0);
    g_pubs["/relays"].publish(old);
    ++g_sent.relays_refused;
  }
  g_pubs["/relays"].publish(a);
  if (refused) ++g_sent.relays_refused;
}

std::string advertiseAll() {
  ros::NodeHandle nh;
  rosbag::Bag bag(g_bag, rosbag::bagmode::Read);
  rosbag::View view(bag);
  // the fixture advertises the same topics: these come first and set the options
  for (const rosbag::ConnectionInfo* c : view.getConnections()) {
    if (c->datatype != "sensor_msgs/PointCloud2") continue;
    if (g_cloud_robot.empty()) g_cloud_robot = c->topic.substr(1, c->topic.find('/', 1) - 1);  // /<robot>/points
    g_pubs[c->topic] = nh.advertise<sensor_msgs::PointCloud2>(c->topic, 100);
  }
  if (g_cloud_robot.empty()) return "the bag has no cloud";
  g_pubs["/tf"] = nh.advertise<tf2_msgs::TFMessage>("/tf", 1000);
  g_pubs["/rss"] = nh.advertise<propeml::RssMeasurement>("/rss", 1000);
  g_pubs["/relays"] = nh.advertise<propeml::RelayAnnouncement>("/relays", 100, true);
  g_pubs["/posebot/pose"] = nh.advertise<geometry_msgs::PoseStamped>("/posebot/pose", 100);
  g_pubs["/odombot/odom"] = nh.advertise<nav_msgs::Odometry>("/odombot/odom", 100);
  for (auto& [topic, pub] : g_pubs) {
    if (!waitFor([&pub] { return pub.getNumSubscribers() > 0; }, 30.0)) return topic + " has no subscriber";
  }
  return "";
}

/// After each bag message: bad ones on every input (poses, transforms, RSS
/// reports, relay announcements; after a cloud (once the node took it) every
/// kind of bad cloud on its topic.
void afterMessage(const rosbag::MessageInstance& m) {
  static int k = 0;
  const ros::Time t = m.getTime();
  if (auto cloud = m.instantiate<sensor_msgs::PointCloud2>()) {
    for (int i = 0; i < 15; ++i) sendBadCloud(m.getTopic(), *cloud, i);
  }
  sendPoses(k, t);
  for (int i = 0; i < 2; ++i) {
    sendBadTransforms(2 * k + i, t);
    sendBadRss(2 * k + i, t);
  }
  sendRelay(k, t);
  ++k;
}

/// Moves of the bag's own relays (announced again more than 1 cm away).
std::uint64_t bagRelayMoves() {
  rosbag::Bag bag(g_bag, rosbag::bagmode::Read);
  rosbag::View view(bag);
  std::map<std::string, Eigen::Vector3d> at;
  std::uint64_t moves = 0;
  for (const rosbag::MessageInstance& m : view) {
    auto a = m.instantiate<propeml::RelayAnnouncement>();
    if (!a) continue;
    const Eigen::Vector3d p = toEigen(a->position);
    auto it = at.find(a->radio_id);
    if (it != at.end() && (it->second - p).norm() > 0.01) ++moves;
    at[a->radio_id] = p;
  }
  return moves;
}

TEST_F(NodeFixture, EveryBadMessageIsCountedByItsCause) {
  // the last of them processed: the counters are final
  const Sent& s = g_sent;
  ASSERT_TRUE(waitFor(
      [&s] {
        const auto st = status();
        return st.poses_refused + st.poses_out_of_order >= s.poses_refused + s.poses_out_of_order &&
               st.transforms_refused >= s.transforms_refused &&
               st.relays_refused >= s.relays_refused;
      },
      30.0));
  const auto st = status();
  EXPECT_EQ(st.scans_dropped_bad, s.clouds_bad);
  EXPECT_EQ(st.scans_dropped_bad_stamp, s.clouds_bad_stamp);
  EXPECT_EQ(st.scans_dropped_no_transform, s.clouds_no_tf);
  EXPECT_EQ(st.scans_dropped_queue_full, 0u);
  EXPECT_EQ(st.scans_received, clouds_published_ + s.clouds_bad + s.clouds_bad_stamp + s.clouds_no_tf + s.clouds_empty);
  EXPECT_EQ(st.poses_refused, s.poses_refused);
  EXPECT_EQ(st.poses_out_of_order, s.poses_out_of_order);
  // and the bag's first /tf message if it had to be sent more than once (a repeated stamp)
  EXPECT_GE(st.transforms_refused, s.transforms_refused);
  EXPECT_LE(st.transforms_refused, s.transforms_refused + std::uint64_t(first_tf_publishes_ - 1));
  EXPECT_EQ(st.rss_dropped_unknown_radio, s.rss_unknown_radio);  // 0 in the clean run
  EXPECT_EQ(st.rss_dropped_bad_stamp, s.rss_bad_stamp);
  EXPECT_GE(st.rss_dropped_degenerate, s.rss_degenerate);        // and the clean run's (links without features)
  EXPECT_GE(st.rss_dropped_unknown_position, s.rss_far_past);    // and the clean run's
  EXPECT_EQ(st.relays_refused, s.relays_refused);
  EXPECT_EQ(st.relays_moved, s.relays_moves + bagRelayMoves());
  // every robot has a pose: the tf robots from the bag, the pose and odometry robots their good ones
  XmlRpc::XmlRpcValue robots;
  ASSERT_TRUE(ros::param::get("/propeml/robots", robots));
  EXPECT_EQ(st.robots_with_pose, std::uint32_t(robots.size()));
  std::cout << "bad messages sent: clouds " << s.clouds_bad << " malformed, " << s.clouds_bad_stamp << " bad stamp, "
            << s.clouds_no_tf << " without transform, " << s.clouds_empty << " empty; " << s.clouds_nan_points
            << " bag clouds with " << s.nan_points << " NaN/Inf points added; poses " << s.poses_refused
            << " refused, " << s.poses_out_of_order << " out of order (" << s.poses_good << " good); transforms "
            << s.transforms_refused << "; rss " << s.rss_unknown_radio << " unknown radio, " << s.rss_degenerate
            << " absurd, " << s.rss_bad_stamp << " future, " << s.rss_far_past << " far past; relays "
            << s.relays_refused << " refused, " << s.relays_moves << " moves" << std::endl;
}

TEST_F(NodeFixture, TheMapAndTheLinkFeaturesEqualTheCoreOnTheGoodScans) {
  const auto st = status();
  EXPECT_EQ(clouds_published_, core_scans_);
  EXPECT_EQ(st.scans_integrated, clouds_published_ + g_sent.clouds_empty);
  EXPECT_EQ(st.map_known_voxels, core_map_->numKnownVoxels());
  const LinkFeatureExtractor ex{FeatureParams()};
  int compared = 0;
  for (const auto& [tx, rx] : links(40, 7)) {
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
  EXPECT_GE(compared, 35);
}

/// Models fitted on the core map, loaded into the node: every model predicts
/// as in the core.
TEST_F(NodeFixture, PredictionsEqualTheCore) {
  const LinkFeatureExtractor ex{FeatureParams()};
  std::vector<Sample> samples;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 3.0);
  for (const auto& [tx, rx] : links(300, 11)) {
    auto f = ex.compute(*core_map_, tx, rx);
    if (!f) continue;
    Sample s;
    s.features = f.value();
    s.path_loss_db = 40.0 + 25.0 * f->log10_distance + 0.8 * f->not_free_length_m + noise(rng);
    samples.push_back(s);
  }
  ASSERT_GE(samples.size(), 250u);
  MlpParams mp;
  mp.max_epochs = 20;
  auto created = ModelSet::create(mp);
  ASSERT_TRUE(created);
  ModelSet& models = created.value();
  ASSERT_TRUE(models.fit(samples));
  const auto tmp = test::tempDir();
  ASSERT_EQ(models.save(tmp.path()).error(), "");
  propeml::LoadModels load;
  load.request.directory = tmp.path();
  ASSERT_TRUE(call("/propeml/load_models", load));
  ASSERT_TRUE(load.response.success) << load.response.message;
  int compared = 0;
  for (const auto& [tx, rx] : links(20, 5)) {
    propeml::PredictRss srv;
    srv.request.tx = pt(tx);
    srv.request.rx = pt(rx);
    srv.request.tx_power_dbm = 20.0;
    ASSERT_TRUE(call("/propeml/predict_rss", srv));
    auto f = ex.compute(*core_map_, tx, rx);
    ASSERT_EQ(srv.response.success, f.ok()) << srv.response.message;
    if (!f) continue;
    ASSERT_EQ(srv.response.predictions.size(), modelNames().size());
    for (const auto& p : srv.response.predictions) {
      EXPECT_NEAR(p.path_loss_db, models.find(p.model)->predict(f.value()), 1e-6) << p.model;
      EXPECT_NEAR(p.std_db, models.find(p.model)->predictDistribution(f.value()).std_db, 1e-6) << p.model;
    }
    expectSameFeatures(srv.response.features, f.value());
    ++compared;
  }
  EXPECT_GE(compared, 18);
}

}  // namespace
}  // namespace propeml

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "propeml_bad_messages_test");
  ros::NodeHandle pnh("~");
  pnh.getParam("bag", propeml::g_bag);
  pnh.getParam("mission", propeml::g_mission);
  pnh.getParam("window_s", propeml::g_window_s);
  propeml::g_interleave.before = propeml::advertiseAll;
  propeml::g_interleave.cloud = propeml::withNanPoints;
  propeml::g_interleave.after = propeml::afterMessage;
  return RUN_ALL_TESTS();
}
