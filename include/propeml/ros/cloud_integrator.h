#pragma once
/// @file cloud_integrator.h
/// The integration worker of propeml_node: LiDAR clouds are queued by the
/// subscriber callbacks (never blocking them) and a thread of its own places
/// each in the map frame at its stamp (tf2, waiting at most
/// transform_timeout_s) and inserts it into the map.

#include <ros/time.h>
#include <sensor_msgs/PointCloud2.h>

#include <Eigen/Geometry>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <string>
#include <thread>

#include "propeml/ros/node_context.h"

namespace propeml {

class CloudIntegrator {
 public:
  explicit CloudIntegrator(NodeContext& ctx) : ctx_(ctx) {}
  ~CloudIntegrator() { stop(); }
  CloudIntegrator(const CloudIntegrator&) = delete;
  CloudIntegrator& operator=(const CloudIntegrator&) = delete;

  void start();
  /// Joins the thread (clouds still queued are left); idempotent.
  void stop();

  /// Queues a cloud of robot `robot` (an index of params.robots); when the
  /// queue holds scan_queue_size clouds the oldest is dropped (counted). A
  /// cloud with a zero stamp or one more than kMaxStampAhead_s ahead of ROS
  /// time is dropped at once (counted: scans_bad_stamp).
  void enqueue(const sensor_msgs::PointCloud2::ConstPtr& cloud, std::size_t robot);
  /// Drops every queued cloud (after a jump back in time); returns how many.
  std::size_t clear();

  /// Map-frame transform of a cloud of `robot` at the cloud's stamp (an empty
  /// frame_id is the robot's frame); false and `why`: not (yet) available.
  static bool cloudTransform(const NodeContext& ctx, const sensor_msgs::PointCloud2& cloud, std::size_t robot,
                             Eigen::Isometry3d& T, std::string& why);

 private:
  struct Pending {
    sensor_msgs::PointCloud2::ConstPtr cloud;
    std::size_t robot = 0;
    ros::Time arrived;
  };
  void loop();
  void integrate(const Pending& pc, const Eigen::Isometry3d& T);

  NodeContext& ctx_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Pending> queue_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace propeml
