#pragma once
/// @file signal_map_worker.h
/// The signal-map worker of propeml_node: every signal_map.refresh_period_s
/// a new map of the static radios with the default model, on a thread of
/// its own, published on ~signal_map, ~signal_map_markers and ~map_markers.
/// With a base among the static radios each refresh first predicts the
/// radio graph (static radios, then the robots at their latest tf
/// positions; predictRadioGraph with the recent RSS reports), gives every
/// cell its connection to a base (computeSignalMap with the graph) and
/// publishes ~radio_graph, ~radio_graph_markers and ~connectivity_markers;
/// NodeContext::connectivity() then serves the connectivity services.

#include <ros/node_handle.h>
#include <ros/publisher.h>

#include <string>
#include <vector>

#include "propeml/ros/node_context.h"
#include "propeml/ros/periodic_worker.h"

namespace propeml {

class SignalMapWorker {
 public:
  /// Advertises the three topics (latched) on `pnh`.
  SignalMapWorker(NodeContext& ctx, ros::NodeHandle& pnh);

  void start() { worker_.start(); }
  void trigger() { worker_.trigger(); }
  void stop() { worker_.stop(); }

  /// The static radios whose position is known (their latest one).
  static std::vector<StaticRadio> staticRadios(NodeContext& ctx);
  /// The radio graph's vertices: `radios` (kinds from the sampler), in
  /// their order, then every robot with a tf position (its radio id).
  static std::vector<RadioVertex> graphVertices(NodeContext& ctx, const std::vector<StaticRadio>& radios);

  /// The last refresh: success (also when skipped or none yet) or its error.
  Expected<void> lastRefresh() const;
  /// ROS time of the last successful refresh (0: none, or forgotten).
  double lastRefreshS() const;
  /// Forgets the time of the last refresh and the recent RSS reports (ROS time went back).
  void forgetTimes();

 private:
  void refresh();
  void publish(const SignalMap& m, const ConnectivityState* c);

  NodeContext& ctx_;
  ros::Publisher cloud_pub_, markers_pub_, map_markers_pub_, connectivity_pub_, graph_pub_, graph_markers_pub_;
  mutable std::mutex mutex_;
  Expected<void> last_refresh_ = Expected<void>::success();
  double last_refresh_s_ = 0.0;
  /// The previous refresh's fingerprints and link features: refresh() (on
  /// the worker's thread only) recomputes only the links near map changes.
  SignalMapCache cache_;
  PeriodicWorker worker_;
};

}  // namespace propeml
