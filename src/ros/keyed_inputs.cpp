#include "propeml/ros/keyed_inputs.h"

#include <ros/console.h>

#include <boost/function.hpp>
#include <algorithm>
#include <stdexcept>

#include "propeml/ros/conversions.h"

namespace propeml {

KeyedInputs::KeyedInputs(NodeContext& ctx, ros::NodeHandle& nh, CloudIntegrator& integrator)
    : ctx_(ctx), integrator_(integrator) {
  const NodeParams& p = ctx_.params;
  if (p.keyedInputs() && !ctx_.scans) throw std::logic_error("KeyedInputs: keyed topics but no scan store");
  // A burst of buffered keyframes arrives faster than it is integrated: the
  // callbacks only queue (keyed_queue_size), the subscriber queue holds the rest.
  const std::uint32_t queue = std::uint32_t(std::max(100, std::min(p.keyed_queue_size, 10000)));
  for (std::size_t i = 0; i < p.robots.size(); ++i) {
    const RobotParams& r = p.robots[i];
    if (!r.keyed_scan_topic.empty()) {
      subs_.push_back(nh.subscribe<propeml::KeyedScan>(
          r.keyed_scan_topic, queue,
          boost::function<void(const propeml::KeyedScan::ConstPtr&)>(
              [this, i](const propeml::KeyedScan::ConstPtr& m) { onKeyedScan(i, m); }),
          ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay()));
    }
    if (!r.pose_graph_topic.empty()) {
      subs_.push_back(nh.subscribe<propeml::PoseGraphUpdate>(
          r.pose_graph_topic, 100,
          boost::function<void(const propeml::PoseGraphUpdate::ConstPtr&)>(
              [this, i](const propeml::PoseGraphUpdate::ConstPtr& m) { onPoseGraph(i, m); })));
    }
  }
}

void KeyedInputs::shutdown() {
  for (auto& s : subs_) s.shutdown();
}

void KeyedInputs::onKeyedScan(std::size_t robot, const propeml::KeyedScan::ConstPtr& msg) {
  ++ctx_.counters.keyed_received;
  CloudIntegrator::KeyedJob job;
  job.stamp_s = msg->header.stamp.toSec();
  job.scan = true;
  job.run = [this, robot, msg] { integrate(robot, *msg); };
  integrator_.enqueueKeyed(std::move(job));
}

void KeyedInputs::onPoseGraph(std::size_t robot, const propeml::PoseGraphUpdate::ConstPtr& msg) {
  ++ctx_.counters.pose_updates_received;
  CloudIntegrator::KeyedJob job;
  job.scan = false;
  job.robot = robot;
  job.correction = msg;
  job.run = [this, robot, msg] {
    CloudIntegrator::KeyedJob one;
    one.robot = robot;
    one.correction = msg;
    correct({one});
  };
  job.run_batch = [this](const std::vector<CloudIntegrator::KeyedJob>& jobs) { correct(jobs); };
  integrator_.enqueueKeyed(std::move(job));
}

void KeyedInputs::integrate(std::size_t robot, const propeml::KeyedScan& msg) {
  const std::string& id = ctx_.params.robots[robot].id;
  Expected<KeyframeScan> scan = keyframeScanOf(msg, id, ctx_.params.map_frame);
  Expected<ScanStats> st = scan ? ctx_.scans->addKeyed(scan.value()) : Expected<ScanStats>::failure(scan.error());
  if (!st) {
    ++ctx_.counters.keyed_refused;
    ROS_WARN_THROTTLE(5.0, "propeml: keyed scan of robot %s refused: %s", id.c_str(), st.error().c_str());
    return;
  }
  ++ctx_.counters.keyed_integrated;
  ctx_.counters.points_integrated += st->points_used;
  const RobotParams& r = ctx_.params.robots[robot];
  if (r.pose_source != PoseSource::kKeyframes) return;
  // the robot's radio is placed from its keyframes (also a report waiting for this one)
  std::lock_guard<std::mutex> lock(ctx_.sampler_mutex);
  const double stamp = msg.header.stamp.toSec();
  if (const Expected<void> k = ctx_.sampler.keyframes().addKeyframe(id, scan->key, stamp, scan->pose); !k) {
    ROS_WARN_THROTTLE(5.0, "propeml: keyframe of robot %s not a position: %s", id.c_str(), k.error().c_str());
    return;
  }
  double& last = ctx_.last_pose_t[r.radio_id];
  last = std::max(last, stamp);
}

void KeyedInputs::correct(const std::vector<CloudIntegrator::KeyedJob>& corrections) {
  const ros::WallTime start = ros::WallTime::now();
  // the messages that convert, applied at once; the others refused here
  std::vector<ScanStore::RobotPoses> updates;
  for (const CloudIntegrator::KeyedJob& job : corrections) {
    const std::string& id = ctx_.params.robots[job.robot].id;
    Expected<std::vector<KeyPoseUpdate>> poses = poseUpdatesOf(*job.correction, id, ctx_.params.map_frame);
    if (!poses) {
      ++ctx_.counters.pose_updates_refused;
      ROS_WARN_THROTTLE(5.0, "propeml: pose-graph update of robot %s refused: %s", id.c_str(), poses.error().c_str());
      continue;
    }
    updates.push_back({id, std::move(poses.value())});
  }
  if (updates.empty()) return;
  const std::vector<Expected<CorrectionStats>> results = ctx_.scans->correctAll(updates);
  std::size_t moved = 0, frozen = 0, applied = 0;
  const CorrectionStats* rebuild = nullptr;
  for (std::size_t k = 0; k < results.size(); ++k) {
    const std::string& id = updates[k].robot;
    const Expected<CorrectionStats>& st = results[k];
    if (!st) {
      ++ctx_.counters.pose_updates_refused;
      ROS_WARN_THROTTLE(5.0, "propeml: pose-graph update of robot %s refused: %s", id.c_str(), st.error().c_str());
      continue;
    }
    if (st->moved > 0) {
      // the samples follow at the next learning update (NodeContext::refreshSamples);
      // noted before it is counted: a status counting it shows the refresh pending
      std::vector<std::uint64_t> keys;
      for (const KeyPoseUpdate& u : updates[k].poses) keys.push_back(u.key);
      ctx_.noteCorrection(id, keys, st->rebuilt);
      rebuild = &st.value();
    }
    ++ctx_.counters.pose_updates_applied;
    ctx_.counters.keyframes_moved += st->moved;
    ctx_.counters.keyframes_frozen += st->frozen;
    moved += st->moved;
    frozen += st->frozen;
    ++applied;
  }
  if (rebuild) {
    const std::string who = updates.size() == 1 ? "robot " + updates.front().robot
                                                : std::to_string(applied) + " updates (robots at once)";
    ROS_INFO("propeml: pose-graph update of %s: %zu keyframes moved (%zu frozen), %zu blocks rebuilt from %zu "
             "scans in %.3f s",
             who.c_str(), moved, frozen, rebuild->blocks_rebuilt, rebuild->scans_replayed,
             (ros::WallTime::now() - start).toSec());
  }
}

}  // namespace propeml
