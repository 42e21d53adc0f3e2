// rostest of propeml_node (test/ros/rostest/node_interface.test): feeds the
// node a short bag, then checks its services against the core library on
// the same data, its topics, its answers to bad requests, and save -> load
// of the models. No sleeps: every wait is on a condition (status counters,
// services, messages) with a deadline.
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

#include "propeml/evaluation.h"
#include "propeml/io.h"
#include "propeml/link_features.h"
#include "propeml/mission.h"
#include "propeml/model_store.h"
#include "propeml/occupancy_map.h"
#include "test_util.h"

namespace propeml {
namespace {

std::string g_bag, g_mission;

/// A service call on a persistent connection (no master lookup per call),
/// reconnecting once if the connection dropped.
template <typename Srv>
bool call(const std::string& name, Srv& srv) {
  static std::map<std::string, ros::ServiceClient> clients;
  static std::mutex m;
  std::lock_guard<std::mutex> lock(m);
  ros::ServiceClient& c = clients[name];
  if (!c.isValid()) c = ros::NodeHandle().serviceClient<Srv>(name, true);
  if (c.call(srv)) return true;
  c = ros::NodeHandle().serviceClient<Srv>(name, true);
  return c.call(srv);
}
double g_window_s = 30.0;

/// A query end in `frame` ("" : the map frame).
geometry_msgs::PointStamped pt(const Eigen::Vector3d& v, const std::string& frame = "") {
  geometry_msgs::PointStamped p;
  p.header.frame_id = frame;
  p.point.x = v.x();
  p.point.y = v.y();
  p.point.z = v.z();
  return p;
}

/// Spins until `done()` or the wall-time deadline; false on timeout.
bool waitFor(const std::function<bool()>& done, double timeout_s) {
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
  while (ros::ok() && ros::WallTime::now() < end) {
    // blocks until a message or service reply arrives (at most 10 ms), no sleep
    ros::getGlobalCallbackQueue()->callAvailable(ros::WallDuration(0.01));
    if (done()) return true;
  }
  return done();
}

/// The node, fed once with the bag; shared by the tests of this binary.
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
    // The first tf message can be lost while tf2's listener connects: repeat
    // it until the node has a robot pose from it.
    for (const rosbag::MessageInstance& m : view) {
      if (m.getTopic() == "/tf_static") continue;
      if (auto tf = m.instantiate<tf2_msgs::TFMessage>()) {
        bool ok = false;
        for (int i = 0; i < 100 && !ok; ++i) {
          pubs["/tf"].publish(tf);
          ok = waitFor([] { return status().robots_with_pose > 0; }, 0.3);
        }
        REQUIRE(ok, "the node never got a robot pose from /tf");
        break;
      }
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
      if (m.getTopic() == "/tf_static") continue;  // published above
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
        pub.publish(cloud);
        ++clouds;
        REQUIRE(waitFor(
            [clouds] {
              std::lock_guard<std::mutex> lock(mutex_);
              return status_.scans_integrated + status_.scans_dropped_no_transform + status_.scans_dropped_queue_full +
                         status_.scans_dropped_bad >=
                     clouds;
            },
            30.0), "cloud " << clouds << " not taken by the node");
        REQUIRE(status().scans_dropped_no_transform == 0u,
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
    }
    clouds_published_ = clouds;
    // every report delivered and processed (counted) before the tests look
    std::uint64_t rss_rows = 0;
    for (const rosbag::MessageInstance& m : view) {
      if (m.getDataType() == "propeml/RssMeasurement") ++rss_rows;
    }
    REQUIRE(waitFor(
        [rss_rows] {
          std::lock_guard<std::mutex> lock(mutex_);
          return status_.rss_received >= rss_rows;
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

  static propeml::NodeStatus status() {
    std::lock_guard<std::mutex> lock(mutex_);
    return status_;
  }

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

  static std::string setup_error_;
  static std::mutex mutex_;
  static propeml::NodeStatus status_;
  static bool have_status_;
  static ros::Subscriber status_sub_;
  static std::uint64_t clouds_published_;
  static std::size_t core_scans_;
  static std::unique_ptr<OccupancyMap> core_map_;
  static Eigen::AlignedBox3d bounds_;
};

std::string NodeFixture::setup_error_;
std::mutex NodeFixture::mutex_;
propeml::NodeStatus NodeFixture::status_;
bool NodeFixture::have_status_ = false;
ros::Subscriber NodeFixture::status_sub_;
std::uint64_t NodeFixture::clouds_published_ = 0;
std::size_t NodeFixture::core_scans_ = 0;
std::unique_ptr<OccupancyMap> NodeFixture::core_map_;
Eigen::AlignedBox3d NodeFixture::bounds_;

/// Voxel counts and classes exactly; continuous values to float precision:
/// the node receives each cloud in the LiDAR frame and places it through tf
/// (float points), the core reads the same points in the map frame, so a
/// point differs by ~1e-6 m, and the surface planes fitted to the points
/// (MapParams::surface_planes: floor heights, sweep distances) by as much.
void expectSameFeatures(const propeml::LinkFeatures& m, const LinkFeatureSet& f) {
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

TEST_F(NodeFixture, EveryCloudIsIntegrated) {
  const auto st = status();
  EXPECT_EQ(clouds_published_, core_scans_);
  EXPECT_EQ(st.scans_integrated, clouds_published_);
  EXPECT_EQ(st.scans_dropped_no_transform, 0u);
  EXPECT_EQ(st.scans_dropped_queue_full, 0u);
  EXPECT_EQ(st.scans_dropped_bad, 0u);
  EXPECT_EQ(st.map_known_voxels, core_map_->numKnownVoxels());
  EXPECT_GT(st.rss_received, 0u);
  EXPECT_GT(st.samples_measured, 0u);  // reports became samples (positions known from tf)
  EXPECT_EQ(st.rss_dropped_unknown_radio, 0u);
}

TEST_F(NodeFixture, LinkFeaturesEqualTheCoreOnTheSameScans) {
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

/// Models fitted here, loaded into the node, must predict as the core does;
/// saved by the node and read back, they must predict the same again.
TEST_F(NodeFixture, PredictionsEqualTheCoreAndSaveLoadRoundTrips) {
  // Lower bounds on the links compared (seeded links on a fixed map: the
  // same every run; all of them have features today). A link without
  // features (e.g. longer than features.max_link_distance_m) must fail on
  // both sides, and only a few may.
  constexpr std::size_t kMinSamples = 360;  // of 400
  constexpr int kMinChecked = 18;            // of 20, per check()
  constexpr int kMinNamed = 8;               // of 10
  // Fit models on synthetic samples of this map.
  const LinkFeatureExtractor ex{FeatureParams()};
  std::vector<Sample> samples;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 3.0);
  for (const auto& [tx, rx] : links(400, 11)) {
    auto f = ex.compute(*core_map_, tx, rx);
    if (!f) continue;
    Sample s;
    s.features = f.value();
    s.path_loss_db = 40.0 + 25.0 * f->log10_distance + 0.8 * f->not_free_length_m + noise(rng);
    samples.push_back(s);
  }
  ASSERT_GE(samples.size(), kMinSamples);
  MlpParams mp;
  mp.max_epochs = 30;
  auto created = ModelSet::create(mp);
  ASSERT_TRUE(created);
  ModelSet& fitted = created.value();
  ASSERT_TRUE(fitted.fit(samples));
  const ModelSet* models = &fitted;
  const auto tmp = test::tempDir();
  const std::string& dir = tmp.path();
  ASSERT_EQ(models->save(dir).error(), "");

  propeml::LoadModels load;
  load.request.directory = dir;
  ASSERT_TRUE(call("/propeml/load_models", load));
  ASSERT_TRUE(load.response.success) << load.response.message;

  int compared = 0;  // links of the last check() that the core has features for
  auto check = [&](const ModelSet& expected) {
    compared = 0;
    for (const auto& [tx, rx] : links(20, 5)) {
      propeml::PredictRss srv;
      srv.request.tx = pt(tx);
      srv.request.rx = pt(rx);
      srv.request.tx_power_dbm = 20.0;
      ASSERT_TRUE(call("/propeml/predict_rss", srv));
      auto f = ex.compute(*core_map_, tx, rx);
      ASSERT_EQ(srv.response.success, f.ok()) << srv.response.message;
      if (!f) continue;
      EXPECT_EQ(srv.response.model, "nn_all");  // the configured default
      const double pl = expected.find("nn_all")->predict(f.value());
      EXPECT_NEAR(srv.response.path_loss_db, pl, 1e-6);
      EXPECT_NEAR(srv.response.rss_dbm, 20.0 - pl, 1e-6);
      // the predictive distribution of the core's model (no sample reached the node since the load)
      const Prediction d = expected.find("nn_all")->predictDistribution(f.value());
      EXPECT_NEAR(srv.response.rss_std_db, d.std_db, 1e-6);
      EXPECT_GT(srv.response.rss_std_db, 0.0);
      const auto iv = d.rssInterval(20.0, 0.8);
      EXPECT_NEAR(srv.response.rss_lower_80_dbm, iv[0], 1e-6);
      EXPECT_NEAR(srv.response.rss_upper_80_dbm, iv[1], 1e-6);
      EXPECT_LT(srv.response.rss_lower_80_dbm, srv.response.rss_dbm);
      EXPECT_GT(srv.response.rss_upper_80_dbm, srv.response.rss_dbm);
      EXPECT_DOUBLE_EQ(srv.response.link_threshold_dbm, -85.0);  // 0 in the request: the configured threshold
      EXPECT_NEAR(srv.response.p_link, d.linkProbability(20.0, -85.0), 1e-9);
      ASSERT_EQ(srv.response.predictions.size(), modelNames().size());
      for (std::size_t i = 0; i < modelNames().size(); ++i) {
        const auto& p = srv.response.predictions[i];
        EXPECT_EQ(p.model, modelNames()[i]);
        EXPECT_TRUE(p.fitted);
        EXPECT_NEAR(p.path_loss_db, expected.find(p.model)->predict(f.value()), 1e-6) << p.model;
        EXPECT_TRUE(std::isfinite(p.rss_dbm));
        EXPECT_NEAR(p.std_db, expected.find(p.model)->predictDistribution(f.value()).std_db, 1e-6) << p.model;
        EXPECT_NEAR(p.p_link, expected.find(p.model)->linkProbability(f.value(), 20.0, -85.0), 1e-9) << p.model;
      }
      expectSameFeatures(srv.response.features, f.value());
      ++compared;
    }
  };
  check(*models);
  EXPECT_GE(compared, kMinChecked);

  // a named model: the node must answer with it whenever the core has the
  // link's features (a node refusing named models fails here)
  {
    int named = 0;
    for (const auto& [tx, rx] : links(10, 99)) {
      propeml::PredictRss srv;
      srv.request.tx = pt(tx);
      srv.request.rx = pt(rx);
      srv.request.tx_power_dbm = 10.0;
      srv.request.model = "visibility";
      srv.request.link_threshold_dbm = -70.0;
      ASSERT_TRUE(call("/propeml/predict_rss", srv));
      auto f = ex.compute(*core_map_, tx, rx);
      ASSERT_EQ(srv.response.success, f.ok()) << srv.response.message;
      if (!f) continue;
      EXPECT_EQ(srv.response.model, "visibility");
      const double pl = models->find("visibility")->predict(f.value());
      EXPECT_NEAR(srv.response.path_loss_db, pl, 1e-6);
      EXPECT_NEAR(srv.response.rss_dbm, 10.0 - pl, 1e-6);
      EXPECT_DOUBLE_EQ(srv.response.link_threshold_dbm, -70.0);
      EXPECT_NEAR(srv.response.p_link, models->find("visibility")->linkProbability(f.value(), 10.0, -70.0), 1e-9);
      ++named;
    }
    EXPECT_GE(named, kMinNamed);
  }

  // save through the service, read back in the core, load again
  const auto tmp2 = test::tempDir();
  const std::string dir2 = tmp2 / "saved";
  propeml::SaveModels save;
  save.request.directory = dir2;
  ASSERT_TRUE(call("/propeml/save_models", save));
  ASSERT_TRUE(save.response.success) << save.response.message;
  auto reread = loadModelSet(dir2, mp);  // the node saves a committed set (model_store.h)
  ASSERT_TRUE(reread) << reread.error();
  check(reread.value());
  EXPECT_GE(compared, kMinChecked);
  propeml::LoadModels load2;
  load2.request.directory = dir2;
  ASSERT_TRUE(call("/propeml/load_models", load2));
  ASSERT_TRUE(load2.response.success) << load2.response.message;
  check(*models);
  EXPECT_GE(compared, kMinChecked);

  // a bad directory changes nothing
  propeml::LoadModels bad;
  bad.request.directory = dir + "/does_not_exist";
  ASSERT_TRUE(call("/propeml/load_models", bad));
  EXPECT_FALSE(bad.response.success);
  EXPECT_NE(bad.response.message.find("does_not_exist"), std::string::npos) << bad.response.message;
  check(*models);
  EXPECT_GE(compared, kMinChecked);
}

TEST_F(NodeFixture, BadRequestsGetAClearErrorAndTheNodeKeepsServing) {
  const Eigen::Vector3d a = bounds_.center();
  const Eigen::Vector3d b = a + Eigen::Vector3d(3.0, 0.0, 0.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    Eigen::Vector3d tx, rx;
    double power;
    std::string model, expect;
  };
  const std::vector<Case> cases = {
      {Eigen::Vector3d(nan, 0, 0), b, 20.0, "", "not finite"},
      {a, Eigen::Vector3d(0, std::numeric_limits<double>::infinity(), 0), 20.0, "", "not finite"},
      {a, a, 20.0, "", "less than features.min_link_distance_m"},
      {a, a + Eigen::Vector3d(1e5, 0, 0), 20.0, "", "outside the mapped space"},
      {a, b, 20.0, "nn_magic", "unknown model 'nn_magic'"},
      {a, b, nan, "", "tx_power_dbm"},
  };
  for (const Case& c : cases) {
    propeml::PredictRss srv;
    srv.request.tx = pt(c.tx);
    srv.request.rx = pt(c.rx);
    srv.request.tx_power_dbm = c.power;
    srv.request.model = c.model;
    ASSERT_TRUE(call("/propeml/predict_rss", srv)) << c.expect;
    EXPECT_FALSE(srv.response.success) << c.expect;
    EXPECT_NE(srv.response.message.find(c.expect), std::string::npos)
        << "expected '" << c.expect << "' in: " << srv.response.message;
    EXPECT_TRUE(srv.response.predictions.empty());
  }
  propeml::GetLinkFeatures gf;
  gf.request.tx = pt(a);
  gf.request.rx = pt(a);
  ASSERT_TRUE(call("/propeml/get_link_features", gf));
  EXPECT_FALSE(gf.response.success);
  EXPECT_FALSE(gf.response.message.empty());
  // still serving
  for (const double threshold : {nan, -500.0}) {
    propeml::PredictRss srv;
    srv.request.tx = pt(a);
    srv.request.rx = pt(b);
    srv.request.tx_power_dbm = 20.0;
    srv.request.link_threshold_dbm = threshold;
    ASSERT_TRUE(call("/propeml/predict_rss", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("link_threshold_dbm"), std::string::npos) << srv.response.message;
  }
  propeml::PredictRss ok;
  ok.request.tx = pt(a);
  ok.request.rx = pt(b);
  ok.request.tx_power_dbm = 20.0;
  ASSERT_TRUE(call("/propeml/predict_rss", ok));
  EXPECT_TRUE(ok.response.success) << ok.response.message;
  EXPECT_TRUE(std::isfinite(ok.response.rss_dbm));
}

/// A query in another frame (known to the node from /tf_static only) gets the
/// answer of the same points in the map frame; a frame tf2 does not know is
/// refused with a message naming it.
TEST_F(NodeFixture, QueriesInAnotherFrameEqualTheMapFrameAndUnknownFramesAreRefused) {
  const Eigen::Isometry3d T =  // map -> query_frame
      Eigen::Translation3d(12.5, -3.0, 0.75) * Eigen::AngleAxisd(0.6, Eigen::Vector3d(0.1, 0.2, 1.0).normalized());
  geometry_msgs::TransformStamped ts = tf2::eigenToTransform(T);
  ts.header.stamp = ros::Time::now();
  ts.header.frame_id = "map";
  ts.child_frame_id = "query_frame";
  tf2_ros::StaticTransformBroadcaster broadcaster;
  broadcaster.sendTransform(ts);
  auto inQueryFrame = [&T](const Eigen::Vector3d& m) { return pt(T.inverse() * m, "query_frame"); };
  const Eigen::Vector3d a = bounds_.center(), b = a + Eigen::Vector3d(3.0, 1.0, 0.0);
  // the node has the frame once a query in it succeeds
  ASSERT_TRUE(waitFor(
      [&] {
        propeml::PredictRss srv;
        srv.request.tx = inQueryFrame(a);
        srv.request.rx = pt(b);
        srv.request.tx_power_dbm = 20.0;
        return call("/propeml/predict_rss", srv) && srv.response.success;
      },
      30.0))
      << "the node never learned query_frame from /tf_static";
  int compared = 0;
  for (const auto& [tx, rx] : links(20, 13)) {
    propeml::PredictRss in_map, in_other;
    in_map.request.tx = pt(tx);
    in_map.request.rx = pt(rx);
    in_other.request.tx = inQueryFrame(tx);
    in_other.request.rx = inQueryFrame(rx);
    in_map.request.tx_power_dbm = in_other.request.tx_power_dbm = 15.0;
    ASSERT_TRUE(call("/propeml/predict_rss", in_map));
    ASSERT_TRUE(call("/propeml/predict_rss", in_other));
    ASSERT_EQ(in_map.response.success, in_other.response.success) << in_other.response.message;
    if (!in_map.response.success) continue;
    EXPECT_NEAR(in_other.response.rss_dbm, in_map.response.rss_dbm, 1e-6);
    EXPECT_NEAR(in_other.response.features.distance_m, in_map.response.features.distance_m, 1e-9);
    EXPECT_EQ(in_other.response.features.n_free, in_map.response.features.n_free);
    EXPECT_EQ(in_other.response.features.n_occupied, in_map.response.features.n_occupied);
    propeml::GetLinkFeatures gf;
    gf.request.tx = pt(tx, "map");  // the map frame named explicitly
    gf.request.rx = inQueryFrame(rx);
    ASSERT_TRUE(call("/propeml/get_link_features", gf));
    ASSERT_TRUE(gf.response.success) << gf.response.message;
    EXPECT_NEAR(gf.response.features.distance_m, in_map.response.features.distance_m, 1e-9);
    ++compared;
  }
  EXPECT_GE(compared, 18);
  // an unknown frame: refused, naming it
  propeml::PredictRss bad;
  bad.request.tx = pt(a);
  bad.request.rx = pt(b, "no_such_frame");
  bad.request.tx_power_dbm = 20.0;
  ASSERT_TRUE(call("/propeml/predict_rss", bad));
  EXPECT_FALSE(bad.response.success);
  EXPECT_NE(bad.response.message.find("rx is in frame 'no_such_frame'"), std::string::npos) << bad.response.message;
  EXPECT_TRUE(bad.response.predictions.empty());
  propeml::GetLinkFeatures badf;
  badf.request.tx = pt(a, "no_such_frame");
  badf.request.rx = pt(b);
  ASSERT_TRUE(call("/propeml/get_link_features", badf));
  EXPECT_FALSE(badf.response.success);
  EXPECT_NE(badf.response.message.find("tx is in frame 'no_such_frame'"), std::string::npos) << badf.response.message;
}

/// Health on /diagnostics (diagnostic_updater): the three statuses of the
/// node with their values.
TEST_F(NodeFixture, HealthIsPublishedOnDiagnostics) {
  ros::NodeHandle nh;
  std::map<std::string, diagnostic_msgs::DiagnosticStatus> latest;  // by name
  auto sub = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 10,
      boost::function<void(const diagnostic_msgs::DiagnosticArray::ConstPtr&)>(
          [&latest](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
            for (const auto& st : m->status) {
              if (st.hardware_id == "propeml") latest[st.name] = st;
            }
          }));
  auto find = [&latest](const std::string& suffix) -> const diagnostic_msgs::DiagnosticStatus* {
    for (const auto& [name, st] : latest) {
      if (name.size() >= suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0) {
        return &st;
      }
    }
    return nullptr;
  };
  ASSERT_TRUE(waitFor([&] { return find(": integration") && find(": learning") && find(": signal map"); }, 30.0))
      << "no propeml statuses on /diagnostics (" << latest.size() << " seen)";
  auto value = [](const diagnostic_msgs::DiagnosticStatus& st, const std::string& key) {
    for (const auto& kv : st.values) {
      if (kv.key == key) return kv.value;
    }
    return std::string("(missing)");
  };
  const auto& integration = *find(": integration");
  EXPECT_EQ(value(integration, "scans integrated"), std::to_string(clouds_published_));
  EXPECT_EQ(value(integration, "dropped: no transform"), "0");
  EXPECT_LE(integration.level, diagnostic_msgs::DiagnosticStatus::ERROR);
  // samples wait for an update (update_period_s 3600) but none is overdue; the map refreshes every second
  const auto& learning = *find(": learning");
  EXPECT_EQ(learning.level, diagnostic_msgs::DiagnosticStatus::OK) << learning.message;
  EXPECT_EQ(value(learning, "default model"), "nn_all");
  const auto& signal = *find(": signal map");
  EXPECT_EQ(signal.level, diagnostic_msgs::DiagnosticStatus::OK) << signal.message;
  EXPECT_NE(signal.message.find("refreshed"), std::string::npos) << signal.message;
}

TEST_F(NodeFixture, SignalMapAndEnvironmentPublishSaneValues) {
  ros::NodeHandle nh;
  sensor_msgs::PointCloud2::ConstPtr cloud;
  auto sub = nh.subscribe<sensor_msgs::PointCloud2>(
      "/propeml/signal_map", 1,
      boost::function<void(const sensor_msgs::PointCloud2::ConstPtr&)>(
          [&cloud](const sensor_msgs::PointCloud2::ConstPtr& m) {
            if (m->width > 0) cloud = m;
          }));
  propeml::EnvironmentEstimate::ConstPtr env;
  auto esub = nh.subscribe<propeml::EnvironmentEstimate>(
      "/propeml/environment", 1,
      boost::function<void(const propeml::EnvironmentEstimate::ConstPtr&)>(
          [&env](const propeml::EnvironmentEstimate::ConstPtr& m) { env = m; }));
  ASSERT_TRUE(waitFor([&] { return cloud && env; }, 60.0)) << "no signal map / environment";
  EXPECT_EQ(cloud->header.frame_id, "map");
  sensor_msgs::PointCloud2ConstIterator<float> x(*cloud, "x"), rss(*cloud, "rss_dbm");
  std::size_t n = 0;
  for (; x != x.end(); ++x, ++rss, ++n) {
    ASSERT_TRUE(std::isfinite(*rss));
    EXPECT_GT(*rss, -200.0f);
    EXPECT_LT(*rss, 50.0f);
    EXPECT_GE(x[0], bounds_.min().x() - 1.0);
    EXPECT_LE(x[0], bounds_.max().x() + 1.0);
  }
  EXPECT_GT(n, 20u);
  EXPECT_EQ(env->default_model, "nn_all");
  EXPECT_TRUE(std::isfinite(env->eta));
  EXPECT_EQ(env->parameter_names.size(), env->parameter_values.size());
  EXPECT_FALSE(env->parameter_names.empty());

  // and the PNG / CSV of it
  const auto tmp = test::tempDir();
  const std::string& dir = tmp.path();
  propeml::SaveSignalMap srv;
  srv.request.png_path = dir + "/map.png";
  srv.request.csv_path = dir + "/map.csv";
  ASSERT_TRUE(call("/propeml/save_signal_map", srv));
  ASSERT_TRUE(srv.response.success) << srv.response.message;
  struct stat st {};
  ASSERT_EQ(::stat(srv.request.png_path.c_str(), &st), 0);
  EXPECT_GT(st.st_size, 1000);
  auto csv = CsvTable::read(srv.request.csv_path);
  ASSERT_TRUE(csv) << csv.error();
  EXPECT_GT(csv->rows(), 20u);
  propeml::SaveSignalMap bad;
  bad.request.png_path = "/nonexistent_dir/x.png";
  ASSERT_TRUE(call("/propeml/save_signal_map", bad));
  EXPECT_FALSE(bad.response.success);
  EXPECT_FALSE(bad.response.message.empty());
}

}  // namespace
}  // namespace propeml

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "propeml_node_interface_test");
  ros::NodeHandle pnh("~");
  pnh.getParam("bag", propeml::g_bag);
  pnh.getParam("mission", propeml::g_mission);
  pnh.getParam("window_s", propeml::g_window_s);
  return RUN_ALL_TESTS();
}
