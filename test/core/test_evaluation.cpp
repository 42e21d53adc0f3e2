#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include "../src/tools/cli.h"
#include "propeml/learning/evaluation.h"
#include "test_util.h"

namespace propeml {
namespace {

/// A mission's samples, one every 0.5 s for `duration_s`, whose path loss
/// follows pl0 + 10 eta log10 d.
std::vector<Sample> samples(double duration_s, double pl0, double eta, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> logd(0.3, 2.3);
  std::normal_distribution<double> noise(0, 1.0);
  std::vector<Sample> out;
  for (double t = 0; t < duration_s; t += 0.5) {
    Sample s;
    s.t_s = t;
    s.features.log10_distance = logd(rng);
    s.features.distance_m = std::pow(10.0, s.features.log10_distance);
    s.features.n_free = int(2 * s.features.distance_m);
    s.features.strictly_visible = true;
    s.path_loss_db = pl0 + 10 * eta * s.features.log10_distance + noise(rng);
    s.rss_dbm = 20.0 - s.path_loss_db;
    s.augmented = out.size() % 10 == 9;
    out.push_back(s);
  }
  return out;
}

TEST(Evaluation, ScoresSplitMeasuredAndAugmented) {
  auto set = ModelSet::create(MlpParams());
  ASSERT_TRUE(set);
  const auto train = samples(600, 30, 2.5, 1);
  ASSERT_TRUE(set.value().fit(train));
  const auto scores = scoreModels(set.value(), train);
  ASSERT_EQ(scores.size(), 11u);
  const Score& s = scores.at("simple_path_loss");
  EXPECT_EQ(s.n, train.size());
  EXPECT_EQ(s.n_measured, train.size() - train.size() / 10);
  EXPECT_NEAR(s.mae_db, std::sqrt(2.0 / M_PI), 0.1);  // |N(0, 1)| has mean 0.80
}

TEST(Evaluation, OnlineIsPrequentialAndAdapts) {
  auto set = ModelSet::create(MlpParams());
  ASSERT_TRUE(set);
  ASSERT_TRUE(set.value().fit(samples(600, 30, 2.5, 2)));
  // The new environment loses 15 dB more: offline models are 15 dB off.
  const auto mission = samples(600, 45, 2.5, 3);
  const auto offline = scoreModels(set.value(), mission);
  const LearningParams p = onlineLearningParams(EvalParams());
  ModelSet adapting = set.value();
  const auto online = onlineScore(adapting, mission, p);
  for (const char* n : {"simple_path_loss", "nn_vox"}) {
    EXPECT_GT(offline.at(n).mae_db, 12.0) << n;
    EXPECT_LT(online.at(n).mae_db, 0.5 * offline.at(n).mae_db) << n;
  }
  // Only the first minute, predicted before any update: exactly the offline error.
  const std::vector<Sample> first(mission.begin(), mission.begin() + 120);  // t < 60 s
  ModelSet again = set.value();
  const auto first_online = onlineScore(again, first, p);
  const auto first_offline = scoreModels(set.value(), first);
  for (const auto& n : modelNames()) EXPECT_DOUBLE_EQ(first_online.at(n).mae_db, first_offline.at(n).mae_db) << n;
  // The models it was given have adapted.
  EXPECT_LT(std::fabs(adapting.find("simple_path_loss")->predict(mission[0].features) - mission[0].path_loss_db), 5.0);
}

TEST(Evaluation, SaveAndLoadAModelSet) {
  auto set = ModelSet::create(MlpParams());
  ASSERT_TRUE(set);
  const auto train = samples(300, 30, 2.5, 4);
  ASSERT_TRUE(set.value().fit(train));
  const auto tmp = test::tempDir();
  const std::string& dir = tmp.path();
  ASSERT_EQ(set->save(dir).error(), "");
  auto loaded = ModelSet::load(dir);
  ASSERT_TRUE(loaded) << loaded.error();
  const auto a = scoreModels(set.value(), train), b = scoreModels(loaded.value(), train);
  for (const auto& n : modelNames()) EXPECT_NEAR(a.at(n).mae_db, b.at(n).mae_db, 1e-9) << n;
  std::remove((dir + "/nn_all.model").c_str());
  auto missing = ModelSet::load(dir);
  ASSERT_FALSE(missing);
  EXPECT_NE(missing.error().find("nn_all.model"), std::string::npos);
}

TEST(Evaluation, CorrelationsWithMeasuredRss) {
  auto s = samples(300, 30, 2.5, 5);
  const auto c = featureCorrelations(s);
  EXPECT_LT(c.at("log10_distance"), -0.95);  // farther: weaker
  EXPECT_TRUE(std::isnan(c.at("strictly_visible")));  // constant here
}

// --- the CLI ---------------------------------------------------------------------

std::string run(const std::string& args, int* status) {
  FILE* p = popen((std::string(PROPEML_EVAL_EXE) + " " + args + " 2>&1").c_str(), "r");
  std::string out;
  char buf[4096];
  while (p && std::fgets(buf, sizeof(buf), p)) out += buf;
  const int rc = p ? pclose(p) : -1;
  *status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  return out;
}

TEST(EvalTool, BadArgumentsAndUnreadableMissions) {
  int rc = 0;
  EXPECT_NE(run("", &rc).find("--train"), std::string::npos);
  EXPECT_EQ(rc, 2);
  const std::string out = run("--train /nonexistent/mission", &rc);
  EXPECT_EQ(rc, 1);
  EXPECT_NE(out.find("/nonexistent/mission/mission.yaml: cannot open"), std::string::npos) << out;
  run("--train x --period 0", &rc);
  EXPECT_EQ(rc, 2);
}

// The calibration figures of every model in the JSON under their keys, the
// threshold at the top, a reliability diagram per (mission, mode).
TEST(EvalTool, CalibrationKeysAndReliabilityPlots) {
  const auto tmp = test::tempDir();
  const std::string urban = std::string(PROPEML_MISSIONS_DIR) + "/urban_seed1";
  const std::string json = tmp.path() + "/eval.json", plots = tmp.path() + "/plots";
  int rc = 0;
  const std::string out = run("--train " + urban + " --eval " + urban + " --online --link-threshold-dbm -80 --json " +
                                  json + " --plots " + plots,
                              &rc);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("Predictive distribution, urban_seed1/online"), std::string::npos) << out;
  EXPECT_NE(out.find("Online MAE [dB] by the receiver's distance"), std::string::npos) << out;
  std::ifstream in(json);
  std::stringstream text;
  text << in.rdbuf();
  const std::string j = text.str();
  EXPECT_NE(j.find("\"link_threshold_dbm\": -80"), std::string::npos);
  for (const char* key : {"coverage_50", "coverage_80", "coverage_90", "interval_width_90_db", "brier", "log_loss",
                          "ece", "brier_constant_std", "coverage_90_constant_std", "mae_by_revisit_db"}) {
    // every model of every (mission, mode: holdout, holdout_time, offline, online) has the key
    // (mae_by_revisit_db: online only)
    std::size_t n = 0;
    for (std::size_t at = j.find(std::string("\"") + key + "\": "); at != std::string::npos;
         at = j.find(std::string("\"") + key + "\": ", at + 1)) {
      ++n;
    }
    EXPECT_EQ(n, std::string(key) == "mae_by_revisit_db" ? 11u : 44u) << key;
  }
  EXPECT_EQ(j.find("\"coverage_90\": null"), std::string::npos);
  for (const char* mode : {"holdout", "offline", "online"}) {
    std::ifstream png(plots + "/reliability_urban_seed1_" + mode + ".png", std::ios::binary);
    char magic[8] = {};
    ASSERT_TRUE(png.read(magic, 8)) << mode;
    EXPECT_EQ(std::string(magic + 1, 3), "PNG") << mode;
  }
  run("--train " + urban + " --link-threshold-dbm 400", &rc);
  EXPECT_EQ(rc, 2);
  run("--train " + urban + " --link-threshold-dbm nan", &rc);
  EXPECT_EQ(rc, 2);
  run("--train " + urban + " --aci-step-global -1", &rc);
  EXPECT_EQ(rc, 2);
}


// The tools' JSON writer: every control character escaped (a tab and a
// newline in a path or a name), a non-finite number written as null, bytes
// that are not UTF-8 replaced; the text parses back to the same values.
TEST(ToolJson, ControlCharactersNonFiniteNumbersAndBadUtf8) {
  cli::Json j;
  j["name"] = "a\tb\nc \"quoted\" back\\slash \x01";
  j["nan"] = std::nan("");
  j["inf"] = -std::numeric_limits<double>::infinity();
  j["x"] = 0.1 + 0.2;
  j["bad_utf8"] = std::string("x\xff\xfey");
  const std::string text = cli::jsonText(j);
  EXPECT_EQ(text.find('\t'), std::string::npos);
  EXPECT_EQ(text.back(), '\n');
  EXPECT_NE(text.find("\"nan\": null"), std::string::npos) << text;
  const auto back = nlohmann::json::parse(text);  // throws on invalid JSON
  EXPECT_EQ(back.at("name").get<std::string>(), "a\tb\nc \"quoted\" back\\slash \x01");
  EXPECT_TRUE(back.at("nan").is_null());
  EXPECT_TRUE(back.at("inf").is_null());
  EXPECT_EQ(back.at("x").get<double>(), 0.1 + 0.2);  // round-trips exactly
  EXPECT_EQ(back.at("bad_utf8").get<std::string>(), "x\xef\xbf\xbd\xef\xbf\xbdy");  // U+FFFD twice
}

// propeml_eval's JSON parses when the mission's name holds a tab and its
// directory a tab and a newline.
TEST(EvalTool, JsonParsesWithATabInTheNameAndANewlineInThePath) {
  const auto tmp = test::tempDir();
  const std::string dir = tmp.path() + "/urban\tseed\none";
  std::filesystem::copy(std::string(PROPEML_MISSIONS_DIR) + "/urban_seed1", dir,
                        std::filesystem::copy_options::recursive);
  std::ifstream yin(dir + "/mission.yaml");
  std::stringstream yaml;
  yaml << yin.rdbuf();
  yin.close();
  std::string y = yaml.str();
  const std::string key = "name: urban_seed1\n";
  ASSERT_NE(y.find(key), std::string::npos);
  y.replace(y.find(key), key.size(), "name: urban\tseed1\n");
  std::ofstream(dir + "/mission.yaml") << y;
  const std::string json = tmp.path() + "/eval.json";
  int rc = 0;
  const std::string out = run("--train '" + dir + "' --json " + json, &rc);
  ASSERT_EQ(rc, 0) << out;
  std::ifstream in(json);
  nlohmann::json j;
  ASSERT_NO_THROW(j = nlohmann::json::parse(in));
  EXPECT_EQ(j.at("train").get<std::string>(), "urban\tseed1");
  EXPECT_EQ(j.at("results").at(0).at("mission").get<std::string>(), "urban\tseed1");
  EXPECT_TRUE(j.at("correlation").contains("urban\tseed1"));
}

// `propeml_eval --online` drives an OnlineLearner on --threads threads: the
// online results (and everything else in the JSON) do not depend on it.
TEST(EvalTool, OnlineResultsDoNotDependOnTheThreads) {
  const auto tmp = test::tempDir();
  const std::string urban = std::string(PROPEML_MISSIONS_DIR) + "/urban_seed1";
  std::string text[2];
  for (int threads : {1, 2}) {
    const std::string json = tmp.path() + "/eval" + std::to_string(threads) + ".json";
    int rc = 0;
    const std::string out = run("--train " + urban + " --eval " + urban + " --online --period 30 --threads " +
                                    std::to_string(threads) + " --json " + json,
                                &rc);
    ASSERT_EQ(rc, 0) << out;
    std::ifstream in(json);
    std::stringstream s;
    s << in.rdbuf();
    text[threads - 1] = s.str();
  }
  ASSERT_NE(text[0].find("\"mode\": \"online\""), std::string::npos);
  EXPECT_EQ(text[0], text[1]);
}

}  // namespace
}  // namespace propeml
