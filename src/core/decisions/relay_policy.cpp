#include "propeml/decisions/relay_policy.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <string_view>
#include <unordered_map>
#include <utility>

#include "propeml/decisions/connectivity_map.h"
#include "propeml/io/io.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/learning/online_learner.h"
#include "propeml/common/param_table.h"
#include "propeml/decisions/radio_graph.h"

namespace propeml {

// ---------------------------------------------------------------------------
// Parameters

template <>
const ParamTable<JunctionParams>& paramTable<JunctionParams>() {
  using P = JunctionParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"ring_radius_m", &P::ring_radius_m, R::leftOpen(0.0, 100.0), "m", "Radius of the ring around the robot's cell", ""},
      {"ring_width_m", &P::ring_width_m, R::leftOpen(0.0, 20.0), "m", "Width of the ring", ""},
      {"max_path_factor", &P::max_path_factor, R::closed(1.0, 10.0), "",
       "Ring cells must be reachable within this many ring radii of path", ""},
      {"min_branches", &P::min_branches, R::closed(2, 16), "", "A junction has at least this many branches", ""},
      {"min_branch_cells", &P::min_branch_cells, R::closed(1, 100), "", "Smallest group of ring cells that is a branch",
       ""},
  };
  return t;
}

template <>
const ParamTable<RelayPolicyParams>& paramTable<RelayPolicyParams>() {
  using P = RelayPolicyParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"relays_per_robot", &P::relays_per_robot, R::closed(0, 100), "", "Relays each robot carries", ""},
      {"threshold_dbm", &P::threshold_dbm, R::closed(-200.0, 50.0), "dBm", "A hop is up at this truth RSS", ""},
      {"step_s", &P::step_s, R::closed(0.1, 60.0), "s", "Replay step", ""},
      {"noise_std_db", &P::noise_std_db, R::closed(0.0, 20.0), "dB", "Measurement noise of a report", ""},
      {"sensitivity_dbm", &P::sensitivity_dbm, R::closed(-200.0, 50.0), "dBm", "Reports below this are not heard", ""},
      {"relay_tx_power_dbm", &P::relay_tx_power_dbm, R::closed(-50.0, 50.0), "dBm", "Power of a dropped relay", ""},
      {"seed", &P::seed, R::closed(0, 2147483647), "", "Seed of the measurement noise", ""},
      {"distance_m", &P::distance_m, R::leftOpen(0.0, 1e4), "m", "distance: path between drops", ""},
      {"pass_radius_m", &P::pass_radius_m, R::closed(0.0, 100.0), "m", "distance: passing a static radio", ""},
      {"junction_min_spacing_m", &P::junction_min_spacing_m, R::closed(0.0, 1e4), "m",
       "distance: least path before a junction drop", ""},
      {"junction_period_s", &P::junction_period_s, R::closed(0.1, 3600.0), "s", "distance: junction cells refresh", ""},
      {"rss_drop_dbm", &P::rss_drop_dbm, R::closed(-200.0, 50.0), "dBm", "rss: drop below this from every radio", ""},
      {"advice_lookahead_s", &P::advice_lookahead_s, R::closed(0.0, 3600.0), "s",
       "propeml: the goal is the robot's route this far ahead", ""},
      {"ladder_start_dbm", &P::ladder_start_dbm, R::closed(-200.0, 50.0), "dBm", "rss_ladder: first step", ""},
      {"ladder_step_db", &P::ladder_step_db, R::closed(0.0, 100.0), "dB", "rss_ladder: step down per relay", ""},
      {"ladder_floor_dbm", &P::ladder_floor_dbm, R::closed(-200.0, 50.0), "dBm", "rss_ladder: lowest step", ""},
      {"marble_first_m", &P::marble_first_m, R::closed(0.0, 1e4), "m", "marble: route before the first drop", ""},
      {"marble_base_clear_m", &P::marble_base_clear_m, R::closed(0.0, 1e4), "m", "marble: no drop this near a base",
       ""},
      {"marble_spacing_m", &P::marble_spacing_m, R::leftOpen(0.0, 1e4), "m",
       "marble: drop when no static radio is this near", ""},
      {"marble_junction_clear_m", &P::marble_junction_clear_m, R::closed(0.0, 1e4), "m",
       "marble: junction drop unless a static radio is this near", ""},
      {"marble_turn_clear_m", &P::marble_turn_clear_m, R::closed(0.0, 1e4), "m",
       "marble: turn drop unless a static radio is this near", ""},
      {"marble_turn_move_m", &P::marble_turn_move_m, R::leftOpen(0.0, 100.0), "m", "marble: movement of a turn", ""},
      {"marble_turn_deg", &P::marble_turn_deg, R::closed(0.0, 180.0), "deg", "marble: heading change of a turn", ""},
      {"min_relay_spacing_m", &P::min_relay_spacing_m, R::closed(0.0, 100.0), "m",
       "No drop this near another static radio", ""},
      {"augment_silence_s", &P::augment_silence_s, R::closed(0.0, 3600.0), "s", "Noise-floor samples after this silence",
       ""},
      {"noise_floor_dbm", &P::noise_floor_dbm, R::closed(-200.0, 50.0), "dBm", "Noise floor of augmented samples", ""},
  };
  return t;
}

void JunctionParams::validate() const { checkRanges(*this, "junction."); }

void RelayPolicyParams::validate() const {
  checkRanges(*this, "relays.");
  junction.validate();
  advice.validate();
  cells.validate();
}

const char* toString(RelayPolicyKind k) {
  switch (k) {
    case RelayPolicyKind::kDistance:
      return "distance";
    case RelayPolicyKind::kRss:
      return "rss";
    case RelayPolicyKind::kRssLadder:
      return "rss_ladder";
    case RelayPolicyKind::kMarble:
      return "marble";
    case RelayPolicyKind::kPropeml:
      return "propeml";
    case RelayPolicyKind::kOracle:
      return "oracle";
  }
  return "?";
}

std::vector<RelayPolicyKind> allRelayPolicies() {
  return {RelayPolicyKind::kDistance, RelayPolicyKind::kRss,     RelayPolicyKind::kRssLadder,
          RelayPolicyKind::kMarble,   RelayPolicyKind::kPropeml, RelayPolicyKind::kOracle};
}

Expected<RelayPolicyKind> parseRelayPolicy(const std::string& name) {
  std::string names;
  for (auto k : allRelayPolicies()) {
    if (name == toString(k)) return k;
    names += (names.empty() ? "" : ", ") + std::string(toString(k));
  }
  return Expected<RelayPolicyKind>::failure("unknown policy '" + name + "' (" + names + ")");
}

// ---------------------------------------------------------------------------
// Truth table

Expected<void> TruthLinks::setPoints(TruthLinks& t, std::vector<RoutePoint> points) {
  using E = Expected<void>;
  if (points.empty()) return E::failure("no route point");
  if (points.size() >= (std::size_t(1) << 31)) return E::failure("too many route points");
  for (std::size_t i = 0; i < points.size(); ++i) {
    const RoutePoint& p = points[i];
    if (p.id.empty()) return E::failure("route point " + std::to_string(i) + ": empty id");
    if (!p.position_m.allFinite() || !std::isfinite(p.t_s)) return E::failure("route point '" + p.id + "': not finite");
    if (!t.index_.emplace(p.id, i).second) return E::failure("route point '" + p.id + "' given twice");
    if (!p.robot_id.empty()) t.by_robot_[p.robot_id].push_back(i);
  }
  t.points_ = std::move(points);
  for (auto& [robot, idx] : t.by_robot_) {
    std::stable_sort(idx.begin(), idx.end(),
                     [&t](std::size_t a, std::size_t b) { return t.points_[a].t_s < t.points_[b].t_s; });
  }
  return E::success();
}

std::optional<TruthLinks::Link> TruthLinks::setLinks(TruthLinks& t, std::vector<Link> links) {
  auto rowOf = [](const Link& x) { return x.row & ~kSwapped; };
  auto before = [&rowOf](const Link& x, const Link& y) {
    if (x.lo != y.lo) return x.lo < y.lo;
    if (x.hi != y.hi) return x.hi < y.hi;
    return rowOf(x) < rowOf(y);
  };
  if (!std::is_sorted(links.begin(), links.end(), before)) std::sort(links.begin(), links.end(), before);
  // a pair given twice: the first row (in the rows' order) that repeats a pair
  std::optional<Link> twice;
  for (std::size_t k = 1; k < links.size(); ++k) {
    if (links[k].lo != links[k - 1].lo || links[k].hi != links[k - 1].hi) continue;
    if (!twice || rowOf(links[k]) < rowOf(*twice)) twice = links[k];
  }
  if (twice) return twice;
  t.row_start_.assign(t.points_.size() + 1, 0);
  t.link_to_.resize(links.size());
  t.link_gain_db_.resize(links.size());
  for (std::size_t k = 0; k < links.size(); ++k) {
    ++t.row_start_[links[k].lo + 1];
    t.link_to_[k] = links[k].hi;
    t.link_gain_db_[k] = links[k].gain_db;
  }
  for (std::size_t i = 0; i < t.points_.size(); ++i) t.row_start_[i + 1] += t.row_start_[i];
  return std::nullopt;
}

Expected<TruthLinks> TruthLinks::create(std::vector<RoutePoint> points, const std::vector<Gain>& gains) {
  using E = Expected<TruthLinks>;
  TruthLinks t;
  if (auto st = setPoints(t, std::move(points)); !st) return E::failure(st.error());
  if (gains.size() >= (std::size_t(1) << 31)) return E::failure("too many links");
  std::vector<Link> links;
  links.reserve(gains.size());
  for (std::size_t r = 0; r < gains.size(); ++r) {
    const Gain& g = gains[r];
    const long a = t.find(g.a), b = t.find(g.b);
    if (a < 0 || b < 0) return E::failure("link " + g.a + "," + g.b + ": unknown point '" + (a < 0 ? g.a : g.b) + "'");
    if (a == b) return E::failure("link " + g.a + "," + g.b + ": a point with itself");
    if (!std::isfinite(g.path_gain_db)) return E::failure("link " + g.a + "," + g.b + ": path gain not finite");
    links.push_back({std::uint32_t(std::min(a, b)), std::uint32_t(std::max(a, b)), float(g.path_gain_db),
                     std::uint32_t(r)});
  }
  if (const auto twice = setLinks(t, std::move(links))) {
    const Gain& g = gains[twice->row & ~kSwapped];
    return E::failure("link " + g.a + "," + g.b + " given twice");
  }
  return t;
}

