#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>

#include "propeml/models/models.h"
#include "propeml/models/model_set.h"
#include "propeml/learning/evaluation.h"
#include "propeml/models/prediction.h"
#include "test_util.h"

namespace propeml {
namespace {

/// The features of a link of length d: clear, or with a share of its line
/// of sight in unknown space (a link through rock no LiDAR saw), or through
/// occupied voxels.
enum class Path { kClear, kUnknown, kOccupied };

LinkFeatureSet link(double d, Path path, double unknown_share = 0.8) {
  LinkFeatureSet f;
  f.distance_m = d;
  f.log10_distance = std::log10(d);
  const int n = std::max(1, int(d / 0.4));
  if (path == Path::kClear) {
    f.n_free = n;
    f.free_length_m = d;
    f.strictly_visible = true;
  } else if (path == Path::kUnknown) {
    f.n_unknown = int(unknown_share * n);
    f.n_free = n - f.n_unknown;
    f.unknown_length_m = unknown_share * d;
    f.free_length_m = d - f.unknown_length_m;
    f.not_free_length_m = f.unknown_length_m;
  } else {
    f.n_occupied = std::max(1, n / 3);
    f.n_free = n - f.n_occupied;
    f.occupied_length_m = d / 3;
    f.free_length_m = d - f.occupied_length_m;
    f.not_free_length_m = f.occupied_length_m;
    f.strictly_not_visible = true;
    f.max_v = 2.0;
    f.diffraction_loss_db = 20.0;
  }
  return f;
}

/// Training examples whose path loss is far below free space (a simulator
/// bug, or a badly scaled log): every model that follows them would predict
/// less loss than physics allows. 2..300 m, some through unknown space.
std::vector<Example> belowFreeSpace(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> logd(std::log10(2.0), std::log10(300.0)), u(0, 1);
  std::normal_distribution<double> noise(0, 1.0);
  std::vector<Example> ex;
  for (int i = 0; i < 400; ++i) {
    const double d = std::pow(10.0, logd(rng));
    const double r = u(rng);
    Example e;
    e.features = link(d, r < 0.4 ? Path::kClear : (r < 0.7 ? Path::kUnknown : Path::kOccupied), u(rng));
    e.path_loss_db = 5.0 + 5.0 * e.features.log10_distance + noise(rng);  // 40-70 dB below free space
    ex.push_back(e);
  }
  return ex;
}

std::vector<double> distances() {
  std::vector<double> d;
  for (double l = std::log10(0.05); l <= std::log10(2000.0) + 1e-12; l += 0.05) d.push_back(std::pow(10.0, l));
  d.push_back(0.05);
  d.push_back(2000.0);
  return d;
}

void expectBounded(const PathLossModel& m, const std::string& what) {
  const UncertaintyParams& p = m.uncertainty().params();
  for (double d : distances()) {
    for (Path path : {Path::kClear, Path::kUnknown, Path::kOccupied}) {
      const LinkFeatureSet f = link(d, path);
      const double bound = freeSpacePathLossDb(d, p.carrier_frequency_hz) - p.max_waveguide_gain_db;
      ASSERT_DOUBLE_EQ(m.lowerBoundDb(f), std::max(0.0, bound));
      const double pl = m.predict(f);
      ASSERT_TRUE(std::isfinite(pl)) << what << " d=" << d;
      ASSERT_GE(pl, bound) << what << " d=" << d << " path " << int(path);
      const Prediction pr = m.predictDistribution(f);
      ASSERT_EQ(pr.mean_db, pl) << what;
      ASSERT_TRUE(std::isfinite(pr.std_db) && pr.std_db > 0) << what;
      // the link probability is that of the bounded mean: with 20 dBm and a
      // -85 dBm threshold a link whose bound exceeds 105 dB is more likely down
      const double pl_link = m.linkProbability(f, 20.0, -85.0);
      ASSERT_DOUBLE_EQ(pl_link, pr.linkProbability(20.0, -85.0)) << what;
      if (bound > 105.0 + 3.0 * pr.std_db) {
        ASSERT_LT(pl_link, 0.01) << what << " d=" << d;
      }
    }
  }
}

TEST(PhysicalBound, IsFreeSpaceMinusTheWaveguideGain) {
  UncertaintyParams p;
  LinkFeatureSet f = link(85.0, Path::kClear);
  // 85 m at 2.4 GHz: 78.64 dB of free-space loss
  EXPECT_NEAR(freeSpacePathLossDb(85.0, 2.4e9), 78.64, 0.01);
  EXPECT_NEAR(freeSpacePathLossDb(1.0, 2.4e9), 40.05, 0.01);
  EXPECT_NEAR(pathLossLowerBoundDb(f, p), 78.64 - 10.0, 0.01);
  p.max_waveguide_gain_db = 4.0;
  p.carrier_frequency_hz = 5.8e9;
  EXPECT_NEAR(pathLossLowerBoundDb(f, p), freeSpacePathLossDb(85.0, 5.8e9) - 4.0, 1e-12);
  EXPECT_NEAR(freeSpacePathLossDb(85.0, 5.8e9) - freeSpacePathLossDb(85.0, 2.4e9), 20 * std::log10(5.8 / 2.4), 1e-9);
  // a passive channel: never below 0 dB; degenerate distances give 0, not NaN
  f.distance_m = 1e-6;
  EXPECT_EQ(pathLossLowerBoundDb(f, p), 0.0);
  for (double d : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    f.distance_m = d;
    EXPECT_EQ(pathLossLowerBoundDb(f, p), 0.0) << d;
  }
}

TEST(PhysicalBound, EveryModelTrainedOrUntrainedPredictsAtLeastTheBound) {
  const auto ex = belowFreeSpace(3);
  ASSERT_EQ(modelNames().size(), 11u);
  MlpParams mlp;
  mlp.max_epochs = 40;
  for (const std::string& name : modelNames()) {
    auto m = makeModel(name, mlp);
    ASSERT_TRUE(m) << m.error();
    expectBounded(*m.value(), name + " untrained");
    ASSERT_EQ(m.value()->fit(ex).error(), "") << name;
    expectBounded(*m.value(), name + " trained");
    // the bound is what holds them: at 300 m the examples say ~17 dB
    EXPECT_GE(m.value()->predict(link(300.0, Path::kClear)), freeSpacePathLossDb(300.0, 2.4e9) - 10.0 - 1e-9);
    // after an online update (and the calibration steps) too
    for (const Example& e : ex) m.value()->calibrateOnline(e);
    ASSERT_TRUE(m.value()->update(ex, ex, 5)) << name;
    expectBounded(*m.value(), name + " updated");
  }
}

TEST(PhysicalBound, FollowsTheParametersOfTheModel) {
  UncertaintyParams p;
  p.max_waveguide_gain_db = 0.0;
  p.carrier_frequency_hz = 5.8e9;
  auto m = makeModel("simple_path_loss", MlpParams(), p);
  ASSERT_TRUE(m);
  ASSERT_EQ(m.value()->fit(belowFreeSpace(5)).error(), "");
  expectBounded(*m.value(), "simple_path_loss at 5.8 GHz");
  for (double d : {1.0, 10.0, 100.0}) {
    // the fitted line is far below free space: the prediction is free space itself
    EXPECT_NEAR(m.value()->predict(link(d, Path::kClear)), freeSpacePathLossDb(d, 5.8e9), 1e-9) << d;
  }
  p.carrier_frequency_hz = 1e6;
  EXPECT_THROW(p.validate(), ParamError);
  p.carrier_frequency_hz = 2.4e9;
  p.max_waveguide_gain_db = -1.0;
  EXPECT_THROW(p.validate(), ParamError);
}

TEST(UnknownSpace, TheStdGrowsWithTheUnknownLengthAndStaysFinite) {
  UncertaintyParams p;
  p.unknown_std_db_per_m = 0.5;
  p.max_unknown_std_db = 20.0;
  ResidualScale s(p);
  LinkFeatureSet f = link(60.0, Path::kClear);
  f.strictly_visible = false;
  const double clear = s.stdDb(f);
  EXPECT_EQ(s.unknownStdDb(f), 0.0);
  double last = clear;
  for (double u = 1.0; u <= 60.0; u += 1.0) {
    f.unknown_length_m = u;
    const double sd = s.stdDb(f);
    EXPECT_NEAR(s.unknownStdDb(f), std::min(0.5 * u, 20.0), 1e-12);
    EXPECT_NEAR(sd * sd, s.scaledStdDb(f) * s.scaledStdDb(f) + s.unknownStdDb(f) * s.unknownStdDb(f), 1e-9);
    if (0.5 * (u - 1.0) < 20.0) {
      EXPECT_GT(sd, last) << u;
    } else {
      EXPECT_NEAR(sd, last, 1e-12) << u;  // capped
    }
    last = sd;
  }
  // maybe-occupied length counts as unknown
  f.unknown_length_m = 4.0;
  f.maybe_length_m = 6.0;
  EXPECT_NEAR(s.unknownStdDb(f), 5.0, 1e-12);
  for (double bad : {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN(), 1e300}) {
    f.unknown_length_m = bad;
    EXPECT_TRUE(std::isfinite(s.stdDb(f))) << bad;
    EXPECT_NEAR(s.unknownStdDb(f), 20.0, 1e-12) << bad;
  }
  // 0 dB/m: off
  p.unknown_std_db_per_m = 0.0;
  ResidualScale off(p);
  f.unknown_length_m = 30.0;
  EXPECT_EQ(off.unknownStdDb(f), 0.0);
  EXPECT_EQ(off.stdDb(f), off.scaledStdDb(f));
}

TEST(UnknownSpace, TheWideningIsOutsideTheOnlineFactor) {
  UncertaintyParams p;
  p.unknown_std_db_per_m = 0.5;
  p.aci_step_unknown = 0.0;  // the unknown part as the map says
  ResidualScale s(p);
  LinkFeatureSet f = link(40.0, Path::kUnknown, 0.5);  // 20 m unknown: 10 dB
  ASSERT_NEAR(s.unknownStdDb(f), 10.0, 1e-12);
  // residuals far inside the interval: the ACI shrinks the learned part
  for (int i = 0; i < 300; ++i) s.observe(f, 0.0);
  EXPECT_LT(s.globalLogScale(), -0.5);
  EXPECT_NEAR(s.unknownStdDb(f), 10.0, 1e-12);
  EXPECT_GT(s.stdDb(f), 10.0);
  EXPECT_LT(s.scaledStdDb(f), 0.5 * p.prior_std_db);
}

TEST(UnknownSpace, EvidenceShrinksTheWideningOnlyThroughItsOwnFactorAndNeverWidensIt) {
  UncertaintyParams p;
  p.unknown_std_db_per_m = 0.5;
  ResidualScale s(p);
  const LinkFeatureSet f = link(40.0, Path::kUnknown, 0.5);  // 20 m unknown: 10 dB before any evidence
  const LinkFeatureSet clear = link(40.0, Path::kClear);
  ASSERT_NEAR(s.unknownStdDb(f), 10.0, 1e-12);
  // links through unseen space that the models predict within 1 dB: the
  // unknown part is far too wide, and shrinks
  for (int i = 0; i < 400; ++i) s.observe(f, (i % 2 ? 1.0 : -1.0));
  EXPECT_LT(s.unknownLogScale(), -1.0);
  EXPECT_LT(s.unknownStdDb(f), 4.0);
  EXPECT_NEAR(s.priorUnknownStdDb(f), 10.0, 1e-12);
  EXPECT_EQ(s.unknownStdDb(clear), 0.0);  // nothing unseen: nothing to shrink
  // then a run of misses: the learned part grows back, the unknown part
  // grows at most to what the map says
  for (int i = 0; i < 2000; ++i) s.observe(f, 200.0);
  EXPECT_LE(s.unknownLogScale(), 0.0);
  EXPECT_LE(s.unknownStdDb(f), 10.0 + 1e-12);
  EXPECT_GT(s.stdDb(f), 10.0);
  // clear links carry no weight in h
  ResidualScale c(p);
  for (int i = 0; i < 400; ++i) c.observe(clear, 0.0);
  EXPECT_EQ(c.unknownLogScale(), 0.0);
  // h is kept by a model file's uncertainty line (version 3) and read back
  std::stringstream io;
  s.observe(f, 0.0);
  s.write(io);
  ResidualScale r(p);
  ASSERT_TRUE(r.read(io));
  EXPECT_EQ(r.unknownLogScale(), s.unknownLogScale());
  EXPECT_EQ(r.stdDb(f), s.stdDb(f));
}

TEST(UnknownSpace, TheOfflineScaleTakesTheWideningOut) {
  // clear links with 3 dB noise, links through unknown space with 3 dB plus
  // 0.5 dB/m: the offline fit finds ~3 dB for the learned part and the whole
  // std covers ~90 % of either kind.
  UncertaintyParams p;
  p.unknown_std_db_per_m = 0.5;
  p.max_unknown_std_db = 20.0;
  std::mt19937 rng(7);
  std::normal_distribution<double> z(0, 1);
  std::uniform_real_distribution<double> len(5.0, 30.0);
  std::vector<Residual> clear, unknown, all;
  for (int i = 0; i < 4000; ++i) {
    LinkFeatureSet c = link(50.0, Path::kClear);
    c.strictly_visible = false;  // one bin for both kinds
    clear.push_back({c, 3.0 * z(rng)});
    LinkFeatureSet u = c;
    u.unknown_length_m = len(rng);
    const double su = 0.5 * u.unknown_length_m;
    unknown.push_back({u, std::sqrt(9.0 + su * su) * z(rng)});
  }
  all = clear;
  all.insert(all.end(), unknown.begin(), unknown.end());
  ResidualScale s(p);
  s.fitOffline(all);
  EXPECT_NEAR(s.scaledStdDb(clear[0].features), 3.0, 0.3);
  auto coverage = [&](const std::vector<Residual>& v) {
    double in = 0;
    for (const auto& r : v) in += std::fabs(r.residual_db) <= 1.6448536269514722 * s.stdDb(r.features) ? 1 : 0;
    return in / double(v.size());
  };
  EXPECT_NEAR(coverage(clear), 0.9, 0.03);
  EXPECT_NEAR(coverage(unknown), 0.9, 0.03);
  // without taking it out (the widening off while fitting) the learned part
  // would carry the unknown links' spread too
  UncertaintyParams p0 = p;
  p0.unknown_std_db_per_m = 0.0;
  ResidualScale s0(p0);
  s0.fitOffline(all);
  EXPECT_GT(s0.scaledStdDb(clear[0].features), 5.0);
}

TEST(UnknownSpace, ModelsWidenTheirDistributionAndKeepItThroughSaveAndLoad) {
  UncertaintyParams p;
  p.unknown_std_db_per_m = 0.7;
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0, 2.0);
  std::vector<Example> ex;
  for (int i = 0; i < 300; ++i) {
    Example e;
    e.features = link(5.0 + i * 0.5, i % 2 ? Path::kClear : Path::kUnknown, 0.3);
    e.path_loss_db = 45.0 + 25.0 * e.features.log10_distance + noise(rng);
    ex.push_back(e);
  }
  const auto tmp = test::tempDir();
  for (const std::string& name : modelNames()) {
    MlpParams mlp;
    mlp.max_epochs = 20;
    auto m = makeModel(name, mlp, p);
    ASSERT_TRUE(m) << m.error();
    ASSERT_EQ(m.value()->fit(ex).error(), "") << name;
    for (std::size_t i = 0; i < ex.size(); i += 3) m.value()->calibrateOnline(ex[i]);
    const LinkFeatureSet clear = link(60.0, Path::kClear);
    LinkFeatureSet rock = clear;
    rock.unknown_length_m = 20.0;
    rock.free_length_m = 40.0;
    const Prediction pc = m.value()->predictDistribution(clear), pr = m.value()->predictDistribution(rock);
    // the same bin: 0.7 dB/m x 20 m = 14 dB more in quadrature, times the
    // unknown part's online factor (the calibration above may have shrunk it)
    const double h = m.value()->uncertainty().unknownLogScale();
    EXPECT_LE(h, 0.0);
    const double u = 14.0 * std::exp(h);
    EXPECT_NEAR(pr.std_db * pr.std_db, pc.std_db * pc.std_db + u * u, 1e-6) << name;
    const std::string path = tmp.path() + "/" + name + ".model";
    ASSERT_EQ(m.value()->save(path).error(), "") << name;
    auto l = loadModel(path, mlp, p);
    ASSERT_TRUE(l) << l.error();
    for (const LinkFeatureSet& f : {clear, rock, link(0.05, Path::kUnknown), link(2000.0, Path::kUnknown)}) {
      const Prediction a = m.value()->predictDistribution(f), b = l.value()->predictDistribution(f);
      EXPECT_NEAR(a.mean_db, b.mean_db, 1e-9) << name;
      EXPECT_NEAR(a.std_db, b.std_db, 1e-9) << name;
      EXPECT_NEAR(a.linkProbability(20, -85), b.linkProbability(20, -85), 1e-9) << name;
    }
    expectBounded(*l.value(), name + " loaded");
  }
}


/// A stream of links whose first half is one function of the features
/// (clear links and a few through one or two wall voxels, 5-60 m) and whose
/// second half another (links through 6-9 wall voxels, 2-20 m, 8 dB more
/// loss than the first half's rule gives): a model of the first half meets
/// a new environment.
std::vector<Sample> shiftingStream(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0, 2.0);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Sample> out;
  for (int i = 0; i < 1200; ++i) {
    Sample s;
    s.t_s = i;
    const bool second = i >= 600;
    const double d = second ? 2.0 + 18.0 * u(rng) : 5.0 + 55.0 * u(rng);
    const bool wall = second || u(rng) < 0.3;  // the first half: a few thin walls too
    s.features = link(d, wall ? Path::kOccupied : Path::kClear);
    if (wall) s.features.n_occupied = second ? 6 + int(4 * u(rng)) : 1 + int(2 * u(rng));
    s.path_loss_db = 40.0 + 20.0 * std::log10(d) + (wall ? 2.0 * s.features.n_occupied : 0.0) +
                     (second ? 8.0 : 0.0) + noise(rng);
    s.rss_dbm = 20.0 - s.path_loss_db;
    out.push_back(s);
  }
  return out;
}

