// The parameter tables (param_table.h): every range is what validate()
// enforces, every default is inside its range, and config/propeml.yaml and
// the parameter tables of docs/reference.md say what the tables say.
#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "propeml/features/link_features.h"
#include "propeml/io/io.h"
#include "propeml/io/mission.h"
#include "propeml/models/mlp_params.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/map/scan_store.h"
#include "propeml/learning/online_learner.h"
#include "propeml/common/param_table.h"
#include "propeml/models/prediction.h"
#include "propeml/decisions/radio_graph.h"
#include "propeml/decisions/relay_planning.h"
#include "propeml/learning/replay.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/draw/top_view.h"
#include "test_util.h"

#ifndef PROPEML_SOURCE_DIR
#error "PROPEML_SOURCE_DIR must be defined (CMakeLists.txt)"
#endif

namespace propeml {
namespace {

using test::readFile;

/// Sets a numeric member of `p` from a double.
template <class P>
void setNumber(P& p, const ParamDecl<P>& d, double v) {
  switch (d.member.index()) {
    case 0:
      p.*std::get<0>(d.member) = v;
      break;
    case 1:
      p.*std::get<1>(d.member) = int(v);
      break;
    case 4:
      p.*std::get<4>(d.member) = std::uint64_t(v);
      break;
    default:
      FAIL() << d.key << " is not numeric";
  }
}

/// The ParamError message of p.validate(), "" if it passes.
template <class P>
std::string validationError(const P& p) {
  try {
    p.validate();
  } catch (const ParamError& e) {
    return e.what();
  }
  return "";
}

/// For every numeric parameter with a finite bound: the value just outside
/// (or on an open bound) is refused by validate() naming the key; a value on
/// a closed bound passes checkRanges.
template <class P>
void expectValidateEnforcesTheTable(const std::string& prefix) {
  const ParamTable<P>& table = paramTable<P>();
  ASSERT_FALSE(table.empty());
  std::set<std::string> keys;
  static const P defaults{};
  EXPECT_EQ(validationError(defaults), "") << prefix;
  for (const ParamDecl<P>& d : table) {
    EXPECT_TRUE(keys.insert(d.key).second) << prefix << d.key << " declared twice";
    if (!d.numeric() || !d.range.bounded()) continue;
    EXPECT_TRUE(d.range.contains(d.number(defaults))) << prefix << d.key << " default outside its range";
    const bool integral = d.member.index() != 0;
    const double step = integral ? 1.0 : 1e-9;
    for (int side = 0; side < 2; ++side) {
      const double bound = side == 0 ? d.range.lo : d.range.hi;
      if (!std::isfinite(bound)) continue;
      const bool open = side == 0 ? d.range.lo_open : d.range.hi_open;
      const double outside = open ? bound : (side == 0 ? bound - step * std::max(1.0, std::fabs(bound))
                                                       : bound + step * std::max(1.0, std::fabs(bound)));
      if (integral && outside < 0 && d.member.index() == 4) continue;  // unsigned: cannot be set below 0
      P p{};
      setNumber(p, d, outside);
      const std::string err = validationError(p);
      EXPECT_EQ(err.rfind(prefix + d.key + " = ", 0), 0u)
          << prefix << d.key << " = " << outside << " should be refused by validate(); got: '" << err << "'";
      if (!open) {
        P q{};
        setNumber(q, d, bound);
        EXPECT_NO_THROW(checkRanges(q, prefix)) << prefix << d.key << " = " << bound << " is allowed";
      }
    }
    if (d.member.index() == 0) {
      P p{};
      setNumber(p, d, std::nan(""));
      EXPECT_NE(validationError(p), "") << prefix << d.key << " = NaN must be refused";
    }
  }
}

TEST(ParamTable, ValidateEnforcesEveryRange) {
  expectValidateEnforcesTheTable<MapParams>("map.");
  expectValidateEnforcesTheTable<FeatureParams>("features.");
  expectValidateEnforcesTheTable<TrackParams>("replay.");
  expectValidateEnforcesTheTable<ReplayParams>("replay.");
  expectValidateEnforcesTheTable<MlpParams>("mlp.");
  expectValidateEnforcesTheTable<LearningParams>("learning.");
  expectValidateEnforcesTheTable<UncertaintyParams>("uncertainty.");
  expectValidateEnforcesTheTable<RadioGraphParams>("radio_graph.");
  expectValidateEnforcesTheTable<CellGraphParams>("planning.");
  expectValidateEnforcesTheTable<RelayAdviceParams>("relay_advice.");
  expectValidateEnforcesTheTable<SignalMapParams>("signal_map.");
  expectValidateEnforcesTheTable<TopViewParams>("top_view.");
  expectValidateEnforcesTheTable<ScanStoreParams>("scan_store.");
}

TEST(ParamTable, RangeText) {
  EXPECT_EQ(ParamRange::closed(0.2, 1.5).text(), "[0.2, 1.5]");
  EXPECT_EQ(ParamRange::open(1e6, 1e12).text(), "(1e6, 1e12)");
  EXPECT_EQ(ParamRange::leftOpen(0, 1e5).text(), "(0, 1e5]");
  EXPECT_EQ(ParamRange::rightOpen(-200, 0).text(), "[-200, 0)");
  EXPECT_EQ(ParamRange::atLeast(1).text(), ">= 1");
  EXPECT_EQ(ParamRange::any().text(), "");
  EXPECT_EQ(formatParamNumber(1e-8), "1e-8");
  EXPECT_EQ(formatParamNumber(2.4e9), "2.4e9");
  EXPECT_EQ(formatParamNumber(-94.0), "-94");
  EXPECT_EQ(formatYamlDouble(2.4e9), "2.4e+9");
  EXPECT_EQ(formatYamlDouble(1e-8), "1.0e-8");
  EXPECT_EQ(formatYamlDouble(60.0), "60.0");
  EXPECT_EQ(formatYamlDouble(-94.0), "-94.0");
  EXPECT_EQ(formatYamlDouble(0.999), "0.999");
  EXPECT_FALSE(ParamRange::closed(0, 1).contains(std::nan("")));
}

TEST(ParamTable, ErrorMessageNamesKeyValueAndRange) {
  MapParams p;
  p.resolution_m = 0.05;
  try {
    p.validate();
    FAIL() << "no error";
  } catch (const ParamError& e) {
    EXPECT_STREQ(e.what(), "map.resolution_m = 0.05: must be in [0.2, 1.5] m");
  }
  SignalMapParams s;
  s.max_cells = 0;
  EXPECT_EQ(validationError(s), "signal_map.max_cells = 0: must be >= 1");
}

// ---------------------------------------------------------------------------
// config/propeml.yaml: a minimal reader of its layout (2-space indentation,
// `key: value  # comment`, comment-only continuation lines).

struct YamlLeaf {
  std::string value;    ///< as written
  std::string comment;  ///< text after '#', trimmed
};

/// "section.sub.key" -> leaf, for every `key: value` line.
std::map<std::string, YamlLeaf> yamlLeaves(const std::string& text) {
  std::map<std::string, YamlLeaf> out;
  std::vector<std::pair<int, std::string>> stack;  // indent, section name
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#' || t[0] == '-') continue;
    const int indent = int(line.find_first_not_of(' '));
    const auto colon = t.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = t.substr(0, colon);
    std::string rest = t.substr(colon + 1);
    std::string comment;
    const auto hash = rest.find(" #");
    if (hash != std::string::npos) {
      comment = trim(rest.substr(hash + 2));
      rest = rest.substr(0, hash);
    }
    rest = trim(rest);
    while (!stack.empty() && stack.back().first >= indent) stack.pop_back();
    std::string path;
    for (const auto& s : stack) path += s.second + ".";
    if (rest.empty()) {
      stack.emplace_back(indent, key);
    } else {
      out[path + key] = {rest, comment};
    }
  }
  return out;
}

/// `skip`: keys of the table the node derives from another section (not in the yaml).
template <class P>
void expectYamlSection(const std::map<std::string, YamlLeaf>& leaves, const std::string& section,
                       std::set<std::string>& covered, const std::set<std::string>& skip = {}) {
  static const P defaults{};
  for (const ParamDecl<P>& d : paramTable<P>()) {
    const std::string key = section + d.key;
    if (skip.count(d.key)) {
      EXPECT_EQ(leaves.count(key), 0u) << "config/propeml.yaml has " << key << ", which the node derives";
      continue;
    }
    covered.insert(key);
    const auto it = leaves.find(key);
    if (it == leaves.end()) {
      ADD_FAILURE() << "config/propeml.yaml lacks " << key;
      continue;
    }
    const std::string& c = it->second.comment;
    const std::string type = d.typeText();
    EXPECT_TRUE(c == type || c.rfind(type + ". ", 0) == 0)
        << key << ": the comment must start with '" << type << ".'; it is '" << c << "'";
    std::string v = it->second.value;
    if (d.numeric()) {
      EXPECT_DOUBLE_EQ(std::stod(v), d.number(defaults)) << key;
    } else {
      if (v.size() >= 2 && v.front() == '"' && v.back() == '"') v = v.substr(1, v.size() - 2);
      const std::string want = d.valueText(defaults);
      EXPECT_EQ(v, want == "\"\"" ? "" : want) << key;
    }
  }
}

TEST(ParamTable, ConfigYamlMatchesTheTables) {
  const auto leaves = yamlLeaves(readFile(std::string(PROPEML_SOURCE_DIR) + "/config/propeml.yaml"));
  ASSERT_GT(leaves.size(), 40u);
  std::set<std::string> covered;
  expectYamlSection<MapParams>(leaves, "map.", covered);
  expectYamlSection<FeatureParams>(leaves, "features.", covered);
  expectYamlSection<TrackParams>(leaves, "sampling.", covered);
  expectYamlSection<ReplayParams>(leaves, "sampling.", covered);
  expectYamlSection<LearningParams>(leaves, "learning.", covered);
  expectYamlSection<MlpParams>(leaves, "learning.mlp.", covered);
  expectYamlSection<UncertaintyParams>(leaves, "learning.uncertainty.", covered);
  expectYamlSection<SignalMapParams>(leaves, "signal_map.", covered);
  expectYamlSection<TopViewParams>(leaves, "top_view.", covered);
  expectYamlSection<RadioGraphParams>(leaves, "radio_graph.", covered, {"connectivity_threshold_dbm"});
  expectYamlSection<CellGraphParams>(leaves, "planning.", covered, {"resolution_m"});
  expectYamlSection<RelayAdviceParams>(leaves, "relay_advice.", covered);
  expectYamlSection<ScanStoreParams>(leaves, "scan_store.", covered);
  // Every key of these sections is a table's (the node's own keys aside).
  const std::set<std::string> node_keys = {"sampling.noise_floor_dbm", "sampling.max_keyframe_gap_s"};
  for (const auto& [key, leaf] : leaves) {
    for (const char* s : {"map.", "features.", "sampling.", "learning.", "signal_map.", "top_view.", "radio_graph.",
                          "planning.", "relay_advice.", "scan_store."}) {
      if (key.rfind(s, 0) == 0 && !covered.count(key) && !node_keys.count(key)) {
        ADD_FAILURE() << "config/propeml.yaml has " << key << ", which no parameter table declares";
      }
    }
  }
}

template <class P>
void expectReadmeRows(const std::string& readme, const std::string& section, const std::set<std::string>& skip = {}) {
  for (const ParamDecl<P>& d : paramTable<P>()) {
    if (skip.count(d.key)) continue;
    const std::string row = markdownRow(d, section);
    EXPECT_NE(readme.find(row + "\n"), std::string::npos) << "docs/reference.md lacks the row (or it differs):\n" << row;
  }
}

TEST(ParamTable, ReadmeRowsAreTheTables) {
  const std::string readme = readFile(std::string(PROPEML_SOURCE_DIR) + "/docs/reference.md");
  ASSERT_FALSE(readme.empty());
  expectReadmeRows<MapParams>(readme, "map/");
  expectReadmeRows<FeatureParams>(readme, "features/");
  expectReadmeRows<TrackParams>(readme, "sampling/");
  expectReadmeRows<ReplayParams>(readme, "sampling/");
  expectReadmeRows<LearningParams>(readme, "learning/");
  expectReadmeRows<MlpParams>(readme, "learning/mlp/");
  expectReadmeRows<UncertaintyParams>(readme, "learning/uncertainty/");
  expectReadmeRows<SignalMapParams>(readme, "signal_map/");
  expectReadmeRows<TopViewParams>(readme, "top_view/");
  expectReadmeRows<RadioGraphParams>(readme, "radio_graph/", {"connectivity_threshold_dbm"});
  expectReadmeRows<CellGraphParams>(readme, "planning/", {"resolution_m"});
  expectReadmeRows<RelayAdviceParams>(readme, "relay_advice/");
  expectReadmeRows<ScanStoreParams>(readme, "scan_store/");
}

}  // namespace
}  // namespace propeml
