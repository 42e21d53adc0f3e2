// The guarded online update of the MLPs (Mlp::updateOnline, the MLP models'
// PathLossModel::update): it must not make a model that already fits worse,
// and must still adapt when the environment changes.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <random>

#include "propeml/models/mlp.h"
#include "propeml/models/models.h"
#include "propeml/learning/online_learner.h"

namespace propeml {
namespace {

using Truth = std::function<double(const LinkFeatureSet&)>;

/// Links with log10 distance in [lo, hi] (half visible, not-free lengths,
/// occupied voxels, reflection and diffraction terms); path loss from
/// `truth` plus Gaussian noise.
std::vector<Example> links(const Truth& truth, double noise_db, std::uint32_t seed, int n, double lo = std::log10(2.0),
                           double hi = std::log10(200.0)) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> logd(lo, hi), u(0, 1);
  std::normal_distribution<double> noise(0, noise_db);
  std::vector<Example> ex;
  for (int i = 0; i < n; ++i) {
    Example e;
    LinkFeatureSet& f = e.features;
    f.log10_distance = logd(rng);
    f.distance_m = std::pow(10.0, f.log10_distance);
    f.strictly_visible = u(rng) < 0.5;
    f.strictly_not_visible = !f.strictly_visible && u(rng) < 0.7;
    f.not_free_length_m = f.strictly_visible ? 0.0 : 30.0 * u(rng);
    f.n_occupied = f.strictly_not_visible ? 1 + int(5 * u(rng)) : 0;
    f.n_maybe = f.strictly_visible ? 0 : int(3 * u(rng));
    f.n_free = int(f.distance_m / 0.5);
    f.reflection_loss_db = -20.0 + 26.0 * u(rng);
    f.max_v = -1.4 + 4.0 * u(rng);
    f.diffraction_loss_db =
        f.max_v > -0.78 ? 6.9 + 20 * std::log10(std::sqrt((f.max_v - 0.1) * (f.max_v - 0.1) + 1) + f.max_v - 0.1)
                        : 0.0;
    e.path_loss_db = truth(f) + (noise_db > 0 ? noise(rng) : 0.0);
    ex.push_back(e);
  }
  return ex;
}

double mae(const PathLossModel& m, const std::vector<Example>& ex) {
  double s = 0;
  for (const auto& e : ex) s += std::fabs(m.predict(e.features) - e.path_loss_db);
  return s / double(ex.size());
}

const Truth kEnvironment = [](const LinkFeatureSet& f) {
  return 35.0 + 22.0 * f.log10_distance + (f.strictly_visible ? 0.0 : 12.0) + 0.3 * f.diffraction_loss_db;
};
/// Another environment: more loss, growing with distance.
const Truth kShifted = [](const LinkFeatureSet& f) { return kEnvironment(f) + 6.0 + 5.0 * f.log10_distance; };

const char* const kMlps[] = {"nn_vis", "nn_vox", "nn_ref", "nn_diff", "nn_all"};

std::unique_ptr<PathLossModel> fittedMlp(const std::string& name, const std::vector<Example>& ex,
                                         const MlpParams& p = MlpParams()) {
  auto m = makeModel(name, p);
  EXPECT_TRUE(m) << m.error();
  auto r = m.value()->fit(ex);
  EXPECT_TRUE(r) << r.error();
  return std::move(m.value());
}

/// Six online updates of 400 noisy examples each, as a mission feeds them
/// (`all` grows, `recent` is the last period): from the whole distance range,
/// or (`local`) each from one part of it, a robot exploring one area at a time.
template <typename Fn>
void streamUpdates(PathLossModel& m, const Truth& truth, std::uint32_t seed, int epochs, bool local, Fn after_each) {
  std::vector<Example> all;
  for (int k = 0; k < 6; ++k) {
    const double lo = std::log10(2.0) + (local ? 0.3 * k : 0.0);
    const double hi = local ? lo + 0.5 : std::log10(200.0);
    const auto recent = links(truth, 2.0, seed + std::uint32_t(k), 400, lo, hi);
    all.insert(all.end(), recent.begin(), recent.end());
    ASSERT_TRUE(m.update(recent, all, epochs)) << m.name();
    after_each(k);
  }
}

/// The unguarded rule before: every update trains all its epochs on the recent examples.
MlpParams unguarded() {
  MlpParams p;
  p.online_holdout_fraction = 0.0;
  p.online_rehearsal = 0.0;
  return p;
}

TEST(OnlineUpdate, AnMlpThatFitsIsNotMadeWorseByMoreDataOfTheSameEnvironment) {
  const auto train = links(kEnvironment, 2.0, 21, 3000);
  const auto clean = links(kEnvironment, 0.0, 22, 2000);  // test set without noise
  for (const char* n : kMlps) {
    auto m = fittedMlp(n, train);
    const double before = mae(*m, clean);
    streamUpdates(*m, kEnvironment, 100, 100, false, [&](int k) {
      EXPECT_LE(mae(*m, clean), before + 1e-12) << n << " after update " << k;
    });
  }
}

TEST(OnlineUpdate, WithoutTheGuardTheSameUpdatesMakeMostMlpsWorse) {
  // What the guard is for: the same stream with the rule before it (10 epochs, unconditionally).
  const auto train = links(kEnvironment, 2.0, 21, 3000);
  const auto clean = links(kEnvironment, 0.0, 22, 2000);
  int worse = 0;
  for (const char* n : kMlps) {
    auto m = fittedMlp(n, train, unguarded());
    const double before = mae(*m, clean);
    streamUpdates(*m, kEnvironment, 100, 10, false, [](int) {});
    worse += mae(*m, clean) > before ? 1 : 0;
  }
  EXPECT_GE(worse, 3);
}

TEST(OnlineUpdate, AnMlpAdaptsWhenTheEnvironmentChanges) {
  const auto train = links(kEnvironment, 2.0, 31, 3000);
  const auto clean = links(kShifted, 0.0, 32, 2000);
  for (const char* n : kMlps) {
    auto m = fittedMlp(n, train);
    const double before = mae(*m, clean);
    const auto recent = links(kShifted, 2.0, 33, 600);
    auto r = m->update(recent, recent, 100);
    ASSERT_TRUE(r) << n << ": " << r.error();
    EXPECT_TRUE(r.value()) << n << ": the update was not applied";
    EXPECT_LT(mae(*m, clean), 0.5 * before) << n;
  }
}

TEST(OnlineUpdate, RehearsalKeepsTheAreasTheMissionSawBefore) {
  // Area by area, with a permissive guard: the updates fit each new area;
  // without older examples they forget the areas before it.
  const auto train = links(kEnvironment, 2.0, 21, 3000);
  const auto clean = links(kEnvironment, 0.0, 22, 2000);
  for (const char* n : {"nn_vis", "nn_vox", "nn_all"}) {
    double end[2] = {0, 0};
    for (int rehearse = 0; rehearse < 2; ++rehearse) {
      MlpParams p;
      p.online_min_gain_db = 0.0;
      p.online_rehearsal = rehearse;
      auto m = fittedMlp(n, train, p);
      streamUpdates(*m, kEnvironment, 100, 100, true, [](int) {});
      end[rehearse] = mae(*m, clean);
    }
    EXPECT_LT(end[1], end[0]) << n;
  }
}

TEST(OnlineUpdate, TheNodesLearnerUsesTheGuard) {
  auto l = OnlineLearner::create(LearningParams());
  ASSERT_TRUE(l);
  OnlineLearner& learner = *l.value();
  double t = 0.0;
  auto feed = [&](const Truth& truth, std::uint32_t seed) {  // one minute, 10 samples/s
    std::vector<Sample> minute;
    for (const Example& e : links(truth, 2.0, seed, 600)) {
      Sample s;
      s.t_s = t;
      t += 0.1;
      s.features = e.features;
      s.path_loss_db = e.path_loss_db;
      learner.addSample(s);
      minute.push_back(s);
    }
    return minute;
  };
  auto cleanMae = [&](const std::string& name, const std::vector<Sample>& ss) {
    const auto models = learner.models();
    double sum = 0;
    for (const Sample& s : ss) sum += std::fabs(models->find(name)->predict(s.features) - s.path_loss_db);
    return sum / double(ss.size());
  };
  std::vector<Sample> clean;  // the first environment, without noise
  for (const Example& e : links(kEnvironment, 0.0, 52, 1000)) {
    Sample s;
    s.features = e.features;
    s.path_loss_db = e.path_loss_db;
    clean.push_back(s);
  }
  feed(kEnvironment, 51);
  UpdateReport rep = learner.update();  // untrained MLPs: full fits
  ASSERT_TRUE(rep.ran);
  EXPECT_TRUE(rep.errors.empty());
  EXPECT_TRUE(rep.kept.empty());
  // Another minute of the same environment: an MLP is kept exactly as it
  // was, or (if one minute was too little to fit it) it gets better.
  std::map<std::string, double> fitted;
  for (const char* n : kMlps) fitted[n] = cleanMae(n, clean);
  feed(kEnvironment, 53);
  rep = learner.update();
  ASSERT_TRUE(rep.ran);
  EXPECT_FALSE(rep.kept.empty());
  for (const char* n : kMlps) {
    const bool kept = std::find(rep.kept.begin(), rep.kept.end(), n) != rep.kept.end();
    if (kept) {
      EXPECT_EQ(cleanMae(n, clean), fitted[n]) << n;
    } else {
      EXPECT_LT(cleanMae(n, clean), fitted[n]) << n;
    }
  }
  // a changed environment: every MLP adapts
  const auto shifted = feed(kShifted, 54);
  std::map<std::string, double> before;
  for (const char* n : kMlps) before[n] = cleanMae(n, shifted);
  rep = learner.update();
  ASSERT_TRUE(rep.ran);
  EXPECT_TRUE(rep.kept.empty());
  for (const char* n : kMlps) EXPECT_LT(cleanMae(n, shifted), 0.7 * before[n]) << n;
}

// --- Mlp::updateOnline itself

/// y = 80 + 3 sin(x0) + x1^2 - 2 x2 (+ shift) on [-2, 2]^3, plus noise.
void knownFunction(int n, std::uint32_t seed, double shift, double noise_db, Eigen::MatrixXd& X, Eigen::VectorXd& y) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-2, 2);
  std::normal_distribution<double> noise(0, noise_db);
  X.resize(3, n);
  y.resize(n);
  for (int i = 0; i < n; ++i) {
    X.col(i) << u(rng), u(rng), u(rng);
    y(i) = 80.0 + 3 * std::sin(X(0, i)) + X(1, i) * X(1, i) - 2 * X(2, i) + shift + (noise_db > 0 ? noise(rng) : 0.0);
  }
}

