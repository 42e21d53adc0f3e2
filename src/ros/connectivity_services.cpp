#include "propeml/ros/connectivity_services.h"

#include <ros/console.h>

#include <cmath>
#include <cstring>

#include "log_util.h"
#include "propeml/decisions/connectivity_map.h"
#include "propeml/ros/conversions.h"
#include "service_util.h"

namespace propeml {

namespace {

std::uint8_t kindOf(RadioVertexKind k) {
  switch (k) {
    case RadioVertexKind::kBase:
      return propeml::RadioNode::BASE;
    case RadioVertexKind::kRelay:
      return propeml::RadioNode::RELAY;
    case RadioVertexKind::kRobot:
      return propeml::RadioNode::ROBOT;
  }
  return propeml::RadioNode::ROBOT;
}

std::uint8_t actionOf(RelayAction a) {
  switch (a) {
    case RelayAction::kKeepGoing:
      return propeml::RelaySuggestion::KEEP_GOING;
    case RelayAction::kDropNow:
      return propeml::RelaySuggestion::DROP_NOW;
    case RelayAction::kGoBack:
      return propeml::RelaySuggestion::GO_BACK;
    case RelayAction::kNoneKnown:
      return propeml::RelaySuggestion::NONE_KNOWN;
  }
  return propeml::RelaySuggestion::NONE_KNOWN;
}

}  // namespace

propeml::RadioNetwork radioGraphToMsg(const RadioGraph& g, const std_msgs::Header& header) {
  propeml::RadioNetwork m;
  m.header = header;
  m.connectivity_threshold_dbm = g.connectivity_threshold_dbm;
  for (std::size_t i = 0; i < g.vertices.size(); ++i) {
    const RadioVertex& v = g.vertices[i];
    const Connectivity c = i < g.connectivity.size() ? g.connectivity[i] : Connectivity();
    propeml::RadioNode mv;
    mv.id = v.id;
    mv.kind = kindOf(v.kind);
    mv.position = toPointMsg(v.position_m);
    mv.tx_power_dbm = v.tx_power_dbm;
    mv.p_connected = c.p_connected;
    mv.hops = c.hops;
    mv.bottleneck_rss_dbm = c.bottleneck_rss_dbm;
    for (std::size_t k : c.path) {
      if (k < g.vertices.size()) mv.path.push_back(g.vertices[k].id);
    }
    m.vertices.push_back(mv);
  }
  for (const RadioEdge& e : g.edges) {
    if (e.a >= g.vertices.size() || e.b >= g.vertices.size()) continue;
    propeml::RadioLink me;
    me.a = g.vertices[e.a].id;
    me.b = g.vertices[e.b].id;
    me.rss_dbm = e.rss_dbm;
    me.rss_std_db = e.std_db;
    me.p_link = e.p_link;
    me.measured = e.measured;
    me.n_measurements = std::uint32_t(e.n_measurements);
    m.edges.push_back(me);
  }
  return m;
}

nav_msgs::Path pathToMsg(const std::vector<Eigen::Vector3d>& points, const std_msgs::Header& header) {
  nav_msgs::Path path;
  path.header = header;
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (i + 1 < points.size()) {
      const Eigen::Vector3d d = points[i + 1] - points[i];
      if (d.head<2>().norm() > 1e-9) q = Eigen::AngleAxisd(std::atan2(d.y(), d.x()), Eigen::Vector3d::UnitZ());
    }
    geometry_msgs::PoseStamped p;
    p.header = header;
    p.pose.position = toPointMsg(points[i]);
    p.pose.orientation.w = q.w();
    p.pose.orientation.x = q.x();
    p.pose.orientation.y = q.y();
    p.pose.orientation.z = q.z();
    path.poses.push_back(p);
  }
  return path;
}

propeml::RelaySuggestion relayAdviceToMsg(const RelayAdvice& a, const std::string& robot_id,
                                      const std_msgs::Header& header) {
  propeml::RelaySuggestion m;
  m.header = header;
  m.robot_id = robot_id;
  m.action = actionOf(a.action);
  m.action_name = toString(a.action);
  m.drop_position = toPointMsg(a.drop_position);
  m.drop_p_connected = a.drop_p_connected;
  m.robot_p_connected = a.robot_p_connected;
  m.cells_gained = std::uint32_t(a.cells_gained);
  m.cells_target = std::uint32_t(a.cells_target);
  m.path = pathToMsg(a.path, header);
  m.reason = a.reason;
  return m;
}

