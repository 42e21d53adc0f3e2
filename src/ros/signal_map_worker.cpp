#include "propeml/ros/signal_map_worker.h"

#include <ros/console.h>
#include <sensor_msgs/PointCloud2.h>
#include <visualization_msgs/MarkerArray.h>

#include <tf2_eigen/tf2_eigen.h>

#include <cmath>
#include <limits>
#include <map>
#include <optional>

#include "propeml/RadioNetwork.h"
#include "propeml/decisions/connectivity_map.h"
#include "propeml/ros/connectivity_services.h"
#include "propeml/ros/conversions.h"
#include "propeml/ros/markers.h"

namespace propeml {

SignalMapWorker::SignalMapWorker(NodeContext& ctx, ros::NodeHandle& pnh)
    : ctx_(ctx), worker_([this] { refresh(); }) {
  cloud_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("signal_map", 1, true);
  markers_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("signal_map_markers", 1, true);
  map_markers_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("map_markers", 1, true);
  connectivity_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("connectivity_markers", 1, true);
  graph_pub_ = pnh.advertise<propeml::RadioNetwork>("radio_graph", 1, true);
  graph_markers_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("radio_graph_markers", 1, true);
}

std::vector<RadioVertex> SignalMapWorker::graphVertices(NodeContext& ctx, const std::vector<StaticRadio>& radios) {
  std::vector<RadioVertex> out;
  {
    std::lock_guard<std::mutex> lock(ctx.sampler_mutex);
    for (const StaticRadio& r : radios) {
      const Radio* known = ctx.sampler.radio(r.id);
      const RadioVertexKind kind =
          known && known->kind == RadioKind::kBase ? RadioVertexKind::kBase : RadioVertexKind::kRelay;
      // on the air since it was put down (its first position: configured radios at 0)
      const double since = ctx.sampler.tracks().firstTime(r.id);
      out.push_back({r.id, kind, r.position, r.tx_power_dbm,
                     std::isfinite(since) ? since : -std::numeric_limits<double>::infinity()});
    }
  }
  for (const RobotParams& r : ctx.params.robots) {
    try {
      const auto ts = ctx.tf_buffer.lookupTransform(ctx.params.map_frame, r.frame, ros::Time(0));
      const Eigen::Vector3d p = tf2::transformToEigen(ts) * r.antenna_offset_m;
      if (p.allFinite()) out.push_back({r.radio_id, RadioVertexKind::kRobot, p, r.tx_power_dbm});
    } catch (const tf2::TransformException&) {
      // no pose yet: not in the graph
    }
  }
  return out;
}

std::vector<StaticRadio> SignalMapWorker::staticRadios(NodeContext& ctx) {
  std::vector<StaticRadio> out;
  std::lock_guard<std::mutex> lock(ctx.sampler_mutex);
  for (const Radio& r : ctx.sampler.radios()) {
    if (!r.isStatic()) continue;
    // the latest announced position, even one stamped a little ahead of now
    const RadioPosition p = ctx.sampler.tracks().at(r.id, std::numeric_limits<double>::max());
    if (p.known()) out.push_back({r.id, p.position, r.tx_power_dbm});
  }
  return out;
}

Expected<void> SignalMapWorker::lastRefresh() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_refresh_;
}

double SignalMapWorker::lastRefreshS() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_refresh_s_;
}

void SignalMapWorker::forgetTimes() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    last_refresh_s_ = 0.0;
  }
  ctx_.clearRecentReports();
}

