#include "propeml/ros/propeml_node.h"

#include <propeml/EnvironmentEstimate.h>
#include <propeml/NodeStatus.h>
#include <visualization_msgs/MarkerArray.h>

#include <boost/bind/bind.hpp>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>

#include "propeml/ros/conversions.h"

namespace propeml {

namespace {

Eigen::Isometry3d toIsometry(const geometry_msgs::Pose& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  Eigen::Quaterniond q(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z);
  if (!(q.norm() > 1e-6) || !std::isfinite(q.norm())) q = Eigen::Quaterniond::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  return T;
}

Eigen::Isometry3d toIsometry(const geometry_msgs::Transform& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  Eigen::Quaterniond q(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z);
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(t.translation.x, t.translation.y, t.translation.z);
  return T;
}

std::string fmt(double v, int prec = 2) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(prec) << v;
  return os.str();
}

/// INFO that also works after ros::shutdown() (rosconsole drops it then),
/// e.g. the final summary written from the destructor.
void info(const std::string& line) {
  if (ros::ok()) {
    ROS_INFO_STREAM(line);
  } else {
    std::printf("[ INFO] %s\n", line.c_str());
    std::fflush(stdout);
  }
}

void atomicMax(std::atomic<double>& a, double v) {
  double cur = a.load();
  while (v > cur && !a.compare_exchange_weak(cur, v)) {
  }
}

std_msgs::ColorRGBA colour(const Rgb& c, float alpha) {
  std_msgs::ColorRGBA m;
  m.r = float(c.r) / 255.0f;
  m.g = float(c.g) / 255.0f;
  m.b = float(c.b) / 255.0f;
  m.a = alpha;
  return m;
}

}  // namespace

bool PropemlNode::PoseBuffer::at(double t, Eigen::Isometry3d& out) const {
  if (poses.empty() || t < poses.front().first || t > poses.back().first) return false;
  auto next = std::lower_bound(poses.begin(), poses.end(), t,
                               [](const std::pair<double, Eigen::Isometry3d>& p, double x) { return p.first < x; });
  if (next->first == t || next == poses.begin()) {
    out = next->second;
    return true;
  }
  const auto& a = *(next - 1);
  const auto& b = *next;
  const double w = (t - a.first) / (b.first - a.first);
  const Eigen::Quaterniond qa(a.second.linear()), qb(b.second.linear());
  out = Eigen::Isometry3d::Identity();
  out.linear() = qa.slerp(w, qb).toRotationMatrix();
  out.translation() = (1.0 - w) * a.second.translation() + w * b.second.translation();
  return true;
}

PropemlNode::PropemlNode(ros::NodeHandle nh, ros::NodeHandle pnh, const NodeParams& params)
    : params_(params),
      nh_(nh),
      pnh_(pnh),
      tf_buffer_(ros::Duration(30.0)),
      tf_listener_(tf_buffer_, nh_),
      map_(params.map),
      extractor_(params.features),
      sampler_(params.sampling, params.noise_floor_dbm) {
  auto learner = OnlineLearner::create(params_.learning);
  if (!learner) throw std::runtime_error(learner.error());
  learner_ = std::move(learner.value());
  ROS_INFO_STREAM("propeml: models " << (params_.learning.models_directory.empty()
                                             ? std::string("untrained (log-distance prior)")
                                             : "from " + params_.learning.models_directory)
                                     << ", default " << params_.learning.default_model);

  using boost::placeholders::_1;
  pose_buffers_.resize(params_.robots.size());
  bool any_tf = false;
  for (std::size_t i = 0; i < params_.robots.size(); ++i) {
    const RobotParams& r = params_.robots[i];
    sampler_.setRadio({r.radio_id, RadioKind::kRobot, r.tx_power_dbm});
    for (const std::string& topic : r.cloud_topics) {
      subs_.push_back(nh_.subscribe<sensor_msgs::PointCloud2>(
          topic, 5, boost::bind(&PropemlNode::onCloud, this, _1, i), ros::VoidConstPtr(),
          ros::TransportHints().tcpNoDelay()));
    }
    if (r.pose_source == PoseSource::kPose) {
      subs_.push_back(nh_.subscribe<geometry_msgs::PoseStamped>(r.pose_topic, 50,
                                                                boost::bind(&PropemlNode::onPose, this, _1, i)));
    } else if (r.pose_source == PoseSource::kOdometry) {
      subs_.push_back(
          nh_.subscribe<nav_msgs::Odometry>(r.pose_topic, 50, boost::bind(&PropemlNode::onOdometry, this, _1, i)));
    } else {
      any_tf = true;
    }
  }
  for (const StaticRadioParams& s : params_.static_radios) {
    sampler_.setRadio({s.id, s.kind, s.tx_power_dbm});
    sampler_.tracks().addSample(s.id, {0.0, s.position_m});  // known from the start
  }
  subs_.push_back(nh_.subscribe(params_.rss_topic, 1000, &PropemlNode::onRss, this));
  if (!params_.relay_topic.empty()) subs_.push_back(nh_.subscribe(params_.relay_topic, 100, &PropemlNode::onRelay, this));

  status_pub_ = pnh_.advertise<propeml::NodeStatus>("status", 10);
  env_pub_ = pnh_.advertise<propeml::EnvironmentEstimate>("environment", 1, true);
  signal_cloud_pub_ = pnh_.advertise<sensor_msgs::PointCloud2>("signal_map", 1, true);
  signal_markers_pub_ = pnh_.advertise<visualization_msgs::MarkerArray>("signal_map_markers", 1, true);
  map_markers_pub_ = pnh_.advertise<visualization_msgs::MarkerArray>("map_markers", 1, true);

  services_.push_back(pnh_.advertiseService("get_link_features", &PropemlNode::getLinkFeatures, this));
  services_.push_back(pnh_.advertiseService("predict_rss", &PropemlNode::predictRss, this));
  services_.push_back(pnh_.advertiseService("save_models", &PropemlNode::saveModels, this));
  services_.push_back(pnh_.advertiseService("load_models", &PropemlNode::loadModels, this));
  services_.push_back(pnh_.advertiseService("save_signal_map", &PropemlNode::saveSignalMap, this));

  if (any_tf) {
    timers_.push_back(
        nh_.createTimer(ros::Duration(1.0 / params_.pose_sample_hz), &PropemlNode::onPoseSampleTimer, this));
  }
  if (params_.sampling.augment) {
    timers_.push_back(
        nh_.createTimer(ros::Duration(params_.sampling.augment_period_s), &PropemlNode::onAugmentTimer, this));
  }
  timers_.push_back(nh_.createTimer(ros::Duration(1.0 / params_.status_hz), &PropemlNode::onStatusTimer, this));
  timers_.push_back(nh_.createTimer(ros::Duration(params_.learning.update_period_s), [this](const ros::TimerEvent&) {
    std::lock_guard<std::mutex> lock(worker_mutex_);
    learn_due_ = true;
    worker_cv_.notify_all();
  }));
  timers_.push_back(nh_.createTimer(ros::Duration(params_.signal_map.refresh_period_s), [this](const ros::TimerEvent&) {
    std::lock_guard<std::mutex> lock(worker_mutex_);
    signal_due_ = true;
    worker_cv_.notify_all();
  }));

  publishEnvironment();
  threads_.emplace_back(&PropemlNode::integrationLoop, this);
  threads_.emplace_back(&PropemlNode::learningLoop, this);
  threads_.emplace_back(&PropemlNode::signalMapLoop, this);
  ROS_INFO_STREAM("propeml: " << params_.robots.size() << " robot(s), " << params_.static_radios.size()
                              << " static radio(s) from the parameters, map resolution " << params_.map.resolution_m
                              << " m, frame " << params_.map_frame);
}

