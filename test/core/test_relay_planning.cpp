// Paths through the explored free space, the nearest connected place, relay advice.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <vector>

#include "propeml/decisions/relay_planning.h"

namespace propeml {
namespace {

/// Two rooms side by side (x 0..9 and x 11..20, y 0..9, 1 m cells) joined by
/// a door at y = 9 only (the wall at x = 10 has no cells elsewhere).
std::vector<Eigen::Vector3d> twoRooms() {
  std::vector<Eigen::Vector3d> c;
  for (int x = 0; x <= 20; ++x) {
    for (int y = 0; y <= 9; ++y) {
      if (x == 10 && y != 9) continue;  // the wall
      c.emplace_back(x + 0.5, y + 0.5, 0.5);
    }
  }
  return c;
}

CellGraph graphOf(const std::vector<Eigen::Vector3d>& cells) {
  auto g = CellGraph::build(cells, CellGraphParams());
  EXPECT_TRUE(g.ok()) << g.error();
  return *g;
}

TEST(CellGraph, PathsGoThroughTheDoorNotTheWall) {
  const CellGraph g = graphOf(twoRooms());
  const auto a = g.snap({9.5, 0.5, 0.5}), b = g.snap({11.5, 0.5, 0.5});
  ASSERT_TRUE(a.ok() && b.ok());
  const auto paths = g.shortestPaths(*a);
  // straight line 2 m; through the door at y = 9.5: up 9, across 2, down 9 (diagonals shorten it a little)
  EXPECT_GT(paths.length_m[*b], 17.0);
  EXPECT_LT(paths.length_m[*b], 20.5);
  const auto path = paths.to(*b);
  ASSERT_GE(path.size(), 3u);
  EXPECT_EQ(path.front(), *a);
  EXPECT_EQ(path.back(), *b);
  bool through_door = false;
  for (std::size_t i : path) through_door |= std::fabs(g.cell(i).x() - 10.5) < 1e-9 && g.cell(i).y() > 9.0;
  EXPECT_TRUE(through_door);
}

TEST(CellGraph, StepsTooHighAreNoMoveAndFarPositionsAreRefused) {
  const CellGraph g = graphOf({{0.5, 0.5, 0.5}, {1.5, 0.5, 0.6}, {2.5, 0.5, 2.0}});
  const auto p = g.shortestPaths(0);
  EXPECT_TRUE(std::isfinite(p.length_m[1]));
  EXPECT_FALSE(std::isfinite(p.length_m[2]));  // 1.4 m step
  const auto far = g.snap({50, 50, 0});
  ASSERT_FALSE(far.ok());
  EXPECT_NE(far.error().find("not in the explored free space"), std::string::npos);
  EXPECT_FALSE(g.snap({std::nan(""), 0, 0}).ok());
  EXPECT_FALSE(CellGraph::build({{std::nan(""), 0, 0}}, CellGraphParams()).ok());
  CellGraphParams bad;
  bad.max_step_m = -1;
  const auto b = CellGraph::build({}, bad);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.error().find("planning.max_step_m"), std::string::npos);
}

TEST(CellGraph, SnapIsTheNearestCellOfAllTheLowestIndexOnTies) {
  // cells in clumps and strays (several in one bin, bins far apart, two levels,
  // repeated positions for ties), queries near and far: the snap of a scan
  // over every cell
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3d> cells;
  for (int i = 0; i < 400; ++i) {
    const double cx = 40.0 * std::floor(4.0 * u(rng)), cy = 30.0 * std::floor(3.0 * u(rng));
    cells.emplace_back(cx + 12.0 * u(rng), cy + 9.0 * u(rng), u(rng) < 0.3 ? 4.0 + u(rng) : u(rng));
  }
  for (int i = 0; i < 40; ++i) cells.push_back(cells[std::size_t(37 * i % 400)]);  // the same place twice
  cells.emplace_back(-250.0, 900.0, 0.0);                                           // a stray far away
  for (double res : {0.5, 1.0, 2.0, 7.0}) {
    CellGraphParams params;
    params.resolution_m = res;
    params.snap_distance_m = 2.5;
    auto g = CellGraph::build(cells, params);
    ASSERT_TRUE(g) << g.error();
    for (int q = 0; q < 3000; ++q) {
      Eigen::Vector3d p;
      if (q < 40) {
        p = cells[std::size_t(37 * q % 400)];  // a tie: the first of the two
      } else if (q % 10 == 0) {
        p = Eigen::Vector3d(-2000.0 + 4000.0 * u(rng), -2000.0 + 4000.0 * u(rng), 20.0 * u(rng));
      } else if (q == 51) {
        p = Eigen::Vector3d(5e9, -3e9, 0.0);
      } else {
        p = Eigen::Vector3d(-10.0 + 180.0 * u(rng), -10.0 + 110.0 * u(rng), 6.0 * u(rng));
      }
      std::size_t best = 0;
      double best_d = std::numeric_limits<double>::infinity();
      for (std::size_t i = 0; i < cells.size(); ++i) {
        const double d = (cells[i] - p).norm();
        if (d < best_d) {
          best_d = d;
          best = i;
        }
      }
      const auto s = g->snap(p);
      if (best_d <= params.snap_distance_m) {
        ASSERT_TRUE(s) << s.error();
        EXPECT_EQ(*s, best) << "query " << q << " at resolution " << res;
      } else {
        ASSERT_FALSE(s) << "query " << q;
        std::ostringstream d;
        d.precision(3);
        d << best_d;
        EXPECT_NE(s.error().find("the nearest cell is " + d.str() + " m away"), std::string::npos) << s.error();
      }
    }
  }
}

TEST(NearestConnected, NearestByPathNotByStraightLine) {
  const auto cells = twoRooms();
  const CellGraph g = graphOf(cells);
  std::vector<double> p(cells.size(), 0.0);
  // connected: a cell just across the wall (2 m straight, ~19 m by path) and one 6 m away in the same room
  const auto across = g.snap({11.5, 0.5, 0.5}), same = g.snap({9.5, 6.5, 0.5});
  ASSERT_TRUE(across.ok() && same.ok());
  p[*across] = 0.95;
  p[*same] = 0.85;
  const auto r = nearestConnected(g, p, {9.5, 0.5, 0.5}, 0.8);
  ASSERT_TRUE(r.ok()) << r.error();
  ASSERT_TRUE(r->found);
  EXPECT_EQ(r->cell, *same);
  EXPECT_NEAR(r->path_length_m, 6.0, 1e-9);
  EXPECT_EQ(r->path.size(), 7u);
  // above both: none known
  const auto none = nearestConnected(g, p, {9.5, 0.5, 0.5}, 0.99);
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->found);
  EXPECT_FALSE(nearestConnected(g, p, {9.5, 0.5, 0.5}, 1.5).ok());
  EXPECT_FALSE(nearestConnected(g, {0.5}, {9.5, 0.5, 0.5}, 0.5).ok());
}

