#pragma once
/// @file keyed_inputs.h
/// What a robot's pose-graph SLAM sends propeml_node: keyed scans
/// (propeml/KeyedScan: a keyframe's cloud in its own frame with its pose in
/// the map frame) and pose-graph updates (propeml/PoseGraphUpdate: corrected
/// keyframe poses). Both are queued for the integration thread
/// (CloudIntegrator::enqueueKeyed) in arrival order and run there through
/// the scan store (NodeContext::scans): a keyed scan needs no tf lookup, so
/// a burst of minutes-old scans is integrated, not dropped; a correction
/// moves the keyframes' scans and rebuilds the map blocks they touch
/// (docs/propem.md "Keyed scans and pose-graph corrections"), while live
/// clouds wait in their own queue. Corrections queued back to back (a
/// team's back end sends every robot's at once) run as one job: one rebuild.

#include <ros/node_handle.h>
#include <ros/subscriber.h>

#include <string>
#include <vector>

#include "propeml/KeyedScan.h"
#include "propeml/PoseGraphUpdate.h"
#include "propeml/ros/cloud_integrator.h"
#include "propeml/ros/node_context.h"

namespace propeml {

class KeyedInputs {
 public:
  /// Subscribes (on `nh`) to every robot's keyed_scan_topic and
  /// pose_graph_topic (none: nothing). Needs ctx.scans when a robot has one.
  KeyedInputs(NodeContext& ctx, ros::NodeHandle& nh, CloudIntegrator& integrator);

  /// Unsubscribes.
  void shutdown();

  /// Queues a keyed scan of robot `robot` (an index of params.robots).
  void onKeyedScan(std::size_t robot, const propeml::KeyedScan::ConstPtr& msg);
  /// Queues a pose-graph update of robot `robot`.
  void onPoseGraph(std::size_t robot, const propeml::PoseGraphUpdate::ConstPtr& msg);

 private:
  /// On the integration thread: converts and integrates the scan (counted).
  void integrate(std::size_t robot, const propeml::KeyedScan& msg);
  /// On the integration thread: converts and applies the corrections (each
  /// counted, refused alone), all at once (ScanStore::correctAll: one rebuild).
  void correct(const std::vector<CloudIntegrator::KeyedJob>& corrections);

  NodeContext& ctx_;
  CloudIntegrator& integrator_;
  std::vector<ros::Subscriber> subs_;
};

}  // namespace propeml
