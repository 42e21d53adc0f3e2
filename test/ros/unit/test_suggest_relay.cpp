// Unit tests of ~suggest_relay's retreat (no roscore): the node's memory of
// a robot's route (NodeContext: measured reports and silence) and the
// service's answer from a refresh's state (suggestRelayAnswer, what
// ConnectivityServices::suggestRelay calls after its tf lookups).
#include <gtest/gtest.h>

#include <cmath>

#include "propeml/ros/connectivity_services.h"
#include "propeml/ros/node_context.h"

namespace propeml {
namespace {

NodeParams teamParams() {
  NodeParams p;
  RobotParams r;
  r.id = "husky1";
  r.radio_id = "husky1";
  r.tx_power_dbm = 17.0;
  p.robots.push_back(r);
  return p;
}

/// A report of the base heard by the robot at x (path gain -60 dB: linked), as the sampler makes it.
Sample heardFromBase(double x, double t_s) {
  Sample s;
  s.t_s = t_s;
  s.tx_id = "base";
  s.rx_id = "husky1";
  s.tx = Eigen::Vector3d(0.5, 0.5, 0.5);
  s.rx = Eigen::Vector3d(x, 0.5, 0.5);
  s.rss_dbm = -40.0;
  s.path_loss_db = 60.0;
  return s;
}

/// A drift of 1 m cells x = 0.5 .. 100.5 that the (blind) map predicts connected
/// everywhere, the graph of the base alone (and the robot).
ConnectivityState blindState() {
  ConnectivityState s;
  std::vector<Eigen::Vector3d> cells;
  for (int x = 0; x <= 100; ++x) {
    cells.emplace_back(x + 0.5, 0.5, 0.5);
    s.p_connected.push_back(0.999);  // above relay_advice/p_keep: comfortable
  }
  auto g = CellGraph::build(cells, CellGraphParams());
  EXPECT_TRUE(g) << g.error();
  s.cells = std::move(g.value());
  auto rg = solveRadioGraph({{"base", RadioVertexKind::kBase, {0.5, 0.5, 0.5}, 20.0},
                             {"husky1", RadioVertexKind::kRobot, {60.5, 0.5, 0.5}, 17.0}},
                            {}, RadioGraphParams());
  EXPECT_TRUE(rg) << rg.error();
  s.graph = std::move(rg.value());
  return s;
}

/// A robot's route x = 2.5 .. 60.5 that heard the base (-60 dB) up to x = 30.5 and was silent beyond.
RouteLinks lostRoute() {
  RouteLinks route;
  for (int k = 1; k <= 30; ++k) {
    const Eigen::Vector3d at(2.0 * k + 0.5, 0.5, 0.5);
    if (k <= 15) {
      route.heard(at, double(k), "base", -60.0);
    } else {
      route.silent(at, double(k), "base");
    }
  }
  return route;
}

double alwaysUp(const Eigen::Vector3d&, const Eigen::Vector3d&) { return 1.0; }

TEST(SuggestRelayRetreat, TheNodeRemembersWhatTheRobotHeardAlongItsRouteAndItsSilence) {
  NodeContext ctx(teamParams());
  {
    std::lock_guard<std::mutex> lock(ctx.sampler_mutex);
    ctx.sampler.setRadio({"base", RadioKind::kBase, 20.0});
    ctx.sampler.setRadio({"husky1", RadioKind::kRobot, 17.0});
    ASSERT_TRUE(ctx.sampler.tracks().addSample("base", {0.0, {0.5, 0.5, 0.5}}).ok());
    for (int k = 0; k <= 30; ++k) {
      ASSERT_TRUE(ctx.sampler.tracks().addSample("husky1", {double(k), {2.0 * k + 0.5, 0.5, 0.5}}).ok());
    }
  }
  // heard the base up to x = 30.5 (t = 15 s); afterwards on the air (a report
  // from another robot's radio would do; here the base reports it weakly
  // once at t = 16, then nothing)
  for (int k = 1; k <= 15; ++k) {
    Sample s = heardFromBase(2.0 * k + 0.5, double(k));
    ctx.addSample(s);
  }
  RouteLinks r = ctx.routeLinks("husky1");
  ASSERT_EQ(r.places().size(), 15u);
  EXPECT_EQ(r.places().back().heard.at("base").n, 1u);
  EXPECT_NEAR(r.places().back().heard.at("base").sum_gain_db, -60.0, 1e-9);
  EXPECT_NEAR(r.places().back().position_m.x(), 30.5, 1e-9);
  // an augmented sample is no measurement
  Sample aug = heardFromBase(40.5, 20.0);
  aug.augmented = true;
  ctx.addSample(aug);
  EXPECT_EQ(ctx.routeLinks("husky1").places().size(), 15u);
  // the robot at x = 40.5 (t = 20 s) on the air, hearing a relay but not the base: silent there
  {
    std::lock_guard<std::mutex> lock(ctx.sampler_mutex);
    ctx.sampler.setRadio({"relay1", RadioKind::kRelay, 17.0});
    ASSERT_TRUE(ctx.sampler.tracks().addSample("relay1", {0.0, {10.5, 0.5, 0.5}}).ok());
  }
  Sample relay = heardFromBase(40.5, 20.0);
  relay.tx_id = "relay1";
  relay.tx = Eigen::Vector3d(10.5, 0.5, 0.5);
  relay.path_loss_db = 110.0;
  ctx.addSample(relay);
  ctx.noteRouteSilence(20.5);
  r = ctx.routeLinks("husky1");
  ASSERT_EQ(r.places().size(), 16u);
  const RoutePlace& lost = r.places()[std::size_t(r.latest())];
  EXPECT_NEAR(lost.position_m.x(), 40.5, 1e-9);
  EXPECT_EQ(lost.heard.at("base").silent, 1u);
  EXPECT_EQ(lost.heard.at("base").n, 0u);
  EXPECT_EQ(lost.heard.at("relay1").n, 1u);
  // each newest report's silence once
  ctx.noteRouteSilence(20.7);
  EXPECT_EQ(ctx.routeLinks("husky1").places()[std::size_t(r.latest())].heard.at("base").silent, 1u);
  // unknown robots have an empty route; a time jump forgets them
  EXPECT_TRUE(ctx.routeLinks("nobody").places().empty());
  ctx.clearRecentReports();
  EXPECT_TRUE(ctx.routeLinks("husky1").places().empty());
}

TEST(SuggestRelayRetreat, ARobotThatLostTheChainWithRelaysLeftIsToldToRetreatAndNotOtherwise) {
  NodeParams params = teamParams();
  // the retreat alone: with the measured places the advice itself sees the
  // silence where the robot stands (below)
  params.relay_advice.measured_places = false;
  const ConnectivityState state = blindState();
  const RouteLinks route = lostRoute();
  std_msgs::Header h;
  h.frame_id = "map";
  propeml::SuggestRelay::Request req;
  req.robot_id = "husky1";
  req.relays_left = 2;
  propeml::SuggestRelay::Response res;
  suggestRelayAnswer(state, params.robots[0], {60.5, 0.5, 0.5}, {}, req, route, alwaysUp, params, h, res);
  ASSERT_TRUE(res.success) << res.message;
  EXPECT_EQ(res.advice.action_name, "keep_going");  // the blind map's advice
  EXPECT_TRUE(res.retreat) << res.retreat_reason;
  EXPECT_NEAR(res.retreat_point.x, 30.5, 1e-9);  // the newest place where it heard the base
  EXPECT_GE(res.retreat_p_connected, params.relay_advice.p_drop);
  EXPECT_NE(res.message.find("retreat: "), std::string::npos) << res.message;
  EXPECT_NE(res.retreat_reason.find("walk back"), std::string::npos) << res.retreat_reason;

  // the whole budget given: the same retreat
  req.mission_time_left_s = 600.0;
  req.since_last_drop_s = 10.0;
  suggestRelayAnswer(state, params.robots[0], {60.5, 0.5, 0.5}, {}, req, route, alwaysUp, params, h, res);
  ASSERT_TRUE(res.success) << res.message;
  EXPECT_TRUE(res.retreat);
  EXPECT_NEAR(res.retreat_point.x, 30.5, 1e-9);

  // no relays left (not given): no retreat
  req.relays_left = 0;
  suggestRelayAnswer(state, params.robots[0], {60.5, 0.5, 0.5}, {}, req, route, alwaysUp, params, h, res);
  ASSERT_TRUE(res.success) << res.message;
  EXPECT_FALSE(res.retreat);
  EXPECT_TRUE(res.retreat_reason.empty()) << res.retreat_reason;

  // where it still hears the base: not lost
  req.relays_left = 2;
  RouteLinks linked;
  for (int k = 1; k <= 15; ++k) linked.heard({2.0 * k + 0.5, 0.5, 0.5}, double(k), "base", -60.0);
  suggestRelayAnswer(state, params.robots[0], {30.5, 0.5, 0.5}, {}, req, linked, alwaysUp, params, h, res);
  ASSERT_TRUE(res.success) << res.message;
  EXPECT_FALSE(res.retreat);
  EXPECT_EQ(res.retreat_p_connected, 0.0);

  // nothing remembered: the advice alone
  suggestRelayAnswer(state, params.robots[0], {60.5, 0.5, 0.5}, {}, req, RouteLinks(), alwaysUp, params, h, res);
  ASSERT_TRUE(res.success) << res.message;
  EXPECT_FALSE(res.retreat);

  // the measured places (the default): the node's advice takes the robot's
  // own connection from the silence where it stands, not from the blind map
  params.relay_advice.measured_places = true;
  suggestRelayAnswer(state, params.robots[0], {60.5, 0.5, 0.5}, {}, req, route, alwaysUp, params, h, res);
  ASSERT_TRUE(res.success) << res.message;
  EXPECT_NE(res.advice.action_name, "keep_going") << res.advice.reason;
  EXPECT_LT(res.advice.robot_p_connected, 0.01);
}

TEST(SuggestRelayRetreat, TheTopicsAdviceContextCarriesTheRobotsRouteAsTheServiceDoes) {
  // ~relay_advice advises each robot with relayContext as ~suggest_relay
  // does (no budget): the robot silent where it stands is not comfortable,
  // whatever the blind map says; the context has the graph's base as a
  // static radio and judges the robot's measurements at its own power
  const NodeParams params = teamParams();
  const ConnectivityState state = blindState();
  const RouteLinks route = lostRoute();
  const RelayContext context = relayContext(state, params.robots[0], route, params);
  ASSERT_EQ(context.statics.size(), 1u);  // the base, not the robot
  EXPECT_NEAR(context.statics[0].x(), 0.5, 1e-12);
  EXPECT_EQ(context.route, &route);
  EXPECT_EQ(context.radio_graph, &state.graph);
  EXPECT_DOUBLE_EQ(context.measured.relay_tx_power_dbm, 17.0);
  EXPECT_DOUBLE_EQ(context.measured.measurement_std_db, params.radio_graph.measurement_std_db);
  EXPECT_FALSE(context.hasBudget());
  const auto topic = adviseRelay(state.cells, state.p_connected, {60.5, 0.5, 0.5}, {}, alwaysUp,
                                 params.relay_advice, context);
  ASSERT_TRUE(topic.ok()) << topic.error();
  EXPECT_LT(topic->robot_p_connected, 0.01);
  EXPECT_NE(topic->action, RelayAction::kKeepGoing) << topic->reason;
  // and the service's answer without a budget is that advice
  std_msgs::Header h;
  h.frame_id = "map";
  propeml::SuggestRelay::Request req;
  propeml::SuggestRelay::Response res;
  suggestRelayAnswer(state, params.robots[0], {60.5, 0.5, 0.5}, {}, req, route, alwaysUp, params, h, res);
  ASSERT_TRUE(res.success) << res.message;
  EXPECT_EQ(res.advice.action_name, toString(topic->action));
  EXPECT_DOUBLE_EQ(res.advice.robot_p_connected, topic->robot_p_connected);
}

}  // namespace
}  // namespace propeml
