// rostest of propeml_node (test/ros/rostest/node_interface.test): feeds the
// node a short bag, then checks its services against the core library on
// the same data, its topics, its answers to bad requests, and save -> load
// of the models. No sleeps: every wait is on a condition (status counters,
// services, messages) with a deadline.
#include <diagnostic_msgs/DiagnosticArray.h>
#include <gtest/gtest.h>
#include <propeml/EnvironmentEstimate.h>
#include <propeml/GetConnectivity.h>
#include <propeml/GetLinkFeatures.h>
#include <propeml/GetNearestConnected.h>
#include <propeml/LoadModels.h>
#include <propeml/NodeStatus.h>
#include <propeml/PredictRss.h>
#include <propeml/RadioNetwork.h>
#include <propeml/RelaySuggestion.h>
#include <propeml/RelayAnnouncement.h>
#include <propeml/RssMeasurement.h>
#include <propeml/SaveModels.h>
#include <propeml/SaveSignalMap.h>
#include <propeml/SuggestRelay.h>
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
#include <fstream>
#include <functional>
#include <limits>
#include <mutex>
#include <algorithm>
#include <random>
#include <set>
#include <sstream>

#include "propeml/decisions/connectivity_map.h"
#include "propeml/learning/evaluation.h"
#include "propeml/io/io.h"
#include "propeml/features/link_features.h"
#include "propeml/io/mission.h"
#include "propeml/models/model_store.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/decisions/radio_graph.h"
#include "propeml/decisions/relay_planning.h"
#include "propeml/ros/conversions.h"
#include "test_util.h"
#include "node_fixture.h"