Expected<TruthLinks> TruthLinks::load(const std::string& directory) {
  using E = Expected<TruthLinks>;
  auto rp = CsvTable::read(joinPath(directory, "route_points.csv"));
  if (!rp) return E::failure(rp.error() + " (the truth table: scripts/sim/run.sh --truth-links-only)");
  if (auto st = rp->requireColumns({"point_id", "x_m", "y_m", "z_m"}); !st) return E::failure(st.error());
  const bool has_robot = rp->has("robot_id"), has_t = rp->has("t_s");
  std::vector<RoutePoint> points;
  points.reserve(rp->rows());
  for (std::size_t r = 0; r < rp->rows(); ++r) {
    RoutePoint p;
    p.id = rp->text(r, "point_id");
    const char* cols[3] = {"x_m", "y_m", "z_m"};
    for (int k = 0; k < 3; ++k) {
      auto v = rp->number(r, cols[k]);
      if (!v) return E::failure(v.error());
      p.position_m[k] = v.value();
    }
    if (has_robot) p.robot_id = rp->text(r, "robot_id");
    if (has_t) {
      auto v = rp->number(r, "t_s");
      if (!v) return E::failure(v.error());
      p.t_s = v.value();
    }
    if (p.id.empty()) return E::failure(rp->name() + ":" + std::to_string(rp->line(r)) + ": empty point_id");
    points.push_back(std::move(p));
  }
  TruthLinks t;
  if (auto st = setPoints(t, std::move(points)); !st) return E::failure(directory + ": " + st.error());
  // the links row by row: the points by id (views of the points' own ids), no row kept as text
  auto opened = CsvReader::open(joinPath(directory, "truth_links.csv"));
  if (!opened) return E::failure(opened.error());
  CsvReader* tl = &opened.value();
  if (auto st = tl->requireColumns({"a", "b", "path_gain_db"}); !st) return E::failure(st.error());
  const std::size_t col_a = std::size_t(tl->column("a")), col_b = std::size_t(tl->column("b")),
                    col_g = std::size_t(tl->column("path_gain_db"));
  std::unordered_map<std::string_view, std::uint32_t> id_index;
  id_index.reserve(t.points_.size());
  for (std::size_t i = 0; i < t.points_.size(); ++i) id_index.emplace(t.points_[i].id, std::uint32_t(i));
  auto where = [tl](std::string_view a, std::string_view b) {
    return tl->name() + ":" + std::to_string(tl->line()) + ": link " + std::string(a) + "," + std::string(b);
  };
  std::vector<Link> links;
  std::vector<std::string_view> cells;
  while (true) {
    auto more = tl->next(cells);
    if (!more) return E::failure(more.error());
    if (!more.value()) break;
    const auto g = tl->number(cells[col_g], "path_gain_db");
    if (!g) return E::failure(g.error());
    const std::string_view a = cells[col_a], b = cells[col_b];
    const auto ia = id_index.find(a), ib = id_index.find(b);
    if (ia == id_index.end() || ib == id_index.end()) {
      return E::failure(where(a, b) + ": unknown point '" + std::string(ia == id_index.end() ? a : b) + "'");
    }
    if (ia->second == ib->second) return E::failure(where(a, b) + ": a point with itself");
    if (tl->line() < 0 || std::uint32_t(tl->line()) >= kSwapped) return E::failure(where(a, b) + ": too many lines");
    const bool swapped = ia->second > ib->second;
    links.push_back({std::min(ia->second, ib->second), std::max(ia->second, ib->second), float(g.value()),
                     std::uint32_t(tl->line()) | (swapped ? kSwapped : 0u)});
  }
  if (const auto twice = setLinks(t, std::move(links))) {
    // the line of the repetition, its ids as that row names them
    const bool swapped = (twice->row & kSwapped) != 0;
    const std::string& a = t.points_[swapped ? twice->hi : twice->lo].id;
    const std::string& b = t.points_[swapped ? twice->lo : twice->hi].id;
    return E::failure(tl->name() + ":" + std::to_string(twice->row & ~kSwapped) + ": link " + a + "," + b +
                      " given twice");
  }
  return t;
}

long TruthLinks::find(const std::string& id) const {
  const auto it = index_.find(id);
  return it == index_.end() ? -1 : long(it->second);
}

double TruthLinks::gainDb(std::size_t i, std::size_t j) const {
  if (i == j) return std::numeric_limits<double>::infinity();
  if (i > j) std::swap(i, j);
  if (j >= points_.size()) return -std::numeric_limits<double>::infinity();
  const auto first = link_to_.begin() + std::ptrdiff_t(row_start_[i]);
  const auto last = link_to_.begin() + std::ptrdiff_t(row_start_[i + 1]);
  const auto it = std::lower_bound(first, last, std::uint32_t(j));
  if (it == last || *it != j) return -std::numeric_limits<double>::infinity();
  return double(link_gain_db_[std::size_t(it - link_to_.begin())]);
}

std::size_t TruthLinks::nearest(const Eigen::Vector3d& p) const {
  std::size_t best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < points_.size(); ++i) {
    const double d = (points_[i].position_m - p).squaredNorm();
    if (d < best_d) {
      best_d = d;
      best = i;
    }
  }
  return best;
}

std::size_t TruthLinks::robotPoint(const std::string& robot_id, const Eigen::Vector3d& p, double t_s) const {
  const auto it = by_robot_.find(robot_id);
  std::size_t best = points_.size();
  double best_d = std::numeric_limits<double>::infinity();
  if (it != by_robot_.end()) {
    for (std::size_t i : it->second) {
      if (points_[i].t_s > t_s) break;
      const double d = (points_[i].position_m - p).squaredNorm();
      if (d < best_d) {
        best_d = d;
        best = i;
      }
    }
  }
  return best < points_.size() ? best : nearest(p);
}

std::vector<std::size_t> TruthLinks::passedPoints(const std::string& robot_id, double t_s) const {
  std::vector<std::size_t> out;
  const auto it = by_robot_.find(robot_id);
  if (it == by_robot_.end()) return out;
  for (std::size_t i : it->second) {
    if (points_[i].t_s > t_s) break;
    out.push_back(i);
  }
  return out;
}

// ---------------------------------------------------------------------------
// Truth connectivity

double truthHopRssDbm(const TruthLinks& truth, std::size_t point_a, double power_a_dbm, std::size_t point_b,
                      double power_b_dbm) {
  return std::min(power_a_dbm, power_b_dbm) + truth.gainDb(point_a, point_b);
}

std::vector<bool> truthConnectedStatics(const TruthLinks& truth, const std::vector<TruthRadio>& statics,
                                        double threshold_dbm) {
  std::vector<bool> conn(statics.size(), false);
  std::deque<std::size_t> queue;
  for (std::size_t i = 0; i < statics.size(); ++i) {
    if (statics[i].is_base) {
      conn[i] = true;
      queue.push_back(i);
    }
  }
  while (!queue.empty()) {
    const std::size_t i = queue.front();
    queue.pop_front();
    for (std::size_t j = 0; j < statics.size(); ++j) {
      if (conn[j]) continue;
      if (truthHopRssDbm(truth, statics[i].point, statics[i].tx_power_dbm, statics[j].point,
                         statics[j].tx_power_dbm) >= threshold_dbm) {
        conn[j] = true;
        queue.push_back(j);
      }
    }
  }
  return conn;
}

bool truthRobotConnected(const TruthLinks& truth, const std::vector<TruthRadio>& statics,
                         const std::vector<bool>& connected, std::size_t point, double tx_power_dbm,
                         double threshold_dbm) {
  for (std::size_t i = 0; i < statics.size() && i < connected.size(); ++i) {
    if (!connected[i]) continue;
    if (truthHopRssDbm(truth, point, tx_power_dbm, statics[i].point, statics[i].tx_power_dbm) >= threshold_dbm) {
      return true;
    }
  }
  return false;
}

DropTruth truthAtDrop(const TruthLinks& truth, const std::vector<TruthRadio>& statics,
                      const std::vector<bool>& connected, std::size_t point, double relay_power_dbm,
                      double threshold_dbm) {
  DropTruth d;
  for (std::size_t i = 0; i < statics.size(); ++i) {
    const double rss = truthHopRssDbm(truth, point, relay_power_dbm, statics[i].point, statics[i].tx_power_dbm);
    if (d.best_any_radio < 0 || rss > d.best_any_hop_rss_dbm) {
      d.best_any_radio = int(i);
      d.best_any_hop_rss_dbm = rss;
    }
    if (i < connected.size() && connected[i] && (d.best_radio < 0 || rss > d.best_hop_rss_dbm)) {
      d.best_radio = int(i);
      d.best_hop_rss_dbm = rss;
    }
  }
  d.connected = d.best_radio >= 0 && d.best_hop_rss_dbm >= threshold_dbm;
  return d;
}

TruthLinkState truthRobotLinkState(const TruthLinks& truth, const std::vector<TruthRadio>& statics,
                                   const std::vector<bool>& connected, std::size_t point, double tx_power_dbm,
                                   double threshold_dbm, std::vector<std::size_t>* linked) {
  if (linked) linked->clear();
  bool any = false, conn = false;
  for (std::size_t i = 0; i < statics.size(); ++i) {
    if (truthHopRssDbm(truth, point, tx_power_dbm, statics[i].point, statics[i].tx_power_dbm) < threshold_dbm) continue;
    any = true;
    if (i < connected.size() && connected[i]) conn = true;
    if (linked) linked->push_back(i);
  }
  return conn ? TruthLinkState::kConnected : any ? TruthLinkState::kStranded : TruthLinkState::kNoLink;
}

