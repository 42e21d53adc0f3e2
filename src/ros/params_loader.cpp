#include "propeml/ros/params_loader.h"

#include <cmath>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <variant>

#include "propeml/common/param_table.h"

namespace propeml {

namespace {

using XmlRpc::XmlRpcValue;

std::string describeValue(const XmlRpcValue& v) {
  switch (v.getType()) {
    case XmlRpcValue::TypeString:
      return "'" + static_cast<std::string>(const_cast<XmlRpcValue&>(v)) + "'";
    case XmlRpcValue::TypeInvalid:
      return "(nothing)";
    case XmlRpcValue::TypeBoolean:
      return static_cast<bool>(const_cast<XmlRpcValue&>(v)) ? "true" : "false";
    default: {
      std::ostringstream os;
      v.write(os);
      return os.str();
    }
  }
}

/// One struct of the tree; every key read is ticked off, the rest are unknown.
class Section {
 public:
  Section(const XmlRpcValue& v, std::string prefix) : v_(v), prefix_(std::move(prefix)) {
    if (v_.getType() != XmlRpcValue::TypeStruct) {
      throw paramError(prefix_.empty() ? "(root)" : prefix_.substr(0, prefix_.size() - 1), describeValue(v_),
                       "must be a mapping of keys");
    }
  }

  bool has(const std::string& key) const { return const_cast<XmlRpcValue&>(v_).hasMember(key); }
  const XmlRpcValue& at(const std::string& key) {
    seen_.insert(key);
    return const_cast<XmlRpcValue&>(v_)[key];
  }
  std::string key(const std::string& k) const { return prefix_ + k; }

  void get(const std::string& k, double& out) {
    if (!has(k)) return;
    out = toDouble(at(k), key(k));
  }
  void get(const std::string& k, int& out) {
    if (!has(k)) return;
    out = toInt(at(k), key(k));
  }
  void get(const std::string& k, std::uint64_t& out) {
    if (!has(k)) return;
    const int v = toInt(at(k), key(k));
    if (v < 0) throw paramError(key(k), v, "must be >= 0");
    out = std::uint64_t(v);
  }
  void get(const std::string& k, std::size_t& out, int) {
    if (!has(k)) return;
    const int v = toInt(at(k), key(k));
    if (v < 0) throw paramError(key(k), v, "must be >= 0");
    out = std::size_t(v);
  }
  void get(const std::string& k, bool& out) {
    if (!has(k)) return;
    const XmlRpcValue& v = at(k);
    if (v.getType() != XmlRpcValue::TypeBoolean) throw paramError(key(k), describeValue(v), "must be true or false");
    out = static_cast<bool>(const_cast<XmlRpcValue&>(v));
  }
  void get(const std::string& k, std::string& out) {
    if (!has(k)) return;
    out = toString(at(k), key(k));
  }
  void get(const std::string& k, Eigen::Vector3d& out) {
    if (!has(k)) return;
    const XmlRpcValue& v = at(k);
    if (v.getType() != XmlRpcValue::TypeArray || v.size() != 3) {
      throw paramError(key(k), describeValue(v), "must be a list of 3 numbers [x, y, z]");
    }
    for (int i = 0; i < 3; ++i) out[i] = toDouble(v[i], key(k) + "[" + std::to_string(i) + "]");
  }
  void get(const std::string& k, std::vector<std::string>& out) {
    if (!has(k)) return;
    const XmlRpcValue& v = at(k);
    if (v.getType() != XmlRpcValue::TypeArray) throw paramError(key(k), describeValue(v), "must be a list of strings");
    out.clear();
    for (int i = 0; i < v.size(); ++i) out.push_back(toString(v[i], key(k) + "[" + std::to_string(i) + "]"));
  }
  /// A nested struct (absent: an empty one).
  template <typename F>
  void section(const std::string& k, F&& fill) {
    if (!has(k)) return;
    Section s(at(k), key(k) + ".");
    fill(s);
    s.finish();
  }
  /// A list of structs.
  template <typename F>
  void list(const std::string& k, F&& fill_item) {
    if (!has(k)) return;
    const XmlRpcValue& v = at(k);
    if (v.getType() != XmlRpcValue::TypeArray) throw paramError(key(k), describeValue(v), "must be a list");
    for (int i = 0; i < v.size(); ++i) {
      Section s(v[i], key(k) + "[" + std::to_string(i) + "].");
      fill_item(s, i);
      s.finish();
    }
  }
  /// Unknown keys are errors.
  void finish() const {
    for (auto it = const_cast<XmlRpcValue&>(v_).begin(); it != const_cast<XmlRpcValue&>(v_).end(); ++it) {
      if (!seen_.count(it->first)) {
        throw paramError(key(it->first), describeValue(it->second), "is not a parameter of propeml_node (a typo?)");
      }
    }
  }