PropemlNode::~PropemlNode() {
  for (auto& t : timers_) t.stop();
  {
    std::lock_guard<std::mutex> lock(worker_mutex_);
    stop_ = true;
  }
  worker_cv_.notify_all();
  queue_cv_.notify_all();
  for (auto& t : threads_) t.join();
  logMinuteScores(true);
  const auto total = learner_->totalScores();
  for (const char* name : {params_.learning.default_model.c_str(), "simple_path_loss"}) {
    auto it = total.find(name);
    if (it != total.end() && it->second.n > 0) {
      info(std::string("propeml: online MAE over the whole run: ") + name + " " + fmt(it->second.mae_db) + " dB (n=" +
           std::to_string(it->second.n) + "; measured samples only " + fmt(it->second.mae_measured_db) + " dB)");
    }
  }
  if (!params_.shutdown_models_directory.empty()) {
    const std::string err = learner_->save(params_.shutdown_models_directory);
    if (err.empty()) {
      info("propeml: models saved to " + params_.shutdown_models_directory);
    } else {
      ROS_ERROR("propeml: models not saved: %s", err.c_str());
    }
  }
  std::shared_ptr<const SignalMap> m;
  {
    std::lock_guard<std::mutex> lock(signal_mutex_);
    m = signal_map_;
  }
  if (m) {
    info("propeml: last signal map: " + std::to_string(m->cells.size()) + " cells x " +
         std::to_string(m->radios.size()) + " radios (" + std::to_string(m->links) + " links) in " +
         fmt(m->compute_s, 3) + " s; " + std::to_string(signal_refreshes_.load()) + " refreshes");
  }
  info("propeml: scans integrated " + std::to_string(scans_integrated_.load()) + " of " +
       std::to_string(scans_received_.load()) + " received (dropped: " + std::to_string(scans_no_tf_.load()) +
       " no transform, " + std::to_string(scans_queue_full_.load()) + " queue full, " +
       std::to_string(scans_bad_.load()) + " malformed); integration lag max " + fmt(lag_max_s_.load(), 3) + " s");
  if (!m && (!params_.shutdown_top_view_png.empty() || !params_.shutdown_signal_map_csv.empty())) {
    ROS_ERROR("propeml: no signal map to write (none computed: no static radio or no map)");
  } else if (m) {
    if (!params_.shutdown_top_view_png.empty()) {
      const std::string err = writeTopViewPng(params_.shutdown_top_view_png, map_, *m, params_.top_view);
      if (err.empty()) {
        info("propeml: signal map top view written to " + params_.shutdown_top_view_png + " (" +
             std::to_string(m->cells.size()) + " cells, " + std::to_string(m->radios.size()) + " radios)");
      } else {
        ROS_ERROR("propeml: top view not written: %s", err.c_str());
      }
    }
    if (!params_.shutdown_signal_map_csv.empty()) {
      const std::string err = writeSignalMapCsv(params_.shutdown_signal_map_csv, *m);
      if (!err.empty()) ROS_ERROR("propeml: signal map CSV not written: %s", err.c_str());
    }
  }
}

// --------------------------------------------------------------------------
// Inputs