/// A straight drift x = 0..100 m; the base at x = 0; a link is up within 30 m.
struct Drift {
  std::vector<Eigen::Vector3d> cells;
  std::vector<double> p;
  Drift() {
    for (int x = 0; x <= 100; ++x) {
      cells.emplace_back(x + 0.5, 0.5, 0.5);
      const double d = x + 0.5;
      p.push_back(d <= 20 ? 0.999 : d <= 30 ? 0.99 : d <= 35 ? 0.5 : 0.0);
    }
  }
};

double linkWithin30m(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return (a - b).norm() <= 30.0 ? 1.0 : 0.0; }

TEST(AdviseRelay, WellConnectedKeepsGoing) {
  Drift d;
  const CellGraph g = graphOf(d.cells);
  const auto a = adviseRelay(g, d.p, {10.5, 0.5, 0.5}, {}, linkWithin30m, RelayAdviceParams());
  ASSERT_TRUE(a.ok()) << a.error();
  EXPECT_EQ(a->action, RelayAction::kKeepGoing) << a->reason;
}

TEST(AdviseRelay, CancelTokenStopsTheAdvice) {
  Drift d;
  const CellGraph g = graphOf(d.cells);
  CancelToken token;
  RelayContext context;
  context.cancel = &token;
  std::size_t calls = 0;
  const LinkProbabilityFn counted = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    ++calls;
    return linkWithin30m(a, b);
  };
  const Eigen::Vector3d robot(60.5, 0.5, 0.5);  // lost: weighs the drop candidates
  const auto full = adviseRelay(g, d.p, robot, {}, counted, RelayAdviceParams(), context);
  ASSERT_TRUE(full.ok()) << full.error();
  const std::size_t all_calls = calls;
  ASSERT_GT(all_calls, 10u);
  // set before the call: no link weighed
  token.cancel();
  calls = 0;
  auto a = adviseRelay(g, d.p, robot, {}, counted, RelayAdviceParams(), context);
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.error(), kCancelledError);
  EXPECT_EQ(calls, 0u);
  // set while the candidates are weighed (by the 5th link): the candidate in progress is finished, no other
  token.reset();
  calls = 0;
  const LinkProbabilityFn cancelling = [&](const Eigen::Vector3d& x, const Eigen::Vector3d& y) {
    if (++calls == 5) token.cancel();
    return linkWithin30m(x, y);
  };
  a = adviseRelay(g, d.p, robot, {}, cancelling, RelayAdviceParams(), context);
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.error(), kCancelledError);
  EXPECT_LT(calls, all_calls);
}