RelayContext relayContext(const ConnectivityState& s, const RobotParams& robot, const RouteLinks& route,
                          const NodeParams& params) {
  RelayContext c;
  for (const RadioVertex& v : s.graph.vertices) {
    if (v.kind != RadioVertexKind::kRobot) c.statics.push_back(v.position_m);
  }
  c.route = &route;
  c.radio_graph = &s.graph;
  c.measured.relay_tx_power_dbm = robot.tx_power_dbm;
  c.measured.measurement_std_db = params.radio_graph.measurement_std_db;
  c.measured.noise_floor_dbm = params.sampling_node.noise_floor_dbm;
  c.measured.min_link_distance_m = params.features.min_link_distance_m;
  return c;
}

void suggestRelayAnswer(const ConnectivityState& s, const RobotParams& robot, const Eigen::Vector3d& position,
                        const std::vector<Eigen::Vector3d>& goals, const propeml::SuggestRelay::Request& req,
                        const RouteLinks& route, const LinkProbabilityFn& p_link, const NodeParams& params,
                        const std_msgs::Header& header, propeml::SuggestRelay::Response& res) {
  res.success = false;
  res.retreat = false;
  res.retreat_point = geometry_msgs::Point();
  res.retreat_p_connected = 0.0;
  res.retreat_reason.clear();
  RelayContext context = relayContext(s, robot, route, params);
  if (req.relays_left > 0) {
    context.relays_left = req.relays_left;  // the retreat needs only the relays; the pacing the rest too
    if (req.mission_time_left_s > 0 && std::isfinite(req.mission_time_left_s) && std::isfinite(req.since_last_drop_s) &&
        req.since_last_drop_s >= 0) {
      context.time_left_s = req.mission_time_left_s;
      context.since_last_drop_s = req.since_last_drop_s;
    }
  }
  auto a = adviseRelay(s.cells, s.p_connected, position, goals, p_link, params.relay_advice, context);
  if (!a) {
    res.message = a.error();
    return;
  }
  res.success = true;
  res.message = a->reason;
  res.advice = relayAdviceToMsg(a.value(), robot.id, header);
  const RetreatAdvice& r = a->retreat;
  res.retreat = r.advised;
  res.retreat_reason = r.reason;
  if (r.found) {
    res.retreat_point = toPointMsg(r.point);
    res.retreat_p_connected = r.p_connected;
  }
  if (r.advised) res.message += "; retreat: " + r.reason;
}

sensor_msgs::PointCloud2 withConnectivityFields(const sensor_msgs::PointCloud2& cloud, const SignalMap& m) {
  if (cloud.width != m.cells.size() || cloud.height != 1) return cloud;
  sensor_msgs::PointCloud2 out = cloud;
  const std::uint32_t old_step = cloud.point_step;
  const char* names[3] = {"p_connected", "hops", "first_radio"};
  const std::uint8_t types[3] = {sensor_msgs::PointField::FLOAT32, sensor_msgs::PointField::INT32,
                                 sensor_msgs::PointField::INT32};
  for (int k = 0; k < 3; ++k) {
    sensor_msgs::PointField f;
    f.name = names[k];
    f.offset = old_step + 4 * std::uint32_t(k);
    f.datatype = types[k];
    f.count = 1;
    out.fields.push_back(f);
  }
  out.point_step = old_step + 12;
  out.row_step = out.point_step * out.width;
  out.data.assign(std::size_t(out.row_step), 0);
  for (std::size_t i = 0; i < m.cells.size(); ++i) {
    const SignalCell& c = m.cells[i];
    std::uint8_t* p = out.data.data() + out.point_step * i;
    std::memcpy(p, cloud.data.data() + old_step * i, old_step);
    const float pc = m.has_connectivity && std::isfinite(c.p_connected) ? float(c.p_connected) : 0.0f;
    const std::int32_t hops = m.has_connectivity ? std::int32_t(c.hops) : -1;
    const std::int32_t first = m.has_connectivity ? std::int32_t(c.first_radio) : -1;
    std::memcpy(p + old_step, &pc, 4);
    std::memcpy(p + old_step + 4, &hops, 4);
    std::memcpy(p + old_step + 8, &first, 4);
  }
  return out;
}