void PropemlNode::onCloud(const sensor_msgs::PointCloud2::ConstPtr& msg, std::size_t robot) {
  ++scans_received_;
  std::lock_guard<std::mutex> lock(queue_mutex_);
  if (int(queue_.size()) >= params_.scan_queue_size) {
    queue_.pop_front();
    ++scans_queue_full_;
    ROS_WARN_THROTTLE(5.0, "propeml: integration is behind, oldest queued cloud dropped (%lu so far)",
                      static_cast<unsigned long>(scans_queue_full_.load()));
  }
  queue_.push_back({msg, robot, ros::Time::now()});
  queue_cv_.notify_one();
}

void PropemlNode::onPose(const geometry_msgs::PoseStamped::ConstPtr& msg, std::size_t robot) {
  onRobotPose(robot, msg->header, msg->pose);
}

void PropemlNode::onOdometry(const nav_msgs::Odometry::ConstPtr& msg, std::size_t robot) {
  onRobotPose(robot, msg->header, msg->pose.pose);
}

void PropemlNode::onRobotPose(std::size_t robot, const std_msgs::Header& header, const geometry_msgs::Pose& pose) {
  const RobotParams& r = params_.robots[robot];
  if (!header.frame_id.empty() && header.frame_id != params_.map_frame) {
    ROS_WARN_THROTTLE(10.0, "propeml: pose of robot %s is in frame '%s', not the map frame '%s': ignored",
                      r.id.c_str(), header.frame_id.c_str(), params_.map_frame.c_str());
    return;
  }
  const Eigen::Isometry3d T = toIsometry(pose);
  const double t = header.stamp.toSec();
  if (!T.translation().allFinite() || !T.linear().allFinite() || !(t > 0.0)) {
    ROS_WARN_THROTTLE(10.0, "propeml: non-finite pose or zero stamp of robot %s ignored", r.id.c_str());
    return;
  }
  std::lock_guard<std::mutex> lock(sampler_mutex_);
  auto& buf = pose_buffers_[robot].poses;
  if (!buf.empty() && t <= buf.back().first) return;  // out of order: ignored
  buf.emplace_back(t, T);
  while (buf.size() > 2 && buf.front().first < t - 30.0) buf.pop_front();
  sampler_.tracks().addSample(r.radio_id, {t, T * r.antenna_offset_m});
  sampler_.tracks().prune(t - 60.0);
}

void PropemlNode::onPoseSampleTimer(const ros::TimerEvent&) {
  for (const RobotParams& r : params_.robots) {
    if (r.pose_source != PoseSource::kTf) continue;
    geometry_msgs::TransformStamped ts;
    try {
      ts = tf_buffer_.lookupTransform(params_.map_frame, r.frame, ros::Time(0));
    } catch (const tf2::TransformException&) {
      continue;  // not yet: its position is unknown (RSS reports are dropped, counted)
    }
    const double t = ts.header.stamp.toSec();
    std::lock_guard<std::mutex> lock(sampler_mutex_);
    auto it = last_tf_sample_.find(r.radio_id);
    if (it != last_tf_sample_.end() && it->second >= t) continue;
    last_tf_sample_[r.radio_id] = t;
    sampler_.tracks().addSample(r.radio_id, {t, toIsometry(ts.transform) * r.antenna_offset_m});
    sampler_.tracks().prune(t - 60.0);
  }
}

void PropemlNode::addSample(Sample& s) {
  auto f = extractor_.compute(map_, s.tx, s.rx);
  if (!f) {
    ++rss_degenerate_;
    return;
  }
  s.features = f.value();
  learner_->addSample(s);
}

void PropemlNode::onRss(const propeml::RssMeasurement::ConstPtr& msg) {
  ++rss_received_;
  RssRecord row;
  row.t_s = msg->header.stamp.isZero() ? ros::Time::now().toSec() : msg->header.stamp.toSec();
  row.tx_id = msg->tx_id;
  row.rx_id = msg->rx_id;
  row.rss_dbm = msg->rss_dbm;
  if (!std::isfinite(row.rss_dbm) || row.rss_dbm < -200.0 || row.rss_dbm > 50.0) {
    ++rss_degenerate_;
    ROS_WARN_THROTTLE(10.0, "propeml: RSS report %s -> %s with rss_dbm %f ignored", row.tx_id.c_str(),
                      row.rx_id.c_str(), double(msg->rss_dbm));
    return;
  }
  Sample s;
  LinkSampler::Outcome outcome;
  {
    std::lock_guard<std::mutex> lock(sampler_mutex_);
    outcome = sampler_.onReport(row, s);
  }
  switch (outcome) {
    case LinkSampler::Outcome::kSample:
      addSample(s);
      break;
    case LinkSampler::Outcome::kUnknownRadio:
      ++rss_unknown_radio_;
      ROS_WARN_THROTTLE(10.0, "propeml: RSS report of an unknown radio (%s -> %s) ignored", row.tx_id.c_str(),
                        row.rx_id.c_str());
      break;
    case LinkSampler::Outcome::kSameRadio:
      ++rss_degenerate_;
      break;
    case LinkSampler::Outcome::kOutlier:
    case LinkSampler::Outcome::kUnknownPosition:
      ++rss_unknown_position_;
      break;
  }
}

