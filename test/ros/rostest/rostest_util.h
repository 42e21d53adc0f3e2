#pragma once
// What the node's rostests share beside their fixtures: waiting on a
// condition with a deadline (no sleeps) and a query end for the services.
#include <geometry_msgs/PointStamped.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>

#include <Eigen/Core>
#include <functional>
#include <string>

namespace propeml {

/// Spins until `done()` or the wall-time deadline; false on timeout.
inline bool waitFor(const std::function<bool()>& done, double timeout_s) {
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
  while (ros::ok() && ros::WallTime::now() < end) {
    // blocks until a message or service reply arrives (at most 10 ms), no sleep
    ros::getGlobalCallbackQueue()->callAvailable(ros::WallDuration(0.01));
    if (done()) return true;
  }
  return done();
}

/// A query end in `frame` ("" : the map frame).
inline geometry_msgs::PointStamped pt(const Eigen::Vector3d& v, const std::string& frame = "") {
  geometry_msgs::PointStamped p;
  p.header.frame_id = frame;
  p.point.x = v.x();
  p.point.y = v.y();
  p.point.z = v.z();
  return p;
}

}  // namespace propeml
