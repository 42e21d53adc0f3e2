// The fast paths of propeml_eval at paper scale give
// the same results as the straightforward code they replaced: the replay
// featurising on two threads, revisitBands hashed (against the quadratic
// scan, kept here), onlineScore driving an OnlineLearner on 1-3 threads
// (against the loop in which the models took turns at every sample, kept
// here), the learner on two threads as on one, and updateModels on two
// threads.

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <random>
#include <sstream>

#include <ceres/ceres.h>

#include "propeml/learning/evaluation.h"
#include "propeml/io/mission.h"
#include "propeml/learning/replay.h"

namespace propeml {
namespace {

/// The same bits (NaN equal to NaN).
bool same(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0 || (std::isnan(a) && std::isnan(b)); }

std::string readAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

#define EXPECT_SAME(a, b) EXPECT_TRUE(same((a), (b))) << #a << " = " << (a) << " vs " << (b)

void expectSameScore(const Score& a, const Score& b, const std::string& what) {
  SCOPED_TRACE(what);
  EXPECT_EQ(a.n, b.n);
  EXPECT_EQ(a.n_measured, b.n_measured);
  EXPECT_SAME(a.mae_db, b.mae_db);
  EXPECT_SAME(a.mae_measured_db, b.mae_measured_db);
  for (std::size_t i = 0; i < a.mae_by_revisit_db.size(); ++i) {
    EXPECT_SAME(a.mae_by_revisit_db[i], b.mae_by_revisit_db[i]);
    EXPECT_EQ(a.n_by_revisit[i], b.n_by_revisit[i]);
  }
  const CalibrationScore &c = a.calibration, &d = b.calibration;
  for (auto [x, y] : {std::pair{c.coverage_50, d.coverage_50}, {c.coverage_80, d.coverage_80},
                      {c.coverage_90, d.coverage_90}, {c.interval_width_90_db, d.interval_width_90_db},
                      {c.brier, d.brier}, {c.log_loss, d.log_loss}, {c.ece, d.ece},
                      {c.brier_constant_std, d.brier_constant_std}, {c.log_loss_constant_std, d.log_loss_constant_std},
                      {c.ece_constant_std, d.ece_constant_std},
                      {c.coverage_90_constant_std, d.coverage_90_constant_std}}) {
    EXPECT_SAME(x, y);
  }
  for (std::size_t i = 0; i < c.bin_n.size(); ++i) {
    EXPECT_EQ(c.bin_n[i], d.bin_n[i]);
    EXPECT_EQ(c.bin_n_constant_std[i], d.bin_n_constant_std[i]);
    EXPECT_SAME(c.bin_predicted[i], d.bin_predicted[i]);
    EXPECT_SAME(c.bin_observed[i], d.bin_observed[i]);
    EXPECT_SAME(c.bin_predicted_constant_std[i], d.bin_predicted_constant_std[i]);
    EXPECT_SAME(c.bin_observed_constant_std[i], d.bin_observed_constant_std[i]);
  }
}

/// Two model sets predict the same distributions and hold the same parameters.
void expectSameModels(const ModelSet& a, const ModelSet& b, const std::vector<Sample>& probe) {
  ASSERT_EQ(a.models().size(), b.models().size());
  for (std::size_t m = 0; m < a.models().size(); ++m) {
    const PathLossModel &x = *a.models()[m], &y = *b.models()[m];
    SCOPED_TRACE(x.name());
    ASSERT_EQ(x.name(), y.name());
    EXPECT_EQ(x.parameters(), y.parameters());
    for (const Sample& s : probe) {
      const Prediction p = x.predictDistribution(s.features), q = y.predictDistribution(s.features);
      EXPECT_SAME(p.mean_db, q.mean_db);
      EXPECT_SAME(p.std_db, q.std_db);
      EXPECT_SAME(p.link_slope, q.link_slope);
      EXPECT_SAME(p.link_offset, q.link_offset);
    }
    // the files: every weight, scale and fitted line (17 digits)
    const std::string fa = ::testing::TempDir() + "/eval_parallel_a_" + x.name() + ".model",
                      fb = ::testing::TempDir() + "/eval_parallel_b_" + x.name() + ".model";
    ASSERT_TRUE(x.save(fa));
    ASSERT_TRUE(y.save(fb));
    EXPECT_EQ(readAll(fa), readAll(fb));
    std::remove(fa.c_str());
    std::remove(fb.c_str());
  }
}

// --- the replay ------------------------------------------------------------

TEST(EvalParallel, ReplayFeaturesDoNotDependOnTheThreads) {
  auto m = loadMission(std::string(PROPEML_MISSIONS_DIR) + "/mine_seed1");
  ASSERT_TRUE(m) << m.error();
  FeatureParams fp;
  fp.carrier_frequency_hz = m->carrier_frequency_hz;
  ReplayParams one, two;
  two.feature_threads = 2;
  ReplayStats st1, st2;
  MissionReplay r1(m.value(), MapParams(), fp, one), r2(m.value(), MapParams(), fp, two);
  const std::vector<Sample> a = r1.runAll(&st1), b = r2.runAll(&st2);
  ASSERT_GT(a.size(), 1000u);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(st1.samples_augmented, st2.samples_augmented);
  EXPECT_EQ(st1.dropped_degenerate, st2.dropped_degenerate);
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(sampleCsvRow(a[i]), sampleCsvRow(b[i])) << "sample " << i;
    const auto fa = linkFeatureValues(a[i].features), fb = linkFeatureValues(b[i].features);
    ASSERT_EQ(fa.size(), fb.size());
    for (std::size_t k = 0; k < fa.size(); ++k) ASSERT_TRUE(same(fa[k], fb[k])) << "sample " << i << " feature " << k;
  }
}

TEST(EvalParallel, ReplayFeatureThreadsAreValidated) {
  for (int t : {0, -1, 65}) {
    ReplayParams p;
    p.feature_threads = t;
    try {
      p.validate();
      ADD_FAILURE() << "feature_threads = " << t << " accepted";
    } catch (const ParamError& e) {
      EXPECT_NE(std::string(e.what()).find("replay.feature_threads"), std::string::npos) << e.what();
    }
  }
  EvalParams e;
  e.threads = 0;
  EXPECT_THROW(e.validate(), ParamError);
  e.threads = 64;
  EXPECT_NO_THROW(e.validate());
}

// --- revisitBands ----------------------------------------------------------

/// revisitBands by brute force: for each sample, every earlier measured
/// sample of the same radio id kept by the merge rule (per radio id,
/// groups of positions: a sample joins the group at its exact position,
/// else the nearest within kRevisitMerge_m, the first made of equally near
/// ones, among those at a finite position within 1e9 m; its other end is
/// kept unless one kept in the group is within kRevisitMerge_m).
std::vector<int> revisitBandsBruteForce(const std::vector<Sample>& samples, double period_s,
                                        std::size_t* kept = nullptr) {
  constexpr double kSamePlace2 = 0.5 * 0.5;
  std::vector<int> bands(samples.size(), 3);
  struct Group {
    Eigen::Vector3d here;
    std::vector<Eigen::Vector3d> others;
  };
  std::map<std::string, std::vector<Group>> seen;
  if (kept) *kept = 0;
  auto hashable = [](const Eigen::Vector3d& p) { return p.allFinite() && p.cwiseAbs().maxCoeff() <= 1e9; };
  auto keep = [&](const std::string& id, const Eigen::Vector3d& here, const Eigen::Vector3d& other) {
    std::vector<Group>& groups = seen[id];
    std::size_t g = groups.size();
    for (std::size_t k = 0; k < groups.size() && g == groups.size(); ++k) {
      if (std::memcmp(groups[k].here.data(), here.data(), 3 * sizeof(double)) == 0) g = k;  // the same bits
    }
    if (g == groups.size() && hashable(here)) {
      double best2 = std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k < groups.size(); ++k) {
        const double d2 = (groups[k].here - here).squaredNorm();
        if (hashable(groups[k].here) && revisitMergeable(d2) && d2 < best2) {
          best2 = d2;
          g = k;
        }
      }
    }
    if (g == groups.size()) groups.push_back({here, {}});
    for (const Eigen::Vector3d& o : groups[g].others) {
      if (hashable(other) && hashable(o) && revisitMergeable((o - other).squaredNorm())) return;
    }
    groups[g].others.push_back(other);
    if (kept) ++*kept;
  };
  if (samples.empty() || !(period_s > 0)) return bands;
  const double t0 = samples.front().t_s;
  std::size_t learned = 0;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const Sample& s = samples[i];
    const double period_start = t0 + std::floor((s.t_s - t0) / period_s) * period_s;
    for (; learned < i && samples[learned].t_s < period_start; ++learned) {
      const Sample& e = samples[learned];
      if (e.augmented) continue;
      keep(e.tx_id, e.tx, e.rx);
      keep(e.rx_id, e.rx, e.tx);
    }
    double best2 = std::numeric_limits<double>::infinity();
    auto look = [&](const std::string& id, const Eigen::Vector3d& at, const Eigen::Vector3d& other) {
      const auto it = seen.find(id);
      if (it == seen.end()) return;
      for (const Group& g : it->second) {
        if (!((g.here - at).squaredNorm() <= kSamePlace2)) continue;
        for (const Eigen::Vector3d& o : g.others) best2 = std::min(best2, (o - other).squaredNorm());
      }
    };
    look(s.tx_id, s.tx, s.rx);
    look(s.rx_id, s.rx, s.tx);
    if (std::isfinite(best2)) {
      const double d = std::sqrt(best2);
      bands[i] = d <= 2.0 ? 0 : (d <= 10.0 ? 1 : 2);
    }
  }
  return bands;
}