void summarizeDrops(const std::vector<RelayDrop>& drops, double threshold_dbm, RelayDiagnostic& out) {
  for (const RelayDrop& d : drops) {
    if (std::isfinite(d.predicted_p_connected)) ++out.drops_predicted;
    if (d.truth_connected) ++out.drops_connected;
    if (!d.false_confident) continue;
    ++out.false_confident;
    if (d.predicted_first_radio.empty() || std::isnan(d.truth_first_hop_rss_dbm)) {
      ++out.false_confident_no_first;
    } else if (d.truth_first_hop_rss_dbm < threshold_dbm) {
      ++out.false_confident_first_hop;
    } else {
      ++out.false_confident_upstream;
    }
  }
}

// ---------------------------------------------------------------------------
// Junctions

int countBranches(const CellGraph& graph, std::size_t cell, const JunctionParams& params) {
  if (cell >= graph.size()) return 0;
  const Eigen::Vector3d c = graph.cell(cell);
  const double r = params.ring_radius_m, half = params.ring_width_m / 2.0;
  const double max_path = params.max_path_factor * r;
  // Dijkstra from the cell, bounded by max_path (the graph may be large).
  std::map<std::size_t, double> dist;
  using QE = std::pair<double, std::size_t>;
  std::vector<QE> heap{{0.0, cell}};
  dist[cell] = 0.0;
  std::set<std::size_t> ring;
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), std::greater<QE>());
    const auto [d, i] = heap.back();
    heap.pop_back();
    if (d > dist[i]) continue;
    const double h = (graph.cell(i) - c).head<2>().norm();
    if (std::abs(h - r) <= half) ring.insert(i);
    for (const auto& [j, w] : graph.neighbours(i)) {
      const double nd = d + w;
      if (nd > max_path) continue;
      auto it = dist.find(j);
      if (it != dist.end() && it->second <= nd) continue;
      dist[j] = nd;
      heap.push_back({nd, j});
      std::push_heap(heap.begin(), heap.end(), std::greater<QE>());
    }
  }
  // Connected groups of ring cells (moves between ring cells only).
  std::set<std::size_t> seen;
  int branches = 0;
  for (std::size_t s : ring) {
    if (seen.count(s)) continue;
    int n = 0;
    std::vector<std::size_t> stack{s};
    seen.insert(s);
    while (!stack.empty()) {
      const std::size_t i = stack.back();
      stack.pop_back();
      ++n;
      for (const auto& [j, w] : graph.neighbours(i)) {
        (void)w;
        if (ring.count(j) && seen.insert(j).second) stack.push_back(j);
      }
    }
    if (n >= params.min_branch_cells) ++branches;
  }
  return branches;
}

// ---------------------------------------------------------------------------
// Reliability

void ReliabilityTable::add(double p, bool outcome) {
  if (std::isnan(p)) return;
  p = std::clamp(p, 0.0, 1.0);
  const int b = std::min(kBins - 1, int(p * kBins));
  ++n[std::size_t(b)];
  sum_p[std::size_t(b)] += p;
  if (outcome) ++n_true[std::size_t(b)];
}

std::size_t ReliabilityTable::total() const {
  std::size_t t = 0;
  for (std::size_t v : n) t += v;
  return t;
}

double ReliabilityTable::ece() const {
  const std::size_t all = total();
  if (all == 0) return std::numeric_limits<double>::quiet_NaN();
  double e = 0.0;
  for (std::size_t b = 0; b < n.size(); ++b) {
    if (n[b] == 0) continue;
    const double nb = double(n[b]);
    e += nb / double(all) * std::fabs(sum_p[b] / nb - double(n_true[b]) / nb);
  }
  return e;
}

// ---------------------------------------------------------------------------
// The replay with a policy in the loop