void PropemlNode::onRelay(const propeml::RelayAnnouncement::ConstPtr& msg) {
  RadioKind kind;
  if (msg->kind == "relay" || msg->kind.empty()) {
    kind = RadioKind::kRelay;
  } else if (msg->kind == "base") {
    kind = RadioKind::kBase;
  } else {
    ROS_ERROR("propeml: relay announcement of %s with kind '%s' (not relay or base) ignored", msg->radio_id.c_str(),
              msg->kind.c_str());
    return;
  }
  Eigen::Vector3d p(msg->position.x, msg->position.y, msg->position.z);
  if (!msg->header.frame_id.empty() && msg->header.frame_id != params_.map_frame) {
    try {
      const auto ts = tf_buffer_.lookupTransform(params_.map_frame, msg->header.frame_id, ros::Time(0));
      p = toIsometry(ts.transform) * p;
    } catch (const tf2::TransformException& e) {
      ROS_ERROR("propeml: relay announcement of %s in frame %s ignored: %s", msg->radio_id.c_str(),
                msg->header.frame_id.c_str(), e.what());
      return;
    }
  }
  const double power = msg->tx_power_dbm;
  if (msg->radio_id.empty() || !map_.keys().addressable(p) || !(power >= -30.0 && power <= 40.0)) {
    ROS_ERROR("propeml: relay announcement '%s' at (%f, %f, %f), %f dBm ignored: needs an id, a position inside the "
              "map and a power in [-30, 40] dBm",
              msg->radio_id.c_str(), p.x(), p.y(), p.z(), power);
    return;
  }
  std::lock_guard<std::mutex> lock(sampler_mutex_);
  const Radio* existing = sampler_.radio(msg->radio_id);
  if (existing && existing->kind == RadioKind::kRobot) {
    ROS_ERROR("propeml: relay announcement '%s' ignored: that id is a robot's radio", msg->radio_id.c_str());
    return;
  }
  sampler_.setRadio({msg->radio_id, kind, power});
  const double t = msg->header.stamp.isZero() ? ros::Time::now().toSec() : msg->header.stamp.toSec();
  sampler_.tracks().addSample(msg->radio_id, {t, p});
  ROS_INFO("propeml: %s %s at (%.2f, %.2f, %.2f), %.1f dBm", kind == RadioKind::kBase ? "base" : "relay",
           msg->radio_id.c_str(), p.x(), p.y(), p.z(), power);
}

void PropemlNode::onAugmentTimer(const ros::TimerEvent&) {
  const double t = ros::Time::now().toSec();
  std::vector<Sample> due;
  {
    std::lock_guard<std::mutex> lock(sampler_mutex_);
    due = sampler_.tick(t);
  }
  for (Sample& s : due) addSample(s);
}

void PropemlNode::onStatusTimer(const ros::TimerEvent&) {
  propeml::NodeStatus st;
  st.header.stamp = ros::Time::now();
  st.scans_received = scans_received_;
  st.scans_integrated = scans_integrated_;
  st.scans_dropped_no_transform = scans_no_tf_;
  st.scans_dropped_queue_full = scans_queue_full_;
  st.scans_dropped_bad = scans_bad_;
  st.points_integrated = points_integrated_;
  st.integration_lag_s = lag_s_;
  st.integration_lag_max_s = lag_max_s_;
  st.rss_received = rss_received_;
  st.samples_measured = learner_->numMeasured();
  st.samples_augmented = learner_->numAugmented();
  st.rss_dropped_unknown_radio = rss_unknown_radio_;
  st.rss_dropped_unknown_position = rss_unknown_position_;
  st.rss_dropped_degenerate = rss_degenerate_;
  st.updates = learner_->numUpdates();
  st.signal_map_refreshes = signal_refreshes_;
  {
    std::lock_guard<std::mutex> lock(signal_mutex_);
    if (signal_map_) {
      st.signal_map_cells = std::uint32_t(signal_map_->cells.size());
      st.signal_map_radios = std::uint32_t(signal_map_->radios.size());
      st.signal_map_compute_s = signal_map_->compute_s;
    }
  }
  st.map_known_voxels = map_.numKnownVoxels();
  {
    std::lock_guard<std::mutex> lock(sampler_mutex_);
    st.radios_known = std::uint32_t(sampler_.radios().size());
    std::uint32_t with_pose = 0;
    for (std::size_t i = 0; i < params_.robots.size(); ++i) {
      if (!pose_buffers_[i].poses.empty() || last_tf_sample_.count(params_.robots[i].radio_id)) ++with_pose;
    }
    st.robots_with_pose = with_pose;
  }
  status_pub_.publish(st);
}

// --------------------------------------------------------------------------
// Integration

bool PropemlNode::cloudTransform(const PendingCloud& pc, Eigen::Isometry3d& T, std::string& why) {
  const RobotParams& r = params_.robots[pc.robot];
  const std::string& frame = pc.cloud->header.frame_id;
  const ros::Time stamp = pc.cloud->header.stamp;
  try {
    if (r.pose_source == PoseSource::kTf) {
      T = toIsometry(tf_buffer_.lookupTransform(params_.map_frame, frame, stamp).transform);
      return true;
    }
    Eigen::Isometry3d robot_T;
    {
      std::lock_guard<std::mutex> lock(sampler_mutex_);
      if (!pose_buffers_[pc.robot].at(stamp.toSec(), robot_T)) {
        why = "no pose of robot " + r.id + " around the cloud's stamp";
        return false;
      }
    }
    Eigen::Isometry3d extrinsic = Eigen::Isometry3d::Identity();
    if (frame != r.frame && !frame.empty()) {
      extrinsic = toIsometry(tf_buffer_.lookupTransform(r.frame, frame, ros::Time(0)).transform);
    }
    T = robot_T * extrinsic;
    return true;
  } catch (const tf2::TransformException& e) {
    why = e.what();
    return false;
  }
}

