#include "propeml/decisions/relay_planning.h"

#include "propeml/common/param_table.h"
#include "propeml/io/io.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>
#include <sstream>
#include <unordered_map>

namespace propeml {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// The retreat of adviseRelay (RetreatAdvice), once the action is known.
void retreatFrom(const Eigen::Vector3d& robot, const LinkProbabilityFn& p_link, const RelayAdviceParams& params,
                 const RelayContext& context, RelayAdvice& advice) {
  const RouteLinks* route = context.route;
  if (!route || !context.radio_graph || context.relays_left <= 0 || !(params.retreat_p_lost > 0)) return;
  const RadioGraph& rg = *context.radio_graph;
  const std::vector<RoutePlace>& places = route->places();
  const long own = route->latest();
  const RoutePlace* here = own >= 0 ? &places[std::size_t(own)] : nullptr;
  RetreatAdvice& r = advice.retreat;
  r.robot_p_measured =
      measuredRelayProbability(rg, here, here ? here->position_m : robot, p_link, context.measured);
  if (!(r.robot_p_measured < params.retreat_p_lost)) return;
  r.lost = true;
  const double now_s = here ? here->last_t_s : 0.0;
  // newest first: by the time the robot last measured there (after a walk
  // back and forth that is the order along its route again)
  std::vector<std::size_t> order(places.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&places](std::size_t a, std::size_t b) { return places[a].last_t_s > places[b].last_t_s; });
  for (std::size_t i : order) {
    if (long(i) == own) continue;
    const RoutePlace& place = places[i];
    bool near_static = false;
    for (const auto& st : context.statics) {
      near_static = near_static || (place.position_m - st).norm() < params.min_static_spacing_m;
    }
    if (near_static || place.heard.empty()) continue;
    const double p = measuredRelayProbability(rg, &place, place.position_m, p_link, context.measured);
    if (!(p >= params.p_drop)) continue;
    r.found = true;
    r.point = place.position_m;
    r.p_connected = p;
    r.since_s = std::max(0.0, now_s - place.last_t_s);
    break;
  }
  std::ostringstream os;
  os.precision(2);
  os << "lost by its own measurements (a relay where it last measured would connect with p = " << r.robot_p_measured
     << ")";
  if (!r.found) {
    os << "; no place of its recent route where it measured a link makes a relay connected with p >= "
       << params.p_drop;
    r.reason = os.str();
    return;
  }
  // a go_back to a drop the measurements trust goes first
  bool trusted_go_back = false;
  if (advice.action == RelayAction::kGoBack && advice.cells_gained > 0) {
    const long at = route->near(advice.drop_position);
    const RoutePlace* place = at >= 0 ? &places[std::size_t(at)] : nullptr;
    trusted_go_back =
        measuredRelayProbability(rg, place, advice.drop_position, p_link, context.measured) >= params.p_drop;
  }
  os << "; the newest place where it measured a link that makes a relay connected (p = " << r.p_connected
     << ") is " << formatPoint(r.point, 3) << ", measured " << std::lround(r.since_s) << " s ago";
  if (trusted_go_back) {
    os << "; the advised go_back is trusted by the measurements there and goes first";
  } else {
    r.advised = true;
    os << ": walk back there and drop the relay";
  }
  r.reason = os.str();
}

}  // namespace

template <>
const ParamTable<CellGraphParams>& paramTable<CellGraphParams>() {
  using P = CellGraphParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"resolution_m", &P::resolution_m, R::leftOpen(0.0, 20.0), "m", "Cell edge (signal_map.resolution_m)", ""},
      {"max_step_m", &P::max_step_m, R::leftOpen(0.0, 10.0), "m",
       "Largest height difference between neighbouring cells a robot drives", ""},
      {"snap_distance_m", &P::snap_distance_m, R::leftOpen(0.0, 100.0), "m",
       "A query position is snapped to the nearest cell within this", ""},
  };
  return t;
}

void CellGraphParams::validate() const { checkRanges(*this, "planning."); }

