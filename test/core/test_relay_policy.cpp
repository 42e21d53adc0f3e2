// Relay policies on missions with a truth link table (propeml_relays).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <optional>
#include <fstream>
#include <string>
#include <vector>
#include <unistd.h>

#include "propeml/io/io.h"
#include "propeml/models/model_set.h"
#include "propeml/models/models.h"
#include "propeml/learning/online_learner.h"
#include "propeml/decisions/relay_policy.h"
#include "test_util.h"

namespace propeml {
namespace {

std::vector<RoutePoint> line(int n, double spacing_m, const std::string& robot) {
  std::vector<RoutePoint> p;
  p.push_back({"base", {0, 0, 1.5}, "", 0.0});
  for (int i = 0; i < n; ++i) {
    char id[32];
    std::snprintf(id, sizeof id, "%s_p%04d", robot.c_str(), i);
    p.push_back({id, {i * spacing_m, 0, 0.9}, robot, i * spacing_m});  // 1 m/s
  }
  return p;
}

/// A straight corridor along x: every pair of points has path gain
/// -40 - slope * distance [dB].
TruthLinks corridor(int n, double slope_db_per_m = 1.0) {
  const auto pts = line(n, 2.0, "robot1");
  std::vector<TruthLinks::Gain> g;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    for (std::size_t j = i + 1; j < pts.size(); ++j) {
      g.push_back({pts[i].id, pts[j].id, -40.0 - slope_db_per_m * (pts[i].position_m - pts[j].position_m).norm()});
    }
  }
  auto t = TruthLinks::create(pts, g);
  EXPECT_TRUE(t.ok()) << t.error();
  return t.value();
}

/// The corridor's gains, except that the base reaches nothing beyond x = 40 m
/// (a wall no model knows of): those pairs have no truth row. With a
/// `band_gain_db`, the base's links to the points in (40, 50] m have that
/// gain instead (none beyond 50 m).
Expected<TruthLinks> wallCorridor(std::optional<double> band_gain_db = std::nullopt) {
  auto pts = line(51, 2.0, "robot1");
  std::vector<TruthLinks::Gain> g;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    for (std::size_t j = i + 1; j < pts.size(); ++j) {
      const double x = pts[j].position_m.x();
      if (pts[i].id == "base" && x > 40.5) {
        if (band_gain_db && x <= 50.5) g.push_back({pts[i].id, pts[j].id, *band_gain_db});
        continue;
      }
      g.push_back({pts[i].id, pts[j].id, -40.0 - (pts[i].position_m - pts[j].position_m).norm()});
    }
  }
  return TruthLinks::create(pts, g);
}

/// A base at x = 0 and robot1 driving along x at 1 m/s for `duration_s` (no scans).
Mission corridorMission(double duration_s) {
  Mission m;
  m.name = "corridor";
  m.radios = {{"base", RadioKind::kBase, 20.0}, {"robot1", RadioKind::kRobot, 20.0}};
  m.poses["base"] = {{0.0, {0, 0, 1.5}}};
  for (int t = 0; t <= int(duration_s); ++t) m.poses["robot1"].push_back({double(t), {double(t), 0, 0.9}});
  return m;
}

TEST(RelayPolicy, TruthTableLookupsAndErrors) {
  const TruthLinks t = corridor(4);
  ASSERT_EQ(t.size(), 5u);
  const long a = t.find("base"), b = t.find("robot1_p0002");
  ASSERT_GE(a, 0);
  ASSERT_GE(b, 0);
  EXPECT_NEAR(t.gainDb(std::size_t(a), std::size_t(b)), -40.0 - std::hypot(4.0, 0.6), 1e-4);
  EXPECT_EQ(t.gainDb(std::size_t(a), std::size_t(b)), t.gainDb(std::size_t(b), std::size_t(a)));
  EXPECT_EQ(t.gainDb(1, 1), std::numeric_limits<double>::infinity());
  EXPECT_EQ(t.find("nope"), -1);

  auto pts = line(2, 2.0, "r");
  EXPECT_FALSE(TruthLinks::create(pts, {{"base", "zz", -50}}).ok());          // unknown point
  EXPECT_FALSE(TruthLinks::create(pts, {{"base", "base", -50}}).ok());        // a point with itself
  EXPECT_FALSE(TruthLinks::create(pts, {{"base", "r_p0000", -50}, {"r_p0000", "base", -51}}).ok());  // twice
  EXPECT_FALSE(TruthLinks::create(pts, {{"base", "r_p0000", std::nan("")}}).ok());
  auto dup = pts;
  dup.push_back(pts[1]);
  EXPECT_FALSE(TruthLinks::create(dup, {}).ok());
  EXPECT_FALSE(TruthLinks::create({}, {}).ok());
  // a missing pair: no link
  auto sparse = TruthLinks::create(pts, {{"base", "r_p0000", -50}});
  ASSERT_TRUE(sparse.ok());
  EXPECT_EQ(sparse->gainDb(0, 2), -std::numeric_limits<double>::infinity());
}

TEST(RelayPolicy, RobotPointIsTheNearestAlreadyPassedElseTheNearestOfAll) {
  const TruthLinks t = corridor(10);  // robot1 points at x = 0, 2, ..., 18, passed at t = x
  // at t = 5 the robot has passed x = 0, 2, 4 only: at x = 9 it still stands at x = 4's point
  EXPECT_EQ(t.point(t.robotPoint("robot1", {9, 0, 0.9}, 5.0)).id, "robot1_p0002");
  EXPECT_EQ(t.point(t.robotPoint("robot1", {9.2, 0, 0.9}, 100.0)).id, "robot1_p0005");  // 10 is nearest
  // beyond the table's points: the nearest that exists
  EXPECT_EQ(t.point(t.robotPoint("robot1", {50, 0, 0.9}, 100.0)).id, "robot1_p0009");
  // a robot without points: the nearest point of all
  EXPECT_EQ(t.point(t.robotPoint("robot2", {0.1, 0, 1.4}, 3.0)).id, "base");
  EXPECT_EQ(t.passedPoints("robot1", 4.0).size(), 3u);
  EXPECT_TRUE(t.passedPoints("robot2", 4.0).empty());
}

TEST(RelayPolicy, LoadsTheCsvFilesAndNamesWhatIsWrong) {
  char tmpl[] = "/tmp/propeml_relay_policy_XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  EXPECT_FALSE(TruthLinks::load(dir).ok());  // no files
  std::ofstream(dir + "/route_points.csv") << "point_id,x_m,y_m,z_m,robot_id,t_s\nbase,0,0,1.5,,0\n"
                                              "robot1_p0000,1,0,0.9,robot1,0\nrobot1_p0001,3,0,0.9,robot1,2\n";
  auto missing = TruthLinks::load(dir);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().find("truth_links.csv"), std::string::npos) << missing.error();
  std::ofstream(dir + "/truth_links.csv") << "a,b,path_gain_db\nbase,robot1_p0000,-40.5\nrobot1_p0001,base,-60\n";
  auto t = TruthLinks::load(dir);
  ASSERT_TRUE(t.ok()) << t.error();
  EXPECT_EQ(t->size(), 3u);
  EXPECT_NEAR(t->gainDb(0, 2), -60.0, 1e-6);
  EXPECT_EQ(t->gainDb(1, 2), -std::numeric_limits<double>::infinity());
  std::ofstream(dir + "/truth_links.csv") << "a,b,path_gain_db\nbase,robot1_p0000,abc\n";
  auto bad = TruthLinks::load(dir);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().find("truth_links.csv:2"), std::string::npos) << bad.error();
  std::remove((dir + "/route_points.csv").c_str());
  std::remove((dir + "/truth_links.csv").c_str());
  rmdir(dir.c_str());
}