TEST(AdviseRelay, FadingLinkAtTheBestSpotDropsNow) {
  Drift d;
  const CellGraph g = graphOf(d.cells);
  // at x = 29.5 the robot's p is 0.99 (< p_keep, >= p_drop); no farther cell qualifies
  const auto a = adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {}, linkWithin30m, RelayAdviceParams());
  ASSERT_TRUE(a.ok()) << a.error();
  EXPECT_EQ(a->action, RelayAction::kDropNow) << a->reason;
  EXPECT_NEAR(a->drop_position.x(), 29.5, 1e-9);
  // it connects the cells up to 59.5 that are not connected today (30.5 .. 59.5 with p < 0.8)
  EXPECT_EQ(a->cells_gained, 30u);
  EXPECT_GT(a->cells_target, 60u);
}

TEST(AdviseRelay, LostLinkGoesBackToTheBestDropPoint) {
  Drift d;
  const CellGraph g = graphOf(d.cells);
  const auto a = adviseRelay(g, d.p, {60.5, 0.5, 0.5}, {}, linkWithin30m, RelayAdviceParams());
  ASSERT_TRUE(a.ok()) << a.error();
  EXPECT_EQ(a->action, RelayAction::kGoBack) << a->reason;
  EXPECT_NEAR(a->drop_position.x(), 29.5, 1e-9);  // the farthest cell with p >= p_drop covers the most
  ASSERT_FALSE(a->path.empty());
  EXPECT_NEAR(a->path.front().x(), 60.5, 1e-9);
  EXPECT_NEAR(a->path.back().x(), 29.5, 1e-9);
}

TEST(AdviseRelay, GoalsSelectTheTargetsAndNothingConnectedIsNoneKnown) {
  Drift d;
  const CellGraph g = graphOf(d.cells);
  RelayAdviceParams p;
  p.goal_radius_m = 3.0;
  const auto a = adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {{45.5, 0.5, 0.5}}, linkWithin30m, p);
  ASSERT_TRUE(a.ok()) << a.error();
  EXPECT_EQ(a->cells_target, 7u);  // 42.5 .. 48.5
  EXPECT_EQ(a->cells_gained, 7u);
  std::vector<double> none(d.cells.size(), 0.1);
  const auto b = adviseRelay(g, none, {29.5, 0.5, 0.5}, {}, linkWithin30m, RelayAdviceParams());
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->action, RelayAction::kNoneKnown);
  EXPECT_FALSE(adviseRelay(g, d.p, {500, 0, 0}, {}, linkWithin30m, RelayAdviceParams()).ok());
  RelayAdviceParams bad;
  bad.p_keep = 0.5;  // below p_drop
  const auto c = adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {}, linkWithin30m, bad);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.error().find("relay_advice.p_keep"), std::string::npos);
}