template <>
const ParamTable<RelayAdviceParams>& paramTable<RelayAdviceParams>() {
  using P = RelayAdviceParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"p_drop", &P::p_drop, R::leftOpen(0.0, 1.0), "", "A relay is dropped only where its own connection is at least this",
       ""},
      {"p_min", &P::p_min, R::leftOpen(0.0, 1.0), "", "A cell counts as connected at this probability", ""},
      {"p_keep", &P::p_keep, R::leftOpen(0.0, 1.0), "",
       "Above this the robot's own connection is comfortable: keep exploring (>= p_drop)", ""},
      {"max_candidates", &P::max_candidates, R::closed(1, 10000), "", "Candidate drop cells evaluated", ""},
      {"max_link_distance_m", &P::max_link_distance_m, R::leftOpen(0.0, 1e4), "m",
       "Cells farther than this from a candidate are not counted as covered by it", ""},
      {"goal_radius_m", &P::goal_radius_m, R::leftOpen(0.0, 1000.0), "m",
       "With goals: the cells within this of a goal are what should stay connected", ""},
      {"publish_period_s", &P::publish_period_s, R::closed(0.5, 3600.0), "s",
       "~relay_advice: each robot's advice is published this often (worker thread)", ""},
      {"min_static_spacing_m", &P::min_static_spacing_m, R::closed(0.0, 1000.0), "m",
       "No drop cell within this of a base or relay (it would connect little new)", ""},
      {"ahead_share", &P::ahead_share, R::leftOpen(0.0, 1.0), "",
       "With goals: drop now while still well connected when this share of the goal cells is not connected", ""},
      {"pace_share", &P::pace_share, R::closed(0.0, 10.0), "",
       "With a budget: an early drop waits pace_share x (time left / relays left) after the last", ""},
      {"retreat_p_lost", &P::retreat_p_lost, R::closed(0.0, 1.0), "",
       "The retreat: lost when a relay where the robot last measured would connect with p below this (0: off)", ""},
      {"route_place_radius_m", &P::route_place_radius_m, R::leftOpen(0.0, 100.0), "m",
       "The retreat's memory: reports within this of a place of the robot's route measure that place", ""},
      {"route_max_places", &P::route_max_places, R::closed(1, 100000), "",
       "The retreat's memory: places kept per robot (the oldest forgotten first)", ""},
      {"measured_places", &P::measured_places, R::any(), "",
       "The cells of the places a robot measured take p from its measurements there, not the prediction", ""},
  };
  return t;
}

void RelayAdviceParams::validate() const {
  checkRanges(*this, "relay_advice.");
  if (!(p_keep >= p_drop)) throw paramError("relay_advice.p_keep", p_keep, "must be >= relay_advice.p_drop");
}

const char* toString(RelayAction a) {
  switch (a) {
    case RelayAction::kKeepGoing:
      return "keep_going";
    case RelayAction::kDropNow:
      return "drop_now";
    case RelayAction::kGoBack:
      return "go_back";
    case RelayAction::kNoneKnown:
      return "none_known";
  }
  return "?";
}

RouteLinks::RouteLinks(double place_radius_m, std::size_t max_places)
    : radius_m_(std::isfinite(place_radius_m) && place_radius_m > 0 ? place_radius_m : 1.0),
      max_places_(std::max<std::size_t>(1, max_places)) {}

void RouteLinks::clear() {
  places_.clear();
  latest_ = -1;
}

long RouteLinks::near(const Eigen::Vector3d& p) const {
  if (!p.allFinite()) return -1;
  long best = -1;
  double best_d = radius_m_;
  for (std::size_t i = 0; i < places_.size(); ++i) {
    const double d = (places_[i].position_m - p).norm();
    if (d <= best_d) {
      best_d = d;
      best = long(i);
    }
  }
  return best;
}

RoutePlace* RouteLinks::placeAt(const Eigen::Vector3d& at, double t_s) {
  if (!at.allFinite() || !std::isfinite(t_s)) return nullptr;
  long i = -1;
  if (latest_ >= 0 && (places_[std::size_t(latest_)].position_m - at).norm() <= radius_m_) {
    i = latest_;
  } else {
    i = near(at);
  }
  if (i < 0) {
    if (places_.size() >= max_places_) {
      places_.erase(places_.begin());
      if (latest_ >= 0) --latest_;
    }
    RoutePlace place;
    place.position_m = at;
    place.first_t_s = t_s;
    place.last_t_s = t_s;
    places_.push_back(std::move(place));
    i = long(places_.size()) - 1;
  }
  latest_ = i;
  RoutePlace& place = places_[std::size_t(i)];
  place.last_t_s = std::max(place.last_t_s, t_s);
  return &place;
}

