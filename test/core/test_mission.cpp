#include <gtest/gtest.h>

#include <sys/stat.h>

#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "propeml/io/io.h"
#include "propeml/io/mission.h"
#include "propeml/learning/replay.h"
#include "propeml/io/synthetic.h"
#include "test_util.h"

namespace propeml {
namespace {

/// A mission written to a fresh temp directory, field by field. The
/// directories write() makes live as long as the fixture (and its copies):
/// a replay reads the scans' PCD files after the load.
struct Fixture {
  std::string yaml =
      "format: propeml-mission/1\nname: fixture\nframe_id: map\ncarrier_frequency_hz: 2.4e9\n"
      "noise_floor_dbm: -94\n";
  std::string radios = "radio_id,kind,tx_power_dbm\nbase,base,20\nrelay1,relay,17\nr1,robot,20\n";
  std::string poses = "t_s,radio_id,x_m,y_m,z_m\n0,base,0,0,1\n0,r1,1,0,1\n10,r1,11,0,1\n";
  std::string scans = "t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n";
  std::string rss = "t_s,tx_id,rx_id,rss_dbm\n5,base,r1,-50\n";
  std::map<std::string, std::vector<Eigen::Vector3f>> clouds;
  mutable std::vector<std::shared_ptr<const test::TempDir>> dirs;

