// The radio graph: most probable paths to the bases on graphs with known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <set>

#include "propeml/decisions/radio_graph.h"

namespace propeml {
namespace {

RadioVertex vertex(const std::string& id, RadioVertexKind kind, double x = 0.0) {
  RadioVertex v;
  v.id = id;
  v.kind = kind;
  v.position_m = Eigen::Vector3d(x, 0, 0);
  return v;
}

RadioEdge edge(std::size_t a, std::size_t b, double p, double rss = -70.0) {
  RadioEdge e;
  e.a = a;
  e.b = b;
  e.p_link = p;
  e.rss_dbm = rss;
  return e;
}

RadioGraph solve(std::vector<RadioVertex> v, std::vector<RadioEdge> e) {
  auto g = solveRadioGraph(std::move(v), std::move(e), RadioGraphParams());
  EXPECT_TRUE(g.ok()) << g.error();
  return g.ok() ? *g : RadioGraph();
}

using K = RadioVertexKind;

TEST(RadioGraph, ChainMultipliesTheHops) {
  // base - r1 - r2 - robot
  const RadioGraph g = solve({vertex("base", K::kBase), vertex("r1", K::kRelay), vertex("r2", K::kRelay),
                              vertex("robot", K::kRobot)},
                             {edge(0, 1, 0.9, -60), edge(1, 2, 0.8, -80), edge(2, 3, 0.5, -84)});
  ASSERT_EQ(g.connectivity.size(), 4u);
  EXPECT_DOUBLE_EQ(g.connectivity[0].p_connected, 1.0);
  EXPECT_EQ(g.connectivity[0].hops, 0);
  EXPECT_NEAR(g.connectivity[1].p_connected, 0.9, 1e-12);
  EXPECT_NEAR(g.connectivity[2].p_connected, 0.72, 1e-12);
  EXPECT_NEAR(g.connectivity[3].p_connected, 0.36, 1e-12);
  EXPECT_EQ(g.connectivity[3].hops, 3);
  EXPECT_EQ(g.connectivity[3].path, (std::vector<std::size_t>{3, 2, 1, 0}));
  EXPECT_DOUBLE_EQ(g.connectivity[3].bottleneck_rss_dbm, -84.0);
  EXPECT_DOUBLE_EQ(g.connectivity[2].bottleneck_rss_dbm, -80.0);
  EXPECT_EQ(g.find("r2"), 2);
  EXPECT_EQ(g.find("nobody"), -1);
}

TEST(RadioGraph, CycleTakesTheMoreProbableWayNotTheShorter) {
  // base - a - robot directly (0.3 * 0.3 = 0.09) vs base - b - c - robot (0.9^3 = 0.729)
  const RadioGraph g =
      solve({vertex("base", K::kBase), vertex("a", K::kRelay), vertex("b", K::kRelay), vertex("c", K::kRelay),
             vertex("robot", K::kRobot)},
            {edge(0, 1, 0.3), edge(1, 4, 0.3), edge(0, 2, 0.9), edge(2, 3, 0.9), edge(3, 4, 0.9)});
  EXPECT_NEAR(g.connectivity[4].p_connected, 0.729, 1e-12);
  EXPECT_EQ(g.connectivity[4].hops, 3);
  EXPECT_EQ(g.connectivity[4].path, (std::vector<std::size_t>{4, 3, 2, 0}));
  // relay a: its own edge to the base (0.3) beats a -> robot -> ... (robots do not relay)
  EXPECT_NEAR(g.connectivity[1].p_connected, 0.3, 1e-12);
}

TEST(RadioGraph, CutEdgeDisconnectsEverythingBeyondIt) {
  // base - r1 | r2 - robot: the r1 - r2 link is dead
  const RadioGraph g = solve({vertex("base", K::kBase), vertex("r1", K::kRelay), vertex("r2", K::kRelay),
                              vertex("robot", K::kRobot)},
                             {edge(0, 1, 0.95), edge(1, 2, 0.0), edge(2, 3, 0.99)});
  EXPECT_TRUE(g.connectivity[1].connected());
  EXPECT_FALSE(g.connectivity[2].connected());
  EXPECT_FALSE(g.connectivity[3].connected());
  EXPECT_EQ(g.connectivity[3].p_connected, 0.0);
  EXPECT_TRUE(g.connectivity[3].path.empty());
  EXPECT_EQ(g.connectivity[3].hops, -1);
}

TEST(RadioGraph, TwoBasesEachVertexGoesToItsBest) {
  // b1 - r1 - r2 - b2, r1 near b1, r2 near b2
  const RadioGraph g =
      solve({vertex("b1", K::kBase), vertex("r1", K::kRelay), vertex("r2", K::kRelay), vertex("b2", K::kBase)},
            {edge(0, 1, 0.9), edge(1, 2, 0.5), edge(2, 3, 0.8)});
  EXPECT_EQ(g.connectivity[1].path.back(), 0u);
  EXPECT_EQ(g.connectivity[2].path.back(), 3u);
  EXPECT_NEAR(g.connectivity[2].p_connected, 0.8, 1e-12);
  EXPECT_EQ(g.connectivity[3].hops, 0);
}

TEST(RadioGraph, RobotsDoNotRelay) {
  // base - robotA - relay: the relay is not connected through a robot
  const RadioGraph g = solve({vertex("base", K::kBase), vertex("robotA", K::kRobot), vertex("relay", K::kRelay)},
                             {edge(0, 1, 0.99), edge(1, 2, 0.99)});
  EXPECT_TRUE(g.connectivity[1].connected());
  EXPECT_FALSE(g.connectivity[2].connected());
}

TEST(RadioGraph, NoBaseAndBadParamsAreErrors) {
  auto g = solveRadioGraph({vertex("r", K::kRelay)}, {}, RadioGraphParams());
  ASSERT_FALSE(g.ok());
  EXPECT_NE(g.error().find("no base"), std::string::npos);
  RadioGraphParams p;
  p.measurement_std_db = 0.0;
  auto h = solveRadioGraph({vertex("b", K::kBase)}, {}, p);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.error().find("radio_graph.measurement_std_db"), std::string::npos);
}

TEST(RadioGraph, BadEdgesAreSkippedNotFatal) {
  const RadioGraph g = solve({vertex("base", K::kBase), vertex("r", K::kRelay)},
                             {edge(0, 7, 0.9), edge(1, 1, 0.9), edge(0, 1, std::nan("")), edge(1, 0, 0.6)});
  EXPECT_NEAR(g.connectivity[1].p_connected, 0.6, 1e-12);
  for (const auto& c : g.connectivity) EXPECT_TRUE(std::isfinite(c.p_connected));
}

TEST(LinkUpProbability, GaussianTail) {
  EXPECT_NEAR(linkUpProbability(-85.0, 4.0, -85.0), 0.5, 1e-12);
  EXPECT_NEAR(linkUpProbability(-85.0 + 1.2815515655 * 4.0, 4.0, -85.0), 0.9, 1e-6);
  EXPECT_NEAR(linkUpProbability(-95.0, 5.0, -85.0), 0.0227501319, 1e-6);
  EXPECT_EQ(linkUpProbability(std::nan(""), 4.0, -85.0), 0.0);
  EXPECT_EQ(linkUpProbability(-80.0, 0.0, -85.0), 1.0);
}

TEST(CombineWithMeasurements, PosteriorOfPredictionAndReports) {
  std::vector<RadioVertex> v = {vertex("base", K::kBase), vertex("r", K::kRelay)};
  v[0].tx_power_dbm = 20.0;
  v[1].tx_power_dbm = 10.0;  // the weaker direction: 10 dBm
  RadioEdge e = edge(0, 1, 0.0, -90.0);
  e.std_db = 6.0;
  std::vector<RadioEdge> edges = {e};
  RadioGraphParams p;
  p.measurement_std_db = 3.0;
  p.measurement_window_s = 10.0;
  // four reports of the base (20 dBm) heard at -70 dBm -> -80 dBm in the weaker direction; one too old
  std::vector<LinkMeasurement> m;
  for (int i = 0; i < 4; ++i) m.push_back({0, 1, 95.0 + i, -70.0, 20.0});
  m.push_back({1, 0, 80.0, -20.0, 10.0});  // older than the window: ignored
  combineWithMeasurements(edges, v, m, 100.0, p);
  // prior N(-90, 36), 4 observations of -80 with variance 9: weights 1/36 and 4/9
  const double wp = 1.0 / 36.0, wm = 4.0 / 9.0;
  EXPECT_NEAR(edges[0].rss_dbm, (wp * -90.0 + wm * -80.0) / (wp + wm), 1e-9);
  EXPECT_NEAR(edges[0].std_db, 1.0 / std::sqrt(wp + wm), 1e-9);
  EXPECT_TRUE(edges[0].measured);
  EXPECT_EQ(edges[0].n_measurements, 4u);
  EXPECT_NEAR(edges[0].p_link, linkUpProbability(edges[0].rss_dbm, edges[0].std_db, -85.0), 1e-12);
  EXPECT_GT(edges[0].p_link, 0.9);
}

TEST(CombineWithMeasurements, AMeasuredHopOverridesAPredictionWrongBy30Db) {
  // predicted -60 +- 4 dBm (p_link ~ 1); the hop measures -90 dBm: the model is
  // 30 dB wrong there. One report alone decides (averaging would give -79 dBm, "up").
  std::vector<RadioVertex> v = {vertex("base", K::kBase), vertex("r", K::kRelay)};
  RadioEdge e = edge(0, 1, 1.0, -60.0);
  e.std_db = 4.0;
  RadioGraphParams p;  // sigma_m 3 dB, threshold -85 dBm
  for (int n : {1, 3}) {
    std::vector<RadioEdge> edges = {e};
    std::vector<LinkMeasurement> m;
    for (int i = 0; i < n; ++i) m.push_back({1, 0, 99.0 - i, -90.0, 20.0});
    combineWithMeasurements(edges, v, m, 100.0, p);
    EXPECT_NEAR(edges[0].rss_dbm, -90.0, 1e-9) << n;
    EXPECT_NEAR(edges[0].std_db, 3.0 / std::sqrt(double(n)), 1e-9) << n;
    EXPECT_LT(edges[0].p_link, 0.06) << n;
    EXPECT_TRUE(edges[0].measured);
  }
  // silence over the window (reports at the noise floor) corrects a prediction that said "linked"
  {
    std::vector<RadioEdge> edges = {e};
    std::vector<LinkMeasurement> m;
    for (int i = 0; i < 5; ++i) m.push_back({0, 1, 92.0 + 2 * i, -94.0, 20.0});
    combineWithMeasurements(edges, v, m, 100.0, p);
    EXPECT_LT(edges[0].p_link, 1e-6);
    auto g = solveRadioGraph(v, edges, p);
    ASSERT_TRUE(g.ok());
    EXPECT_FALSE(g->connectivity[1].connected());  // below min_p_link: no path
  }
  // reports consistent with the prediction still combine with it
  {
    std::vector<RadioEdge> edges = {e};
    combineWithMeasurements(edges, v, {{1, 0, 99.0, -66.0, 20.0}}, 100.0, p);  // 6 dB < 3 x 5 dB
    const double wp = 1.0 / 16.0, wm = 1.0 / 9.0;
    EXPECT_NEAR(edges[0].rss_dbm, (wp * -60.0 + wm * -66.0) / (wp + wm), 1e-9);
  }
}

TEST(WithSilence, SilentPairsOnTheAirGetANoiseFloorReport) {
  // base, relay r, robots a (reporting) and b (no report in the window)
  std::vector<RadioVertex> v = {vertex("base", K::kBase), vertex("r", K::kRelay), vertex("a", K::kRobot),
                                vertex("b", K::kRobot)};
  v[1].tx_power_dbm = 17.0;
  std::vector<LinkMeasurement> m = {{1, 2, 99.0, -70.0, 17.0},   // r -> a heard at a's newest report
                                    {0, 2, 95.0, -80.0, 20.0},   // base -> a heard 4 s before: a moved since
                                    {0, 3, 50.0, -60.0, 20.0}};  // base -> b, too old
  const auto out = withSilence(v, m, 100.0, 10.0, -94.0);
  // silent pairs on the air: base-r (at now), base-a (at a's newest report); not r-a (heard),
  // not a-b (robots), not b's (b is not on the air)
  ASSERT_EQ(out.size(), m.size() + 2);
  std::map<std::pair<int, int>, double> added;
  for (std::size_t i = m.size(); i < out.size(); ++i) {
    EXPECT_DOUBLE_EQ(out[i].rss_dbm, -94.0);
    EXPECT_DOUBLE_EQ(out[i].tx_power_dbm, v[out[i].a].tx_power_dbm);
    added[std::make_pair(int(out[i].a), int(out[i].b))] = out[i].t_s;
  }
  ASSERT_TRUE(added.count(std::make_pair(0, 1)));
  ASSERT_TRUE(added.count(std::make_pair(0, 2)));
  EXPECT_DOUBLE_EQ(added[std::make_pair(0, 1)], 100.0);
  EXPECT_DOUBLE_EQ(added[std::make_pair(0, 2)], 99.0);
}

TEST(WithSilence, ARadioPutDownLatelyIsNotSilentBeforeItCouldBeHeard) {
  // base, relay r, robot a reporting (newest at 100 s: it heard the base only)
  std::vector<RadioVertex> v = {vertex("base", K::kBase), vertex("r", K::kRelay), vertex("a", K::kRobot)};
  const std::vector<LinkMeasurement> m = {{0, 2, 100.0, -70.0, 20.0}};
  auto silent = [&](double now_s) {
    std::set<std::pair<int, int>> pairs;
    const auto out = withSilence(v, m, now_s, 10.0, -94.0);
    for (std::size_t i = m.size(); i < out.size(); ++i) pairs.insert({int(out[i].a), int(out[i].b)});
    return pairs;
  };
  // r dropped at a's newest report (100 s): nobody could have heard it yet
  v[1].on_air_since_s = 100.0;
  EXPECT_TRUE(silent(100.0).empty());
  EXPECT_TRUE(silent(100.5).empty());
  // the base's reports a second later would have had it: base-r silent, not r-a (a's newest is older)
  EXPECT_EQ(silent(101.0), (std::set<std::pair<int, int>>{{0, 1}}));
  // on the air a second before a's newest report: both
  v[1].on_air_since_s = 99.0;
  EXPECT_EQ(silent(100.0), (std::set<std::pair<int, int>>{{0, 1}, {1, 2}}));
  // the default (on the air since before any window) is the rule without the drop time
  v[1].on_air_since_s = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(silent(100.0), (std::set<std::pair<int, int>>{{0, 1}, {1, 2}}));
}

TEST(ConnectCell, BestFirstRadioTimesItsPath) {
  const RadioGraph g = solve({vertex("base", K::kBase), vertex("r1", K::kRelay), vertex("robot", K::kRobot)},
                             {edge(0, 1, 0.5)});
  // the cell hears the base weakly (0.3) and r1 well (0.9): 0.9 * 0.5 = 0.45 > 0.3
  CellConnectivity c = connectCell(g, {0.3, 0.9, 1.0});
  EXPECT_NEAR(c.p_connected, 0.45, 1e-12);
  EXPECT_EQ(c.first_radio, 1);
  EXPECT_EQ(c.hops, 2);
  // a robot is never the first hop; NaN is no link
  c = connectCell(g, {std::nan(""), 0.0, 1.0});
  EXPECT_EQ(c.first_radio, -1);
  EXPECT_EQ(c.p_connected, 0.0);
}

}  // namespace
}  // namespace propeml