void RouteLinks::heard(const Eigen::Vector3d& at, double t_s, const std::string& radio_id, double path_gain_db) {
  if (!std::isfinite(path_gain_db)) return;
  RoutePlace* place = placeAt(at, t_s);
  if (!place) return;
  HeardRadio& h = place->heard[radio_id];
  h.sum_gain_db += path_gain_db;
  ++h.n;
}

void RouteLinks::silent(const Eigen::Vector3d& at, double t_s, const std::string& radio_id) {
  RoutePlace* place = placeAt(at, t_s);
  if (place) ++place->heard[radio_id].silent;
}

double measuredRelayProbability(const RadioGraph& graph, const RoutePlace* place, const Eigen::Vector3d& position,
                                const LinkProbabilityFn& p_link, const MeasuredLinkParams& params) {
  std::vector<double> p_links(graph.vertices.size(), std::numeric_limits<double>::quiet_NaN());
  for (std::size_t v = 0; v < graph.vertices.size(); ++v) {
    const RadioVertex& rv = graph.vertices[v];
    if (rv.kind == RadioVertexKind::kRobot) continue;
    if ((position - rv.position_m).norm() < params.min_link_distance_m) {
      p_links[v] = 1.0;
      continue;
    }
    const double weaker = std::min(rv.tx_power_dbm, params.relay_tx_power_dbm);
    if (place) {
      const auto h = place->heard.find(rv.id);
      if (h != place->heard.end() && (h->second.n > 0 || h->second.silent > 0)) {
        const double n = double(std::max<std::size_t>(h->second.n, 1));
        const double gain = h->second.n > 0 ? h->second.sum_gain_db / n : params.noise_floor_dbm - rv.tx_power_dbm;
        p_links[v] = linkUpProbability(gain + weaker, params.measurement_std_db / std::sqrt(n),
                                       graph.connectivity_threshold_dbm);
        continue;
      }
    }
    if (p_link) p_links[v] = p_link(rv.position_m, position);
  }
  return connectCell(graph, p_links).p_connected;
}

Expected<CellGraph> CellGraph::build(const std::vector<Eigen::Vector3d>& cells, const CellGraphParams& params) {
  using R = Expected<CellGraph>;
  if (const auto valid = validateParams(params); !valid) return R::failure(valid.error());
  CellGraph g;
  g.params_ = params;
  g.cells_ = cells;
  g.adj_.assign(cells.size(), {});
  auto& bins = g.bins_;
  for (std::size_t i = 0; i < cells.size(); ++i) {
    if (!cells[i].allFinite() || cells[i].cwiseAbs().maxCoeff() > 1e7) {
      return R::failure("cell " + std::to_string(i) + " has a non-finite or absurd position");
    }
    const std::pair<long, long> b{long(std::floor(cells[i].x() / params.resolution_m)),
                                  long(std::floor(cells[i].y() / params.resolution_m))};
    bins[b].push_back(i);
    if (i == 0) {
      g.bin_min_x_ = g.bin_max_x_ = b.first;
      g.bin_min_y_ = g.bin_max_y_ = b.second;
    }
    g.bin_min_x_ = std::min(g.bin_min_x_, b.first);
    g.bin_max_x_ = std::max(g.bin_max_x_, b.first);
    g.bin_min_y_ = std::min(g.bin_min_y_, b.second);
    g.bin_max_y_ = std::max(g.bin_max_y_, b.second);
  }
  for (std::size_t i = 0; i < cells.size(); ++i) {
    const long bx = long(std::floor(cells[i].x() / params.resolution_m));
    const long by = long(std::floor(cells[i].y() / params.resolution_m));
    for (long dx = -1; dx <= 1; ++dx) {
      for (long dy = -1; dy <= 1; ++dy) {
        const auto it = bins.find({bx + dx, by + dy});
        if (it == bins.end()) continue;
        for (std::size_t j : it->second) {
          if (j == i) continue;
          if (std::fabs(cells[j].z() - cells[i].z()) > params.max_step_m) continue;
          g.adj_[i].emplace_back(j, (cells[j] - cells[i]).norm());
        }
      }
    }
  }
  return g;
}

