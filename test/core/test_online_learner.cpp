// The node's online learner and its live sampling rules (ROS-free).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <thread>

#include "propeml/learning/evaluation.h"
#include "propeml/learning/link_sampler.h"
#include "propeml/learning/online_learner.h"
#include "test_util.h"

namespace propeml {
namespace {

/// Samples of a log-distance environment, one every 0.1 s from t0.
std::vector<Sample> stream(double pl0, double eta, double t0, int n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> logd(std::log10(2.0), std::log10(150.0)), u(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<Sample> out;
  for (int i = 0; i < n; ++i) {
    Sample s;
    s.t_s = t0 + 0.1 * i;
    LinkFeatureSet& f = s.features;
    f.log10_distance = logd(rng);
    f.distance_m = std::pow(10.0, f.log10_distance);
    f.strictly_visible = u(rng) < 0.5;
    f.n_free = int(f.distance_m / 0.5);
    f.free_length_m = f.distance_m;
    f.fresnel_radius_m = 0.1 * std::sqrt(f.distance_m);
    s.path_loss_db = pl0 + 10.0 * eta * f.log10_distance + noise(rng);
    s.augmented = i % 10 == 0;
    out.push_back(s);
  }
  return out;
}

double mae(const PathLossModel& m, const std::vector<Sample>& s) {
  double sum = 0;
  for (const Sample& x : s) sum += std::fabs(m.predict(x.features) - x.path_loss_db);
  return sum / double(s.size());
}

TEST(LearningParams, BadValuesNameTheirKey) {
  EXPECT_NO_THROW(LearningParams().validate());
  auto expectKey = [](LearningParams p, const std::string& key) {
    try {
      p.validate();
      ADD_FAILURE() << key << " accepted";
    } catch (const ParamError& e) {
      EXPECT_EQ(std::string(e.what()).rfind(key + " = ", 0), 0u) << e.what();
    }
  };
  LearningParams p;
  p.default_model = "nn_magic";
  expectKey(p, "learning.default_model");
  p = LearningParams();
  p.update_period_s = 0.5;
  expectKey(p, "learning.update_period_s");
  p = LearningParams();
  p.epochs = 0;
  expectKey(p, "learning.epochs");
  p = LearningParams();
  p.window_s = std::nan("");
  expectKey(p, "learning.window_s");
  p = LearningParams();
  p.max_samples = 10;
  expectKey(p, "learning.max_samples");
}

TEST(OnlineLearner, CreateErrors) {
  LearningParams p;
  p.default_model = "bogus";
  auto a = OnlineLearner::create(p);
  ASSERT_FALSE(a);
  EXPECT_NE(a.error().find("learning.default_model"), std::string::npos);
  p = LearningParams();
  p.models_directory = "/nonexistent/models";
  auto b = OnlineLearner::create(p);
  ASSERT_FALSE(b);
  EXPECT_NE(b.error().find("/nonexistent/models"), std::string::npos) << b.error();
}

TEST(OnlineLearner, AdaptsToANewEnvironmentAndScoresPrequentially) {
  auto l = OnlineLearner::create(LearningParams());
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  EXPECT_FALSE(learner.update().ran);  // nothing yet
  const auto first = stream(60.0, 3.5, 0.0, 600, 1);  // 60 s of samples
  for (const Sample& s : first) learner.addSample(s);
  EXPECT_EQ(learner.numSamples(), 600u);
  EXPECT_EQ(learner.numAugmented(), 60u);
  const std::shared_ptr<const ModelSet> before = learner.models();
  const double untrained = mae(*before->find("simple_path_loss"), first);
  const UpdateReport rep = learner.update();
  ASSERT_TRUE(rep.ran);
  EXPECT_TRUE(rep.errors.empty());
  EXPECT_EQ(rep.all, 600u);
  EXPECT_EQ(rep.recent, 600u);
  // the period's prequential score is that of the models before the update
  EXPECT_NEAR(rep.period_scores.at("simple_path_loss").mae_db, untrained, 1e-9);
  EXPECT_EQ(rep.period_scores.at("nn_all").n, 600u);
  EXPECT_EQ(rep.period_scores.at("nn_all").n_measured, 540u);
  EXPECT_EQ(learner.numUpdates(), 1u);
  // adapted: much better than the prior on the same environment
  const auto later = stream(60.0, 3.5, 60.0, 300, 2);
  const std::shared_ptr<const ModelSet> after = learner.models();
  EXPECT_LT(mae(*after->find("simple_path_loss"), later), 2.0);
  EXPECT_LT(mae(*after->find("nn_all"), later), 0.5 * mae(*before->find("nn_all"), later));
  // the snapshot taken before the update did not change under its holder
  EXPECT_NEAR(mae(*before->find("simple_path_loss"), first), untrained, 1e-12);
  EXPECT_NE(before.get(), after.get());
  // no new sample: no update
  EXPECT_FALSE(learner.update().ran);
  // per minute of sample time: minute 0 holds the first 600 samples. The
  // first of `later` (t = 60) passed the boundary at 60: the 300 wait for
  // that update's models to be scored
  for (const Sample& s : later) learner.addSample(s);
  EXPECT_EQ(learner.numDue(), 1u);
  EXPECT_EQ(learner.numUnscored(), 300u);
  EXPECT_EQ(learner.minuteScores().size(), 1u);
  EXPECT_TRUE(learner.updateDue().ran);
  EXPECT_EQ(learner.numUnscored(), 0u);
  const auto minutes = learner.minuteScores();
  ASSERT_EQ(minutes.size(), 2u);
  EXPECT_EQ(minutes[0].minute, 0);
  EXPECT_EQ(minutes[0].scores.at("nn_all").n, 600u);
  EXPECT_EQ(minutes[1].minute, 1);
  EXPECT_EQ(minutes[1].scores.at("nn_all").n, 300u);
  EXPECT_LT(minutes[1].scores.at("simple_path_loss").mae_db, minutes[0].scores.at("simple_path_loss").mae_db);
  EXPECT_EQ(learner.totalScores().at("nn_all").n, 900u);
}

TEST(OnlineLearner, SaveLoadRoundTripsAndABadLoadChangesNothing) {
  auto l = OnlineLearner::create(LearningParams());
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  for (const Sample& s : stream(50.0, 3.0, 0.0, 400, 3)) learner.addSample(s);
  ASSERT_TRUE(learner.update().ran);
  const auto probe = stream(50.0, 3.0, 100.0, 50, 4);
  const auto saved = learner.models();
  const auto tmp = test::tempDir();
  const std::string dir = tmp / "models";  // created by save()
  ASSERT_EQ(learner.save(dir).error(), "");
  EXPECT_NE(learner.save("/proc/forbidden/models").error(), "");

  LearningParams p;
  p.models_directory = dir;
  auto other = OnlineLearner::create(p);
  ASSERT_TRUE(other) << other.error();
  for (const auto& name : modelNames()) {
    EXPECT_NEAR(mae(*other.value()->models()->find(name), probe), mae(*saved->find(name), probe), 1e-6) << name;
  }
  const std::string err = learner.load(dir + "/missing").error();
  EXPECT_NE(err, "");
  EXPECT_EQ(learner.models().get(), saved.get());  // unchanged
  EXPECT_EQ(learner.load(dir).error(), "");
  EXPECT_NEAR(mae(*learner.models()->find("nn_all"), probe), mae(*saved->find("nn_all"), probe), 1e-6);
}

TEST(OnlineLearner, SamplesArriveWhileUpdating) {
  auto l = OnlineLearner::create(LearningParams());
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  const auto a = stream(55.0, 3.2, 0.0, 2000, 5), b = stream(55.0, 3.2, 200.0, 2000, 6);
  for (std::size_t i = 0; i < 500; ++i) learner.addSample(a[i]);
  std::thread writer([&] {
    for (std::size_t i = 500; i < a.size(); ++i) learner.addSample(a[i]);
  });
  std::thread reader([&] {
    double sum = 0;
    for (const Sample& s : b) sum += learner.models()->find("nn_all")->predict(s.features);
    EXPECT_TRUE(std::isfinite(sum));
  });
  const UpdateReport r1 = learner.update();
  writer.join();
  reader.join();
  EXPECT_TRUE(r1.ran);
  EXPECT_GE(r1.all, 500u);
  EXPECT_EQ(learner.numSamples(), 2000u);
  // Samples that arrived after the first update took its data are not lost:
  // the next update trains on all of them (how many came late depends on timing).
  // Both branches check the same rule; which one runs depends on the threads,
  // not on the learner. The first update trains on a snapshot of the samples
  // that had arrived when it took its data (r1.all, at least the 500 added
  // before the threads). If some came later (r1.all < 2000), they are new to
  // the learner: the second update must run, and over all 2000. If none came
  // late (the writer finished first), there is nothing new and a second
  // update must not run. Either way no sample is lost or counted twice.
  const UpdateReport r2 = learner.update();
  if (r1.all < 2000u) {
    EXPECT_TRUE(r2.ran);
    EXPECT_EQ(r2.all, 2000u);
    EXPECT_EQ(learner.numUpdates(), 2u);
  } else {
    EXPECT_FALSE(r2.ran);
    EXPECT_EQ(learner.numUpdates(), 1u);
  }
}

// --- the update schedule shared with onlineScore

TEST(OnlineSchedule, BoundariesFromTheFirstSampleOneUpdateForAGap) {
  OnlineSchedule s(10.0, 10.0);
  EXPECT_FALSE(s.started());
  EXPECT_FALSE(s.due(100.5));  // starts: boundaries 110.5, 120.5, ...
  EXPECT_TRUE(s.started());
  EXPECT_DOUBLE_EQ(s.next(), 110.5);
  EXPECT_FALSE(s.due(110.4));
  EXPECT_TRUE(s.due(110.5));  // the first sample at the boundary: due before it
  EXPECT_DOUBLE_EQ(s.boundary(), 110.5);
  EXPECT_DOUBLE_EQ(s.next(), 120.5);
  EXPECT_TRUE(s.recent(100.5));
  EXPECT_TRUE(s.recent(110.4));
  EXPECT_FALSE(s.recent(110.5));  // the next period's
  EXPECT_FALSE(s.recent(100.4));
  EXPECT_FALSE(s.due(115.0));
  EXPECT_TRUE(s.due(151.0));  // 120.5, 130.5, 140.5 and 150.5 passed: one update, at the first
  EXPECT_DOUBLE_EQ(s.boundary(), 120.5);
  EXPECT_DOUBLE_EQ(s.next(), 160.5);
  EXPECT_FALSE(s.due(160.0));
  s.restart();  // ROS time went back
  EXPECT_FALSE(s.due(5.0));
  EXPECT_DOUBLE_EQ(s.next(), 15.0);
  OnlineSchedule wide(10.0, 25.0);  // window_s longer than the period
  wide.due(0.0);
  ASSERT_TRUE(wide.due(10.0));
  ASSERT_TRUE(wide.due(20.0));
  EXPECT_TRUE(wide.recent(0.0));
  EXPECT_FALSE(wide.recent(-5.1));
}

/// Feeds the stream, running each update as soon as a sample makes it due (as
/// the node's worker does, with no delay); the number of updates.
std::size_t feedOnSchedule(OnlineLearner& learner, const std::vector<Sample>& samples) {
  std::size_t updates = 0;
  for (const Sample& s : samples) {
    if (learner.addSample(s)) updates += learner.updateDue().ran ? 1 : 0;
  }
  return updates;
}

TEST(OnlineLearner, UpdatesOnTheEvaluatorsScheduleWithItsSamples) {
  LearningParams p;
  p.update_period_s = 20.0;
  p.window_s = 20.0;
  auto l = OnlineLearner::create(p);
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  // 0.1 s apart from t = 3 to 43: boundaries at 23, 43
  const auto a = stream(52.0, 3.1, 3.0, 401, 7);
  for (std::size_t i = 0; i < 200; ++i) EXPECT_FALSE(learner.addSample(a[i])) << i;  // t < 23
  EXPECT_FALSE(learner.updateDue().ran);  // none due
  EXPECT_TRUE(learner.addSample(a[200]));  // t = 23: the update on the 200 before it is due
  EXPECT_EQ(learner.numDue(), 1u);
  EXPECT_FALSE(learner.tick(1e9));  // (not made due twice)
  const UpdateReport r = learner.updateDue();
  ASSERT_TRUE(r.ran);
  EXPECT_EQ(r.all, 200u);
  EXPECT_EQ(r.recent, 200u);
  EXPECT_EQ(learner.numDue(), 0u);
  EXPECT_EQ(learner.numUpdates(), 1u);
  // the next update: every sample before t = 43, the MLPs on those of [23, 43)
  for (std::size_t i = 201; i < a.size(); ++i) learner.addSample(a[i]);  // the last at t = 43
  ASSERT_EQ(learner.numDue(), 1u);
  const UpdateReport r2 = learner.updateDue();
  EXPECT_EQ(r2.all, 400u);
  EXPECT_EQ(r2.recent, 200u);
}

TEST(OnlineLearner, PastMaxSamplesTheOldestGoFirstAndTheUpdatesTrainOnTheNewest) {
  LearningParams p;
  p.update_period_s = 20.0;
  p.window_s = 20.0;
  p.max_samples = 150;
  auto l = OnlineLearner::create(p);
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  // 0.1 s apart from t = 3: boundaries at 23, 43
  auto a = stream(52.0, 3.1, 3.0, 401, 11);
  for (std::size_t i = 0; i < a.size(); ++i) a[i].rss_dbm = double(i);  // (which sample it is)
  for (std::size_t i = 0; i < 200; ++i) learner.addSample(a[i]);
  ASSERT_TRUE(learner.addSample(a[200]));
  const UpdateReport r = learner.updateDue();
  ASSERT_TRUE(r.ran);
  EXPECT_EQ(r.all, 149u);  // the kept samples before the boundary: 51 ... 199 (200 is kept, after it)
  EXPECT_EQ(r.recent, 149u);
  for (std::size_t i = 201; i < a.size(); ++i) learner.addSample(a[i]);  // the last at t = 43
  EXPECT_EQ(learner.numSamples(), 401u);  // every sample counted, kept or not
  const UpdateReport r2 = learner.updateDue();
  EXPECT_EQ(r2.all, 149u);  // 251 ... 399
  EXPECT_EQ(r2.recent, 149u);
  // the kept ones are the newest 150, oldest first
  std::vector<double> kept;
  learner.refreshSamples([&](Sample& s) {
    kept.push_back(s.rss_dbm);
    return false;
  });
  ASSERT_EQ(kept.size(), 150u);
  for (std::size_t i = 0; i < kept.size(); ++i) EXPECT_EQ(kept[i], double(251 + i)) << i;
}

TEST(OnlineLearner, TheClockMakesAnUpdateDueWhenTheSamplesStop) {
  LearningParams p;
  p.update_period_s = 10.0;
  p.window_s = 10.0;
  auto l = OnlineLearner::create(p);
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  EXPECT_FALSE(learner.tick(5000.0));  // no sample: no schedule yet
  // stamps 1000 s behind the clock (they need not be ROS time): 1000 ... 1004.9
  for (const Sample& s : stream(50.0, 3.0, 1000.0, 50, 8)) learner.addSample(s);
  EXPECT_FALSE(learner.tick(2005.0));  // sample time ~1004.9
  EXPECT_FALSE(learner.tick(2010.9));  // ~1010.8: the boundary 1010 passed, but a late sample may still come
  EXPECT_TRUE(learner.tick(2011.5));   // ~1011.4: more than kLateSample_s past it
  EXPECT_FALSE(learner.tick(2012.0));
  const UpdateReport r = learner.updateDue();
  ASSERT_TRUE(r.ran);
  EXPECT_EQ(r.all, 50u);
  EXPECT_EQ(r.recent, 50u);
  // a sample in the next period makes no second update at 1010
  learner.addSample(stream(50.0, 3.0, 1012.0, 1, 9)[0]);
  EXPECT_EQ(learner.numDue(), 0u);
  // ROS time went back: the schedule starts again with the next sample
  learner.restartSchedule();
  EXPECT_FALSE(learner.tick(10.0));
  learner.addSample(stream(50.0, 3.0, 3.0, 1, 10)[0]);
  EXPECT_FALSE(learner.tick(10.0));
  EXPECT_EQ(learner.numDue(), 0u);
}

TEST(OnlineLearner, LearnsWhatOnlineScoreLearnsOnTheSameStream) {
  // the evaluator (onlineScore) and the node's learner on one stream with the
  // same starting models and period: the same updates, so the same models
  std::vector<Sample> samples = stream(48.0, 2.6, 0.0, 1500, 11);
  for (const Sample& s : stream(56.0, 3.6, 150.0, 1500, 12)) samples.push_back(s);  // another environment
  LearningParams p;
  p.update_period_s = 30.0;
  p.window_s = 30.0;
  auto l = OnlineLearner::create(p);
  ASSERT_TRUE(l);
  const std::size_t updates = feedOnSchedule(*l.value(), samples);
  EXPECT_EQ(updates, 9u);  // boundaries 30 ... 270 (the samples end at 299.9)
  auto start = ModelSet::create(p.mlp, p.uncertainty);
  ASSERT_TRUE(start);
  ModelSet evaluated = start.value();
  EvalParams ep;
  ep.online_epochs = p.epochs;
  ep.mlp = p.mlp;
  ep.uncertainty = p.uncertainty;
  const auto scores = onlineScore(evaluated, samples, onlineLearningParams(ep, p));
  const auto learned = l.value()->models();
  const auto probe = stream(56.0, 3.6, 400.0, 200, 13);
  for (const auto& name : modelNames()) {
    EXPECT_NEAR(mae(*learned->find(name), probe), mae(*evaluated.find(name), probe), 1e-9) << name;
  }
  // and the same prequential scores: the first sample of each period waits
  // for its update, as in onlineScore
  const auto total = l.value()->totalScores();
  for (const auto& name : modelNames()) {
    EXPECT_EQ(total.at(name).n, scores.at(name).n) << name;
    EXPECT_NEAR(total.at(name).mae_db, scores.at(name).mae_db, 1e-9) << name;
  }

  // Updates that run late (the node's worker trains while samples come): the
  // samples after a boundary wait for its update to be scored, so the scores
  // do not depend on when the updates run. Here every update runs only after
  // the whole stream arrived.
  auto late = OnlineLearner::create(p);
  ASSERT_TRUE(late);
  for (const Sample& s : samples) late.value()->addSample(s);
  EXPECT_EQ(late.value()->numDue(), 9u);
  EXPECT_GT(late.value()->numUnscored(), 2500u);  // every sample from t = 30 on
  EXPECT_EQ(late.value()->updateDue().ran, true);
  EXPECT_EQ(late.value()->numUpdates(), 9u);
  EXPECT_EQ(late.value()->numUnscored(), 0u);
  const auto late_total = late.value()->totalScores();
  for (const auto& name : modelNames()) {
    EXPECT_EQ(late_total.at(name).n, scores.at(name).n) << name;
    EXPECT_NEAR(late_total.at(name).mae_db, scores.at(name).mae_db, 1e-9) << name;
    EXPECT_NEAR(mae(*late.value()->models()->find(name), probe), mae(*evaluated.find(name), probe), 1e-9) << name;
  }
}

TEST(OnlineLearner, UpdatesOffTheScheduleStandForTheDueOnes) {
  // propeml_relays drives the learner with update() every period and never
  // calls updateDue(): no sample may be left waiting for a due update
  auto l = OnlineLearner::create(LearningParams());  // period 60 s
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  const auto a = stream(52.0, 3.0, 0.0, 3000, 14);  // 0 ... 299.9 s
  for (std::size_t i = 0; i < a.size(); ++i) {
    learner.addSample(a[i]);
    if (i % 600 == 599) {  // t = 59.9, 119.9, ...: after the first sample of a period made its update due
      EXPECT_TRUE(learner.update().ran);
      EXPECT_EQ(learner.numDue(), 0u);
      EXPECT_EQ(learner.numUnscored(), 0u);
    }
  }
  EXPECT_EQ(learner.numUpdates(), 5u);
  EXPECT_EQ(learner.numUnscored(), 0u);
  EXPECT_EQ(learner.totalScores().at("nn_all").n, 3000u);
  EXPECT_EQ(learner.models()->find("visibility")->uncertainty().observations(), learner.numMeasured());
}

TEST(OnlineLearner, UpdatesOffTheScheduleScorePrequentially) {
  // The samples waiting when update() runs off the schedule are scored by
  // the models before that update, never by models that trained on them.
  auto l = OnlineLearner::create(LearningParams());  // period 60 s, untrained models
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  const auto a = stream(52.0, 3.0, 0.0, 1200, 21);  // 0 ... 119.9 s: the t >= 60 ones wait for the due update
  for (const Sample& s : a) learner.addSample(s);
  ASSERT_EQ(learner.numDue(), 1u);
  ASSERT_GT(learner.numUnscored(), 500u);
  const auto before = learner.models();  // the models every sample was predicted by
  std::map<std::string, double> sum;
  for (const Sample& s : a) {
    for (const auto& m : before->models()) sum[m->name()] += std::fabs(s.path_loss_db - m->predict(s.features));
  }
  ASSERT_TRUE(learner.update().ran);
  EXPECT_EQ(learner.numUnscored(), 0u);
  const auto total = learner.totalScores();
  bool trained_differs = false;
  for (const auto& m : before->models()) {
    ASSERT_EQ(total.at(m->name()).n, a.size()) << m->name();
    EXPECT_NEAR(total.at(m->name()).mae_db, sum[m->name()] / double(a.size()), 1e-9) << m->name();
    // the update changed the models (else the test shows nothing)
    const PathLossModel* after = learner.models()->find(m->name());
    trained_differs = trained_differs || std::fabs(after->predict(a.back().features) - m->predict(a.back().features)) > 0.1;
  }
  EXPECT_TRUE(trained_differs);
}

// --- LinkSampler live --------------------------------------------------------

TEST(LinkSampler, LiveReportsFollowTheOneSecondRuleAndAugmentAfterSilence) {
  ReplayParams p;
  LinkSampler s(p, -94.0);
  s.setRadio({"base", RadioKind::kBase, 20.0});
  s.setRadio({"r1", RadioKind::kRobot, 17.0});
  Sample out;
  EXPECT_EQ(s.onReport({10.0, "base", "ghost", -60.0, 0}, out), LinkSampler::Outcome::kUnknownRadio);
  EXPECT_EQ(s.onReport({10.0, "base", "base", -60.0, 0}, out), LinkSampler::Outcome::kSameRadio);
  EXPECT_EQ(s.onReport({10.0, "base", "r1", -60.0, 0}, out), LinkSampler::Outcome::kUnknownPosition);
  ASSERT_TRUE(s.tracks().addSample("base", {0.0, Eigen::Vector3d(0, 0, 1.5)}));
  ASSERT_TRUE(s.tracks().addSample("r1", {20.0, Eigen::Vector3d(10, 0, 0.5)}));
  ASSERT_TRUE(s.tracks().addSample("r1", {21.0, Eigen::Vector3d(12, 0, 0.5)}));
  EXPECT_FALSE(s.tracks().addSample("nobody", {21.0, Eigen::Vector3d::Zero()}));
  EXPECT_FALSE(s.tracks().addSample("r1", {22.0, Eigen::Vector3d(NAN, 0, 0)}));
  // 1.5 s after the last pose: unknown; between two poses: interpolated
  EXPECT_EQ(s.onReport({22.5, "base", "r1", -60.0, 0}, out), LinkSampler::Outcome::kUnknownPosition);
  ASSERT_EQ(s.onReport({20.5, "r1", "base", -70.0, 0}, out), LinkSampler::Outcome::kSample);
  EXPECT_NEAR(out.tx.x(), 11.0, 1e-12);
  EXPECT_DOUBLE_EQ(out.path_loss_db, 17.0 + 70.0);
  EXPECT_FALSE(out.augmented);
  // silent for 120 s with both positions known -> noise-floor samples
  ASSERT_TRUE(s.tracks().addSample("r1", {200.0, Eigen::Vector3d(50, 0, 0.5)}));
  ASSERT_TRUE(s.tracks().addSample("r1", {300.0, Eigen::Vector3d(50, 0, 0.5)}));
  for (double t = 200.0; t < 300.0; t += 1.0) ASSERT_TRUE(s.tracks().addSample("r1", {t, Eigen::Vector3d(50, 0, 0.5)}));
  std::size_t augmented = 0;
  for (double t = 200.0; t <= 300.0; t += 1.0) augmented += s.tick(t).size();
  // known since t = 200 (the pair was not known at earlier ticks), silent since
  // the report at 22.5: ticks 320.. would augment; up to 300 none yet
  EXPECT_EQ(augmented, 0u);
  for (double t = 301.0; t <= 330.0; t += 1.0) {
    ASSERT_TRUE(s.tracks().addSample("r1", {t, Eigen::Vector3d(50, 0, 0.5)}));
    for (const Sample& a : s.tick(t)) {
      ++augmented;
      EXPECT_GE(t, 320.0);
      EXPECT_TRUE(a.augmented);
      EXPECT_DOUBLE_EQ(a.rss_dbm, -94.0);
      EXPECT_DOUBLE_EQ(a.path_loss_db, 20.0 + 94.0);  // from base (first radio)
    }
  }
  EXPECT_EQ(augmented, 11u);  // ticks 320 .. 330
  // prune keeps the last sample before t and the static radio
  s.tracks().prune(329.5);
  EXPECT_TRUE(s.tracks().at("r1", 329.2).known());
  EXPECT_FALSE(s.tracks().at("r1", 300.0).known());
  EXPECT_TRUE(s.tracks().at("base", 5.0).known());
}

// Reports delivered late (a robot back in range sends its buffer): an old
// report is still a sample at its own time, and it does not make a pair that
// was heard since look silent.
TEST(LinkSampler, ALateReportDoesNotMoveTheSilenceBack) {
  ReplayParams p;  // augment_silence_s 120
  LinkSampler s(p, -94.0);
  s.setRadio({"base", RadioKind::kBase, 20.0});
  s.setRadio({"r1", RadioKind::kRobot, 17.0});
  ASSERT_TRUE(s.tracks().addSample("base", {0.0, Eigen::Vector3d(0, 0, 1.5)}));
  for (double t = 0.0; t <= 300.0; t += 1.0) ASSERT_TRUE(s.tracks().addSample("r1", {t, Eigen::Vector3d(10, 0, 0.5)}));
  Sample out;
  std::size_t augmented = s.tick(0.0).size();
  ASSERT_EQ(s.onReport({200.0, "base", "r1", -60.0, 0}, out), LinkSampler::Outcome::kSample);
  // the burst: a report of t = 50 arrives after the one of t = 200
  ASSERT_EQ(s.onReport({50.0, "r1", "base", -55.0, 0}, out), LinkSampler::Outcome::kSample);
  EXPECT_DOUBLE_EQ(out.t_s, 50.0);
  EXPECT_NEAR(out.tx.x(), 10.0, 1e-12);
  for (double t = 201.0; t <= 300.0; t += 1.0) augmented += s.tick(t).size();
  // silent since 200: ticks from 320 would augment; with the silence moved
  // back to 50 every tick from 201 would have
  EXPECT_EQ(augmented, 0u);
}


// --- the learner's scores against a hand computation ----------------------

/// A robot walking away from a static base (periods of 10 s): out along x
/// (t < 10), back over the same positions (10 <= t < 20), then beyond them
/// (t >= 20); every 7th sample a noise-floor one.
std::vector<Sample> walk(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 3.0);
  std::vector<Sample> out;
  for (int i = 0; i < 60; ++i) {
    Sample s;
    s.t_s = 0.5 * i;
    const double x = s.t_s < 10 ? s.t_s : (s.t_s < 20 ? 20.0 - s.t_s : 10.0 + 3.0 * (s.t_s - 20.0));
    s.tx_id = "base";
    s.rx_id = "robot";
    s.tx = Eigen::Vector3d(0, 0, 1);
    s.rx = Eigen::Vector3d(x, 5, 1);
    LinkFeatureSet& f = s.features;
    f.distance_m = (s.rx - s.tx).norm();
    f.log10_distance = std::log10(f.distance_m);
    f.strictly_visible = i % 3 != 0;
    f.strictly_not_visible = !f.strictly_visible;
    f.n_free = int(2 * f.distance_m);
    f.n_occupied = f.strictly_visible ? 0 : 3;
    f.diffraction_loss_db = f.strictly_visible ? 0.0 : 6.0;
    s.augmented = i % 7 == 3;
    s.rss_dbm = s.augmented ? -94.0 : 20.0 - (40.0 + 30.0 * f.log10_distance + 4.0 * f.n_occupied + noise(rng));
    s.path_loss_db = 20.0 - s.rss_dbm;
    out.push_back(s);
  }
  return out;
}

TEST(OnlineLearner, ScoresAsComputedByHand) {
  // Start models fitted on another walk; the learner updates at t = 10 and 20.
  LearningParams p;
  p.update_period_s = 10.0;
  p.window_s = 10.0;
  p.uncertainty.link_threshold_dbm = -70.0;  // within the walk's RSS: links made and lost
  auto fitted = ModelSet::create(MlpParams(), p.uncertainty);
  ASSERT_TRUE(fitted);
  ASSERT_TRUE(fitted.value().fit(walk(1)));
  const double thr = p.uncertainty.link_threshold_dbm;
  auto l = OnlineLearner::create(p, fitted.value());
  ASSERT_TRUE(l) << l.error();
  const std::vector<Sample> samples = walk(2);
  // the means of each update period: the start models, then those after each update
  std::vector<std::shared_ptr<const ModelSet>> period_models = {l.value()->models()};
  std::vector<std::size_t> period_of;
  for (const Sample& s : samples) {
    if (l.value()->addSample(s)) {
      ASSERT_TRUE(l.value()->updateDue().ran);
      period_models.push_back(l.value()->models());
    }
    period_of.push_back(period_models.size() - 1);
  }
  ASSERT_EQ(period_models.size(), 3u);
  const auto total = l.value()->totalScores();
  ASSERT_EQ(total.size(), 11u);

  // the revisit band: the distance to the nearest robot position of a
  // measured sample of an earlier period (the base never moves)
  std::vector<int> band(samples.size(), 3);
  for (std::size_t j = 0; j < samples.size(); ++j) {
    const double period_start = 10.0 * std::floor(samples[j].t_s / 10.0);
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t e = 0; e < j; ++e) {
      if (samples[e].t_s < period_start && !samples[e].augmented) best = std::min(best, (samples[e].rx - samples[j].rx).norm());
    }
    band[j] = !std::isfinite(best) ? 3 : (best <= 2.0 ? 0 : (best <= 10.0 ? 1 : 2));
  }
  std::array<std::size_t, 4> n_band{};
  for (int b : band) ++n_band[std::size_t(b)];
  // the walk has every band: never (the first period), 0-2 m (back over it), 2-10 m and > 10 m (beyond it)
  for (std::size_t b = 0; b < 4; ++b) EXPECT_GT(n_band[b], 0u) << b;