TEST(Novelty, ANewKindOfLinkWidensTheDistributionBeforeAnyOnlineUpdate) {
  const std::vector<Sample> all = shiftingStream(5);
  const std::vector<Sample> first(all.begin(), all.begin() + 600), second(all.begin() + 600, all.end());
  auto coverage = [&](const UncertaintyParams& p, const std::string& name, double* width) {
    MlpParams mlp;
    mlp.max_epochs = 30;
    auto set = ModelSet::create(mlp, p);
    EXPECT_TRUE(set);
    EXPECT_TRUE(set.value().fit(first, CrossFitParams{5, 60.0}));
    const Score s = scoreModels(set.value(), second, -85.0).at(name);
    *width = s.calibration.interval_width_90_db;
    return s.calibration.coverage_90;
  };
  UncertaintyParams on, off;
  off.novelty_std_db = 0.0;
  for (const std::string name : {"simple_path_loss", "nn_all"}) {
    SCOPED_TRACE(name);
    double w_on = 0, w_off = 0;
    const double c_on = coverage(on, name, &w_on), c_off = coverage(off, name, &w_off);
    // without it the model is as sure as on the links it learned from, and
    // misses; with it the unfamiliar links are covered (the cap: max_unknown_std_db)
    EXPECT_GT(c_on, 0.85) << "width " << w_on << " without " << w_off << " coverage without " << c_off;
    EXPECT_LT(c_off, c_on - 0.1);
    EXPECT_GT(w_on, w_off + 20.0);
    if (name == "simple_path_loss") {
      EXPECT_LT(c_off, 0.5);  // blind to walls: as sure as in the clear, and wrong
    }
  }
  // and the links like those learned from stay as narrow as before
  auto set = ModelSet::create(MlpParams(), on);
  ASSERT_TRUE(set);
  ASSERT_TRUE(set.value().fit(first));
  const PathLossModel& m = *set.value().find("simple_path_loss");
  EXPECT_LT(m.uncertainty().novelty(first[100].features), 0.5);
  EXPECT_GT(m.uncertainty().novelty(second[100].features), 1.0);
  EXPECT_NEAR(m.uncertainty().unknownStdDb(first[100].features), 0.0, 1e-9);
  // as the new kind arrives online, it stops being new
  ResidualScale scale = m.uncertainty();
  const double before = scale.novelty(second[300].features);
  for (std::size_t i = 0; i < 250; ++i) scale.observe(second[i].features, 0.0);
  EXPECT_LT(scale.novelty(second[300].features), 0.5 * before);
  EXPECT_LE(scale.noveltyReferences(), ResidualScale::kNoveltyReferences);
}

