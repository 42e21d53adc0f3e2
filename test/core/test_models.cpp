#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "propeml/models/models.h"
#include "test_util.h"

namespace propeml {
namespace {

/// Synthetic examples over 2..200 m: half visible, not-free lengths,
/// reflection and diffraction terms; path loss from `truth` plus noise.
std::vector<Example> synthetic(const std::function<double(const LinkFeatureSet&)>& truth, double noise_db,
                               std::uint32_t seed, int n = 600) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> logd(std::log10(2.0), std::log10(200.0)), u(0, 1);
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
    f.n_free = int(f.distance_m / 0.5);
    f.reflection_loss_db = -20.0 + 26.0 * u(rng);
    f.max_v = -1.4 + 4.0 * u(rng);
    f.diffraction_loss_db = f.max_v > -0.78 ? 6.9 + 20 * std::log10(std::sqrt((f.max_v - 0.1) * (f.max_v - 0.1) + 1) + f.max_v - 0.1) : 0.0;
    e.path_loss_db = truth(f) + noise(rng);
    ex.push_back(e);
  }
  return ex;
}

double mae(const PathLossModel& m, const std::vector<Example>& ex) {
  double s = 0;
  for (const auto& e : ex) s += std::fabs(m.predict(e.features) - e.path_loss_db);
  return s / double(ex.size());
}

std::unique_ptr<PathLossModel> fitted(const std::string& name, const std::vector<Example>& ex) {
  auto m = makeModel(name);
  EXPECT_TRUE(m) << m.error();
  auto r = m.value()->fit(ex);
  EXPECT_TRUE(r) << r.error();
  return std::move(m.value());
}

TEST(Models, NamesAndUnknownName) {
  ASSERT_EQ(modelNames().size(), 11u);
  for (const auto& n : modelNames()) {
    auto m = makeModel(n);
    ASSERT_TRUE(m) << n;
    EXPECT_EQ(m.value()->name(), n);
    EXPECT_FALSE(m.value()->fitted());
    EXPECT_TRUE(std::isfinite(m.value()->predict(LinkFeatureSet())));  // an untrained prior
  }
  auto bad = makeModel("nn_magic");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().find("unknown model 'nn_magic'"), std::string::npos);
}

TEST(Models, LogDistanceRecoversItsParameters) {
  const auto ex = synthetic([](const LinkFeatureSet& f) { return 35.0 + 10 * 2.7 * f.log10_distance; }, 0.0, 1);
  auto m = fitted("simple_path_loss", ex);
  EXPECT_NEAR(m->parameters().at("pl0_db"), 35.0, 1e-6);
  EXPECT_NEAR(m->parameters().at("eta"), 2.7, 1e-8);
  EXPECT_EQ(m->parameters().at("n"), 600.0);
  EXPECT_LT(mae(*m, ex), 1e-6);
}

TEST(Models, VisibilityFitsTwoLines) {
  const auto ex = synthetic(
      [](const LinkFeatureSet& f) {
        return f.strictly_visible ? 30.0 + 20.0 * f.log10_distance : 45.0 + 35.0 * f.log10_distance;
      },
      0.0, 2);
  auto m = fitted("visibility", ex);
  const auto p = m->parameters();
  EXPECT_NEAR(p.at("pl0_los_db"), 30.0, 1e-6);
  EXPECT_NEAR(p.at("eta_los"), 2.0, 1e-7);
  EXPECT_NEAR(p.at("pl0_nlos_db"), 45.0, 1e-6);
  EXPECT_NEAR(p.at("eta_nlos"), 3.5, 1e-7);
  EXPECT_GT(p.at("n_los"), 200.0);
  // the log-distance model cannot do this
  EXPECT_GT(mae(*fitted("simple_path_loss", ex), ex), 3.0);
}

TEST(Models, ShadowingFindsTheLossPerMetreAndKeepsItNonNegative) {
  const auto ex = synthetic(
      [](const LinkFeatureSet& f) { return 40.0 + 18.0 * f.log10_distance + 0.43 * f.not_free_length_m; }, 0.5, 3);
  auto m = fitted("shadowing_heuristic", ex);
  EXPECT_NEAR(m->parameters().at("alpha_db_per_m"), 0.43, 0.02);
  EXPECT_NEAR(m->parameters().at("eta"), 1.8, 0.05);
  // a gain per metre of rock is not physical: bounded at 0
  const auto neg = synthetic(
      [](const LinkFeatureSet& f) { return 40.0 + 18.0 * f.log10_distance - 0.5 * f.not_free_length_m; }, 0.0, 4);
  EXPECT_GE(fitted("shadowing_heuristic", neg)->parameters().at("alpha_db_per_m"), 0.0);
}

