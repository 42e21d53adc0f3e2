#include "propeml/ros/robot_inputs.h"

#include <ros/console.h>
#include <tf2_eigen/tf2_eigen.h>

#include "propeml/ros/conversions.h"

#include <boost/bind/bind.hpp>
#include <cmath>
#include <limits>

namespace propeml {

RobotInputs::RobotInputs(NodeContext& ctx, ros::NodeHandle& nh, CloudIntegrator& integrator)
    : ctx_(ctx), integrator_(integrator) {
  using boost::placeholders::_1;
  const NodeParams& p = ctx_.params;
  bool any_tf = false;
  {
    std::lock_guard<std::mutex> lock(ctx_.sampler_mutex);
    for (const RobotParams& r : p.robots) {
      ctx_.sampler.setRadio({r.radio_id, RadioKind::kRobot, r.tx_power_dbm});
      if (r.pose_source == PoseSource::kKeyframes) {
        ctx_.sampler.keyframes().addRadio(r.radio_id, r.id, r.antenna_offset_m);
        keyframe_radios_.insert(r.radio_id);
      }
    }
    for (const StaticRadioParams& s : p.static_radios) {
      ctx_.sampler.setRadio({s.id, s.kind, s.tx_power_dbm});
      // known from the start (the loader checked the position)
      if (const Expected<void> st = ctx_.sampler.tracks().addSample(s.id, {0.0, s.position_m}); !st) {
        ROS_ERROR("propeml: static radio %s: %s", s.id.c_str(), st.error().c_str());
      }
    }
  }
  for (const RobotParams& r : p.robots) robot_radios_.insert(r.radio_id);
  for (std::size_t i = 0; i < p.robots.size(); ++i) {
    const RobotParams& r = p.robots[i];
    for (const std::string& topic : r.cloud_topics) {
      subs_.push_back(nh.subscribe<sensor_msgs::PointCloud2>(
          topic, 5,
          boost::function<void(const sensor_msgs::PointCloud2::ConstPtr&)>(
              [this, i](const sensor_msgs::PointCloud2::ConstPtr& m) { integrator_.enqueue(m, i); }),
          ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay()));
    }
    if (r.pose_source == PoseSource::kPose) {
      subs_.push_back(nh.subscribe<geometry_msgs::PoseStamped>(
          r.pose_topic, 50,
          boost::function<void(const geometry_msgs::PoseStamped::ConstPtr&)>(
              [this, i](const geometry_msgs::PoseStamped::ConstPtr& m) { onRobotPose(i, m->header, m->pose); })));
    } else if (r.pose_source == PoseSource::kOdometry) {
      subs_.push_back(nh.subscribe<nav_msgs::Odometry>(
          r.pose_topic, 50,
          boost::function<void(const nav_msgs::Odometry::ConstPtr&)>(
              [this, i](const nav_msgs::Odometry::ConstPtr& m) { onRobotPose(i, m->header, m->pose.pose); })));
    } else if (r.pose_source == PoseSource::kTf) {
      any_tf = true;
    }  // (keyframes: KeyedInputs adds its keyframes to the sampler)
  }
  // tf2's TransformListener would put every transform into the buffer; these
  // check each first (see onTf)
  subs_.push_back(nh.subscribe<tf2_msgs::TFMessage>(
      "/tf", 1000,
      boost::function<void(const tf2_msgs::TFMessage::ConstPtr&)>(
          [this](const tf2_msgs::TFMessage::ConstPtr& m) { onTf(*m, false); }),
      ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay()));
  subs_.push_back(nh.subscribe<tf2_msgs::TFMessage>(
      "/tf_static", 100,
      boost::function<void(const tf2_msgs::TFMessage::ConstPtr&)>(
          [this](const tf2_msgs::TFMessage::ConstPtr& m) { onTf(*m, true); })));
  // relative names: remapped by the user in the launch file
  subs_.push_back(nh.subscribe("rss", 1000, &RobotInputs::onRss, this));
  subs_.push_back(nh.subscribe("relays", 100, &RobotInputs::onRelay, this));
  if (any_tf) {
    timers_.push_back(nh.createTimer(ros::Duration(1.0 / p.pose_sample_hz), &RobotInputs::onPoseSampleTimer, this));
  } else {
    // (the pose-sampling timer does it for tf robots) reports whose poses did not come
    timers_.push_back(nh.createTimer(ros::Duration(0.1), [this](const ros::TimerEvent&) { processReports(false); }));
  }
  // after each cloud: the reports waiting for it; on wall time: those whose
  // clouds will not come (the clock stopped)
  integrator_.setOnProgress([this] { processReports(false); });
  wall_timer_ = nh.createWallTimer(ros::WallDuration(0.02), [this](const ros::WallTimerEvent&) {
    bool waiting = false;
    {
      std::lock_guard<std::mutex> lock(reports_mutex_);
      waiting = !reports_.empty();
    }
    if (waiting) processReports(false);
  });
  if (p.sampling.augment) {
    timers_.push_back(
        nh.createTimer(ros::Duration(p.sampling.augment_period_s), &RobotInputs::onAugmentTimer, this));
  }
}

void RobotInputs::shutdown() {
  integrator_.setOnProgress({});
  wall_timer_.stop();
  for (auto& t : timers_) t.stop();
  for (auto& s : subs_) s.shutdown();
  flushReports();
}

void RobotInputs::forgetTimes() {
  flushReports();  // placed on the tracks from before the jump
  std::lock_guard<std::mutex> lock(ctx_.sampler_mutex);
  LinkSampler fresh(ctx_.params.sampling, ctx_.params.sampling_node.noise_floor_dbm);
  fresh.keyframes() = ctx_.sampler.keyframes();  // the keyframes stay (they are the map's)
  for (const Radio& r : ctx_.sampler.radios()) {
    fresh.setRadio(r);
    if (!r.isStatic()) continue;
    const RadioPosition p = ctx_.sampler.tracks().at(r.id, std::numeric_limits<double>::max());
    if (!p.known()) continue;
    if (const Expected<void> st = fresh.tracks().addSample(r.id, {0.0, p.position}); !st) {
      ROS_ERROR("propeml: static radio %s not kept: %s", r.id.c_str(), st.error().c_str());
    }
  }
  ctx_.sampler = std::move(fresh);
  ctx_.last_pose_t.clear();
  relay_t_.clear();
}

void RobotInputs::addTrackSample(const RobotParams& r, double t, const Eigen::Isometry3d& T) {
  // caller holds ctx_.sampler_mutex
  ctx_.last_pose_t[r.radio_id] = t;
  if (const Expected<void> st = ctx_.sampler.tracks().addSample(r.radio_id, {t, T * r.antenna_offset_m}); !st) {
    ++ctx_.counters.poses_refused;
    ROS_WARN_THROTTLE(10.0, "propeml: pose of robot %s refused: %s", r.id.c_str(), st.error().c_str());
  }
  ctx_.sampler.tracks().prune(t - 60.0);
}

void RobotInputs::onRobotPose(std::size_t robot, const std_msgs::Header& header, const geometry_msgs::Pose& pose) {
  const RobotParams& r = ctx_.params.robots[robot];
  if (!header.frame_id.empty() && header.frame_id != ctx_.params.map_frame) {
    ++ctx_.counters.poses_refused;
    ROS_WARN_THROTTLE(10.0, "propeml: pose of robot %s is in frame '%s', not the map frame '%s': refused",
                      r.id.c_str(), header.frame_id.c_str(), ctx_.params.map_frame.c_str());
    return;
  }
  std::string why = checkPose(toEigen(pose.position), pose.orientation).error();
  if (why.empty() && header.stamp.isZero()) why = "zero stamp";
  if (why.empty() && stampAhead(header.stamp, ros::Time::now())) {
    why = "stamp " + std::to_string(header.stamp.toSec()) + " s in the future of ROS time";
  }
  if (!why.empty()) {
    ++ctx_.counters.poses_refused;
    ROS_WARN_THROTTLE(10.0, "propeml: pose of robot %s refused: %s", r.id.c_str(), why.c_str());
    return;
  }
  geometry_msgs::Pose p = pose;
  Eigen::Quaterniond q;
  tf2::fromMsg(p.orientation, q);
  p.orientation = tf2::toMsg(q.normalized());  // within kQuaternionTolerance of a unit quaternion
  Eigen::Isometry3d T;
  tf2::fromMsg(p, T);
  const double t = header.stamp.toSec();
  std::unique_lock<std::mutex> lock(ctx_.sampler_mutex);
  auto last = ctx_.last_pose_t.find(r.radio_id);
  if (last != ctx_.last_pose_t.end() && t <= last->second) {
    ++ctx_.counters.poses_out_of_order;
    return;
  }
  geometry_msgs::TransformStamped ts = tf2::eigenToTransform(T);
  ts.header.stamp = header.stamp;
  ts.header.frame_id = ctx_.params.map_frame;
  ts.child_frame_id = r.frame;
  ctx_.tf_buffer.setTransform(ts, "propeml:" + r.pose_topic, false);
  addTrackSample(r, t, T);
  lock.unlock();
  processReports(false);
}

void RobotInputs::onTf(const tf2_msgs::TFMessage& msg, bool is_static) {
  ros::Time now;
  {
    // ROS time went back (a looped bag): the buffer's transforms are from the
    // future now and would make tf2 refuse every new one (as tf2's listener
    // does, it is cleared; the static transforms are put back)
    std::lock_guard<std::mutex> lock(tf_mutex_);
    now = ros::Time::now();  // under the lock: callbacks on two threads see it in order
    if (now < last_tf_now_) {
      ctx_.tf_buffer.clear();
      for (const auto& [child, t] : static_tfs_) ctx_.tf_buffer.setTransform(t, "propeml:tf_static", true);
    }
    last_tf_now_ = now;
  }
  const std::string authority = "propeml:" + std::string(is_static ? "/tf_static" : "/tf");
  for (const geometry_msgs::TransformStamped& t : msg.transforms) {
    const geometry_msgs::Vector3& v = t.transform.translation;
    std::string why = checkPose(Eigen::Vector3d(v.x, v.y, v.z), t.transform.rotation).error();
    if (why.empty() && !is_static && stampAhead(t.header.stamp, now)) {
      why = "stamp " + std::to_string(t.header.stamp.toSec()) + " s is ahead of ROS time " +
            std::to_string(now.toSec()) + " s";
    }
    // tf2 refuses (and logs) an empty or self frame and data older than its cache
    if (why.empty() && !ctx_.tf_buffer.setTransform(t, authority, is_static)) why = "refused by tf2";
    if (!why.empty()) {
      ++ctx_.counters.transforms_refused;
      ROS_WARN_THROTTLE(10.0, "propeml: transform %s -> %s at %.3f s refused: %s", t.header.frame_id.c_str(),
                        t.child_frame_id.c_str(), t.header.stamp.toSec(), why.c_str());
    } else if (is_static) {
      std::lock_guard<std::mutex> lock(tf_mutex_);
      static_tfs_[t.child_frame_id] = t;
    }
  }
  // a waiting report may have its robot's pose now (also when the clock
  // stopped and the sampling timer with it: the end of a bag)
  bool waiting = false;
  {
    std::lock_guard<std::mutex> lock(reports_mutex_);
    waiting = !reports_.empty();
  }
  if (waiting && !is_static) samplePoses();
}

void RobotInputs::onPoseSampleTimer(const ros::TimerEvent&) { samplePoses(); }

void RobotInputs::samplePoses() {
  for (const RobotParams& r : ctx_.params.robots) {
    if (r.pose_source != PoseSource::kTf) continue;
    geometry_msgs::TransformStamped ts;
    try {
      ts = ctx_.tf_buffer.lookupTransform(ctx_.params.map_frame, r.frame, ros::Time(0));
    } catch (const tf2::TransformException&) {
      continue;  // not yet: its position is unknown (RSS reports are dropped, counted)
    }
    const double t = ts.header.stamp.toSec();
    std::lock_guard<std::mutex> lock(ctx_.sampler_mutex);
    auto it = ctx_.last_pose_t.find(r.radio_id);
    if (it != ctx_.last_pose_t.end() && it->second >= t) continue;
    addTrackSample(r, t, tf2::transformToEigen(ts));
  }
  processReports(false);
}

void RobotInputs::onRss(const propeml::RssMeasurement::ConstPtr& msg) {
  ++ctx_.counters.rss_received;
  RssRecord row;
  row.t_s = msg->header.stamp.isZero() ? ros::Time::now().toSec() : msg->header.stamp.toSec();
  row.tx_id = msg->tx_id;
  row.rx_id = msg->rx_id;
  row.rss_dbm = msg->rss_dbm;
  if (stampAhead(msg->header.stamp, ros::Time::now())) {
    // would take the radios' positions from the future and mark the link as
    // heard until then (no lost-link samples)
    ++ctx_.counters.rss_bad_stamp;
    ROS_WARN_THROTTLE(10.0, "propeml: RSS report %s -> %s stamped %.3f s, ahead of ROS time: ignored",
                      row.tx_id.c_str(), row.rx_id.c_str(), msg->header.stamp.toSec());
    return;
  }
  if (!std::isfinite(row.rss_dbm) || row.rss_dbm < -200.0 || row.rss_dbm > 50.0) {
    ++ctx_.counters.rss_degenerate;
    ROS_WARN_THROTTLE(10.0, "propeml: RSS report %s -> %s with rss_dbm %f ignored", row.tx_id.c_str(),
                      row.rx_id.c_str(), double(msg->rss_dbm));
    return;
  }
  {
    std::lock_guard<std::mutex> lock(reports_mutex_);
    reports_.push_back({row, ros::WallTime::now()});
  }
  samplePoses();  // the pose of its stamp may be in the tf buffer already (and the clock stopped: a bag's end)
}

void RobotInputs::flushReports() { processReports(true); }

void RobotInputs::processReports(bool all) {
  // One thread featurises at a time, in arrival order; a caller finding
  // another at it leaves its reports to that one (which looks again before
  // it leaves; else the wall timer comes within 20 ms), so no ROS callback
  // waits on featurising. reports_mutex_ is held only to look at and take
  // the front report, not while it is featurised.
  std::unique_lock<std::mutex> proc(process_mutex_, std::defer_lock);
  if (all) {
    proc.lock();
  } else if (!proc.try_lock()) {
    look_again_ = true;
    return;
  }
  const double gap = ctx_.params.sampling.tracks.max_pose_gap_s;
  do {
    look_again_ = false;
    const double now = ros::Time::now().toSec();
    const ros::WallTime wall_now = ros::WallTime::now();
    // every cloud stamped before this is in the map (a cloud finishing
    // during the pass only makes it wait longer)
    const double oldest_cloud_s = all ? 0.0 : integrator_.oldestPendingStamp();
    const bool keyed_pending = !all && integrator_.keyedScansPending() > 0;
    while (true) {
      RssRecord row;
      {
        std::lock_guard<std::mutex> lock(reports_mutex_);
        if (reports_.empty()) break;
        const WaitingReport& w = reports_.front();
        if (!all && reports_.size() <= kMaxWaitingReports && !keyframe_radios_.empty() &&
            (wall_now - w.arrived).toSec() < kMaxKeyframeWait_s) {
          // a keyframe robot's report waits for the keyframe after it: live,
          // until max_keyframe_gap_s past its stamp; from a burst, while the
          // integrator still holds keyed scans (it may be among them)
          std::lock_guard<std::mutex> sampler(ctx_.sampler_mutex);
          bool waits = false;
          for (const std::string* id : {&w.row.tx_id, &w.row.rx_id}) {
            if (!keyframe_radios_.count(*id) || ctx_.sampler.keyframes().newestStamp(*id) >= w.row.t_s) continue;
            waits = waits || now < w.row.t_s + ctx_.params.sampling_node.max_keyframe_gap_s || keyed_pending;
          }
          if (waits) break;
        }
        if (!all && reports_.size() <= kMaxWaitingReports && now < w.row.t_s + gap) {
          // settled: every robot of the report has a pose at or after its stamp
          std::lock_guard<std::mutex> sampler(ctx_.sampler_mutex);
          bool settled = true;
          for (const std::string* id : {&w.row.tx_id, &w.row.rx_id}) {
            if (!robot_radios_.count(*id)) continue;
            const auto it = ctx_.last_pose_t.find(*id);
            settled = settled && it != ctx_.last_pose_t.end() && it->second >= w.row.t_s;
          }
          if (!settled) break;
        }
        // and every cloud of its instant is in the map: the clouds sent with
        // it have had kReportSettle_s of ROS time to arrive, and none stamped
        // at or before it is still queued or being integrated
        if (!all && reports_.size() <= kMaxWaitingReports && (wall_now - w.arrived).toSec() < kMaxCloudWait_s &&
            (now < w.row.t_s + kReportSettle_s || oldest_cloud_s <= w.row.t_s)) {
          break;
        }
        row = w.row;
        reports_.pop_front();
      }
      featurise(row);
    }
  } while (look_again_.exchange(false));
}

void RobotInputs::featurise(const RssRecord& row) {
  Sample s;
  LinkSampler::Outcome outcome;
  {
    std::lock_guard<std::mutex> lock(ctx_.sampler_mutex);
    outcome = ctx_.sampler.onReport(row, s);
  }
  switch (outcome) {
    case LinkSampler::Outcome::kSample:
      ctx_.addSample(s);
      break;
    case LinkSampler::Outcome::kUnknownRadio:
      ++ctx_.counters.rss_unknown_radio;
      ROS_WARN_THROTTLE(10.0, "propeml: RSS report of an unknown radio (%s -> %s) ignored", row.tx_id.c_str(),
                        row.rx_id.c_str());
      break;
    case LinkSampler::Outcome::kSameRadio:
      ++ctx_.counters.rss_degenerate;
      break;
    case LinkSampler::Outcome::kOutlier:
    case LinkSampler::Outcome::kUnknownPosition:
      ++ctx_.counters.rss_unknown_position;
      break;
  }
}

void RobotInputs::onRelay(const propeml::RelayAnnouncement::ConstPtr& msg) {
  RadioKind kind;
  if (msg->kind == propeml::RelayAnnouncement::RELAY) {
    kind = RadioKind::kRelay;
  } else if (msg->kind == propeml::RelayAnnouncement::BASE) {
    kind = RadioKind::kBase;
  } else {
    ++ctx_.counters.relays_refused;
    ROS_ERROR("propeml: relay announcement of %s with kind %u (not RELAY=0 or BASE=1) ignored", msg->radio_id.c_str(),
              unsigned(msg->kind));
    return;
  }
  Eigen::Vector3d p(msg->position.x, msg->position.y, msg->position.z);
  if (!msg->header.frame_id.empty() && msg->header.frame_id != ctx_.params.map_frame) {
    try {
      p = tf2::transformToEigen(
              ctx_.tf_buffer.lookupTransform(ctx_.params.map_frame, msg->header.frame_id, ros::Time(0))) *
          p;
    } catch (const tf2::TransformException& e) {
      ++ctx_.counters.relays_refused;
      ROS_ERROR("propeml: relay announcement of %s in frame %s ignored: %s", msg->radio_id.c_str(),
                msg->header.frame_id.c_str(), e.what());
      return;
    }
  }
  const double power = msg->tx_power_dbm;
  if (msg->radio_id.empty() || !ctx_.map.keys().addressable(p) || !(power >= -30.0 && power <= 40.0)) {
    ++ctx_.counters.relays_refused;
    ROS_ERROR("propeml: relay announcement '%s' at (%f, %f, %f), %f dBm ignored: needs an id, a position inside the "
              "map and a power in [-30, 40] dBm",
              msg->radio_id.c_str(), p.x(), p.y(), p.z(), power);
    return;
  }
  std::lock_guard<std::mutex> lock(ctx_.sampler_mutex);
  const Radio* existing = ctx_.sampler.radio(msg->radio_id);
  if (existing && existing->kind == RadioKind::kRobot) {
    ++ctx_.counters.relays_refused;
    ROS_ERROR("propeml: relay announcement '%s' ignored: that id is a robot's radio", msg->radio_id.c_str());
    return;
  }
  const ros::Time now = ros::Time::now();
  const double t = msg->header.stamp.isZero() ? now.toSec() : msg->header.stamp.toSec();
  const auto last = relay_t_.find(msg->radio_id);
  std::string why;
  if (stampAhead(msg->header.stamp, now)) {
    why = "its stamp is ahead of ROS time";
  } else if (last != relay_t_.end() && t < last->second) {
    why = "it is older than the radio's last announcement (" + std::to_string(last->second) + " s)";
  }
  if (!why.empty()) {
    ++ctx_.counters.relays_refused;
    ROS_ERROR_THROTTLE(10.0, "propeml: relay announcement '%s' stamped %.3f s ignored: %s", msg->radio_id.c_str(),
                       msg->header.stamp.toSec(), why.c_str());
    return;
  }
  bool changed = !existing || existing->kind != kind;  // a new static radio (or a relay that became a base)
  if (existing) {
    // a relay picked up and dropped elsewhere: accepted (reports before now keep the old position), counted
    const RadioPosition before = ctx_.sampler.tracks().at(msg->radio_id, std::numeric_limits<double>::max());
    if (before.known() && (before.position - p).norm() > kRelayMoved_m) {
      ++ctx_.counters.relays_moved;
      changed = true;
    }
  }
  ctx_.sampler.setRadio({msg->radio_id, kind, power});
  relay_t_[msg->radio_id] = t;
  if (const Expected<void> st = ctx_.sampler.tracks().addSample(msg->radio_id, {t, p}); !st) {
    ++ctx_.counters.relays_refused;
    ROS_ERROR("propeml: relay announcement '%s' ignored: %s", msg->radio_id.c_str(), st.error().c_str());
    return;
  }
  ROS_INFO("propeml: %s %s at (%.2f, %.2f, %.2f), %.1f dBm", kind == RadioKind::kBase ? "base" : "relay",
           msg->radio_id.c_str(), p.x(), p.y(), p.z(), power);
  // the maps and the advice take the new radio at once (an announcement repeated in place changes nothing)
  if (changed && ctx_.on_static_radio) ctx_.on_static_radio();
}

void RobotInputs::onAugmentTimer(const ros::TimerEvent&) {
  const double t = ros::Time::now().toSec();
  std::vector<Sample> due;
  {
    std::lock_guard<std::mutex> lock(ctx_.sampler_mutex);
    due = ctx_.sampler.tick(t);
  }
  for (Sample& s : due) ctx_.addSample(s);
}

}  // namespace propeml