ConnectivityServices::ConnectivityServices(NodeContext& ctx, ros::NodeHandle& pnh)
    : ctx_(ctx), pnh_(pnh), worker_([this] { publishAdvice(); }) {
  services_.push_back(pnh.advertiseService("connectivity", &ConnectivityServices::connectivity, this));
  services_.push_back(pnh.advertiseService("nearest_connected", &ConnectivityServices::nearestConnected, this));
  services_.push_back(pnh.advertiseService("suggest_relay", &ConnectivityServices::suggestRelay, this));
  advice_pub_ = pnh.advertise<propeml::RelaySuggestion>("relay_advice", 10);
}

void ConnectivityServices::start() {
  worker_.start();
  timer_ = pnh_.createTimer(ros::Duration(ctx_.params.relay_advice.publish_period_s),
                            [this](const ros::TimerEvent&) { worker_.trigger(); });
}

void ConnectivityServices::stop() {
  timer_.stop();
  worker_.stop();
}

Expected<ConnectivityServices::RobotPosition> ConnectivityServices::robotPosition(const std::string& id) const {
  using Result = Expected<RobotPosition>;
  const RobotParams* r = nullptr;
  for (const RobotParams& x : ctx_.params.robots) {
    if (x.id == id || x.radio_id == id) r = &x;
  }
  if (!r) {
    std::string known;
    for (const RobotParams& x : ctx_.params.robots) known += (known.empty() ? "" : ", ") + x.id;
    return Result::failure("unknown robot '" + id + "' (robots: " + (known.empty() ? std::string("none") : known) +
                           ")");
  }
  Eigen::Vector3d p;
  try {
    const auto ts = ctx_.tf_buffer.lookupTransform(ctx_.params.map_frame, r->frame, ros::Time(0));
    p = tf2::transformToEigen(ts) * r->antenna_offset_m;
  } catch (const tf2::TransformException& e) {
    return Result::failure("robot '" + r->id + "' has no position yet (tf2 " + ctx_.params.map_frame + " -> " +
                           r->frame + "): " + e.what());
  }
  if (!p.allFinite()) return Result::failure("robot '" + r->id + "' has a non-finite position");
  return RobotPosition{r, p};
}

Expected<std::shared_ptr<const ConnectivityState>> ConnectivityServices::state() const {
  auto s = ctx_.connectivity();
  if (!s) {
    return Expected<std::shared_ptr<const ConnectivityState>>::failure(
        "no connectivity map yet (it needs a base station, a map and a signal-map refresh every " +
        fmt(ctx_.params.signal_map.refresh_period_s, 1) + " s)");
  }
  return s;
}

LinkProbabilityFn ConnectivityServices::linkProbability(double tx_power_dbm) const {
  const auto models = ctx_.learner->models();
  // the aliasing pointer keeps the model set alive while the function is used
  std::shared_ptr<const PathLossModel> model(models, models->find(ctx_.params.learning.default_model));
  return modelLinkProbability(ctx_.map, ctx_.extractor, std::move(model), tx_power_dbm,
                              ctx_.params.signal_map.connectivity_threshold_dbm);
}

bool ConnectivityServices::connectivity(propeml::GetConnectivity::Request& req,
                                        propeml::GetConnectivity::Response& res) {
  return guarded("connectivity", res, [&] {
    res.success = false;
    res.hops = -1;
    res.bottleneck_rss_dbm = -std::numeric_limits<double>::infinity();
    const auto p = queryPointInMapFrame(ctx_, "position", req.position);
    const auto s = p ? state() : Expected<std::shared_ptr<const ConnectivityState>>::failure(p.error());
    if (!s) {
      res.message = s.error();
      return true;
    }
    const auto models = ctx_.learner->models();
    const PathLossModel* model = models->find(ctx_.params.learning.default_model);
    auto c = connectPosition(ctx_.map, ctx_.extractor, *model, s.value()->graph, p.value());
    if (!c) {
      res.message = c.error();
      return true;
    }
    res.success = true;
    res.p_connected = c->p_connected;
    res.hops = c->hops;
    res.bottleneck_rss_dbm = c->bottleneck_rss_dbm;
    for (std::size_t k : c->path) res.path.push_back(s.value()->graph.vertices[k].id);
    if (!c->connected()) {
      res.message = "no path to a base: no base or connected relay has a link to " + formatPointFixed(p.value(), 2);
    }
    return true;
  });
}