TEST(MlpOnline, ARejectedUpdateLeavesTheModelExactlyAsItWas) {
  Eigen::MatrixXd X, X2;
  Eigen::VectorXd y, y2;
  knownFunction(2000, 41, 0.0, 0.5, X, y);
  MlpParams p;
  p.hidden = 32;
  p.max_epochs = 300;
  Mlp m(3, p);
  ASSERT_TRUE(m.train(X, y));
  knownFunction(400, 42, 0.0, 3.0, X2, y2);  // the same function, much noisier
  const Mlp::Vector before = m.parameters();
  auto r = m.updateOnline(X2, y2, 100);
  ASSERT_TRUE(r) << r.error();
  EXPECT_FALSE(r->accepted);
  EXPECT_EQ(r->epochs, 0);
  EXPECT_EQ(r->n_holdout, 100u);
  EXPECT_EQ(r->n_train, 300u);
  EXPECT_LE(r->holdout_mae_after, r->holdout_mae_before);
  EXPECT_GT(r->holdout_mae_after, r->holdout_mae_before - p.online_min_gain_db);
  EXPECT_EQ(m.parameters(), before);
}

TEST(MlpOnline, AnAcceptedUpdateChoosesItsEpochsAndUsesEveryExample) {
  Eigen::MatrixXd X, X2;
  Eigen::VectorXd y, y2;
  knownFunction(1000, 43, 0.0, 0.0, X, y);
  MlpParams p;
  p.max_epochs = 60;
  Mlp m(3, p);
  ASSERT_TRUE(m.train(X, y));
  knownFunction(300, 44, 6.0, 0.0, X2, y2);  // a new environment: 6 dB more loss
  const double before = (m.predict(X2) - y2).cwiseAbs().mean();
  Mlp same = m;
  auto r = m.updateOnline(X2, y2, 40);
  ASSERT_TRUE(r) << r.error();
  EXPECT_TRUE(r->accepted);
  EXPECT_GE(r->epochs, 1);
  EXPECT_LE(r->epochs, 40);
  EXPECT_LT(r->holdout_mae_after, r->holdout_mae_before - p.online_min_gain_db);
  EXPECT_LT((m.predict(X2) - y2).cwiseAbs().mean(), 0.6 * before);
  // the applied update is that many epochs of trainOnline on all the examples
  ASSERT_TRUE(same.trainOnline(X2, y2, r->epochs));
  EXPECT_EQ(m.parameters(), same.parameters());
}

