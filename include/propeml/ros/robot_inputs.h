#pragma once
/// @file robot_inputs.h
/// What the robots send propeml_node: LiDAR clouds (queued for the
/// CloudIntegrator), poses (PoseStamped / Odometry sources are written into
/// the tf2 buffer, tf robots are sampled from it), RSS reports (featurised
/// once their poses and the clouds of their instant are in) and relay
/// announcements; plus the augmentation timer.

#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/Odometry.h>
#include <ros/node_handle.h>
#include <ros/subscriber.h>
#include <ros/timer.h>
#include <ros/wall_timer.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_msgs/TFMessage.h>

#include <atomic>
#include <deque>
#include <map>
#include <mutex>
#include <set>
#include <string>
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
  /// /tf and /tf_static into the tf2 buffer (in place of tf2's
  /// TransformListener), each transform checked first: a non-finite one or
  /// one whose quaternion is off unit (checkPose; tf2 itself takes an
  /// infinite translation), or a /tf one more than kMaxStampAhead_s ahead of
  /// ROS time (it would make tf2 drop its frame's data), is refused; so is
  /// one tf2 refuses. Refusals are counted (transforms_refused). ROS time
  /// going back clears the buffer (static transforms kept), as the listener
  /// did.
  void onTf(const tf2_msgs::TFMessage& msg, bool is_static);
  /// An RSS report: featurised into a sample if both radios are known and
  /// placed at its stamp; else counted by cause (unknown radio, unknown
  /// position, degenerate: rss_dbm not finite or outside [-200, 50] dBm, a
  /// stamp ahead of ROS time). A report waits (in arrival order) until each
  /// robot of it has a pose at or after its stamp, so that it is placed
  /// between two poses as the causal replay places it, not at the last pose
  /// before (the report and the pose of one instant come on different
  /// topics); at most until ROS time is sampling/max_pose_gap_s past the
  /// stamp (then as the poses stand: held, or unknown). Then it waits for
  /// the clouds of its instant, so that its features see the map of every
  /// scan stamped up to it, as the replay's do: until ROS time is
  /// kReportSettle_s past its stamp (a cloud and a report of one instant
  /// come on different topics, the small report often first) and the
  /// integrator holds no cloud stamped at or before it; at most
  /// kMaxCloudWait_s of wall time in all (a cloud whose transform never
  /// comes; the end of a bag, when the clock stops). A report of a keyframe
  /// robot (pose_source keyframes) first waits for a keyframe of it at or
  /// after its stamp: until ROS time is sampling/max_keyframe_gap_s past the
  /// stamp, or, for an older report (a burst), while keyed scans wait in the
  /// integrator; at most kMaxKeyframeWait_s of wall time.
  void onRss(const propeml::RssMeasurement::ConstPtr& msg);
  /// Featurises every waiting report as the poses stand (before a shutdown
  /// or a time jump).
  void flushReports();
  /// A static radio put down (RELAY / BASE). Refused (relays_refused): a bad
  /// kind, id, position, power or frame, a stamp ahead of ROS time, or a
  /// stamp older than the radio's last announcement. A newer announcement
  /// at another place moves the radio (a relay picked up and dropped again;
  /// reports stamped before it keep the old place), counted in relays_moved
  /// when it moved more than kRelayMoved_m.
  void onRelay(const propeml::RelayAnnouncement::ConstPtr& msg);

  /// An announcement this close to the radio's position [m] is not a move.
  static constexpr double kRelayMoved_m = 0.01;
  /// A report waits until ROS time is this far past its stamp [s].
  static constexpr double kReportSettle_s = 0.05;
  /// The most a report waits for the clouds of its instant [s of wall time].
  static constexpr double kMaxCloudWait_s = 2.0;
  /// The most a keyframe robot's report waits for the keyframe after it [s
  /// of wall time] (a burst of keyed scans being integrated, a correction
  /// being rebuilt meanwhile).
  static constexpr double kMaxKeyframeWait_s = 60.0;

 private:
  void onPoseSampleTimer(const ros::TimerEvent&);
  /// tf robots: their latest transform into their tracks (if newer), then the waiting reports.
  void samplePoses();
  void onAugmentTimer(const ros::TimerEvent&);
  void addTrackSample(const RobotParams& r, double t, const Eigen::Isometry3d& T);
  /// The waiting reports whose robots' poses and clouds are in, oldest
  /// first (stops at the first that must wait); `all`: every one. One
  /// thread at a time: a caller that finds another at it returns at once
  /// (that one looks again before it leaves).
  void processReports(bool all);
  /// A report into a sample (or a drop, counted).
  void featurise(const RssRecord& row);

  NodeContext& ctx_;
  CloudIntegrator& integrator_;
  std::vector<ros::Subscriber> subs_;
  std::vector<ros::Timer> timers_;
  ros::WallTimer wall_timer_;  ///< reports waiting for clouds when the clock stopped
  std::map<std::string, double> relay_t_;  ///< stamp of each static radio's last announcement (sampler_mutex)
  std::mutex tf_mutex_;                    ///< guards the two below
  ros::Time last_tf_now_;                  ///< ROS time of the last /tf message
  std::map<std::string, geometry_msgs::TransformStamped> static_tfs_;  ///< by child frame
  std::set<std::string> robot_radios_;     ///< the robots' radio ids
  std::set<std::string> keyframe_radios_;  ///< those of them placed from their keyframes
  std::mutex process_mutex_;               ///< held by the one thread in processReports; taken before reports_mutex_
  std::atomic<bool> look_again_{false};    ///< a report came while another thread was processing
  std::mutex reports_mutex_;               ///< guards reports_; taken before sampler_mutex, never inside it
  struct WaitingReport {
    RssRecord row;
    ros::WallTime arrived;
  };
  std::deque<WaitingReport> reports_;      ///< waiting for their robots' poses and clouds, in arrival order
  /// At most this many reports wait; beyond, the oldest goes on as its poses stand.
  static constexpr std::size_t kMaxWaitingReports = 10000;
};

}  // namespace propeml