TEST(Models, TwoRayKnifeEdgeAndReflectionDiffractionUseTheirTerms) {
  const auto two = synthetic(
      [](const LinkFeatureSet& f) { return 38.0 + 21.0 * f.log10_distance - f.reflection_loss_db; }, 0.0, 5);
  auto tr = fitted("two_ray", two);
  EXPECT_NEAR(tr->parameters().at("eta"), 2.1, 1e-7);
  EXPECT_LT(mae(*tr, two), 1e-6);

  const auto ke = synthetic(
      [](const LinkFeatureSet& f) { return 38.0 + 21.0 * f.log10_distance + f.diffraction_loss_db; }, 0.0, 6);
  auto k = fitted("knife_edge", ke);
  EXPECT_NEAR(k->parameters().at("pl0_db"), 38.0, 1e-6);
  EXPECT_LT(mae(*k, ke), 1e-6);

  const auto rd = synthetic(
      [](const LinkFeatureSet& f) {
        const double line = 38.0 + 21.0 * f.log10_distance;
        return f.max_v <= -0.8 ? line - f.reflection_loss_db
                               : line - std::min(f.reflection_loss_db, 0.0) + f.diffraction_loss_db;
      },
      0.0, 7);
  auto r = fitted("reflection_diffraction", rd);
  EXPECT_LT(mae(*r, rd), 1e-6);
  EXPECT_GT(mae(*fitted("knife_edge", rd), rd), 1.0);
}

TEST(Models, MlpsLearnAndDifferFromTheLine) {
  const auto ex = synthetic(
      [](const LinkFeatureSet& f) {
        return 35.0 + 22.0 * f.log10_distance + (f.strictly_visible ? 0.0 : 12.0) + 0.3 * f.diffraction_loss_db;
      },
      1.0, 8, 3000);
  const double line = mae(*fitted("simple_path_loss", ex), ex);
  for (const char* n : {"nn_vis", "nn_all"}) {
    auto m = fitted(n, ex);
    EXPECT_TRUE(m->fitted());
    EXPECT_LT(mae(*m, ex), 0.5 * line) << n;
  }
}

TEST(Models, SaveLoadRoundTripForEveryModel) {
  const auto ex = synthetic([](const LinkFeatureSet& f) { return 35.0 + 25.0 * f.log10_distance; }, 2.0, 9);
  const auto tmp = test::tempDir();
  const std::string& dir = tmp.path();
  for (const auto& n : modelNames()) {
    auto m = fitted(n, ex);
    const std::string path = dir + "/" + n + ".txt";
    ASSERT_EQ(m->save(path).error(), "") << n;
    auto l = loadModel(path);
    ASSERT_TRUE(l) << l.error();
    EXPECT_EQ(l.value()->name(), n);
    EXPECT_TRUE(l.value()->fitted());
    for (std::size_t i = 0; i < ex.size(); i += 37) {
      EXPECT_NEAR(l.value()->predict(ex[i].features), m->predict(ex[i].features), 1e-9) << n;
    }
  }
  {
    std::ofstream(dir + "/junk.txt") << "propeml-model/1\nmodel visibility\nfitted 1\nline 3 1 2\n";
  }
  auto junk = loadModel(dir + "/junk.txt");
  ASSERT_FALSE(junk);
  EXPECT_NE(junk.error().find("junk.txt"), std::string::npos);
  {
    std::ofstream(dir + "/who.txt") << "propeml-model/1\nmodel nn_magic\n";
  }
  EXPECT_FALSE(loadModel(dir + "/who.txt"));
  EXPECT_FALSE(loadModel(dir + "/none.txt"));
}

TEST(Models, AFailedFitLeavesTheModelAsItWas) {
  const auto ex = synthetic([](const LinkFeatureSet& f) { return 35.0 + 25.0 * f.log10_distance; }, 0.0, 10);
  auto m = fitted("simple_path_loss", ex);
  const double before = m->predict(ex[0].features);
  EXPECT_FALSE(m->fit({}));
  EXPECT_FALSE(m->fit({ex[0]}));
  EXPECT_EQ(m->predict(ex[0].features), before);
  auto nn = fitted("nn_vox", ex);
  const double nn_before = nn->predict(ex[0].features);
  Example bad = ex[0];
  bad.path_loss_db = std::nan("");
  EXPECT_FALSE(nn->update({bad}, {bad}, 10));
  EXPECT_EQ(nn->predict(ex[0].features), nn_before);
}

