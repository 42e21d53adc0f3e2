// The predictive distribution: Prediction, ResidualScale (offline scale +
// adaptive conformal inference), its file form, the calibration scores and
// the revisit bands of the evaluation.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>

#include "propeml/learning/evaluation.h"
#include "propeml/learning/online_learner.h"
#include "propeml/models/prediction.h"

namespace propeml {
namespace {

/// A log-distance environment (PL = 40 + 25 log10 d) with Gaussian noise
/// of `sigma_db` (a function of the index: drift), half the links visible.
std::vector<Example> noisy(int n, std::uint32_t seed, const std::function<double(int)>& sigma_db) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> logd(std::log10(2.0), std::log10(150.0)), u(0.0, 1.0);
  std::normal_distribution<double> z(0.0, 1.0);
  std::vector<Example> out;
  for (int i = 0; i < n; ++i) {
    Example e;
    LinkFeatureSet& f = e.features;
    f.log10_distance = logd(rng);
    f.distance_m = std::pow(10.0, f.log10_distance);
    f.strictly_visible = u(rng) < 0.5;
    f.strictly_not_visible = !f.strictly_visible;
    f.n_free = int(f.distance_m / 0.5);
    e.path_loss_db = 40.0 + 25.0 * f.log10_distance + sigma_db(i) * z(rng);
    out.push_back(e);
  }
  return out;
}

double coverage(const PathLossModel& m, const std::vector<Example>& ex, double level, std::size_t from = 0) {
  std::size_t in = 0, n = 0;
  for (std::size_t i = from; i < ex.size(); ++i) {
    const auto iv = m.predictDistribution(ex[i].features).interval(level);
    in += ex[i].path_loss_db >= iv[0] && ex[i].path_loss_db <= iv[1];
    ++n;
  }
  return double(in) / double(n);
}

TEST(Prediction, QuantilesIntervalsAndLinkProbability) {
  EXPECT_NEAR(normalCdf(0.0), 0.5, 1e-15);
  EXPECT_NEAR(normalCdf(1.6448536269514722), 0.95, 1e-12);
  EXPECT_NEAR(normalQuantile(0.975), 1.959963984540054, 1e-9);
  EXPECT_NEAR(normalQuantile(normalCdf(-2.3)), -2.3, 1e-9);
  EXPECT_TRUE(std::isfinite(normalQuantile(0.0)));  // clamped, not -inf
  EXPECT_TRUE(std::isfinite(normalQuantile(1.0)));
  const Prediction p{100.0, 10.0};
  EXPECT_NEAR(p.quantile(0.5), 100.0, 1e-12);
  const auto iv = p.interval(0.9);
  EXPECT_NEAR(iv[0], 100.0 - 16.448536269514722, 1e-9);
  EXPECT_NEAR(iv[1], 100.0 + 16.448536269514722, 1e-9);
  const auto rss = p.rssInterval(20.0, 0.8);  // RSS = 20 - PL: -80 +- 12.8
  EXPECT_NEAR(rss[0], -80.0 - 12.815515655446, 1e-6);
  EXPECT_NEAR(rss[1], -80.0 + 12.815515655446, 1e-6);
  // P(20 - PL >= -85) = P(PL <= 105) = Phi(0.5)
  EXPECT_NEAR(p.linkProbability(20.0, -85.0), 0.6914624612740131, 1e-9);
  EXPECT_NEAR(p.linkProbability(20.0, -80.0), 0.5, 1e-12);
  EXPECT_LT(p.linkProbability(20.0, -20.0), 1e-9);
  EXPECT_GT(p.linkProbability(20.0, -200.0), 1.0 - 1e-9);
}

TEST(UncertaintyParams, BadValuesNameTheirKey) {
  auto message = [](UncertaintyParams p) {
    try {
      p.validate();
    } catch (const ParamError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(message(UncertaintyParams()), "");
  UncertaintyParams p;
  p.prior_std_db = 0.0;
  EXPECT_NE(message(p).find("uncertainty.prior_std_db"), std::string::npos);
  p = UncertaintyParams();
  p.aci_step_global = -0.1;
  EXPECT_NE(message(p).find("uncertainty.aci_step_global"), std::string::npos);
  p = UncertaintyParams();
  p.min_std_db = NAN;
  EXPECT_NE(message(p).find("uncertainty.min_std_db"), std::string::npos);
  EXPECT_THROW(ResidualScale{p}, ParamError);
  auto m = makeModel("nn_all", MlpParams(), p);
  ASSERT_FALSE(m);
  EXPECT_NE(m.error().find("uncertainty.min_std_db"), std::string::npos);
}

// Known noise: a model fitted on data with Gaussian noise of sigma 4 dB
// predicts std ~4 and its 50/80/90 % intervals hold 50/80/90 % (+-2 points)
// of fresh data; so does an MLP.
TEST(ResidualScale, KnownGaussianNoiseGivesCalibratedIntervals) {
  const auto train = noisy(4000, 1, [](int) { return 4.0; });
  const auto test = noisy(4000, 2, [](int) { return 4.0; });
  for (const char* name : {"simple_path_loss", "visibility", "nn_vis", "nn_all"}) {
    auto m = makeModel(name);
    ASSERT_TRUE(m) << m.error();
    ASSERT_TRUE(m.value()->fit(train));
    const PathLossModel& model = *m.value();
    EXPECT_TRUE(model.uncertainty().fitted()) << name;
    EXPECT_NEAR(model.predictDistribution(test[0].features).std_db, 4.0, 0.5) << name;
    EXPECT_NEAR(model.uncertainty().constantStdDb(), 4.0, 0.4) << name;
    EXPECT_NEAR(coverage(model, test, 0.9), 0.90, 0.02) << name;
    EXPECT_NEAR(coverage(model, test, 0.8), 0.80, 0.02) << name;
    EXPECT_NEAR(coverage(model, test, 0.5), 0.50, 0.02) << name;
  }
}

// Drift: the noise grows from 2 to 6 dB mid-stream (and the mean is fixed):
// the online calibration follows, the constant std does not.
TEST(ResidualScale, OnlineCalibrationFollowsADriftingNoiseScale) {
  const auto train = noisy(3000, 3, [](int) { return 2.0; });
  const int n = 6000;
  const auto stream = noisy(n, 4, [](int i) { return i < n / 2 ? 2.0 : 6.0; });
  auto m = makeModel("simple_path_loss");
  ASSERT_TRUE(m);
  ASSERT_TRUE(m.value()->fit(train));
  PathLossModel& model = *m.value();
  const double constant = model.uncertainty().constantStdDb();
  EXPECT_NEAR(constant, 2.0, 0.2);
  std::size_t in_first = 0, in_second = 0, in_second_constant = 0;
  for (int i = 0; i < n; ++i) {
    const Example& e = stream[std::size_t(i)];
    const Prediction p = model.predictDistribution(e.features);
    const auto iv = p.interval(0.9);
    const bool in = e.path_loss_db >= iv[0] && e.path_loss_db <= iv[1];
    const Prediction c{p.mean_db, constant};
    const auto ivc = c.interval(0.9);
    if (i >= 1000 && i < n / 2) in_first += in;
    if (i >= n / 2 + 1000) {
      in_second += in;
      in_second_constant += e.path_loss_db >= ivc[0] && e.path_loss_db <= ivc[1];
    }
    model.calibrateOnline(e);  // after the prediction: prequential
  }
  const double span_first = n / 2 - 1000, span_second = n / 2 - 1000;
  EXPECT_NEAR(double(in_first) / span_first, 0.90, 0.03);
  EXPECT_NEAR(double(in_second) / span_second, 0.90, 0.03);
  EXPECT_LT(double(in_second_constant) / span_second, 0.50);  // 1.645 * 2 / 6 sigma: ~0.41
  EXPECT_NEAR(model.predictDistribution(stream.back().features).std_db, 6.0, 1.5);
  EXPECT_EQ(model.uncertainty().observations(), std::size_t(n));
  // augmented examples do not calibrate
  Example aug = stream.back();
  aug.augmented = true;
  model.calibrateOnline(aug);
  EXPECT_EQ(model.uncertainty().observations(), std::size_t(n));
}

TEST(ResidualScale, FewOrBadResidualsKeepThePriorAndStdIsAlwaysFinite) {
  ResidualScale s;
  EXPECT_FALSE(s.fitted());
  LinkFeatureSet f;
  f.distance_m = 20.0;
  EXPECT_DOUBLE_EQ(s.stdDb(f), UncertaintyParams().prior_std_db);
  std::vector<Residual> r(5, Residual{f, 3.0});
  s.fitOffline(r);
  EXPECT_FALSE(s.fitted());
  for (int i = 0; i < 100; ++i) r.push_back({f, i % 2 ? NAN : 0.0});  // NaNs skipped, zeros -> min_std
  s.fitOffline(r);
  EXPECT_TRUE(s.fitted());
  EXPECT_GE(s.stdDb(f), UncertaintyParams().min_std_db);
  for (int i = 0; i < 10000; ++i) s.observe(f, 1e6);  // the log scale is bounded
  EXPECT_TRUE(std::isfinite(s.stdDb(f)));
  EXPECT_LE(s.globalLogScale(), UncertaintyParams().max_log_scale);
  s.observe(f, NAN);
  EXPECT_TRUE(std::isfinite(s.stdDb(f)));
}

std::string tempPath(const std::string& name) { return ::testing::TempDir() + "/" + name; }

TEST(ModelFile, TheScaleIsSavedAndOldFilesLoadWithThePrior) {
  const auto train = noisy(2000, 5, [](int) { return 3.0; });
  for (const char* name : {"knife_edge", "nn_diff"}) {
    auto m = makeModel(name);
    ASSERT_TRUE(m);
    ASSERT_TRUE(m.value()->fit(train));
    for (int i = 0; i < 50; ++i) m.value()->calibrateOnline(Example{train[std::size_t(i)].features, 200.0});
    const std::string path = tempPath(std::string(name) + ".model");
    ASSERT_EQ(m.value()->save(path).error(), "");
    auto back = loadModel(path);
    ASSERT_TRUE(back) << back.error();
    for (int i = 0; i < 20; ++i) {
      const auto& f = train[std::size_t(i)].features;
      EXPECT_DOUBLE_EQ(back.value()->predictDistribution(f).std_db, m.value()->predictDistribution(f).std_db);
      EXPECT_DOUBLE_EQ(back.value()->predict(f), m.value()->predict(f));
    }
    EXPECT_EQ(back.value()->uncertainty().observations(), 50u);

    // the same file in the format before the distribution (propeml-model/1, no uncertainty line)
    std::ifstream in(path);
    std::stringstream all;
    all << in.rdbuf();
    std::string text = all.str();
    ASSERT_EQ(text.rfind("propeml-model/2\n", 0), 0u);
    text.replace(0, 15, "propeml-model/1");
    const auto u0 = text.find("uncertainty "), u1 = text.find('\n', u0);
    text.erase(u0, u1 - u0 + 1);
    const std::string old_path = tempPath(std::string(name) + "_v1.model");
    std::ofstream(old_path) << text;
    UncertaintyParams up;
    up.prior_std_db = 7.5;
    auto old = loadModel(old_path, MlpParams(), up);
    ASSERT_TRUE(old) << old.error();
    EXPECT_FALSE(old.value()->uncertainty().fitted());
    EXPECT_DOUBLE_EQ(old.value()->predictDistribution(train[0].features).std_db, 7.5);
    EXPECT_DOUBLE_EQ(old.value()->predict(train[0].features), m.value()->predict(train[0].features));

    // an unknown format is refused naming the file and the formats
    text.replace(0, 15, "propeml-model/9");
    std::ofstream(old_path) << text;
    auto bad = loadModel(old_path);
    ASSERT_FALSE(bad);
    EXPECT_NE(bad.error().find(old_path), std::string::npos);
    EXPECT_NE(bad.error().find("propeml-model/2"), std::string::npos);
  }
}

TEST(ModelFile, ACorruptUncertaintyLineIsRefused) {
  auto m = makeModel("simple_path_loss");
  ASSERT_TRUE(m);
  ASSERT_TRUE(m.value()->fit(noisy(200, 6, [](int) { return 1.0; })));
  const std::string path = tempPath("corrupt_u.model");
  ASSERT_EQ(m.value()->save(path).error(), "");
  std::ifstream in(path);
  std::stringstream all;
  all << in.rdbuf();
  std::string text = all.str();
  const auto u0 = text.find("uncertainty 5 ");
  ASSERT_NE(u0, std::string::npos);
  text.replace(u0, 14, "uncertainty 7 ");
  std::ofstream(path) << text;
  auto bad = loadModel(path);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().find("uncertainty version"), std::string::npos);
}

Sample sampleAt(double pl, double tx_dbm, bool augmented) {
  Sample s;
  s.path_loss_db = pl;
  s.rss_dbm = tx_dbm - pl;
  s.augmented = augmented;
  return s;
}

TEST(Calibration, ScoresOfAHandfulOfSamples) {
  CalibrationAccumulator acc;
  // tx 20 dBm, threshold -85: linked iff PL <= 105
  const Prediction p{100.0, 10.0};  // P(link) = Phi(0.5) = 0.6915; 90 % interval 83.55 .. 116.45
  acc.add(p, 5.0, sampleAt(100.0, 20.0, false), -85.0);  // linked, inside every interval
  acc.add(p, 5.0, sampleAt(112.0, 20.0, false), -85.0);  // lost, inside 80 / 90 only; outside constant 90 (91.8 .. 108.2)
  acc.add(p, 5.0, sampleAt(94.0, 20.0, true), -85.0);    // augmented: lost whatever its PL; no coverage
  const CalibrationScore c = acc.score();
  EXPECT_EQ(acc.n, 3u);
  EXPECT_EQ(acc.n_measured, 2u);
  EXPECT_NEAR(c.coverage_50, 0.5, 1e-12);
  EXPECT_NEAR(c.coverage_80, 1.0, 1e-12);
  EXPECT_NEAR(c.coverage_90, 1.0, 1e-12);
  EXPECT_NEAR(c.coverage_90_constant_std, 0.5, 1e-12);
  EXPECT_NEAR(c.interval_width_90_db, 2 * 16.448536269514722, 1e-9);
  const double q = 0.6914624612740131, qc = normalCdf(1.0);
  EXPECT_NEAR(c.brier, ((q - 1) * (q - 1) + 2 * q * q) / 3, 1e-12);
  EXPECT_NEAR(c.brier_constant_std, ((qc - 1) * (qc - 1) + 2 * qc * qc) / 3, 1e-12);
  EXPECT_NEAR(c.log_loss, -(std::log(q) + 2 * std::log(1 - q)) / 3, 1e-12);
  // one bin (0.6 .. 0.7) holds all three: |3 q - 1| / 3
  EXPECT_EQ(c.bin_n[6], 3u);
  EXPECT_NEAR(c.ece, std::fabs(3 * q - 1) / 3, 1e-12);
  EXPECT_NEAR(c.bin_observed[6], 1.0 / 3.0, 1e-12);
  EXPECT_TRUE(std::isnan(c.bin_observed[0]));
  const CalibrationScore empty = CalibrationAccumulator().score();
  EXPECT_TRUE(std::isnan(empty.brier));
  EXPECT_TRUE(std::isnan(empty.coverage_90));
}

TEST(Calibration, RevisitBandsCountOnlyEarlierPeriodsOfTheSameRadioAtTheSamePlace) {
  auto at = [](double t, const char* tx, Eigen::Vector3d a, const char* rx, Eigen::Vector3d b, bool aug = false) {
    Sample s;
    s.t_s = t;
    s.tx_id = tx;
    s.rx_id = rx;
    s.tx = a;
    s.rx = b;
    s.augmented = aug;
    return s;
  };
  const Eigen::Vector3d base(0, 0, 0);
  std::vector<Sample> s = {
      at(0, "base", base, "r1", {10, 0, 0}),        // never
      at(5, "base", base, "r1", {10, 0, 0}),        // same period as the first: never
      at(61, "r1", {11, 0, 0}, "base", base),       // 1 m from (10, 0, 0) seen with base: 0-2 m
      at(62, "base", base, "r1", {15, 0, 0}),       // 5 m: 2-10 m
      at(63, "base", {3, 0, 0}, "r1", {30, 0, 0}),  // base moved 3 m, r1 never there: never
      at(121, "base", base, "r2", {40, 0, 0}),      // 25 m from (15, 0, 0): > 10 m
      at(122, "relay", {1, 1, 0}, "r9", {0, 0, 0}, true),
      at(190, "relay", {1, 1, 0}, "r9", {0.5, 0, 0}),  // the earlier one was augmented: never
  };
  const std::vector<int> b = revisitBands(s, 60.0);
  EXPECT_EQ(b, (std::vector<int>{3, 3, 0, 1, 3, 2, 3, 3}));
  EXPECT_EQ(revisitBandNames()[2], std::string("gt10m"));
}

// The link probability is recalibrated online: a mean 6 dB too optimistic
// (no std can fix that for the link event) is corrected so that the
// predicted P(link) matches the frequency of links, noise-floor samples
// counting as lost links; with link_step 0 it stays the Gaussian's.
TEST(ResidualScale, LinkProbabilityIsRecalibratedOnline) {
  const auto train = noisy(3000, 8, [](int) { return 4.0; });
  const auto stream0 = noisy(8000, 9, [](int) { return 4.0; });
  for (const double step : {0.03, 0.0}) {
    UncertaintyParams up;
    up.link_step = step;
    up.link_threshold_dbm = -60.0;
    auto m = makeModel("simple_path_loss", MlpParams(), up);
    ASSERT_TRUE(m);
    ASSERT_TRUE(m.value()->fit(train));
    PathLossModel& model = *m.value();
    double sum_p = 0, sum_y = 0;
    for (std::size_t i = 0; i < stream0.size(); ++i) {
      Example e = stream0[i];
      e.path_loss_db += 6.0;  // the new environment is 6 dB worse than the model thinks
      e.tx_power_dbm = 20.0;
      const bool linked = e.tx_power_dbm - e.path_loss_db >= -60.0;
      if (!linked && i % 2 == 0) e.augmented = true;  // half the lost links only as noise-floor samples
      const double p = model.linkProbability(e.features, 20.0, -60.0);
      if (i >= stream0.size() / 2) {
        sum_p += p;
        sum_y += (linked && !e.augmented) ? 1.0 : 0.0;
      }
      model.calibrateOnline(e);
    }
    const double n = double(stream0.size() / 2);
    if (step > 0) {
      EXPECT_NEAR(sum_p / n, sum_y / n, 0.03);
      EXPECT_NE(model.uncertainty().linkOffset(), 0.0);
    } else {
      EXPECT_GT(sum_p / n - sum_y / n, 0.1);  // the Gaussian around a too optimistic mean
      EXPECT_EQ(model.uncertainty().linkSlope(), 1.0);
      EXPECT_EQ(model.uncertainty().linkOffset(), 0.0);
    }
  }
}

// Links whose std is mostly ignorance (unseen space) are lost more often
// than the Gaussian and the known links' (a, c) say: a wide std only pulls
// their p towards Phi(c). The terms for the ignorance share w learn their
// own offset and slope; with link_step_unknown 0 both kinds share one
// recalibration and the links through unseen space stay too optimistic. The
// reference (constant std, w = 0) is stepped the same way and its d, e stay
// 0; the terms are kept by a model file's uncertainty line (version 5).
TEST(ResidualScale, LinksThroughUnseenSpaceGetTheirOwnLinkRecalibration) {
  LinkFeatureSet known, unseen;
  known.distance_m = unseen.distance_m = 40.0;
  known.strictly_not_visible = unseen.strictly_not_visible = true;
  unseen.unknown_length_m = 30.0;  // 1 dB/m: u = 20 dB (the cap), w = 400 / (400 + 64)
  // the probability of a link at the mean's threshold (z = 0), as a prediction gives it
  const auto p0 = [](const ResidualScale& s, const LinkFeatureSet& f) {
    const Prediction pr = s.prediction(100.0, f);
    EXPECT_EQ(pr.std_db, s.stdDb(f));
    return pr.linkProbability(20.0, 20.0 - 100.0);  // margin 0
  };
  std::array<double, 2> brier_unseen{};  // the second half's links through unseen space: with the terms, without
  std::array<double, 2> ref_offset{};
  for (const int k : {0, 1}) {
    SCOPED_TRACE(k);
    UncertaintyParams up;
    up.unknown_std_db_per_m = 1.0;
    up.novelty_std_db = 0.0;
    up.link_step_unknown = k == 0 ? 0.05 : 0.0;
    ResidualScale s(up);  // the prior 8 dB as the learned part
    const double w_known = s.stdParts(known).unknownShare(), w_unseen = s.stdParts(unseen).unknownShare();
    EXPECT_EQ(w_known, 0.0);
    EXPECT_NEAR(w_unseen, 400.0 / 464.0, 1e-12);
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> zd(-2.0, 2.0), ud(0.0, 1.0);
    std::size_t n_unseen = 0;
    const int n = 40000;
    for (int i = 0; i < n; ++i) {
      const bool through_unseen = i % 2 == 1;
      const double z = zd(rng), w = through_unseen ? w_unseen : w_known;
      // known links: the Gaussian is right; links through unseen space: lost far more often
      const double truth = through_unseen ? normalCdf(2.0 * z - 1.0) : normalCdf(z);
      const bool linked = ud(rng) < truth;
      const double p = normalCdf(s.linkSlope(w) * z + s.linkOffset(w));
      if (through_unseen && i >= n / 2) {
        brier_unseen[std::size_t(k)] += (p - (linked ? 1.0 : 0.0)) * (p - (linked ? 1.0 : 0.0));
        ++n_unseen;
      }
      s.observeLink(z, w, linked);
      s.observeReferenceLink(z, linked);
    }
    brier_unseen[std::size_t(k)] /= double(n_unseen);
    // the reference has no ignorance share: the same step of (a, c) only, whatever link_step_unknown
    ref_offset[std::size_t(k)] = s.referencePrediction(100.0).link_offset;
    if (k == 0) {
      EXPECT_NEAR(p0(s, known), 0.5, 0.06);
      EXPECT_LT(p0(s, unseen), 0.3);  // the truth at z = 0: Phi(-1) = 0.16 (w = 1)
      EXPECT_LT(s.linkUnknownOffset(), -0.5);
      EXPECT_GT(s.linkUnknownSlope(), 0.3);
      std::stringstream io;
      s.write(io);
      ResidualScale back(up);
      ASSERT_TRUE(back.read(io));
      EXPECT_EQ(back.linkUnknownOffset(), s.linkUnknownOffset());
      EXPECT_EQ(back.linkUnknownSlope(), s.linkUnknownSlope());
      EXPECT_EQ(back.linkOffset(w_unseen), s.linkOffset(w_unseen));
      EXPECT_EQ(back.linkSlope(w_unseen), s.linkSlope(w_unseen));
    } else {
      EXPECT_EQ(s.linkUnknownOffset(), 0.0);
      EXPECT_EQ(s.linkUnknownSlope(), 0.0);
      EXPECT_NEAR(p0(s, unseen), p0(s, known), 1e-12);  // one recalibration for both
      EXPECT_GT(p0(s, unseen), 0.3);
    }
  }
  EXPECT_LT(brier_unseen[0], brier_unseen[1] - 0.005) << brier_unseen[0] << " " << brier_unseen[1];
  EXPECT_EQ(ref_offset[0], ref_offset[1]);
  // link_step 0: the Gaussian's probability, the ignorance terms included
  UncertaintyParams up;
  up.unknown_std_db_per_m = 1.0;
  up.link_step = 0.0;
  up.link_step_unknown = 0.05;
  ResidualScale g(up);
  const double w = g.stdParts(unseen).unknownShare();
  for (int i = 0; i < 1000; ++i) g.observeLink(0.5, w, false);
  EXPECT_EQ(g.linkUnknownOffset(), 0.0);
  EXPECT_EQ(g.linkUnknownSlope(), 0.0);
  EXPECT_EQ(p0(g, unseen), 0.5);
}

// The node's learner calibrates every model's std with each measured
// sample, without waiting for an update.
TEST(OnlineLearnerCalibration, StdFollowsTheStreamBetweenUpdates) {
  LearningParams lp;
  // no update boundary within the 300 s stream: every sample is scored and
  // calibrates as it comes (one after a due update would wait for it)
  lp.update_period_s = 3600.0;
  auto l = OnlineLearner::create(lp);
  ASSERT_TRUE(l) << l.error();
  // untrained models predict 40 + 20 log10 d; the truth is that plus 2 dB noise
  std::mt19937 rng(7);
  std::normal_distribution<double> z(0.0, 2.0);
  std::uniform_real_distribution<double> logd(0.5, 2.0);
  LinkFeatureSet probe;
  for (int i = 0; i < 3000; ++i) {
    Sample s;
    s.t_s = 0.1 * i;
    s.features.log10_distance = logd(rng);
    s.features.distance_m = std::pow(10.0, s.features.log10_distance);
    s.features.strictly_visible = true;
    s.path_loss_db = 40.0 + 20.0 * s.features.log10_distance + z(rng);
    s.augmented = i % 7 == 0;
    if (i == 0) probe = s.features;
    l.value()->addSample(s);
  }
  EXPECT_EQ(l.value()->numUpdates(), 0u);
  const auto models = l.value()->models();
  for (const auto& m : models->models()) {
    const double sd = m->predictDistribution(probe).std_db;
    EXPECT_GT(sd, 1.4) << m->name();
    EXPECT_LT(sd, 2.8) << m->name();  // from the prior of 8 dB
  }
  const std::size_t n_measured = l.value()->numMeasured();
  EXPECT_EQ(models->find("visibility")->uncertainty().observations(), n_measured);
  // an update keeps the live scales of the conventional models (refit
  // means); the MLPs, fitted from scratch, get their offline scale
  const double before = models->find("simple_path_loss")->predictDistribution(probe).std_db;
  ASSERT_TRUE(l.value()->update().ran);
  const auto updated = l.value()->models();
  EXPECT_EQ(updated->find("simple_path_loss")->uncertainty().observations(), n_measured);
  EXPECT_DOUBLE_EQ(updated->find("simple_path_loss")->predictDistribution(probe).std_db, before);
  EXPECT_TRUE(updated->find("nn_all")->uncertainty().fitted());
  EXPECT_EQ(updated->find("nn_all")->uncertainty().observations(), 0u);
  EXPECT_NEAR(updated->find("nn_all")->predictDistribution(probe).std_db, 2.0, 0.6);
}

}  // namespace
}  // namespace propeml