void PropemlNode::integrationLoop() {
  bool idle = true;  // the last pass found no cloud ready
  while (true) {
    PendingCloud pc;
    Eigen::Isometry3d T;
    bool ready = false;
    {
      std::unique_lock<std::mutex> lock(queue_mutex_);
      // Wait only when there is nothing to do: for a new cloud, or (clouds
      // waiting for their transform) at most 5 ms before looking again.
      if (idle) queue_cv_.wait_for(lock, std::chrono::milliseconds(5));
      {
        std::lock_guard<std::mutex> wl(worker_mutex_);
        if (stop_) return;
      }
      const ros::Time now = ros::Time::now();
      for (auto it = queue_.begin(); it != queue_.end();) {
        std::string why;
        if (cloudTransform(*it, T, why)) {
          pc = *it;
          queue_.erase(it);
          ready = true;
          break;
        }
        if ((now - it->arrived).toSec() > params_.transform_timeout_s) {
          ++scans_no_tf_;
          ROS_WARN_THROTTLE(5.0, "propeml: cloud of robot %s (frame %s) dropped: no transform to %s within %.2f s: %s",
                            params_.robots[it->robot].id.c_str(), it->cloud->header.frame_id.c_str(),
                            params_.map_frame.c_str(), params_.transform_timeout_s, why.c_str());
          it = queue_.erase(it);
        } else {
          ++it;
        }
      }
    }
    idle = !ready;
    if (!ready) continue;
    auto pts = cloudToPoints(*pc.cloud, T);
    if (!pts) {
      ++scans_bad_;
      ROS_WARN_THROTTLE(5.0, "propeml: malformed cloud of robot %s dropped: %s",
                        params_.robots[pc.robot].id.c_str(), pts.error().c_str());
      continue;
    }
    auto res = map_.insertScan(T.translation(), pts.value());
    if (!res) {
      ++scans_bad_;
      ROS_WARN_THROTTLE(5.0, "propeml: cloud of robot %s dropped: %s", params_.robots[pc.robot].id.c_str(),
                        res.error().c_str());
      continue;
    }
    ++scans_integrated_;
    points_integrated_ += res->points_used;
    const double lag = (ros::Time::now() - pc.cloud->header.stamp).toSec();
    lag_s_ = lag;
    atomicMax(lag_max_s_, lag);
  }
}

// --------------------------------------------------------------------------
// Learning

void PropemlNode::learningLoop() {
  while (true) {
    {
      std::unique_lock<std::mutex> lock(worker_mutex_);
      worker_cv_.wait(lock, [this] { return stop_ || learn_due_; });
      if (stop_) return;
      learn_due_ = false;
    }
    const UpdateReport rep = learner_->update();
    if (!rep.ran) continue;
    const std::string& dm = params_.learning.default_model;
    auto ps = rep.period_scores.find(dm);
    auto pl = rep.period_scores.find("simple_path_loss");
    std::ostringstream os;
    os << "propeml: update " << learner_->numUpdates() << " at mission time "
       << fmt(ros::Time::now().toSec() - params_.mission_time_offset_s, 1) << " s (" << rep.recent << " recent / " << rep.all
       << " samples, " << fmt(rep.train_s, 2) << " s)";
    if (ps != rep.period_scores.end() && ps->second.n > 0) {
      os << "; online MAE of the last period: " << dm << " " << fmt(ps->second.mae_db) << " dB";
      if (pl != rep.period_scores.end() && dm != "simple_path_loss") {
        os << ", simple_path_loss " << fmt(pl->second.mae_db) << " dB";
      }
      os << " (n=" << ps->second.n << ")";
    }
    if (!rep.kept.empty()) {
      os << "; not applied (no better on the newest samples):";
      for (const std::string& m : rep.kept) os << " " << m;
    }
    ROS_INFO_STREAM(os.str());
    for (const std::string& e : rep.errors) ROS_WARN_STREAM("propeml: update kept the previous model: " << e);
    publishEnvironment();
    logMinuteScores(false);
  }
}

void PropemlNode::logMinuteScores(bool all) {
  const auto minutes = learner_->minuteScores();
  // the last minute may still be filling up: only with `all`
  const std::size_t complete = all ? minutes.size() : (minutes.empty() ? 0 : minutes.size() - 1);
  const std::string& dm = params_.learning.default_model;
  for (std::size_t i = minutes_logged_; i < complete; ++i) {
    const auto& m = minutes[i];
    auto d = m.scores.find(dm);
    auto l = m.scores.find("simple_path_loss");
    if (d == m.scores.end()) continue;
    info("propeml: online MAE minute " + std::to_string(m.minute) + ": " + dm + " " + fmt(d->second.mae_db) +
         " dB, simple_path_loss " + fmt(l != m.scores.end() ? l->second.mae_db : std::nan("")) + " dB (n=" +
         std::to_string(d->second.n) + ")");
  }
  minutes_logged_ = std::max(minutes_logged_, complete);
}

