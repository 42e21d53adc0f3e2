#include "propeml/ros/node_params.h"

#include <set>

namespace propeml {

bool NodeParams::keyedInputs() const {
  for (const RobotParams& r : robots) {
    if (!r.keyed_scan_topic.empty() || !r.pose_graph_topic.empty()) return true;
  }
  return false;
}

const char* toString(PoseSource s) {
  switch (s) {
    case PoseSource::kTf:
      return "tf";
    case PoseSource::kPose:
      return "pose";
    case PoseSource::kOdometry:
      return "odometry";
    case PoseSource::kKeyframes:
      return "keyframes";
  }
  return "?";
}

template <>
const ParamTable<NodeParams>& paramTable<NodeParams>() {
  using P = NodeParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"map_frame", &P::map_frame, R::any(), "", "REP-105 frame of every position (clouds, poses, radios, queries)", ""},
      {"transform_timeout_s", &P::transform_timeout_s, R::leftOpen(0.0, 10.0), "s",
       "A cloud waits this long for its transform/pose, then is dropped", ""},
      {"scan_queue_size", &P::scan_queue_size, R::closed(1, 1000), "",
       "Clouds waiting for integration; when full the oldest is dropped", ""},
      {"keyed_queue_size", &P::keyed_queue_size, R::closed(1, 100000), "",
       "Keyed scans and pose-graph updates waiting for integration (bursts); when full the oldest keyed scan is "
       "dropped",
       ""},
      {"correction_batch_window_s", &P::correction_batch_window_s, R::closed(0.0, 10.0), "s",
       "A pose-graph update waits this long for more (a team's, sent at once; a keyed scan ends the wait): one "
       "rebuild for them all",
       ""},
      {"pose_sample_hz", &P::pose_sample_hz, R::closed(1.0, 200.0), "Hz",
       "tf robots: how often their pose is sampled for the radio tracks", ""},
      {"query_margin_m", &P::query_margin_m, R::closed(0.0, 1e5), "m",
       "Service queries farther than this outside the mapped box are refused", ""},
      {"status_hz", &P::status_hz, R::closed(0.1, 100.0), "Hz", "Rate of ~status", ""},
  };
  return t;
}

template <>
const ParamTable<NodeSamplingParams>& paramTable<NodeSamplingParams>() {
  using P = NodeSamplingParams;
  static const ParamTable<P> t = {
      {"noise_floor_dbm", &P::noise_floor_dbm, ParamRange::closed(-200.0, 0.0), "dBm", "RSS of an augmented sample", ""},
      {"max_keyframe_gap_s", &P::max_keyframe_gap_s, ParamRange::leftOpen(0.0, 600.0), "s",
       "Keyframe robots: a report is placed between the keyframes around it if at most this far apart (and waits "
       "this long past its stamp for the one after it)",
       ""},
  };
  return t;
}

template <>
const ParamTable<ShutdownParams>& paramTable<ShutdownParams>() {
  using P = ShutdownParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"models_directory", &P::models_directory, R::any(), "", "The learned models (as save_models does)", ""},
      {"top_view_png", &P::top_view_png, R::any(), "",
       "The last signal map as a PNG top view (as save_signal_map does)", ""},
      {"signal_map_csv", &P::signal_map_csv, R::any(), "", "... as CSV", ""},
  };
  return t;
}

namespace {
void checkPower(const std::string& key, double v) {
  if (!(v >= -30.0 && v <= 40.0)) throw paramError(key, v, "must be in [-30, 40] dBm");
}

void checkFrame(const std::string& key, const std::string& v);

void checkName(const std::string& key, const std::string& v) {
  if (v.empty()) throw paramError(key, "''", "must not be empty");
  for (char c : v) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '/' || c == '~')) {
      throw paramError(key, "'" + v + "'", "is not a valid ROS name");
    }
  }
}
/// A subscribed topic: a relative name, which users remap in the launch file.
void checkTopic(const std::string& key, const std::string& v) {
  checkName(key, v);
  if (v[0] == '/' || v[0] == '~') {
    throw paramError(key, "'" + v + "'",
                     "must be a relative name (e.g. robot1/points); remap it to the real topic in the launch file");
  }
}
void checkFrame(const std::string& key, const std::string& v) {
  checkName(key, v);
  if (v[0] == '/') throw paramError(key, "'" + v + "'", "must not start with '/' (tf2 frame ids have no leading slash)");
}
}  // namespace

