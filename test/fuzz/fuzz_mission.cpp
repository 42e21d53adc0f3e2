// libFuzzer target: the mission loader (loadMission), one file kind at a time.
// Input: a selector byte (% 5: mission.yaml, radios.csv, poses.csv, scans.csv,
// rss.csv) and that file's text; the other four files are a small valid
// mission (the first rows of data/missions/mine_seed1). The loaded mission's
// invariants are checked and its radio tracks queried.
#include <cmath>
#include <cstdint>
#include <string>

#include "fuzz_util.h"
#include "propeml/io/io.h"
#include "propeml/io/mission.h"

namespace {

const char* const kFiles[5] = {"mission.yaml", "radios.csv", "poses.csv", "scans.csv", "rss.csv"};

const char* const kTemplate[5] = {
    "format: propeml-mission/1\nname: fuzz\nframe_id: map\ncarrier_frequency_hz: 2.4e+09\nnoise_floor_dbm: -94\n"
    "description: \"template\"\n",
    "radio_id,kind,tx_power_dbm\nbase,base,20\nrelay_robot1_1,relay,17\nrobot1,robot,20\nrobot2,robot,20\n",
    "t_s,radio_id,x_m,y_m,z_m\n0.000,base,7.535,7.535,1.500\n0.000,robot1,7.535,7.535,0.900\n"
    "0.000,robot2,7.535,7.535,0.900\n0.500,robot1,7.535,8.035,0.900\n1.000,robot1,7.535,8.535,0.900\n"
    "2.000,relay_robot1_1,7.535,9.0,0.900\n",
    "t_s,robot_id,origin_x_m,origin_y_m,origin_z_m,file\n0.000,robot1,7.535,7.535,0.700,clouds/robot1_000000.pcd\n"
    "2.000,robot2,7.535,7.535,0.700,clouds/robot2_000020.pcd\n",
    "t_s,tx_id,rx_id,rss_dbm,los\n0.000,base,robot1,-10.23,1\n0.000,base,robot2,-7.17,1\n"
    "0.000,robot1,base,-12.50,\n2.000,base,robot1,-22.46,0\n"};

const std::string& missionDir() {
  static const std::string dir = [] {
    const std::string d = propeml_fuzz::scratchDir() + "/mission";
    ::mkdir(d.c_str(), 0777);
    ::mkdir((d + "/clouds").c_str(), 0777);
    const std::vector<Eigen::Vector3f> pts = {{1, 2, 3}, {4, 5, 6}};
    for (const char* c : {"/clouds/robot1_000000.pcd", "/clouds/robot2_000020.pcd"}) {
      if (!propeml::savePcd(d + c, pts)) propeml_fuzz::fail("cannot write the template clouds");
    }
    for (int k = 0; k < 5; ++k) propeml_fuzz::writeFile(d + "/" + kFiles[k], std::string(kTemplate[k]));
    return d;
  }();
  return dir;
}

void check(const propeml::Mission& m) {
  using propeml_fuzz::fail;
  if (m.radios.empty()) fail("a mission without radios loaded");
  double prev = -INFINITY;
  for (const auto& s : m.scans) {
    if (!std::isfinite(s.t_s) || s.t_s < prev || !s.origin.allFinite()) fail("scans not finite / not sorted");
    prev = s.t_s;
  }
  prev = -INFINITY;
  for (const auto& r : m.rss) {
    if (!std::isfinite(r.t_s) || r.t_s < prev || !std::isfinite(r.rss_dbm)) fail("rss not finite / not sorted");
    if (r.tx_id == r.rx_id || !m.radio(r.tx_id) || !m.radio(r.rx_id)) fail("rss row of a bad radio pair");
    if (r.true_los < -1 || r.true_los > 1) fail("true_los out of range");
    prev = r.t_s;
  }
  for (const auto& [id, samples] : m.poses) {
    if (!m.radio(id)) fail("pose of an unknown radio");
    for (std::size_t i = 0; i < samples.size(); ++i) {
      if (!std::isfinite(samples[i].t_s) || !samples[i].position.allFinite()) fail("pose not finite");
      if (i > 0 && samples[i].t_s < samples[i - 1].t_s) fail("poses not sorted");
    }
  }
  const double t0 = m.startTime(), t1 = m.endTime();
  if (!(t0 <= t1) || t1 - t0 > propeml::kMaxMissionSpan_s) fail("mission span");
  const propeml::RadioTracks tracks(m, propeml::TrackParams());
  for (const auto& r : m.radios) {
    for (double t : {t0, 0.5 * (t0 + t1), t1, t1 + 10.0}) {
      const auto p = tracks.at(r.id, t);
      if (p.known() && !p.position.allFinite()) fail("track position not finite");
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const int kind = data[0] % 5;
  const std::string& dir = missionDir();
  const std::string path = dir + "/" + kFiles[kind];
  propeml_fuzz::writeFile(path, data + 1, size - 1);
  propeml::LoadReport report;
  auto m = propeml::loadMission(dir, &report);
  if (m) check(m.value());
  propeml_fuzz::writeFile(path, std::string(kTemplate[kind]));  // back to the template
  return 0;
}