/// The scale of simple_path_loss fitted on the stream's first half (its
/// offline novelty references: the first half's links).
ResidualScale firstHalfScale(const std::vector<Sample>& all) {
  const std::vector<Sample> first(all.begin(), all.begin() + 600);
  auto set = ModelSet::create(MlpParams(), UncertaintyParams());
  EXPECT_TRUE(set);
  EXPECT_TRUE(set.value().fit(first));
  return set.value().find("simple_path_loss")->uncertainty();
}

TEST(Novelty, ThePastFreeSearchThatStopsEarlyGivesTheWholeSearchsAnswer) {
  const std::vector<Sample> all = shiftingStream(7);
  const ResidualScale scale = firstHalfScale(all);
  ASSERT_GT(scale.noveltyReferences(), 100u);
  int zero = 0, past = 0;
  for (const double free : {0.0, 1e-3, 0.1, 0.25, 0.3, 0.5, 0.7, 1.0, 2.0}) {
    for (const Sample& s : all) {
      const double n = scale.novelty(s.features);
      // bit for bit: the std it feeds must not move
      EXPECT_EQ(scale.noveltyPast(s.features, free), std::max(0.0, n - free)) << "free " << free << " n " << n;
      ++(n <= free ? zero : past);
    }
  }
  // both sides of the threshold were met (the early stop and the whole search)
  EXPECT_GT(zero, 500);
  EXPECT_GT(past, 500);
  ResidualScale none;  // no references: no novelty
  EXPECT_EQ(none.noveltyPast(all.front().features, 0.5), 0.0);
}

