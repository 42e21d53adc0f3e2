#include "propeml/ros/node_context.h"

#include <ros/console.h>
#include <ros/time.h>

#include <optional>
#include <set>
#include <stdexcept>

namespace propeml {

namespace {
std::unique_ptr<OnlineLearner> makeLearner(const LearningParams& p) {
  auto learner = OnlineLearner::create(p);
  if (!learner) throw std::runtime_error(learner.error());
  return std::move(learner.value());
}
}  // namespace

NodeContext::NodeContext(const NodeParams& p)
    : params(p),
      map(p.map),
      scans(p.keyedInputs() ? std::make_unique<ScanStore>(map, p.scan_store) : nullptr),
      extractor(p.features),
      learner(makeLearner(p.learning)),
      tf_buffer(ros::Duration(30.0)),
      sampler(p.sampling, p.sampling_node.noise_floor_dbm),
      changes_(p.features, p.map.resolution_m) {
  sampler.keyframes() = KeyframeTracks(p.sampling_node.max_keyframe_gap_s, p.sampling.tracks.max_pose_gap_s);
}

void NodeContext::noteCorrection(const std::string& robot, const std::vector<std::uint64_t>& keys,
                                 const OccupancyMap::BlockIds& rebuilt) {
  if (scans) {
    std::lock_guard<std::mutex> lock(sampler_mutex);
    for (const std::uint64_t key : keys) {
      // the pose the map holds (a frozen keyframe kept its old one)
      if (const std::optional<KeyframePose> p = scans->poseOf(robot, key)) sampler.keyframes().setPose(robot, key, *p);
    }
  }
  std::lock_guard<std::mutex> lock(changes_mutex_);
  changes_.addRebuilt(rebuilt);
  corrected_ = true;
}

bool NodeContext::refreshPending() const {
  std::lock_guard<std::mutex> lock(changes_mutex_);
  return corrected_;
}

void NodeContext::refreshSamples() {
  MapChanges changes(params.features, params.map.resolution_m);
  {
    std::lock_guard<std::mutex> lock(changes_mutex_);
    if (!corrected_) return;
    std::swap(changes, changes_);
    corrected_ = false;
  }
  std::uint64_t replaced = 0, refeaturised = 0;
  const ros::WallTime start = ros::WallTime::now();
  learner->refreshSamples([&](Sample& s) {
    Sample next = s;
    bool moved = false;
    {
      std::lock_guard<std::mutex> lock(sampler_mutex);
      moved = sampler.replace(next);
    }
    if (!moved && !changes.linkTouches(next.tx, next.rx)) return false;
    auto f = extractor.compute(map, next.tx, next.rx);
    if (!f) return false;  // degenerate where it is now (radios on top of each other): kept as it was
    next.features = f.value();
    s = std::move(next);
    replaced += moved;
    ++refeaturised;
    return true;
  });
  ROS_INFO("propeml: samples followed the corrections: %llu re-placed, %llu re-featurised (%zu rebuilt blocks) in %.3f s",
           static_cast<unsigned long long>(replaced), static_cast<unsigned long long>(refeaturised), changes.numBlocks(),
           (ros::WallTime::now() - start).toSec());
  ++counters.sample_refreshes;
  counters.samples_replaced += replaced;
  counters.samples_refeaturised += refeaturised;
}

void NodeContext::addSample(Sample& s) {
  if (!s.augmented) {
    std::lock_guard<std::mutex> lock(reports_mutex_);
    reports_.push_back({s.t_s, s.tx_id, s.rx_id, s.rss_dbm});
    // a report counts for radio_graph.measurement_window_s; keep a little more, bounded
    const double keep_s = params.radio_graph.measurement_window_s + 5.0;
    while (!reports_.empty() && (reports_.front().t_s < s.t_s - keep_s || reports_.size() > 100000)) {
      reports_.pop_front();
    }
  }
  if (!s.augmented) {
    // a robot-static report: the robot's route heard that radio there
    bool tx_robot = false, rx_robot = false;
    for (const RobotParams& r : params.robots) {
      tx_robot = tx_robot || r.radio_id == s.tx_id;
      rx_robot = rx_robot || r.radio_id == s.rx_id;
    }
    if (tx_robot != rx_robot) {
      std::lock_guard<std::mutex> lock(routes_mutex_);
      routeLocked(tx_robot ? s.tx_id : s.rx_id)
          .heard(tx_robot ? s.tx : s.rx, s.t_s, tx_robot ? s.rx_id : s.tx_id, -s.path_loss_db);
    }
  }
  auto f = extractor.compute(map, s.tx, s.rx);
  if (!f) {
    ++counters.rss_degenerate;
    return;
  }
  s.features = f.value();
  if (learner->addSample(s) && on_update_due) on_update_due();
}

std::shared_ptr<const SignalMap> NodeContext::signalMap() const {
  std::lock_guard<std::mutex> lock(signal_mutex_);
  return signal_map_;
}

void NodeContext::setSignalMap(std::shared_ptr<const SignalMap> m) {
  std::lock_guard<std::mutex> lock(signal_mutex_);
  signal_map_ = std::move(m);
}

std::shared_ptr<const ConnectivityState> NodeContext::connectivity() const {
  std::lock_guard<std::mutex> lock(signal_mutex_);
  return connectivity_;
}

void NodeContext::setConnectivity(std::shared_ptr<const ConnectivityState> c) {
  std::lock_guard<std::mutex> lock(signal_mutex_);
  connectivity_ = std::move(c);
}

std::vector<RecentReport> NodeContext::recentReports(double since_s) const {
  std::lock_guard<std::mutex> lock(reports_mutex_);
  std::vector<RecentReport> out;
  for (const RecentReport& r : reports_) {
    if (r.t_s >= since_s) out.push_back(r);
  }
  return out;
}

void NodeContext::clearRecentReports() {
  {
    std::lock_guard<std::mutex> lock(reports_mutex_);
    reports_.clear();
  }
  std::lock_guard<std::mutex> lock(routes_mutex_);
  routes_.clear();
  silence_t_.clear();
}

RouteLinks NodeContext::routeLinks(const std::string& robot_radio_id) const {
  std::lock_guard<std::mutex> lock(routes_mutex_);
  const auto it = routes_.find(robot_radio_id);
  if (it != routes_.end()) return it->second;
  return emptyRoute();
}

RouteLinks NodeContext::emptyRoute() const {
  return RouteLinks(params.relay_advice.route_place_radius_m, std::size_t(params.relay_advice.route_max_places));
}

RouteLinks& NodeContext::routeLocked(const std::string& robot_radio_id) {
  auto it = routes_.find(robot_radio_id);
  if (it == routes_.end()) it = routes_.emplace(robot_radio_id, emptyRoute()).first;
  return it->second;
}

void NodeContext::noteRouteSilence(double now_s) {
  const std::vector<RecentReport> reports = recentReports(now_s - params.radio_graph.measurement_window_s);
  struct Silence {
    std::string robot, radio;
    Eigen::Vector3d at;
    double t_s;
  };
  std::vector<Silence> silences;
  std::map<std::string, double> newest;  // robot radio id -> its newest report
  {
    std::lock_guard<std::mutex> lock(sampler_mutex);
    std::set<std::string> statics;
    for (const Radio& r : sampler.radios()) {
      if (r.isStatic()) statics.insert(r.id);
    }
    for (const RobotParams& robot : params.robots) {
      double t_new = -std::numeric_limits<double>::infinity();
      for (const RecentReport& r : reports) {
        if (r.tx_id == robot.radio_id || r.rx_id == robot.radio_id) t_new = std::max(t_new, r.t_s);
      }
      if (!std::isfinite(t_new)) continue;  // not on the air
      {
        std::lock_guard<std::mutex> routes(routes_mutex_);
        const auto done = silence_t_.find(robot.radio_id);
        if (done != silence_t_.end() && done->second >= t_new) continue;
      }
      newest[robot.radio_id] = t_new;
      const RadioPosition at = sampler.tracks().at(robot.radio_id, t_new);
      if (!at.known()) continue;
      for (const std::string& st : statics) {
        if (!sampler.tracks().at(st, t_new).known()) continue;  // not in place then
        bool heard = false;
        for (const RecentReport& r : reports) {
          const bool pair = (r.tx_id == robot.radio_id && r.rx_id == st) || (r.rx_id == robot.radio_id && r.tx_id == st);
          heard = heard || (pair && r.t_s >= t_new - kMovingPairWindow_s);
        }
        if (!heard) silences.push_back({robot.radio_id, st, at.position, t_new});
      }
    }
  }
  std::lock_guard<std::mutex> lock(routes_mutex_);
  for (const auto& [robot, t] : newest) silence_t_[robot] = t;
  for (const Silence& s : silences) routeLocked(s.robot).silent(s.at, s.t_s, s.radio);
}

}  // namespace propeml
