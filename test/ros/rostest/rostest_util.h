#pragma once
// What the node's rostests share beside their fixtures: waiting on a
// condition with a deadline (no sleeps), a query end for the services, the
// node's latest ~status, and a simulated clock the test drives.
#include <geometry_msgs/PointStamped.h>
#include <propeml/NodeStatus.h>
#include <ros/callback_queue.h>
#include <ros/ros.h>
#include <rosgraph_msgs/Clock.h>

#include <Eigen/Core>
#include <algorithm>
#include <functional>
#include <mutex>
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

/// The node's latest ~status, as subscribeStatus() keeps it.
struct StatusFeed {
  std::mutex mutex;
  propeml::NodeStatus latest;
  bool have = false;
};
inline StatusFeed& statusFeed() {
  static StatusFeed feed;
  return feed;
}
/// Subscribes to /propeml/status; keep the subscriber for as long as status() is read.
inline ros::Subscriber subscribeStatus(ros::NodeHandle& nh) {
  return nh.subscribe<propeml::NodeStatus>(
      "/propeml/status", 10,
      boost::function<void(const propeml::NodeStatus::ConstPtr&)>([](const propeml::NodeStatus::ConstPtr& m) {
        std::lock_guard<std::mutex> lock(statusFeed().mutex);
        statusFeed().latest = *m;
        statusFeed().have = true;
      }));
}
inline propeml::NodeStatus status() {
  std::lock_guard<std::mutex> lock(statusFeed().mutex);
  return statusFeed().latest;
}
inline bool haveStatus() {
  std::lock_guard<std::mutex> lock(statusFeed().mutex);
  return statusFeed().have;
}

/// A simulated clock the test publishes on /clock (the node runs with use_sim_time).
struct SimClock {
  ros::Publisher publisher;
  ros::Time now;
};
inline SimClock& simClock() {
  static SimClock clock;
  return clock;
}
inline void setClock(const ros::Time& t) {
  simClock().now = t;
  rosgraph_msgs::Clock c;
  c.clock = t;
  simClock().publisher.publish(c);
}
/// The clock at least at `t` (messages published at their stamp, as rosbag play does); it never goes back here.
inline void clockTo(const ros::Time& t) { setClock(std::max(simClock().now, t)); }
/// Spins until `done()` or the wall-time deadline; false on timeout. The
/// simulated clock runs on by `step_s` a pass (5 ms: at most ~half real
/// time), so that the node's ROS timers (~status) fire.
inline bool waitSim(const std::function<bool()>& done, double timeout_s, double step_s = 0.005) {
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
  while (ros::ok() && ros::WallTime::now() < end) {
    setClock(simClock().now + ros::Duration(step_s));
    ros::getGlobalCallbackQueue()->callAvailable(ros::WallDuration(0.01));
    if (done()) return true;
  }
  return done();
}

}  // namespace propeml