namespace {

constexpr double kPi = 3.14159265358979323846;
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

/// A deterministic N(0, 1) draw of (seed, a, b, c): splitmix64 and Box-Muller.
double hashedNormal(std::uint64_t seed, std::uint64_t a, std::uint64_t b, std::uint64_t c) {
  auto mix = [](std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ULL;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
    return x ^ (x >> 31);
  };
  const std::uint64_t h1 = mix(seed ^ mix(a ^ mix(b ^ mix(c))));
  const std::uint64_t h2 = mix(h1 ^ 0x5851f42d4c957f2dULL);
  const double u1 = (double(h1 >> 11) + 0.5) * (1.0 / 9007199254740992.0);
  const double u2 = double(h2 >> 11) * (1.0 / 9007199254740992.0);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

enum class Walk { kRoute, kBack, kForth };

struct RobotState {
  std::string id;
  double tx_power_dbm = 20.0;
  int relays_left = 0, dropped = 0;
  double last_drop_t = 0.0;  ///< mission time of its last drop (the mission's start before the first)
  // route time (see the file comment)
  Walk walk = Walk::kRoute;
  double route_t = 0.0, delay_s = 0.0;
  double turn_route_t = 0.0;  ///< go_back: where the walk back started (route time)
  double target_route_t = 0.0;
  std::size_t target_point = 0;
  double walk_started_t = 0.0;
  RelayDrop pending;  ///< go_back: the drop's diagnostic, taken when advised
  double max_route_t = -std::numeric_limits<double>::infinity();  ///< scans up to here are in the map
  std::size_t next_scan = 0;                                       ///< into its own scans
  bool known = false;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  std::size_t point = 0;
  bool have_last = false;
  Eigen::Vector3d last_position = Eigen::Vector3d::Zero();
  double path_since_static_m = 0.0, path_total_m = 0.0;
  // marble's turn test
  bool have_heading = false;
  Eigen::Vector3d heading_anchor = Eigen::Vector3d::Zero();
  double heading_rad = 0.0;
  bool turned = false;
  double best_static_rss_dbm = -std::numeric_limits<double>::infinity();  ///< this step, noisy
  bool heard_chain = false;  ///< at its step before: a static radio at the connectivity threshold
  /// What it heard from the static radios at its route points (the node's
  /// memory of a robot's recent route, fed at the route point it stands on).
  RouteLinks route;
  /// propeml: the advice given at this step ("" before the step's decision), for the timeline
  std::string advised;
  double advised_p = std::numeric_limits<double>::quiet_NaN();  ///< ... its robot_p_connected
};

struct StaticState {
  std::string id;
  TruthRadio radio;
  double on_air_since_s = -std::numeric_limits<double>::infinity();  ///< its drop (bases: from the start)
};

struct Report {
  std::string tx, rx;
  double t_s, rss_dbm, tx_power_dbm;
};

class RelaySimulation {
 public:
  RelaySimulation(const Mission& mission, const TruthLinks& truth, const RelayPolicyParams& params,
                  const MapParams& map_params, const FeatureParams& feature_params, OnlineLearner* learner,
                  const PathLossModel* diagnostic_model, OccupancyMap* shared_map = nullptr, bool integrates = true)
      : mission_(mission),
        truth_(truth),
        p_(params),
        feature_params_(feature_params),
        learner_(learner),
        diagnostic_model_(diagnostic_model),
        tracks_(mission, TrackParams()),
        own_map_(shared_map ? nullptr : std::make_unique<OccupancyMap>(map_params)),
        map_(shared_map ? *shared_map : *own_map_),
        integrates_(integrates || !shared_map),
        extractor_(feature_params) {
    cgp_.resolution_m = p_.cells.resolution_m;
    // the node's 0.6 m step per 1 m cell: the same slope on the coarser cells
    cgp_.max_step_m = std::min(10.0, 0.6 * p_.cells.resolution_m);
    cgp_.snap_distance_m = std::min(100.0, std::max(cgp_.snap_distance_m, 1.5 * p_.cells.resolution_m));
    rgp_.connectivity_threshold_dbm = p_.threshold_dbm;
    rgp_.measurement_std_db = std::max(1e-3, std::min(50.0, std::max(p_.noise_std_db, 1.0)));
    res_.diagnostic.p_drop = p_.advice.p_drop;
  }

  Expected<RelayPolicyResult> run();
  /// run() in parts: start(), then step(k) for k = 0, 1, ... while it
  /// returns true, then finish().
  Expected<void> start();
  Expected<bool> step(std::size_t k);
  RelayPolicyResult finish();
  /// Each robot's largest route time so far (what its scans entered the map by).
  std::vector<double> maxRouteTimes() const;
  double seconds() const { return seconds_; }

 private:
  using E = Expected<RelayPolicyResult>;
  Expected<void> setUp();
  void integrateScans(double t);
  void placeRobots(double t);
  void hearReports(double t, std::size_t step);
  const PathLossModel* currentModel(std::shared_ptr<const ModelSet>& keep) const;
  /// The node's radio graph of the static radios (and the robots); with
  /// `planned`, also the relays robots are walking back to drop (committed
  /// drops: the advice for the other robots counts them as in place).
  Expected<RadioGraph> radioGraph(const PathLossModel& model, double t, bool with_robots, bool planned = false) const;
  std::vector<StaticState> plannedStatics() const;
  std::vector<TruthRadio> truthRadios() const;
  bool occupied(std::size_t point) const;
  double nearestStaticM(const Eigen::Vector3d& p, bool bases_only) const;
  void dropRelay(RobotState& rb, std::size_t point, double t, const std::string& reason, RelayDrop d);
  void predictDrop(const PathLossModel& model, const RadioGraph& rg, const Eigen::Vector3d& advised,
                   std::size_t point, RelayDrop& d) const;
  /// P(a relay at the route point reaches a base) from what the robot measured there (measuredRelayProbability).
  double pointProbability(const RadioGraph& rg, const RobotState& rb, std::size_t point,
                          const LinkProbabilityFn& p_link) const;
  MeasuredLinkParams measuredLinkParams() const;
  void startWalkBack(RobotState& rb, std::size_t point, double t, RelayDrop d);
  /// Walks back to the advice's retreat point (RetreatAdvice): the robot's passed route point there.
  void retreat(const PathLossModel& model, const RadioGraph& rg, RobotState& rb,
               const std::vector<std::size_t>& passed, const RetreatAdvice& r, double t);
  void advanceWalk(RobotState& rb, double t);
  bool junctionAt(const RobotState& rb, double t);
  Expected<void> decideRules(double t);
  Expected<void> decidePropeml(double t);
  /// The node's connectivity state (the signal-map worker's) in cm_: computed
  /// at a periodic refresh (`refresh_due`, every cells.refresh_period_s) and
  /// again when a static radio was added since (a relay announced triggers a
  /// refresh); the advice between refreshes reads the latest one, as
  /// ~relay_advice and ~suggest_relay do.
  Expected<void> keepConnectivity(const PathLossModel& model, double t, bool refresh_due);
  /// The connectivity map (and the graph its cells connect through) with the
  /// static radios as they are now; empty when it has no cell.
  Expected<void> connectivityNow(const PathLossModel& model, double t, std::optional<ConnectivityMap>& cm,
                                 std::optional<RadioGraph>& graph);
  /// Where the robot can drop: cells near its own past route points with no
  /// static radio there, and its own point (drop_now).
  std::vector<bool> droppableCells(const ConnectivityMap& cm, const RobotState& rb,
                                   const std::vector<std::size_t>& passed);
  /// The diagnostic: the robot's predicted connection against the truth now.
  void noteAdviceAgainstTruth(const RelayAdvice& adv, const RobotState& rb);
  /// The free past route point nearest `position` (none: every one is taken).
  std::optional<std::size_t> nearestFreePoint(const std::vector<std::size_t>& passed,
                                              const Eigen::Vector3d& position);
  void decideOracle(double t);
  void scoreStep(double t);

  const Mission& mission_;
  const TruthLinks& truth_;
  const RelayPolicyParams p_;
  const FeatureParams feature_params_;
  OnlineLearner* learner_;
  const PathLossModel* diagnostic_model_;
  RadioTracks tracks_;
  std::unique_ptr<OccupancyMap> own_map_;  // null: a map shared with other policies
  OccupancyMap& map_;
  bool integrates_;  // false: another policy integrates the shared map's scans
  LinkFeatureExtractor extractor_;
  double seconds_ = 0.0;  // wall time in step()
  CellGraphParams cgp_;
  RadioGraphParams rgp_;
  RelayPolicyResult res_;
  std::vector<RobotState> robots_;
  std::vector<StaticState> statics_;  // the bases, then the drops in order
  std::size_t n_bases_ = 0;
  std::map<std::string, std::vector<std::size_t>> scans_by_robot_;  // indices into mission.scans
  std::vector<std::size_t> other_scans_;                           // scans of no robot
  std::size_t next_other_scan_ = 0;
  std::deque<Report> reports_;  // within the measurement window, reports and silence
  std::map<std::pair<std::string, std::string>, double> last_heard_;
  double next_advice_ = 0.0, next_junction_cells_ = 0.0;
  std::unique_ptr<CellGraph> junction_graph_;
  SignalMapCache cells_cache_;  // propeml: the connectivity map's incremental refresh (connectivityNow)
  // propeml: the node's connectivity state, the latest refresh (decidePropeml)
  static constexpr double kNoMap_s = -std::numeric_limits<double>::infinity();
  std::optional<ConnectivityMap> cm_;
  std::optional<RadioGraph> cm_graph_;  // the graph its cells connect through
  std::size_t cm_statics_ = 0;          // the static radios it was computed with
  double cm_time_ = kNoMap_s;           // when it was computed (kNoMap_s: not yet)
  double next_refresh_ = 0.0;           // the next periodic refresh
};

Expected<void> RelaySimulation::setUp() {
  using V = Expected<void>;
  for (const Radio& r : mission_.radios) {
    if (r.kind == RadioKind::kRobot) {
      RobotState s;
      s.route = RouteLinks(p_.advice.route_place_radius_m, std::size_t(p_.advice.route_max_places));
      s.id = r.id;
      s.tx_power_dbm = r.tx_power_dbm;
      s.relays_left = p_.relays_per_robot;
      robots_.push_back(s);
    } else if (r.kind == RadioKind::kBase) {
      StaticState s;
      s.id = r.id;
      s.radio.tx_power_dbm = r.tx_power_dbm;
      s.radio.is_base = true;
      const long pt = truth_.find(r.id);
      if (pt >= 0) {
        s.radio.point = std::size_t(pt);
      } else {
        const auto it = mission_.poses.find(r.id);
        if (it == mission_.poses.end() || it->second.empty()) {
          return V::failure("base '" + r.id + "' is neither a route point nor has a pose");
        }
        s.radio.point = truth_.nearest(it->second.front().position);
      }
      statics_.push_back(s);
    }
  }
  if (statics_.empty()) return V::failure("the mission has no base station");
  if (robots_.empty()) return V::failure("the mission has no robot");
  n_bases_ = statics_.size();
  for (std::size_t i = 0; i < mission_.scans.size(); ++i) {
    const std::string& id = mission_.scans[i].robot_id;
    bool robot = false;
    for (const RobotState& rb : robots_) robot = robot || rb.id == id;
    if (robot) {
      scans_by_robot_[id].push_back(i);
    } else {
      other_scans_.push_back(i);
    }
  }
  return V::success();
}

std::vector<TruthRadio> RelaySimulation::truthRadios() const {
  std::vector<TruthRadio> v;
  v.reserve(statics_.size());
  for (const StaticState& s : statics_) v.push_back(s.radio);
  return v;
}

bool RelaySimulation::occupied(std::size_t point) const {
  const Eigen::Vector3d& p = truth_.point(point).position_m;
  for (const StaticState& s : statics_) {
    if (s.radio.point == point || (truth_.point(s.radio.point).position_m - p).norm() <= p_.min_relay_spacing_m) {
      return true;
    }
  }
  return false;
}

double RelaySimulation::nearestStaticM(const Eigen::Vector3d& p, bool bases_only) const {
  double best = std::numeric_limits<double>::infinity();
  for (const StaticState& s : statics_) {
    if (bases_only && !s.radio.is_base) continue;
    best = std::min(best, (truth_.point(s.radio.point).position_m - p).norm());
  }
  return best;
}

void RelaySimulation::integrateScans(double t) {
  auto insert = [this](const ScanRecord& scan) {
    auto pts = loadPcd(scan.path);
    if (!pts) {
      res_.warnings.push_back(pts.error() + " (scan skipped)");
      return;
    }
    auto ins = map_.insertScan(scan.origin, pts.value());
    if (!ins) res_.warnings.push_back("scans.csv:" + std::to_string(scan.line) + ": " + ins.error());
  };
  while (next_other_scan_ < other_scans_.size() && mission_.scans[other_scans_[next_other_scan_]].t_s <= t) {
    insert(mission_.scans[other_scans_[next_other_scan_++]]);
  }
  for (RobotState& rb : robots_) {
    const auto it = scans_by_robot_.find(rb.id);
    if (it == scans_by_robot_.end()) continue;
    while (rb.next_scan < it->second.size() && mission_.scans[it->second[rb.next_scan]].t_s <= rb.max_route_t) {
      insert(mission_.scans[it->second[rb.next_scan++]]);
    }
  }
}

void RelaySimulation::advanceWalk(RobotState& rb, double t) {
  switch (rb.walk) {
    case Walk::kRoute:
      rb.route_t = t - rb.delay_s;
      break;
    case Walk::kBack:
      rb.route_t = std::max(rb.target_route_t, rb.turn_route_t - (t - rb.walk_started_t));
      break;
    case Walk::kForth: {
      // back at the turn: resume the route, late by the whole walk
      const double back_s = rb.turn_route_t - rb.target_route_t;
      rb.route_t = rb.target_route_t + (t - rb.walk_started_t - back_s);
      if (rb.route_t >= rb.turn_route_t) {
        rb.walk = Walk::kRoute;
        rb.delay_s += 2.0 * back_s;
        rb.route_t = t - rb.delay_s;
      }
      break;
    }
  }
  rb.max_route_t = std::max(rb.max_route_t, rb.route_t);
}

void RelaySimulation::placeRobots(double t) {
  for (RobotState& rb : robots_) {
    advanceWalk(rb, t);
    const RadioPosition pos = tracks_.at(rb.id, rb.route_t);
    rb.known = pos.known();
    rb.best_static_rss_dbm = -std::numeric_limits<double>::infinity();
    if (!rb.known) continue;
    rb.position = pos.position;
    rb.point = truth_.robotPoint(rb.id, rb.position, rb.route_t);
    if (rb.walk == Walk::kBack && rb.route_t <= rb.target_route_t + 1e-9) rb.point = rb.target_point;
    if (rb.have_last) {
      const double step = (rb.position - rb.last_position).norm();
      rb.path_since_static_m += step;
      if (rb.walk == Walk::kRoute) rb.path_total_m += step;
    }
    rb.last_position = rb.position;
    rb.have_last = true;
    // Passing a static radio: the path restarts there (the distance from it, so
    // the steps just after a drop do not restart it again and again).
    for (const StaticState& s : statics_) {
      const double d = (truth_.point(s.radio.point).position_m - truth_.point(rb.point).position_m).norm();
      if (d <= p_.pass_radius_m) rb.path_since_static_m = std::min(rb.path_since_static_m, d);
    }
    // marble's turns: the heading over the last marble_turn_move_m of movement
    rb.turned = false;
    if (!rb.have_heading) {
      rb.have_heading = true;
      rb.heading_anchor = rb.position;
      rb.heading_rad = std::numeric_limits<double>::quiet_NaN();
    } else if ((rb.position - rb.heading_anchor).head<2>().norm() >= p_.marble_turn_move_m) {
      const Eigen::Vector3d d = rb.position - rb.heading_anchor;
      const double h = std::atan2(d.y(), d.x());
      if (std::isfinite(rb.heading_rad)) {
        double change = std::fabs(h - rb.heading_rad);
        if (change > kPi) change = 2.0 * kPi - change;
        rb.turned = change * 180.0 / kPi >= p_.marble_turn_deg;
      }
      rb.heading_rad = h;
      rb.heading_anchor = rb.position;
    }
  }
}

void RelaySimulation::hearReports(double t, std::size_t step) {
  struct Node {
    const std::string* id;
    std::size_t point;
    double power;
    bool is_static;
    RobotState* robot;
  };
  std::vector<Node> nodes;
  for (RobotState& rb : robots_) {
    if (rb.known) nodes.push_back({&rb.id, rb.point, rb.tx_power_dbm, false, &rb});
  }
  for (const StaticState& s : statics_) nodes.push_back({&s.id, s.radio.point, s.radio.tx_power_dbm, true, nullptr});
  auto addSample = [this, t](const Node& tx, const Node& rx, double rss, bool augmented) {
    Sample s;
    s.t_s = t;
    s.tx_id = *tx.id;
    s.rx_id = *rx.id;
    s.tx = truth_.point(tx.point).position_m;
    s.rx = truth_.point(rx.point).position_m;
    auto f = extractor_.compute(map_, s.tx, s.rx);
    if (!f) return;
    s.features = f.value();
    s.rss_dbm = rss;
    s.path_loss_db = tx.power - rss;
    s.augmented = augmented;
    if (learner_->addSample(s)) {
      const UpdateReport u = learner_->updateDue();
      if (u.ran) ++res_.learner_updates;
      for (const auto& e : u.errors) res_.warnings.push_back("t = " + std::to_string(t) + " s: update of " + e + " failed");
    }
    ++(augmented ? res_.samples_augmented : res_.samples_measured);
  };
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    for (std::size_t j = i + 1; j < nodes.size(); ++j) {
      if (!nodes[i].is_static && !nodes[j].is_static && !learner_) continue;  // nothing uses them
      const auto pair_key = std::make_pair(*nodes[i].id, *nodes[j].id);
      last_heard_.emplace(pair_key, t);  // first time both present
      const double gain = truth_.gainDb(nodes[i].point, nodes[j].point);
      if (gain == std::numeric_limits<double>::infinity()) {
        // the same point: linked (as strong as it gets), nothing to learn
        last_heard_[pair_key] = t;
        for (const Node* n : {&nodes[i], &nodes[j]}) {
          const Node* other = n == &nodes[i] ? &nodes[j] : &nodes[i];
          if (n->robot && other->is_static) n->robot->best_static_rss_dbm = std::numeric_limits<double>::infinity();
        }
        continue;
      }
      // (no truth row: gain -inf, never heard: silence like any other)
      bool heard = false;
      for (int dir = 0; dir < 2; ++dir) {
        const Node& tx = dir == 0 ? nodes[i] : nodes[j];
        const Node& rx = dir == 0 ? nodes[j] : nodes[i];
        const double noise =
            p_.noise_std_db > 0 ? p_.noise_std_db * hashedNormal(std::uint64_t(p_.seed), tx.point, rx.point, step) : 0.0;
        const double rss = tx.power + gain + noise;
        if (!(rss >= p_.sensitivity_dbm)) continue;
        heard = true;
        if (tx.is_static && rx.robot) {
          rx.robot->best_static_rss_dbm = std::max(rx.robot->best_static_rss_dbm, rss);
          rx.robot->route.heard(truth_.point(rx.point).position_m, t, *tx.id, rss - tx.power);
        } else if (rx.is_static && tx.robot) {
          // the static radio heard the robot: the robot's route heard that link there too, as the
          // node's does from a report in either direction (NodeContext::addSample); the gain is the
          // link's either way, whoever sent
          tx.robot->route.heard(truth_.point(tx.point).position_m, t, *rx.id, rss - tx.power);
        }
        if (tx.is_static || rx.is_static) reports_.push_back({*tx.id, *rx.id, t, rss, tx.power});
        if (learner_) addSample(tx, rx, rss, false);
      }
      const Node* robot_end = nodes[i].robot ? &nodes[i] : nodes[j].robot ? &nodes[j] : nullptr;
      const Node* static_end = nodes[i].is_static ? &nodes[i] : nodes[j].is_static ? &nodes[j] : nullptr;
      // (a silent pair's report at the noise floor: withSilence, in radioGraph)
      if (!heard && static_end && robot_end) {
        robot_end->robot->route.silent(truth_.point(robot_end->point).position_m, t, *static_end->id);
      }
      if (heard) {
        last_heard_[pair_key] = t;
      } else if (learner_ && p_.augment_silence_s > 0 && t - last_heard_[pair_key] >= p_.augment_silence_s) {
        addSample(nodes[i], nodes[j], p_.noise_floor_dbm, true);
      }
    }
  }
  while (!reports_.empty() && reports_.front().t_s < t - rgp_.measurement_window_s) reports_.pop_front();
}

const PathLossModel* RelaySimulation::currentModel(std::shared_ptr<const ModelSet>& keep) const {
  if (!learner_) return diagnostic_model_;
  keep = learner_->models();
  return keep->find(learner_->params().default_model);
}

std::vector<StaticState> RelaySimulation::plannedStatics() const {
  std::vector<StaticState> out = statics_;
  for (const RobotState& rb : robots_) {
    if (rb.walk != Walk::kBack) continue;
    StaticState s;
    s.id = "planned_" + rb.id;
    s.radio.point = rb.target_point;
    s.radio.tx_power_dbm = p_.relay_tx_power_dbm;
    out.push_back(s);
  }
  return out;
}

Expected<RadioGraph> RelaySimulation::radioGraph(const PathLossModel& model, double t, bool with_robots,
                                                 bool planned) const {
  std::vector<RadioVertex> vertices;
  for (const StaticState& s : statics_) {
    vertices.push_back({s.id, s.radio.is_base ? RadioVertexKind::kBase : RadioVertexKind::kRelay,
                        truth_.point(s.radio.point).position_m, s.radio.tx_power_dbm, s.on_air_since_s});
  }
  if (with_robots) {
    for (const RobotState& rb : robots_) {
      if (rb.known) vertices.push_back({rb.id, RadioVertexKind::kRobot, truth_.point(rb.point).position_m, rb.tx_power_dbm});
    }
  }
  std::map<std::string, std::size_t> index;
  for (std::size_t i = 0; i < vertices.size(); ++i) index[vertices[i].id] = i;
  std::vector<LinkMeasurement> meas;
  for (const Report& r : reports_) {
    const auto a = index.find(r.tx), b = index.find(r.rx);
    if (a == index.end() || b == index.end()) continue;
    meas.push_back({a->second, b->second, r.t_s, r.rss_dbm, r.tx_power_dbm});
  }
  // the node's code (the signal-map worker: silence, then the graph)
  meas = withSilence(vertices, std::move(meas), t, rgp_.measurement_window_s, p_.noise_floor_dbm);
  // the planned relays after the silence: not on the air yet, so not silent either (predicted links only)
  if (planned) {
    const std::vector<StaticState> all = plannedStatics();
    for (std::size_t i = statics_.size(); i < all.size(); ++i) {
      vertices.push_back({all[i].id, RadioVertexKind::kRelay, truth_.point(all[i].radio.point).position_m,
                          all[i].radio.tx_power_dbm});
    }
  }
  return predictRadioGraph(map_, extractor_, model, std::move(vertices), meas, t, rgp_);
}

double RelaySimulation::pointProbability(const RadioGraph& rg, const RobotState& rb, std::size_t point,
                                         const LinkProbabilityFn& p_link) const {
  // the node's code: a relay at `point` judged from what the robot measured
  // there (its route's place at the point), else predicted
  const Eigen::Vector3d& at = truth_.point(point).position_m;
  const long place = rb.route.near(at);
  return measuredRelayProbability(rg, place >= 0 ? &rb.route.places()[std::size_t(place)] : nullptr, at, p_link,
                                  measuredLinkParams());
}

MeasuredLinkParams RelaySimulation::measuredLinkParams() const {
  MeasuredLinkParams m;
  m.relay_tx_power_dbm = p_.relay_tx_power_dbm;
  m.measurement_std_db = rgp_.measurement_std_db;
  m.noise_floor_dbm = p_.noise_floor_dbm;
  m.min_link_distance_m = feature_params_.min_link_distance_m;
  return m;
}

void RelaySimulation::predictDrop(const PathLossModel& model, const RadioGraph& rg, const Eigen::Vector3d& advised,
                                  std::size_t point, RelayDrop& d) const {
  auto at = connectPosition(map_, extractor_, model, rg, advised);
  const Eigen::Vector3d& pt = truth_.point(point).position_m;
  d.advised_offset_m = (pt - advised).norm();
  if (!at) return;
  d.predicted_p_connected = at->p_connected;
  if (d.advised_offset_m > 0) {
    auto ap = connectPosition(map_, extractor_, model, rg, pt);
    if (ap) d.predicted_p_at_point = ap->p_connected;
  } else {
    d.predicted_p_at_point = at->p_connected;
  }
  if (at->path.empty()) return;
  const std::size_t v = at->path.front();
  const RadioVertex& rv = rg.vertices[v];
  d.predicted_first_radio = rv.id;
  d.predicted_first_radio_p_connected = rg.connectivity[v].p_connected;
  const double p_min = std::min(rv.tx_power_dbm, p_.relay_tx_power_dbm);
  if ((advised - rv.position_m).norm() < feature_params_.min_link_distance_m) {
    d.predicted_first_hop_p_link = 1.0;
    d.predicted_first_hop_rss_dbm = p_min;
    return;
  }
  auto f = extractor_.compute(map_, rv.position_m, advised);
  if (!f) return;
  const Prediction pred = model.predictDistribution(f.value());
  d.predicted_first_hop_p_link = pred.linkProbability(p_min, p_.threshold_dbm);
  d.predicted_first_hop_rss_dbm = p_min - pred.mean_db;
}

void RelaySimulation::dropRelay(RobotState& rb, std::size_t point, double t, const std::string& reason, RelayDrop d) {
  if (!learner_ && diagnostic_model_) {
    auto rg = radioGraph(*diagnostic_model_, t, false);
    if (rg) {
      predictDrop(*diagnostic_model_, rg.value(), truth_.point(point).position_m, point, d);
    } else {
      res_.warnings.push_back("t = " + std::to_string(t) + " s: the diagnostic's radio graph: " + rg.error());
    }
  }
  // the truth at the drop, before this relay
  const std::vector<TruthRadio> radios = truthRadios();
  const std::vector<bool> conn = truthConnectedStatics(truth_, radios, p_.threshold_dbm);
  const DropTruth dt = truthAtDrop(truth_, radios, conn, point, p_.relay_tx_power_dbm, p_.threshold_dbm);
  d.truth_connected = dt.connected;
  if (dt.best_radio >= 0) d.truth_best_radio = statics_[std::size_t(dt.best_radio)].id;
  d.truth_best_hop_rss_dbm = dt.best_hop_rss_dbm;
  if (dt.best_any_radio >= 0) d.truth_best_any_radio = statics_[std::size_t(dt.best_any_radio)].id;
  d.truth_best_any_hop_rss_dbm = dt.best_any_hop_rss_dbm;
  for (std::size_t i = 0; i < statics_.size() && !d.predicted_first_radio.empty(); ++i) {
    if (statics_[i].id != d.predicted_first_radio) continue;
    d.truth_first_hop_rss_dbm =
        truthHopRssDbm(truth_, point, p_.relay_tx_power_dbm, radios[i].point, radios[i].tx_power_dbm);
    d.truth_first_radio_connected = conn[i];
  }
  const double p_used = std::isfinite(d.decided_p_connected) ? d.decided_p_connected : d.predicted_p_connected;
  d.false_confident = std::isfinite(p_used) && p_used >= p_.advice.p_drop && !d.truth_connected;
  res_.reliability_drops.add(std::isfinite(d.decided_p_connected) ? d.decided_p_connected : d.predicted_p_at_point,
                             d.truth_connected);

  StaticState s;
  s.id = "relay_" + rb.id + "_" + std::to_string(rb.dropped + 1);
  s.radio.point = point;
  s.radio.tx_power_dbm = p_.relay_tx_power_dbm;
  s.on_air_since_s = t;
  statics_.push_back(s);
  d.robot_id = rb.id;
  d.relay_id = s.id;
  d.t_s = t;
  d.point = point;
  d.reason = reason;
  res_.drops.push_back(std::move(d));
  --rb.relays_left;
  ++rb.dropped;
  rb.last_drop_t = t;
  rb.path_since_static_m = 0.0;
}

void RelaySimulation::startWalkBack(RobotState& rb, std::size_t point, double t, RelayDrop d) {
  rb.walk = Walk::kBack;
  rb.turn_route_t = rb.route_t;
  rb.target_point = point;
  rb.target_route_t = std::min(rb.route_t, truth_.point(point).t_s);
  rb.walk_started_t = t;
  d.walk_back_s = rb.turn_route_t - rb.target_route_t;
  rb.pending = std::move(d);
  res_.walk_s += 2.0 * (rb.turn_route_t - rb.target_route_t);
}

bool RelaySimulation::junctionAt(const RobotState& rb, double t) {
  if (t >= next_junction_cells_ || !junction_graph_) {
    next_junction_cells_ = t + p_.junction_period_s;
    junction_graph_.reset();
    std::vector<Eigen::Vector3d> near;  // past max_cells: the cells around the robots
    for (const RobotState& r : robots_) {
      if (r.known) near.push_back(r.position);
    }
    auto cells = signalMapCells(map_, p_.cells, nullptr, &near);
    if (cells && !cells->empty()) {
      auto g = CellGraph::build(cells.value(), cgp_);
      if (g) junction_graph_ = std::make_unique<CellGraph>(std::move(g.value()));
    }
  }
  if (!junction_graph_) return false;
  auto c = junction_graph_->snap(rb.position);
  if (!c) return false;
  ++res_.junction_tests;
  return countBranches(*junction_graph_, c.value(), p_.junction) >= p_.junction.min_branches;
}

Expected<void> RelaySimulation::decideRules(double t) {
  for (RobotState& rb : robots_) {
    if (!rb.known || rb.relays_left <= 0 || rb.walk != Walk::kRoute || occupied(rb.point)) continue;
    switch (p_.policy) {
      case RelayPolicyKind::kDistance:
        if (rb.path_since_static_m >= p_.distance_m) {
          dropRelay(rb, rb.point, t, "distance", RelayDrop());
        } else if (rb.path_since_static_m >= p_.junction_min_spacing_m && junctionAt(rb, t)) {
          dropRelay(rb, rb.point, t, "junction", RelayDrop());
        }
        break;
      case RelayPolicyKind::kRss:
        if (rb.best_static_rss_dbm < p_.rss_drop_dbm) dropRelay(rb, rb.point, t, "rss", RelayDrop());
        break;
      case RelayPolicyKind::kRssLadder: {
        const double step = std::max(p_.ladder_start_dbm - double(rb.dropped) * p_.ladder_step_db, p_.ladder_floor_dbm);
        if (rb.best_static_rss_dbm < step) dropRelay(rb, rb.point, t, "rss_ladder", RelayDrop());
        break;
      }
      case RelayPolicyKind::kMarble: {
        const Eigen::Vector3d& at = truth_.point(rb.point).position_m;
        if (nearestStaticM(at, true) <= p_.marble_base_clear_m) break;
        const double near = nearestStaticM(at, false);
        if (rb.dropped == 0) {
          if (rb.path_total_m >= p_.marble_first_m) dropRelay(rb, rb.point, t, "marble_first", RelayDrop());
        } else if (near > p_.marble_spacing_m) {
          dropRelay(rb, rb.point, t, "marble_spacing", RelayDrop());
        } else if (near > p_.marble_junction_clear_m && junctionAt(rb, t)) {
          dropRelay(rb, rb.point, t, "marble_junction", RelayDrop());
        } else if (rb.turned && near > p_.marble_turn_clear_m) {
          dropRelay(rb, rb.point, t, "marble_turn", RelayDrop());
        }
        break;
      }
      default:
        break;
    }
  }
  return Expected<void>::success();
}

Expected<void> RelaySimulation::decidePropeml(double t) {
  using V = Expected<void>;
  const double thr = p_.threshold_dbm;
  // the advice period (~relay_advice), and between periods a robot that just lost the chain asks (~suggest_relay)
  const bool period = t + 1e-9 >= next_advice_;
  while (next_advice_ <= t + 1e-9) next_advice_ += p_.advice.publish_period_s;
  auto asks = [&](const RobotState& rb) {
    if (!rb.known || rb.relays_left <= 0 || rb.walk != Walk::kRoute) return false;
    return period || (p_.ask_on_loss && rb.heard_chain && !(rb.best_static_rss_dbm >= thr));
  };
  bool any = false;
  for (const RobotState& rb : robots_) any = any || asks(rb);
  if (!any) return V::success();
  std::shared_ptr<const ModelSet> keep;
  const PathLossModel* model = currentModel(keep);
  if (!model) return V::failure("no model '" + learner_->params().default_model + "'");
  std::shared_ptr<const PathLossModel> shared_model(keep, model);
  const bool refresh_due = t + 1e-9 >= next_refresh_;
  while (next_refresh_ <= t + 1e-9) next_refresh_ += p_.cells.refresh_period_s;
  for (RobotState& rb : robots_) {
    if (!asks(rb)) continue;
    if (auto st = keepConnectivity(*model, t, refresh_due); !st) return st;
    if (cm_time_ == kNoMap_s) continue;  // before the first refresh the node has no map to advise from
    if (!cm_) {
      ++res_.advice_errors;
      continue;
    }
    const ConnectivityMap* cm = &*cm_;
    const RadioGraph* cm_graph = &*cm_graph_;
    const std::vector<std::size_t> passed = truth_.passedPoints(rb.id, rb.route_t);
    const std::vector<bool> droppable = droppableCells(*cm, rb, passed);
    const LinkProbabilityFn p_link = modelLinkProbability(map_, extractor_, shared_model, p_.relay_tx_power_dbm, thr);
    std::vector<Eigen::Vector3d> goals;
    if (p_.advice_lookahead_s > 0) {
      const RadioPosition ahead = tracks_.at(rb.id, rb.route_t + p_.advice_lookahead_s);
      if (!ahead.known()) continue;  // the end of its route: nothing ahead to keep connected
      goals.push_back(ahead.position);
    }
    // what the node's ~suggest_relay gets from a team: the static radios in place and the budget
    RelayContext ctx;
    ctx.droppable = &droppable;
    // (with the drops other robots are walking back to make: committed, as good as in place)
    for (const StaticState& st : plannedStatics()) ctx.statics.push_back(truth_.point(st.radio.point).position_m);
    ctx.relays_left = rb.relays_left;
    ctx.time_left_s = mission_.endTime() - t;
    ctx.since_last_drop_s = t - rb.last_drop_t;
    // and what the node keeps of the robot's route: what it measured where
    // (the measured places' evidence, and the retreat's unless it is off)
    ctx.route = &rb.route;
    ctx.radio_graph = &*cm_graph;
    ctx.measured = measuredLinkParams();
    RelayAdviceParams advice_params = p_.advice;
    if (!p_.retreat_on_loss) advice_params.retreat_p_lost = 0.0;
    auto adv = adviseRelay(cm->cells, cm->p_connected, rb.position, goals, p_link, advice_params, ctx);
    if (!adv) {
      ++res_.advice_errors;
      continue;
    }
    ++res_.advice[toString(adv->action)];
    rb.advised = adv->retreat.advised ? "retreat" : toString(adv->action);
    rb.advised_p = adv->robot_p_connected;
    noteAdviceAgainstTruth(adv.value(), rb);
    // lost by its own measurements with no go_back the measurements trust: the advice's retreat
    if (adv->retreat.advised) {
      auto rg_static = radioGraph(*model, t, false);
      if (!rg_static) return V::failure(rg_static.error());
      retreat(*model, rg_static.value(), rb, passed, adv->retreat, t);
      continue;
    }
    // a relay that connects nothing new is not worth walking back for; one
    // dropped where the robot's own link fades keeps the route ahead
    // connected: here, or (below p_drop, not lost: the retreat has those)
    // at the nearest cell where a relay connects at p_drop, a step back
    const bool fading = adv->action == RelayAction::kDropNow ||
                        (adv->action == RelayAction::kGoBack && adv->robot_p_connected >= advice_params.retreat_p_lost);
    if (adv->cells_gained == 0 && !(p_.fading_drop && fading)) continue;
    if (adv->action != RelayAction::kDropNow && adv->action != RelayAction::kGoBack) continue;
    // not where the robot's report of this step heard no static radio at the threshold
    if (adv->action == RelayAction::kDropNow && !(rb.best_static_rss_dbm >= thr)) {
      ++res_.advice_refused_unheard;
      continue;
    }
    // the drop point: the robot's own (drop_now) or its free past route point nearest the advised cell
    std::size_t point = rb.point;
    if (adv->action == RelayAction::kGoBack || occupied(point)) {
      const std::optional<std::size_t> free = nearestFreePoint(passed, adv->drop_position);
      if (!free) {
        ++res_.advice_no_free_point;
        continue;
      }
      point = *free;
    }
    auto rg_static = radioGraph(*model, t, false);
    if (!rg_static) return V::failure(rg_static.error());
    RelayDrop d;
    d.advice = adv->reason;
    predictDrop(*model, rg_static.value(), adv->drop_position, point, d);
    d.decided_p_connected = pointProbability(*cm_graph, rb, point, p_link);
    if (!(d.decided_p_connected >= p_.advice.p_drop)) {
      // the drop's own route point refuses it: the advice's retreat point, if it found one
      ++res_.advice_refused_at_point;
      if (adv->retreat.found) retreat(*model, rg_static.value(), rb, passed, adv->retreat, t);
      continue;
    }
    if (point == rb.point) {
      dropRelay(rb, point, t, "drop_now", std::move(d));
    } else {
      startWalkBack(rb, point, t, std::move(d));
    }
  }
  return V::success();
}

Expected<void> RelaySimulation::keepConnectivity(const PathLossModel& model, double t, bool refresh_due) {
  const std::size_t n_statics = plannedStatics().size();
  if ((refresh_due && cm_time_ < t) || (cm_time_ > kNoMap_s && cm_statics_ != n_statics)) {
    cm_statics_ = n_statics;
    cm_time_ = t;
    return connectivityNow(model, t, cm_, cm_graph_);
  }
  return Expected<void>::success();
}

Expected<void> RelaySimulation::connectivityNow(const PathLossModel& model, double t,
                                               std::optional<ConnectivityMap>& cm, std::optional<RadioGraph>& graph) {
  const auto t0 = Clock::now();
  cm.reset();
  graph.reset();
  auto rg = radioGraph(model, t, true, true);
  if (!rg) return Expected<void>::failure(rg.error());
  std::vector<StaticRadio> radios;
  for (const StaticState& s : plannedStatics()) {
    radios.push_back({s.id, truth_.point(s.radio.point).position_m, s.radio.tx_power_dbm});
  }
  // with the node's cache (the signal-map worker keeps one too): the features
  // of the links the map did not change near are the previous refresh's
  auto c = computeConnectivityMap(map_, extractor_, model, radios, p_.cells, rg.value(), cgp_, p_.advice.p_min,
                                  &cells_cache_);
  if (c) {
    ++res_.connectivity_maps;
    res_.connectivity_links += c->signal_map->links;
    res_.connectivity_links_reused += c->signal_map->links_reused;
    res_.connectivity_predictions_reused += c->signal_map->predictions_reused;
    res_.connectivity_means_reused += c->signal_map->means_reused;
    res_.connectivity_novelties_reused += c->signal_map->novelties_reused;
    res_.connectivity_novelties_updated += c->signal_map->novelties_updated;
    res_.connectivity_cells += c->signal_map->cells_computed;
    res_.connectivity_cells_matched += c->signal_map->cells_matched;
    if (c->signal_map->truncated) ++res_.connectivity_maps_truncated;
    res_.connectivity_most_candidate_cells =
        std::max(res_.connectivity_most_candidate_cells, c->signal_map->candidate_cells);
  }
  if (c && c->cells.size() > 0) {
    cm = std::move(c.value());
    graph = std::move(rg.value());
  }
  res_.seconds_connectivity += since(t0);
  return Expected<void>::success();
}

std::vector<bool> RelaySimulation::droppableCells(const ConnectivityMap& cm, const RobotState& rb,
                                                  const std::vector<std::size_t>& passed) {
  std::vector<bool> droppable(cm.cells.size(), false);
  for (std::size_t pt : passed) {
    if (occupied(pt)) continue;
    auto c = cm.cells.snap(truth_.point(pt).position_m);
    if (c) droppable[c.value()] = true;
  }
  if (!occupied(rb.point)) {  // drop_now lands on the robot's route point
    auto c = cm.cells.snap(rb.position);
    if (c) droppable[c.value()] = true;
  }
  return droppable;
}

void RelaySimulation::noteAdviceAgainstTruth(const RelayAdvice& adv, const RobotState& rb) {
  const double thr = p_.threshold_dbm;
  const std::vector<TruthRadio> tr = truthRadios();
  const bool now =
      truthRobotConnected(truth_, tr, truthConnectedStatics(truth_, tr, thr), rb.point, rb.tx_power_dbm, thr);
  ++res_.diagnostic.advice_checked;
  if (!now) ++res_.diagnostic.advice_disconnected[toString(adv.action)];
  if (adv.robot_p_connected >= p_.advice.p_drop) {
    ++res_.diagnostic.advice_robot_confident;
    if (!now) ++res_.diagnostic.advice_robot_confident_disconnected;
  }
}

std::optional<std::size_t> RelaySimulation::nearestFreePoint(const std::vector<std::size_t>& passed,
                                                             const Eigen::Vector3d& position) {
  double best_d = std::numeric_limits<double>::infinity();
  std::optional<std::size_t> best;
  for (std::size_t pt : passed) {
    if (occupied(pt)) continue;
    const double d = (truth_.point(pt).position_m - position).norm();
    if (d < best_d) {
      best_d = d;
      best = pt;
    }
  }
  return best;
}

void RelaySimulation::retreat(const PathLossModel& model, const RadioGraph& rg, RobotState& rb,
                              const std::vector<std::size_t>& passed, const RetreatAdvice& r, double t) {
  // the route point it passed at the advised place (the places are its route points)
  std::size_t point = rb.point;
  double best_d = std::numeric_limits<double>::infinity();
  for (std::size_t pt : passed) {
    if (occupied(pt)) continue;
    const double d = (truth_.point(pt).position_m - r.point).norm();
    if (d < best_d) {
      best_d = d;
      point = pt;
    }
  }
  if (!std::isfinite(best_d) || point == rb.point) {
    ++res_.advice_no_free_point;
    return;
  }
  RelayDrop d;
  d.advice = r.reason;
  predictDrop(model, rg, truth_.point(point).position_m, point, d);
  d.decided_p_connected = r.p_connected;
  ++res_.advice_retreats;
  startWalkBack(rb, point, t, std::move(d));
}

void RelaySimulation::decideOracle(double t) {
  const std::vector<TruthRadio> radios = truthRadios();
  const std::vector<bool> conn = truthConnectedStatics(truth_, radios, p_.threshold_dbm);
  for (RobotState& rb : robots_) {
    if (!rb.known || rb.relays_left <= 0 || rb.walk != Walk::kRoute) continue;
    const bool now = truthRobotConnected(truth_, radios, conn, rb.point, rb.tx_power_dbm, p_.threshold_dbm);
    if (now) {
      // connected here; not at the next step's point: drop here if a relay here is connected
      const double ahead_t = rb.route_t + p_.step_s;
      const RadioPosition ahead = tracks_.at(rb.id, ahead_t);
      if (!ahead.known()) continue;
      const std::size_t next = truth_.robotPoint(rb.id, ahead.position, ahead_t);
      if (truthRobotConnected(truth_, radios, conn, next, rb.tx_power_dbm, p_.threshold_dbm)) continue;
      if (occupied(rb.point)) continue;
      if (!truthAtDrop(truth_, radios, conn, rb.point, p_.relay_tx_power_dbm, p_.threshold_dbm).connected) continue;
      RelayDrop d;
      d.decided_p_connected = 1.0;
      dropRelay(rb, rb.point, t, "oracle_now", std::move(d));
    } else {
      // not connected: back to the latest past route point where a relay is connected
      const std::vector<std::size_t> passed = truth_.passedPoints(rb.id, rb.route_t);
      for (auto it = passed.rbegin(); it != passed.rend(); ++it) {
        if (occupied(*it)) continue;
        if (!truthAtDrop(truth_, radios, conn, *it, p_.relay_tx_power_dbm, p_.threshold_dbm).connected) continue;
        RelayDrop d;
        d.decided_p_connected = 1.0;
        if (*it == rb.point) {
          dropRelay(rb, *it, t, "oracle_now", std::move(d));
        } else {
          startWalkBack(rb, *it, t, std::move(d));
        }
        break;
      }
    }
  }
}

void RelaySimulation::scoreStep(double t) {
  const std::vector<TruthRadio> radios = truthRadios();
  const std::vector<bool> conn = truthConnectedStatics(truth_, radios, p_.threshold_dbm);
  // the predicted connection of every robot (the node's graph with the robots in it)
  std::shared_ptr<const ModelSet> keep;
  const PathLossModel* model = currentModel(keep);
  std::optional<RadioGraph> rg;
  if (model) {
    auto g = radioGraph(*model, t, true);
    if (g) rg = std::move(g.value());
  }
  std::vector<std::size_t> linked;
  for (const RobotState& rb : robots_) {
    if (!rb.known) continue;
    ++res_.robot_steps;
    ++res_.robot_steps_by_robot[rb.id];
    const TruthLinkState ls = truthRobotLinkState(truth_, radios, conn, rb.point, rb.tx_power_dbm, p_.threshold_dbm, &linked);
    RelayStep& step = res_.timeline.emplace_back();
    step.t_s = t;
    step.robot = rb.id;
    step.position_m = truth_.point(rb.point).position_m;
    step.walk = rb.walk == Walk::kRoute ? "route" : rb.walk == Walk::kBack ? "back" : "forth";
    step.relays_left = rb.relays_left;
    step.connected = ls == TruthLinkState::kConnected;
    step.advice = rb.advised;
    step.advice_robot_p = rb.advised_p;
    if (rg) {
      const int v = rg->find(rb.id);
      if (v >= 0) {
        step.p_connected = rg->connectivity[std::size_t(v)].p_connected;
        res_.reliability_steps.add(step.p_connected, step.connected);
      }
    }
    if (ls == TruthLinkState::kConnected) {
      ++res_.connected_steps;
      ++res_.connected_steps_by_robot[rb.id];
      continue;
    }
    RelayDiagnostic& dg = res_.diagnostic;
    ++dg.disconnected_steps;
    if (ls == TruthLinkState::kNoLink) {
      ++dg.no_link_steps;
      if (rb.relays_left > 0) ++dg.no_link_steps_relays_left;
      continue;
    }
    ++dg.stranded_steps;
    bool on_false_confident = false;
    for (std::size_t i : linked) {
      if (i < n_bases_ || i - n_bases_ >= res_.drops.size()) continue;  // a base is always connected
      RelayDrop& d = res_.drops[i - n_bases_];
      ++d.stranded_robot_steps;
      on_false_confident = on_false_confident || d.false_confident;
    }
    if (on_false_confident) ++dg.false_confident_steps;
  }
}

Expected<void> RelaySimulation::start() {
  if (auto st = setUp(); !st) return st;
  const double start = mission_.startTime();
  next_advice_ = start + p_.advice.publish_period_s;
  next_refresh_ = start + p_.cells.refresh_period_s;  // the worker's timer: the first refresh a period after the start
  for (RobotState& rb : robots_) rb.last_drop_t = start;
  next_junction_cells_ = start;
  return Expected<void>::success();
}

std::vector<double> RelaySimulation::maxRouteTimes() const {
  std::vector<double> v;
  for (const RobotState& rb : robots_) v.push_back(rb.max_route_t);
  return v;
}

Expected<RelayPolicyResult> RelaySimulation::run() {
  if (auto st = start(); !st) return E::failure(st.error());
  for (std::size_t k = 0;; ++k) {
    auto more = step(k);
    if (!more) return E::failure(more.error());
    if (!more.value()) break;
  }
  return finish();
}

RelayPolicyResult RelaySimulation::finish() {
  summarizeDrops(res_.drops, p_.threshold_dbm, res_.diagnostic);
  return std::move(res_);
}

Expected<bool> RelaySimulation::step(std::size_t k) {
  using B = Expected<bool>;
  const auto t_step = Clock::now();
  const double t = mission_.startTime() + double(k) * p_.step_s;
  if (t > mission_.endTime() + 1e-9) return false;
  ++res_.steps;
  auto t0 = Clock::now();
  for (RobotState& rb : robots_) {
    rb.advised.clear();
    rb.advised_p = std::numeric_limits<double>::quiet_NaN();
  }
  placeRobots(t);
  if (integrates_) integrateScans(t);
  res_.seconds_map += since(t0);
  // a robot back at its go_back point drops there
  for (RobotState& rb : robots_) {
    if (rb.walk != Walk::kBack || rb.route_t > rb.target_route_t + 1e-9) continue;
    rb.point = rb.target_point;
    if (!occupied(rb.target_point)) {
      dropRelay(rb, rb.target_point, t, p_.policy == RelayPolicyKind::kOracle ? "oracle_back" : "go_back",
                std::move(rb.pending));
    }
    rb.walk = Walk::kForth;
    rb.walk_started_t = t - (rb.turn_route_t - rb.target_route_t);  // the walk forth starts now
  }
  t0 = Clock::now();
  hearReports(t, k);
  res_.seconds_learning += since(t0);
  t0 = Clock::now();
  switch (p_.policy) {
    case RelayPolicyKind::kPropeml:
      if (auto st = decidePropeml(t); !st) return B::failure(st.error());
      break;
    case RelayPolicyKind::kOracle:
      decideOracle(t);
      break;
    default:
      if (auto st = decideRules(t); !st) return B::failure(st.error());
      break;
  }
  res_.seconds_policy += since(t0);
  for (RobotState& rb : robots_) rb.heard_chain = rb.best_static_rss_dbm >= p_.threshold_dbm;
  t0 = Clock::now();
  scoreStep(t);
  res_.seconds_score += since(t0);
  seconds_ += since(t_step);
  return true;
}

}  // namespace