TEST(AdviseRelay, TheLinkAheadFallingDropsWhileTheRobotIsStillConnected) {
  // At x = 15.5 the robot is well connected (p 0.999 >= p_keep); its goal at
  // x = 40.5 (its route ahead) is not: the cells within 5 m (35.5 .. 45.5)
  // are all below p_min. A relay where it stands reaches them (30 m), as
  // far as one at the farthest drop cell (29.5) does: drop now, no walk back.
  Drift d;
  const CellGraph g = graphOf(d.cells);
  RelayAdviceParams p;
  p.goal_radius_m = 5.0;
  const Eigen::Vector3d robot{15.5, 0.5, 0.5}, goal{40.5, 0.5, 0.5};
  const auto a = adviseRelay(g, d.p, robot, {goal}, linkWithin30m, p);
  ASSERT_TRUE(a.ok()) << a.error();
  EXPECT_EQ(a->action, RelayAction::kDropNow) << a->reason;
  EXPECT_NEAR(a->drop_position.x(), 15.5, 1e-9);
  EXPECT_EQ(a->cells_target, 11u);
  EXPECT_EQ(a->cells_gained, 11u);
  // the goal still connected (x = 25.5: 20.5 .. 30.5, p >= 0.99): keep going
  const auto near = adviseRelay(g, d.p, robot, {{25.5, 0.5, 0.5}}, linkWithin30m, p);
  ASSERT_TRUE(near.ok());
  EXPECT_EQ(near->action, RelayAction::kKeepGoing) << near->reason;
  // less than ahead_share of the goal's cells lost: keep going (goal 32.5:
  // 27.5 .. 37.5, of which 30.5 .. 37.5 are lost: 8 of 11, 0.73)
  const Eigen::Vector3d edge{32.5, 0.5, 0.5};
  p.ahead_share = 0.8;
  const auto part = adviseRelay(g, d.p, robot, {edge}, linkWithin30m, p);
  ASSERT_TRUE(part.ok());
  EXPECT_EQ(part->action, RelayAction::kKeepGoing) << part->reason;
  p.ahead_share = 0.7;
  const auto most = adviseRelay(g, d.p, robot, {edge}, linkWithin30m, p);
  ASSERT_TRUE(most.ok());
  EXPECT_EQ(most->action, RelayAction::kDropNow) << most->reason;
  // without goals nothing says where the robot goes: keep going
  const auto none = adviseRelay(g, d.p, robot, {}, linkWithin30m, RelayAdviceParams());
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(none->action, RelayAction::kKeepGoing);
}

TEST(AdviseRelay, TheBudgetPacesEarlyDropsButNeverAFadingLink) {
  Drift d;
  const CellGraph g = graphOf(d.cells);
  RelayAdviceParams p;
  p.goal_radius_m = 5.0;
  p.pace_share = 0.5;
  RelayContext ctx;
  ctx.relays_left = 2;
  ctx.time_left_s = 200.0;  // the pace: 0.5 x 200 / 2 = 50 s between early drops
  ctx.since_last_drop_s = 20.0;
  const Eigen::Vector3d goal{40.5, 0.5, 0.5};
  const auto wait = adviseRelay(g, d.p, {15.5, 0.5, 0.5}, {goal}, linkWithin30m, p, ctx);
  ASSERT_TRUE(wait.ok()) << wait.error();
  EXPECT_EQ(wait->action, RelayAction::kKeepGoing) << wait->reason;
  EXPECT_NE(wait->reason.find("pace allows the next drop in 30 s"), std::string::npos) << wait->reason;
  ctx.since_last_drop_s = 50.0;
  const auto now = adviseRelay(g, d.p, {15.5, 0.5, 0.5}, {goal}, linkWithin30m, p, ctx);
  ASSERT_TRUE(now.ok());
  EXPECT_EQ(now->action, RelayAction::kDropNow) << now->reason;
  // more relays left or less time: an earlier pace
  ctx.since_last_drop_s = 20.0;
  ctx.relays_left = 6;  // 0.5 x 200 / 6 = 16.7 s
  const auto many = adviseRelay(g, d.p, {15.5, 0.5, 0.5}, {goal}, linkWithin30m, p, ctx);
  ASSERT_TRUE(many.ok());
  EXPECT_EQ(many->action, RelayAction::kDropNow) << many->reason;
  // no budget given, or pace_share 0: no pacing
  ctx.relays_left = 2;
  p.pace_share = 0.0;
  const auto unpaced = adviseRelay(g, d.p, {15.5, 0.5, 0.5}, {goal}, linkWithin30m, p, ctx);
  ASSERT_TRUE(unpaced.ok());
  EXPECT_EQ(unpaced->action, RelayAction::kDropNow);
  // a fading link (x = 29.5, p 0.99) drops now whatever the pace
  p.pace_share = 10.0;
  ctx.since_last_drop_s = 0.0;
  const auto fading = adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {goal}, linkWithin30m, p, ctx);
  ASSERT_TRUE(fading.ok());
  EXPECT_EQ(fading->action, RelayAction::kDropNow) << fading->reason;
}