void NodeParams::validate() const {
  checkRanges(*this, "");
  checkFrame("map_frame", map_frame);
  map.validate();
  features.validate();
  sampling.validate("sampling.");
  checkRanges(sampling_node, "sampling.");
  learning.validate();
  signal_map.validate();
  if (signal_map.resolution_m < map.resolution_m) {
    throw paramError("signal_map.resolution_m", signal_map.resolution_m,
                     "must be >= map.resolution_m (" + std::to_string(map.resolution_m) + ")");
  }
  top_view.validate();
  radio_graph.validate();
  planning.validate();
  relay_advice.validate();
  diagnostics.validate();
  scan_store.validateFor(map);

  std::set<std::string> radio_ids, robot_ids, topics;
  for (std::size_t i = 0; i < robots.size(); ++i) {
    const RobotParams& r = robots[i];
    const std::string k = "robots[" + std::to_string(i) + "].";
    if (r.id.empty()) throw paramError(k + "id", "''", "must not be empty");
    if (!robot_ids.insert(r.id).second) throw paramError(k + "id", "'" + r.id + "'", "is used by another robot");
    if (r.radio_id.empty()) throw paramError(k + "radio_id", "''", "must not be empty");
    if (!radio_ids.insert(r.radio_id).second) {
      throw paramError(k + "radio_id", "'" + r.radio_id + "'", "is used by another radio");
    }
    checkPower(k + "tx_power_dbm", r.tx_power_dbm);
    checkFrame(k + "frame", r.frame);
    if (r.pose_source == PoseSource::kPose || r.pose_source == PoseSource::kOdometry) {
      checkTopic(k + "pose_topic", r.pose_topic);
    }
    if (r.pose_source == PoseSource::kKeyframes && r.keyed_scan_topic.empty()) {
      throw paramError(k + "pose_source", "keyframes", "needs a keyed_scan_topic (its keyframes)");
    }
    if (!r.antenna_offset_m.allFinite() || r.antenna_offset_m.norm() > 10.0) {
      throw paramError(k + "antenna_offset_m", r.antenna_offset_m.transpose(), "must be finite, at most 10 m");
    }
    for (std::size_t j = 0; j < r.cloud_topics.size(); ++j) {
      const std::string kt = k + "cloud_topics[" + std::to_string(j) + "]";
      checkTopic(kt, r.cloud_topics[j]);
      if (!topics.insert(r.cloud_topics[j]).second) {
        throw paramError(kt, "'" + r.cloud_topics[j] + "'", "is subscribed already");
      }
    }
    for (const auto& [name, topic] : {std::pair<const char*, const std::string*>{"keyed_scan_topic", &r.keyed_scan_topic},
                                      {"pose_graph_topic", &r.pose_graph_topic}}) {
      if (topic->empty()) continue;  // none
      checkTopic(k + name, *topic);
      if (!topics.insert(*topic).second) throw paramError(k + name, "'" + *topic + "'", "is subscribed already");
    }
  }
  const KeyCoder coder(map.resolution_m);
  for (std::size_t i = 0; i < static_radios.size(); ++i) {
    const StaticRadioParams& r = static_radios[i];
    const std::string k = "static_radios[" + std::to_string(i) + "].";
    if (r.id.empty()) throw paramError(k + "id", "''", "must not be empty");
    if (!radio_ids.insert(r.id).second) throw paramError(k + "id", "'" + r.id + "'", "is used by another radio");
    if (r.kind == RadioKind::kRobot) throw paramError(k + "kind", "robot", "must be base or relay");
    if (!coder.addressable(r.position_m)) {
      throw paramError(k + "position_m", r.position_m.transpose(), "must be finite and inside the addressable map");
    }
    checkPower(k + "tx_power_dbm", r.tx_power_dbm);
  }
}

}  // namespace propeml