bool followsTheRoutes(RelayPolicyKind k) { return k != RelayPolicyKind::kPropeml && k != RelayPolicyKind::kOracle; }

Expected<RelayPolicyResult> runRelayPolicy(const Mission& mission, const TruthLinks& truth,
                                           const RelayPolicyParams& params, const MapParams& map_params,
                                           const FeatureParams& feature_params, OnlineLearner* learner,
                                           const PathLossModel* diagnostic_model) {
  using E = Expected<RelayPolicyResult>;
  for (const auto& valid : {validateParams(params), validateParams(map_params), validateParams(feature_params)}) {
    if (!valid) return E::failure(valid.error());
  }
  if (params.policy == RelayPolicyKind::kPropeml && !learner) {
    return E::failure("the propeml policy needs the online learner (models)");
  }
  if (params.policy != RelayPolicyKind::kPropeml) learner = nullptr;  // the rules learn nothing
  RelaySimulation sim(mission, truth, params, map_params, feature_params, learner, diagnostic_model);
  return sim.run();
}

Expected<std::vector<RelayPolicyResult>> runRelayPolicies(const Mission& mission, const TruthLinks& truth,
                                                          const std::vector<RelayPolicyRun>& runs,
                                                          const MapParams& map_params,
                                                          const FeatureParams& feature_params) {
  using E = Expected<std::vector<RelayPolicyResult>>;
  for (const auto& valid : {validateParams(map_params), validateParams(feature_params)}) {
    if (!valid) return E::failure(valid.error());
  }
  std::unique_ptr<OccupancyMap> shared;
  std::vector<std::unique_ptr<RelaySimulation>> sims;
  long leader = -1;  // the first policy on the shared map: it integrates the scans
  for (const RelayPolicyRun& run : runs) {
    const RelayPolicyParams& params = run.params;
    if (auto valid = validateParams(params); !valid) return E::failure(valid.error());
    if (params.policy == RelayPolicyKind::kPropeml && !run.learner) {
      return E::failure("the propeml policy needs the online learner (models)");
    }
    if (params.step_s != runs.front().params.step_s) {
      return E::failure("policies run side by side need the same step_s");
    }
    OnlineLearner* learner = params.policy == RelayPolicyKind::kPropeml ? run.learner : nullptr;
    OccupancyMap* map = nullptr;
    bool integrates = true;
    if (followsTheRoutes(params.policy)) {
      if (!shared) shared = std::make_unique<OccupancyMap>(map_params);
      map = shared.get();
      integrates = leader < 0;
      if (leader < 0) leader = long(sims.size());
    }
    sims.push_back(std::make_unique<RelaySimulation>(mission, truth, params, map_params, feature_params, learner,
                                                     run.diagnostic_model, map, integrates));
  }
  for (auto& sim : sims) {
    if (auto st = sim->start(); !st) return E::failure(st.error());
  }
  std::vector<bool> running(sims.size(), true);
  for (std::size_t k = 0;; ++k) {
    bool any = false;
    for (std::size_t i = 0; i < sims.size(); ++i) {  // the leader integrates this step's scans before the others read the map
      if (!running[i]) continue;
      auto more = sims[i]->step(k);
      if (!more) return E::failure(toString(runs[i].params.policy) + std::string(": ") + more.error());
      running[i] = more.value();
      any = any || running[i];
    }
    // the shared map is right for a policy only while its robots' route times are the leader's
    for (std::size_t i = 0; leader >= 0 && i < sims.size(); ++i) {
      if (long(i) == leader || !followsTheRoutes(runs[i].params.policy)) continue;
      if (sims[i]->maxRouteTimes() != sims[std::size_t(leader)]->maxRouteTimes()) {
        return E::failure(std::string("internal: ") + toString(runs[i].params.policy) +
                          "'s route times left the shared map's at step " + std::to_string(k));
      }
    }
    if (!any) break;
  }
  std::vector<RelayPolicyResult> out;
  for (std::size_t i = 0; i < sims.size(); ++i) {
    out.push_back(sims[i]->finish());
    out.back().seconds_total = sims[i]->seconds();
  }
  return out;
}

}  // namespace propeml