void PropemlNode::publishEnvironment() {
  const auto models = learner_->models();
  propeml::EnvironmentEstimate env;
  env.header.stamp = ros::Time::now();
  env.header.frame_id = params_.map_frame;
  auto param = [&models](const std::string& model, const std::string& name) {
    const PathLossModel* m = models->find(model);
    if (!m) return std::nan("");
    const auto p = m->parameters();
    auto it = p.find(name);
    return it == p.end() ? std::nan("") : it->second;
  };
  env.eta_los = param("visibility", "eta_los");
  env.eta_nlos = param("visibility", "eta_nlos");
  env.eta = param("simple_path_loss", "eta");
  env.shadowing_db_per_m = param("shadowing_heuristic", "alpha_db_per_m");
  env.samples_measured = std::uint32_t(learner_->numMeasured());
  env.samples_augmented = std::uint32_t(learner_->numAugmented());
  env.samples_total = env.samples_measured + env.samples_augmented;
  env.updates = std::uint32_t(learner_->numUpdates());
  env.default_model = params_.learning.default_model;
  const auto total = learner_->totalScores();
  auto it = total.find(params_.learning.default_model);
  env.online_mae_total_db = it != total.end() ? it->second.mae_db : std::nan("");
  const auto minutes = learner_->minuteScores();
  env.online_mae_db = std::nan("");
  if (!minutes.empty()) {
    auto d = minutes.back().scores.find(params_.learning.default_model);
    if (d != minutes.back().scores.end()) env.online_mae_db = d->second.mae_db;
  }
  for (const auto& m : models->models()) {
    for (const auto& [name, v] : m->parameters()) {
      env.parameter_names.push_back(m->name() + "." + name);
      env.parameter_values.push_back(v);
    }
  }
  env_pub_.publish(env);
}

// --------------------------------------------------------------------------
// Signal map

std::vector<StaticRadio> PropemlNode::staticRadios() {
  std::vector<StaticRadio> out;
  std::lock_guard<std::mutex> lock(sampler_mutex_);
  for (const Radio& r : sampler_.radios()) {
    if (!r.isStatic()) continue;
    // the latest announced position, even one stamped a little ahead of now
    const RadioPosition p = sampler_.tracks().at(r.id, std::numeric_limits<double>::max());
    if (p.known()) out.push_back({r.id, p.position, r.tx_power_dbm});
  }
  return out;
}

void PropemlNode::signalMapLoop() {
  while (true) {
    {
      std::unique_lock<std::mutex> lock(worker_mutex_);
      worker_cv_.wait(lock, [this] { return stop_ || signal_due_; });
      if (stop_) return;
      signal_due_ = false;
    }
    const std::vector<StaticRadio> radios = staticRadios();
    if (radios.empty() || map_.numKnownVoxels() == 0) continue;
    const auto models = learner_->models();
    const PathLossModel* model = models->find(params_.learning.default_model);
    auto m = computeSignalMap(map_, extractor_, *model, radios, params_.signal_map);
    if (!m) {
      ROS_WARN_THROTTLE(30.0, "propeml: signal map not computed: %s", m.error().c_str());
      continue;
    }
    auto shared = std::make_shared<const SignalMap>(std::move(m.value()));
    {
      std::lock_guard<std::mutex> lock(signal_mutex_);
      signal_map_ = shared;
    }
    ++signal_refreshes_;
    publishSignalMap(*shared);
    ROS_DEBUG("propeml: signal map of %zu cells x %zu radios in %.3f s", shared->cells.size(), radios.size(),
              shared->compute_s);
  }
}

