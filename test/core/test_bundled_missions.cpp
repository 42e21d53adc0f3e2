// The bundled missions (data/missions/*): they load without a skipped row,
// the loader's counts match the files, and a causal replay accounts for
// every RSS row.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "propeml/io/mission.h"
#include "propeml/learning/replay.h"

namespace propeml {
namespace {

std::size_t dataLines(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] != '#') ++n;
  }
  return n > 0 ? n - 1 : 0;  // minus the header
}

class BundledMission : public ::testing::TestWithParam<std::string> {};

TEST_P(BundledMission, CountsRoundTripAndReplayAccountsForEveryRow) {
  const std::string dir = std::string(PROPEML_MISSIONS_DIR) + "/" + GetParam();
  LoadReport report;
  auto m = loadMission(dir, &report);
  ASSERT_TRUE(m) << m.error();
  EXPECT_EQ(report.skipped_rows, 0u);
  EXPECT_TRUE(report.warnings.empty()) << report.warnings.front();
  EXPECT_EQ(m->radios.size(), dataLines(dir + "/radios.csv"));
  EXPECT_EQ(m->scans.size(), dataLines(dir + "/scans.csv"));
  EXPECT_EQ(m->rss.size(), dataLines(dir + "/rss.csv"));
  std::size_t poses = 0;
  for (const auto& [id, samples] : m->poses) poses += samples.size();
  EXPECT_EQ(poses, dataLines(dir + "/poses.csv"));
  EXPECT_GE(m->radios.size(), 3u);
  EXPECT_GE(m->scans.size(), 50u);
  EXPECT_GE(m->rss.size(), 1000u);
  EXPECT_GE(m->endTime() - m->startTime(), 120.0);

  FeatureParams fp;
  fp.carrier_frequency_hz = m->carrier_frequency_hz;
  MissionReplay replay(m.value(), MapParams(), fp);
  ReplayStats st;
  std::size_t measured = 0, augmented = 0;
  double last_t = -1e300;
  bool ordered = true;
  st = replay.run([&](const Sample& s) {
    (s.augmented ? augmented : measured)++;
    ordered = ordered && s.t_s >= last_t;
    last_t = s.t_s;
  });
  EXPECT_TRUE(ordered);
  EXPECT_EQ(st.rss_rows, m->rss.size());
  EXPECT_EQ(st.scans_integrated, m->scans.size());
  EXPECT_EQ(st.scans_failed, 0u);
  EXPECT_EQ(st.samples_measured + st.dropped_unknown_position + st.dropped_outlier + st.dropped_degenerate,
            st.rss_rows);
  EXPECT_EQ(st.samples_measured, measured);
  EXPECT_EQ(st.samples_augmented, augmented);
  EXPECT_GT(measured, m->rss.size() * 9 / 10);
}

INSTANTIATE_TEST_SUITE_P(Data, BundledMission, ::testing::Values("mine_seed1", "urban_seed1"));

}  // namespace
}  // namespace propeml