std::pair<std::size_t, double> CellGraph::nearestByScan(const Eigen::Vector3d& p) const {
  std::size_t best = 0;
  double best_d = kInf;
  for (std::size_t i = 0; i < cells_.size(); ++i) {
    const double d = (cells_[i] - p).norm();
    if (d < best_d) {
      best_d = d;
      best = i;
    }
  }
  return {best, best_d};
}

std::pair<std::size_t, double> CellGraph::nearest(const Eigen::Vector3d& p) const {
  // (beyond 1e9 m the bin numbers would not fit; cells are within 1e7 m)
  if (std::fabs(p.x()) > 1e9 || std::fabs(p.y()) > 1e9) return nearestByScan(p);
  const double res = params_.resolution_m;
  const long bx = long(std::floor(p.x() / res)), by = long(std::floor(p.y() / res));
  // ring r: the bins at Chebyshev distance r from p's; past r_all every bin was seen
  const long r_all = std::max(std::max(std::labs(bx - bin_min_x_), std::labs(bx - bin_max_x_)),
                              std::max(std::labs(by - bin_min_y_), std::labs(by - bin_max_y_)));
  std::size_t best = 0;
  double best_d = kInf;
  std::size_t bins_seen = 0;
  auto visit = [&](long x, long y) {
    ++bins_seen;
    const auto it = bins_.find({x, y});
    if (it == bins_.end()) return;
    for (std::size_t i : it->second) {
      const double d = (cells_[i] - p).norm();
      if (d < best_d || (d == best_d && i < best)) {  // the scan's choice: the lowest index of the nearest
        best_d = d;
        best = i;
      }
    }
  };
  for (long r = 0; r <= r_all; ++r) {
    // a cell in ring r or beyond is at least (r - 1) bins away horizontally
    // (a margin for the rounding of the bin numbers)
    if (double(r - 1) * res > best_d * (1.0 + 1e-9) + 1e-6) break;
    if (bins_seen > cells_.size()) return nearestByScan(p);  // far from the cells: a scan is cheaper
    if (r == 0) {
      visit(bx, by);
      continue;
    }
    for (long x = bx - r; x <= bx + r; ++x) {
      visit(x, by - r);
      visit(x, by + r);
    }
    for (long y = by - r + 1; y <= by + r - 1; ++y) {
      visit(bx - r, y);
      visit(bx + r, y);
    }
  }
  return {best, best_d};
}

Expected<std::size_t> CellGraph::snap(const Eigen::Vector3d& p) const {
  using R = Expected<std::size_t>;
  if (!p.allFinite()) return R::failure("the position is not finite");
  if (cells_.empty()) return R::failure("the map has no cells yet (nothing explored)");
  const auto [best, best_d] = nearest(p);
  if (best_d > params_.snap_distance_m) {
    std::ostringstream os;
    os.precision(3);
    os << "the position " << formatPoint(p, 3) << " is not in the explored free space (the nearest cell is " << best_d
       << " m away, more than " << params_.snap_distance_m << " m)";
    return R::failure(os.str());
  }
  return best;
}

CellGraph::Paths CellGraph::shortestPaths(std::size_t start) const {
  Paths out;
  out.length_m.assign(cells_.size(), kInf);
  out.previous.assign(cells_.size(), -1);
  if (start >= cells_.size()) return out;
  using Key = std::pair<double, std::size_t>;
  std::priority_queue<Key, std::vector<Key>, std::greater<Key>> queue;
  out.length_m[start] = 0.0;
  queue.emplace(0.0, start);
  while (!queue.empty()) {
    const auto [d, u] = queue.top();
    queue.pop();
    if (d > out.length_m[u]) continue;
    for (const auto& [v, w] : adj_[u]) {
      if (d + w < out.length_m[v]) {
        out.length_m[v] = d + w;
        out.previous[v] = long(u);
        queue.emplace(d + w, v);
      }
    }
  }
  return out;
}