/// A mission-like stream: static radios (some at one exact position, one
/// jittering by a few cm), robots walking (sometimes standing still, at
/// positions on and near the cells' edges), links among them; some
/// augmented.
std::vector<Sample> randomLinks(std::uint32_t seed, std::size_t n, double box_m) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const std::vector<std::string> ids = {"base", "relay1", "relay2", "jitter", "r1", "r2", "r3"};
  std::vector<Eigen::Vector3d> pos = {{0, 0, 1}, {20, 0, 1}, {0.5, 0.5, 0.5}, {10, 10, 1},
                                      {1, 1, 1}, {5, 0, 1}, {0, 5, 1}};
  std::vector<Sample> out;
  double t = 0;
  for (std::size_t i = 0; i < n; ++i) {
    t += u(rng) < 0.9 ? 0.2 * u(rng) : 0.0;  // equal times too
    for (std::size_t r = 4; r < pos.size(); ++r) {
      if (u(rng) < 0.3) continue;  // standing still
      Eigen::Vector3d step(u(rng) - 0.5, u(rng) - 0.5, 0.2 * (u(rng) - 0.5));
      pos[r] += 1.5 * step;
      if (u(rng) < 0.05) pos[r] = pos[r].array().round();  // on cell edges
      if (u(rng) < 0.02) pos[r] = Eigen::Vector3d(u(rng), u(rng), u(rng)) * box_m;  // a jump
      pos[r] = pos[r].cwiseMax(-box_m).cwiseMin(box_m);
    }
    Sample s;
    s.t_s = t;
    std::size_t a = std::size_t(u(rng) * double(ids.size())) % ids.size();
    std::size_t b = std::size_t(u(rng) * double(ids.size())) % ids.size();
    if (a == b) b = (b + 1) % ids.size();
    if (u(rng) < 0.7 && a < 4 && b < 4) b = 4 + std::size_t(u(rng) * 3) % 3;  // mostly static-robot
    s.tx_id = ids[a];
    s.rx_id = ids[b];
    auto where = [&](std::size_t k) {
      Eigen::Vector3d p = pos[k];
      if (ids[k] == "jitter") p += 0.05 * Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
      return p;
    };
    s.tx = where(a);
    s.rx = where(b);
    s.augmented = u(rng) < 0.3;
    out.push_back(s);
  }
  return out;
}

