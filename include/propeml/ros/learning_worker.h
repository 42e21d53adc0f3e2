#pragma once
/// @file learning_worker.h
/// The learning worker of propeml_node: the online updates the learner's
/// schedule makes due (OnlineLearner::updateDue, every
/// learning.update_period_s of sample time) on a thread of its own, their
/// log line, the per-minute online MAE, ~environment and the
/// ~online_scores service (every model's whole-run online MAE).

#include <ros/node_handle.h>
#include <propeml/GetOnlineScores.h>
#include <ros/publisher.h>
#include <ros/service_server.h>

#include <mutex>

#include "propeml/ros/node_context.h"
#include "propeml/ros/periodic_worker.h"

namespace propeml {

class LearningWorker {
 public:
  /// Advertises ~environment (latched) on `pnh` and publishes it once;
  /// serves ~online_scores.
  LearningWorker(NodeContext& ctx, ros::NodeHandle& pnh);

  void start() { worker_.start(); }
  void trigger() { worker_.trigger(); }
  void stop() { worker_.stop(); }

  /// ~environment from the current models and scores.
  void publishEnvironment();
  /// Logs the minutes of online MAE not logged yet (`all`: also the last,
  /// maybe incomplete, minute) and, with `all`, the MAE over the whole run.
  void logScores(bool all);

  /// The last update that ran (for the diagnostics).
  struct Health {
    double last_update_s = 0.0;        ///< its ROS time; 0: none yet (or forgotten after a time jump)
    bool last_errors = false;          ///< it kept a previous model because of an error
    std::uint64_t samples_before = 0;  ///< samples (measured + augmented) added before it
  };
  Health health() const;
  /// Forgets the time of the last update and the schedule's phase (ROS time went back).
  void forgetTimes();

 private:
  void update();
  bool onlineScores(propeml::GetOnlineScores::Request& req, propeml::GetOnlineScores::Response& res);

  NodeContext& ctx_;
  ros::Publisher env_pub_;
  ros::ServiceServer scores_srv_;
  mutable std::mutex mutex_;  // guards minutes_logged_, health_
  std::size_t minutes_logged_ = 0;
  Health health_;
  PeriodicWorker worker_;
};

}  // namespace propeml