TEST(RelayPolicy, TheTruthTableReadRowByRowHasEachRowsGainAndNamesTheLineOfAnError) {
  const test::TempDir dir;
  std::ofstream(dir / "route_points.csv") << "point_id,x_m,y_m,z_m,robot_id,t_s\nbase,0,0,1.5,,0\n"
                                             "r_p0000,1,0,0.9,r,0\nr_p0001,3,0,0.9,r,2\nr_p0002,5,0,0.9,r,4\n"
                                             "r_p0003,7,0,0.9,r,6\n";
  // rows in no order, either point first, a comment, a blank line, spaces, extra columns
  const std::vector<TruthLinks::Gain> gains = {{"r_p0003", "base", -71.25},  {"r_p0000", "r_p0002", -52.5},
                                               {"base", "r_p0000", -40.125}, {"r_p0002", "r_p0001", -45.0},
                                               {"r_p0001", "base", -55.0625}, {"r_p0003", "r_p0000", -61.0}};
  {
    std::ofstream out(dir / "truth_links.csv");
    out << "b,path_gain_db,a,note\n";
    for (std::size_t i = 0; i < gains.size(); ++i) {
      if (i == 2) out << "# a comment\n\n";
      out << gains[i].b << ", " << gains[i].path_gain_db << " ," << gains[i].a << ",x\n";
    }
  }
  auto loaded = TruthLinks::load(dir.path());
  ASSERT_TRUE(loaded) << loaded.error();
  std::vector<RoutePoint> pts;
  for (std::size_t i = 0; i < loaded->size(); ++i) pts.push_back(loaded->point(i));
  auto made = TruthLinks::create(pts, gains);
  ASSERT_TRUE(made) << made.error();
  EXPECT_EQ(loaded->links(), gains.size());
  EXPECT_EQ(made->links(), gains.size());
  for (std::size_t i = 0; i < pts.size(); ++i) {
    for (std::size_t j = 0; j < pts.size(); ++j) {
      double want = i == j ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
      for (const auto& g : gains) {
        const long a = loaded->find(g.a), b = loaded->find(g.b);
        if ((std::size_t(a) == i && std::size_t(b) == j) || (std::size_t(a) == j && std::size_t(b) == i)) {
          want = double(float(g.path_gain_db));
        }
      }
      EXPECT_EQ(loaded->gainDb(i, j), want) << i << "," << j;
      EXPECT_EQ(made->gainDb(i, j), want) << i << "," << j;
    }
  }
  EXPECT_EQ(loaded->gainDb(0, 99), -std::numeric_limits<double>::infinity());  // no such point

  auto errorOf = [&](const std::string& rows) {
    std::ofstream(dir / "truth_links.csv") << "a,b,path_gain_db\n" << rows;
    auto t = TruthLinks::load(dir.path());
    return t ? std::string() : t.error();
  };
  const std::string file = dir / "truth_links.csv";
  // the first row that repeats a pair, its ids as it names them
  EXPECT_EQ(errorOf("base,r_p0000,-40\nr_p0001,r_p0002,-41\nr_p0002,r_p0001,-42\nr_p0000,base,-43\n"),
            file + ":4: link r_p0002,r_p0001 given twice");
  EXPECT_EQ(errorOf("base,r_p0000,-40\nbase,zz,-41\n"), file + ":3: link base,zz: unknown point 'zz'");
  EXPECT_EQ(errorOf("r_p0001,r_p0001,-40\n"), file + ":2: link r_p0001,r_p0001: a point with itself");
  EXPECT_EQ(errorOf("base,r_p0000,-40\nbase,r_p0001,inf\n"), file + ":3: column 'path_gain_db': 'inf' is not finite");
  EXPECT_EQ(errorOf("base,r_p0000\n"), file + ":2: 2 cells, the header has 3");
  std::ofstream(dir / "truth_links.csv") << "a,b\nbase,r_p0000\n";
  auto no_gain = TruthLinks::load(dir.path());
  ASSERT_FALSE(no_gain);
  EXPECT_EQ(no_gain.error(), file + ": missing column(s): path_gain_db");
}

TEST(RelayPolicy, TruthConnectivityFollowsHopsAtOrAboveTheThreshold) {
  // base -- a -- b in a chain, b out of the base's range
  std::vector<RoutePoint> pts = {{"base", {0, 0, 0}, "", 0}, {"a", {50, 0, 0}, "", 0}, {"b", {100, 0, 0}, "", 0},
                                 {"r", {150, 0, 0}, "", 0}};
  auto t = TruthLinks::create(pts, {{"base", "a", -100}, {"a", "b", -101}, {"b", "r", -95}, {"base", "r", -150}});
  ASSERT_TRUE(t.ok()) << t.error();
  std::vector<TruthRadio> statics = {{0, 20, true}, {1, 17, false}, {2, 17, false}};
  // hops: base-a min(20,17) - 100 = -83, a-b 17 - 101 = -84: both >= -85
  auto conn = truthConnectedStatics(*t, statics, -85.0);
  EXPECT_TRUE(conn[0] && conn[1] && conn[2]);
  EXPECT_TRUE(truthRobotConnected(*t, statics, conn, 3, 20.0, -85.0));  // r - b: 17 - 95 = -78
  // a stricter threshold cuts the chain after a; the robot then only has b
  conn = truthConnectedStatics(*t, statics, -83.5);
  EXPECT_TRUE(conn[0] && conn[1]);
  EXPECT_FALSE(conn[2]);
  EXPECT_FALSE(truthRobotConnected(*t, statics, conn, 3, 20.0, -83.5));
  // at a static radio's own point: connected
  EXPECT_TRUE(truthRobotConnected(*t, statics, conn, 1, 20.0, -83.5));
}

std::vector<Eigen::Vector3d> cellsOf(const std::vector<std::string>& rows) {
  std::vector<Eigen::Vector3d> c;
  for (std::size_t y = 0; y < rows.size(); ++y) {
    for (std::size_t x = 0; x < rows[y].size(); ++x) {
      if (rows[y][x] == '.') c.emplace_back(double(x) + 0.5, double(y) + 0.5, 0.5);
    }
  }
  return c;
}

int branchesAt(const std::vector<std::string>& rows, double x, double y, double radius_m) {
  auto g = CellGraph::build(cellsOf(rows), CellGraphParams());
  EXPECT_TRUE(g.ok()) << g.error();
  auto c = g->snap({x, y, 0.5});
  EXPECT_TRUE(c.ok()) << c.error();
  JunctionParams jp;
  jp.ring_radius_m = radius_m;
  jp.ring_width_m = 1.5;
  return countBranches(*g, *c, jp);
}

TEST(RelayPolicy, JunctionsCountTheBranchesCrossingTheRing) {
  // a crossing of two 3 m wide corridors, a T, a straight corridor, a dead end, a room
  std::vector<std::string> cross(21, std::string(21, '#'));
  for (int i = 0; i < 21; ++i) {
    for (int w = 9; w <= 11; ++w) {
      cross[std::size_t(i)][std::size_t(w)] = '.';
      cross[std::size_t(w)][std::size_t(i)] = '.';
    }
  }
  EXPECT_EQ(branchesAt(cross, 10.5, 10.5, 6.0), 4);
  std::vector<std::string> tee = cross;
  for (int y = 12; y < 21; ++y) {
    for (int w = 9; w <= 11; ++w) tee[std::size_t(y)][std::size_t(w)] = '#';
  }
  EXPECT_EQ(branchesAt(tee, 10.5, 10.5, 6.0), 3);
  EXPECT_EQ(branchesAt(cross, 2.5, 10.5, 6.0), 1);    // near the corridor's end: one way on
  EXPECT_EQ(branchesAt(cross, 10.5, 17.5, 5.0), 1);   // 3.5 m from a dead end, ring 5 m
  std::vector<std::string> straight(5, std::string(40, '.'));
  EXPECT_EQ(branchesAt(straight, 20.5, 2.5, 6.0), 2);
  std::vector<std::string> room(30, std::string(30, '.'));
  EXPECT_EQ(branchesAt(room, 15.5, 15.5, 6.0), 1);  // one ring all round: open space, no junction
}