namespace propeml {
namespace {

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

TEST_F(NodeFixture, ARefreshOfTheUnchangedMapTakesItsLinksOver) {
  // every cloud is integrated and the models are not updated (update_period_s
  // 3600): once a refresh has seen the map and the model as they are, the
  // next takes every link's features and prediction over (~status)
  const std::uint64_t r0 = status().signal_map_refreshes;
  ASSERT_TRUE(waitFor([&] { return status().signal_map_refreshes >= r0 + 3; }, 60.0));
  const auto st = status();
  EXPECT_GT(st.signal_map_links, 100u);
  EXPECT_EQ(st.signal_map_links_reused, st.signal_map_links);
  EXPECT_EQ(st.signal_map_predictions_reused, st.signal_map_links);
  // (the parts count only links predicted anew: none)
  EXPECT_EQ(st.signal_map_means_reused, 0u);
  EXPECT_EQ(st.signal_map_novelties_reused, 0u);
  EXPECT_EQ(st.signal_map_novelties_updated, 0u);
  EXPECT_EQ(st.signal_map_blocks_changed, 0u);
  EXPECT_EQ(st.signal_map_sub_blocks_changed, 0u);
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

  // an unwritable target (below a regular file: no directory can be made
  // there, even as root) is an error reply naming it; the node keeps its
  // models and serves as before
  const std::string file = tmp2 / "a_file";
  { std::ofstream(file) << "not a directory\n"; }
  propeml::SaveModels unwritable;
  unwritable.request.directory = file + "/models";
  ASSERT_TRUE(call("/propeml/save_models", unwritable));
  EXPECT_FALSE(unwritable.response.success);
  EXPECT_NE(unwritable.response.message.find(unwritable.request.directory), std::string::npos)
      << unwritable.response.message;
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


// ---------------------------------------------------------------------------
// Connectivity (docs/connectivity.md): ~radio_graph, ~signal_map's
// connectivity fields, ~connectivity, ~nearest_connected, ~suggest_relay and
// ~relay_advice, checked against the core on the same scans with the node's
// own models (saved through ~save_models and read back).

/// The latest latched ~radio_graph and ~signal_map (with connectivity).
struct ConnectivityView {
  propeml::RadioNetwork::ConstPtr graph;
  sensor_msgs::PointCloud2::ConstPtr cloud;
  std::vector<Eigen::Vector3d> cells;
  std::vector<double> p_connected;
  std::vector<int> hops, first_radio;
};

ConnectivityView connectivityView() {
  ConnectivityView v;
  ros::NodeHandle nh;
  auto gsub = nh.subscribe<propeml::RadioNetwork>(
      "/propeml/radio_graph", 1,
      boost::function<void(const propeml::RadioNetwork::ConstPtr&)>(
          [&v](const propeml::RadioNetwork::ConstPtr& m) { v.graph = m; }));
  auto csub = nh.subscribe<sensor_msgs::PointCloud2>(
      "/propeml/signal_map", 1,
      boost::function<void(const sensor_msgs::PointCloud2::ConstPtr&)>(
          [&v](const sensor_msgs::PointCloud2::ConstPtr& m) {
            if (m->width > 0) v.cloud = m;
          }));
  EXPECT_TRUE(waitFor([&] { return v.graph && v.cloud; }, 60.0)) << "no ~radio_graph / ~signal_map";
  if (!v.cloud) return v;
  sensor_msgs::PointCloud2ConstIterator<float> x(*v.cloud, "x"), pc(*v.cloud, "p_connected");
  sensor_msgs::PointCloud2ConstIterator<std::int32_t> h(*v.cloud, "hops"), f(*v.cloud, "first_radio");
  for (; x != x.end(); ++x, ++pc, ++h, ++f) {
    v.cells.emplace_back(x[0], x[1], x[2]);
    v.p_connected.push_back(*pc);
    v.hops.push_back(*h);
    v.first_radio.push_back(*f);
  }
  return v;
}

RadioVertexKind kindOf(std::uint8_t k) {
  return k == propeml::RadioNode::BASE ? RadioVertexKind::kBase
         : k == propeml::RadioNode::RELAY ? RadioVertexKind::kRelay
                                             : RadioVertexKind::kRobot;
}

/// The node's current models, through ~save_models.
Expected<ModelSet> nodeModels(const std::string& dir) {
  propeml::SaveModels save;
  save.request.directory = dir;
  EXPECT_TRUE(call("/propeml/save_models", save));
  EXPECT_TRUE(save.response.success) << save.response.message;
  return loadModelSet(dir, MlpParams());
}

// p_link and p_connected come from the node's online-calibrated link
// probability, which augmentation samples may step between the save and a
// refresh: probabilities are compared to kP, RSS (the model's mean, no
// calibration) to float precision.
constexpr double kP = 0.02;

TEST_F(NodeFixture, RadioGraphAndCellConnectivityEqualTheCore) {
  const ConnectivityView v = connectivityView();
  ASSERT_TRUE(v.graph && v.cloud);
  const auto tmp = test::tempDir();
  const auto models = nodeModels(tmp / "models");
  ASSERT_TRUE(models) << models.error();
  const PathLossModel& model = *models->find("nn_all");
  const LinkFeatureExtractor ex{FeatureParams()};
  const double thr = v.graph->connectivity_threshold_dbm;
  EXPECT_DOUBLE_EQ(thr, -85.0);
  // the vertices: the base and relays announced, then the robots with a pose
  std::vector<RadioVertex> vertices;
  int bases = 0, robots = 0;
  for (const auto& mv : v.graph->vertices) {
    vertices.push_back({mv.id, kindOf(mv.kind), toEigen(mv.position), mv.tx_power_dbm});
    bases += mv.kind == propeml::RadioNode::BASE;
    robots += mv.kind == propeml::RadioNode::ROBOT;
  }
  ASSERT_GE(bases, 1);
  EXPECT_EQ(robots, 2);
  std::map<std::string, std::size_t> index;
  for (std::size_t i = 0; i < vertices.size(); ++i) index[vertices[i].id] = i;
  // unmeasured edges: the core's prediction on the core map
  std::vector<RadioEdge> edges;
  int predicted = 0;
  for (const auto& me : v.graph->edges) {
    ASSERT_TRUE(index.count(me.a) && index.count(me.b)) << me.a << " " << me.b;
    RadioEdge e;
    e.a = index[me.a];
    e.b = index[me.b];
    e.rss_dbm = me.rss_dbm;
    e.std_db = me.rss_std_db;
    e.p_link = me.p_link;
    e.measured = me.measured;
    edges.push_back(e);
    if (me.measured) {
      EXPECT_GT(me.n_measurements, 0u);
      continue;
    }
    auto core = predictEdge(*core_map_, ex, model, vertices[e.a], vertices[e.b], thr);
    ASSERT_TRUE(core) << me.a << "-" << me.b << ": " << core.error();
    EXPECT_NEAR(me.rss_dbm, core->rss_dbm, 1e-3) << me.a << "-" << me.b;
    EXPECT_NEAR(me.rss_std_db, core->std_db, 1e-3) << me.a << "-" << me.b;
    EXPECT_NEAR(me.p_link, core->p_link, kP) << me.a << "-" << me.b;
    ++predicted;
  }
  EXPECT_GE(predicted, 1);
  // each vertex's path: solveRadioGraph on the message's own edges
  auto g = solveRadioGraph(vertices, edges, RadioGraphParams());
  ASSERT_TRUE(g) << g.error();
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    const auto& mv = v.graph->vertices[i];
    const Connectivity& c = g->connectivity[i];
    EXPECT_NEAR(mv.p_connected, c.p_connected, 1e-9) << mv.id;
    EXPECT_EQ(mv.hops, c.hops) << mv.id;
    std::vector<std::string> path;
    for (std::size_t k : c.path) path.push_back(vertices[k].id);
    EXPECT_EQ(mv.path, path) << mv.id;
    if (mv.kind == propeml::RadioNode::BASE) {
      EXPECT_EQ(mv.hops, 0);
      EXPECT_DOUBLE_EQ(mv.p_connected, 1.0);
    }
  }
  // every cell: its best first radio times that radio's path (connectPosition on the core map)
  ASSERT_GT(v.cells.size(), 20u);
  std::size_t compared = 0, connected = 0;
  for (std::size_t i = 0; i < v.cells.size(); i += std::max<std::size_t>(1, v.cells.size() / 150)) {
    auto c = connectPosition(*core_map_, ex, model, g.value(), v.cells[i]);
    ASSERT_TRUE(c) << c.error();
    EXPECT_NEAR(v.p_connected[i], c->p_connected, kP) << "cell " << i;
    if (std::fabs(v.p_connected[i] - c->p_connected) < 1e-3 && c->connected()) {
      // not a near tie of two first radios: the same one
      EXPECT_EQ(v.hops[i], c->hops) << "cell " << i;
    }
    ++compared;
    connected += v.p_connected[i] >= 0.8;
  }
  EXPECT_GE(compared, 20u);
  EXPECT_GT(connected, 0u);  // the base's surroundings
}

TEST_F(NodeFixture, ConnectivityServiceEqualsTheCoreInAnyFrame) {
  const ConnectivityView v = connectivityView();
  ASSERT_TRUE(v.graph && v.cloud);
  const auto tmp = test::tempDir();
  const auto models = nodeModels(tmp / "models");
  ASSERT_TRUE(models) << models.error();
  const PathLossModel& model = *models->find("nn_all");
  const LinkFeatureExtractor ex{FeatureParams()};
  std::vector<RadioVertex> vertices;
  std::vector<RadioEdge> edges;
  std::map<std::string, std::size_t> index;
  for (const auto& mv : v.graph->vertices) {
    index[mv.id] = vertices.size();
    vertices.push_back({mv.id, kindOf(mv.kind), toEigen(mv.position), mv.tx_power_dbm});
  }
  for (const auto& me : v.graph->edges) {
    RadioEdge e;
    e.a = index[me.a];
    e.b = index[me.b];
    e.rss_dbm = me.rss_dbm;
    e.std_db = me.rss_std_db;
    e.p_link = me.p_link;
    edges.push_back(e);
  }
  auto g = solveRadioGraph(vertices, edges, RadioGraphParams());
  ASSERT_TRUE(g) << g.error();
  // a frame only /tf_static knows
  const Eigen::Isometry3d T = Eigen::Translation3d(-4.0, 7.5, 0.25) * Eigen::AngleAxisd(-0.8, Eigen::Vector3d::UnitZ());
  geometry_msgs::TransformStamped ts = tf2::eigenToTransform(T);
  ts.header.stamp = ros::Time::now();
  ts.header.frame_id = "map";
  ts.child_frame_id = "connectivity_frame";
  tf2_ros::StaticTransformBroadcaster broadcaster;
  broadcaster.sendTransform(ts);
  const Eigen::Vector3d first = v.cells.front();
  ASSERT_TRUE(waitFor(
      [&] {
        propeml::GetConnectivity srv;
        srv.request.position = pt(T.inverse() * first, "connectivity_frame");
        return call("/propeml/connectivity", srv) && srv.response.success;
      },
      30.0))
      << "the node never learned connectivity_frame";
  int compared = 0, with_path = 0;
  std::mt19937 rng(21);
  std::vector<Eigen::Vector3d> queries;
  // off the voxel faces (cells and link ends lie on them): the rounding of the
  // frame transform must not move a query into the neighbouring voxel
  const Eigen::Vector3d off(0.13, 0.17, 0.11);
  for (int i = 0; i < 25; ++i) queries.push_back(v.cells[rng() % v.cells.size()] + off);
  for (const auto& [a, b] : links(5, 17)) queries.push_back(a + off);
  for (std::size_t i = 0; i < queries.size(); ++i) {
    const Eigen::Vector3d& q = queries[i];
    propeml::GetConnectivity srv, other;
    srv.request.position = pt(q);
    other.request.position = pt(T.inverse() * q, "connectivity_frame");
    ASSERT_TRUE(call("/propeml/connectivity", srv));
    ASSERT_TRUE(call("/propeml/connectivity", other));
    ASSERT_TRUE(srv.response.success) << srv.response.message;
    ASSERT_TRUE(other.response.success) << other.response.message;
    auto c = connectPosition(*core_map_, ex, model, g.value(), q);
    ASSERT_TRUE(c) << c.error();
    EXPECT_NEAR(srv.response.p_connected, c->p_connected, kP) << q.transpose();
    EXPECT_NEAR(other.response.p_connected, srv.response.p_connected, 1e-6) << q.transpose();
    EXPECT_EQ(other.response.path, srv.response.path);
    if (c->connected() && std::fabs(srv.response.p_connected - c->p_connected) < 1e-3) {
      std::vector<std::string> path;
      for (std::size_t k : c->path) path.push_back(vertices[k].id);
      EXPECT_EQ(srv.response.path, path) << q.transpose();
      EXPECT_EQ(srv.response.hops, c->hops);
      EXPECT_NEAR(srv.response.bottleneck_rss_dbm, c->bottleneck_rss_dbm, 1e-3);
      EXPECT_EQ(srv.response.path.back(), g->vertices[c->path.back()].id);
      ++with_path;
    }
    if (!srv.response.path.empty()) {
      EXPECT_EQ(int(srv.response.path.size()), srv.response.hops);
      EXPECT_EQ(kindOf(v.graph->vertices[index[srv.response.path.back()]].kind), RadioVertexKind::kBase);
    } else {
      EXPECT_EQ(srv.response.hops, -1);
      EXPECT_FALSE(srv.response.message.empty());
    }
    ++compared;
  }
  EXPECT_EQ(compared, 30);
  EXPECT_GT(with_path, 0);
}

TEST_F(NodeFixture, NearestConnectedFollowsTheExploredSpaceAsTheCoreDoes) {
  const ConnectivityView v = connectivityView();
  ASSERT_TRUE(v.graph && v.cloud);
  auto cells = CellGraph::build(v.cells, CellGraphParams());  // the node's defaults: 1 m cells, 0.6 m steps
  ASSERT_TRUE(cells) << cells.error();
  const double p_min = RelayAdviceParams().p_min;
  int found = 0, compared = 0;
  auto check = [&](const propeml::GetNearestConnected& srv, const Eigen::Vector3d& start) {
    auto n = nearestConnected(cells.value(), v.p_connected, start, p_min);
    ASSERT_TRUE(n) << n.error();
    ASSERT_TRUE(srv.response.success) << srv.response.message;
    ASSERT_EQ(srv.response.found, n->found) << srv.response.message;
    ++compared;
    if (!n->found) {
      EXPECT_NE(srv.response.message.find("none known"), std::string::npos) << srv.response.message;
      return;
    }
    ++found;
    EXPECT_NEAR(srv.response.path_length_m, n->path_length_m, 1e-3);
    EXPECT_GE(srv.response.p_connected, p_min);
    EXPECT_NEAR(srv.response.p_connected, n->p_connected, 1e-6);
    ASSERT_EQ(srv.response.path.poses.size(), n->path.size());
    EXPECT_EQ(srv.response.path.header.frame_id, "map");
    EXPECT_NEAR(srv.response.cell.x, n->path.back().x(), 1e-4);
    EXPECT_NEAR(srv.response.cell.y, n->path.back().y(), 1e-4);
    // the path never leaves the explored space: every step joins neighbouring cells
    for (std::size_t k = 1; k < n->path.size(); ++k) {
      const auto& a = srv.response.path.poses[k - 1].pose.position;
      const auto& b = srv.response.path.poses[k].pose.position;
      EXPECT_LE(std::hypot(a.x - b.x, a.y - b.y), 2.0 * std::sqrt(2.0)) << k;
    }
    // at least the straight-line distance
    EXPECT_GE(srv.response.path_length_m + 1e-6, (n->path.back() - n->path.front()).norm());
  };
  std::mt19937 rng(8);
  for (int i = 0; i < 15; ++i) {
    const Eigen::Vector3d s = v.cells[rng() % v.cells.size()];
    propeml::GetNearestConnected srv;
    srv.request.position = pt(s);
    ASSERT_TRUE(call("/propeml/nearest_connected", srv));
    check(srv, s);
  }
  // by robot id: from its tf position (the robot vertex of ~radio_graph)
  for (const auto& mv : v.graph->vertices) {
    if (mv.kind != propeml::RadioNode::ROBOT) continue;
    propeml::GetNearestConnected srv;
    srv.request.robot_id = mv.id;
    ASSERT_TRUE(call("/propeml/nearest_connected", srv));
    if (!cells->snap(toEigen(mv.position))) {
      EXPECT_FALSE(srv.response.success);
      EXPECT_NE(srv.response.message.find("explored free space"), std::string::npos) << srv.response.message;
      continue;
    }
    check(srv, toEigen(mv.position));
  }
  EXPECT_GE(compared, 15);
  EXPECT_GT(found, 0);
}

TEST_F(NodeFixture, SuggestRelayAndRelayAdviceEqualTheCore) {
  const ConnectivityView v = connectivityView();
  ASSERT_TRUE(v.graph && v.cloud);
  const auto tmp = test::tempDir();
  const auto models = nodeModels(tmp / "models");
  ASSERT_TRUE(models) << models.error();
  const PathLossModel& model = *models->find("nn_all");
  const LinkFeatureExtractor ex{FeatureParams()};
  auto cells = CellGraph::build(v.cells, CellGraphParams());
  ASSERT_TRUE(cells) << cells.error();
  ros::NodeHandle nh;
  std::map<std::string, propeml::RelaySuggestion> topic;
  auto sub = nh.subscribe<propeml::RelaySuggestion>(
      "/propeml/relay_advice", 10,
      boost::function<void(const propeml::RelaySuggestion::ConstPtr&)>(
          [&topic](const propeml::RelaySuggestion::ConstPtr& m) { topic[m->robot_id] = *m; }));
  int advised = 0, retreats = 0;
  for (const auto& mv : v.graph->vertices) {
    if (mv.kind != propeml::RadioNode::ROBOT) continue;
    const Eigen::Vector3d robot = toEigen(mv.position);
    propeml::SuggestRelay srv;
    srv.request.robot_id = mv.id;
    ASSERT_TRUE(call("/propeml/suggest_relay", srv));
    if (!cells->snap(robot)) {
      EXPECT_FALSE(srv.response.success);
      EXPECT_NE(srv.response.message.find("explored free space"), std::string::npos) << srv.response.message;
      continue;
    }
    ASSERT_TRUE(srv.response.success) << srv.response.message;
    const auto& a = srv.response.advice;
    EXPECT_EQ(a.robot_id, mv.id);
    EXPECT_EQ(a.header.frame_id, "map");
    EXPECT_FALSE(a.reason.empty());
    // the core's advice on the same cells with the core's links at the robot's power
    const double power = mv.tx_power_dbm;
    LinkProbabilityFn p_link = [&](const Eigen::Vector3d& x, const Eigen::Vector3d& y) {
      auto f = ex.compute(*core_map_, x, y);
      return f ? model.linkProbability(f.value(), power, -85.0) : 0.0;
    };
    RelayContext context;  // the node's: no drop next to a base or relay of its graph
    for (const auto& sv : v.graph->vertices) {
      if (sv.kind != propeml::RadioNode::ROBOT) context.statics.push_back(toEigen(sv.position));
    }
    auto core = adviseRelay(cells.value(), v.p_connected, robot, {}, p_link, RelayAdviceParams(), context);
    ASSERT_TRUE(core) << core.error();
    EXPECT_EQ(a.action_name, toString(core->action)) << a.reason << " / core: " << core->reason;
    EXPECT_EQ(a.cells_target, core->cells_target);
    if (a.action_name == toString(core->action) && core->action != RelayAction::kNoneKnown) {
      EXPECT_NEAR(a.drop_position.x, core->drop_position.x(), 1e-4);
      EXPECT_NEAR(a.drop_position.y, core->drop_position.y(), 1e-4);
      EXPECT_NEAR(a.robot_p_connected, core->robot_p_connected, 1e-6);
      // gains count links near p_min: the calibration may move a few
      EXPECT_NEAR(double(a.cells_gained), double(core->cells_gained), 0.05 * double(core->cells_target) + 2.0);
    }
    if (a.action == propeml::RelaySuggestion::GO_BACK) {
      EXPECT_FALSE(a.path.poses.empty());
    }
    // without relays_left no retreat; with it (alone: no pacing) the same
    // advice, and a retreat only to a place the robot's measurements trust
    EXPECT_FALSE(srv.response.retreat);
    EXPECT_TRUE(srv.response.retreat_reason.empty()) << srv.response.retreat_reason;
    propeml::SuggestRelay budget = srv;
    budget.request.relays_left = 2;
    ASSERT_TRUE(call("/propeml/suggest_relay", budget));
    ASSERT_TRUE(budget.response.success) << budget.response.message;
    EXPECT_EQ(budget.response.advice.action_name, a.action_name);
    if (budget.response.retreat) {
      ++retreats;
      EXPECT_GE(budget.response.retreat_p_connected, RelayAdviceParams().p_drop);
      for (const Eigen::Vector3d& st : context.statics) {
        EXPECT_GE((toEigen(budget.response.retreat_point) - st).norm(), RelayAdviceParams().min_static_spacing_m);
      }
      EXPECT_NE(budget.response.message.find("retreat: "), std::string::npos) << budget.response.message;
    }
    // with a goal at the robot: only the cells near it are targets
    propeml::SuggestRelay goal = srv;
    goal.request.goals = {pt(robot)};
    ASSERT_TRUE(call("/propeml/suggest_relay", goal));
    ASSERT_TRUE(goal.response.success) << goal.response.message;
    EXPECT_LE(goal.response.advice.cells_target, a.cells_target);
    ++advised;
  }
  EXPECT_GT(advised, 0);
  RecordProperty("retreats", retreats);  // the bag's robots end connected or not: either is valid here
  // ~relay_advice: every robot with a pose in the explored space (relay_advice/publish_period_s 1 s here)
  ASSERT_TRUE(waitFor([&] { return int(topic.size()) >= advised; }, 30.0)) << topic.size() << " robots advised";
  for (const auto& [id, m] : topic) {
    propeml::SuggestRelay srv;
    srv.request.robot_id = id;
    ASSERT_TRUE(call("/propeml/suggest_relay", srv));
    ASSERT_TRUE(srv.response.success) << srv.response.message;
    EXPECT_EQ(m.action_name, srv.response.advice.action_name) << id;
    EXPECT_NEAR(m.drop_position.x, srv.response.advice.drop_position.x, 1e-4) << id;
  }
}

TEST_F(NodeFixture, ConnectivityBadRequestsGetClearErrors) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const Eigen::Vector3d a = bounds_.center();
  {
    propeml::GetConnectivity srv;
    srv.request.position = pt(Eigen::Vector3d(nan, 0, 0));
    ASSERT_TRUE(call("/propeml/connectivity", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("not finite"), std::string::npos) << srv.response.message;
    srv.request.position = pt(a, "no_such_frame");
    ASSERT_TRUE(call("/propeml/connectivity", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("position is in frame 'no_such_frame'"), std::string::npos)
        << srv.response.message;
    srv.request.position = pt(a + Eigen::Vector3d(0, 1e5, 0));
    ASSERT_TRUE(call("/propeml/connectivity", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("outside the mapped space"), std::string::npos) << srv.response.message;
  }
  {
    propeml::GetNearestConnected srv;
    srv.request.robot_id = "nobody";
    ASSERT_TRUE(call("/propeml/nearest_connected", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("unknown robot 'nobody' (robots: robot1, robot2)"), std::string::npos)
        << srv.response.message;
    srv.request.robot_id = "";
    srv.request.position = pt(Eigen::Vector3d(0, nan, 0));
    ASSERT_TRUE(call("/propeml/nearest_connected", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("not finite"), std::string::npos) << srv.response.message;
    srv.request.position = pt(a, "no_such_frame");
    ASSERT_TRUE(call("/propeml/nearest_connected", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("'no_such_frame'"), std::string::npos) << srv.response.message;
    // inside the mapped box but far above every cell: not in the explored free space
    srv.request.position = pt(Eigen::Vector3d(a.x(), a.y(), bounds_.max().z() + 20.0));
    ASSERT_TRUE(call("/propeml/nearest_connected", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("not in the explored free space"), std::string::npos) << srv.response.message;
  }
  {
    propeml::SuggestRelay srv;
    srv.request.robot_id = "nobody";
    ASSERT_TRUE(call("/propeml/suggest_relay", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("unknown robot 'nobody'"), std::string::npos) << srv.response.message;
    srv.request.robot_id = "robot1";
    srv.request.goals = {pt(a), pt(Eigen::Vector3d(nan, 0, 0))};
    ASSERT_TRUE(call("/propeml/suggest_relay", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("goals[1] is not finite"), std::string::npos) << srv.response.message;
    srv.request.goals = {pt(a, "no_such_frame")};
    ASSERT_TRUE(call("/propeml/suggest_relay", srv));
    EXPECT_FALSE(srv.response.success);
    EXPECT_NE(srv.response.message.find("goals[0] is in frame 'no_such_frame'"), std::string::npos)
        << srv.response.message;
  }
  // still serving
  propeml::GetConnectivity ok;
  ok.request.position = pt(a);
  ASSERT_TRUE(call("/propeml/connectivity", ok));
  EXPECT_TRUE(ok.response.success) << ok.response.message;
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