/// A scale's novelty references as its text form gives them (write(): the
/// feature means and stds, then the references, z-scored).
struct NoveltyReferences {
  static constexpr std::size_t kDims = ResidualScale::kNoveltyDims;
  std::array<double, kDims> mean{}, std{};
  std::vector<double> refs;  // kDims a row
};

NoveltyReferences referencesOf(const ResidualScale& scale) {
  std::ostringstream text;
  scale.write(text);
  std::istringstream in(text.str());
  std::vector<double> tok;
  std::string word;
  in >> word;  // "uncertainty"
  for (double x; in >> x;) tok.push_back(x);
  // version, fitted, constant, global, n, 12 sigma, 12 log offsets, a, c, h: 32 numbers; then the novelty part
  constexpr std::size_t kMeans = 32, kDims = NoveltyReferences::kDims;
  NoveltyReferences r;
  for (std::size_t j = 0; j < kDims; ++j) {
    r.mean[j] = tok.at(kMeans + j);
    r.std[j] = tok.at(kMeans + kDims + j);
  }
  const std::size_t k = std::size_t(tok.at(kMeans + 2 * kDims + 1));
  const auto from = tok.begin() + long(kMeans + 2 * kDims + 2);
  r.refs.assign(from, from + long(k * kDims));
  return r;
}