  const double z90 = normalQuantile(0.95), z80 = normalQuantile(0.9), z50 = normalQuantile(0.75);
  for (const auto& name : modelNames()) {
    SCOPED_TRACE(name);
    ResidualScale scale = fitted.value().find(name)->uncertainty();  // stepped here as the learner should
    const double c = scale.constantStdDb();
    double sum = 0, sum_m = 0, cov50 = 0, cov80 = 0, cov90 = 0, cov90c = 0, width = 0;
    double brier = 0, brier_c = 0, brier_raw = 0, log_loss = 0;
    double ra = 1, rc = 0;  // the reference's own link recalibration, stepped by hand
    const double step = scale.params().link_step;
    double up_hi = 0, up_lo = 0, cov90_first = 0, brier_first = 0;
    std::size_t n_hi = 0, n_lo = 0, n_first = 0, n_m_first = 0;
    std::size_t n_m = 0;
    std::array<double, kReliabilityBins> bp{}, by{}, bpc{}, byc{};
    std::array<std::size_t, kReliabilityBins> bn{}, bnc{};
    std::array<double, 4> sum_band{};
    for (std::size_t j = 0; j < samples.size(); ++j) {
      const Sample& s = samples[j];
      const double mu = period_models[period_of[j]]->find(name)->predict(s.features);
      const double sd = scale.stdDb(s.features);
      const double err = std::fabs(mu - s.path_loss_db);
      sum += err;
      sum_band[std::size_t(band[j])] += err;
      if (!s.augmented) {
        ++n_m;
        sum_m += err;
        cov50 += err <= z50 * sd;
        cov80 += err <= z80 * sd;
        cov90 += err <= z90 * sd;
        cov90c += err <= z90 * c;
        width += 2 * z90 * sd;
        if (s.t_s - samples.front().t_s < 600.0) {
          ++n_m_first;
          cov90_first += err <= z90 * sd;
        }
      }
      const double tx = s.rss_dbm + s.path_loss_db;
      const double y = !s.augmented && s.rss_dbm >= thr ? 1.0 : 0.0;
      // the recalibration at the link's ignorance share w = u^2 / std^2, by hand
      const double u = scale.unknownStdDb(s.features), w = u * u / (sd * sd);
      const double slope = std::clamp(scale.linkSlope() + scale.linkUnknownSlope() * w, 0.1, 10.0);
      const double pr = normalCdf(slope * (tx - thr - mu) / sd + scale.linkOffset() + scale.linkUnknownOffset() * w);
      const double pc = normalCdf(ra * (tx - thr - mu) / c + rc), praw = normalCdf((tx - thr - mu) / c);
      brier += (pr - y) * (pr - y);
      brier_c += (pc - y) * (pc - y);
      brier_raw += (praw - y) * (praw - y);
      if (s.t_s - samples.front().t_s < 600.0) {
        ++n_first;
        brier_first += (pr - y) * (pr - y);
      }
      if (pr >= 0.9) {
        ++n_hi;
        up_hi += y;
      }
      if (pr <= 0.1) {
        ++n_lo;
        up_lo += y;
      }
      {
        const double zc = std::clamp((tx - thr - mu) / c, -10.0, 10.0);
        const double g = normalCdf(ra * zc + rc) - y;
        ra = std::clamp(ra - step * g * zc, 0.1, 10.0);
        rc = std::clamp(rc - step * g, -10.0, 10.0);
      }
      const double q = std::clamp(pr, 1e-6, 1 - 1e-6);
      log_loss += y > 0 ? -std::log(q) : -std::log(1 - q);
      const std::size_t b = std::size_t(std::min(9, int(pr * 10))), bc = std::size_t(std::min(9, int(pc * 10)));
      ++bn[b];
      bp[b] += pr;
      by[b] += y;
      ++bnc[bc];
      bpc[bc] += pc;
      byc[bc] += y;
      // then the std and the link probability learn from it
      scale.observeLink((tx - thr - mu) / sd, w, y > 0);
      if (!s.augmented) scale.observe(s.features, s.path_loss_db - mu);
    }
    double ece = 0, ece_c = 0;
    for (std::size_t b = 0; b < std::size_t(kReliabilityBins); ++b) {
      ece += std::fabs(bp[b] - by[b]);
      ece_c += std::fabs(bpc[b] - byc[b]);
    }
    const double n = double(samples.size()), nm = double(n_m);
    const Score& got = total.at(name);
    const CalibrationScore& k = got.calibration;
    EXPECT_EQ(got.n, samples.size());
    EXPECT_EQ(got.n_measured, n_m);
    constexpr double tol = 1e-9;
    EXPECT_NEAR(got.mae_db, sum / n, tol);
    EXPECT_NEAR(got.mae_measured_db, sum_m / nm, tol);
    EXPECT_NEAR(k.coverage_50, cov50 / nm, tol);
    EXPECT_NEAR(k.coverage_80, cov80 / nm, tol);
    EXPECT_NEAR(k.coverage_90, cov90 / nm, tol);
    EXPECT_NEAR(k.coverage_90_constant_std, cov90c / nm, tol);
    EXPECT_NEAR(k.interval_width_90_db, width / nm, tol);
    EXPECT_NEAR(k.brier, brier / n, tol);
    EXPECT_NEAR(k.brier_constant_std, brier_c / n, tol);
    EXPECT_NEAR(k.brier_constant_std_raw, brier_raw / n, tol);
    EXPECT_EQ(k.n_p_link_ge_0_9, n_hi);
    EXPECT_EQ(k.n_p_link_le_0_1, n_lo);
    if (n_hi) {
      EXPECT_NEAR(k.up_share_p_link_ge_0_9, up_hi / double(n_hi), tol);
    }
    if (n_lo) {
      EXPECT_NEAR(k.up_share_p_link_le_0_1, up_lo / double(n_lo), tol);
    }
    EXPECT_EQ(k.n_first_600s, n_first);
    EXPECT_NEAR(k.coverage_90_first_600s, cov90_first / double(n_m_first), tol);
    EXPECT_NEAR(k.brier_first_600s, brier_first / double(n_first), tol);
    EXPECT_NEAR(k.log_loss, log_loss / n, tol);
    EXPECT_NEAR(k.ece, ece / n, tol);
    EXPECT_NEAR(k.ece_constant_std, ece_c / n, tol);
    for (std::size_t b = 0; b < std::size_t(kReliabilityBins); ++b) {
      EXPECT_EQ(k.bin_n[b], bn[b]) << b;
      EXPECT_EQ(k.bin_n_constant_std[b], bnc[b]) << b;
    }
    for (std::size_t b = 0; b < 4; ++b) {
      EXPECT_EQ(got.n_by_revisit[b], n_band[b]) << b;
      EXPECT_NEAR(got.mae_by_revisit_db[b], sum_band[b] / double(n_band[b]), tol) << b;
    }
    // the learner's scale learned the same (its models' std now)
    const ResidualScale& learned = l.value()->models()->find(name)->uncertainty();
    EXPECT_EQ(learned.observations(), scale.observations());
    for (const Sample& s : samples) EXPECT_NEAR(learned.stdDb(s.features), scale.stdDb(s.features), 1e-12);
    EXPECT_NEAR(learned.linkSlope(), scale.linkSlope(), 1e-12);
    EXPECT_NEAR(learned.linkOffset(), scale.linkOffset(), 1e-12);
    EXPECT_NEAR(learned.linkUnknownSlope(), scale.linkUnknownSlope(), 1e-12);
    EXPECT_NEAR(learned.linkUnknownOffset(), scale.linkUnknownOffset(), 1e-12);
  }
  // the calibration is not trivial here: some links predicted unlikely, some likely
  const CalibrationScore& k = total.at("nn_all").calibration;
  EXPECT_GT(k.bin_n[0] + k.bin_n[1] + k.bin_n[2], 0u);
  EXPECT_GT(k.bin_n[7] + k.bin_n[8] + k.bin_n[9], 0u);
}

}  // namespace
}  // namespace propeml