TEST(EvalParallel, RevisitBandsEqualTheBruteForce) {
  for (std::uint32_t seed = 1; seed <= 6; ++seed) {
    for (double box : {6.0, 30.0}) {
      const auto s = randomLinks(seed, 6000, box);
      for (double period : {10.0, 60.0}) {
        SCOPED_TRACE("seed " + std::to_string(seed) + " box " + std::to_string(box) + " period " +
                     std::to_string(period));
        const std::vector<int> want = revisitBandsBruteForce(s, period), got = revisitBands(s, period);
        ASSERT_EQ(got.size(), want.size());
        std::array<int, 4> counts{};
        for (std::size_t i = 0; i < want.size(); ++i) {
          ASSERT_EQ(got[i], want[i]) << "sample " << i;
          ++counts[std::size_t(want[i])];
        }
        // every band occurs (the data exercise them all)
        if (box > 10.0) {
          for (int b = 0; b < 4; ++b) EXPECT_GT(counts[std::size_t(b)], 0) << "band " << b;
        }
      }
    }
  }
}

TEST(EvalParallel, TheRevisitTrackerKeepsWhatTheSpaceHoldsNotWhatTheTimeDoes) {
  // a robot back and forth along a 40 m drift for 4,000 s (5 samples/s
  // with the base; a pose interpolated: never twice the same position)
  std::vector<Sample> s;
  for (double t = 0; t < 4000.0; t += 0.2) {
    Sample x;
    x.t_s = t;
    x.tx_id = "base";
    x.rx_id = "r1";
    x.tx = Eigen::Vector3d(0, 0, 1);
    const double along = std::fmod(t * 1.013, 80.0);
    x.rx = Eigen::Vector3d(along < 40.0 ? along : 80.0 - along, 0.4 * std::sin(0.37 * t), 0.5 + 0.05 * std::cos(t));
    s.push_back(x);
  }
  RevisitTracker tracker(60.0);
  std::size_t kept_at_1000 = 0;
  std::vector<int> got;
  for (const Sample& x : s) {
    got.push_back(tracker.add(x));
    if (x.t_s < 1000.0) kept_at_1000 = tracker.kept();
  }
  std::size_t want_kept = 0;
  EXPECT_EQ(got, revisitBandsBruteForce(s, 60.0, &want_kept));
  EXPECT_EQ(tracker.kept(), want_kept);
  // 40,000 entries without the merge (two a sample); the drift is covered after ~1,000 s
  EXPECT_LT(tracker.kept(), s.size() / 5);
  EXPECT_LT(double(tracker.kept()), 1.25 * double(kept_at_1000));
  EXPECT_GT(kept_at_1000, 100u);
}

