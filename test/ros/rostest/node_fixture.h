#pragma once
// The fixture of the node's rostests (test_node_interface.cpp,
// test_bad_messages.cpp): a running propeml_node fed once with a bag (and
// what a test interleaves with it, g_interleave), and the same scans in a
// core map to compare the node's answers with. No sleeps: every wait is on
// a condition (status counters, services, messages) with a deadline.
#include <diagnostic_msgs/DiagnosticArray.h>
#include <gtest/gtest.h>
#include <propeml/EnvironmentEstimate.h>
#include <propeml/GetLinkFeatures.h>
#include <propeml/LoadModels.h>
#include <propeml/NodeStatus.h>
#include <propeml/PredictRss.h>
#include <propeml/RelayAnnouncement.h>
#include <propeml/RssMeasurement.h>
#include <propeml/SaveModels.h>
#include <propeml/SaveSignalMap.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/PointCloud2.h>
#include <sensor_msgs/point_cloud2_iterator.h>
#include <sys/stat.h>
#include <tf2_eigen/tf2_eigen.h>
#include <tf2_msgs/TFMessage.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include <cmath>
#include <functional>
#include <limits>
#include <mutex>
#include <algorithm>
#include <random>
#include <set>
#include <sstream>

#include "propeml/learning/evaluation.h"
#include "propeml/io/io.h"
#include "propeml/features/link_features.h"
#include "propeml/io/mission.h"
#include "propeml/models/model_store.h"
#include "propeml/map/occupancy_map.h"
#include "test_util.h"
#include "rostest_util.h"

namespace propeml {

inline std::string g_bag, g_mission;

/// A service call on a persistent connection (no master lookup per call),
/// reconnecting once if the connection dropped.
template <typename Srv>
inline bool call(const std::string& name, Srv& srv) {
  static std::map<std::string, ros::ServiceClient> clients;
  static std::mutex m;
  std::lock_guard<std::mutex> lock(m);
  ros::ServiceClient& c = clients[name];
  if (!c.isValid()) c = ros::NodeHandle().serviceClient<Srv>(name, true);
  if (c.call(srv)) return true;
  c = ros::NodeHandle().serviceClient<Srv>(name, true);
  return c.call(srv);
}
inline double g_window_s = 30.0;

/// What a test sends the node besides the bag (test_bad_messages.cpp); the
/// bag alone when left empty (test_node_interface.cpp).
struct Interleave {
  /// Once the node serves and publishes its status, before the bag: e.g.
  /// advertises and waits for subscribers; returns "" or what failed.
  std::function<std::string()> before;
  /// A bag cloud as published (e.g. with extra points the map drops).
  std::function<sensor_msgs::PointCloud2::ConstPtr(const sensor_msgs::PointCloud2::ConstPtr&)> cloud;
  /// After each bag message is published (a cloud: once the node took it).
  std::function<void(const rosbag::MessageInstance&)> after;
  /// Sent by `after` (kept up to date by it): clouds the node takes
  /// (integrates or drops) besides the bag's, of them the ones dropped for
  /// want of a transform, and RSS reports.
  std::uint64_t clouds = 0, clouds_no_transform = 0, rss = 0;
};
inline Interleave g_interleave;

/// The node, fed once with the bag (and g_interleave); shared by the tests of a binary.
class NodeFixture : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { setupImpl(); }

  void SetUp() override { ASSERT_EQ(setup_error_, "") << "the fixture (bag playback) failed"; }

#define REQUIRE(cond, msg)            \
  do {                                \
    if (!(cond)) {                    \
      std::ostringstream os_;         \
      os_ << #cond << ": " << msg;    \
      setup_error_ = os_.str();       \
      return;                         \
    }                                 \
  } while (0)

