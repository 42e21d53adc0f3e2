#include "propeml/decisions/radio_graph.h"

#include "propeml/common/param_table.h"
#include "propeml/models/prediction.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <functional>
#include <queue>
#include <tuple>
#include <utility>

namespace propeml {

const char* toString(RadioVertexKind k) {
  switch (k) {
    case RadioVertexKind::kBase:
      return "base";
    case RadioVertexKind::kRelay:
      return "relay";
    case RadioVertexKind::kRobot:
      return "robot";
  }
  return "?";
}

template <>
const ParamTable<RadioGraphParams>& paramTable<RadioGraphParams>() {
  using P = RadioGraphParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"connectivity_threshold_dbm", &P::connectivity_threshold_dbm, R::closed(-200.0, 50.0), "dBm",
       "A link is up when its RSS is at least this (both directions)", ""},
      {"measurement_window_s", &P::measurement_window_s, R::closed(0.0, 3600.0), "s",
       "RSS reports of a pair newer than this count for its edge", ""},
      {"measurement_std_db", &P::measurement_std_db, R::leftOpen(0.0, 50.0), "dB", "Noise of one RSS report", ""},
      {"min_p_link", &P::min_p_link, R::rightOpen(0.0, 1.0), "", "Edges less probable than this are left out of paths",
       ""},
  };
  return t;
}

void RadioGraphParams::validate() const { checkRanges(*this, "radio_graph."); }

double linkUpProbability(double rss_dbm, double std_db, double threshold_dbm) {
  if (std::isnan(rss_dbm) || std::isnan(threshold_dbm)) return 0.0;
  if (rss_dbm == std::numeric_limits<double>::infinity()) return 1.0;
  if (rss_dbm == -std::numeric_limits<double>::infinity()) return 0.0;
  if (!(std_db > 0.0) || !std::isfinite(std_db)) return rss_dbm >= threshold_dbm ? 1.0 : 0.0;
  return std::clamp(normalCdf((rss_dbm - threshold_dbm) / std_db), 0.0, 1.0);
}

void combineWithMeasurements(std::vector<RadioEdge>& edges, const std::vector<RadioVertex>& vertices,
                             const std::vector<LinkMeasurement>& measurements, double now_s,
                             const RadioGraphParams& params) {
  params.validate();
  auto usable = [&](const LinkMeasurement& m) {
    if (m.a >= vertices.size() || m.b >= vertices.size() || m.a == m.b) return false;
    if (!std::isfinite(m.rss_dbm) || !std::isfinite(m.tx_power_dbm) || !std::isfinite(m.t_s)) return false;
    return m.t_s >= now_s - params.measurement_window_s && m.t_s <= now_s + 1e-9;
  };
  // A pair with a robot end: only its newest reports (kMovingPairWindow_s
  // before its newest one) describe the link as it is (the robot moved).
  std::map<std::pair<std::size_t, std::size_t>, double> newest;
  for (const LinkMeasurement& m : measurements) {
    if (!usable(m)) continue;
    const std::size_t a = std::min(m.a, m.b), b = std::max(m.a, m.b);
    if (vertices[a].kind != RadioVertexKind::kRobot && vertices[b].kind != RadioVertexKind::kRobot) continue;
    auto it = newest.emplace(std::make_pair(a, b), m.t_s).first;
    it->second = std::max(it->second, m.t_s);
  }
  // Sum and count of the recent reports per pair, in the weaker direction.
  std::map<std::pair<std::size_t, std::size_t>, std::pair<double, std::size_t>> recent;
  for (const LinkMeasurement& m : measurements) {
    if (!usable(m)) continue;
    const std::size_t a = std::min(m.a, m.b), b = std::max(m.a, m.b);
    const auto nt = newest.find({a, b});
    if (nt != newest.end() && m.t_s < nt->second - kMovingPairWindow_s) continue;
    const double weaker = std::min(vertices[a].tx_power_dbm, vertices[b].tx_power_dbm);
    auto& acc = recent[{a, b}];
    acc.first += m.rss_dbm - m.tx_power_dbm + weaker;
    acc.second += 1;
  }
  const double var_m = params.measurement_std_db * params.measurement_std_db;
  for (RadioEdge& e : edges) {
    const auto it = recent.find({std::min(e.a, e.b), std::max(e.a, e.b)});
    if (it == recent.end()) continue;
    const double n = double(it->second.second);
    const double mean_m = it->second.first / n;
    const bool prior_ok = std::isfinite(e.rss_dbm) && e.std_db > 0.0 && std::isfinite(e.std_db);
    // A prediction the reports contradict (their mean more than
    // kConflictSigmas combined standard deviations away) is wrong here:
    // the reports alone decide, not a compromise between the two.
    const bool conflict =
        prior_ok && std::fabs(mean_m - e.rss_dbm) > kConflictSigmas * std::sqrt(e.std_db * e.std_db + var_m / n);
    if (prior_ok && !conflict) {
      const double w_p = 1.0 / (e.std_db * e.std_db), w_m = n / var_m;
      e.rss_dbm = (w_p * e.rss_dbm + w_m * mean_m) / (w_p + w_m);
      e.std_db = 1.0 / std::sqrt(w_p + w_m);
    } else {
      e.rss_dbm = mean_m;
      e.std_db = params.measurement_std_db / std::sqrt(n);
    }
    e.measured = true;
    e.n_measurements = it->second.second;
    e.p_link = linkUpProbability(e.rss_dbm, e.std_db, params.connectivity_threshold_dbm);
  }
}