TEST(EvalParallel, RevisitBandsEqualTheBruteForceOnOddPositions) {
  // Distances exactly 2 m and 10 m, 0.5 m apart "here", non-finite and huge
  // coordinates, many samples at one place (hashed groups).
  const double inf = std::numeric_limits<double>::infinity(), nan = std::nan("");
  std::vector<Sample> s;
  auto add = [&](double t, const char* tx, Eigen::Vector3d a, const char* rx, Eigen::Vector3d b, bool aug = false) {
    Sample x;
    x.t_s = t;
    x.tx_id = tx;
    x.rx_id = rx;
    x.tx = a;
    x.rx = b;
    x.augmented = aug;
    s.push_back(x);
  };
  const Eigen::Vector3d base(0, 0, 0);
  for (int k = 0; k < 200; ++k) add(0.1 * k, "base", base, "r1", {10.0 + 0.01 * k, 0, 0});
  add(30, "base", {0, 0, nan}, "r1", {0, 0, 0});
  add(30, "base", base, "r2", {inf, 0, 0});
  add(30, "base", base, "r2", {1e300, 0, 0});
  add(30, "base", base, "r2", {-1e12, 3, 0});
  add(31, "r3", {1e300, 0, 0}, "base", base);
  for (double t = 61; t < 70; t += 1) {
    add(t, "base", base, "r1", {12.0, 0, 0});                 // exactly 2 m from 10 m
    add(t, "base", {0.5, 0, 0}, "r1", {22.01, 0, 0});         // here exactly 0.5 m off
    add(t, "base", {0.3, 0.4, 0}, "r1", {21.99, 0, 0});       // 0.5 m off (3-4-5)
    add(t, "base", base, "r1", {nan, 0, 0});
    add(t, "base", base, "r1", {-1e12, 3, 0});
    add(t, "base", base, "r1", {1e300, 0, 0});
    add(t, "r3", {1e300, 0, 0}, "base", {0, 0, 0.2});
    add(t, "r2", {inf, 0, 0}, "base", base);
  }
  const std::vector<int> want = revisitBandsBruteForce(s, 60.0), got = revisitBands(s, 60.0);
  EXPECT_EQ(got, want);
}