TEST(RelayPolicy, PoliciesOnAStraightCorridorWithKnownAnswers) {
  // gain -40 - d: the base reaches d <= 65 m at -85 dBm; the robot drives 100 m
  const TruthLinks truth = corridor(51);  // x = 0 .. 100
  const Mission mission = corridorMission(100.0);
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.relay_tx_power_dbm = 17.0;

  p.policy = RelayPolicyKind::kDistance;
  p.relays_per_robot = 0;  // no relay: connected while the base reaches (x = 0 .. 64 of 0 .. 100)
  auto none = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(none.ok()) << none.error();
  EXPECT_EQ(none->robot_steps, 51u);
  EXPECT_EQ(none->connected_steps, 33u);  // hypot(64, 0.6) = 64.003 dB from -40 -> -84.0
  EXPECT_TRUE(none->drops.empty());

  p.relays_per_robot = 3;  // every 30 m: 30, 60, 90, all connected
  auto dist = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(dist.ok()) << dist.error();
  ASSERT_EQ(dist->drops.size(), 3u);
  EXPECT_NEAR(truth.point(dist->drops[0].point).position_m.x(), 30.0, 1e-9);
  EXPECT_NEAR(truth.point(dist->drops[1].point).position_m.x(), 60.0, 1e-9);
  EXPECT_NEAR(truth.point(dist->drops[2].point).position_m.x(), 90.0, 1e-9);
  EXPECT_EQ(dist->drops[0].reason, "distance");
  EXPECT_EQ(dist->connected_steps, dist->robot_steps);
  EXPECT_DOUBLE_EQ(dist->connectedFraction(), 1.0);

  p.relays_per_robot = 1;  // one relay at 30 m: the robot reaches it up to 30 + 62 m (17 - 40 - 62 = -85)
  auto one = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(one.ok());
  ASSERT_EQ(one->drops.size(), 1u);
  EXPECT_EQ(one->connected_steps, 47u);  // x = 0 .. 92

  // rss: drop when the base's RSS falls below -75 dBm: 20 - 40 - d < -75 at d > 55 -> x = 56;
  // the relay then carries the robot to the end (x = 100: 17 - 40 - 44 = -67): one relay, all connected
  p.policy = RelayPolicyKind::kRss;
  p.relays_per_robot = 3;
  auto rss = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(rss.ok()) << rss.error();
  ASSERT_EQ(rss->drops.size(), 1u);
  EXPECT_NEAR(truth.point(rss->drops[0].point).position_m.x(), 56.0, 1e-9);
  EXPECT_EQ(rss->drops[0].reason, "rss");
  EXPECT_DOUBLE_EQ(rss->connectedFraction(), 1.0);

  // with the simulator's noise the same rule drops about there (seeded: the same run twice)
  p.noise_std_db = 2.0;
  auto a = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  auto b = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->drops.size(), b->drops.size());
  ASSERT_GE(a->drops.size(), 1u);
  EXPECT_EQ(a->drops[0].point, b->drops[0].point);
  EXPECT_NEAR(truth.point(a->drops[0].point).position_m.x(), 56.0, 8.0);
}

TEST(RelayPolicy, ARobotStandingAtItsRelayHearsItAndDropsNoMore) {
  // rss rule: the robot drops at x = 56, then waits there 20 s (its point is the relay's)
  const TruthLinks truth = corridor(51);
  Mission m = corridorMission(0.0);
  m.poses["robot1"].clear();
  for (int t = 0; t <= 120; ++t) {
    const double x = t <= 56 ? t : (t <= 76 ? 56.0 : double(t - 20));
    m.poses["robot1"].push_back({double(t), {x, 0, 0.9}});
  }
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.policy = RelayPolicyKind::kRss;
  auto r = runRelayPolicy(m, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->drops.size(), 1u);
  EXPECT_DOUBLE_EQ(r->drops[0].t_s, 56.0);
  EXPECT_DOUBLE_EQ(r->connectedFraction(), 1.0);
}

TEST(RelayPolicy, TruthAtADropAndTheRobotsLinkState) {
  // base -- a -- b -- c in a line; the base reaches a only, a reaches b; c hears only b
  std::vector<RoutePoint> pts = {{"base", {0, 0, 0}, "", 0}, {"a", {50, 0, 0}, "", 0}, {"b", {100, 0, 0}, "", 0},
                                 {"c", {150, 0, 0}, "", 0}, {"x", {200, 0, 0}, "", 0}};
  auto t = TruthLinks::create(pts, {{"base", "a", -90}, {"a", "b", -95}, {"b", "c", -80}, {"base", "c", -120}});
  ASSERT_TRUE(t.ok()) << t.error();
  // the base and a relay at b (b not connected: a is not a radio yet)
  std::vector<TruthRadio> statics = {{0, 20, true}, {2, 17, false}};
  const auto conn = truthConnectedStatics(*t, statics, -85.0);
  ASSERT_TRUE(conn[0]);
  ASSERT_FALSE(conn[1]);
  // a relay dropped at a: base hop 17 - 90 = -73 (connected); b's hop -78 but b is not connected
  DropTruth at_a = truthAtDrop(*t, statics, conn, 1, 17.0, -85.0);
  EXPECT_TRUE(at_a.connected);
  EXPECT_EQ(at_a.best_radio, 0);
  EXPECT_DOUBLE_EQ(at_a.best_hop_rss_dbm, -73.0);
  EXPECT_EQ(at_a.best_any_radio, 0);  // -73 beats b's -78
  // at c: the base's hop 17 - 120 = -103 (too weak), b's 17 - 80 = -63 (b not connected)
  DropTruth at_c = truthAtDrop(*t, statics, conn, 3, 17.0, -85.0);
  EXPECT_FALSE(at_c.connected);
  EXPECT_EQ(at_c.best_radio, 0);
  EXPECT_DOUBLE_EQ(at_c.best_hop_rss_dbm, -103.0);
  EXPECT_EQ(at_c.best_any_radio, 1);
  EXPECT_DOUBLE_EQ(at_c.best_any_hop_rss_dbm, -63.0);
  // at x: no link at all
  DropTruth at_x = truthAtDrop(*t, statics, conn, 4, 17.0, -85.0);
  EXPECT_FALSE(at_x.connected);
  EXPECT_EQ(at_x.best_radio, 0);
  EXPECT_EQ(at_x.best_hop_rss_dbm, -std::numeric_limits<double>::infinity());

  std::vector<std::size_t> linked;
  // at a: the base (-73) and b (17 - 95 = -78): connected through the base
  EXPECT_EQ(truthRobotLinkState(*t, statics, conn, 1, 20.0, -85.0, &linked), TruthLinkState::kConnected);
  EXPECT_EQ(linked, std::vector<std::size_t>({0, 1}));
  EXPECT_EQ(truthRobotLinkState(*t, statics, conn, 3, 20.0, -85.0, &linked), TruthLinkState::kStranded);
  EXPECT_EQ(linked, std::vector<std::size_t>({1}));
  EXPECT_EQ(truthRobotLinkState(*t, statics, conn, 4, 20.0, -85.0, &linked), TruthLinkState::kNoLink);
  EXPECT_TRUE(linked.empty());
  // a robot at b's own point: linked to b (the same place), b still not connected
  EXPECT_EQ(truthRobotLinkState(*t, statics, conn, 2, 20.0, -85.0), TruthLinkState::kStranded);
}

TEST(RelayPolicy, FalseConfidentDropsAreClassifiedByTheirFirstHop) {
  RelayDiagnostic g;
  std::vector<RelayDrop> drops(5);
  drops[0].predicted_p_connected = 0.95;  // connected: fine
  drops[0].truth_connected = true;
  drops[1].predicted_p_connected = 0.97;  // the first hop was below the threshold in truth
  drops[1].predicted_first_radio = "base";
  drops[1].truth_first_hop_rss_dbm = -92.0;
  drops[1].false_confident = true;
  drops[2].predicted_p_connected = 0.93;  // first hop up, its relay not connected
  drops[2].predicted_first_radio = "relay_robot1_1";
  drops[2].truth_first_hop_rss_dbm = -70.0;
  drops[2].false_confident = true;
  drops[3].predicted_p_connected = 0.5;  // not confident, not connected: not counted as false confident
  // drops[4]: no prediction (a rule without a diagnostic model)
  summarizeDrops(drops, -85.0, g);
  EXPECT_EQ(g.drops_predicted, 4u);
  EXPECT_EQ(g.drops_connected, 1u);
  EXPECT_EQ(g.false_confident, 2u);
  EXPECT_EQ(g.false_confident_first_hop, 1u);
  EXPECT_EQ(g.false_confident_upstream, 1u);
  EXPECT_EQ(g.false_confident_no_first, 0u);
}

