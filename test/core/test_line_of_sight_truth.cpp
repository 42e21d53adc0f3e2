// The true line of sight of RSS rows (rss.csv's optional `los` column): the
// loader reads it, samples carry it, and visibilityAgreement() scores the
// map's visibility classes against it per pair kind.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "propeml/learning/evaluation.h"
#include "propeml/io/io.h"
#include "propeml/io/mission.h"
#include "propeml/learning/replay.h"
#include "test_util.h"

namespace propeml {
namespace {

/// A mission of a base and a robot (poses every second from 0 to `end_s`)
/// with the given rss.csv text, in `tmp` (which the caller keeps alive).
std::string writeMission(const test::TempDir& tmp, const std::string& rss, int end_s = 10) {
  const std::string& dir = tmp.path();
  std::ofstream(dir + "/mission.yaml") << "format: propeml-mission/1\nname: los\nframe_id: map\n"
                                          "carrier_frequency_hz: 2.4e9\nnoise_floor_dbm: -94\n";
  std::ofstream(dir + "/radios.csv") << "radio_id,kind,tx_power_dbm\nbase,base,20\nr1,robot,20\n";
  std::string poses = "t_s,radio_id,x_m,y_m,z_m\n0,base,0,0,1\n";
  for (int t = 0; t <= end_s; ++t) poses += std::to_string(t) + ",r1," + std::to_string(1 + t) + ",0,1\n";
  std::ofstream(dir + "/poses.csv") << poses;
  std::ofstream(dir + "/scans.csv") << "t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n";
  std::ofstream(dir + "/rss.csv") << rss;
  return dir;
}

TEST(LineOfSightTruth, LoaderReadsTheOptionalLosColumn) {
  const auto tmp = test::tempDir();
  const std::string dir = writeMission(tmp,
      "t_s,tx_id,rx_id,rss_dbm,los\n1,base,r1,-40,1\n2,base,r1,-50,0\n3,base,r1,-60,\n4,r1,base,-61,yes\n"
      "5,r1,base,-62,2\n");
  LoadReport report;
  auto m = loadMission(dir, &report);
  ASSERT_TRUE(m) << m.error();
  ASSERT_EQ(m->rss.size(), 5u);  // a bad los cell keeps its row
  EXPECT_EQ(m->rss[0].true_los, 1);
  EXPECT_EQ(m->rss[1].true_los, 0);
  EXPECT_EQ(m->rss[2].true_los, -1);  // empty: unknown
  EXPECT_EQ(m->rss[3].true_los, -1);
  EXPECT_EQ(m->rss[4].true_los, -1);
  EXPECT_EQ(report.skipped_rows, 0u);
  ASSERT_EQ(report.warnings.size(), 2u);
  EXPECT_EQ(report.warnings[0], dir + "/rss.csv:5: column 'los': 'yes' is not 0, 1 or empty (line of sight unknown)");
  EXPECT_NE(report.warnings[1].find("rss.csv:6: column 'los': '2' is not 0, 1 or empty"), std::string::npos);
}

TEST(LineOfSightTruth, NoColumnMeansUnknown) {
  const auto tmp = test::tempDir();
  auto m = loadMission(writeMission(tmp, "t_s,tx_id,rx_id,rss_dbm\n1,base,r1,-40\n"));
  ASSERT_TRUE(m) << m.error();
  ASSERT_EQ(m->rss.size(), 1u);
  EXPECT_EQ(m->rss[0].true_los, -1);
  EXPECT_TRUE(visibilityAgreement(MissionReplay(m.value(), MapParams(), FeatureParams()).runAll(), m.value())
                  .empty());
}

TEST(LineOfSightTruth, MeasuredSamplesCarryItAugmentedOnesDoNot) {
  // reports at 1 and 2 s, then 200 s of silence: augmented samples after 122 s
  const auto tmp = test::tempDir();
  auto m = loadMission(writeMission(tmp, "t_s,tx_id,rx_id,rss_dbm,los\n1,base,r1,-40,1\n2,r1,base,-50,0\n", 200));
  ASSERT_TRUE(m) << m.error();
  MissionReplay replay(m.value(), MapParams(), FeatureParams());
  const auto samples = replay.runAll();
  std::size_t measured = 0, augmented = 0;
  for (const Sample& s : samples) {
    if (s.augmented) {
      ++augmented;
      EXPECT_EQ(s.true_los, -1);
    } else {
      EXPECT_EQ(s.true_los, measured == 0 ? 1 : 0) << s.t_s;
      ++measured;
    }
  }
  EXPECT_EQ(measured, 2u);
  EXPECT_GT(augmented, 0u);

  // ... and the sample CSV has it as a column
  auto csv = CsvTable::parse(sampleCsvHeader() + "\n" + sampleCsvRow(samples[0]) + "\n" +
                                 sampleCsvRow(samples[1]) + "\n" + sampleCsvRow(samples.back()) + "\n",
                             "samples");
  ASSERT_TRUE(csv) << csv.error();
  EXPECT_EQ(csv->text(0, "true_los"), "1");
  EXPECT_EQ(csv->text(1, "true_los"), "0");
  EXPECT_EQ(csv->text(2, "true_los"), "-1");
}

TEST(LineOfSightTruth, PairKindsAreUnordered) {
  EXPECT_EQ(pairKind(RadioKind::kRobot, RadioKind::kBase), "base-robot");
  EXPECT_EQ(pairKind(RadioKind::kBase, RadioKind::kRobot), "base-robot");
  EXPECT_EQ(pairKind(RadioKind::kRobot, RadioKind::kRelay), "relay-robot");
  EXPECT_EQ(pairKind(RadioKind::kRelay, RadioKind::kBase), "base-relay");
  EXPECT_EQ(pairKind(RadioKind::kRelay, RadioKind::kRelay), "relay-relay");
  EXPECT_EQ(pairKind(RadioKind::kRobot, RadioKind::kRobot), "robot-robot");
  EXPECT_EQ(pairKind(RadioKind::kBase, RadioKind::kBase), "base-base");
  EXPECT_EQ(pairKinds().size(), 6u);
}

TEST(LineOfSightTruth, AgreementPerPairKindOnHandMadeSamples) {
  Mission m;
  m.radios = {{"base", RadioKind::kBase, 20}, {"relay1", RadioKind::kRelay, 17},
              {"relay2", RadioKind::kRelay, 17}, {"r1", RadioKind::kRobot, 20}};
  auto sample = [](const std::string& tx, const std::string& rx, int truth, bool visible, bool not_visible,
                   bool augmented = false) {
    Sample s;
    s.tx_id = tx;
    s.rx_id = rx;
    s.true_los = std::int8_t(truth);
    s.features.strictly_visible = visible;
    s.features.strictly_not_visible = not_visible;
    s.augmented = augmented;
    return s;
  };
  const std::vector<Sample> samples = {
      // base-robot, both directions: 3 truly visible (2 strictly visible), 2 blocked (1 strictly not visible)
      sample("base", "r1", 1, true, false), sample("r1", "base", 1, true, false),
      sample("base", "r1", 1, false, false),  // visible, classed neither
      sample("r1", "base", 0, false, true), sample("base", "r1", 0, true, false),  // blocked, classed visible
      // relay-relay: 1 visible classed blocked, 1 blocked classed blocked
      sample("relay1", "relay2", 1, false, true), sample("relay2", "relay1", 0, false, true),
      // relay-robot: only blocked ones
      sample("r1", "relay2", 0, false, false),
      // left out: unknown truth, augmented, a radio not in the mission
      sample("base", "relay1", -1, true, false), sample("base", "relay1", 1, true, false, true),
      sample("ghost", "r1", 1, true, false)};
  const auto a = visibilityAgreement(samples, m);
  ASSERT_EQ(a.size(), 3u);
  ASSERT_TRUE(a.count("base-robot"));
  const VisibilityAgreement& br = a.at("base-robot");
  EXPECT_EQ(br.n_true_visible, 3u);
  EXPECT_EQ(br.n_visible_strictly_visible, 2u);
  EXPECT_DOUBLE_EQ(br.visibleAsStrictlyVisible(), 2.0 / 3.0);
  EXPECT_EQ(br.n_true_blocked, 2u);
  EXPECT_EQ(br.n_blocked_strictly_not_visible, 1u);
  EXPECT_DOUBLE_EQ(br.blockedAsStrictlyNotVisible(), 0.5);
  const VisibilityAgreement& rr = a.at("relay-relay");
  EXPECT_EQ(rr.n_true_visible, 1u);
  EXPECT_DOUBLE_EQ(rr.visibleAsStrictlyVisible(), 0.0);
  EXPECT_EQ(rr.n_true_blocked, 1u);
  EXPECT_DOUBLE_EQ(rr.blockedAsStrictlyNotVisible(), 1.0);
  const VisibilityAgreement& ro = a.at("relay-robot");
  EXPECT_EQ(ro.n_true_visible, 0u);
  EXPECT_TRUE(std::isnan(ro.visibleAsStrictlyVisible()));
  EXPECT_EQ(ro.n_true_blocked, 1u);
  EXPECT_DOUBLE_EQ(ro.blockedAsStrictlyNotVisible(), 0.0);
  EXPECT_FALSE(a.count("base-relay"));  // its only samples were left out
}

}  // namespace
}  // namespace propeml
