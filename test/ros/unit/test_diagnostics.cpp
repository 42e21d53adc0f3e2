// Unit tests of the node's health levels (/diagnostics) and of the time-jump
// detector: pure functions, no roscore.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <thread>
#include <vector>

#include "propeml/ros/diagnostics.h"
#include "propeml/ros/node_params.h"
#include "propeml/ros/time_jump.h"
#include "test_util.h"

namespace propeml {
namespace {

using test::kNaN;

TEST(HealthLevel, BelowWarnOkBelowErrorWarnElseError) {
  EXPECT_EQ(levelFor(0.0, 1.0, 2.0), HealthLevel::kOk);
  EXPECT_EQ(levelFor(0.999, 1.0, 2.0), HealthLevel::kOk);
  EXPECT_EQ(levelFor(1.0, 1.0, 2.0), HealthLevel::kWarn);
  EXPECT_EQ(levelFor(1.999, 1.0, 2.0), HealthLevel::kWarn);
  EXPECT_EQ(levelFor(2.0, 1.0, 2.0), HealthLevel::kError);
  EXPECT_EQ(levelFor(1e300, 1.0, 2.0), HealthLevel::kError);
  EXPECT_EQ(levelFor(kNaN, 1.0, 2.0), HealthLevel::kError);
  // the diagnostic_msgs/DiagnosticStatus values
  EXPECT_EQ(static_cast<int>(HealthLevel::kOk), 0);
  EXPECT_EQ(static_cast<int>(HealthLevel::kWarn), 1);
  EXPECT_EQ(static_cast<int>(HealthLevel::kError), 2);
}

TEST(IntegrationHealth, DropShareSinceTheLastUpdateAndLag) {
  const DiagnosticsParams p;  // drops 5 % / 50 %, lag 2 s / 10 s
  IntegrationSnapshot before{100, 90, 10, 0.1};
  // 100 more scans, 2 dropped, lag 0.5 s: OK (the 10 earlier drops do not count)
  IntegrationSnapshot now{200, 188, 12, 0.5};
  Health h = integrationHealth(now, before, p);
  EXPECT_EQ(h.level, HealthLevel::kOk) << h.message;
  EXPECT_NE(h.message.find("2 of 100 scans dropped"), std::string::npos) << h.message;
  // 10 % dropped: WARN
  now = {200, 180, 20, 0.5};
  EXPECT_EQ(integrationHealth(now, before, p).level, HealthLevel::kWarn);
  // all dropped (no transform at all): ERROR
  now = {150, 90, 60, 0.1};
  EXPECT_EQ(integrationHealth(now, before, p).level, HealthLevel::kError);
  // lag 3 s: WARN; 12 s: ERROR
  now = {200, 190, 10, 3.0};
  EXPECT_EQ(integrationHealth(now, before, p).level, HealthLevel::kWarn);
  now.lag_s = 12.0;
  h = integrationHealth(now, before, p);
  EXPECT_EQ(h.level, HealthLevel::kError);
  EXPECT_NE(h.message.find("lag 12.000 s"), std::string::npos) << h.message;
  // nothing new: OK, whatever the old lag was
  before = {200, 190, 10, 12.0};
  h = integrationHealth(before, before, p);
  EXPECT_EQ(h.level, HealthLevel::kOk);
  EXPECT_NE(h.message.find("no scan"), std::string::npos);
  // no scan integrated since: the stale lag is not judged
  now = {201, 190, 10, 12.0};
  EXPECT_EQ(integrationHealth(now, before, p).level, HealthLevel::kOk);
  // thresholds are the parameters
  DiagnosticsParams strict;
  strict.lag_warn_s = 0.1;
  strict.lag_error_s = 0.2;
  EXPECT_EQ(integrationHealth({10, 10, 0, 0.15}, {}, strict).level, HealthLevel::kWarn);
  EXPECT_EQ(integrationHealth({10, 10, 0, 0.15}, {}, p).level, HealthLevel::kOk);
}

TEST(LearningHealth, StaleUpdatesWhileSamplesWaitAndErrors) {
  const DiagnosticsParams p;  // 3 / 10 periods
  EXPECT_EQ(learningHealth(1000.0, 900.0, 0, false, 60.0, p).level, HealthLevel::kOk);  // nothing to learn
  EXPECT_EQ(learningHealth(1000.0, 900.0, 5, false, 60.0, p).level, HealthLevel::kOk);  // 1.7 periods
  EXPECT_EQ(learningHealth(1000.0, 800.0, 5, false, 60.0, p).level, HealthLevel::kWarn);  // 3.3
  const Health h = learningHealth(2000.0, 800.0, 5, false, 60.0, p);  // 20 periods
  EXPECT_EQ(h.level, HealthLevel::kError);
  EXPECT_NE(h.message.find("20.0 periods"), std::string::npos) << h.message;
  // an update that kept a model because of an error: at least WARN
  const Health e = learningHealth(1000.0, 990.0, 0, true, 60.0, p);
  EXPECT_EQ(e.level, HealthLevel::kWarn);
  EXPECT_NE(e.message.find("error"), std::string::npos);
  // ROS time went back: no negative age
  EXPECT_EQ(learningHealth(100.0, 5000.0, 5, false, 60.0, p).level, HealthLevel::kOk);
}

TEST(SignalMapHealth, AgeInRefreshPeriodsOnceItHasInputs) {
  const DiagnosticsParams p;  // 5 / 20 periods
  const Expected<void> ok = Expected<void>::success();
  EXPECT_EQ(signalMapHealth(1000.0, 0.0, false, ok, 10.0, p).level, HealthLevel::kOk);  // no radio yet
  EXPECT_EQ(signalMapHealth(1000.0, 990.0, true, ok, 10.0, p).level, HealthLevel::kOk);
  EXPECT_EQ(signalMapHealth(1000.0, 940.0, true, ok, 10.0, p).level, HealthLevel::kWarn);
  EXPECT_EQ(signalMapHealth(1000.0, 700.0, true, ok, 10.0, p).level, HealthLevel::kError);
  const Health e = signalMapHealth(1000.0, 999.0, true, Expected<void>::failure("model nn_all not found"), 10.0, p);
  EXPECT_EQ(e.level, HealthLevel::kError);
  EXPECT_NE(e.message.find("model nn_all not found"), std::string::npos);
}

TEST(DiagnosticsParams, ValidateNamesTheKeyAndWantsWarnBelowError) {
  EXPECT_NO_THROW(DiagnosticsParams().validate());
  DiagnosticsParams p;
  p.lag_error_s = 1.0;  // below lag_warn_s 2
  try {
    p.validate();
    FAIL() << "no error";
  } catch (const ParamError& e) {
    EXPECT_NE(std::string(e.what()).find("diagnostics.lag_error_s"), std::string::npos) << e.what();
  }
  p = DiagnosticsParams();
  p.drop_warn_fraction = kNaN;
  EXPECT_THROW(p.validate(), ParamError);
  p = DiagnosticsParams();
  p.drop_error_fraction = 1.5;
  EXPECT_THROW(p.validate(), ParamError);
  p = DiagnosticsParams();
  p.signal_map_warn_periods = 0.0;
  EXPECT_THROW(p.validate(), ParamError);
  // the node's validate() runs it
  NodeParams n;
  n.diagnostics.learning_error_periods = 1.0;
  EXPECT_THROW(n.validate(), ParamError);
}

using test::readFile;

TEST(DiagnosticsParams, ConfigYamlAndReadmeSayWhatTheTableSays) {
  const std::string yaml = readFile(PROPEML_CONFIG_YAML);
  const std::string readme = readFile(PROPEML_REFERENCE_MD);
  ASSERT_FALSE(yaml.empty());
  ASSERT_FALSE(readme.empty());
  const auto yaml_section = yaml.find("\ndiagnostics:");
  ASSERT_NE(yaml_section, std::string::npos);
  const DiagnosticsParams d{};
  for (const auto& decl : paramTable<DiagnosticsParams>()) {
    const std::string row = markdownRow(decl, "diagnostics/");
    EXPECT_NE(readme.find(row + "\n"), std::string::npos) << "docs/reference.md lacks the row (or it differs):\n" << row;
    const std::string leaf = "\n  " + decl.key + ": " + formatYamlDouble(d.*std::get<0>(decl.member));  // all doubles
    EXPECT_NE(yaml.find(leaf, yaml_section), std::string::npos) << "config/propeml.yaml lacks" << leaf;
  }
}

TEST(TimeJumpDetector, OnlyABackwardStepIsAJumpReportedOnce) {
  TimeJumpDetector d;
  double from = 0.0;
  EXPECT_FALSE(d.observe(1000.0, &from));  // the first reading
  EXPECT_FALSE(d.observe(1000.0));         // equal: sim time standing still
  EXPECT_FALSE(d.observe(1000.5));
  EXPECT_FALSE(d.observe(1030.0));
  EXPECT_TRUE(d.observe(1000.0, &from));  // rosbag play -l starts over
  EXPECT_DOUBLE_EQ(from, 1030.0);
  EXPECT_FALSE(d.observe(1000.0));  // once: the new time is the reference
  EXPECT_FALSE(d.observe(1001.0));
  EXPECT_TRUE(d.observe(0.5, &from));  // a restarted simulator
  EXPECT_DOUBLE_EQ(from, 1001.0);
  EXPECT_FALSE(d.observe(0.6));
  // a tolerance ignores small steps back
  TimeJumpDetector t(0.01);
  EXPECT_FALSE(t.observe(10.0));
  EXPECT_FALSE(t.observe(9.995));
  EXPECT_TRUE(t.observe(9.9));
}

TEST(TimeJumpDetector, ConcurrentReadersOfAMonotonicClockSeeNoJump) {
  // each reading is taken under the detector's lock: readers on several
  // threads cannot record a later reading before an earlier one
  TimeJumpDetector d;
  double clock = 0.0;  // advanced by each reading (under the detector's lock)
  std::atomic<int> jumps{0};
  std::vector<std::thread> threads;
  for (int k = 0; k < 4; ++k) {
    threads.emplace_back([&] {
      for (int i = 0; i < 20000; ++i) {
        if (d.observe([&clock] { return clock += 1e-6; })) ++jumps;
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(jumps.load(), 0);
}

}  // namespace
}  // namespace propeml
