// propeml_scale_mission --truth-links on a small world: the truth table is
// the radio model's noise-free gain (compared with the mission's own RSS,
// generated without noise) and the route points are the robots' poses.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <string>
#include <sys/wait.h>

#include "propeml/decisions/relay_policy.h"
#include "propeml/io/io.h"
#include "test_util.h"

namespace {

using propeml::CsvTable;

int runGenerator(const std::string& args, std::string* out) {
  FILE* p = popen((std::string(PROPEML_SCALE_MISSION_EXE) + " " + args + " 2>&1").c_str(), "r");
  char buf[4096];
  while (p && std::fgets(buf, sizeof(buf), p)) *out += buf;
  const int rc = p ? pclose(p) : -1;
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

double num(const CsvTable& t, std::size_t r, const char* c) { return t.number(r, c).value(); }

TEST(ScaleMissionTruth, TruthRowsAreTheNoiseFreeGainAndRoutePointsFollowThePoses) {
  const propeml::test::TempDir tmp;
  const std::string dir = tmp / "m";
  std::string out;
  // 2 x 2 pillars (67 x 67 m), 3 robots for 90 s, tiny scans; RSS without noise
  const int rc = runGenerator("--out " + dir +
                                  " --pillars-x 2 --pillars-y 2 --robots 3 --static-radios 3 --duration-s 90"
                                  " --beams 2 --azimuth 8 --rss-noise-db 0 --relay-threshold-dbm -40"
                                  " --relay-spacing-m 5 --truth-links --truth-spacing-m 2",
                              &out);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("truth links:"), std::string::npos) << out;

  auto truth = propeml::TruthLinks::load(dir);
  ASSERT_TRUE(truth) << truth.error();
  auto rp = CsvTable::read(dir + "/route_points.csv");
  auto poses = CsvTable::read(dir + "/poses.csv");
  auto rss = CsvTable::read(dir + "/rss.csv");
  auto radios = CsvTable::read(dir + "/radios.csv");
  ASSERT_TRUE(rp && poses && rss && radios);

  // --- route points follow the poses
  std::map<std::string, std::vector<std::pair<double, Eigen::Vector3d>>> track;  // robot -> poses in time order
  for (std::size_t r = 0; r < poses->rows(); ++r) {
    track[poses->text(r, "radio_id")].emplace_back(
        num(*poses, r, "t_s"), Eigen::Vector3d(num(*poses, r, "x_m"), num(*poses, r, "y_m"), num(*poses, r, "z_m")));
  }
  // point at (robot, t text): id
  std::map<std::pair<std::string, std::string>, std::string> point_at;
  std::map<std::string, std::vector<std::size_t>> robot_rows;
  ASSERT_EQ(rp->text(0, "point_id"), "base");
  EXPECT_EQ(rp->text(0, "robot_id"), "");
  EXPECT_NEAR((Eigen::Vector3d(num(*rp, 0, "x_m"), num(*rp, 0, "y_m"), num(*rp, 0, "z_m")) - track["base"][0].second)
                  .norm(),
              0.0, 1e-9);
  for (std::size_t r = 1; r < rp->rows(); ++r) robot_rows[rp->text(r, "robot_id")].push_back(r);
  ASSERT_EQ(robot_rows.size(), 3u);
  for (const auto& [robot, rows] : robot_rows) {
    const auto& tr = track.at(robot);
    std::size_t k = 0;  // index into the robot's poses
    double path_since = 0.0;
    for (std::size_t n = 0; n < rows.size(); ++n) {
      const std::size_t r = rows[n];
      const double t = num(*rp, r, "t_s");
      const Eigen::Vector3d p(num(*rp, r, "x_m"), num(*rp, r, "y_m"), num(*rp, r, "z_m"));
      if (n == 0) {
        EXPECT_EQ(t, tr[0].first) << robot;  // the first at the first pose
      } else {
        // path along the poses since the previous point: >= 2 m, < 2 m + one pose step (0.5 m at 1 m/s)
        path_since = 0.0;
        const std::size_t k0 = k;
        while (k + 1 < tr.size() && tr[k].first < t - 1e-9) {
          path_since += (tr[k + 1].second - tr[k].second).norm();
          ++k;
        }
        ASSERT_GT(k, k0) << robot << " point " << n;
        EXPECT_GE(path_since, 2.0 - 0.01) << robot << " point " << n;
        EXPECT_LT(path_since, 2.5 + 0.01) << robot << " point " << n;
      }
      ASSERT_EQ(tr[k].first, t) << robot << " point " << n << ": not at a pose time";
      EXPECT_LT((tr[k].second - p).norm(), 1e-9) << robot << " point " << n;
      point_at[{robot, rp->text(r, "t_s")}] = rp->text(r, "point_id");
    }
    double rest = 0.0;  // the route after the last point is shorter than the spacing
    for (std::size_t j = k; j + 1 < tr.size(); ++j) rest += (tr[j + 1].second - tr[j].second).norm();
    EXPECT_LT(rest, 2.0) << robot;
    EXPECT_GT(rows.size(), 30u) << robot;  // ~88 m of path
  }

  // --- truth rows == the mission's noise-free RSS - tx power, where both ends stand on route points
  std::map<std::string, double> power;
  for (std::size_t r = 0; r < radios->rows(); ++r) power[radios->text(r, "radio_id")] = num(*radios, r, "tx_power_dbm");
  auto pointOf = [&](const std::string& radio, const std::string& t) -> std::string {
    if (radio == "base") return "base";
    const auto it = point_at.find({radio, t});
    return it == point_at.end() ? "" : it->second;
  };
  std::set<std::pair<std::string, std::string>> reported;  // (tx point, rx point) heard
  std::set<std::string> report_times;
  std::size_t compared = 0;
  for (std::size_t r = 0; r < rss->rows(); ++r) {
    const std::string t = rss->text(r, "t_s"), tx = rss->text(r, "tx_id"), rx = rss->text(r, "rx_id");
    report_times.insert(t);
    const std::string a = pointOf(tx, t), b = pointOf(rx, t);
    if (a.empty() || b.empty()) continue;  // a relay, or a robot between two route points
    reported.insert({a, b});
    const double g = truth->gainDb(std::size_t(truth->find(a)), std::size_t(truth->find(b)));
    ASSERT_TRUE(std::isfinite(g)) << a << "," << b << " heard at " << t << " but no truth row";
    EXPECT_NEAR(g, num(*rss, r, "rss_dbm") - power.at(tx), 0.0051) << a << "," << b << " at " << t;
    ++compared;
  }
  EXPECT_GT(compared, 200u);
  // and every truth row between two such points at one time, loud enough for a 20 dBm transmitter, was heard
  std::size_t checked = 0;
  std::map<std::string, std::vector<std::string>> at_time;  // t -> points on robots at t
  for (const auto& [key, id] : point_at) at_time[key.second].push_back(id);
  for (const auto& [t, ids] : at_time) {
    std::vector<std::string> all = ids;
    all.push_back("base");
    for (std::size_t i = 0; i < all.size(); ++i) {
      for (std::size_t j = i + 1; j < all.size(); ++j) {
        const long a = truth->find(all[i]), b = truth->find(all[j]);
        const double g = truth->gainDb(std::size_t(a), std::size_t(b));
        const double d = (truth->point(std::size_t(a)).position_m - truth->point(std::size_t(b)).position_m).norm();
        if (d < 0.5 || !std::isfinite(g) || 20.0 + g < -92.0 + 0.01) continue;
        if (!report_times.count(t)) continue;  // only the times rss.csv has (every 2 s)
        EXPECT_TRUE(reported.count({all[i], all[j]}) && reported.count({all[j], all[i]}))
            << all[i] << "," << all[j] << " at " << t << ": truth " << g << " dB but not reported";
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 200u);
  // no row is weaker than the sensitivity at the strongest power (-92 dBm - 20 dBm)
  std::size_t below = 0;
  for (std::size_t i = 0; i < truth->size(); ++i) {
    for (std::size_t j = i + 1; j < truth->size(); ++j) {
      const double g = truth->gainDb(i, j);
      if (std::isfinite(g) && g < -112.0) ++below;
    }
  }
  EXPECT_EQ(below, 0u);
}

TEST(ScaleMissionTruth, RefusesANonPositiveSpacing) {
  const propeml::test::TempDir tmp;
  std::string out;
  EXPECT_EQ(runGenerator("--out " + (tmp / "m") + " --truth-links --truth-spacing-m 0", &out), 2) << out;
  EXPECT_NE(out.find("--truth-spacing-m must be > 0"), std::string::npos) << out;
}

}  // namespace