  static void setupImpl() {
    ros::NodeHandle nh;
    status_sub_ = nh.subscribe<propeml::NodeStatus>(
        "/propeml/status", 10, boost::function<void(const propeml::NodeStatus::ConstPtr&)>(
                                   [](const propeml::NodeStatus::ConstPtr& m) {
                                     std::lock_guard<std::mutex> lock(mutex_);
                                     status_ = *m;
                                     have_status_ = true;
                                   }));
    REQUIRE(ros::service::waitForService("/propeml/predict_rss", ros::Duration(60.0)), "");
    REQUIRE(waitFor([] { return have_status_; }, 30.0), "no /propeml/status");
    Interleave& extra = g_interleave;
    if (extra.before) {
      const std::string err = extra.before();
      REQUIRE(err.empty(), err);
    }

    // Play the bag: tf, clouds, rss, relays in bag order; after each cloud
    // wait until the node has taken it (integrated or dropped), so the
    // node's integration order is the bag's.
    rosbag::Bag bag(g_bag, rosbag::bagmode::Read);
    rosbag::View view(bag);
    std::map<std::string, ros::Publisher> pubs;
    for (const rosbag::ConnectionInfo* c : view.getConnections()) {
      if (c->datatype == "tf2_msgs/TFMessage") {
        // /tf_static latched, as rosbag play does (the bag's connection is latched)
        pubs[c->topic] = nh.advertise<tf2_msgs::TFMessage>(c->topic, 1000, c->topic == "/tf_static");
      } else if (c->datatype == "sensor_msgs/PointCloud2") {
        pubs[c->topic] = nh.advertise<sensor_msgs::PointCloud2>(c->topic, 100);
      } else if (c->datatype == "propeml/RssMeasurement") {
        pubs[c->topic] = nh.advertise<propeml::RssMeasurement>(c->topic, 1000);
      } else if (c->datatype == "propeml/RelayAnnouncement") {
        pubs[c->topic] = nh.advertise<propeml::RelayAnnouncement>(c->topic, 100, true);
      }
    }
    for (auto& [topic, pub] : pubs) {
      if (topic == "/tf") continue;  // tf2's listener connects on its own time; checked per cloud below
      REQUIRE(waitFor([&pub] { return pub.getNumSubscribers() > 0; }, 30.0), topic << " has no subscriber");
    }
    REQUIRE(waitFor([&pubs] { return pubs["/tf"].getNumSubscribers() > 0; }, 30.0), "");
    // The static transforms (base_link -> lidar, one latched message) first.
    for (const rosbag::MessageInstance& m : view) {
      if (m.getTopic() == "/tf_static") {
        auto tf = m.instantiate<tf2_msgs::TFMessage>();
        REQUIRE(tf, "/tf_static holds " << m.getDataType());
        pubs["/tf_static"].publish(tf);
      }
    }
    // The first tf message can be lost while the node's /tf subscription
    // connects: repeat it until the node has a robot pose from it (and not
    // again below: tf2 refuses a repeated stamp, counted in transforms_refused).
    std::size_t first_tf = 0;  // its index in the bag
    for (const rosbag::MessageInstance& m : view) {
      if (m.getTopic() == "/tf_static") {
        ++first_tf;
        continue;
      }
      if (auto tf = m.instantiate<tf2_msgs::TFMessage>()) {
        bool ok = false;
        for (int i = 0; i < 100 && !ok; ++i) {
          pubs["/tf"].publish(tf);
          ++first_tf_publishes_;
          ok = waitFor([] { return status().robots_with_pose > 0; }, 0.3);
        }
        REQUIRE(ok, "the node never got a robot pose from /tf");
        break;
      }
      ++first_tf;
    }
    std::uint64_t clouds = 0;
    const std::size_t robots = status().radios_known;  // the robots' radios, from the parameters
    std::set<std::string> announced;
    // bag order, and at equal times: tf, relays, clouds, reports (as they happened)
    std::vector<const rosbag::MessageInstance*> order;
    std::vector<rosbag::MessageInstance> all(view.begin(), view.end());
    for (const auto& m : all) order.push_back(&m);
    auto rank = [](const rosbag::MessageInstance* m) {
      const std::string& t = m->getDataType();
      return t == "tf2_msgs/TFMessage" ? 0 : t == "propeml/RelayAnnouncement" ? 1 : t == "sensor_msgs/PointCloud2" ? 2 : 3;
    };
    std::stable_sort(order.begin(), order.end(), [&rank](const rosbag::MessageInstance* a, const rosbag::MessageInstance* b) {
      if (a->getTime() != b->getTime()) return a->getTime() < b->getTime();
      return rank(a) < rank(b);
    });
    std::set<std::string> resolved;  // cloud frames the node has placed in the map frame
    for (const rosbag::MessageInstance* mp : order) {
      const rosbag::MessageInstance& m = *mp;
      if (m.getTopic() == "/tf_static" || mp == &all[first_tf]) continue;  // published above
      ros::Publisher& pub = pubs[m.getTopic()];
      if (auto tf = m.instantiate<tf2_msgs::TFMessage>()) {
        pub.publish(tf);
      } else if (auto cloud = m.instantiate<sensor_msgs::PointCloud2>()) {
        // The first cloud of a frame waits until the node can place a point
        // of that frame (its pose from /tf and the latched base_link -> lidar
        // from /tf_static arrived): a query in a frame tf2 cannot resolve
        // names the frame.
        const std::string& frame = cloud->header.frame_id;
        if (resolved.insert(frame).second) {
          REQUIRE(waitFor(
              [&frame] {
                propeml::GetLinkFeatures srv;
                srv.request.tx = pt(Eigen::Vector3d::Zero(), frame);
                srv.request.rx = pt(Eigen::Vector3d(5.0, 0.0, 0.0));
                return call("/propeml/get_link_features", srv) &&
                       srv.response.message.find("is in frame '" + frame + "'") == std::string::npos;
              },
              30.0), "the node never resolved " << frame << " (/tf + /tf_static)");
        }
        pub.publish(extra.cloud ? extra.cloud(cloud) : cloud);
        ++clouds;
        REQUIRE(waitFor([clouds, &extra] { return taken() >= clouds + extra.clouds; }, 30.0),
                "cloud " << clouds << " not taken by the node");
        REQUIRE(status().scans_dropped_no_transform == extra.clouds_no_transform,
                "cloud " << clouds << " of " << cloud->header.frame_id << " at " << cloud->header.stamp << " dropped");
      } else if (auto rss = m.instantiate<propeml::RssMeasurement>()) {
        pub.publish(rss);
      } else if (auto relay = m.instantiate<propeml::RelayAnnouncement>()) {
        pub.publish(relay);
        announced.insert(relay->radio_id);
        // reports of this radio must not overtake its announcement (another connection)
        const std::size_t expected = robots + announced.size();
        REQUIRE(waitFor([expected] { return status().radios_known >= expected; }, 30.0), relay->radio_id);
      }
      if (extra.after) extra.after(m);
    }
    clouds_published_ = clouds;
    REQUIRE(waitFor([clouds, &extra] { return taken() >= clouds + extra.clouds; }, 30.0),
            "the clouds sent after the bag's last were not taken by the node");
    // every report delivered and processed (counted) before the tests look
    std::uint64_t rss_rows = 0;
    for (const rosbag::MessageInstance& m : view) {
      if (m.getDataType() == "propeml/RssMeasurement") ++rss_rows;
    }
    REQUIRE(waitFor(
        [rss_rows] {
          std::lock_guard<std::mutex> lock(mutex_);
          return status_.rss_received >= rss_rows + g_interleave.rss;
        },
        30.0), "");

    // The same scans into a core map, in the same order.
    auto mission = loadMission(g_mission);
    REQUIRE(mission, mission.error());
    core_map_ = std::make_unique<OccupancyMap>(MapParams());
    const double t0 = mission->startTime();
    for (const ScanRecord& s : mission->scans) {
      if (s.t_s > t0 + g_window_s) break;
      auto pts = loadPcd(s.path);
      REQUIRE(pts, pts.error());
      REQUIRE(core_map_->insertScan(s.origin, pts.value()), "");
      ++core_scans_;
    }
    bounds_ = core_map_->knownBounds();
  }
  static void TearDownTestSuite() {
    status_sub_.shutdown();
    core_map_.reset();
  }