// --- onlineScore and updateModels --------------------------------------------

/// onlineScore as it was before it drove an OnlineLearner: at every sample,
/// the models one after another, each predicted, scored and calibrated
/// online as PathLossModel does it.
std::map<std::string, Score> onlineScoreTakingTurns(ModelSet& models, const std::vector<Sample>& samples,
                                                    const EvalParams& params, double period_s) {
  std::map<std::string, ScoreAccumulator> acc;
  std::vector<Example> all;
  OnlineSchedule schedule(period_s, period_s);
  const std::vector<int> bands = revisitBands(samples, period_s);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const Sample& s = samples[i];
    if (schedule.due(s.t_s)) {
      std::vector<Example> recent;
      for (std::size_t k = 0; k < i; ++k) {
        if (schedule.recent(samples[k].t_s)) recent.push_back(all[k]);
      }
      for (auto& m : models.models()) {
        if (!recent.empty()) (void)m->update(recent, all, params.online_epochs);
      }
    }
    all.push_back({s.features, s.path_loss_db, s.augmented, s.rss_dbm + s.path_loss_db});
    for (const auto& m : models.models()) {
      const Prediction p = m->predictDistribution(s.features);
      acc[m->name()].add(p, m->uncertainty().referencePrediction(p.mean_db), s, params.link_threshold_dbm,
                         s.t_s - samples.front().t_s < 600.0, bands[i]);
      m->calibrateOnline(all.back());
    }
  }
  std::map<std::string, Score> out;
  for (const auto& [name, a] : acc) out[name] = a.score();
  return out;
}