TEST(AdviseRelay, NoDropNextToAStaticRadio) {
  // A relay stands at x = 25: the cells within min_static_spacing_m (10 m)
  // of it are no drop place. At x = 29.5 (fading) the robot cannot drop
  // where it stands; the best place left is x = 14.5 (it covers up to 44.5).
  Drift d;
  const CellGraph g = graphOf(d.cells);
  RelayContext ctx;
  ctx.statics = {{25.0, 0.5, 0.5}};
  const auto a = adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {}, linkWithin30m, RelayAdviceParams(), ctx);
  ASSERT_TRUE(a.ok()) << a.error();
  EXPECT_EQ(a->action, RelayAction::kGoBack) << a->reason;
  EXPECT_NEAR(a->drop_position.x(), 14.5, 1e-9);
  RelayAdviceParams p;
  p.min_static_spacing_m = 0.0;  // off: as without the relay
  const auto off = adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {}, linkWithin30m, p, ctx);
  ASSERT_TRUE(off.ok());
  EXPECT_EQ(off->action, RelayAction::kDropNow);
  // every drop cell near a static radio: none known; a static radio not finite: an error
  ctx.statics = {{0.0, 0.5, 0.5}, {15.0, 0.5, 0.5}, {28.0, 0.5, 0.5}};
  const auto none = adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {}, linkWithin30m, RelayAdviceParams(), ctx);
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(none->action, RelayAction::kNoneKnown);
  ctx.statics = {{std::nan(""), 0.0, 0.0}};
  EXPECT_FALSE(adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {}, linkWithin30m, RelayAdviceParams(), ctx).ok());
}


/// The retreat's world: the drift's cells, all predicted connected (a blind
/// model: p_connected 0.999 everywhere, every link up), a base at x = 0 whose
/// graph is only itself, and a route x = 2, 4, ..., 60 along which the robot
/// heard the base (path gain -60 dB: -40 dBm from 20 dBm, linked) up to
/// x = 30 and nothing after (silence).
struct RetreatWorld {
  std::vector<Eigen::Vector3d> cells;
  std::vector<double> p;
  RadioGraph graph;
  RouteLinks route;
  RelayContext context;
  RetreatWorld(double heard_until_x = 30.0, double route_until_x = 60.0) {
    for (int x = 0; x <= 100; ++x) {
      cells.emplace_back(x + 0.5, 0.5, 0.5);
      p.push_back(0.999);
    }
    auto g = solveRadioGraph({{"base", RadioVertexKind::kBase, {0.5, 0.5, 0.5}, 20.0}}, {}, RadioGraphParams());
    EXPECT_TRUE(g.ok()) << g.error();
    graph = *g;
    for (double x = 2.0; x <= route_until_x + 1e-9; x += 2.0) {
      const Eigen::Vector3d at(x + 0.5, 0.5, 0.5);
      if (x <= heard_until_x) {
        route.heard(at, x, "base", -60.0);
      } else {
        route.silent(at, x, "base");
      }
    }
    context.statics = {{0.5, 0.5, 0.5}};
    context.relays_left = 2;
    context.route = &route;
    context.radio_graph = &graph;
    context.measured.relay_tx_power_dbm = 17.0;
  }
};

double alwaysUp(const Eigen::Vector3d&, const Eigen::Vector3d&) { return 1.0; }

/// The retreat alone: the measured places off (they would turn the
/// measured silence into the advice's own go_back; see MeasuredPlaces below).
RelayAdviceParams retreatOnly() {
  RelayAdviceParams p;
  p.measured_places = false;
  return p;
}