TEST(Models, TheRevisionChangesWithWhatThePredictionsReadAndACloneKeepsIt) {
  const auto ex = synthetic([](const LinkFeatureSet& f) { return 35.0 + 25.0 * f.log10_distance; }, 1.0, 14, 200);
  for (const char* n : {"simple_path_loss", "nn_vis"}) {
    auto made = makeModel(n);
    ASSERT_TRUE(made);
    PathLossModel& m = *made.value();
    std::uint64_t r = m.revision();
    EXPECT_NE(r, 0u) << n;
    ASSERT_TRUE(m.fit(ex)) << n;
    EXPECT_NE(m.revision(), r) << n;
    r = m.revision();
    const std::unique_ptr<PathLossModel> copy = m.clone();
    EXPECT_EQ(copy->revision(), r) << n;  // the same predictions
    EXPECT_EQ(copy->predictDistribution(ex[0].features).std_db, m.predictDistribution(ex[0].features).std_db);
    Example e = ex[1];
    e.tx_power_dbm = 20.0;
    e.path_loss_db += 15.0;  // a surprise: the std widens
    m.calibrateOnline(e);
    EXPECT_NE(m.revision(), r) << n;
    EXPECT_EQ(copy->revision(), r) << n;  // the copy did not change
    EXPECT_NE(copy->predictDistribution(e.features).std_db, m.predictDistribution(e.features).std_db) << n;
    r = m.revision();
    ASSERT_TRUE(m.update({ex.begin(), ex.begin() + 40}, ex, 2)) << n;
    EXPECT_NE(m.revision(), r) << n;
    r = m.revision();
    (void)m.mutableUncertainty();  // whoever asks for it may change it
    EXPECT_NE(m.revision(), r) << n;
    r = m.revision();
    (void)m.uncertainty();
    (void)m.predictDistribution(ex[0].features);
    EXPECT_EQ(m.revision(), r) << n;
    auto other = makeModel(n);
    ASSERT_TRUE(other);
    EXPECT_NE(other.value()->revision(), m.revision()) << n;
  }
}

TEST(Models, APredictionFromItsPartsIsTheSameAndEachPartHasItsOwnRevision) {
  const auto ex = synthetic([](const LinkFeatureSet& f) { return 35.0 + 25.0 * f.log10_distance; }, 1.0, 14, 200);
  auto far = synthetic([](const LinkFeatureSet& f) { return 60.0 + 35.0 * f.log10_distance; }, 1.0, 15, 60);
  for (Example& e : far) e.features.n_occupied += 25;  // unlike any training link: a novelty term
  for (const char* n : {"simple_path_loss", "nn_vis"}) {
    auto made = makeModel(n);
    ASSERT_TRUE(made);
    PathLossModel& m = *made.value();
    ASSERT_TRUE(m.fit(ex)) << n;
    ASSERT_GT(m.uncertainty().noveltyReferences(), 0u) << n;
    auto samePrediction = [&](const LinkFeatureSet& f, const PathLossModel::PredictionParts& parts) {
      const Prediction a = m.predictDistribution(f), b = m.predictDistribution(f, parts);
      EXPECT_EQ(a.mean_db, b.mean_db) << n;
      EXPECT_EQ(a.std_db, b.std_db) << n;
      EXPECT_EQ(a.linkProbability(20.0, -85.0), b.linkProbability(20.0, -85.0)) << n;
    };
    std::size_t novel = 0;  // links whose std has a novelty term (else the second part is not tested)
    for (const auto& set : {ex, far}) {
      for (const Example& e : set) {
        samePrediction(e.features, m.predictionParts(e.features));
        novel += m.predictionParts(e.features).novelty_past > 0;
      }
    }
    EXPECT_GT(novel, 10u) << n;

    const LinkFeatureSet f = far[3].features;
    const PathLossModel::PredictionParts parts = m.predictionParts(f);
    const std::uint64_t mean = m.meanRevision(), novelty = m.uncertainty().noveltyRevision();
    EXPECT_NE(mean, 0u);
    EXPECT_NE(novelty, 0u);
    // the link recalibration and the std's online factors: neither part changes
    for (int k = 0; k < 30; ++k) m.mutableUncertainty().observeLink(2.0, 0.5, false);
    EXPECT_EQ(m.meanRevision(), mean) << n;
    EXPECT_EQ(m.uncertainty().noveltyRevision(), novelty) << n;
    samePrediction(f, parts);
    // an example the reservoir takes (fewer than 400 references): the novelty term's revision
    ASSERT_LT(m.uncertainty().noveltyReferences(), ResidualScale::kNoveltyReferences);
    Example e = far[0];
    e.tx_power_dbm = 20.0;
    m.calibrateOnline(e);
    EXPECT_EQ(m.meanRevision(), mean) << n;
    EXPECT_NE(m.uncertainty().noveltyRevision(), novelty) << n;
    EXPECT_EQ(m.clone()->meanRevision(), m.meanRevision()) << n;
    EXPECT_EQ(m.clone()->uncertainty().noveltyRevision(), m.uncertainty().noveltyRevision()) << n;
    // new params: the novelty term's revision
    const std::uint64_t before_params = m.uncertainty().noveltyRevision();
    UncertaintyParams up = m.uncertainty().params();
    up.novelty_free = 0.25;
    m.mutableUncertainty().setParams(up);
    EXPECT_NE(m.uncertainty().noveltyRevision(), before_params) << n;
    // a fit: the mean's
    ASSERT_TRUE(m.fit(far)) << n;
    EXPECT_NE(m.meanRevision(), mean) << n;
  }
}