/// Samples with every feature the models use, a shifted environment, a gap
/// in time (boundaries passed at once) and positions for the revisit bands.
std::vector<Sample> onlineSamples(std::uint32_t seed, double duration_s, double shift_db) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> noise(0, 2.0);
  std::vector<Sample> out;
  for (double t = 0; t < duration_s; t += 0.4) {
    if (t > 200 && t < 330) continue;  // a gap of two periods
    Sample s;
    s.t_s = t;
    s.tx_id = "base";
    s.rx_id = u(rng) < 0.5 ? "r1" : "r2";
    s.rx = Eigen::Vector3d(30 * std::sin(t / 50), 20 * u(rng), 1);
    s.tx = Eigen::Vector3d(0, 0, 1);
    LinkFeatureSet& f = s.features;
    f.distance_m = std::max(1.0, (s.rx - s.tx).norm());
    f.log10_distance = std::log10(f.distance_m);
    f.strictly_visible = u(rng) < 0.5;
    f.strictly_not_visible = !f.strictly_visible && u(rng) < 0.7;
    f.n_free = int(2 * f.distance_m);
    f.n_occupied = f.strictly_visible ? 0 : int(10 * u(rng));
    f.n_maybe = int(3 * u(rng));
    f.n_unknown = int(5 * u(rng));
    f.not_free_length_m = 0.5 * (f.n_occupied + f.n_maybe);
    f.reflection_loss_db = 6 * (u(rng) - 0.5);
    f.diffraction_loss_db = f.strictly_visible ? 0.0 : 20 * u(rng);
    f.max_v = f.strictly_visible ? -1.0 : 2 * u(rng) - 0.5;
    s.augmented = u(rng) < 0.25;
    s.path_loss_db = s.augmented ? 120.0 + 5 * u(rng)
                                 : 40 + shift_db + 25 * f.log10_distance + 2.5 * f.n_occupied +
                                       0.5 * f.diffraction_loss_db + noise(rng);
    s.rss_dbm = 20.0 - s.path_loss_db;
    out.push_back(s);
  }
  return out;
}

TEST(EvalParallel, OnlineScoreOnOneToThreeThreadsEqualsTheModelsTakingTurns) {
  MlpParams mp;
  mp.max_epochs = 20;
  auto set = ModelSet::create(mp);
  ASSERT_TRUE(set);
  ASSERT_TRUE(set.value().fit(onlineSamples(1, 400, 0.0)));
  const std::vector<Sample> mission = onlineSamples(2, 600, 12.0);
  EvalParams p;
  p.online_epochs = 15;
  p.mlp = mp;
  ModelSet turns = set.value();
  LearningParams lp;
  lp.update_period_s = 60.0;
  const auto want = onlineScoreTakingTurns(turns, mission, p, lp.update_period_s);
  for (int threads : {1, 2, 3}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    p.threads = threads;
    ModelSet side = set.value();
    const auto got = onlineScore(side, mission, onlineLearningParams(p, lp));
    ASSERT_EQ(got.size(), want.size());
    for (const auto& [name, score] : want) expectSameScore(got.at(name), score, name);
    expectSameModels(side, turns, mission);
  }
  // the models did adapt (the updates ran): not the offline ones any more
  EXPECT_NE(turns.find("simple_path_loss")->parameters(), set.value().find("simple_path_loss")->parameters());
}

TEST(EvalParallel, UpdateModelsOnTwoThreadsEqualsOneAfterAnother) {
  MlpParams mp;
  mp.max_epochs = 20;
  auto set = ModelSet::create(mp);
  ASSERT_TRUE(set);
  const std::vector<Sample> first = onlineSamples(3, 300, 0.0);
  ASSERT_TRUE(set.value().fit(first));
  const std::vector<Example> all = toExamples(onlineSamples(4, 200, 8.0));
  const std::vector<Example> recent(all.end() - 150, all.end());
  ModelSet serial = set.value();
  for (auto& m : serial.models()) ASSERT_TRUE(m->update(recent, all, 15));
  std::vector<Expected<bool>> results;
  ModelSet parallel = set.value();
  updateModels(parallel, recent, all, 15, 2, &results);
  ASSERT_EQ(results.size(), parallel.models().size());
  for (const auto& r : results) EXPECT_TRUE(r) << r.error();
  expectSameModels(parallel, serial, first);
  // an untrained set: the MLPs are fitted from scratch, the same on either
  auto fresh = ModelSet::create(mp);
  ASSERT_TRUE(fresh);
  ModelSet a = fresh.value(), b = fresh.value();
  for (auto& m : a.models()) ASSERT_TRUE(m->update(recent, all, 15));
  updateModels(b, recent, all, 15, 2);
  expectSameModels(a, b, first);
}

// --- the online learner on several threads ---------------------------------