void PropemlNode::publishSignalMap(const SignalMap& m) {
  const ros::Time now = ros::Time::now();
  sensor_msgs::PointCloud2 cloud = signalMapToCloud(m, params_.top_view, params_.map_frame);
  cloud.header.stamp = now;
  signal_cloud_pub_.publish(cloud);

  const TopViewParams& tv = params_.top_view;
  visualization_msgs::MarkerArray arr;
  visualization_msgs::Marker base;
  base.header.frame_id = params_.map_frame;
  base.header.stamp = now;
  base.pose.orientation.w = 1.0;
  base.action = visualization_msgs::Marker::ADD;

  // cells: with a link (opaque) and without (faint)
  for (int connected = 1; connected >= 0; --connected) {
    visualization_msgs::Marker c = base;
    c.ns = connected ? "rss_link" : "rss_no_link";
    c.id = 0;
    c.type = visualization_msgs::Marker::CUBE_LIST;
    c.scale.x = c.scale.y = m.resolution_m * 0.95;
    c.scale.z = 0.1;
    for (const SignalCell& cell : m.cells) {
      if (cell.connected != bool(connected)) continue;
      geometry_msgs::Point p;
      p.x = cell.position.x();
      p.y = cell.position.y();
      p.z = cell.position.z();
      c.points.push_back(p);
      c.colors.push_back(colour(rssColor(cell.rss_dbm, tv.rss_min_dbm, tv.rss_max_dbm), connected ? 0.9f : 0.3f));
    }
    if (c.points.empty()) c.action = visualization_msgs::Marker::DELETE;
    arr.markers.push_back(c);
  }
  // legend: a colour bar beside the map with dBm labels
  Eigen::AlignedBox3d box = map_.knownBounds();
  if (box.isEmpty()) box.extend(Eigen::Vector3d::Zero());
  // at the cells' height: a top-down view cut below the ceiling still shows it
  double z0 = box.min().z();
  if (!m.cells.empty()) {
    z0 = m.cells.front().position.z();
    for (const SignalCell& c : m.cells) z0 = std::min(z0, c.position.z());
  }
  const double x0 = box.max().x() + 3.0, y0 = box.min().y();
  const double bar_len = std::max(10.0, 0.5 * (box.max().y() - box.min().y()));
  const int steps = 20;
  visualization_msgs::Marker bar = base;
  bar.ns = "legend";
  bar.id = 0;
  bar.type = visualization_msgs::Marker::CUBE_LIST;
  bar.scale.x = 1.0;
  bar.scale.y = bar_len / steps;
  bar.scale.z = 0.1;
  for (int i = 0; i < steps; ++i) {
    const double rss = tv.rss_min_dbm + (tv.rss_max_dbm - tv.rss_min_dbm) * (i + 0.5) / steps;
    geometry_msgs::Point p;
    p.x = x0;
    p.y = y0 + bar_len * (i + 0.5) / steps;
    p.z = z0;
    bar.points.push_back(p);
    bar.colors.push_back(colour(rssColor(rss, tv.rss_min_dbm, tv.rss_max_dbm), 1.0f));
  }
  arr.markers.push_back(bar);
  for (int i = 0; i <= 4; ++i) {
    visualization_msgs::Marker t = base;
    t.ns = "legend";
    t.id = 1 + i;
    t.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
    t.pose.position.x = x0 + 2.5;
    t.pose.position.y = y0 + bar_len * i / 4.0;
    t.pose.position.z = z0;
    t.scale.z = 1.0;
    t.color.r = t.color.g = t.color.b = t.color.a = 1.0f;
    t.text = fmt(tv.rss_min_dbm + (tv.rss_max_dbm - tv.rss_min_dbm) * i / 4.0, 0) + " dBm";
    arr.markers.push_back(t);
  }
  {
    visualization_msgs::Marker t = base;
    t.ns = "legend";
    t.id = 10;
    t.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
    t.pose.position.x = x0;
    t.pose.position.y = y0 + bar_len + 2.0;
    t.pose.position.z = z0;
    t.scale.z = 1.2;
    t.color.r = t.color.g = t.color.b = t.color.a = 1.0f;
    t.text = "predicted RSS (" + params_.learning.default_model + "), link >= " +
             fmt(m.connectivity_threshold_dbm, 0) + " dBm";
    arr.markers.push_back(t);
  }
  // radios
  for (std::size_t i = 0; i < m.radios.size(); ++i) {
    visualization_msgs::Marker s = base;
    s.ns = "radios";
    s.id = int(2 * i);
    s.type = visualization_msgs::Marker::SPHERE;
    s.pose.position.x = m.radios[i].position.x();
    s.pose.position.y = m.radios[i].position.y();
    s.pose.position.z = m.radios[i].position.z();
    s.scale.x = s.scale.y = s.scale.z = 0.8;
    s.color.r = 1.0f;
    s.color.g = 0.2f;
    s.color.b = 1.0f;
    s.color.a = 1.0f;
    arr.markers.push_back(s);
    visualization_msgs::Marker t = s;
    t.id = int(2 * i + 1);
    t.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
    t.pose.position.y += 1.0;  // beside the sphere, readable from above
    t.pose.position.z += 1.2;
    t.scale.x = t.scale.y = 0.0;
    t.scale.z = 1.0;
    t.color.r = t.color.g = t.color.b = 1.0f;
    t.text = m.radios[i].id + " (" + fmt(m.radios[i].tx_power_dbm, 0) + " dBm)";
    arr.markers.push_back(t);
  }
  signal_markers_pub_.publish(arr);

  // the map's occupied voxels, grey by height
  visualization_msgs::MarkerArray map_arr;
  visualization_msgs::Marker occ = base;
  occ.ns = "occupied";
  occ.id = 0;
  occ.type = visualization_msgs::Marker::CUBE_LIST;
  occ.scale.x = occ.scale.y = occ.scale.z = map_.resolution();
  {
    const KeyCoder& k = map_.keys();
    octomap::OcTreeKey lo, hi;
    if (k.keyOf(box.min(), lo) && k.keyOf(box.max(), hi)) {
      const double zr = std::max(1e-6, box.max().z() - box.min().z());
      constexpr std::size_t kMaxVoxels = 300000;
      for (unsigned x = lo[0]; x <= hi[0] && occ.points.size() < kMaxVoxels; ++x) {
        MapReadView view = map_.read();  // one slice at a time: integration is not held up
        for (unsigned y = lo[1]; y <= hi[1]; ++y) {
          for (unsigned z = lo[2]; z <= hi[2]; ++z) {
            const octomap::OcTreeKey key(x, y, z);
            if (view.classAt(key) != VoxelClass::kOccupied) continue;
            const Eigen::Vector3d c = k.centre(key);
            geometry_msgs::Point p;
            p.x = c.x();
            p.y = c.y();
            p.z = c.z();
            occ.points.push_back(p);
            const float g = float(0.35 + 0.5 * (c.z() - box.min().z()) / zr);
            std_msgs::ColorRGBA col;
            col.r = col.g = col.b = g;
            col.a = 1.0f;
            occ.colors.push_back(col);
          }
        }
      }
    }
  }
  map_arr.markers.push_back(occ);
  map_markers_pub_.publish(map_arr);
}

// --------------------------------------------------------------------------
// Services

namespace {
/// Runs a service handler; an exception (a bug) becomes an error response
/// and a log line instead of a failed call.
template <typename Res, typename F>
bool guarded(const char* service, Res& res, F&& handler) {
  try {
    return handler();
  } catch (const std::exception& e) {
    ROS_ERROR("propeml: %s failed: %s", service, e.what());
    res.success = false;
    res.message = std::string("internal error: ") + e.what();
    return true;
  }
}

/// "" if p is usable as a query end, else why not.
std::string checkEnd(const char* name, const geometry_msgs::Point& p, const OccupancyMap& map, double margin_m) {
  const Eigen::Vector3d v = toEigen(p);
  if (!v.allFinite()) return std::string(name) + " is not finite";
  const Eigen::AlignedBox3d box = map.knownBounds();
  if (!box.isEmpty() && box.exteriorDistance(v) > margin_m) {
    return std::string(name) + " (" + fmt(v.x()) + ", " + fmt(v.y()) + ", " + fmt(v.z()) + ") is " +
           fmt(box.exteriorDistance(v), 1) + " m outside the mapped space (query_margin_m " + fmt(margin_m, 1) +
           "): wrong frame or coordinates?";
  }
  return "";
}
}  // namespace