bool ConnectivityServices::nearestConnected(propeml::GetNearestConnected::Request& req,
                                            propeml::GetNearestConnected::Response& res) {
  return guarded("nearest_connected", res, [&] {
    res.success = false;
    res.found = false;
    Expected<Eigen::Vector3d> from = Eigen::Vector3d(Eigen::Vector3d::Zero());
    if (req.robot_id.empty()) {
      from = queryPointInMapFrame(ctx_, "position", req.position);
    } else if (const auto robot = robotPosition(req.robot_id)) {
      from = robot->position_m;
    } else {
      from = Expected<Eigen::Vector3d>::failure(robot.error());
    }
    const auto st = from ? state() : Expected<std::shared_ptr<const ConnectivityState>>::failure(from.error());
    if (!st) {
      res.message = st.error();
      return true;
    }
    const ConnectivityState* s = st.value().get();
    const Eigen::Vector3d start = from.value();
    const double p_min = ctx_.params.relay_advice.p_min;
    auto n = propeml::nearestConnected(s->cells, s->p_connected, start, p_min);
    if (!n) {
      res.message = n.error();
      return true;
    }
    res.success = true;
    std_msgs::Header h;
    h.frame_id = ctx_.params.map_frame;
    h.stamp = ros::Time::now();
    res.path.header = h;
    if (!n->found) {
      res.message = "none known: no explored cell reachable from " + formatPointFixed(start, 2) +
                    " has a probability of a connection to a base >= " + fmt(p_min, 2) + " (relay_advice/p_min)";
      return true;
    }
    res.found = true;
    res.cell = toPointMsg(n->path.empty() ? s->cells.cell(n->cell) : n->path.back());
    res.p_connected = n->p_connected;
    res.path_length_m = n->path_length_m;
    res.path = pathToMsg(n->path, h);
    return true;
  });
}

bool ConnectivityServices::suggestRelay(propeml::SuggestRelay::Request& req, propeml::SuggestRelay::Response& res) {
  return guarded("suggest_relay", res, [&] {
    res.success = false;
    const auto robot = robotPosition(req.robot_id);
    std::string why = robot.error();
    std::vector<Eigen::Vector3d> goals;
    for (std::size_t i = 0; i < req.goals.size() && why.empty(); ++i) {
      const auto g = queryPointInMapFrame(ctx_, "goals[" + std::to_string(i) + "]", req.goals[i]);
      if (g) goals.push_back(g.value());
      why = g.error();
    }
    const auto st = why.empty() ? state() : Expected<std::shared_ptr<const ConnectivityState>>::failure(why);
    if (!st) {
      res.message = st.error();
      return true;
    }
    const RobotParams* r = robot->robot;
    std_msgs::Header h;
    h.frame_id = ctx_.params.map_frame;
    h.stamp = ros::Time::now();
    ctx_.noteRouteSilence(h.stamp.toSec());  // the route's silence up to now
    suggestRelayAnswer(*st.value(), *r, robot->position_m, goals, req, ctx_.routeLinks(r->radio_id),
                       linkProbability(r->tx_power_dbm), ctx_.params, h, res);
    return true;
  });
}

void ConnectivityServices::publishAdvice() {
  const auto s = ctx_.connectivity();
  if (!s || advice_pub_.getNumSubscribers() == 0) return;
  std_msgs::Header h;
  h.frame_id = ctx_.params.map_frame;
  h.stamp = ros::Time::now();
  ctx_.noteRouteSilence(h.stamp.toSec());  // the routes' silence up to now, as ~suggest_relay
  for (const RobotParams& r : ctx_.params.robots) {
    if (worker_.cancelToken().cancelled()) return;
    const auto p = robotPosition(r.id);
    if (!p) continue;  // no pose yet
    // the same advice as ~suggest_relay without a budget or goals: the robot's measured route too
    const RouteLinks route = ctx_.routeLinks(r.radio_id);
    RelayContext context = relayContext(*s, r, route, ctx_.params);
    context.cancel = &worker_.cancelToken();  // a node stop ends the advice in progress
    auto a = adviseRelay(s->cells, s->p_connected, p->position_m, {}, linkProbability(r.tx_power_dbm),
                         ctx_.params.relay_advice, context);
    if (!a) {
      ROS_DEBUG_THROTTLE(30.0, "propeml: no relay advice for %s: %s", r.id.c_str(), a.error().c_str());
      continue;
    }
    advice_pub_.publish(relayAdviceToMsg(a.value(), r.id, h));
  }
}

}  // namespace propeml