TEST(EvalParallel, TheLearnerOnTwoThreadsScoresAndLearnsAsOnOne) {
  MlpParams mp;
  mp.max_epochs = 20;
  auto set = ModelSet::create(mp);
  ASSERT_TRUE(set);
  ASSERT_TRUE(set.value().fit(onlineSamples(1, 400, 0.0)));
  const std::vector<Sample> mission = onlineSamples(5, 500, 10.0);
  LearningParams lp;
  lp.update_period_s = 50.0;
  lp.window_s = 50.0;
  lp.epochs = 15;
  lp.mlp = mp;
  struct Run {
    std::map<std::string, Score> total;
    std::vector<MinuteScore> minutes;
    ModelSet models;
    std::size_t updates = 0;
  };
  // late: every update runs only after the whole mission arrived, so the
  // waiting samples are predicted in batches (the models side by side)
  auto run = [&](int threads, bool late) {
    lp.threads = threads;
    auto l = OnlineLearner::create(lp, set.value());
    EXPECT_TRUE(l) << l.error();
    for (const Sample& s : mission) {
      if (l.value()->addSample(s) && !late) l.value()->updateDue();
    }
    if (late) {
      EXPECT_GT(l.value()->numUnscored(), 100u);
    }
    l.value()->updateDue();
    EXPECT_EQ(l.value()->numUnscored(), 0u);
    return Run{l.value()->totalScores(), l.value()->minuteScores(), *l.value()->models(), l.value()->numUpdates()};
  };
  const Run one = run(1, false);
  EXPECT_GE(one.updates, 6u);  // the boundaries 50 ... 450, but those of the gap
  for (auto [threads, late] : {std::pair{2, false}, {2, true}, {1, true}}) {
    SCOPED_TRACE("threads " + std::to_string(threads) + (late ? ", updates late" : ""));
    const Run got = run(threads, late);
    EXPECT_EQ(got.updates, one.updates);
    ASSERT_EQ(got.total.size(), 11u);
    for (const auto& [name, score] : one.total) expectSameScore(got.total.at(name), score, name);
    ASSERT_EQ(got.minutes.size(), one.minutes.size());
    for (std::size_t m = 0; m < one.minutes.size(); ++m) {
      EXPECT_EQ(got.minutes[m].minute, one.minutes[m].minute);
      for (const auto& [name, score] : one.minutes[m].scores) {
        expectSameScore(got.minutes[m].scores.at(name), score, name + " minute " + std::to_string(m));
      }
    }
    expectSameModels(got.models, one.models, mission);
  }
  // the learner did learn (else the test shows nothing)
  EXPECT_NE(one.models.find("simple_path_loss")->parameters(), set.value().find("simple_path_loss")->parameters());
}

TEST(EvalParallel, LearningThreadsAreValidated) {
  LearningParams p;
  for (int t : {0, 65}) {
    p.threads = t;
    try {
      p.validate();
      ADD_FAILURE() << "threads = " << t << " accepted";
    } catch (const ParamError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("learning.threads = ", 0), 0u) << e.what();
    }
  }
  p.threads = 64;
  EXPECT_NO_THROW(p.validate());
}

// --- the conventional models' least squares --------------------------------

/// theta . phi + offset - target, as models.cpp's LinearResidual.
template <int N>
struct RefResidual {
  double phi[N];
  double offset;
  double target;
  template <typename T>
  bool operator()(const T* const theta, T* residual) const {
    T r = T(offset - target);
    for (int i = 0; i < N; ++i) r += theta[i] * T(phi[i]);
    residual[0] = r;
    return true;
  }
};