bool PropemlNode::getLinkFeatures(propeml::GetLinkFeatures::Request& req, propeml::GetLinkFeatures::Response& res) {
  return guarded("getLinkFeatures", res, [&] { return getLinkFeaturesImpl(req, res); });
}

bool PropemlNode::getLinkFeaturesImpl(propeml::GetLinkFeatures::Request& req, propeml::GetLinkFeatures::Response& res) {
  std::string why = checkEnd("tx", req.tx, map_, params_.query_margin_m);
  if (why.empty()) why = checkEnd("rx", req.rx, map_, params_.query_margin_m);
  if (!why.empty()) {
    res.success = false;
    res.message = why;
    return true;
  }
  auto f = extractor_.compute(map_, toEigen(req.tx), toEigen(req.rx));
  res.success = f.ok();
  res.message = f.error();
  if (f) res.features = toMsg(f.value());
  return true;
}

bool PropemlNode::predictRss(propeml::PredictRss::Request& req, propeml::PredictRss::Response& res) {
  return guarded("predictRss", res, [&] { return predictRssImpl(req, res); });
}

bool PropemlNode::predictRssImpl(propeml::PredictRss::Request& req, propeml::PredictRss::Response& res) {
  res.success = false;
  std::string why = checkEnd("tx", req.tx, map_, params_.query_margin_m);
  if (why.empty()) why = checkEnd("rx", req.rx, map_, params_.query_margin_m);
  if (why.empty() && !(req.tx_power_dbm >= -100.0 && req.tx_power_dbm <= 100.0)) {
    why = "tx_power_dbm " + std::to_string(req.tx_power_dbm) + " is not in [-100, 100] dBm";
  }
  const auto models = learner_->models();
  const std::string name = req.model.empty() ? params_.learning.default_model : req.model;
  const PathLossModel* model = models->find(name);
  if (why.empty() && !model) {
    why = "unknown model '" + name + "'; models:";
    for (const auto& n : modelNames()) why += " " + n;
  }
  if (!why.empty()) {
    res.message = why;
    return true;
  }
  auto f = extractor_.compute(map_, toEigen(req.tx), toEigen(req.rx));
  if (!f) {
    res.message = f.error();
    return true;
  }
  res.success = true;
  res.model = name;
  res.features = toMsg(f.value());
  res.path_loss_db = model->predict(f.value());
  res.rss_dbm = req.tx_power_dbm - res.path_loss_db;
  for (const auto& m : models->models()) {
    propeml::ModelPrediction p;
    p.model = m->name();
    p.fitted = m->fitted();
    p.path_loss_db = m->predict(f.value());
    p.rss_dbm = req.tx_power_dbm - p.path_loss_db;
    res.predictions.push_back(p);
  }
  return true;
}

bool PropemlNode::saveModels(propeml::SaveModels::Request& req, propeml::SaveModels::Response& res) {
  return guarded("saveModels", res, [&] { return saveModelsImpl(req, res); });
}

bool PropemlNode::saveModelsImpl(propeml::SaveModels::Request& req, propeml::SaveModels::Response& res) {
  res.message = learner_->save(req.directory);
  res.success = res.message.empty();
  if (res.success) ROS_INFO("propeml: models saved to %s", req.directory.c_str());
  return true;
}

bool PropemlNode::loadModels(propeml::LoadModels::Request& req, propeml::LoadModels::Response& res) {
  return guarded("loadModels", res, [&] { return loadModelsImpl(req, res); });
}

bool PropemlNode::loadModelsImpl(propeml::LoadModels::Request& req, propeml::LoadModels::Response& res) {
  res.message = learner_->load(req.directory);
  res.success = res.message.empty();
  if (res.success) {
    ROS_INFO("propeml: models loaded from %s", req.directory.c_str());
    publishEnvironment();
  }
  return true;
}

bool PropemlNode::saveSignalMap(propeml::SaveSignalMap::Request& req, propeml::SaveSignalMap::Response& res) {
  return guarded("saveSignalMap", res, [&] { return saveSignalMapImpl(req, res); });
}

bool PropemlNode::saveSignalMapImpl(propeml::SaveSignalMap::Request& req, propeml::SaveSignalMap::Response& res) {
  std::shared_ptr<const SignalMap> m;
  {
    std::lock_guard<std::mutex> lock(signal_mutex_);
    m = signal_map_;
  }
  res.success = false;
  if (!m) {
    res.message = "no signal map yet (it needs a static radio and a map; refresh every " +
                  fmt(params_.signal_map.refresh_period_s, 1) + " s)";
    return true;
  }
  std::string err;
  if (!req.png_path.empty()) err = writeTopViewPng(req.png_path, map_, *m, params_.top_view);
  if (err.empty() && !req.csv_path.empty()) err = writeSignalMapCsv(req.csv_path, *m);
  res.success = err.empty();
  res.message = err.empty() ? std::to_string(m->cells.size()) + " cells, " + std::to_string(m->radios.size()) +
                                  " radios, computed in " + fmt(m->compute_s, 3) + " s"
                            : err;
  return true;
}

}  // namespace propeml