std::vector<LinkMeasurement> withSilence(const std::vector<RadioVertex>& vertices,
                                         std::vector<LinkMeasurement> measurements, double now_s, double window_s,
                                         double noise_floor_dbm) {
  const std::size_t n = vertices.size();
  const double none = -std::numeric_limits<double>::infinity();
  auto robot = [&](std::size_t i) { return vertices[i].kind == RadioVertexKind::kRobot; };
  std::vector<double> newest(n, none);  // a vertex's newest report in the window
  std::map<std::pair<std::size_t, std::size_t>, double> pair_newest;
  for (const LinkMeasurement& m : measurements) {
    if (m.a >= n || m.b >= n || m.a == m.b || !std::isfinite(m.t_s)) continue;
    if (m.t_s < now_s - window_s || m.t_s > now_s + 1e-9) continue;
    newest[m.a] = std::max(newest[m.a], m.t_s);
    newest[m.b] = std::max(newest[m.b], m.t_s);
    auto it = pair_newest.emplace(std::make_pair(std::min(m.a, m.b), std::max(m.a, m.b)), m.t_s).first;
    it->second = std::max(it->second, m.t_s);
  }
  for (std::size_t a = 0; a < n; ++a) {
    for (std::size_t b = a + 1; b < n; ++b) {
      if (robot(a) && robot(b)) continue;
      const std::size_t r = robot(a) ? a : robot(b) ? b : n;  // the robot end, if any
      if (r < n && newest[r] == none) continue;               // a robot not on the air
      const auto it = pair_newest.find({a, b});
      // a robot's pair is silent when it was not heard at the robot's latest
      // reports (the robot moved since); a static pair, over the window
      const double at = r < n ? newest[r] : now_s;
      // ... and only once it could have been heard: its static ends on the air long enough
      const double since = std::max(r == a ? -std::numeric_limits<double>::infinity() : vertices[a].on_air_since_s,
                                    r == b ? -std::numeric_limits<double>::infinity() : vertices[b].on_air_since_s);
      if (since > at - kMovingPairWindow_s) continue;
      if (it != pair_newest.end() && (r == n || it->second >= at - kMovingPairWindow_s)) continue;
      measurements.push_back({a, b, at, noise_floor_dbm, vertices[a].tx_power_dbm});
    }
  }
  return measurements;
}

int RadioGraph::find(const std::string& id) const {
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    if (vertices[i].id == id) return int(i);
  }
  return -1;
}