/// The novelty by a search of every reference: what the ordered search
/// with its bounds must give, to the bit.
double noveltyOfEveryReference(const NoveltyReferences& r, const LinkFeatureSet& f) {
  constexpr std::size_t kDims = NoveltyReferences::kDims;
  const double d = std::isfinite(f.distance_m) && f.distance_m > 0 ? f.distance_m : 1.0;
  const double v[kDims] = {std::log10(std::max(d, 0.01)), double(f.n_occupied), double(f.n_maybe),
                           double(f.n_free), double(f.n_unknown), f.strictly_visible ? 1.0 : 0.0,
                           f.strictly_not_visible ? 1.0 : 0.0,
                           std::isfinite(f.diffraction_loss_db) ? f.diffraction_loss_db : 0.0};
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < r.refs.size() / kDims; ++i) {
    double sum = 0;
    for (std::size_t j = 0; j < kDims; ++j) {
      const double z = (v[j] - r.mean[j]) / r.std[j];
      const double e = z - r.refs[i * kDims + j];
      sum += e * e;
    }
    best = std::min(best, sum);
  }
  return r.refs.empty() ? 0.0 : std::sqrt(best);
}

TEST(Novelty, TheOrderedSearchFindsTheNearestOfEveryReference) {
  const std::vector<Sample> all = shiftingStream(9);
  ResidualScale scale = firstHalfScale(all);
  ASSERT_GT(scale.noveltyReferences(), 100u);
  auto check = [&](const ResidualScale& sc, const std::string& what) {
    const NoveltyReferences refs = referencesOf(sc);
    std::size_t far = 0;
    for (const Sample& s : all) {
      const double want = noveltyOfEveryReference(refs, s.features);
      EXPECT_EQ(sc.novelty(s.features), want) << what;
      far += want > 0.5;
    }
    return far;
  };
  // the second half's links are far from every reference: searches that do not stop early
  EXPECT_GT(check(scale, "offline references"), 100u);
  // references taken online (the reservoir fills, then replaces): the order is kept up to date
  for (std::size_t i = 600; i < 1100; ++i) scale.observe(all[i].features, 0.0);
  ASSERT_EQ(scale.noveltyReferences(), ResidualScale::kNoveltyReferences);
  (void)check(scale, "online references");
  // and a scale read back from its text form
  std::ostringstream text;
  scale.write(text);
  std::istringstream in(text.str());
  ResidualScale read;
  ASSERT_TRUE(read.read(in));
  (void)check(read, "read back");
}

