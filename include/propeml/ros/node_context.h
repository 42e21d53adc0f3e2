#pragma once
/// @file node_context.h
/// The state the parts of propeml_node share (see node.h): the
/// parameters, the map, the learner, the radio tracks, tf, the last signal
/// map and the counters of ~status. Each part holds a reference to it; the
/// node owns it and outlives every part.

#include <tf2_ros/buffer.h>

#include <atomic>
#include <deque>
#include <cstdint>
#include <map>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "propeml/features/link_features.h"
#include "propeml/learning/link_sampler.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/map/scan_store.h"
#include "propeml/learning/online_learner.h"
#include "propeml/decisions/radio_graph.h"
#include "propeml/decisions/relay_planning.h"
#include "propeml/ros/node_params.h"
#include "propeml/decisions/signal_map.h"

namespace propeml {

/// The counters of NodeStatus (every one since the start).
struct NodeCounters {
  std::atomic<std::uint64_t> scans_received{0}, scans_integrated{0}, scans_no_tf{0}, scans_queue_full{0},
      scans_bad{0}, points_integrated{0}, rss_received{0}, rss_unknown_radio{0}, rss_unknown_position{0},
      rss_degenerate{0}, signal_refreshes{0}, relays_refused{0};
  // bad messages (NodeStatus documents each)
  std::atomic<std::uint64_t> scans_bad_stamp{0}, poses_refused{0}, poses_out_of_order{0}, transforms_refused{0},
      rss_bad_stamp{0}, relays_moved{0};
  // keyed inputs (keyed_inputs.h)
  std::atomic<std::uint64_t> keyed_received{0}, keyed_integrated{0}, keyed_refused{0}, keyed_queue_full{0},
      pose_updates_received{0}, pose_updates_applied{0}, pose_updates_refused{0}, keyframes_moved{0},
      keyframes_frozen{0};
  // the samples after corrections (NodeContext::refreshSamples)
  std::atomic<std::uint64_t> sample_refreshes{0}, samples_replaced{0}, samples_refeaturised{0};
  std::atomic<double> lag_s{0.0}, lag_max_s{0.0};
};

/// A measured RSS report that became a sample (both positions known), kept
/// for the radio graph's measured edges.
struct RecentReport {
  double t_s = 0.0;
  std::string tx_id, rx_id;
  double rss_dbm = 0.0;
};

/// What the connectivity services answer from: the last refresh's signal
/// map with its connectivity, the radio graph and the moves between the
/// cells (docs/connectivity.md).
struct ConnectivityState {
  std::shared_ptr<const SignalMap> signal_map;
  RadioGraph graph;
  CellGraph cells;                  ///< over signal_map->cells, in their order
  std::vector<double> p_connected;  ///< per cell
  double stamp_s = 0.0;             ///< ROS time of the refresh
};

/// Raises `a` to `v` if v is larger (lock-free).
inline void atomicMax(std::atomic<double>& a, double v) {
  double cur = a.load();
  while (v > cur && !a.compare_exchange_weak(cur, v)) {
  }
}

struct NodeContext {
  /// Throws std::runtime_error if the starting models cannot be loaded.
  explicit NodeContext(const NodeParams& p);

  const NodeParams params;
  OccupancyMap map;  ///< thread-safe (see occupancy_map.h)
  /// The scans pose-graph corrections move (thread-safe); only when a robot
  /// has keyed inputs (NodeParams::keyedInputs), else null. Every scan then
  /// goes through it.
  std::unique_ptr<ScanStore> scans;
  const LinkFeatureExtractor extractor;
  std::unique_ptr<OnlineLearner> learner;  ///< thread-safe
  tf2_ros::Buffer tf_buffer;               ///< thread-safe

  std::mutex sampler_mutex;  ///< guards sampler and last_pose_t
  LinkSampler sampler;
  /// robot radio id -> stamp of its latest pose sample (tf or topic)
  std::map<std::string, double> last_pose_t;

  NodeCounters counters;

