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
      sampler(p.sampling, p.noise_floor_dbm) {}

void NodeContext::addSample(Sample& s) {
  auto f = extractor.compute(map, s.tx, s.rx);
  if (!f) {
    ++counters.rss_degenerate;
    return;
  }
  s.features = f.value();
  learner->addSample(s);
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