  std::string write() const {
    dirs.push_back(std::make_shared<const test::TempDir>());
    const std::string dir = dirs.back()->path();
    auto put = [&](const std::string& name, const std::string& text) {
      if (text != "<none>") std::ofstream(dir + "/" + name) << text;
    };
    put("mission.yaml", yaml);
    put("radios.csv", radios);
    put("poses.csv", poses);
    put("scans.csv", scans);
    put("rss.csv", rss);
    ::mkdir((dir + "/clouds").c_str(), 0755);
    for (const auto& [name, pts] : clouds) EXPECT_EQ(savePcd(dir + "/" + name, pts).error(), "");
    return dir;
  }
};

Mission load(const Fixture& f, LoadReport* report = nullptr) {
  auto m = loadMission(f.write(), report);
  EXPECT_TRUE(m) << m.error();
  return m ? m.value() : Mission();
}

std::string loadError(const Fixture& f) {
  auto m = loadMission(f.write());
  EXPECT_FALSE(m);
  return m ? "" : m.error();
}

TEST(MissionLoader, ReadsAWellFormedMission) {
  Fixture f;
  f.poses += "3,relay1,5,0,1\n";
  f.rss = "rss_dbm,rx_id,t_s,tx_id,extra\n-60,base,7,r1,x\n-50,r1,5,base,y\n";  // any column order, extras
  const Mission m = load(f);
  EXPECT_EQ(m.name, "fixture");
  EXPECT_EQ(m.frame_id, "map");
  EXPECT_DOUBLE_EQ(m.carrier_frequency_hz, 2.4e9);
  EXPECT_DOUBLE_EQ(m.noise_floor_dbm, -94.0);
  ASSERT_EQ(m.radios.size(), 3u);
  EXPECT_EQ(m.radio("relay1")->kind, RadioKind::kRelay);
  EXPECT_TRUE(m.radio("base")->isStatic());
  EXPECT_FALSE(m.radio("r1")->isStatic());
  EXPECT_DOUBLE_EQ(m.radio("relay1")->tx_power_dbm, 17.0);
  EXPECT_EQ(m.radio("nope"), nullptr);
  ASSERT_EQ(m.rss.size(), 2u);
  EXPECT_DOUBLE_EQ(m.rss[0].t_s, 5.0);  // sorted by time
  EXPECT_EQ(m.rss[1].tx_id, "r1");
  EXPECT_EQ(m.poses.at("r1").size(), 2u);
  EXPECT_DOUBLE_EQ(m.startTime(), 0.0);
  EXPECT_DOUBLE_EQ(m.endTime(), 10.0);
}

TEST(MissionLoader, StructuralProblemsAreErrorsNamingFileAndLine) {
  struct Case {
    const char* what;
    void (*mutate)(Fixture&);
    const char* message;
  };
  const Case cases[] = {
      {"no yaml", [](Fixture& f) { f.yaml = "<none>"; }, "mission.yaml: cannot open"},
      {"format", [](Fixture& f) { f.yaml.replace(f.yaml.find("/1"), 2, "/2"); }, "mission.yaml:1: format"},
      {"missing key", [](Fixture& f) { f.yaml = "format: propeml-mission/1\nname: x\nframe_id: map\nnoise_floor_dbm: -94\n"; },
       "missing required key 'carrier_frequency_hz'"},
      {"bad number", [](Fixture& f) { f.yaml.replace(f.yaml.find("-94"), 3, "low"); },
       "mission.yaml:5: noise_floor_dbm: 'low' is not a finite number"},
      {"not flat", [](Fixture& f) { f.yaml += "radios:\n  - base\n"; }, "mission.yaml:7: expected 'key: value'"},
      {"no radios.csv", [](Fixture& f) { f.radios = "<none>"; }, "radios.csv: cannot open"},
      {"radios column", [](Fixture& f) { f.radios = "radio_id,kind\nbase,base\n"; },
       "radios.csv: missing column(s): tx_power_dbm"},
      {"bad kind", [](Fixture& f) { f.radios += "x,drone,20\n"; }, "radios.csv:5: kind 'drone'"},
      {"duplicate", [](Fixture& f) { f.radios += "base,relay,20\n"; }, "radios.csv:5: duplicated radio_id 'base'"},
      {"bad power", [](Fixture& f) { f.radios += "x,relay,loud\n"; }, "radios.csv:5: column 'tx_power_dbm'"},
      {"no radio", [](Fixture& f) { f.radios = "radio_id,kind,tx_power_dbm\n"; }, "radios.csv: no radio"},
      {"poses column", [](Fixture& f) { f.poses = "t_s,radio_id,x_m,y_m\n"; }, "poses.csv: missing column(s): z_m"},
      {"ragged rss", [](Fixture& f) { f.rss += "6,base,r1\n"; }, "rss.csv:3: 3 cells, the header has 4"},
      {"no scans.csv", [](Fixture& f) { f.scans = "<none>"; }, "scans.csv: cannot open"},
      {"time span", [](Fixture& f) { f.rss += "1700000000,base,r1,-50\n"; }, "more than 7 days"},
  };
  for (const Case& c : cases) {
    Fixture f;
    c.mutate(f);
    const std::string err = loadError(f);
    EXPECT_NE(err.find(c.message), std::string::npos) << c.what << ": " << err;
  }
}

TEST(MissionLoader, BadRowsAreSkippedWithACountedWarning) {
  Fixture f;
  f.yaml += "colour: blue\n";
  f.poses += "1,ghost,0,0,0\n2,r1,nan,0,1\n3,r1,x,0,1\n";
  f.scans += "1,r1,0,0,1,clouds/missing.pcd\n2,r1,0,0,1,clouds/a.pcd\n";
  f.clouds["clouds/a.pcd"] = {{3, 0, 1}};
  f.rss += "6,ghost,r1,-50\n6,base,ghost,-50\n6,r1,r1,-50\n6,base,r1,inf\n6,base,r1,\n";
  LoadReport report;
  auto m = loadMission(f.write(), &report);
  ASSERT_TRUE(m) << m.error();
  EXPECT_EQ(report.skipped_rows, 3u + 1u + 5u);
  EXPECT_EQ(m->poses.at("r1").size(), 2u);
  EXPECT_EQ(m->scans.size(), 1u);
  EXPECT_EQ(m->rss.size(), 1u);
  auto has = [&](const std::string& s) {
    for (const auto& w : report.warnings) {
      if (w.find(s) != std::string::npos) return true;
    }
    ADD_FAILURE() << "no warning with: " << s;
    return false;
  };
  has("mission.yaml:6: unknown key 'colour'");
  has("poses.csv:5: unknown radio_id 'ghost'");
  has("poses.csv:6: column 'x_m': 'nan' is not finite");
  has("poses.csv:7: column 'x_m': 'x' is not a number");
  has("scans.csv:2: PCD file");
  has("rss.csv:3: unknown tx_id 'ghost'");
  has("rss.csv:4: unknown rx_id 'ghost'");
  has("rss.csv:5: tx_id == rx_id");
  has("rss.csv:6: column 'rss_dbm': 'inf' is not finite");
  has("rss.csv:7: column 'rss_dbm': empty cell");
}

TEST(RadioTracks, InterpolationAndTheOneSecondRule) {
  Fixture f;
  f.poses = "t_s,radio_id,x_m,y_m,z_m\n0,r1,0,0,1\n1,r1,2,0,1\n5,r1,10,0,1\n20,base,0,0,0\n";
  const Mission m = load(f);
  const RadioTracks tracks(m, TrackParams());
  EXPECT_TRUE(tracks.at("r1", 0.5).known());
  EXPECT_TRUE(tracks.at("r1", 0.5).position.isApprox(Eigen::Vector3d(1, 0, 1)));
  // 1 .. 5 s: interpolated while a sample is within 1 s
  EXPECT_TRUE(tracks.at("r1", 2.0).known());
  EXPECT_TRUE(tracks.at("r1", 2.0).position.isApprox(Eigen::Vector3d(4, 0, 1)));
  EXPECT_FALSE(tracks.at("r1", 2.01).known());
  EXPECT_FALSE(tracks.at("r1", 3.99).known());
  EXPECT_TRUE(tracks.at("r1", 4.0).known());
  // before the first / after the last sample: held for 1 s
  EXPECT_TRUE(tracks.at("r1", -1.0).known());
  EXPECT_TRUE(tracks.at("r1", -1.0).position.isApprox(Eigen::Vector3d(0, 0, 1)));
  EXPECT_FALSE(tracks.at("r1", -1.01).known());
  EXPECT_TRUE(tracks.at("r1", 6.0).position.isApprox(Eigen::Vector3d(10, 0, 1)));
  EXPECT_FALSE(tracks.at("r1", 6.01).known());
  // static radio: unknown before its first row, then where it was put, forever
  EXPECT_FALSE(tracks.at("base", 19.9).known());
  EXPECT_TRUE(tracks.at("base", 20.0).known());
  EXPECT_TRUE(tracks.at("base", 5000.0).known());
  EXPECT_FALSE(tracks.at("relay1", 30.0).known());  // no pose at all
  EXPECT_FALSE(tracks.at("ghost", 1.0).known());
}

TEST(RadioTracks, StaticRadioFarFromItsMedianIsAnOutlier) {
  Fixture f;
  f.poses = "t_s,radio_id,x_m,y_m,z_m\n0,base,0,0,1\n10,base,0.5,0,1\n20,base,40,0,1\n30,base,0.2,0,1\n";
  const Mission m = load(f);
  const RadioTracks tracks(m, TrackParams());
  EXPECT_TRUE(tracks.at("base", 15).known());
  EXPECT_EQ(tracks.at("base", 25).status, RadioPosition::Status::kOutlier);
  EXPECT_TRUE(tracks.at("base", 35).known());
  TrackParams bad;
  bad.max_pose_gap_s = 0;
  EXPECT_THROW(RadioTracks(m, bad), ParamError);
}

TEST(RadioTracks, LiveSamplesOfUnknownRadiosOrNonFiniteValuesAreErrors) {
  RadioTracks tracks{TrackParams()};
  const Expected<void> unknown = tracks.addSample("r1", {1.0, Eigen::Vector3d(1, 2, 3)});
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error(), "position of an unknown radio 'r1'");
  tracks.addRadio("r1", false);
  ASSERT_EQ(tracks.addSample("r1", {1.0, Eigen::Vector3d(1, 2, 3)}).error(), "");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const Expected<void> bad_t = tracks.addSample("r1", {nan, Eigen::Vector3d(5, 5, 5)});
  ASSERT_FALSE(bad_t);
  EXPECT_NE(bad_t.error().find("radio 'r1': position sample"), std::string::npos) << bad_t.error();
  EXPECT_NE(bad_t.error().find("not finite"), std::string::npos) << bad_t.error();
  EXPECT_FALSE(tracks.addSample("r1", {2.0, Eigen::Vector3d(nan, 0, 0)}));
  EXPECT_FALSE(tracks.addSample("r1", {2.0, Eigen::Vector3d(0, std::numeric_limits<double>::infinity(), 0)}));
  // the refused samples changed nothing: the one good sample, held for 1 s
  EXPECT_TRUE(tracks.at("r1", 2.0).position.isApprox(Eigen::Vector3d(1, 2, 3)));
  EXPECT_FALSE(tracks.at("r1", 2.01).known());
}

// --- replay ------------------------------------------------------------------------

/// Two static radios known from t = 0 and one report at t = 10; the mission
/// lasts until `end_s` (a late pose row of the base).
Fixture silentPair(double end_s) {
  Fixture f;
  f.radios = "radio_id,kind,tx_power_dbm\nbase,base,20\nrelay1,relay,17\n";
  f.poses = "t_s,radio_id,x_m,y_m,z_m\n0,base,0,0,1\n0,relay1,30,0,1\n" + std::to_string(end_s) + ",base,0,0,1\n";
  f.rss = "t_s,tx_id,rx_id,rss_dbm\n10,relay1,base,-70\n";
  return f;
}

TEST(Replay, SilentFor120SecondsGetsNoiseFloorSamples) {
  {
    const Fixture f = silentPair(130);
    const Mission m = load(f);
    MissionReplay replay(m, MapParams(), FeatureParams());
    ReplayStats st;
    const auto samples = replay.runAll(&st);
    EXPECT_EQ(st.samples_measured, 1u);
    ASSERT_EQ(st.samples_augmented, 1u);  // at t = 130: silent since the report at t = 10
    const Sample& a = samples.back();
    EXPECT_TRUE(a.augmented);
    EXPECT_DOUBLE_EQ(a.t_s, 130.0);
    EXPECT_EQ(a.tx_id, "base");
    EXPECT_DOUBLE_EQ(a.rss_dbm, -94.0);
    EXPECT_DOUBLE_EQ(a.path_loss_db, 20.0 + 94.0);
    EXPECT_DOUBLE_EQ(samples.front().path_loss_db, 17.0 + 70.0);
  }
  {
    const Fixture f = silentPair(129);  // silent for 119 s only
    const Mission m = load(f);
    MissionReplay replay(m, MapParams(), FeatureParams());
    ReplayStats st;
    replay.runAll(&st);
    EXPECT_EQ(st.samples_augmented, 0u);
  }
  {
    const Fixture f = silentPair(135.5);  // one per pair per second: 130 .. 135
    const Mission m = load(f);
    MissionReplay replay(m, MapParams(), FeatureParams());
    ReplayStats st;
    replay.runAll(&st);
    EXPECT_EQ(st.samples_augmented, 6u);
    ReplayParams off;
    off.augment = false;
    MissionReplay none(m, MapParams(), FeatureParams(), off);
    none.runAll(&st);
    EXPECT_EQ(st.samples_augmented, 0u);
  }
}

TEST(Replay, DropsRowsWithUnknownOrOutlierPositions) {
  Fixture f;
  f.poses = "t_s,radio_id,x_m,y_m,z_m\n0,base,0,0,1\n10,base,0,0.5,1\n20,base,50,0,1\n30,base,0,0,1\n"
            "0,r1,5,0,1\n1,r1,6,0,1\n";
  f.rss = "t_s,tx_id,rx_id,rss_dbm\n0.5,base,r1,-40\n1.5,base,r1,-40\n5,r1,base,-40\n25,base,r1,-40\n";
  const Mission m = load(f);
  ReplayParams rp;
  rp.augment = false;
  MissionReplay replay(m, MapParams(), FeatureParams(), rp);
  ReplayStats st;
  const auto samples = replay.runAll(&st);
  EXPECT_EQ(st.rss_rows, 4u);
  EXPECT_EQ(st.samples_measured, 2u);  // 0.5 s and 1.5 s (r1 within 1 s of its last sample)
  EXPECT_EQ(st.dropped_unknown_position, 1u);  // 5 s
  EXPECT_EQ(st.dropped_outlier, 1u);           // 25 s: base at its outlier row
  ASSERT_EQ(samples.size(), 2u);
  EXPECT_TRUE(samples[0].rx.isApprox(Eigen::Vector3d(5.5, 0, 1)));
}

TEST(Replay, ALaterScanDoesNotChangeAnEarlierRowsFeatures) {
  // A wall between base and r1 is scanned at t = 20, after the first report
  // (t = 10) and before the second (t = 30).
  Fixture f;
  f.radios = "radio_id,kind,tx_power_dbm\nbase,base,20\nr1,robot,20\n";
  f.poses = "t_s,radio_id,x_m,y_m,z_m\n0,base,0.2,0.2,1.2\n";
  for (int t = 0; t <= 40; ++t) f.poses += std::to_string(t) + ",r1,20.2,0.2,1.2\n";
  f.rss = "t_s,tx_id,rx_id,rss_dbm\n10,base,r1,-60\n30,base,r1,-80\n";
  std::vector<Eigen::Vector3f> wall;
  for (float y = -3.0f; y <= 3.0f; y += 0.25f) {
    for (float z = 0.0f; z <= 3.0f; z += 0.25f) wall.emplace_back(10.2f, y, z);
  }
  f.scans += "20,r1,8.2,0.2,1.2,wall.pcd\n";
  f.clouds["wall.pcd"] = wall;
  const Mission m = load(f);
  ReplayParams rp;
  rp.augment = false;
  MissionReplay replay(m, MapParams(), FeatureParams(), rp);
  ReplayStats st;
  const auto samples = replay.runAll(&st);
  ASSERT_EQ(samples.size(), 2u);
  EXPECT_EQ(st.scans_integrated, 1u);
  EXPECT_EQ(samples[0].features.n_occupied, 0);  // the map at t = 10 had no wall
  // nothing known but the antennas' own voxels (features.end_clearance_m: air)
  EXPECT_EQ(samples[0].features.n_unknown, samples[0].features.n_voxels() - 2);
  EXPECT_EQ(samples[0].features.n_free, 2);
  EXPECT_GT(samples[1].features.n_occupied, 0);  // at t = 30 it has
  EXPECT_TRUE(samples[1].features.strictly_not_visible);

  // The same first row without any scan at all: identical features.
  Fixture g = f;
  g.scans = "t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n";
  g.clouds.clear();
  const Mission m2 = load(g);
  MissionReplay replay2(m2, MapParams(), FeatureParams(), rp);
  const auto samples2 = replay2.runAll();
  ASSERT_EQ(samples2.size(), 2u);
  EXPECT_EQ(linkFeatureValues(samples2[0].features), linkFeatureValues(samples[0].features));
}

TEST(Replay, SampleCsvHasOneValuePerColumn) {
  Sample s;
  s.tx_id = "a";
  s.rx_id = "b";
  s.features.distance_m = 4;
  const auto header = CsvTable::parse(sampleCsvHeader() + "\n" + sampleCsvRow(s) + "\n", "samples");
  ASSERT_TRUE(header) << header.error();
  EXPECT_EQ(header->number(0, "distance_m").value(), 4.0);
  EXPECT_EQ(header->text(0, "tx_id"), "a");
}

}  // namespace
}  // namespace propeml
