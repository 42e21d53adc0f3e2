// rostest of propeml_node's online learning (test/ros/rostest/online_scores.test,
// ctest ros.online_scores): the node learns online as the core's
// evaluator (onlineScore, `propeml_eval --online`) says it would; both drive
// the same engine (OnlineLearner), so they must agree exactly. Starting
// models are fitted by the core on the mine mission (its first train_s) and
// handed to the node (~load_models); run.sh wrote the bag of the first
// window_s of the urban mission (mission_to_bag), which `rosbag play --clock
// --rate RATE` plays into the node under simulated time. Then every model's
// whole-run online MAE from ~online_scores must be within 1e-5 dB of
// onlineScore's on the same slice of the mission from the same models, with
// the node's update period and window; the node must have run the
// evaluator's updates and made the same samples (measured: all 178 samples
// with the replay's features, every model within 3e-6 dB, when the node
// first waited for the clouds of a report's instant). No sleeps: the test waits for the player to
// exit and on ~online_scores' counters, with wall-time deadlines.
#include <gtest/gtest.h>
#include <propeml/GetOnlineScores.h>
#include <propeml/LoadModels.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>

#include <cmath>
#include <cstdlib>
#include <functional>
#include <map>
#include <sstream>
#include <string>

#include "propeml/learning/evaluation.h"
#include "propeml/io/mission.h"
#include "propeml/models/model_store.h"
#include "propeml/learning/online_learner.h"
#include "propeml/learning/online_schedule.h"
#include "propeml/learning/replay.h"
#include "test_util.h"
#include "rostest_util.h"