TEST(AdviseRelay, ARobotThatLostTheChainByItsMeasurementsIsToldToRetreatToItsNewestMeasuredLink) {
  RetreatWorld w;
  const CellGraph g = graphOf(w.cells);
  const Eigen::Vector3d robot(60.5, 0.5, 0.5);
  const auto a = adviseRelay(g, w.p, robot, {}, alwaysUp, retreatOnly(), w.context);
  ASSERT_TRUE(a.ok()) << a.error();
  // the map (blind) says all is well; the robot's own measurements say it is lost
  EXPECT_EQ(a->action, RelayAction::kKeepGoing) << a->reason;
  const RetreatAdvice& r = a->retreat;
  EXPECT_TRUE(r.lost);
  EXPECT_LT(r.robot_p_measured, 0.01);
  ASSERT_TRUE(r.found) << r.reason;
  EXPECT_TRUE(r.advised) << r.reason;
  // the newest place where it heard the base: x = 30 (not one nearer the base)
  EXPECT_NEAR(r.point.x(), 30.5, 1e-9);
  EXPECT_GE(r.p_connected, 0.9);
  EXPECT_NEAR(r.since_s, 30.0, 1e-9);
  EXPECT_NE(r.reason.find("walk back"), std::string::npos) << r.reason;

  // where it heard the base last, it is not lost: no retreat
  RetreatWorld near(30.0, 30.0);
  const auto b = adviseRelay(g, near.p, {30.5, 0.5, 0.5}, {}, alwaysUp, retreatOnly(), near.context);
  ASSERT_TRUE(b.ok()) << b.error();
  EXPECT_FALSE(b->retreat.lost);
  EXPECT_FALSE(b->retreat.advised);
  EXPECT_GT(b->retreat.robot_p_measured, 0.9);

  // no relay left, no route, or the retreat off: none
  RelayContext none = w.context;
  none.relays_left = 0;
  const auto c = adviseRelay(g, w.p, robot, {}, alwaysUp, retreatOnly(), none);
  ASSERT_TRUE(c.ok());
  EXPECT_FALSE(c->retreat.lost || c->retreat.advised);
  none = w.context;
  none.route = nullptr;
  const auto d = adviseRelay(g, w.p, robot, {}, alwaysUp, retreatOnly(), none);
  ASSERT_TRUE(d.ok());
  EXPECT_FALSE(d->retreat.advised);
  RelayAdviceParams off = retreatOnly();
  off.retreat_p_lost = 0.0;
  const auto e = adviseRelay(g, w.p, robot, {}, alwaysUp, off, w.context);
  ASSERT_TRUE(e.ok());
  EXPECT_FALSE(e->retreat.advised);

  // heard only near the base (within min_static_spacing_m of it): lost, but no place qualifies
  RetreatWorld close(8.0);
  const auto f = adviseRelay(g, close.p, robot, {}, alwaysUp, retreatOnly(), close.context);
  ASSERT_TRUE(f.ok());
  EXPECT_TRUE(f->retreat.lost);
  EXPECT_FALSE(f->retreat.found);
  EXPECT_FALSE(f->retreat.advised);
  EXPECT_NE(f->retreat.reason.find("no place"), std::string::npos) << f->retreat.reason;

  // a weak measured link (-88 dBm from the relay's 17 dBm at -105 dB) does not qualify: the newest strong one does
  RetreatWorld weak;
  weak.route.heard({40.5, 0.5, 0.5}, 61.0, "base", -105.0);  // revisited x = 40 later, weakly heard
  weak.route.silent({60.5, 0.5, 0.5}, 62.0, "base");         // and back where it is lost
  const auto h = adviseRelay(g, weak.p, robot, {}, alwaysUp, retreatOnly(), weak.context);
  ASSERT_TRUE(h.ok());
  ASSERT_TRUE(h->retreat.advised) << h->retreat.reason;
  EXPECT_NEAR(h->retreat.point.x(), 30.5, 1e-9);
}

TEST(AdviseRelay, AGoBackTheMeasurementsTrustGoesBeforeTheRetreat) {
  // the drift's map: the robot at x = 60 is cut off, the best drop cell is
  // near x = 30 (p 0.99), which it measured well: the go_back is trusted;
  // measured silence there instead: the retreat is advised
  Drift d;
  const CellGraph g = graphOf(d.cells);
  RetreatWorld w;
  const auto a = adviseRelay(g, d.p, {60.5, 0.5, 0.5}, {}, linkWithin30m, retreatOnly(), w.context);
  ASSERT_TRUE(a.ok()) << a.error();
  ASSERT_EQ(a->action, RelayAction::kGoBack) << a->reason;
  ASSERT_GT(a->cells_gained, 0u);
  EXPECT_TRUE(a->retreat.lost);
  EXPECT_TRUE(a->retreat.found);
  const long at = w.route.near(a->drop_position);
  ASSERT_GE(at, 0);  // the go_back's cell is a measured place of the route
  EXPECT_FALSE(a->retreat.advised) << a->retreat.reason;
  // the same route but silent everywhere past x = 10: the go_back's place is not trusted
  RetreatWorld s(10.0);  // x = 10 is just 10 m from the base: a place that qualifies
  const auto b = adviseRelay(g, d.p, {60.5, 0.5, 0.5}, {}, linkWithin30m, retreatOnly(), s.context);
  ASSERT_TRUE(b.ok()) << b.error();
  ASSERT_EQ(b->action, RelayAction::kGoBack);
  ASSERT_TRUE(b->retreat.found) << b->retreat.reason;
  EXPECT_TRUE(b->retreat.advised) << b->retreat.reason;
  EXPECT_NEAR(b->retreat.point.x(), 10.5, 1e-9);
}