TEST(Models, AnUpdateTheGuardKeptKeepsTheMeansRevision) {
  const auto ex = synthetic([](const LinkFeatureSet& f) { return 35.0 + 25.0 * f.log10_distance; }, 0.5, 16, 400);
  auto m = fitted("nn_vox", ex);
  // the same function again: the guard finds no update that beats the model by 0.3 dB
  const auto same = synthetic([](const LinkFeatureSet& f) { return 35.0 + 25.0 * f.log10_distance; }, 0.5, 17, 80);
  const double before = m->predict(same[0].features);
  const std::uint64_t mean = m->meanRevision(), whole = m->revision();
  const Expected<bool> kept = m->update(same, ex, 3);
  ASSERT_TRUE(kept) << kept.error();
  ASSERT_FALSE(kept.value()) << "the guard applied the update: the test needs one it keeps";
  EXPECT_EQ(m->predict(same[0].features), before);
  EXPECT_EQ(m->meanRevision(), mean);
  EXPECT_NE(m->revision(), whole);
  // a new environment: applied, a new mean
  const auto other = synthetic([](const LinkFeatureSet& f) { return 55.0 + 35.0 * f.log10_distance; }, 0.5, 18, 200);
  const Expected<bool> applied = m->update(other, other, 10);
  ASSERT_TRUE(applied) << applied.error();
  ASSERT_TRUE(applied.value());
  EXPECT_NE(m->meanRevision(), mean);
}

TEST(Models, OnlineUpdateAdaptsToANewEnvironment) {
  const auto old_env = synthetic([](const LinkFeatureSet& f) { return 35.0 + 25.0 * f.log10_distance; }, 1.0, 11, 2000);
  const auto new_env = synthetic([](const LinkFeatureSet& f) { return 50.0 + 30.0 * f.log10_distance; }, 1.0, 12, 400);
  for (const char* n : {"simple_path_loss", "nn_vox"}) {
    auto m = fitted(n, old_env);
    const double before = mae(*m, new_env);
    ASSERT_TRUE(m->update(new_env, new_env, 10)) << n;
    EXPECT_LT(mae(*m, new_env), 0.5 * before) << n;
  }
}

TEST(Models, AnUntrainedMlpIsFittedOnEverythingAtItsFirstUpdate) {
  const auto env = synthetic([](const LinkFeatureSet& f) { return 50.0 + 30.0 * f.log10_distance; }, 1.0, 13, 400);
  const std::vector<Example> recent(env.begin() + 350, env.end());
  auto m = makeModel("nn_vox");
  ASSERT_TRUE(m);
  ASSERT_FALSE(m.value()->fitted());
  ASSERT_TRUE(m.value()->update(recent, env, 10));
  EXPECT_TRUE(m.value()->fitted());
  // as good as a full offline fit on the same data, not 10 epochs from random weights
  auto offline = fitted("nn_vox", env);
  EXPECT_LT(mae(*m.value(), env), 1.5 * mae(*offline, env) + 0.5);
  EXPECT_LT(mae(*m.value(), env), 3.0);
}

}  // namespace
}  // namespace propeml
