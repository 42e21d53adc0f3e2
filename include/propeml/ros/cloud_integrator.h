#pragma once
/// @file cloud_integrator.h
/// The integration worker of propeml_node: LiDAR clouds are queued by the
/// subscriber callbacks (never blocking them) and a thread of its own places
/// each in the map frame at its stamp (tf2, waiting at most
/// transform_timeout_s) and inserts it into the map. It tells which stamps
/// it still holds (oldestPendingStamp) and calls a hook after each cloud it
/// is done with, so that RSS reports can wait for the clouds of their instant.
/// The same thread runs the keyed inputs' jobs (keyed scans, pose-graph
/// corrections: keyed_inputs.h) in their arrival order, one between two
/// clouds; they need no transform, so none waits on tf. With a scan store
/// (NodeContext::scans) the clouds go through it too (kept as fixed scans,
/// so a correction's rebuild does not lose them).

#include <ros/time.h>
#include <sensor_msgs/PointCloud2.h>

#include <Eigen/Geometry>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "propeml/PoseGraphUpdate.h"
#include "propeml/ros/node_context.h"

namespace propeml {

class CloudIntegrator {
 public:
  explicit CloudIntegrator(NodeContext& ctx);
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
  /// A job of the keyed inputs, run on the integration thread in arrival order.
  struct KeyedJob {
    double stamp_s = 0.0;  ///< a keyed scan's stamp (oldestPendingStamp); ignored for corrections
    bool scan = true;      ///< a keyed scan (dropped first when the queue is full) or a correction
    std::function<void()> run;
    /// Set for a correction: the corrections queued right after it (no
    /// keyed scan between) are taken with it, and the first one's
    /// run_batch gets them all, in order, instead of each run() (one map
    /// rebuild for a team's updates: ScanStore::correctAll).
    std::function<void(const std::vector<KeyedJob>&)> run_batch;
    std::size_t robot = 0;                          ///< a correction's robot (an index of params.robots)
    propeml::PoseGraphUpdate::ConstPtr correction;  ///< a correction's message
  };
  /// Queues a keyed job; when keyed_queue_size jobs wait the oldest keyed
  /// scan (else the oldest job) is dropped (counted: keyed_queue_full).
  void enqueueKeyed(KeyedJob job);
  /// Drops every queued cloud and keyed job (after a jump back in time); returns how many.
  std::size_t clear();
  /// The oldest stamp [s] of the clouds queued or being integrated (+inf:
  /// none): every cloud received with an older stamp is in the map (or was
  /// dropped, counted).
  double oldestPendingStamp() const;
  /// Keyed scans queued or being integrated.
  std::size_t keyedScansPending() const;
  /// Called on the integration thread, outside every lock of the
  /// integrator, after each cloud it integrated or dropped ({} : none).
  /// Setting it waits for a call in progress to end.
  void setOnProgress(std::function<void()> hook);

  /// Map-frame transform of a cloud of `robot` at the cloud's stamp (an empty
  /// frame_id is the robot's frame); a failure says why it is not (yet) available.
  static Expected<Eigen::Isometry3d> cloudTransform(const NodeContext& ctx, const sensor_msgs::PointCloud2& cloud,
                                                    std::size_t robot);

 private:
  struct Pending {
    sensor_msgs::PointCloud2::ConstPtr cloud;
    std::size_t robot = 0;
    ros::Time arrived;
  };
  void loop();
  void integrate(const Pending& pc, const Eigen::Isometry3d& T);
  /// The first cloud whose transform is there (into pc, T; true), dropping
  /// those that waited too long (*dropped). mutex_ held.
  bool takeReadyCloud(Pending* pc, Eigen::Isometry3d* T, bool* dropped);

  void progress();

  NodeContext& ctx_;
  mutable std::mutex mutex_;  ///< guards queue_, keyed_, in_flight_s_, stop_
  std::condition_variable cv_;
  std::deque<Pending> queue_;
  std::deque<KeyedJob> keyed_;
  double in_flight_s_;  ///< stamp of the cloud being integrated (+inf: none)
  bool keyed_in_flight_ = false;  ///< a keyed scan is being integrated
  std::mutex hook_mutex_;  ///< held while on_progress_ runs
  std::function<void()> on_progress_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace propeml