std::vector<std::size_t> CellGraph::Paths::to(std::size_t goal) const {
  std::vector<std::size_t> path;
  if (goal >= length_m.size() || !std::isfinite(length_m[goal])) return path;
  for (long v = long(goal); v >= 0; v = previous[std::size_t(v)]) path.push_back(std::size_t(v));
  std::reverse(path.begin(), path.end());
  return path;
}

Expected<NearestConnected> nearestConnected(const CellGraph& graph, const std::vector<double>& p_connected,
                                            const Eigen::Vector3d& start, double p_min) {
  using R = Expected<NearestConnected>;
  if (!(p_min >= 0.0 && p_min <= 1.0)) return R::failure("p_min = " + std::to_string(p_min) + ": must be in [0, 1]");
  if (p_connected.size() != graph.size()) return R::failure("p_connected has not one value per cell");
  const auto s = graph.snap(start);
  if (!s) return R::failure(s.error());
  const CellGraph::Paths paths = graph.shortestPaths(*s);
  NearestConnected out;
  double best = kInf;
  for (std::size_t i = 0; i < graph.size(); ++i) {
    const double p = p_connected[i];
    if (!(p >= p_min) || !(paths.length_m[i] < best)) continue;
    best = paths.length_m[i];
    out.found = true;
    out.cell = i;
    out.p_connected = p;
  }
  if (!out.found) return out;
  out.path_length_m = best;
  for (std::size_t i : paths.to(out.cell)) out.path.push_back(graph.cell(i));
  return out;
}

Expected<RelayAdvice> adviseRelay(const CellGraph& graph, const std::vector<double>& p_connected,
                                  const Eigen::Vector3d& robot, const std::vector<Eigen::Vector3d>& goals,
                                  const LinkProbabilityFn& p_link, const RelayAdviceParams& params,
                                  const std::vector<bool>* droppable) {
  RelayContext context;
  context.droppable = droppable;
  return adviseRelay(graph, p_connected, robot, goals, p_link, params, context);
}

