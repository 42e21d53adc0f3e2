#include "propeml/ros/signal_map_worker.h"

#include <ros/console.h>
#include <sensor_msgs/PointCloud2.h>
#include <visualization_msgs/MarkerArray.h>

#include <limits>

#include "propeml/ros/conversions.h"
#include "propeml/ros/markers.h"

namespace propeml {

SignalMapWorker::SignalMapWorker(NodeContext& ctx, ros::NodeHandle& pnh)
    : ctx_(ctx), worker_([this] { refresh(); }) {
  cloud_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("signal_map", 1, true);
  markers_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("signal_map_markers", 1, true);
  map_markers_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("map_markers", 1, true);
}

std::vector<StaticRadio> SignalMapWorker::staticRadios(NodeContext& ctx) {
  std::vector<StaticRadio> out;
  std::lock_guard<std::mutex> lock(ctx.sampler_mutex);
  for (const Radio& r : ctx.sampler.radios()) {
    if (!r.isStatic()) continue;
    // the latest announced position, even one stamped a little ahead of now
    const RadioPosition p = ctx.sampler.tracks().at(r.id, std::numeric_limits<double>::max());
    if (p.known()) out.push_back({r.id, p.position, r.tx_power_dbm});
  }
  return out;
}

std::string SignalMapWorker::lastError() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_error_;
}

double SignalMapWorker::lastRefreshS() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_refresh_s_;
}

void SignalMapWorker::forgetTimes() {
  std::lock_guard<std::mutex> lock(mutex_);
  last_refresh_s_ = 0.0;
}

void SignalMapWorker::refresh() {
  const std::vector<StaticRadio> radios = staticRadios(ctx_);
  if (radios.empty() || ctx_.map.numKnownVoxels() == 0) return;
  const auto models = ctx_.learner->models();
  const PathLossModel* model = models->find(ctx_.params.learning.default_model);
  auto m = computeSignalMap(ctx_.map, ctx_.extractor, *model, radios, ctx_.params.signal_map);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    last_error_ = m ? std::string() : m.error();
    if (m) last_refresh_s_ = ros::Time::now().toSec();
  }
  if (!m) {
    ROS_WARN_THROTTLE(30.0, "propeml: signal map not computed: %s", m.error().c_str());
    return;
  }
  auto shared = std::make_shared<const SignalMap>(std::move(m.value()));
  ctx_.setSignalMap(shared);
  ++ctx_.counters.signal_refreshes;
  publish(*shared);
  ROS_DEBUG("propeml: signal map of %zu cells x %zu radios in %.3f s", shared->cells.size(), radios.size(),
            shared->compute_s);
}

void SignalMapWorker::publish(const SignalMap& m) {
  std_msgs::Header header;
  header.stamp = ros::Time::now();
  header.frame_id = ctx_.params.map_frame;
  sensor_msgs::PointCloud2 cloud = signalMapToCloud(m, ctx_.params.top_view, ctx_.params.map_frame);
  cloud.header.stamp = header.stamp;
  cloud_pub_.publish(cloud);
  const Eigen::AlignedBox3d box = ctx_.map.knownBounds();
  markers_pub_.publish(
      signalMapMarkers(m, box, ctx_.params.top_view, ctx_.params.learning.default_model, header));
  visualization_msgs::MarkerArray map_arr;
  map_arr.markers.push_back(occupiedVoxelsMarker(ctx_.map, box, header));
  map_markers_pub_.publish(map_arr);
}

}  // namespace propeml