/// The least squares as the conventional models solved it before: one
/// `new` cost function and functor per example, owned by the problem.
std::vector<double> ceresOneNewEach(const std::vector<std::array<double, 3>>& phi, const std::vector<double>& offset,
                                    const std::vector<double>& target, int n_terms, double third_lower) {
  std::vector<double> theta = {40.0, 2.0};
  if (n_terms == 3) theta.push_back(0.0);
  ceres::Problem problem;
  for (std::size_t i = 0; i < phi.size(); ++i) {
    const auto& p = phi[i];
    ceres::CostFunction* cost = nullptr;
    if (n_terms == 2) {
      cost = new ceres::AutoDiffCostFunction<RefResidual<2>, 1, 2>(new RefResidual<2>{{p[0], p[1]}, offset[i], target[i]});
    } else {
      cost = new ceres::AutoDiffCostFunction<RefResidual<3>, 1, 3>(
          new RefResidual<3>{{p[0], p[1], p[2]}, offset[i], target[i]});
    }
    problem.AddResidualBlock(cost, nullptr, theta.data());
  }
  if (n_terms == 3 && std::isfinite(third_lower)) problem.SetParameterLowerBound(theta.data(), 2, third_lower);
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 50;
  options.logging_type = ceres::SILENT;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  return theta;
}

TEST(EvalParallel, ConventionalFitsEqualTheSolveWithOneAllocationPerExample) {
  const std::vector<Sample> s = onlineSamples(5, 2000, 3.0);  // 5,000 samples
  const std::vector<Example> ex = toExamples(s);
  auto set = ModelSet::create(MlpParams());
  ASSERT_TRUE(set);
  // The regressors and fixed offsets of each model (models.cpp, conventionalSpec).
  struct Line {
    std::string suffix;
    std::function<bool(const LinkFeatureSet&)> select;
  };
  auto reference = [&](const std::string& model) {
    std::map<std::string, double> out;
    std::vector<Line> lines = {{"", nullptr}};
    if (model == "visibility") {
      lines = {{"_los", [](const LinkFeatureSet& f) { return f.strictly_visible; }},
               {"_nlos", [](const LinkFeatureSet& f) { return !f.strictly_visible; }}};
    }
    const bool third = model == "shadowing_heuristic";
    auto offset = [&](const LinkFeatureSet& f) {
      if (model == "two_ray") return -f.reflection_loss_db;
      if (model == "knife_edge") return f.diffraction_loss_db;
      if (model == "reflection_diffraction") {
        if (f.max_v <= -0.8) return -f.reflection_loss_db;
        return -std::min(f.reflection_loss_db, 0.0) + f.diffraction_loss_db;
      }
      return 0.0;
    };
    for (const Line& l : lines) {
      std::vector<std::array<double, 3>> phi;
      std::vector<double> off, target;
      for (const Example& e : ex) {
        if (l.select && !l.select(e.features)) continue;
        phi.push_back({1.0, 10.0 * e.features.log10_distance, third ? e.features.not_free_length_m : 0.0});
        off.push_back(offset(e.features));
        target.push_back(e.path_loss_db);
      }
      const auto theta = ceresOneNewEach(phi, off, target, third ? 3 : 2, 0.0);
      out["pl0" + l.suffix + "_db"] = theta[0];
      out["eta" + l.suffix] = theta[1];
      if (third) out["alpha_db_per_m"] = theta[2];
      out["n" + l.suffix] = double(phi.size());
    }
    return out;
  };
  for (const char* name : {"simple_path_loss", "visibility", "shadowing_heuristic", "two_ray", "knife_edge",
                           "reflection_diffraction"}) {
    SCOPED_TRACE(name);
    PathLossModel* m = nullptr;
    for (auto& p : set.value().models()) {
      if (p->name() == name) m = p.get();
    }
    ASSERT_NE(m, nullptr);
    ASSERT_TRUE(m->update(ex, ex, 1));  // a conventional update: the fit on `all`
    const auto got = m->parameters(), want = reference(name);
    ASSERT_EQ(got.size(), want.size());
    for (const auto& [k, v] : want) {
      ASSERT_TRUE(got.count(k)) << k;
      EXPECT_SAME(got.at(k), v);
    }
  }
}

}  // namespace
}  // namespace propeml