namespace {

/// adviseRelay's inputs: the params, one value (and flag) per cell, finite
/// static radios and goals, the retreat's settings, a link probability function.
Expected<void> checkAdviceInputs(const CellGraph& graph, const std::vector<double>& p_connected,
                                 const std::vector<Eigen::Vector3d>& goals, const LinkProbabilityFn& p_link,
                                 const RelayAdviceParams& params, const RelayContext& context) {
  using R = Expected<void>;
  if (const auto valid = validateParams(params); !valid) return R::failure(valid.error());
  if (p_connected.size() != graph.size()) return R::failure("p_connected has not one value per cell");
  if (context.droppable && context.droppable->size() != graph.size()) {
    return R::failure("droppable has not one flag per cell");
  }
  for (const auto& st : context.statics) {
    if (!st.allFinite()) return R::failure("a static radio's position is not finite");
  }
  if (context.route) {
    const MeasuredLinkParams& m = context.measured;
    if (!(m.measurement_std_db > 0 && std::isfinite(m.measurement_std_db)) || !std::isfinite(m.relay_tx_power_dbm) ||
        !std::isfinite(m.noise_floor_dbm) || !(m.min_link_distance_m >= 0)) {
      return R::failure("the retreat's measured-link settings are not finite (or the measurement std is not > 0)");
    }
  }
  if (!p_link) return R::failure("no link probability function");
  for (const auto& g : goals) {
    if (!g.allFinite()) return R::failure("a goal point is not finite");
  }
  return R::success();
}

/// May the robot drop a relay at cell i: droppable, and not within
/// min_static_spacing_m of a static radio.
bool mayDrop(const CellGraph& graph, const RelayAdviceParams& params, const RelayContext& context, std::size_t i) {
  if (context.droppable && !(*context.droppable)[i]) return false;
  for (const auto& st : context.statics) {
    if ((graph.cell(i) - st).norm() < params.min_static_spacing_m) return false;
  }
  return true;
}

/// Cell i's p_connected, 0 if it is not a probability.
double pConnectedOf(const std::vector<double>& p_connected, std::size_t i) {
  const double p = p_connected[i];
  return p >= 0.0 && p <= 1.0 ? p : 0.0;
}

/// The cells the robot can reach that matter to adviseRelay.
struct ReachableCells {
  std::vector<std::size_t> targets;     // not connected today (near a goal, if any)
  std::vector<std::size_t> candidates;  // connected with p >= p_drop, where a relay may be dropped
  std::size_t goal_cells = 0;           // near a goal, connected or not
};

ReachableCells reachableCells(const CellGraph& graph, const std::vector<double>& p_connected,
                              const CellGraph::Paths& paths, const std::vector<Eigen::Vector3d>& goals,
                              const RelayAdviceParams& params, const RelayContext& context) {
  ReachableCells out;
  for (std::size_t i = 0; i < graph.size(); ++i) {
    if (!std::isfinite(paths.length_m[i])) continue;
    const double pc = pConnectedOf(p_connected, i);
    if (pc >= params.p_drop && mayDrop(graph, params, context, i)) out.candidates.push_back(i);
    bool wanted = goals.empty();
    for (const auto& g : goals) wanted = wanted || (graph.cell(i) - g).norm() <= params.goal_radius_m;
    if (wanted) ++out.goal_cells;
    if (pc >= params.p_min) continue;
    if (wanted) out.targets.push_back(i);
  }
  return out;
}

/// At most max_candidates of the candidates, spread evenly by path distance
/// (sorts `candidates` by it).
std::vector<std::size_t> spreadCandidates(std::vector<std::size_t>& candidates, const CellGraph::Paths& paths,
                                          const RelayAdviceParams& params) {
  std::sort(candidates.begin(), candidates.end(),
            [&paths](std::size_t a, std::size_t b) { return paths.length_m[a] < paths.length_m[b]; });
  std::vector<std::size_t> chosen;
  const std::size_t k = std::size_t(params.max_candidates);
  if (candidates.size() <= k) {
    chosen = candidates;
  } else {
    for (std::size_t j = 0; j < k; ++j) chosen.push_back(candidates[(j * (candidates.size() - 1)) / (k - 1 == 0 ? 1 : k - 1)]);
    chosen.erase(std::unique(chosen.begin(), chosen.end()), chosen.end());
  }
  return chosen;
}

/// The chosen drop point that connects the most targets (the nearer of
/// equals), and what the robot's own cell would connect.
struct BestDrop {
  std::size_t cell = 0, gain = 0, robot_gain = 0;
};

BestDrop bestDrop(const CellGraph& graph, const std::vector<double>& p_connected, const CellGraph::Paths& paths,
                  const std::vector<std::size_t>& chosen, const std::vector<std::size_t>& targets,
                  std::size_t robot_cell, const LinkProbabilityFn& p_link, const RelayAdviceParams& params,
                  const CancelToken* cancel) {
  auto gain = [&](std::size_t c) {
    std::size_t n = 0;
    const double p_c = pConnectedOf(p_connected, c);
    for (std::size_t t : targets) {
      if ((graph.cell(t) - graph.cell(c)).norm() > params.max_link_distance_m) continue;
      const double p = p_link(graph.cell(c), graph.cell(t));
      if (p >= 0.0 && p <= 1.0 && p * p_c >= params.p_min) ++n;
    }
    return n;
  };
  BestDrop best;
  best.cell = chosen.front();
  bool have = false;
  for (std::size_t c : chosen) {
    if (isCancelled(cancel)) break;  // the caller returns the cancelled error
    const std::size_t g = gain(c);
    if (c == robot_cell) best.robot_gain = g;
    if (!have || g > best.gain || (g == best.gain && paths.length_m[c] < paths.length_m[best.cell])) {
      best.cell = c;
      best.gain = g;
      have = true;
    }
  }
  return best;
}

/// Advice kGoBack to the best drop point, the path to it, and why.
void adviseGoBack(const std::string& why, const CellGraph& graph, const CellGraph::Paths& paths,
                  const BestDrop& best, std::size_t n_targets, RelayAdvice& advice) {
  advice.action = RelayAction::kGoBack;
  for (std::size_t i : paths.to(best.cell)) advice.path.push_back(graph.cell(i));
  advice.reason = why + "; the best drop point " + formatPoint(advice.drop_position, 3) + " is " +
                  std::to_string(int(std::lround(paths.length_m[best.cell]))) + " m back and would connect " +
                  std::to_string(best.gain) + " of " + std::to_string(n_targets) + " cells";
}

/// Advice kDropNow at the robot's cell, and why.
void adviseDropHere(const std::string& why, const CellGraph& graph, const std::vector<double>& p_connected,
                    std::size_t robot_cell, const BestDrop& best, std::size_t n_targets, RelayAdvice& advice) {
  advice.action = RelayAction::kDropNow;
  advice.drop_position = graph.cell(robot_cell);
  advice.drop_p_connected = pConnectedOf(p_connected, robot_cell);
  advice.cells_gained = best.robot_gain;
  advice.reason = why + ": drop here, it connects " + std::to_string(best.robot_gain) + " of " +
                  std::to_string(n_targets) + " cells";
}

/// The robot is still well connected (p >= p_keep): drop here if the link
/// ahead falls (a share >= ahead_share of the cells near the goals is not
/// connected, this spot is worth it) and the relay budget's pace allows;
/// else keep going.
void adviseWhileConnected(const CellGraph& graph, const std::vector<double>& p_connected, std::size_t robot_cell,
                          const ReachableCells& cells, const BestDrop& best, bool robot_worth, bool have_goals,
                          const RelayAdviceParams& params, const RelayContext& context, RelayAdvice& advice) {
  const std::size_t n_targets = cells.targets.size();
  // the link ahead: the share of the cells near the goals that are not connected
  const double ahead_lost = cells.goal_cells > 0 ? double(n_targets) / double(cells.goal_cells) : 0.0;
  const bool falls = have_goals && cells.goal_cells > 0 && ahead_lost >= params.ahead_share && robot_worth &&
                     best.robot_gain > 0;
  double wait_s = 0.0;
  if (falls && context.hasBudget() && params.pace_share > 0) {
    const double pace_s = params.pace_share * context.time_left_s / double(context.relays_left);
    wait_s = pace_s - context.since_last_drop_s;
  }
  if (falls && wait_s <= 0.0) {
    std::ostringstream os;
    os.precision(2);
    os << "the robot is connected (p = " << advice.robot_p_connected << ") but " << 100.0 * ahead_lost
       << " % of the cells near its goals are not";
    adviseDropHere(os.str(), graph, p_connected, robot_cell, best, n_targets, advice);
    return;
  }
  advice.action = RelayAction::kKeepGoing;
  advice.reason = "the robot is still well connected (p = " + std::to_string(advice.robot_p_connected) +
                  "); the best drop point so far is " + formatPoint(advice.drop_position, 3);
  if (falls) {
    advice.reason += "; the link ahead falls, but the relay budget's pace allows the next drop in " +
                     std::to_string(int(std::ceil(wait_s))) + " s";
  }
}

/// The cells' p with evidence over prediction (measured_places): each cell
/// holding a place of the robot's route gets measuredRelayProbability at
/// that place (the newest place of a cell wins).
std::vector<double> withMeasuredPlaces(const CellGraph& graph, const std::vector<double>& p_connected,
                                       const LinkProbabilityFn& p_link, const RelayAdviceParams& params,
                                       const RelayContext& context) {
  std::vector<double> p = p_connected;
  if (!params.measured_places || !context.route || !context.radio_graph) return p;
  std::vector<double> newest(graph.size(), -kInf);
  for (const RoutePlace& place : context.route->places()) {
    if (place.heard.empty()) continue;
    const auto c = graph.snap(place.position_m);
    if (!c || !(place.last_t_s > newest[*c])) continue;
    newest[*c] = place.last_t_s;
    p[*c] = measuredRelayProbability(*context.radio_graph, &place, place.position_m, p_link, context.measured);
  }
  return p;
}

/// measured_places, for the robot's own cell: the place it measured last
/// (RouteLinks::latest(): where it stands, as far as its measurements go),
/// when that place is within two cells of the robot. A robot between two
/// reports stands in a cell next to the one measured last, which the
/// prediction alone would otherwise judge; NaN when nothing qualifies.
double robotMeasuredProbability(const CellGraph& graph, const Eigen::Vector3d& robot, const LinkProbabilityFn& p_link,
                                const RelayAdviceParams& params, const RelayContext& context) {
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  if (!params.measured_places || !context.route || !context.radio_graph || context.route->latest() < 0) return nan;
  const RoutePlace& here = context.route->places()[std::size_t(context.route->latest())];
  if (here.heard.empty() || (here.position_m - robot).norm() > 2.0 * graph.params().resolution_m) return nan;
  return measuredRelayProbability(*context.radio_graph, &here, here.position_m, p_link, context.measured);
}

}  // namespace

