#pragma once
/// @file node.h
/// The propeml ROS node (see README.md "propeml_node" for topics, services
/// and parameters): wires its parts together. Threads:
/// - ROS callbacks (an AsyncSpinner): clouds are only queued; poses, RSS
///   reports (featurised on the spot, tens of microseconds), relays,
///   services, timers (RobotInputs, QueryServices, ConnectivityServices). None waits on
///   integration, training or the signal map.
/// - integration (CloudIntegrator): places queued clouds in the map frame at
///   their stamp (tf2, waiting at most transform_timeout_s), inserts them;
/// - learning (LearningWorker): every learning.update_period_s one update;
/// - signal map (SignalMapWorker): every signal_map.refresh_period_s a new
///   map with the radio graph and the cells' connectivity, published;
/// - relay advice (ConnectivityServices): every relay_advice.publish_period_s
///   each robot's advice on ~relay_advice.
/// Shared state: NodeContext. main() calls shutdown() after the spinner has
/// stopped: it joins the workers and writes what on_shutdown asks for.
/// Health goes to /diagnostics (diagnostic_updater, from the status timer).
/// When ROS time jumps back (a looped bag, a restarted simulator) the node
/// clears its time-stamped state (tf buffer but the static transforms,
/// queued clouds, radio tracks) once, logs it and goes on.

#include <diagnostic_updater/diagnostic_updater.h>
#include <ros/ros.h>
#include <tf2_msgs/TFMessage.h>

#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "propeml/ros/cloud_integrator.h"
#include "propeml/ros/connectivity_services.h"
#include "propeml/ros/diagnostics.h"
#include "propeml/ros/keyed_inputs.h"
#include "propeml/ros/learning_worker.h"
#include "propeml/ros/node_context.h"
#include "propeml/ros/node_params.h"
#include "propeml/ros/query_services.h"
#include "propeml/ros/robot_inputs.h"
#include "propeml/ros/signal_map_worker.h"
#include "propeml/ros/time_jump.h"

namespace propeml {

class PropemlNode {
 public:
  /// Subscribes, advertises and starts the workers. Throws
  /// std::runtime_error if the starting models cannot be loaded. `params`
  /// must be validated (loadNodeParams does it).
  PropemlNode(ros::NodeHandle nh, ros::NodeHandle pnh, const NodeParams& params);
  /// Stops the threads if shutdown() was not called (writes nothing).
  ~PropemlNode();
  PropemlNode(const PropemlNode&) = delete;
  PropemlNode& operator=(const PropemlNode&) = delete;

  /// Stops the timers, subscriptions and workers, then logs the summary
  /// (online MAE per minute and over the run, scans) and writes the
  /// on_shutdown outputs (models, top view, CSV). Call once, after the
  /// spinner has stopped; works after ros::shutdown().
  void shutdown();

 private:
  void stopEverything();
  void onStatusTimer(const ros::TimerEvent&);
  /// Checks ROS time for a jump back (a wall timer: it runs whatever ROS time does).
  void checkTimeJump();
  void onTfStatic(const tf2_msgs::TFMessage::ConstPtr& msg);
  void diagIntegration(diagnostic_updater::DiagnosticStatusWrapper& stat);
  void diagLearning(diagnostic_updater::DiagnosticStatusWrapper& stat);
  void diagSignalMap(diagnostic_updater::DiagnosticStatusWrapper& stat);

  ros::NodeHandle nh_, pnh_;
  NodeContext ctx_;
  CloudIntegrator integrator_;
  LearningWorker learning_;
  SignalMapWorker signal_map_;
  QueryServices services_;
  ConnectivityServices connectivity_;
  RobotInputs inputs_;
  KeyedInputs keyed_inputs_;
  std::vector<ros::Timer> timers_;
  ros::WallTimer time_jump_timer_;
  ros::Subscriber tf_static_sub_;
  ros::Publisher status_pub_;
  diagnostic_updater::Updater updater_;
  TimeJumpDetector time_jump_;
  std::atomic<std::uint32_t> time_jumps_{0};
  std::mutex static_mutex_;  // guards static_tfs_
  std::map<std::string, geometry_msgs::TransformStamped> static_tfs_;  ///< /tf_static by child frame, kept over jumps
  std::mutex diag_mutex_;  // guards the members below
  IntegrationSnapshot diag_before_;
  double start_s_ = 0.0;  ///< ROS time of the start (or of the last time jump)
  bool stopped_ = false;
};

}  // namespace propeml