TEST(Novelty, ASearchBroughtUpToDateWithTheReferencesTakenSinceGivesTheWholeSearchsAnswer) {
  const std::vector<Sample> all = shiftingStream(9);
  ResidualScale scale = firstHalfScale(all);
  ASSERT_GT(scale.noveltyReferences(), 100u);
  // every link's memo, at the scale as it is
  std::vector<ResidualScale::NoveltyMemo> memos(all.size());
  for (std::size_t i = 0; i < all.size(); ++i) {
    EXPECT_EQ(scale.noveltyPart(all[i].features, memos[i]), scale.noveltyPart(all[i].features));
  }
  std::size_t updated = 0, searched = 0, novel = 0;
  auto check = [&](const ResidualScale& now, const ResidualScale::NoveltyState& then, const std::string& what) {
    const auto added = now.referencesSince(then);
    ASSERT_TRUE(added) << what;
    for (std::size_t i = 0; i < all.size(); ++i) {
      bool all_searched = false;
      const double got = now.noveltyPartUpdated(all[i].features, memos[i], *added, &all_searched);
      EXPECT_EQ(got, now.noveltyPart(all[i].features)) << what << " link " << i;
      (all_searched ? searched : updated) += 1;
      novel += got > 0.0;
    }
  };
  // references the reservoir takes, in steps (it fills, then replaces some of its slots)
  for (std::size_t from = 600; from < all.size(); from += 100) {
    const ResidualScale::NoveltyState then = scale.noveltyState();
    for (std::size_t i = from; i < from + 100 && i < all.size(); ++i) scale.observe(all[i].features, 0.0);
    check(scale, then, "after the samples from " + std::to_string(from));
  }
  EXPECT_GT(updated, 10 * searched);  // most memos brought up to date, without the whole search
  EXPECT_GT(searched, 0u);            // and some whose nearest reference was dropped
  EXPECT_GT(novel, 20u);              // links with a novelty term among them
  // a copy keeps the state; new params or a fit: no memo can be brought up to date
  const ResidualScale copy = scale;
  ASSERT_TRUE(copy.referencesSince(scale.noveltyState()));
  EXPECT_TRUE(copy.referencesSince(scale.noveltyState())->empty());
  ResidualScale changed = scale;
  changed.setParams(scale.params());
  EXPECT_FALSE(changed.referencesSince(scale.noveltyState()));
  std::ostringstream text;
  scale.write(text);
  std::istringstream in(text.str());
  ResidualScale read;
  ASSERT_TRUE(read.read(in));
  EXPECT_FALSE(read.referencesSince(scale.noveltyState()));
}

}  // namespace
}  // namespace propeml