TEST(AdviseRelay, MeasuredPlacesTakeTheirProbabilityFromTheMeasurementsNotThePrediction) {
  // the drift's map predicts a fading link at x = 28.5 (p 0.99: drop now)
  // and a comfortable one at x = 14.5 (0.999); the robot measured otherwise
  // at those places of its route: the base strong at x = 28.5 (-60 dB),
  // silent at x = 14.5
  Drift d;
  const CellGraph g = graphOf(d.cells);
  RetreatWorld w(30.0, 30.0);  // heard at x = 2 .. 30 (places at x + 0.5)
  RelayAdviceParams on;
  on.measured_places = true;
  on.retreat_p_lost = 0.0;  // the advice's own action only
  RelayAdviceParams off = on;
  off.measured_places = false;
  const Eigen::Vector3d fading(28.5, 0.5, 0.5);
  const auto predicted = adviseRelay(g, d.p, fading, {}, linkWithin30m, off, w.context);
  ASSERT_TRUE(predicted.ok()) << predicted.error();
  EXPECT_EQ(predicted->action, RelayAction::kDropNow) << predicted->reason;
  EXPECT_NEAR(predicted->robot_p_connected, 0.99, 1e-9);
  // measured strong where it stands: comfortable, keep going
  const auto measured = adviseRelay(g, d.p, fading, {}, linkWithin30m, on, w.context);
  ASSERT_TRUE(measured.ok()) << measured.error();
  EXPECT_EQ(measured->action, RelayAction::kKeepGoing) << measured->reason;
  EXPECT_GT(measured->robot_p_connected, 0.99);
  // measured silent where the map says 0.999: lost there, go back to a place it heard the base
  RetreatWorld s(10.0, 16.0);  // heard at x = 2 .. 10, silent at 12 .. 16
  std::vector<bool> passed(d.cells.size(), false);  // it can drop where it has been
  for (std::size_t i = 0; i < d.cells.size(); ++i) passed[i] = d.cells[i].x() <= 14.5;
  s.context.droppable = &passed;
  const auto silent = adviseRelay(g, d.p, {14.5, 0.5, 0.5}, {}, linkWithin30m, on, s.context);
  ASSERT_TRUE(silent.ok()) << silent.error();
  EXPECT_LT(silent->robot_p_connected, 0.01);
  EXPECT_EQ(silent->action, RelayAction::kGoBack) << silent->reason;
  EXPECT_LT(silent->drop_position.x(), 14.0);  // back, not where it stands
  EXPECT_NE(silent->drop_position.x(), 12.5);  // nor at the place measured silent
  const auto blind = adviseRelay(g, d.p, {14.5, 0.5, 0.5}, {}, linkWithin30m, off, s.context);
  ASSERT_TRUE(blind.ok());
  EXPECT_EQ(blind->action, RelayAction::kKeepGoing) << blind->reason;
  // without a route or a graph, the prediction
  RelayContext none = s.context;
  none.route = nullptr;
  const auto unknown = adviseRelay(g, d.p, {14.5, 0.5, 0.5}, {}, linkWithin30m, on, none);
  ASSERT_TRUE(unknown.ok());
  EXPECT_NEAR(unknown->robot_p_connected, 0.999, 1e-9);
}

TEST(AdviseRelay, TheRobotsOwnConnectionComesFromThePlaceItMeasuredLastWhenThatIsNextToIt) {
  // The robot reported last at x = 26.5 (the base at -60 dB) and stands at
  // x = 27.5, a cell with no measurement of its own, where the map predicts
  // a fading link (p 0.99). Its latest measurement, one cell back, says it
  // is comfortable: keep going, no drop. Three cells on (x = 29.5, 3 m from
  // the last report, more than two cells) the prediction judges again.
  Drift d;
  const CellGraph g = graphOf(d.cells);
  RetreatWorld w(26.0, 26.0);  // heard at x = 2 .. 26 (places at x + 0.5)
  ASSERT_EQ(w.route.places()[std::size_t(w.route.latest())].position_m.x(), 26.5);
  RelayAdviceParams on;
  on.retreat_p_lost = 0.0;  // the advice's own action only
  RelayAdviceParams off = on;
  off.measured_places = false;
  const Eigen::Vector3d between(27.5, 0.5, 0.5);
  const auto measured = adviseRelay(g, d.p, between, {}, linkWithin30m, on, w.context);
  ASSERT_TRUE(measured.ok()) << measured.error();
  EXPECT_GT(measured->robot_p_connected, 0.99);
  EXPECT_EQ(measured->action, RelayAction::kKeepGoing) << measured->reason;
  const auto predicted = adviseRelay(g, d.p, between, {}, linkWithin30m, off, w.context);
  ASSERT_TRUE(predicted.ok()) << predicted.error();
  EXPECT_NEAR(predicted->robot_p_connected, 0.99, 1e-9);
  EXPECT_EQ(predicted->action, RelayAction::kDropNow) << predicted->reason;
  const auto far = adviseRelay(g, d.p, {29.5, 0.5, 0.5}, {}, linkWithin30m, on, w.context);
  ASSERT_TRUE(far.ok()) << far.error();
  EXPECT_NEAR(far->robot_p_connected, 0.99, 1e-9);
  EXPECT_EQ(far->action, RelayAction::kDropNow) << far->reason;
}

