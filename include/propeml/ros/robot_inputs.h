#pragma once
/// @file robot_inputs.h
/// What the robots send propeml_node: LiDAR clouds (queued for the
/// CloudIntegrator), poses (PoseStamped / Odometry sources are written into
/// the tf2 buffer, tf robots are sampled from it), RSS reports (featurised
/// on the spot) and relay announcements; plus the augmentation timer.

#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/Odometry.h>
#include <ros/node_handle.h>
#include <ros/subscriber.h>
#include <ros/timer.h>
#include <sensor_msgs/PointCloud2.h>

#include <vector>

#include "propeml/RelayAnnouncement.h"
#include "propeml/RssMeasurement.h"
#include "propeml/ros/cloud_integrator.h"
#include "propeml/ros/node_context.h"

namespace propeml {

class RobotInputs {
 public:
  /// Registers the robots' and the static radios' radios with the sampler,
  /// then subscribes (on `nh`) and starts the pose-sampling and
  /// augmentation timers.
  RobotInputs(NodeContext& ctx, ros::NodeHandle& nh, CloudIntegrator& integrator);

  /// Stops the timers and unsubscribes.
  void shutdown();
  /// After ROS time went back: forgets the robots' tracks and poses and the
  /// sampler's report history; the radios stay, static ones at their latest
  /// position (valid from time 0).
  void forgetTimes();

  /// A robot's pose at `header.stamp` in the map frame (PoseStamped and
  /// Odometry sources): into the tf2 buffer (map_frame -> robot frame) and
  /// the radio tracks. Poses in another frame, non-finite or with a zero
  /// stamp are ignored (warned).
  void onRobotPose(std::size_t robot, const std_msgs::Header& header, const geometry_msgs::Pose& pose);
  void onRss(const propeml::RssMeasurement::ConstPtr& msg);
  void onRelay(const propeml::RelayAnnouncement::ConstPtr& msg);

 private:
  void onPoseSampleTimer(const ros::TimerEvent&);
  void onAugmentTimer(const ros::TimerEvent&);
  void addTrackSample(const RobotParams& r, double t, const Eigen::Isometry3d& T);

  NodeContext& ctx_;
  CloudIntegrator& integrator_;
  std::vector<ros::Subscriber> subs_;
  std::vector<ros::Timer> timers_;
};

}  // namespace propeml
