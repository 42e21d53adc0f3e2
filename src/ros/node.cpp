#include "propeml/ros/node.h"

#include <propeml/NodeStatus.h>

#include <algorithm>

#include "log_util.h"

namespace propeml {

PropemlNode::PropemlNode(ros::NodeHandle nh, ros::NodeHandle pnh, const NodeParams& params)
    : nh_(nh),
      pnh_(pnh),
      ctx_(params),
      integrator_(ctx_),
      learning_(ctx_, pnh_),
      signal_map_(ctx_, pnh_),
      services_(ctx_, pnh_, [this] { learning_.publishEnvironment(); }),
      connectivity_(ctx_, pnh_),
      inputs_(ctx_, nh_, integrator_),
      keyed_inputs_(ctx_, nh_, integrator_),
      updater_(nh_, pnh_) {
  const NodeParams& p = ctx_.params;
  start_s_ = ros::Time::now().toSec();
  time_jump_.observe(start_s_);
  updater_.setHardwareID("propeml");
  updater_.add("integration", this, &PropemlNode::diagIntegration);
  updater_.add("learning", this, &PropemlNode::diagLearning);
  updater_.add("signal map", this, &PropemlNode::diagSignalMap);
  tf_static_sub_ = nh_.subscribe("/tf_static", 100, &PropemlNode::onTfStatic, this);
  time_jump_timer_ = nh_.createWallTimer(ros::WallDuration(0.05), [this](const ros::WallTimerEvent&) { checkTimeJump(); });
  ROS_INFO_STREAM("propeml: models " << (p.learning.models_directory.empty()
                                             ? std::string("untrained (log-distance prior)")
                                             : "from " + p.learning.models_directory)
                                     << ", default " << p.learning.default_model);
  status_pub_ = pnh_.advertise<propeml::NodeStatus>("status", 10);
  timers_.push_back(nh_.createTimer(ros::Duration(1.0 / p.status_hz), &PropemlNode::onStatusTimer, this));
  // Online updates follow the learner's schedule in sample time (that of
  // propeml_eval --online): a sample passing an update boundary makes one
  // due; this timer, when the samples stopped (OnlineLearner::tick).
  ctx_.on_update_due = [this] { learning_.trigger(); };
  ctx_.on_static_radio = [this] { signal_map_.trigger(); };  // (triggers coalesce: one refresh after a burst)
  timers_.push_back(nh_.createTimer(ros::Duration(1.0), [this](const ros::TimerEvent&) {
    if (ctx_.learner->tick(ros::Time::now().toSec())) learning_.trigger();
  }));
  timers_.push_back(nh_.createTimer(ros::Duration(p.signal_map.refresh_period_s),
                                    [this](const ros::TimerEvent&) { signal_map_.trigger(); }));
  integrator_.start();
  learning_.start();
  signal_map_.start();
  connectivity_.start();
  ROS_INFO_STREAM("propeml: " << p.robots.size() << " robot(s), " << p.static_radios.size()
                              << " static radio(s) from the parameters, map resolution " << p.map.resolution_m
                              << " m, frame " << p.map_frame);
}

PropemlNode::~PropemlNode() { stopEverything(); }

void PropemlNode::stopEverything() {
  if (stopped_) return;
  stopped_ = true;
  time_jump_timer_.stop();
  tf_static_sub_.shutdown();
  for (auto& t : timers_) t.stop();
  inputs_.shutdown();
  keyed_inputs_.shutdown();
  integrator_.stop();
  learning_.stop();
  signal_map_.stop();
  connectivity_.stop();
}

void PropemlNode::shutdown() {
  stopEverything();
  const NodeParams& p = ctx_.params;
  const NodeCounters& c = ctx_.counters;
  learning_.logScores(true);
  if (!p.on_shutdown.models_directory.empty()) {
    const Expected<void> saved = ctx_.learner->save(p.on_shutdown.models_directory);
    if (saved) {
      info("propeml: models saved to " + p.on_shutdown.models_directory);
    } else {
      error("propeml: models not saved: " + saved.error());
    }
  }
  const std::shared_ptr<const SignalMap> m = ctx_.signalMap();
  if (m) {
    info("propeml: last signal map: " + std::to_string(m->cells.size()) + " cells x " +
         std::to_string(m->radios.size()) + " radios (" + std::to_string(m->links) + " links) in " +
         fmt(m->compute_s, 3) + " s; " + std::to_string(c.signal_refreshes.load()) + " refreshes");
  }
  info("propeml: scans integrated " + std::to_string(c.scans_integrated.load()) + " of " +
       std::to_string(c.scans_received.load()) + " received (dropped: " + std::to_string(c.scans_no_tf.load()) +
       " no transform, " + std::to_string(c.scans_queue_full.load()) + " queue full, " +
       std::to_string(c.scans_bad.load()) + " malformed, " + std::to_string(c.scans_bad_stamp.load()) +
       " bad stamp); integration lag max " + fmt(c.lag_max_s.load(), 3) + " s");
  if (!m && (!p.on_shutdown.top_view_png.empty() || !p.on_shutdown.signal_map_csv.empty())) {
    error("propeml: no signal map to write (none computed: no static radio or no map)");
  } else if (m) {
    if (!p.on_shutdown.top_view_png.empty()) {
      const Expected<void> written = writeTopViewPng(p.on_shutdown.top_view_png, ctx_.map, *m, p.top_view);
      if (written) {
        info("propeml: signal map top view written to " + p.on_shutdown.top_view_png + " (" +
             std::to_string(m->cells.size()) + " cells, " + std::to_string(m->radios.size()) + " radios)");
      } else {
        error("propeml: top view not written: " + written.error());
      }
    }
    if (!p.on_shutdown.signal_map_csv.empty()) {
      const Expected<void> written = writeSignalMapCsv(p.on_shutdown.signal_map_csv, *m);
      if (!written) error("propeml: signal map CSV not written: " + written.error());
    }
  }
}

void PropemlNode::onStatusTimer(const ros::TimerEvent&) {
  const NodeCounters& c = ctx_.counters;
  propeml::NodeStatus st;
  st.header.stamp = ros::Time::now();
  st.scans_received = c.scans_received;
  st.scans_integrated = c.scans_integrated;
  st.scans_dropped_no_transform = c.scans_no_tf;
  st.scans_dropped_queue_full = c.scans_queue_full;
  st.scans_dropped_bad = c.scans_bad;
  st.scans_dropped_bad_stamp = c.scans_bad_stamp;
  st.points_integrated = c.points_integrated;
  st.integration_lag_s = c.lag_s;
  st.integration_lag_max_s = c.lag_max_s;
  st.rss_received = c.rss_received;
  st.samples_measured = ctx_.learner->numMeasured();
  st.samples_augmented = ctx_.learner->numAugmented();
  st.rss_dropped_unknown_radio = c.rss_unknown_radio;
  st.rss_dropped_unknown_position = c.rss_unknown_position;
  st.rss_dropped_degenerate = c.rss_degenerate;
  st.rss_dropped_bad_stamp = c.rss_bad_stamp;
  st.updates = ctx_.learner->numUpdates();
  st.signal_map_refreshes = c.signal_refreshes;
  if (const auto m = ctx_.signalMap()) {
    st.signal_map_cells = std::uint32_t(m->cells.size());
    st.signal_map_radios = std::uint32_t(m->radios.size());
    st.signal_map_compute_s = m->compute_s;
    st.signal_map_links = m->links;
    st.signal_map_links_reused = m->links_reused;
    st.signal_map_predictions_reused = m->predictions_reused;
    st.signal_map_means_reused = m->means_reused;
    st.signal_map_novelties_reused = m->novelties_reused;
    st.signal_map_novelties_updated = m->novelties_updated;
    st.signal_map_blocks_changed = std::uint32_t(m->blocks_changed);
    st.signal_map_sub_blocks_changed = std::uint32_t(m->sub_blocks_changed);
  }
  st.map_known_voxels = ctx_.map.numKnownVoxels();
  st.relays_refused = c.relays_refused;
  st.relays_moved = c.relays_moved;
  st.poses_refused = c.poses_refused;
  st.poses_out_of_order = c.poses_out_of_order;
  st.transforms_refused = c.transforms_refused;
  st.time_jumps = time_jumps_;
  st.keyed_scans_received = c.keyed_received;
  st.keyed_scans_integrated = c.keyed_integrated;
  st.keyed_scans_refused = c.keyed_refused;
  st.keyed_scans_dropped_queue_full = c.keyed_queue_full;
  st.pose_updates_received = c.pose_updates_received;
  st.pose_updates_applied = c.pose_updates_applied;
  st.pose_updates_refused = c.pose_updates_refused;
  st.keyframes_moved = c.keyframes_moved;
  st.keyframes_frozen = c.keyframes_frozen;
  st.sample_refreshes = c.sample_refreshes;
  st.samples_replaced = c.samples_replaced;
  st.samples_refeaturised = c.samples_refeaturised;
  st.samples_refresh_pending = ctx_.refreshPending();
  if (ctx_.scans) {
    const ScanStoreStats ss = ctx_.scans->stats();
    st.stored_scans = ss.keyed_scans + ss.fixed_scans;
    st.stored_scans_evicted = ss.evicted_scans;
    st.stored_scans_mb = double(ss.bytes) / 1e6;
  }
  {
    std::lock_guard<std::mutex> lock(ctx_.sampler_mutex);
    st.radios_known = std::uint32_t(ctx_.sampler.radios().size());
    std::uint32_t with_pose = 0;
    for (const RobotParams& r : ctx_.params.robots) with_pose += ctx_.last_pose_t.count(r.radio_id) ? 1 : 0;
    st.robots_with_pose = with_pose;
  }
  status_pub_.publish(st);
  checkTimeJump();
  updater_.update();  // at most once per ~diagnostic_period (1 s)
}

void PropemlNode::onTfStatic(const tf2_msgs::TFMessage::ConstPtr& msg) {
  std::lock_guard<std::mutex> lock(static_mutex_);
  for (const auto& t : msg->transforms) static_tfs_[t.child_frame_id] = t;
}

void PropemlNode::checkTimeJump() {
  double from = 0.0;
  if (!time_jump_.observe([] { return ros::Time::now().toSec(); }, &from)) return;
  const double to = ros::Time::now().toSec();
  // tf2's listener clears its buffer too when the next /tf message comes; clearing
  // here as well covers the pose/odometry robots, and the static transforms stay
  ctx_.tf_buffer.clear();
  std::size_t statics = 0;
  {
    std::lock_guard<std::mutex> lock(static_mutex_);
    for (const auto& [child, t] : static_tfs_) statics += ctx_.tf_buffer.setTransform(t, "propeml:tf_static", true);
  }
  const std::size_t clouds = integrator_.clear();
  inputs_.forgetTimes();
  learning_.forgetTimes();
  signal_map_.forgetTimes();
  {
    std::lock_guard<std::mutex> lock(diag_mutex_);
    start_s_ = to;
  }
  ++time_jumps_;
  ROS_WARN("propeml: ROS time jumped back from %.3f s to %.3f s (a looped bag, a restarted simulator?): cleared the "
           "tf buffer (%zu static transforms kept), %zu queued clouds and the radio tracks; the map and the models stay",
           from, to, statics, clouds);
}

namespace {
void reportHealth(diagnostic_updater::DiagnosticStatusWrapper& stat, const Health& h) {
  stat.summary(static_cast<unsigned char>(h.level), h.message);
}
}  // namespace

void PropemlNode::diagIntegration(diagnostic_updater::DiagnosticStatusWrapper& stat) {
  const NodeCounters& c = ctx_.counters;
  IntegrationSnapshot now;
  now.received = c.scans_received;
  now.integrated = c.scans_integrated;
  now.dropped = c.scans_no_tf + c.scans_queue_full + c.scans_bad + c.scans_bad_stamp;
  now.lag_s = c.lag_s;
  IntegrationSnapshot before;
  {
    std::lock_guard<std::mutex> lock(diag_mutex_);
    before = diag_before_;
    diag_before_ = now;
  }
  reportHealth(stat, integrationHealth(now, before, ctx_.params.diagnostics));
  stat.add("scans received", now.received);
  stat.add("scans integrated", now.integrated);
  stat.add("dropped: no transform", c.scans_no_tf.load());
  stat.add("dropped: queue full", c.scans_queue_full.load());
  stat.add("dropped: malformed", c.scans_bad.load());
  stat.add("dropped: bad stamp", c.scans_bad_stamp.load());
  stat.add("transforms refused", c.transforms_refused.load());
  stat.add("poses refused", c.poses_refused.load());
  stat.add("lag [s]", now.lag_s);
  stat.add("lag max [s]", c.lag_max_s.load());
  stat.add("time jumps", time_jumps_.load());
}

void PropemlNode::diagLearning(diagnostic_updater::DiagnosticStatusWrapper& stat) {
  const LearningWorker::Health h = learning_.health();
  const std::uint64_t samples = ctx_.learner->numMeasured() + ctx_.learner->numAugmented();
  double start = 0.0;
  {
    std::lock_guard<std::mutex> lock(diag_mutex_);
    start = start_s_;
  }
  const double since = std::max(start, h.last_update_s);
  reportHealth(stat, learningHealth(ros::Time::now().toSec(), since, samples > h.samples_before ? samples - h.samples_before : 0,
                            h.last_errors, ctx_.params.learning.update_period_s, ctx_.params.diagnostics));
  stat.add("updates", ctx_.learner->numUpdates());
  stat.add("samples measured", ctx_.learner->numMeasured());
  stat.add("samples augmented", ctx_.learner->numAugmented());
  stat.add("default model", ctx_.params.learning.default_model);
}

void PropemlNode::diagSignalMap(diagnostic_updater::DiagnosticStatusWrapper& stat) {
  double start = 0.0;
  {
    std::lock_guard<std::mutex> lock(diag_mutex_);
    start = start_s_;
  }
  const bool inputs = !SignalMapWorker::staticRadios(ctx_).empty() && ctx_.map.numKnownVoxels() > 0;
  const double since = std::max(start, signal_map_.lastRefreshS());
  reportHealth(stat, signalMapHealth(ros::Time::now().toSec(), since, inputs, signal_map_.lastRefresh(),
                             ctx_.params.signal_map.refresh_period_s, ctx_.params.diagnostics));
  stat.add("refreshes", ctx_.counters.signal_refreshes.load());
  if (const auto m = ctx_.signalMap()) {
    stat.add("cells", m->cells.size());
    stat.add("radios", m->radios.size());
    stat.add("compute [s]", m->compute_s);
  }
}

}  // namespace propeml
