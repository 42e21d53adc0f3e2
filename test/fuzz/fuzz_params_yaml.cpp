// libFuzzer target: the node's parameter validation from a yaml text.
// The node reads its parameters as an XmlRpc tree from the parameter server
// (rosparam parses the yaml there: no yaml -> params path exists in the
// core). This target parses the text with yaml-cpp, converts it to the
// XmlRpc tree rosparam would send (YAML 1.1 scalars: int, float, bool,
// string; quoted scalars are strings) and feeds it to parseNodeParams, the
// node's loader and validation. A tree it accepts must build the core
// components (map, feature extractor, online learner) without an error.
#include <yaml-cpp/yaml.h>
#include <xmlrpcpp/XmlRpcValue.h>

#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "fuzz_util.h"
#include "propeml/features/link_features.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/learning/online_learner.h"
#include "propeml/ros/params_loader.h"

namespace {

using XmlRpc::XmlRpcValue;

bool isInt(const std::string& s, int& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (*end != '\0' || errno != 0 || v < INT32_MIN || v > INT32_MAX) return false;
  out = int(v);
  return true;
}

bool isDouble(const std::string& s, double& out) {
  if (s.empty()) return false;
  if (s == ".inf" || s == "+.inf" || s == ".Inf") return out = INFINITY, true;
  if (s == "-.inf" || s == "-.Inf") return out = -INFINITY, true;
  if (s == ".nan" || s == ".NaN") return out = NAN, true;
  if (s.find_first_of(".eE") == std::string::npos) return false;
  if (s.find_first_not_of("0123456789+-.eE") != std::string::npos) return false;  // no hex, no "inf"
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return *end == '\0';
}

/// false: a tree rosparam could not send (null, a non-scalar key, too deep).
bool convert(const YAML::Node& n, XmlRpcValue& out, int depth) {
  if (depth > 32) return false;
  switch (n.Type()) {
    case YAML::NodeType::Map:
      out = XmlRpcValue();
      out.begin();  // an empty struct
      for (const auto& kv : n) {
        if (!kv.first.IsScalar()) return false;
        if (!convert(kv.second, out[kv.first.Scalar()], depth + 1)) return false;
      }
      return true;
    case YAML::NodeType::Sequence: {
      out = XmlRpcValue();
      out.setSize(int(n.size()));
      int i = 0;
      for (const auto& item : n) {
        if (!convert(item, out[i++], depth + 1)) return false;
      }
      return true;
    }
    case YAML::NodeType::Scalar: {
      const std::string& s = n.Scalar();
      if (n.Tag() == "!") {  // quoted
        out = XmlRpcValue(s);
        return true;
      }
      int i = 0;
      double d = 0;
      if (s == "true" || s == "True" || s == "yes" || s == "on") {
        out = XmlRpcValue(true);
      } else if (s == "false" || s == "False" || s == "no" || s == "off") {
        out = XmlRpcValue(false);
      } else if (s == "~" || s == "null") {
        return false;
      } else if (isInt(s, i)) {
        out = XmlRpcValue(i);
      } else if (isDouble(s, d)) {
        out = XmlRpcValue(d);
      } else {
        out = XmlRpcValue(s);
      }
      return true;
    }
    default:
      return false;  // null, undefined
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  YAML::Node doc;
  try {
    doc = YAML::Load(text);
  } catch (const YAML::Exception&) {
    return 0;  // not yaml: rosparam refuses it before the node sees anything
  }
  XmlRpcValue root;
  if (doc.IsNull()) {
    // an empty file: no parameter at all
  } else if (!convert(doc, root, 0)) {
    return 0;
  }
  propeml::NodeParams p;
  try {
    p = propeml::parseNodeParams(root);
  } catch (const propeml::ParamError&) {
    return 0;  // the documented refusal (names the key and the value)
  }
  // Accepted: every component must take its validated parameters.
  try {
    propeml::OccupancyMap map(p.map);
    propeml::LinkFeatureExtractor extractor(p.features);
    p.learning.models_directory.clear();  // no files from fuzzed paths
    auto learner = propeml::OnlineLearner::create(p.learning);
    if (!learner) propeml_fuzz::fail("validated learning parameters refused by OnlineLearner::create: " + learner.error());
  } catch (const propeml::ParamError& e) {
    propeml_fuzz::fail(std::string("validated parameters refused by a component: ") + e.what());
  }
  return 0;
}