Expected<RelayAdvice> adviseRelay(const CellGraph& graph, const std::vector<double>& p_predicted,
                                  const Eigen::Vector3d& robot, const std::vector<Eigen::Vector3d>& goals,
                                  const LinkProbabilityFn& p_link, const RelayAdviceParams& params,
                                  const RelayContext& context) {
  using R = Expected<RelayAdvice>;
  if (const auto ok = checkAdviceInputs(graph, p_predicted, goals, p_link, params, context); !ok) {
    return R::failure(ok.error());
  }
  std::vector<double> p_connected = withMeasuredPlaces(graph, p_predicted, p_link, params, context);
  if (isCancelled(context.cancel)) return R::failure(kCancelledError);
  const auto s = graph.snap(robot);
  if (!s) return R::failure(s.error());
  if (const double own = robotMeasuredProbability(graph, robot, p_link, params, context); std::isfinite(own)) {
    p_connected[*s] = own;
  }
  const CellGraph::Paths paths = graph.shortestPaths(*s);

  RelayAdvice advice;
  advice.robot_p_connected = pConnectedOf(p_connected, *s);
  ReachableCells cells = reachableCells(graph, p_connected, paths, goals, params, context);
  const std::size_t n_targets = cells.targets.size();
  advice.cells_target = n_targets;
  if (cells.candidates.empty()) {
    advice.action = RelayAction::kNoneKnown;
    advice.reason = "no explored cell the robot can reach is connected to a base with p >= " +
                    std::to_string(params.p_drop) +
                    (context.statics.empty() ? std::string()
                                             : " and at least " + std::to_string(params.min_static_spacing_m) +
                                                   " m from a static radio");
    retreatFrom(robot, p_link, params, context, advice);
    return advice;
  }
  // the candidates to weigh; the robot's cell first
  std::vector<std::size_t> chosen = spreadCandidates(cells.candidates, paths, params);
  const bool robot_linked = pConnectedOf(p_connected, *s) >= params.p_drop;
  const bool robot_qualifies = robot_linked && mayDrop(graph, params, context, *s);
  if (robot_qualifies && std::find(chosen.begin(), chosen.end(), *s) == chosen.end()) chosen.insert(chosen.begin(), *s);

  const BestDrop best = bestDrop(graph, p_connected, paths, chosen, cells.targets, *s, p_link, params, context.cancel);
  if (isCancelled(context.cancel)) return R::failure(kCancelledError);
  advice.drop_position = graph.cell(best.cell);
  advice.drop_p_connected = pConnectedOf(p_connected, best.cell);
  advice.cells_gained = best.gain;
  const bool robot_worth = robot_qualifies && double(best.robot_gain) >= 0.9 * double(best.gain);
  if (!robot_linked) {
    adviseGoBack("the robot's own connection (p = " + std::to_string(advice.robot_p_connected) + ") is below p_drop",
                 graph, paths, best, n_targets, advice);
  } else if (advice.robot_p_connected >= params.p_keep) {
    adviseWhileConnected(graph, p_connected, *s, cells, best, robot_worth, !goals.empty(), params, context, advice);
  } else if (robot_worth) {
    adviseDropHere("the connection is fading (p = " + std::to_string(advice.robot_p_connected) + ")", graph,
                   p_connected, *s, best, n_targets, advice);
  } else {
    adviseGoBack("the connection is fading here and this spot covers less than the best one", graph, paths, best,
                 n_targets, advice);
  }
  retreatFrom(robot, p_link, params, context, advice);
  return advice;
}

}  // namespace propeml