/// A model that predicts the corridor's path loss everywhere (40 dB + 1 dB/m):
/// it does not know the truth's cut.
class CorridorModel : public PathLossModel {
 public:
  std::string name() const override { return "corridor"; }
  Expected<bool> updateMean(const std::vector<Example>&, const std::vector<Example>&, int) override { return false; }
  CorridorModel() {
    // the corridors have no scans: every link crosses unknown space, which
    // this test model does not widen (the tests check the relay logic)
    UncertaintyParams p;
    p.unknown_std_db_per_m = 0.0;
    mutableUncertainty().setParams(p);
  }
  bool fitted() const override { return true; }
  double predictUnbounded(const LinkFeatureSet& f) const override { return 40.0 + f.distance_m; }
  std::unique_ptr<PathLossModel> clone() const override { return std::make_unique<CorridorModel>(*this); }
  Expected<void> save(const std::string&) const override { return Expected<void>::failure("not saved"); }

 protected:
  Expected<void> fitMean(const std::vector<Example>&) override { return Expected<void>::success(); }
};

TEST(RelayPolicy, TheDiagnosticFindsARelayDroppedWhereTheModelWronglyExpectsALink) {
  // The corridor's gains, except that the base reaches nothing beyond x = 40 m
  // (a wall the model does not know). The rss rule drops its one relay at x = 42
  // (the base falls silent), which the truth does not connect; the robot, linked
  // to it up to the end (x = 100: 17 - 40 - 58 = -81 dBm), is stranded there.
  auto truth = wallCorridor();
  ASSERT_TRUE(truth.ok()) << truth.error();
  const Mission mission = corridorMission(100.0);
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.policy = RelayPolicyKind::kRss;
  p.relays_per_robot = 1;
  const CorridorModel model;

  auto r = runRelayPolicy(mission, *truth, p, MapParams(), FeatureParams(), nullptr, &model);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->drops.size(), 1u);
  const RelayDrop& d = r->drops[0];
  EXPECT_NEAR(truth->point(d.point).position_m.x(), 42.0, 1e-9);
  // predicted from the base (17 - 40 - 42.0 = -65 dBm, std 8 dB): p > 0.99
  EXPECT_GT(d.predicted_p_connected, 0.99);
  EXPECT_DOUBLE_EQ(d.predicted_p_at_point, d.predicted_p_connected);
  EXPECT_EQ(d.advised_offset_m, 0.0);
  EXPECT_EQ(d.predicted_first_radio, "base");
  EXPECT_NEAR(d.predicted_first_hop_rss_dbm, 17.0 - 40.0 - std::hypot(42.0, 0.6), 1e-6);
  EXPECT_FALSE(d.truth_connected);
  EXPECT_EQ(d.truth_best_radio, "base");
  EXPECT_EQ(d.truth_best_hop_rss_dbm, -std::numeric_limits<double>::infinity());
  EXPECT_EQ(d.truth_first_hop_rss_dbm, -std::numeric_limits<double>::infinity());
  EXPECT_TRUE(d.truth_first_radio_connected);  // the base is
  EXPECT_TRUE(d.false_confident);
  // x = 0 .. 40 connected (21 steps); x = 42 .. 100 (30) stranded on the relay
  EXPECT_EQ(r->robot_steps, 51u);
  EXPECT_EQ(r->connected_steps, 21u);
  EXPECT_EQ(d.stranded_robot_steps, 30u);
  const RelayDiagnostic& dg = r->diagnostic;
  EXPECT_EQ(dg.drops_predicted, 1u);
  EXPECT_EQ(dg.false_confident, 1u);
  EXPECT_EQ(dg.false_confident_first_hop, 1u);
  EXPECT_EQ(dg.disconnected_steps, 30u);
  EXPECT_EQ(dg.stranded_steps, 30u);
  EXPECT_EQ(dg.no_link_steps, 0u);
  EXPECT_EQ(dg.false_confident_steps, 30u);

  // The diagnostic changes no decision; without a model there is no prediction
  // and so no false confidence, but the stranded time is the same truth.
  auto plain = runRelayPolicy(mission, *truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(plain.ok()) << plain.error();
  ASSERT_EQ(plain->drops.size(), 1u);
  EXPECT_EQ(plain->drops[0].point, d.point);
  EXPECT_EQ(plain->connected_steps, r->connected_steps);
  EXPECT_TRUE(std::isnan(plain->drops[0].predicted_p_connected));
  EXPECT_FALSE(plain->drops[0].false_confident);
  EXPECT_EQ(plain->diagnostic.false_confident_steps, 0u);
  EXPECT_EQ(plain->diagnostic.stranded_steps, 30u);

  // No relay at all: the 30 steps have no link; relays left: none
  p.relays_per_robot = 0;
  auto none = runRelayPolicy(mission, *truth, p, MapParams(), FeatureParams(), nullptr, &model);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(none->diagnostic.no_link_steps, 30u);
  EXPECT_EQ(none->diagnostic.no_link_steps_relays_left, 0u);
  EXPECT_EQ(none->diagnostic.stranded_steps, 0u);
}

TEST(RelayPolicy, SilenceBetweenARelayAndTheBaseCorrectsAPredictionOfALink) {
  // The wall corridor again (the base reaches nothing beyond x = 40 m, which the
  // model does not know), two relays for the rss rule: the first at x = 42, the
  // second at x = 96 (17 - 40 - 54 = -77 < -75 from the first). The base and
  // the first relay have no truth row: they hear nothing of each other, and
  // that silence overrides the model's -65 dBm between them, so the second
  // drop is predicted not connected, as it is in truth.
  auto truth = wallCorridor();
  ASSERT_TRUE(truth.ok()) << truth.error();
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.policy = RelayPolicyKind::kRss;
  p.relays_per_robot = 2;
  const CorridorModel model;
  auto r = runRelayPolicy(corridorMission(100.0), *truth, p, MapParams(), FeatureParams(), nullptr, &model);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->drops.size(), 2u);
  EXPECT_NEAR(truth->point(r->drops[1].point).position_m.x(), 96.0, 1e-9);
  EXPECT_FALSE(r->drops[1].truth_connected);
  EXPECT_LT(r->drops[1].predicted_p_connected, 0.05);
  EXPECT_FALSE(r->drops[1].false_confident);
  EXPECT_TRUE(r->drops[0].false_confident);  // the first: no report between it and the base yet
  // every robot-step's predicted connection (the robot's own reports and
  // silence in the node's graph) against the truth: right at both ends
  EXPECT_EQ(r->reliability_steps.total(), r->robot_steps);
  EXPECT_LT(r->reliability_steps.ece(), 0.05);
  EXPECT_EQ(r->reliability_drops.total(), 2u);
}

/// A model that knows the wall corridor's wall as a range: a link is
/// 40 + d dB of loss up to 40 m, 125 dB beyond (it sees only the distance, so
/// it is pessimistic about the relays, which reach farther in truth).
class RangeModel : public PathLossModel {
 public:
  explicit RangeModel(std::string name, double range_m = 40.0, double db_per_m = 1.0)
      : name_(std::move(name)), range_m_(range_m), db_per_m_(db_per_m) {}
  std::string name() const override { return name_; }
  Expected<bool> updateMean(const std::vector<Example>&, const std::vector<Example>&, int) override { return false; }
  bool fitted() const override { return true; }
  double predictUnbounded(const LinkFeatureSet& f) const override {
    return f.distance_m <= range_m_ ? 40.0 + db_per_m_ * f.distance_m : 125.0;  // -105 dBm from 20 dBm: unheard
  }
  std::unique_ptr<PathLossModel> clone() const override { return std::make_unique<RangeModel>(*this); }
  Expected<void> save(const std::string&) const override { return Expected<void>::failure("not saved"); }

 protected:
  Expected<void> fitMean(const std::vector<Example>&) override { return Expected<void>::success(); }