void SignalMapWorker::refresh() {
  const std::vector<StaticRadio> radios = staticRadios(ctx_);
  if (radios.empty() || ctx_.map.numKnownVoxels() == 0) return;
  const auto models = ctx_.learner->models();
  const PathLossModel* model = models->find(ctx_.params.learning.default_model);
  const double now = ros::Time::now().toSec();
  ctx_.noteRouteSilence(now);  // the robots' routes: who did not hear whom (the retreat's evidence)
  // the radio graph first (it needs a base): the cells connect through it
  bool any_base = false;
  std::vector<RadioVertex> vertices = graphVertices(ctx_, radios);
  for (const RadioVertex& v : vertices) any_base |= v.kind == RadioVertexKind::kBase;
  std::optional<RadioGraph> graph;
  if (any_base) {
    std::map<std::string, std::size_t> index;
    for (std::size_t i = 0; i < vertices.size(); ++i) index[vertices[i].id] = i;
    std::vector<LinkMeasurement> measured;
    for (const RecentReport& r : ctx_.recentReports(now - ctx_.params.radio_graph.measurement_window_s)) {
      const auto a = index.find(r.tx_id), b = index.find(r.rx_id);
      if (a == index.end() || b == index.end()) continue;
      measured.push_back({a->second, b->second, r.t_s, r.rss_dbm, vertices[a->second].tx_power_dbm});
    }
    // silence between radios on the air is a report at the noise floor (the relay simulation does the same)
    measured = withSilence(vertices, std::move(measured), now, ctx_.params.radio_graph.measurement_window_s,
                           ctx_.params.sampling_node.noise_floor_dbm);
    auto g = predictRadioGraph(ctx_.map, ctx_.extractor, *model, vertices, measured, now, ctx_.params.radio_graph);
    if (g) {
      graph = std::move(g.value());
    } else {
      ROS_WARN_THROTTLE(30.0, "propeml: radio graph not computed: %s", g.error().c_str());
    }
  }
  // with a graph: the node's connectivity map (computeConnectivityMap, as the
  // relay simulation computes it); without: the signal map alone
  std::shared_ptr<const SignalMap> shared;
  std::shared_ptr<ConnectivityState> state;
  Expected<void> result = Expected<void>::success();
  if (graph) {
    auto c = computeConnectivityMap(ctx_.map, ctx_.extractor, *model, radios, ctx_.params.signal_map, *graph,
                                    ctx_.params.planning, ctx_.params.relay_advice.p_min, &cache_,
                                    &worker_.cancelToken());
    if (c) {
      shared = c->signal_map;
      state = std::make_shared<ConnectivityState>();
      state->signal_map = shared;
      state->graph = std::move(*graph);
      state->cells = std::move(c->cells);
      state->p_connected = std::move(c->p_connected);
      state->stamp_s = now;
    } else {
      result = Expected<void>::failure(c.error());
    }
  } else {
    auto m = computeSignalMap(ctx_.map, ctx_.extractor, *model, radios, ctx_.params.signal_map, nullptr, &cache_,
                              &worker_.cancelToken());
    if (m) {
      m.value().p_min = ctx_.params.relay_advice.p_min;
      shared = std::make_shared<const SignalMap>(std::move(m.value()));
    } else {
      result = Expected<void>::failure(m.error());
    }
  }
  if (!shared && result.error() == kCancelledError) return;  // a stop: the previous map and its state stay
  {
    std::lock_guard<std::mutex> lock(mutex_);
    last_refresh_ = result;
    if (shared) last_refresh_s_ = ros::Time::now().toSec();
  }
  if (!shared) {
    ROS_WARN_THROTTLE(30.0, "propeml: signal map not computed: %s", result.error().c_str());
    return;
  }
  ctx_.setSignalMap(shared);
  ctx_.setConnectivity(state);
  ++ctx_.counters.signal_refreshes;
  publish(*shared, state.get());
  ROS_DEBUG("propeml: signal map of %zu cells x %zu radios in %.3f s", shared->cells.size(), radios.size(),
            shared->compute_s);
}

void SignalMapWorker::publish(const SignalMap& m, const ConnectivityState* c) {
  std_msgs::Header header;
  header.stamp = ros::Time::now();
  header.frame_id = ctx_.params.map_frame;
  sensor_msgs::PointCloud2 cloud =
      withConnectivityFields(signalMapToCloud(m, ctx_.params.top_view, ctx_.params.map_frame), m);
  cloud.header.stamp = header.stamp;
  cloud_pub_.publish(cloud);
  connectivity_pub_.publish(connectivityMarkers(m, ctx_.params.relay_advice.p_min, header));
  if (c) {
    graph_pub_.publish(radioGraphToMsg(c->graph, header));
    graph_markers_pub_.publish(radioGraphMarkers(c->graph, header));
  }
  const Eigen::AlignedBox3d box = ctx_.map.knownBounds();
  markers_pub_.publish(
      signalMapMarkers(m, box, ctx_.params.top_view, ctx_.params.learning.default_model, header));
  visualization_msgs::MarkerArray map_arr;
  map_arr.markers.push_back(occupiedVoxelsMarker(ctx_.map, box, header));
  map_markers_pub_.publish(map_arr);
}

}  // namespace propeml