  static double toDouble(const XmlRpcValue& v, const std::string& key) {
    if (v.getType() == XmlRpcValue::TypeDouble) return static_cast<double>(const_cast<XmlRpcValue&>(v));
    if (v.getType() == XmlRpcValue::TypeInt) return static_cast<int>(const_cast<XmlRpcValue&>(v));
    throw paramError(key, describeValue(v), "must be a number");
  }
  static int toInt(const XmlRpcValue& v, const std::string& key) {
    if (v.getType() == XmlRpcValue::TypeInt) return static_cast<int>(const_cast<XmlRpcValue&>(v));
    if (v.getType() == XmlRpcValue::TypeDouble) {
      const double d = static_cast<double>(const_cast<XmlRpcValue&>(v));
      if (std::isfinite(d) && d == std::floor(d) && std::fabs(d) < 2e9) return int(d);
    }
    throw paramError(key, describeValue(v), "must be an integer");
  }
  static std::string toString(const XmlRpcValue& v, const std::string& key) {
    if (v.getType() == XmlRpcValue::TypeString) return static_cast<std::string>(const_cast<XmlRpcValue&>(v));
    throw paramError(key, describeValue(v), "must be a string");
  }

 private:
  const XmlRpcValue& v_;
  std::string prefix_;
  std::set<std::string> seen_;
};

/// Reads every key of P's parameter table (param_table.h) present in `s`
/// but those of `derived` (key -> the key the node sets it from), which are
/// refused naming that key.
template <class P>
void fillFromTable(Section& s, P& p, const std::map<std::string, std::string>& derived = {}) {
  for (const ParamDecl<P>& d : paramTable<P>()) {
    const auto it = derived.find(d.key);
    if (it != derived.end()) {
      if (s.has(d.key)) {
        throw paramError(s.key(d.key), describeValue(s.at(d.key)), "is no key of its own: the node sets it to " + it->second);
      }
      continue;
    }
    std::visit([&s, &p, &d](auto member) { s.get(d.key, p.*member); }, d.member);
  }
}

void fillSampling(Section& s, NodeParams& n) {
  fillFromTable(s, n.sampling.tracks);
  fillFromTable(s, n.sampling);
  fillFromTable(s, n.sampling_node);
}

void fillLearning(Section& s, LearningParams& p) {
  fillFromTable(s, p);
  s.section("mlp", [&p](Section& m) { fillFromTable(m, p.mlp); });
  s.section("uncertainty", [&p](Section& u) { fillFromTable(u, p.uncertainty); });
}

}  // namespace

NodeParams parseNodeParams(const XmlRpc::XmlRpcValue& root_value) {
  NodeParams n;
  if (root_value.getType() == XmlRpcValue::TypeInvalid) {
    n.validate();
    return n;
  }
  Section root(root_value, "");
  fillFromTable(root, n);
  root.section("map", [&n](Section& s) { fillFromTable(s, n.map); });
  root.section("features", [&n](Section& s) { fillFromTable(s, n.features); });
  root.section("sampling", [&n](Section& s) { fillSampling(s, n); });
  root.section("learning", [&n](Section& s) { fillLearning(s, n.learning); });
  root.section("signal_map", [&n](Section& s) { fillFromTable(s, n.signal_map); });
  root.section("top_view", [&n](Section& s) { fillFromTable(s, n.top_view); });
  root.section("radio_graph", [&n](Section& s) {
    fillFromTable(s, n.radio_graph, {{"connectivity_threshold_dbm", "signal_map.connectivity_threshold_dbm"}});
  });
  root.section("planning", [&n](Section& s) {
    fillFromTable(s, n.planning, {{"resolution_m", "signal_map.resolution_m"}});
  });
  root.section("relay_advice", [&n](Section& s) { fillFromTable(s, n.relay_advice); });
  root.section("diagnostics", [&n](Section& s) { fillFromTable(s, n.diagnostics); });
  root.section("on_shutdown", [&n](Section& s) { fillFromTable(s, n.on_shutdown); });
  root.section("scan_store", [&n](Section& s) { fillFromTable(s, n.scan_store); });
  root.list("robots", [&n](Section& s, int) {
    RobotParams r;
    s.get("id", r.id);
    r.radio_id = r.id;
    r.frame = r.id + "/base_link";
    s.get("radio_id", r.radio_id);
    s.get("tx_power_dbm", r.tx_power_dbm);
    std::string source = "tf";
    s.get("pose_source", source);
    if (source == "tf") {
      r.pose_source = PoseSource::kTf;
    } else if (source == "pose") {
      r.pose_source = PoseSource::kPose;
    } else if (source == "odometry") {
      r.pose_source = PoseSource::kOdometry;
    } else if (source == "keyframes") {
      r.pose_source = PoseSource::kKeyframes;
    } else {
      throw paramError(s.key("pose_source"), "'" + source + "'", "must be tf, pose, odometry or keyframes");
    }
    s.get("frame", r.frame);
    if (r.pose_source == PoseSource::kPose || r.pose_source == PoseSource::kOdometry) {
      r.pose_topic = r.id + (r.pose_source == PoseSource::kPose ? "/pose" : "/odom");
    }
    s.get("pose_topic", r.pose_topic);
    s.get("antenna_offset_m", r.antenna_offset_m);
    r.cloud_topics = {r.id + "/points"};
    s.get("cloud_topics", r.cloud_topics);
    s.get("keyed_scan_topic", r.keyed_scan_topic);
    s.get("pose_graph_topic", r.pose_graph_topic);
    n.robots.push_back(r);
  });
  root.list("static_radios", [&n](Section& s, int) {
    StaticRadioParams r;
    s.get("id", r.id);
    std::string kind = "base";
    s.get("kind", kind);
    if (kind == "base") {
      r.kind = RadioKind::kBase;
    } else if (kind == "relay") {
      r.kind = RadioKind::kRelay;
    } else {
      throw paramError(s.key("kind"), "'" + kind + "'", "must be base or relay");
    }
    if (!s.has("position_m")) throw paramError(s.key("position_m"), "(missing)", "is required: [x, y, z] in the map frame");
    s.get("position_m", r.position_m);
    s.get("tx_power_dbm", r.tx_power_dbm);
    n.static_radios.push_back(r);
  });
  root.finish();
  // p_link is recalibrated online at the threshold the signal map uses
  n.learning.uncertainty.link_threshold_dbm = n.signal_map.connectivity_threshold_dbm;
  // the models' path-loss lower bound is free space at the features' carrier
  n.learning.uncertainty.carrier_frequency_hz = n.features.carrier_frequency_hz;
  // the radio graph links at the same threshold; paths move between the signal map's cells
  n.radio_graph.connectivity_threshold_dbm = n.signal_map.connectivity_threshold_dbm;
  n.planning.resolution_m = n.signal_map.resolution_m;
  n.validate();
  return n;
}

NodeParams loadNodeParams(const ros::NodeHandle& private_nh) {
  XmlRpc::XmlRpcValue root;
  if (!private_nh.getParam(private_nh.getNamespace(), root)) return parseNodeParams(XmlRpc::XmlRpcValue());
  return parseNodeParams(root);
}

}  // namespace propeml
