#include "propeml/ros/node_context.h"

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
      extractor(p.features),
      learner(makeLearner(p.learning)),
      tf_buffer(ros::Duration(30.0)),
      sampler(p.sampling, p.sampling_node.noise_floor_dbm) {}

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

}  // namespace propeml

namespace propeml {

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
  std::lock_guard<std::mutex> lock(reports_mutex_);
  reports_.clear();
}

}  // namespace propeml