TEST(RouteLinks, PlacesMergeWithinTheRadiusAreBoundedAndIgnoreBadInput) {
  RouteLinks r(1.0, 3);
  r.heard({0, 0, 0}, 0.0, "base", -60.0);
  r.heard({0.5, 0, 0}, 1.0, "base", -70.0);  // the same place
  r.silent({0.6, 0, 0}, 2.0, "relay");
  ASSERT_EQ(r.places().size(), 1u);
  const RoutePlace& p0 = r.places()[0];
  EXPECT_EQ(p0.heard.at("base").n, 2u);
  EXPECT_NEAR(p0.heard.at("base").sum_gain_db, -130.0, 1e-9);
  EXPECT_EQ(p0.heard.at("relay").silent, 1u);
  EXPECT_NEAR(p0.last_t_s, 2.0, 1e-12);
  for (int k = 1; k <= 3; ++k) r.heard({2.0 * k, 0, 0}, 2.0 + k, "base", -60.0);
  ASSERT_EQ(r.places().size(), 3u);  // the oldest forgotten
  EXPECT_NEAR(r.places().front().position_m.x(), 2.0, 1e-12);
  EXPECT_EQ(r.latest(), 2);
  EXPECT_EQ(r.near({4.4, 0, 0}), 1);
  EXPECT_EQ(r.near({8.5, 0, 0}), -1);
  r.heard({4.2, 0, 0}, 9.0, "base", -60.0);  // back at x = 4: that place, now the latest
  EXPECT_EQ(r.latest(), 1);
  EXPECT_EQ(r.places().size(), 3u);
  const double nan = std::nan("");
  r.heard({nan, 0, 0}, 10.0, "base", -60.0);
  r.heard({9, 0, 0}, nan, "base", -60.0);
  r.heard({9, 0, 0}, 10.0, "base", nan);
  r.silent({nan, 0, 0}, 10.0, "base");
  EXPECT_EQ(r.places().size(), 3u);
  EXPECT_EQ(r.latest(), 1);
  r.clear();
  EXPECT_TRUE(r.places().empty());
  EXPECT_EQ(r.latest(), -1);
}

TEST(MeasuredRelayProbability, MeasurementsOverridePredictionsSilenceIsTheNoiseFloor) {
  auto g = solveRadioGraph({{"base", RadioVertexKind::kBase, {0, 0, 0}, 20.0}}, {}, RadioGraphParams());
  ASSERT_TRUE(g.ok()) << g.error();
  MeasuredLinkParams m;
  m.relay_tx_power_dbm = 17.0;
  const Eigen::Vector3d at(50, 0, 0);
  // nothing measured: the prediction
  EXPECT_NEAR(measuredRelayProbability(*g, nullptr, at, alwaysUp, m), 1.0, 1e-12);
  RoutePlace place;
  place.heard["base"].silent = 3;  // only silence: a report at -94 dBm, far below -85
  EXPECT_LT(measuredRelayProbability(*g, &place, at, alwaysUp, m), 1e-3);
  place.heard["base"].n = 2;  // heard twice at -60 dB: -43 dBm at the relay's 17 dBm
  place.heard["base"].sum_gain_db = -120.0;
  EXPECT_GT(measuredRelayProbability(*g, &place, at, [](const Eigen::Vector3d&, const Eigen::Vector3d&) { return 0.0; }, m),
            0.999);
  // at the threshold (-85 dBm = 17 - 102): a coin
  place.heard["base"].sum_gain_db = -204.0;
  EXPECT_NEAR(measuredRelayProbability(*g, &place, at, alwaysUp, m), 0.5, 1e-6);
  // next to the radio: linked whatever was heard
  EXPECT_NEAR(measuredRelayProbability(*g, &place, {0.01, 0, 0}, alwaysUp, m), 1.0, 1e-12);
}
}  // namespace
}  // namespace propeml
