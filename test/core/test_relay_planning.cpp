// Paths through the explored free space, the nearest connected place, relay advice.
#include <gtest/gtest.h>

#include <cmath>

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
      p.push_back(d <= 20 ? 0.99 : d <= 30 ? 0.93 : d <= 35 ? 0.5 : 0.0);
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

TEST(AdviseRelay, FadingLinkAtTheBestSpotDropsNow) {
  Drift d;
  const CellGraph g = graphOf(d.cells);
  // at x = 29.5 the robot's p is 0.93 (< p_keep, >= p_drop); no farther cell qualifies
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
  // At x = 15.5 the robot is well connected (p 0.99 >= p_keep); its goal at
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
  // the goal still connected (x = 25.5: 20.5 .. 30.5, p >= 0.93): keep going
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
  // a fading link (x = 29.5, p 0.93) drops now whatever the pace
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

}  // namespace
}  // namespace propeml