TEST(MlpOnline, WithoutAHoldOutEveryUpdateIsApplied) {
  Eigen::MatrixXd X, X2;
  Eigen::VectorXd y, y2;
  knownFunction(1000, 45, 0.0, 0.5, X, y);
  knownFunction(200, 46, 0.0, 3.0, X2, y2);
  MlpParams p;
  p.max_epochs = 30;
  p.online_holdout_fraction = 0.0;
  Mlp m(3, p);
  ASSERT_TRUE(m.train(X, y));
  Mlp plain = m;
  auto r = m.updateOnline(X2, y2, 10);
  ASSERT_TRUE(r) << r.error();
  EXPECT_TRUE(r->accepted);
  EXPECT_EQ(r->epochs, 10);
  EXPECT_EQ(r->n_holdout, 0u);
  ASSERT_TRUE(plain.trainOnline(X2, y2, 10));
  EXPECT_EQ(m.parameters(), plain.parameters());
}

TEST(MlpOnline, TooFewExamplesToJudgeChangeNothingAndBadInputIsAnError) {
  Eigen::MatrixXd X;
  Eigen::VectorXd y;
  knownFunction(500, 47, 0.0, 0.5, X, y);
  MlpParams p;
  p.max_epochs = 20;
  Mlp m(3, p);
  ASSERT_TRUE(m.train(X, y));
  const Mlp::Vector before = m.parameters();
  auto r = m.updateOnline(X.leftCols(1), y.head(1), 10);  // one example: all of it would be held back
  ASSERT_TRUE(r);
  EXPECT_FALSE(r->accepted);
  EXPECT_EQ(m.parameters(), before);
  EXPECT_FALSE(m.updateOnline(X, y, 0));
  Eigen::VectorXd bad = y;
  bad(3) = std::nan("");
  EXPECT_FALSE(m.updateOnline(X, bad, 10));
  EXPECT_EQ(m.parameters(), before);
}

TEST(MlpOnline, BadGuardParametersNameTheirKey) {
  auto key = [](MlpParams p) {
    try {
      p.validate();
    } catch (const ParamError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  MlpParams p;
  p.online_holdout_fraction = 0.95;
  EXPECT_NE(key(p).find("mlp.online_holdout_fraction"), std::string::npos) << key(p);
  p = MlpParams();
  p.online_min_gain_db = -0.1;
  EXPECT_NE(key(p).find("mlp.online_min_gain_db"), std::string::npos) << key(p);
  p = MlpParams();
  p.online_rehearsal = std::nan("");
  EXPECT_NE(key(p).find("mlp.online_rehearsal"), std::string::npos) << key(p);
  EXPECT_EQ(key(MlpParams()), "");
}

}  // namespace
}  // namespace propeml