 private:
  std::string name_;
  double range_m_;
  double db_per_m_;
};

/// The corridor mission mapped at t = 0 (by no robot of the mission): a
/// floor 3 m wide scanned every 2 m from 1.2 m above it, each scan 3 m
/// either side (short rays: a grazing ray would clear the floor it passes
/// over); the scans' PCD files in `dir`.
Mission mappedCorridorMission(const std::string& dir) {
  Mission mission = corridorMission(100.0);
  for (int x = -2; x <= 110; x += 2) {
    std::vector<Eigen::Vector3f> pts;
    for (double dx = -3.0; dx <= 3.0; dx += 0.25) {
      for (double y = -1.5; y <= 1.5; y += 0.25) pts.emplace_back(float(x + dx), float(y), 0.0f);
    }
    ScanRecord sc;
    sc.t_s = 0.0;
    sc.origin = {double(x), 0.0, 1.2};
    sc.path = dir + "/scan_" + std::to_string(x + 2) + ".pcd";
    EXPECT_TRUE(savePcd(sc.path, pts).ok());
    mission.scans.push_back(sc);
  }
  return mission;
}

/// The node's learner with `model` as its default model (its std as set: no unseen-space part).
std::unique_ptr<OnlineLearner> learnerWith(std::unique_ptr<PathLossModel> model) {
  LearningParams lp;
  lp.uncertainty.unknown_std_db_per_m = 0.0;
  auto set = ModelSet::create(lp.mlp, lp.uncertainty);
  EXPECT_TRUE(set.ok()) << set.error();
  ModelSet models = std::move(set.value());
  for (auto& m : models.models()) {
    if (m->name() == lp.default_model) {
      m = std::move(model);
      m->mutableUncertainty().setParams(lp.uncertainty);
    }
  }
  auto learner = OnlineLearner::create(lp, std::move(models));
  EXPECT_TRUE(learner.ok()) << learner.error();
  return std::move(learner.value());
}

/// The propeml policy without noise, 2 relays a robot (the corridor tests').
RelayPolicyParams noiselessPropeml() {
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.relays_per_robot = 2;
  p.policy = RelayPolicyKind::kPropeml;
  return p;
}

/// A run of `p` whose learner's default model is RangeModel(range_m, db_per_m).
RelayPolicyResult runWithRangeModel(const Mission& mission, const TruthLinks& truth, const RelayPolicyParams& p,
                                    double range_m, double db_per_m = 1.0) {
  const auto learner = learnerWith(std::make_unique<RangeModel>(LearningParams().default_model, range_m, db_per_m));
  auto r = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), learner.get());
  EXPECT_TRUE(r.ok()) << r.error();
  return r ? std::move(r.value()) : RelayPolicyResult();
}

