#pragma once
/// @file connectivity_services.h
/// The connectivity services and the relay advice of propeml_node (README
/// "Services", docs/connectivity.md): ~connectivity, ~nearest_connected,
/// ~suggest_relay and the ~relay_advice topic. They answer from the last
/// signal-map refresh (NodeContext::connectivity(): the radio graph, the
/// cells' p_connected and the moves between the cells); robot positions are
/// the latest of the tf2 buffer (map_frame -> the robot's frame, its antenna
/// offset applied), as for every robot of the node. Plus the pure message
/// conversions of these (unit-tested in test/ros/unit/test_markers.cpp).

#include <geometry_msgs/PointStamped.h>
#include <nav_msgs/Path.h>
#include <ros/node_handle.h>
#include <ros/publisher.h>
#include <ros/service_server.h>
#include <ros/timer.h>
#include <sensor_msgs/PointCloud2.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "propeml/GetConnectivity.h"
#include "propeml/GetNearestConnected.h"
#include "propeml/RadioNetwork.h"
#include "propeml/RelaySuggestion.h"
#include "propeml/SuggestRelay.h"
#include "propeml/decisions/radio_graph.h"
#include "propeml/decisions/relay_planning.h"
#include "propeml/ros/node_context.h"
#include "propeml/ros/periodic_worker.h"
#include "propeml/decisions/signal_map.h"

namespace propeml {

/// The graph as a message: vertices with their paths (radio ids), edges by radio id.
propeml::RadioNetwork radioGraphToMsg(const RadioGraph& g, const std_msgs::Header& header);

/// A path of positions (map frame) as a nav_msgs/Path: each pose faces the
/// next point (the last keeps the one before it; a single point: identity).
nav_msgs::Path pathToMsg(const std::vector<Eigen::Vector3d>& points, const std_msgs::Header& header);

/// The advice of one robot as a message (its path as a nav_msgs/Path).
propeml::RelaySuggestion relayAdviceToMsg(const RelayAdvice& a, const std::string& robot_id,
                                      const std_msgs::Header& header);

/// The advice's context for one robot from a refresh, as ~suggest_relay and
/// ~relay_advice both use it: the bases and relays of its graph (no drop
/// next to one), that graph, the robot's measured route (`route`: must
/// outlive the context) and how its measurements are judged (the robot's
/// power, radio_graph.measurement_std_db, the noise floor); no budget.
RelayContext relayContext(const ConnectivityState& s, const RobotParams& robot, const RouteLinks& route,
                          const NodeParams& params);

/// What ~suggest_relay answers from a refresh's state (the service without
/// its tf lookups; unit-tested in test/ros/unit/test_markers.cpp): the core
/// advice (adviseRelay) for `robot` at `position` with the goals, the
/// request's budget (all three fields valid, else none), no drop next to a
/// base or relay of the state's graph, and the retreat from `route` (the
/// robot's measured route, NodeContext::routeLinks) through that graph at
/// the robot's power. `res`: success and message (the advice's reason, then
/// the retreat's when advised), advice and the retreat fields.
void suggestRelayAnswer(const ConnectivityState& s, const RobotParams& robot, const Eigen::Vector3d& position,
                        const std::vector<Eigen::Vector3d>& goals, const propeml::SuggestRelay::Request& req,
                        const RouteLinks& route, const LinkProbabilityFn& p_link, const NodeParams& params,
                        const std_msgs::Header& header, propeml::SuggestRelay::Response& res);

/// `cloud` (one point per cell of `m`, in order: signalMapToCloud) with the
/// connectivity fields appended: p_connected (FLOAT32; 0 without
/// connectivity), hops and first_radio (INT32; -1: none; first_radio indexes
/// SignalMap::radios, which are the first vertices of ~radio_graph). Returns
/// `cloud` unchanged if its width is not the number of cells.
sensor_msgs::PointCloud2 withConnectivityFields(const sensor_msgs::PointCloud2& cloud, const SignalMap& m);

class ConnectivityServices {
 public:
  /// Advertises the three services and ~relay_advice on `pnh`.
  ConnectivityServices(NodeContext& ctx, ros::NodeHandle& pnh);

  /// Starts the relay-advice worker and its timer (relay_advice.publish_period_s).
  void start();
  /// Stops the timer and the worker; idempotent.
  void stop();

  bool connectivity(propeml::GetConnectivity::Request& req, propeml::GetConnectivity::Response& res);
  bool nearestConnected(propeml::GetNearestConnected::Request& req, propeml::GetNearestConnected::Response& res);
  bool suggestRelay(propeml::SuggestRelay::Request& req, propeml::SuggestRelay::Response& res);

  struct RobotPosition {
    const RobotParams* robot;    ///< in NodeContext::params.robots
    Eigen::Vector3d position_m;  ///< its antenna, in the map frame
  };
  /// The latest antenna position of a robot (by id or radio id) from tf2, or
  /// why not (unknown robot, no transform yet).
  Expected<RobotPosition> robotPosition(const std::string& id) const;

 private:
  /// The last refresh's state, or why there is none.
  Expected<std::shared_ptr<const ConnectivityState>> state() const;
  /// P(link a -> b up) with the default model at `tx_power_dbm` (adviseRelay's LinkProbabilityFn).
  LinkProbabilityFn linkProbability(double tx_power_dbm) const;
  void publishAdvice();

  NodeContext& ctx_;
  ros::NodeHandle pnh_;
  std::vector<ros::ServiceServer> services_;
  ros::Publisher advice_pub_;
  ros::Timer timer_;
  PeriodicWorker worker_;
};

}  // namespace propeml