Expected<RadioGraph> solveRadioGraph(std::vector<RadioVertex> vertices, std::vector<RadioEdge> edges,
                                     const RadioGraphParams& params) {
  using Result = Expected<RadioGraph>;
  if (const auto valid = validateParams(params); !valid) return Result::failure(valid.error());
  RadioGraph g;
  g.vertices = std::move(vertices);
  g.edges = std::move(edges);
  g.connectivity_threshold_dbm = params.connectivity_threshold_dbm;
  const std::size_t n = g.vertices.size();
  g.connectivity.assign(n, Connectivity());
  bool any_base = false;
  for (const RadioVertex& v : g.vertices) any_base |= v.kind == RadioVertexKind::kBase;
  if (!any_base) return Result::failure("the radio graph has no base station");

  // adjacency: (neighbour, cost = -log p, edge index)
  struct Arc {
    std::size_t to;
    double cost;
    std::size_t edge;
  };
  std::vector<std::vector<Arc>> adj(n);
  for (std::size_t i = 0; i < g.edges.size(); ++i) {
    RadioEdge& e = g.edges[i];
    if (e.a >= n || e.b >= n || e.a == e.b) continue;
    if (e.a > e.b) std::swap(e.a, e.b);
    if (!std::isfinite(e.p_link)) e.p_link = 0.0;
    e.p_link = std::clamp(e.p_link, 0.0, 1.0);
    if (e.p_link <= 0.0 || e.p_link < params.min_p_link) continue;
    const double cost = -std::log(e.p_link);
    adj[e.a].push_back({e.b, cost, i});
    adj[e.b].push_back({e.a, cost, i});
  }
  // Dijkstra from every base at once; key (cost, hops).
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> cost(n, inf);
  std::vector<int> hops(n, -1);
  std::vector<std::ptrdiff_t> next(n, -1), via(n, -1);  // next vertex towards the base, and the edge to it
  using Key = std::tuple<double, int, std::size_t>;
  std::priority_queue<Key, std::vector<Key>, std::greater<Key>> queue;
  for (std::size_t i = 0; i < n; ++i) {
    if (g.vertices[i].kind != RadioVertexKind::kBase) continue;
    cost[i] = 0.0;
    hops[i] = 0;
    queue.emplace(0.0, 0, i);
  }
  while (!queue.empty()) {
    const auto [c, h, u] = queue.top();
    queue.pop();
    if (c > cost[u] || (c == cost[u] && h > hops[u])) continue;
    // Robots do not relay: a path may end at a robot but not pass through one.
    if (g.vertices[u].kind == RadioVertexKind::kRobot) continue;
    for (const Arc& a : adj[u]) {
      const double nc = c + a.cost;
      const int nh = h + 1;
      if (nc < cost[a.to] - 1e-12 || (std::fabs(nc - cost[a.to]) <= 1e-12 && nh < hops[a.to])) {
        cost[a.to] = nc;
        hops[a.to] = nh;
        next[a.to] = std::ptrdiff_t(u);
        via[a.to] = std::ptrdiff_t(a.edge);
        queue.emplace(nc, nh, a.to);
      }
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    Connectivity& c = g.connectivity[i];
    if (hops[i] < 0) continue;
    c.hops = hops[i];
    c.p_connected = std::exp(-cost[i]);
    c.bottleneck_rss_dbm = inf;
    std::size_t v = i;
    c.path.push_back(v);
    while (next[v] >= 0) {
      c.bottleneck_rss_dbm = std::min(c.bottleneck_rss_dbm, g.edges[std::size_t(via[v])].rss_dbm);
      v = std::size_t(next[v]);
      c.path.push_back(v);
    }
  }
  return g;
}

CellConnectivity connectCell(const RadioGraph& graph, const std::vector<double>& p_link_to_vertex) {
  CellConnectivity best;
  const std::size_t n = std::min(graph.vertices.size(), p_link_to_vertex.size());
  for (std::size_t i = 0; i < n; ++i) {
    if (graph.vertices[i].kind == RadioVertexKind::kRobot) continue;
    const double p = p_link_to_vertex[i];
    if (!(p >= 0.0 && p <= 1.0)) continue;
    const Connectivity& c = graph.connectivity[i];
    if (!c.connected()) continue;
    const double pc = p * c.p_connected;
    if (pc > best.p_connected || (pc == best.p_connected && best.first_radio >= 0 && c.hops + 1 < best.hops)) {
      best.p_connected = pc;
      best.first_radio = int(i);
      best.hops = c.hops + 1;
    }
  }
  return best;
}

}  // namespace propeml