  /// Computes the features of `s` on the map and hands it to the learner; a
  /// sample whose features cannot be computed is counted (rss_degenerate).
  /// A sample that makes an online update due calls on_update_due.
  void addSample(Sample& s);
  /// After a pose-graph correction (KeyedInputs, on the integration
  /// thread): the keyframes of `robot` in `keys` take the poses the scan
  /// store holds now (into the sampler's keyframe tracks), and the rebuilt
  /// blocks are noted for the next refreshSamples().
  void noteCorrection(const std::string& robot, const std::vector<std::uint64_t>& keys,
                      const OccupancyMap::BlockIds& rebuilt);
  /// The stored samples follow the corrections noted since the last call
  /// (the learning worker calls it before each update): every sample is
  /// placed again at its time (LinkSampler::replace: its keyframe robots'
  /// radios at their keyframes as they are now), and its features computed
  /// again on the current map if a radio moved or its link may read a
  /// rebuilt block (MapChanges::linkTouches); OnlineLearner::refreshSamples.
  /// Nothing if no correction came since. Counted: sample_refreshes,
  /// samples_replaced (a radio moved), samples_refeaturised.
  void refreshSamples();
  /// A correction came since the last refreshSamples().
  bool refreshPending() const;

  /// Called (on the thread adding the sample) when a sample makes an online
  /// update due (OnlineLearner::addSample); set once before the node spins.
  std::function<void()> on_update_due;
  /// Called (on the callback thread) when a relay or base announcement adds
  /// a static radio or moves one: the node refreshes its signal and
  /// connectivity maps then, not only every signal_map/refresh_period_s, so
  /// the advice after a drop knows the relay; set once before the node spins.
  std::function<void()> on_static_radio;

  std::shared_ptr<const SignalMap> signalMap() const;
  void setSignalMap(std::shared_ptr<const SignalMap> m);

  /// The last refresh's connectivity (nullptr: none yet).
  std::shared_ptr<const ConnectivityState> connectivity() const;
  void setConnectivity(std::shared_ptr<const ConnectivityState> c);

  /// The measured reports newer than `since_s` (oldest first).
  std::vector<RecentReport> recentReports(double since_s) const;
  /// Forgets the reports and the robots' routes (ROS time went back).
  void clearRecentReports();

  /// The retreat's evidence (~suggest_relay, RelayContext::route): what a
  /// robot (by radio id) heard from the static radios at the places of its
  /// recent route, a copy (empty: nothing yet). Fed by addSample (each
  /// measured report between the robot and a static radio, either
  /// direction, at the robot's position of the report) and
  /// noteRouteSilence; bounded by relay_advice.route_max_places per robot.
  RouteLinks routeLinks(const std::string& robot_radio_id) const;
  /// Silence into the robots' routes, by withSilence's rule: a robot on the
  /// air (a report newer than now_s - radio_graph.measurement_window_s)
  /// that has no report with a static radio within kMovingPairWindow_s of
  /// its newest report did not hear it at its position then (its track),
  /// if that radio was in place then. Each newest report once. The
  /// signal-map refresh calls it.
  void noteRouteSilence(double now_s);

 private:
  mutable std::mutex changes_mutex_;  // guards changes_ and corrected_
  MapChanges changes_;        // rebuilt blocks since the last refreshSamples
  bool corrected_ = false;    // a correction moved keyframes since the last refreshSamples
  mutable std::mutex signal_mutex_;  // guards signal_map_ and connectivity_
  std::shared_ptr<const SignalMap> signal_map_;
  std::shared_ptr<const ConnectivityState> connectivity_;
  mutable std::mutex reports_mutex_;  // guards reports_
  std::deque<RecentReport> reports_;
  mutable std::mutex routes_mutex_;  // guards routes_ and silence_t_; taken after sampler_mutex, never around it
  std::map<std::string, RouteLinks> routes_;  // by robot radio id
  std::map<std::string, double> silence_t_;  // the newest report each robot's silence was noted for
  /// An empty route memory with the relay_advice bounds.
  RouteLinks emptyRoute() const;
  /// The route memory of a robot radio, made empty on first use; routes_mutex_ held.
  RouteLinks& routeLocked(const std::string& robot_radio_id);
};

}  // namespace propeml