namespace propeml {
namespace {

std::string g_bag, g_urban, g_mine;
double g_window_s = 40.0, g_train_s = 60.0, g_rate = 2.0, g_update_period_s = 10.0;

/// The events of a mission in [start, start + duration_s], as mission_to_bag --duration-s writes them.
Mission slice(const Mission& m, double duration_s) {
  const double t0 = m.startTime(), t1 = t0 + duration_s;
  auto in = [&](double t) { return t >= t0 && t <= t1; };
  Mission s = m;
  for (auto& [id, poses] : s.poses) {
    poses.erase(std::remove_if(poses.begin(), poses.end(), [&](const PoseSample& p) { return !in(p.t_s); }),
                poses.end());
  }
  s.scans.erase(std::remove_if(s.scans.begin(), s.scans.end(), [&](const ScanRecord& r) { return !in(r.t_s); }),
                s.scans.end());
  s.rss.erase(std::remove_if(s.rss.begin(), s.rss.end(), [&](const RssRecord& r) { return !in(r.t_s); }),
              s.rss.end());
  return s;
}

/// A mission slice's samples, replayed by the core as the node makes them live.
std::vector<Sample> replaySlice(const std::string& dir, double duration_s) {
  auto m = loadMission(dir);
  if (!m) throw std::runtime_error(m.error());
  const Mission s = slice(m.value(), duration_s);
  MissionReplay replay(s, MapParams(), FeatureParams(), ReplayParams());
  return replay.runAll();
}

propeml::GetOnlineScores::Response scores() {
  propeml::GetOnlineScores srv;
  if (!ros::service::call("/propeml/online_scores", srv)) return {};
  return srv.response;
}

TEST(OnlineScores, TheNodeLearnsOnlineAsTheEvaluatorSays) {
  ASSERT_TRUE(ros::service::waitForService("/propeml/online_scores", ros::Duration(60.0)));
  ASSERT_TRUE(ros::service::waitForService("/propeml/load_models", ros::Duration(60.0)));

  // The starting models: fitted on the beginning of the mine mission, then
  // read back from their files (as the node reads them).
  const auto tmp = test::tempDir();
  const std::string dir = tmp / "models";
  {
    const std::vector<Sample> train = replaySlice(g_mine, g_train_s);
    ASSERT_GT(train.size(), 100u);
    auto set = ModelSet::create(MlpParams(), UncertaintyParams());
    ASSERT_TRUE(set) << set.error();
    ASSERT_EQ(set.value().fit(train).error(), "");
    ASSERT_EQ(saveModelSet(set.value(), dir).error(), "");
  }
  propeml::LoadModels load;
  load.request.directory = dir;
  ASSERT_TRUE(ros::service::call("/propeml/load_models", load));
  ASSERT_TRUE(load.response.success) << load.response.message;

  // The evaluator on the bag's slice of the urban mission, from the same models.
  const std::vector<Sample> samples = replaySlice(g_urban, g_window_s);
  auto evaluated = loadModelSet(dir, MlpParams(), UncertaintyParams());
  ASSERT_TRUE(evaluated) << evaluated.error();
  LearningParams lp;  // the node's learning/update_period_s and window_s (online_scores.test)
  lp.update_period_s = g_update_period_s;
  lp.window_s = g_update_period_s;
  const std::map<std::string, Score> expected = onlineScore(evaluated.value(), samples, lp);
  // its updates: boundaries passed with samples in their window
  std::size_t updates = 0;
  {
    OnlineSchedule schedule(lp.update_period_s, lp.window_s);
    for (std::size_t i = 0; i < samples.size(); ++i) {
      if (!schedule.due(samples[i].t_s)) continue;
      bool any = false;
      for (std::size_t k = 0; k < i && !any; ++k) any = schedule.recent(samples[k].t_s);
      updates += any ? 1 : 0;
    }
  }
  ASSERT_GE(updates, 2u) << "the slice is too short for the test";
  std::size_t measured = 0;
  for (const Sample& s : samples) measured += s.augmented ? 0 : 1;

  // Play the bag into the node at the rate, under simulated time.
  std::uint64_t reports = 0;
  {
    rosbag::Bag bag(g_bag, rosbag::bagmode::Read);
    for (const rosbag::MessageInstance& m : rosbag::View(bag)) reports += m.getDataType() == "propeml/RssMeasurement";
  }
  std::ostringstream cmd;
  cmd << "rosbag play --clock --quiet --wait-for-subscribers --rate " << g_rate << " '" << g_bag << "'";
  const ros::WallTime played_from = ros::WallTime::now();
  ASSERT_EQ(std::system(cmd.str().c_str()), 0) << cmd.str();
  const double played_s = (ros::WallTime::now() - played_from).toSec();

  // Every report the player sent taken (a sample or dropped, counted), and
  // every update due done.
  propeml::GetOnlineScores::Response r;
  ASSERT_TRUE(waitFor(
      [&] {
        r = scores();
        return r.rss_received == reports && r.samples_measured + r.rss_dropped >= r.rss_received &&
               r.updates_due == 0 && r.samples_unscored == 0;
      },
      60.0))
      << "reports " << r.rss_received << " of " << reports << ", samples " << r.samples_measured << ", dropped "
      << r.rss_dropped << ", updates due " << r.updates_due << ", unscored " << r.samples_unscored;

  std::ostringstream table;
  table << "played " << reports << " reports in " << played_s << " s at rate " << g_rate << "; samples: node "
        << r.samples_measured << " + " << r.samples_augmented << ", core " << measured << " + "
        << samples.size() - measured << "; updates: node " << r.updates << ", core " << updates << "\n";
  ASSERT_EQ(r.models.size(), expected.size());
  ASSERT_EQ(r.mae_db.size(), r.models.size());
  for (std::size_t i = 0; i < r.models.size(); ++i) {
    const Score& e = expected.at(r.models[i]);
    table << r.models[i] << ": node " << r.mae_db[i] << " dB, evaluator " << e.mae_db << " dB ("
          << r.mae_db[i] - e.mae_db << ")\n";
  }
  std::cout << table.str();
  EXPECT_EQ(r.updates, updates) << table.str();
  // the same samples: a report waits for its robots' poses and for the clouds of its instant
  EXPECT_EQ(r.samples_measured, measured) << table.str();
  EXPECT_EQ(r.samples_measured + r.samples_augmented, samples.size()) << table.str();
  // the same engine on the same samples
  ASSERT_EQ(r.mae_measured_db.size(), r.models.size());
  for (std::size_t i = 0; i < r.models.size(); ++i) {
    const Score& e = expected.at(r.models[i]);
    EXPECT_NEAR(r.mae_db[i], e.mae_db, 1e-5) << r.models[i] << "\n" << table.str();
    EXPECT_NEAR(r.mae_measured_db[i], e.mae_measured_db, 1e-5) << r.models[i] << "\n" << table.str();
  }
}

}  // namespace
}  // namespace propeml

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "propeml_online_scores_test");
  ros::NodeHandle pnh("~");
  pnh.getParam("bag", propeml::g_bag);
  pnh.getParam("urban", propeml::g_urban);
  pnh.getParam("mine", propeml::g_mine);
  pnh.getParam("window_s", propeml::g_window_s);
  pnh.getParam("train_s", propeml::g_train_s);
  pnh.getParam("rate", propeml::g_rate);
  pnh.getParam("update_period_s", propeml::g_update_period_s);
  return RUN_ALL_TESTS();
}
