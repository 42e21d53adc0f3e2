#pragma once
/// @file propeml_node.h
/// The propeml ROS node (see README.md "propeml_node" for topics, services
/// and parameters). Threads:
/// - ROS callbacks (an AsyncSpinner): clouds are only queued; poses, RSS
///   reports (featurised on the spot, tens of microseconds), relays,
///   services, timers. None waits on integration, training or the signal map.
/// - integration: takes queued clouds, places them in the map frame at their
///   stamp (tf2 or the robot's pose history, waiting at most
///   transform_timeout_s), inserts them into the map;
/// - learning: every learning.update_period_s one OnlineLearner::update();
/// - signal map: every signal_map.refresh_period_s a new map, published.

#include <geometry_msgs/PoseStamped.h>
#include <nav_msgs/Odometry.h>
#include <ros/ros.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "propeml/GetLinkFeatures.h"
#include "propeml/LoadModels.h"
#include "propeml/PredictRss.h"
#include "propeml/RelayAnnouncement.h"
#include "propeml/RssMeasurement.h"
#include "propeml/SaveModels.h"
#include "propeml/SaveSignalMap.h"
#include "propeml/link_sampler.h"
#include "propeml/online_learner.h"
#include "propeml/ros/node_params.h"

namespace propeml {

class PropemlNode {
 public:
  /// Throws std::runtime_error if the starting models cannot be loaded.
  /// `params` must be validated (loadNodeParams does it).
  PropemlNode(ros::NodeHandle nh, ros::NodeHandle pnh, const NodeParams& params);
  /// Stops the worker threads and prints the online MAE per minute.
  ~PropemlNode();
  PropemlNode(const PropemlNode&) = delete;
  PropemlNode& operator=(const PropemlNode&) = delete;

 private:
  struct PendingCloud {
    sensor_msgs::PointCloud2::ConstPtr cloud;
    std::size_t robot = 0;
    ros::Time arrived;
  };
  struct PoseBuffer {  // pose/odometry robots: map -> robot frame over time
    std::deque<std::pair<double, Eigen::Isometry3d>> poses;
    /// Interpolated at t (slerp); false if t is outside the buffer.
    bool at(double t, Eigen::Isometry3d& out) const;
  };

  // callbacks
  void onCloud(const sensor_msgs::PointCloud2::ConstPtr& msg, std::size_t robot);
  void onPose(const geometry_msgs::PoseStamped::ConstPtr& msg, std::size_t robot);
  void onOdometry(const nav_msgs::Odometry::ConstPtr& msg, std::size_t robot);
  void onRobotPose(std::size_t robot, const std_msgs::Header& header, const geometry_msgs::Pose& pose);
  void onRss(const propeml::RssMeasurement::ConstPtr& msg);
  void onRelay(const propeml::RelayAnnouncement::ConstPtr& msg);
  void onPoseSampleTimer(const ros::TimerEvent&);
  void onAugmentTimer(const ros::TimerEvent&);
  void onStatusTimer(const ros::TimerEvent&);
  bool getLinkFeatures(propeml::GetLinkFeatures::Request& req, propeml::GetLinkFeatures::Response& res);
  bool predictRss(propeml::PredictRss::Request& req, propeml::PredictRss::Response& res);
  bool saveModels(propeml::SaveModels::Request& req, propeml::SaveModels::Response& res);
  bool loadModels(propeml::LoadModels::Request& req, propeml::LoadModels::Response& res);
  bool saveSignalMap(propeml::SaveSignalMap::Request& req, propeml::SaveSignalMap::Response& res);
  bool getLinkFeaturesImpl(propeml::GetLinkFeatures::Request& req, propeml::GetLinkFeatures::Response& res);
  bool predictRssImpl(propeml::PredictRss::Request& req, propeml::PredictRss::Response& res);
  bool saveModelsImpl(propeml::SaveModels::Request& req, propeml::SaveModels::Response& res);
  bool loadModelsImpl(propeml::LoadModels::Request& req, propeml::LoadModels::Response& res);
  bool saveSignalMapImpl(propeml::SaveSignalMap::Request& req, propeml::SaveSignalMap::Response& res);

  // workers
  void integrationLoop();
  void learningLoop();
  void signalMapLoop();
  /// Map-frame transform of a cloud at its stamp; false: not (yet) available.
  bool cloudTransform(const PendingCloud& pc, Eigen::Isometry3d& T, std::string& why);
  void addSample(Sample& s);
  void publishEnvironment();
  void publishSignalMap(const SignalMap& m);
  void logMinuteScores(bool all);
  std::vector<StaticRadio> staticRadios();

  NodeParams params_;
  ros::NodeHandle nh_, pnh_;
  tf2_ros::Buffer tf_buffer_;
  tf2_ros::TransformListener tf_listener_;

  OccupancyMap map_;
  LinkFeatureExtractor extractor_;
  std::unique_ptr<OnlineLearner> learner_;

  std::mutex sampler_mutex_;  // guards sampler_, pose_buffers_, static radios
  LinkSampler sampler_;
  std::vector<PoseBuffer> pose_buffers_;
  std::map<std::string, double> last_tf_sample_;  // robot radio id -> stamp of the last tf sample

  std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::deque<PendingCloud> queue_;

  std::mutex worker_mutex_;
  std::condition_variable worker_cv_;
  bool stop_ = false;
  bool learn_due_ = false, signal_due_ = false;

  std::mutex signal_mutex_;
  std::shared_ptr<const SignalMap> signal_map_;

  // counters (NodeStatus)
  std::atomic<std::uint64_t> scans_received_{0}, scans_integrated_{0}, scans_no_tf_{0}, scans_queue_full_{0},
      scans_bad_{0}, points_integrated_{0}, rss_received_{0}, rss_unknown_radio_{0}, rss_unknown_position_{0},
      rss_degenerate_{0}, signal_refreshes_{0};
  std::atomic<double> lag_s_{0.0}, lag_max_s_{0.0};
  std::size_t minutes_logged_ = 0;

  std::vector<ros::Subscriber> subs_;
  std::vector<ros::ServiceServer> services_;
  std::vector<ros::Timer> timers_;
  ros::Publisher status_pub_, env_pub_, signal_cloud_pub_, signal_markers_pub_, map_markers_pub_;
  std::vector<std::thread> threads_;
};

}  // namespace propeml