TEST(RelayPolicy, PropemlDropsBeforeTheRobotLeavesTheChainsRangeWhereRssStrandsIt) {
  // The wall corridor (the base reaches nothing beyond x = 40 m; a relay at
  // 17 dBm reaches 62 m), mapped before the mission (a floor 3 m wide). The
  // rss rule hears the base at -60 dBm at x = 40 and nothing at x = 42: it
  // drops there, where no path reaches the base, and the robot is stranded
  // on that relay to the end. The propeml policy, with a model that knows
  // the base's range, sees 20 s ahead (x + 20) that the cells beyond 40 m
  // lose the link while the robot is still connected, and drops where it
  // stands, inside the range: no walk back, never cut off.
  auto truth = wallCorridor();
  ASSERT_TRUE(truth.ok()) << truth.error();
  const auto dir = test::tempDir();  // removed with its scans at the end
  const Mission mission = mappedCorridorMission(dir.path());
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.relays_per_robot = 2;

  p.policy = RelayPolicyKind::kRss;
  auto rss = runRelayPolicy(mission, *truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(rss.ok()) << rss.error();
  ASSERT_GE(rss->drops.size(), 1u);
  EXPECT_NEAR(truth->point(rss->drops[0].point).position_m.x(), 42.0, 1e-9);
  EXPECT_FALSE(rss->drops[0].truth_connected);
  EXPECT_GT(rss->diagnostic.stranded_steps, 20u);

  LearningParams lp;
  const auto learner = learnerWith(std::make_unique<RangeModel>(lp.default_model));
  p.policy = RelayPolicyKind::kPropeml;
  p.advice.publish_period_s = 2.0;
  p.advice.ahead_share = 0.5;  // the drop at x = 20 below: half of the goal's cells lost
  auto pm = runRelayPolicy(mission, *truth, p, MapParams(), FeatureParams(), learner.get());
  ASSERT_TRUE(pm.ok()) << pm.error();
  std::string advice;
  for (const auto& [a, n] : pm->advice) advice += " " + a + " " + std::to_string(n);
  ASSERT_GE(pm->drops.size(), 1u) << "advice:" << advice << "; refused at the point " << pm->advice_refused_at_point
                                  << ", errors " << pm->advice_errors;
  const RelayDrop& first = pm->drops[0];
  EXPECT_EQ(first.reason, "drop_now");
  EXPECT_LT(truth->point(first.point).position_m.x(), 40.0);
  EXPECT_GT(truth->point(first.point).position_m.x(), 10.0);  // not next to the base
  EXPECT_TRUE(first.truth_connected);
  EXPECT_GE(first.decided_p_connected, 0.9);
  EXPECT_DOUBLE_EQ(pm->walk_s, 0.0);
  // the timeline: every robot-step, its truth adding up to the score, the drop's step advised drop_now
  ASSERT_EQ(pm->timeline.size(), pm->robot_steps);
  std::size_t connected = 0, advised = 0;
  for (const RelayStep& st : pm->timeline) {
    connected += st.connected ? 1u : 0u;
    advised += st.advice.empty() ? 0u : 1u;
    EXPECT_EQ(st.advice.empty(), std::isnan(st.advice_robot_p)) << st.t_s;
    if (st.t_s == first.t_s) {
      EXPECT_EQ(st.advice, "drop_now");
      EXPECT_EQ(st.relays_left, 1);  // scored after the step's drop
      EXPECT_NEAR(st.position_m.x(), truth->point(first.point).position_m.x(), 1e-9);
    }
  }
  EXPECT_EQ(connected, pm->connected_steps);
  std::size_t advice_total = 0;
  for (const auto& [a, n] : pm->advice) advice_total += n;
  EXPECT_EQ(advised, advice_total);
  // at x = 20 half of the cells around the goal (x 30 .. 50) lie beyond the
  // base's range; the second relay is paced: with 1 relay left and 60 s to
  // go at t = 40, not before 0.5 x 60 / 1 = 30 s after the first (t = 48,
  // as the time left shrinks), though the link ahead falls from t = 40
  EXPECT_NEAR(truth->point(first.point).position_m.x(), 20.0, 1e-9);
  ASSERT_EQ(pm->drops.size(), 2u);
  EXPECT_DOUBLE_EQ(pm->drops[1].t_s, 48.0);
  EXPECT_TRUE(pm->drops[1].truth_connected);
  EXPECT_EQ(pm->diagnostic.stranded_steps, 0u);
  EXPECT_GT(pm->connectedFraction(), rss->connectedFraction() + 0.3);
}

bool sameNumber(double a, double b) { return a == b || (std::isnan(a) && std::isnan(b)); }

TEST(RelayPolicy, PoliciesRunSideBySideGiveTheResultsTheyGiveAlone) {
  // The mapped corridor: the rules score their robot-steps and drops with a
  // model on the map, so a rule whose shared map lagged or ran ahead of its
  // own scans would predict other p_connected; propeml learns and walks
  // back, oracle walks back: each on its own map.
  auto truth = wallCorridor();
  ASSERT_TRUE(truth.ok()) << truth.error();
  const auto dir = test::tempDir();
  const Mission mission = mappedCorridorMission(dir.path());
  LearningParams lp;
  const RangeModel diagnostic(lp.default_model);
  RelayPolicyParams p;
  p.relays_per_robot = 2;
  p.advice.publish_period_s = 2.0;
  std::vector<RelayPolicyRun> runs;
  std::vector<std::unique_ptr<OnlineLearner>> learners;  // one per propeml run (it learns)
  std::vector<RelayPolicyResult> alone;
  for (const RelayPolicyKind k : allRelayPolicies()) {
    RelayPolicyRun run;
    run.params = p;
    run.params.policy = k;
    run.diagnostic_model = &diagnostic;
    OnlineLearner* learner_alone = nullptr;
    if (k == RelayPolicyKind::kPropeml) {
      learners.push_back(learnerWith(std::make_unique<RangeModel>(lp.default_model)));
      learner_alone = learners.back().get();
      learners.push_back(learnerWith(std::make_unique<RangeModel>(lp.default_model)));
      run.learner = learners.back().get();
    }
    auto r = runRelayPolicy(mission, *truth, run.params, MapParams(), FeatureParams(), learner_alone, &diagnostic);
    ASSERT_TRUE(r.ok()) << toString(k) << ": " << r.error();
    alone.push_back(std::move(r.value()));
    runs.push_back(run);
  }
  auto together = runRelayPolicies(mission, *truth, runs, MapParams(), FeatureParams());
  ASSERT_TRUE(together.ok()) << together.error();
  ASSERT_EQ(together->size(), alone.size());
  std::size_t scored = 0, drops = 0;
  for (std::size_t i = 0; i < alone.size(); ++i) {
    const RelayPolicyResult &a = alone[i], &b = together.value()[i];
    const std::string name = toString(runs[i].params.policy);
    EXPECT_EQ(a.steps, b.steps) << name;
    EXPECT_EQ(a.connected_steps, b.connected_steps) << name;
    EXPECT_EQ(a.samples_measured, b.samples_measured) << name;
    EXPECT_TRUE(sameNumber(a.walk_s, b.walk_s)) << name;
    ASSERT_EQ(a.drops.size(), b.drops.size()) << name;
    for (std::size_t d = 0; d < a.drops.size(); ++d) {
      EXPECT_EQ(a.drops[d].point, b.drops[d].point) << name << " drop " << d;
      EXPECT_EQ(a.drops[d].t_s, b.drops[d].t_s) << name << " drop " << d;
      EXPECT_EQ(a.drops[d].reason, b.drops[d].reason) << name << " drop " << d;
      EXPECT_TRUE(sameNumber(a.drops[d].predicted_p_connected, b.drops[d].predicted_p_connected)) << name << " drop " << d;
      ++drops;
    }
    ASSERT_EQ(a.timeline.size(), b.timeline.size()) << name;
    for (std::size_t k = 0; k < a.timeline.size(); ++k) {
      EXPECT_EQ(a.timeline[k].t_s, b.timeline[k].t_s) << name << " step " << k;
      EXPECT_EQ(a.timeline[k].position_m, b.timeline[k].position_m) << name << " step " << k;
      EXPECT_EQ(a.timeline[k].walk, b.timeline[k].walk) << name << " step " << k;
      EXPECT_EQ(a.timeline[k].connected, b.timeline[k].connected) << name << " step " << k;
      ASSERT_TRUE(sameNumber(a.timeline[k].p_connected, b.timeline[k].p_connected))
          << name << " step " << k << ": " << a.timeline[k].p_connected << " alone, " << b.timeline[k].p_connected
          << " side by side";
      scored += std::isfinite(a.timeline[k].p_connected) ? 1 : 0;
    }
  }
  EXPECT_GT(scored, 100u);  // the map-based predictions were compared
  EXPECT_GT(drops, 4u);
  // policies side by side need one step
  runs[1].params.step_s = 2.0 * runs[0].params.step_s;
  EXPECT_FALSE(runRelayPolicies(mission, *truth, runs, MapParams(), FeatureParams()).ok());
}

TEST(RelayPolicy, ARobotThatLostTheChainWalksBackToWhereItLastMeasuredALinkAndDropsThere) {
  // The same corridor with a blind model: it says the base reaches 200 m, so
  // the advice never sees a cell to gain. Past x = 40 the robot hears the
  // base no more (silence, its own measurement): it is lost, and walks back
  // to its newest route point where what it heard makes a relay connected,
  // drops there and resumes; without the retreat it stays cut off. Advice
  // every 30 s (at x = 30 the base is heard well and the blind model sees
  // nothing to fear ahead; at x = 60 the robot is out of range, where a
  // relay would be as cut off as the robot).
  auto truth = wallCorridor();
  ASSERT_TRUE(truth.ok()) << truth.error();
  const auto dir = test::tempDir();  // removed with its scans at the end
  const Mission mission = mappedCorridorMission(dir.path());
  RelayPolicyParams p = noiselessPropeml();
  p.advice.publish_period_s = 30.0;
  auto run = [&](bool retreat, bool measured_places) {
    p.retreat_on_loss = retreat;
    p.advice.measured_places = measured_places;
    return runWithRangeModel(mission, *truth, p, 200.0);
  };
  // the retreat alone (the measured places off: they make the advice see the loss itself, below)
  const RelayPolicyResult without = run(false, false), with = run(true, false);
  EXPECT_TRUE(without.drops.empty());
  EXPECT_EQ(without.advice_retreats, 0u);
  ASSERT_GE(with.drops.size(), 1u);
  EXPECT_GE(with.advice_retreats, 1u);
  const RelayDrop& d = with.drops[0];
  EXPECT_EQ(d.reason, "go_back");
  EXPECT_TRUE(d.truth_connected);
  EXPECT_GE(d.decided_p_connected, 0.9);
  const double x = truth->point(d.point).position_m.x();
  EXPECT_LE(x, 40.0);  // where the base was last heard
  EXPECT_GE(x, 30.0);  // the newest such point, not one near the base
  EXPECT_GT(with.walk_s, 0.0);  // the walk back is paid
  EXPECT_GT(with.connectedFraction(), without.connectedFraction() + 0.2);
  // the measured places alone: the silence where the robot stands is its own
  // connection, so the advice itself sends it back to where it heard the base
  const RelayPolicyResult measured = run(false, true);
  ASSERT_GE(measured.drops.size(), 1u);
  EXPECT_EQ(measured.advice_retreats, 0u);
  EXPECT_EQ(measured.drops[0].reason, "go_back");
  EXPECT_TRUE(measured.drops[0].truth_connected);
  EXPECT_GT(measured.connectedFraction(), without.connectedFraction() + 0.2);
}

TEST(RelayPolicy, AReportOnlyTheStaticRadioHeardIsTheRobotsEvidenceThereToo) {
  // A base of 14 dBm (a relay carries 17, the robot 20) and a one-way band:
  // up to x = 40 the base reaches the robot (-40 - d dB), from 40 to 50 the
  // gain is -110 dB, so the base hears the robot (20 - 110 = -90 dBm, above
  // the -92 dBm sensitivity) but the robot does not hear the base (-96),
  // and beyond 50 nothing. A relay anywhere in the band is cut off (14 -
  // 110 = -96 dBm < -85). The blind model says the base reaches 200 m (40 +
  // d / 2 dB: -51 dBm from the base at 50 m, p ~ 1). The
  // robot gets lost beyond 50 and walks back to where its measurements say
  // a relay connects: the band's places have the base's reports of the
  // robot (the node puts a report of either direction on the robot's
  // route), so it walks on back to x <= 40 and drops where the relay is
  // connected. (With the static radio's reports left out, the band had no
  // evidence and took the blind model's word: no relay was dropped at all,
  // checked.)
  auto truth = wallCorridor(-110.0);
  ASSERT_TRUE(truth.ok()) << truth.error();
  const auto dir = test::tempDir();
  Mission mission = mappedCorridorMission(dir.path());
  ASSERT_EQ(mission.radios[0].id, "base");
  mission.radios[0].tx_power_dbm = 14.0;
  RelayPolicyParams p = noiselessPropeml();
  p.advice.publish_period_s = 30.0;
  for (const bool measured_places : {false, true}) {
    SCOPED_TRACE(measured_places ? "measured places" : "the retreat alone");
    p.advice.measured_places = measured_places;
    const RelayPolicyResult r = runWithRangeModel(mission, *truth, p, 200.0, 0.5);
    ASSERT_GE(r.drops.size(), 1u);
    const RelayDrop& d = r.drops[0];
    EXPECT_EQ(d.reason, "go_back");
    EXPECT_LE(truth->point(d.point).position_m.x(), 40.0);  // not in the one-way band
    EXPECT_TRUE(d.truth_connected);
    EXPECT_FALSE(d.false_confident);
  }
}

TEST(RelayPolicy, ARobotThatStopsHearingTheChainAsksAtOnceNotAtTheNextPeriod) {
  // The blind model's corridor again, advice every 30 s: past x = 40 the
  // robot hears the base no more. Asking at once, it is advised at the step
  // it lost the chain (not a period: 30 s, 60 s) and walks back from there;
  // asking at the periods only, it walks on until t = 60 s, cut off.
  auto truth = wallCorridor();
  ASSERT_TRUE(truth.ok()) << truth.error();
  const auto dir = test::tempDir();
  const Mission mission = mappedCorridorMission(dir.path());
  RelayPolicyParams p = noiselessPropeml();
  p.advice.publish_period_s = 30.0;
  auto run = [&](bool ask) {
    p.ask_on_loss = ask;
    return runWithRangeModel(mission, *truth, p, 200.0);
  };
  const RelayPolicyResult asks = run(true), waits = run(false);
  auto firstLoss = [](const RelayPolicyResult& r) {
    for (const RelayStep& st : r.timeline) {
      if (!st.connected) return st;
    }
    return RelayStep();
  };
  const RelayStep lost = firstLoss(asks);
  ASSERT_FALSE(lost.robot.empty());
  EXPECT_GT(lost.t_s, 30.0);
  EXPECT_LT(lost.t_s, 60.0);
  EXPECT_FALSE(lost.advice.empty()) << lost.t_s;  // advised at the step it lost the chain
  EXPECT_DOUBLE_EQ(firstLoss(waits).t_s, lost.t_s);
  EXPECT_TRUE(firstLoss(waits).advice.empty());
  ASSERT_GE(asks.drops.size(), 1u);
  ASSERT_GE(waits.drops.size(), 1u);
  EXPECT_TRUE(asks.drops[0].truth_connected);
  EXPECT_LT(asks.drops[0].t_s, waits.drops[0].t_s);
  EXPECT_GT(asks.connected_steps, waits.connected_steps);
}

TEST(RelayPolicy, AFadingLinkBelowPDropStepsBackToDropNotOnlyOnceLost) {
  // The plain corridor (the base's RSS falls 1 dB a metre: the robot hears it
  // at the threshold up to x = 65 m), mapped, and a model blind to it (0.5 dB
  // a metre: the whole corridor predicted connected, no cell ever to gain). Where what the robot measured fades below p_drop
  // but it is not lost (p >= retreat_p_lost), it steps back to the nearest
  // cell where a relay connects at p_drop and drops there, while it still
  // hears the chain: it is never cut off. (Skipping that go_back, as a relay
  // "that connects nothing new", it walked on until it was lost past 65 m.)
  const TruthLinks truth = corridor(51);
  const auto dir = test::tempDir();
  const Mission mission = mappedCorridorMission(dir.path());
  RelayPolicyParams p = noiselessPropeml();
  // Without noise a place's measured link has std 1 / sqrt(2) dB (1 dB a
  // report, the reports of both directions on the robot's route as the node
  // keeps them): a relay at x = 60 (-83 dBm) connects with p = 0.9976 and
  // at x = 62 with 0.5, so between route points 2 m apart the band from the
  // default p_drop (0.98) to lost (retreat_p_lost, 0.5) holds no point. A
  // p_drop of 0.999 puts x = 60 in it.
  p.advice.p_drop = 0.999;
  p.advice.p_keep = p.advice.p_drop;  // no drop_now band: below p_drop it must step back
  const RelayPolicyResult r = runWithRangeModel(mission, truth, p, 200.0, 0.5);
  ASSERT_GE(r.drops.size(), 1u);
  const RelayDrop& d = r.drops[0];
  EXPECT_EQ(d.reason, "go_back") << d.advice << " at t " << d.t_s << " p " << d.decided_p_connected;
  EXPECT_TRUE(d.truth_connected);
  EXPECT_GE(d.decided_p_connected, p.advice.p_drop);
  EXPECT_GT(r.walk_s, 0.0);
  // decided while fading, not lost: the advice at the step the walk began
  bool found = false;
  for (const RelayStep& st : r.timeline) {
    if (st.advice != "go_back") continue;
    found = true;
    EXPECT_GE(st.advice_robot_p, p.advice.retreat_p_lost) << st.t_s;
    EXPECT_LT(st.advice_robot_p, p.advice.p_drop) << st.t_s;
    EXPECT_LT(st.position_m.x(), 65.0);
    break;
  }
  EXPECT_TRUE(found);
  EXPECT_EQ(r.advice_retreats, 0u);
  EXPECT_EQ(r.connected_steps, r.robot_steps);
}

TEST(RelayPolicy, TheAdviceReadsTheNodesConnectivityMapRefreshedEveryPeriodAndAfterADrop) {
  // As the node's signal-map worker keeps it: the connectivity map is
  // computed every cells.refresh_period_s (10 s) and again once a relay is
  // dropped; the advice every 2 s between reads the latest one. So over the
  // corridor's mission at most one map per period and one per drop, though
  // the robot is advised at every 2 s period; with the period at 2 s, a map
  // at (nearly) every advice.
  auto truth = wallCorridor();
  ASSERT_TRUE(truth.ok()) << truth.error();
  const auto dir = test::tempDir();
  const Mission mission = mappedCorridorMission(dir.path());
  RelayPolicyParams p = noiselessPropeml();
  p.advice.publish_period_s = 2.0;
  auto run = [&](double refresh_s) {
    p.cells.refresh_period_s = refresh_s;
    return runWithRangeModel(mission, *truth, p, 200.0);
  };
  const RelayPolicyResult every10 = run(10.0), every2 = run(2.0);
  auto advisedSteps = [](const RelayPolicyResult& r) {
    std::size_t n = 0;
    for (const RelayStep& st : r.timeline) n += st.advice.empty() ? 0u : 1u;
    return n;
  };
  const double duration_s = mission.endTime() - mission.startTime();
  ASSERT_GE(every10.drops.size(), 1u);
  ASSERT_GT(every10.connectivity_maps, 0u);
  EXPECT_LE(every10.connectivity_maps, std::size_t(duration_s / 10.0) + every10.drops.size());
  EXPECT_GT(advisedSteps(every10), 2 * every10.connectivity_maps);
  // none before the first refresh, a period after the start (the node has no map to advise from)
  for (const RelayStep& st : every10.timeline) {
    if (st.t_s < mission.startTime() + 10.0 - 1e-9) {
      EXPECT_TRUE(st.advice.empty()) << st.t_s;
    }
  }
  EXPECT_GE(every2.connectivity_maps, advisedSteps(every2) / 2);
  EXPECT_GT(every2.connectivity_maps, 3 * every10.connectivity_maps);
}

TEST(RelayPolicy, TheRssLadderAndMarbleRulesDropWhereTheirSourcesSay) {
  const TruthLinks truth = corridor(51);  // gain -40 - d, x = 0 .. 100
  const Mission mission = corridorMission(100.0);
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.relays_per_robot = 3;
  // rss_ladder: the first relay below -55 dBm (20 - 40 - 36.005 at x = 36), the
  // second below -60 dBm from it (17 - 40 - 38 at x = 74), the third below -65
  // would be at x = 118: past the end
  p.policy = RelayPolicyKind::kRssLadder;
  auto ladder = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(ladder.ok()) << ladder.error();
  ASSERT_EQ(ladder->drops.size(), 2u);
  EXPECT_NEAR(truth.point(ladder->drops[0].point).position_m.x(), 36.0, 1e-9);
  EXPECT_NEAR(truth.point(ladder->drops[1].point).position_m.x(), 74.0, 1e-9);
  EXPECT_EQ(ladder->drops[0].reason, "rss_ladder");
  // marble (first drop after 20 m of route here): x = 20, then when no static
  // radio is within 30 m: x = 52, 84; a straight corridor has no turn
  p.policy = RelayPolicyKind::kMarble;
  p.marble_first_m = 20.0;
  auto marble = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(marble.ok()) << marble.error();
  ASSERT_EQ(marble->drops.size(), 3u);
  EXPECT_NEAR(truth.point(marble->drops[0].point).position_m.x(), 20.0, 1e-9);
  EXPECT_NEAR(truth.point(marble->drops[1].point).position_m.x(), 52.0, 1e-9);
  EXPECT_NEAR(truth.point(marble->drops[2].point).position_m.x(), 84.0, 1e-9);
  EXPECT_EQ(marble->drops[0].reason, "marble_first");
  EXPECT_EQ(marble->drops[1].reason, "marble_spacing");
  // never within marble_base_clear_m of a base
  p.marble_first_m = 0.0;
  p.marble_base_clear_m = 15.0;
  auto clear = runRelayPolicy(mission, truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(clear.ok());
  ASSERT_FALSE(clear->drops.empty());
  EXPECT_NEAR(truth.point(clear->drops[0].point).position_m.x(), 16.0, 1e-9);
}

TEST(RelayPolicy, MarbleDropsAtATurn) {
  // an L: 0 .. 40 m along x, then along y; a turn drop unless a static radio is within 15 m
  std::vector<RoutePoint> pts;
  pts.push_back({"base", {0, 0, 1.5}, "", 0.0});
  Mission m = corridorMission(0.0);
  m.poses["robot1"].clear();
  for (int t = 0; t <= 70; ++t) {
    const Eigen::Vector3d pos = t <= 40 ? Eigen::Vector3d(t, 0, 0.9) : Eigen::Vector3d(40, t - 40, 0.9);
    m.poses["robot1"].push_back({double(t), pos});
    if (t % 2 == 0) pts.push_back({"robot1_p" + std::to_string(t), pos, "robot1", double(t)});
  }
  std::vector<TruthLinks::Gain> g;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    for (std::size_t j = i + 1; j < pts.size(); ++j) {
      g.push_back({pts[i].id, pts[j].id, -40.0 - (pts[i].position_m - pts[j].position_m).norm()});
    }
  }
  auto truth = TruthLinks::create(pts, g);
  ASSERT_TRUE(truth.ok()) << truth.error();
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.policy = RelayPolicyKind::kMarble;
  p.relays_per_robot = 3;
  p.marble_first_m = 10.0;     // the first at x = 10
  p.marble_spacing_m = 100.0;  // no spacing drop here
  auto r = runRelayPolicy(m, *truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->drops.size(), 2u);
  EXPECT_NEAR(truth->point(r->drops[0].point).position_m.x(), 10.0, 1e-9);
  EXPECT_EQ(r->drops[1].reason, "marble_turn");
  // the heading is taken every 4 m of movement: the turn shows within 4 m after the corner
  const Eigen::Vector3d at = truth->point(r->drops[1].point).position_m;
  EXPECT_NEAR(at.x(), 40.0, 1e-9);
  EXPECT_GT(at.y(), 0.0);
  EXPECT_LE(at.y(), 4.0);
}

TEST(RelayPolicy, NoRelayLandsWhereAStaticRadioStands) {
  const TruthLinks truth = corridor(51);
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.policy = RelayPolicyKind::kDistance;
  p.distance_m = 10.0;
  p.min_relay_spacing_m = 100.0;  // every route point up to x = 98 is within 100 m of the base
  auto r = runRelayPolicy(corridorMission(98.0), truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(r.ok()) << r.error();
  EXPECT_TRUE(r->drops.empty());
  p.min_relay_spacing_m = 25.0;  // the 10 m rule drops only where nothing stands within 25 m
  auto spaced = runRelayPolicy(corridorMission(100.0), truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(spaced.ok());
  ASSERT_EQ(spaced->drops.size(), 3u);
  EXPECT_NEAR(truth.point(spaced->drops[0].point).position_m.x(), 26.0, 1e-9);
  EXPECT_NEAR(truth.point(spaced->drops[1].point).position_m.x(), 52.0, 1e-9);
}

TEST(RelayPolicy, GoingBackCostsTheWalkAndDropsWhereItWasDecided) {
  // The oracle on the corridor: the base (20 dBm) reaches the robot up to x = 64,
  // a relay (17 dBm) only up to x = 60 (17 - 40 - 62.003 < -85 at x = 62). At
  // x = 64 the robot is connected but a relay there would not be; at x = 66 it
  // has lost the base: it walks back along its route at its own speed (1 m/s)
  // to x = 60 (6 s, t = 66 -> 72), drops there, drives forward again (t = 72 ->
  // 78) and resumes at x = 66, 12 s late: at the end (t = 100) it is at x = 88.
  const TruthLinks truth = corridor(51);
  RelayPolicyParams p;
  p.noise_std_db = 0.0;
  p.policy = RelayPolicyKind::kOracle;
  p.relays_per_robot = 1;
  auto r = runRelayPolicy(corridorMission(100.0), truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_EQ(r->drops.size(), 1u);
  const RelayDrop& d = r->drops[0];
  EXPECT_EQ(d.reason, "oracle_back");
  EXPECT_NEAR(truth.point(d.point).position_m.x(), 60.0, 1e-9);
  EXPECT_DOUBLE_EQ(d.t_s, 72.0);
  EXPECT_DOUBLE_EQ(d.walk_back_s, 6.0);
  EXPECT_DOUBLE_EQ(r->walk_s, 12.0);
  EXPECT_TRUE(d.truth_connected);
  // 51 steps; the one at x = 66 (t = 66) has no link; every other is connected
  // (the relay at 60 reaches 17 - 40 - 28 = -51 dBm at x = 88)
  EXPECT_EQ(r->robot_steps, 51u);
  EXPECT_EQ(r->connected_steps, 50u);
  EXPECT_EQ(r->diagnostic.no_link_steps, 1u);
}

TEST(ReliabilityTable, BinsAndExpectedCalibrationError) {
  ReliabilityTable t;
  EXPECT_TRUE(std::isnan(t.ece()));
  for (int i = 0; i < 10; ++i) t.add(0.95, i < 9);  // 90 % true at p 0.95
  for (int i = 0; i < 10; ++i) t.add(0.05, i < 3);  // 30 % true at p 0.05
  t.add(std::nan(""), true);                        // ignored
  t.add(1.5, true);                                 // clamped into the top bin
  EXPECT_EQ(t.total(), 21u);
  EXPECT_EQ(t.n[9], 11u);
  EXPECT_EQ(t.n[0], 10u);
  const double top = std::fabs((10 * 0.95 + 1.0) / 11.0 - 10.0 / 11.0), bottom = std::fabs(0.05 - 0.3);
  EXPECT_NEAR(t.ece(), (11.0 * top + 10.0 * bottom) / 21.0, 1e-12);
}

TEST(RelayPolicy, BadInputIsRefused) {
  const TruthLinks truth = corridor(5);
  RelayPolicyParams p;
  p.threshold_dbm = std::nan("");
  EXPECT_THROW(p.validate(), ParamError);
  auto r = runRelayPolicy(corridorMission(8), truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().find("relays.threshold_dbm"), std::string::npos) << r.error();
  p = RelayPolicyParams();
  p.policy = RelayPolicyKind::kPropeml;
  auto no_learner = runRelayPolicy(corridorMission(8), truth, p, MapParams(), FeatureParams(), nullptr);
  ASSERT_FALSE(no_learner.ok());
  EXPECT_NE(no_learner.error().find("learner"), std::string::npos);
  Mission no_base = corridorMission(8);
  no_base.radios.erase(no_base.radios.begin());
  EXPECT_FALSE(runRelayPolicy(no_base, truth, RelayPolicyParams(), MapParams(), FeatureParams(), nullptr).ok());
  for (RelayPolicyKind k : allRelayPolicies()) EXPECT_EQ(parseRelayPolicy(toString(k)).value(), k);
  EXPECT_FALSE(parseRelayPolicy("random").ok());
}

}  // namespace
}  // namespace propeml