 public:
  /// The node's latest ~status.
  static propeml::NodeStatus status() {
    std::lock_guard<std::mutex> lock(mutex_);
    return status_;
  }

  /// Clouds the node has integrated or dropped (for any cause).
  static std::uint64_t taken() {
    std::lock_guard<std::mutex> lock(mutex_);
    return status_.scans_integrated + status_.scans_dropped_no_transform + status_.scans_dropped_queue_full +
           status_.scans_dropped_bad + status_.scans_dropped_bad_stamp;
  }

 protected:
  /// Random links inside the mapped box.
  static std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> links(int n, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    auto point = [&] {
      const Eigen::Vector3d span = bounds_.max() - bounds_.min();
      return Eigen::Vector3d(bounds_.min() + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(span));
    };
    std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> out;
    for (int i = 0; i < n; ++i) out.emplace_back(point(), point());
    return out;
  }

  static inline std::string setup_error_;
  static inline std::mutex mutex_;
  static inline propeml::NodeStatus status_;
  static inline bool have_status_ = false;
  static inline ros::Subscriber status_sub_;
  static inline std::uint64_t clouds_published_ = 0;
  /// Times the bag's first /tf message was published (usually 1; more: tf2
  /// may have refused the repeats).
  static inline int first_tf_publishes_ = 0;
  static inline std::size_t core_scans_ = 0;
  static inline std::unique_ptr<OccupancyMap> core_map_;
  static inline Eigen::AlignedBox3d bounds_;
};


/// Voxel counts and classes exactly; continuous values to float precision:
/// the node receives each cloud in the LiDAR frame and places it through tf
/// (float points), the core reads the same points in the map frame, so a
/// point differs by ~1e-6 m, and the surface planes fitted to the points
/// (MapParams::surface_planes: floor heights, sweep distances) by as much.
inline void expectSameFeatures(const propeml::LinkFeatures& m, const LinkFeatureSet& f) {
  constexpr double kFloat = 1e-4;  // [m] or [dB]: a few float ulps of a 100 m map, far below any real difference
  EXPECT_DOUBLE_EQ(m.distance_m, f.distance_m);
  EXPECT_EQ(m.n_free, f.n_free);
  EXPECT_EQ(m.n_occupied, f.n_occupied);
  EXPECT_EQ(m.n_maybe, f.n_maybe);
  EXPECT_EQ(m.n_unknown, f.n_unknown);
  EXPECT_NEAR(m.not_free_length_m, f.not_free_length_m, 1e-9);
  EXPECT_EQ(m.strictly_visible, f.strictly_visible);
  EXPECT_EQ(m.strictly_not_visible, f.strictly_not_visible);
  EXPECT_NEAR(m.reflection_loss_db, f.reflection_loss_db, kFloat);
  EXPECT_NEAR(m.diffraction_loss_db, f.diffraction_loss_db, kFloat);
  EXPECT_NEAR(m.max_v, f.max_v, kFloat);
  EXPECT_NEAR(m.tx_height_m, f.tx_height_m, kFloat);
}

}  // namespace propeml
