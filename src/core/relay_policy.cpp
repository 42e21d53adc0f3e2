#include "propeml/relay_policy.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <set>
#include <utility>

#include "propeml/io.h"
#include "propeml/occupancy_map.h"
#include "propeml/online_learner.h"
#include "propeml/param_table.h"
#include "propeml/radio_graph.h"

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
      {"advice_period_s", &P::advice_period_s, R::closed(0.1, 3600.0), "s", "propeml: advice period", ""},
      {"learning_update_period_s", &P::learning_update_period_s, R::closed(1.0, 3600.0), "s",
       "propeml: online update period", ""},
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
    case RelayPolicyKind::kPropeml:
      return "propeml";
  }
  return "?";
}

Expected<RelayPolicyKind> parseRelayPolicy(const std::string& name) {
  for (auto k : {RelayPolicyKind::kDistance, RelayPolicyKind::kRss, RelayPolicyKind::kPropeml}) {
    if (name == toString(k)) return k;
  }
  return Expected<RelayPolicyKind>::failure("unknown policy '" + name + "' (distance, rss or propeml)");
}

// ---------------------------------------------------------------------------
// Truth table

std::uint64_t TruthLinks::key(std::size_t i, std::size_t j) {
  if (i > j) std::swap(i, j);
  return (std::uint64_t(i) << 32) | std::uint64_t(j);
}

Expected<TruthLinks> TruthLinks::create(std::vector<RoutePoint> points, const std::vector<Gain>& gains) {
  using E = Expected<TruthLinks>;
  TruthLinks t;
  if (points.empty()) return E::failure("no route point");
  if (points.size() >= (std::size_t(1) << 32)) return E::failure("too many route points");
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
  for (const Gain& g : gains) {
    const long a = t.find(g.a), b = t.find(g.b);
    if (a < 0 || b < 0) return E::failure("link " + g.a + "," + g.b + ": unknown point '" + (a < 0 ? g.a : g.b) + "'");
    if (a == b) return E::failure("link " + g.a + "," + g.b + ": a point with itself");
    if (!std::isfinite(g.path_gain_db)) return E::failure("link " + g.a + "," + g.b + ": path gain not finite");
    if (!t.gain_.emplace(key(std::size_t(a), std::size_t(b)), float(g.path_gain_db)).second) {
      return E::failure("link " + g.a + "," + g.b + " given twice");
    }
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
  auto tl = CsvTable::read(joinPath(directory, "truth_links.csv"));
  if (!tl) return E::failure(tl.error());
  if (auto st = tl->requireColumns({"a", "b", "path_gain_db"}); !st) return E::failure(st.error());
  std::vector<Gain> gains;
  gains.reserve(tl->rows());
  for (std::size_t r = 0; r < tl->rows(); ++r) {
    auto g = tl->number(r, "path_gain_db");
    if (!g) return E::failure(g.error());
    gains.push_back({tl->text(r, "a"), tl->text(r, "b"), g.value()});
  }
  auto t = create(std::move(points), gains);
  if (!t) {
    // name the file (line numbers: the row order is kept, but create() names the ids)
    return E::failure(directory + ": " + t.error());
  }
  return t;
}

long TruthLinks::find(const std::string& id) const {
  const auto it = index_.find(id);
  return it == index_.end() ? -1 : long(it->second);
}

double TruthLinks::gainDb(std::size_t i, std::size_t j) const {
  if (i == j) return std::numeric_limits<double>::infinity();
  const auto it = gain_.find(key(i, j));
  return it == gain_.end() ? -std::numeric_limits<double>::infinity() : double(it->second);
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

const char* toString(TruthLinkState s) {
  switch (s) {
    case TruthLinkState::kConnected:
      return "connected";
    case TruthLinkState::kStranded:
      return "stranded";
    case TruthLinkState::kNoLink:
      return "no_link";
  }
  return "?";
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
// The replay with a policy in the loop

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct RobotState {
  std::string id;
  double tx_power_dbm = 20.0;
  bool known = false;             ///< position known at this step
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  std::size_t point = 0;
  bool have_last = false;
  Eigen::Vector3d last_position = Eigen::Vector3d::Zero();
  double path_since_static_m = 0.0;
  int relays_left = 0;
  double best_static_rss_dbm = -std::numeric_limits<double>::infinity();  ///< this step, noisy
};

struct StaticState {
  std::string id;
  TruthRadio radio;
};

}  // namespace

Expected<RelayPolicyResult> runRelayPolicy(const Mission& mission, const TruthLinks& truth,
                                           const RelayPolicyParams& params, const MapParams& map_params,
                                           const FeatureParams& feature_params, OnlineLearner* learner,
                                           const PathLossModel* diagnostic_model) {
  using E = Expected<RelayPolicyResult>;
  try {
    params.validate();
    map_params.validate();
    feature_params.validate();
  } catch (const ParamError& e) {
    return E::failure(e.what());
  }
  if (params.policy == RelayPolicyKind::kPropeml && !learner) {
    return E::failure("the propeml policy needs the online learner (models)");
  }
  const double inf = std::numeric_limits<double>::infinity();
  const TrackParams track_params;
  RadioTracks tracks(mission, track_params);
  std::vector<RobotState> robots;
  std::vector<StaticState> statics;
  for (const Radio& r : mission.radios) {
    if (r.kind == RadioKind::kRobot) {
      RobotState s;
      s.id = r.id;
      s.tx_power_dbm = r.tx_power_dbm;
      s.relays_left = params.relays_per_robot;
      robots.push_back(s);
    } else if (r.kind == RadioKind::kBase) {
      StaticState s;
      s.id = r.id;
      s.radio.tx_power_dbm = r.tx_power_dbm;
      s.radio.is_base = true;
      const long p = truth.find(r.id);
      if (p >= 0) {
        s.radio.point = std::size_t(p);
      } else {
        const auto it = mission.poses.find(r.id);
        if (it == mission.poses.end() || it->second.empty()) {
          return E::failure("base '" + r.id + "' is neither a route point nor has a pose");
        }
        s.radio.point = truth.nearest(it->second.front().position);
      }
      statics.push_back(s);
    }
  }
  if (statics.empty()) return E::failure("the mission has no base station");
  if (robots.empty()) return E::failure("the mission has no robot");

  RelayPolicyResult res;
  OccupancyMap map(map_params);
  LinkFeatureExtractor extractor(feature_params);
  std::mt19937_64 rng(std::uint64_t(params.seed));
  std::normal_distribution<double> noise(0.0, params.noise_std_db > 0 ? params.noise_std_db : 1.0);
  auto noisy = [&](double rss) { return params.noise_std_db > 0 ? rss + noise(rng) : rss; };

  const double start = mission.startTime(), end = mission.endTime();
  std::size_t next_scan = 0;
  double next_update = start + params.learning_update_period_s;
  double next_advice = start + params.advice_period_s;
  double next_junction_cells = start;
  // Cells of the junction test (kDistance), refreshed every junction_period_s.
  std::unique_ptr<CellGraph> junction_graph;
  // Recent reports between static radios (for the predicted radio graph).
  struct Report {
    std::string tx, rx;
    double t_s, rss_dbm, tx_power_dbm;
  };
  std::deque<Report> static_reports;
  const double report_window_s = RadioGraphParams().measurement_window_s;
  // Silence of each unordered pair of radio ids: when last heard or first both present.
  std::map<std::pair<std::string, std::string>, double> last_heard;

  CellGraphParams cgp;
  cgp.resolution_m = params.cells.resolution_m;
  // the node's 0.6 m step per 1 m cell: the same slope on the coarser cells
  cgp.max_step_m = std::min(10.0, 0.6 * params.cells.resolution_m);
  cgp.snap_distance_m = std::min(100.0, std::max(cgp.snap_distance_m, 1.5 * params.cells.resolution_m));

  const std::size_t n_bases = statics.size();  // statics: the bases, then the drops in order
  res.diagnostic.p_drop = params.advice.p_drop;
  auto truthRadios = [&] {
    std::vector<TruthRadio> v;
    v.reserve(statics.size());
    for (const StaticState& s : statics) v.push_back(s.radio);
    return v;
  };

  // The prediction of a position's connection to a base (the diagnostic and
  // kPropeml's cells): the radio graph over the static radios with the
  // model's edges and the recent reports combined in, then connectCell with
  // the position's links at min(radio power, relay power).
  auto predictedRadioGraph = [&](const PathLossModel& model, double t) -> Expected<RadioGraph> {
    const double thr = params.threshold_dbm;
    std::vector<RadioVertex> vertices;
    for (const StaticState& s : statics) {
      RadioVertex v;
      v.id = s.id;
      v.kind = s.radio.is_base ? RadioVertexKind::kBase : RadioVertexKind::kRelay;
      v.position_m = truth.point(s.radio.point).position_m;
      v.tx_power_dbm = s.radio.tx_power_dbm;
      vertices.push_back(v);
    }
    std::vector<RadioEdge> edges;
    for (std::size_t a = 0; a < vertices.size(); ++a) {
      for (std::size_t b = a + 1; b < vertices.size(); ++b) {
        RadioEdge e;
        e.a = a;
        e.b = b;
        const double p_min = std::min(vertices[a].tx_power_dbm, vertices[b].tx_power_dbm);
        if ((vertices[a].position_m - vertices[b].position_m).norm() < feature_params.min_link_distance_m) {
          e.rss_dbm = p_min;
          e.std_db = 1.0;
          e.p_link = 1.0;
        } else {
          auto f = extractor.compute(map, vertices[a].position_m, vertices[b].position_m);
          if (!f) continue;
          const Prediction pred = model.predictDistribution(f.value());
          e.rss_dbm = p_min - pred.mean_db;
          e.std_db = pred.std_db;
          e.p_link = pred.linkProbability(p_min, thr);
        }
        edges.push_back(e);
      }
    }
    std::vector<LinkMeasurement> meas;
    for (const Report& r : static_reports) {
      LinkMeasurement m;
      bool ok_a = false, ok_b = false;
      for (std::size_t v = 0; v < vertices.size(); ++v) {
        if (vertices[v].id == r.tx) {
          m.a = v;
          ok_a = true;
        }
        if (vertices[v].id == r.rx) {
          m.b = v;
          ok_b = true;
        }
      }
      if (!ok_a || !ok_b) continue;
      m.t_s = r.t_s;
      m.rss_dbm = r.rss_dbm;
      m.tx_power_dbm = r.tx_power_dbm;
      meas.push_back(m);
    }
    RadioGraphParams rgp;
    rgp.connectivity_threshold_dbm = thr;
    combineWithMeasurements(edges, vertices, meas, t, rgp);
    return solveRadioGraph(vertices, edges, rgp);
  };
  // p_links: per vertex of rg, the link probability from `position` (NaN: no features).
  auto predictedCell = [&](const PathLossModel& model, const RadioGraph& rg, const Eigen::Vector3d& position,
                           std::vector<double>& p_links) {
    p_links.resize(rg.vertices.size());
    for (std::size_t v = 0; v < rg.vertices.size(); ++v) {
      if ((position - rg.vertices[v].position_m).norm() < feature_params.min_link_distance_m) {
        p_links[v] = 1.0;
        continue;
      }
      // the weaker direction of a relay dropped there (a robot's, 20 dBm, is
      // the radio's own power: only the base's 20 dBm differs, by 3 dB)
      auto f = extractor.compute(map, rg.vertices[v].position_m, position);
      p_links[v] = f ? model.linkProbability(f.value(), std::min(rg.vertices[v].tx_power_dbm, params.relay_tx_power_dbm),
                                             params.threshold_dbm)
                     : std::numeric_limits<double>::quiet_NaN();
    }
    return connectCell(rg, p_links);
  };
  // The diagnostic's prediction at a drop: p at `advised` (and its first hop)
  // and at the drop's route point.
  auto predictDrop = [&](const PathLossModel& model, double t, const Eigen::Vector3d& advised, std::size_t point,
                         RelayDrop& d) {
    auto rg = predictedRadioGraph(model, t);
    if (!rg) {
      res.warnings.push_back("t = " + std::to_string(t) + " s: the diagnostic's radio graph: " + rg.error());
      return;
    }
    std::vector<double> p_links;
    const CellConnectivity c = predictedCell(model, rg.value(), advised, p_links);
    d.predicted_p_connected = c.p_connected;
    const Eigen::Vector3d& at = truth.point(point).position_m;
    d.advised_offset_m = (at - advised).norm();
    d.predicted_p_at_point = d.advised_offset_m > 0 ? predictedCell(model, rg.value(), at, p_links).p_connected
                                                    : c.p_connected;
    if (c.first_radio < 0) return;
    const std::size_t v = std::size_t(c.first_radio);
    const RadioVertex& rv = rg->vertices[v];
    d.predicted_first_radio = rv.id;
    d.predicted_first_radio_p_connected = rg->connectivity[v].p_connected;
    const double p_min = std::min(rv.tx_power_dbm, params.relay_tx_power_dbm);
    if ((advised - rv.position_m).norm() < feature_params.min_link_distance_m) {
      d.predicted_first_hop_p_link = 1.0;
      d.predicted_first_hop_rss_dbm = p_min;
      return;
    }
    auto f = extractor.compute(map, rv.position_m, advised);
    if (!f) return;
    const Prediction pred = model.predictDistribution(f.value());
    d.predicted_first_hop_p_link = pred.linkProbability(p_min, params.threshold_dbm);
    d.predicted_first_hop_rss_dbm = p_min - pred.mean_db;
  };

  // `d`: the drop's prediction (predictDrop) if the policy has one.
  auto dropRelay = [&](RobotState& rb, std::size_t point, double t, const std::string& reason, RelayDrop d) {
    if (params.policy != RelayPolicyKind::kPropeml && diagnostic_model) {
      predictDrop(*diagnostic_model, t, truth.point(point).position_m, point, d);
    }
    // the truth at the drop, before this relay
    const std::vector<TruthRadio> radios = truthRadios();
    const std::vector<bool> conn = truthConnectedStatics(truth, radios, params.threshold_dbm);
    const DropTruth dt = truthAtDrop(truth, radios, conn, point, params.relay_tx_power_dbm, params.threshold_dbm);
    d.truth_connected = dt.connected;
    if (dt.best_radio >= 0) d.truth_best_radio = statics[std::size_t(dt.best_radio)].id;
    d.truth_best_hop_rss_dbm = dt.best_hop_rss_dbm;
    if (dt.best_any_radio >= 0) d.truth_best_any_radio = statics[std::size_t(dt.best_any_radio)].id;
    d.truth_best_any_hop_rss_dbm = dt.best_any_hop_rss_dbm;
    for (std::size_t i = 0; i < statics.size() && !d.predicted_first_radio.empty(); ++i) {
      if (statics[i].id != d.predicted_first_radio) continue;
      d.truth_first_hop_rss_dbm =
          truthHopRssDbm(truth, point, params.relay_tx_power_dbm, radios[i].point, radios[i].tx_power_dbm);
      d.truth_first_radio_connected = conn[i];
    }
    d.false_confident = std::isfinite(d.predicted_p_connected) && d.predicted_p_connected >= params.advice.p_drop &&
                        !d.truth_connected;

    StaticState s;
    s.id = "relay_" + rb.id + "_" + std::to_string(params.relays_per_robot - rb.relays_left + 1);
    s.radio.point = point;
    s.radio.tx_power_dbm = params.relay_tx_power_dbm;
    statics.push_back(s);
    d.robot_id = rb.id;
    d.relay_id = s.id;
    d.t_s = t;
    d.point = point;
    d.reason = reason;
    res.drops.push_back(std::move(d));
    --rb.relays_left;
    rb.path_since_static_m = 0.0;
  };

  for (std::size_t k = 0;; ++k) {
    const double t = start + double(k) * params.step_s;
    if (t > end + 1e-9) break;
    ++res.steps;
    // --- the map: scans up to t
    auto t0 = Clock::now();
    while (next_scan < mission.scans.size() && mission.scans[next_scan].t_s <= t) {
      const ScanRecord& scan = mission.scans[next_scan++];
      auto pts = loadPcd(scan.path);
      if (!pts) {
        res.warnings.push_back(pts.error() + " (scan skipped)");
        continue;
      }
      auto ins = map.insertScan(scan.origin, pts.value());
      if (!ins) res.warnings.push_back("scans.csv:" + std::to_string(scan.line) + ": " + ins.error());
    }
    res.seconds_map += since(t0);

    // --- robots' positions and route points
    for (RobotState& rb : robots) {
      const RadioPosition pos = tracks.at(rb.id, t);
      rb.known = pos.known();
      rb.best_static_rss_dbm = -inf;
      if (!rb.known) continue;
      rb.position = pos.position;
      rb.point = truth.robotPoint(rb.id, rb.position, t);
      if (rb.have_last) rb.path_since_static_m += (rb.position - rb.last_position).norm();
      rb.last_position = rb.position;
      rb.have_last = true;
      // Passing a static radio: the path restarts there (the distance from it, so
      // the steps just after a drop do not restart it again and again).
      for (const StaticState& s : statics) {
        const double d = (truth.point(s.radio.point).position_m - truth.point(rb.point).position_m).norm();
        if (d <= params.pass_radius_m) rb.path_since_static_m = std::min(rb.path_since_static_m, d);
      }
    }

    // --- the reports the node would hear (and the learner's samples)
    t0 = Clock::now();
    struct Node {
      const std::string* id;
      std::size_t point;
      double power;
      bool is_static;
      RobotState* robot;
    };
    std::vector<Node> nodes;
    for (RobotState& rb : robots) {
      if (rb.known) nodes.push_back({&rb.id, rb.point, rb.tx_power_dbm, false, &rb});
    }
    for (const StaticState& s : statics) nodes.push_back({&s.id, s.radio.point, s.radio.tx_power_dbm, true, nullptr});
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      for (std::size_t j = i + 1; j < nodes.size(); ++j) {
        if (nodes[i].is_static && nodes[j].is_static && !learner) continue;  // nothing uses them
        const auto pair_key = std::make_pair(*nodes[i].id, *nodes[j].id);
        last_heard.emplace(pair_key, t);  // first time both present
        const double gain = truth.gainDb(nodes[i].point, nodes[j].point);
        if (!std::isfinite(gain)) {
          if (gain > 0) {  // the same point: linked (as strong as it gets), nothing to learn
            last_heard[pair_key] = t;
            for (const Node* n : {&nodes[i], &nodes[j]}) {
              const Node* other = n == &nodes[i] ? &nodes[j] : &nodes[i];
              if (n->robot && other->is_static) n->robot->best_static_rss_dbm = inf;
            }
          }
          continue;
        }
        bool heard = false;
        for (int dir = 0; dir < 2; ++dir) {
          const Node& tx = dir == 0 ? nodes[i] : nodes[j];
          const Node& rx = dir == 0 ? nodes[j] : nodes[i];
          const double rss = noisy(tx.power + gain);
          if (rss < params.sensitivity_dbm) continue;
          heard = true;
          if (tx.is_static && rx.robot) rx.robot->best_static_rss_dbm = std::max(rx.robot->best_static_rss_dbm, rss);
          if (tx.is_static && rx.is_static) static_reports.push_back({*tx.id, *rx.id, t, rss, tx.power});
          if (learner) {
            Sample s;
            s.t_s = t;
            s.tx_id = *tx.id;
            s.rx_id = *rx.id;
            s.tx = truth.point(tx.point).position_m;
            s.rx = truth.point(rx.point).position_m;
            auto f = extractor.compute(map, s.tx, s.rx);
            if (!f) continue;
            s.features = f.value();
            s.rss_dbm = rss;
            s.path_loss_db = tx.power - rss;
            learner->addSample(s);
            ++res.samples_measured;
          }
        }
        if (!heard && nodes[i].is_static && nodes[j].is_static) {
          // two static radios that do not hear each other: a report at the noise floor
          static_reports.push_back({*nodes[i].id, *nodes[j].id, t, params.noise_floor_dbm, nodes[i].power});
        }
        if (heard) {
          last_heard[pair_key] = t;
        } else if (learner && params.augment_silence_s > 0 && t - last_heard[pair_key] >= params.augment_silence_s) {
          Sample s;
          s.t_s = t;
          s.tx_id = *nodes[i].id;
          s.rx_id = *nodes[j].id;
          s.tx = truth.point(nodes[i].point).position_m;
          s.rx = truth.point(nodes[j].point).position_m;
          auto f = extractor.compute(map, s.tx, s.rx);
          if (f) {
            s.features = f.value();
            s.rss_dbm = params.noise_floor_dbm;
            s.path_loss_db = nodes[i].power - params.noise_floor_dbm;
            s.augmented = true;
            learner->addSample(s);
            ++res.samples_augmented;
          }
        }
      }
    }
    while (!static_reports.empty() && static_reports.front().t_s < t - report_window_s) static_reports.pop_front();
    if (learner && t >= next_update) {
      const UpdateReport u = learner->update();
      if (u.ran) ++res.learner_updates;
      for (const auto& e : u.errors) res.warnings.push_back("t = " + std::to_string(t) + " s: update of " + e + " failed");
      while (next_update <= t) next_update += params.learning_update_period_s;
    }
    res.seconds_learning += since(t0);

    // --- the policy
    t0 = Clock::now();
    switch (params.policy) {
      case RelayPolicyKind::kDistance: {
        for (RobotState& rb : robots) {
          if (!rb.known || rb.relays_left <= 0) continue;
          if (rb.path_since_static_m >= params.distance_m) {
            dropRelay(rb, rb.point, t, "distance", RelayDrop());
            continue;
          }
          if (rb.path_since_static_m < params.junction_min_spacing_m) continue;
          if (t >= next_junction_cells || !junction_graph) {
            next_junction_cells = t + params.junction_period_s;
            junction_graph.reset();
            auto cells = signalMapCells(map, params.cells);
            if (cells && !cells->empty()) {
              auto g = CellGraph::build(cells.value(), cgp);
              if (g) junction_graph = std::make_unique<CellGraph>(std::move(g.value()));
            }
          }
          if (!junction_graph) continue;
          auto c = junction_graph->snap(rb.position);
          if (!c) continue;
          ++res.junction_tests;
          if (countBranches(*junction_graph, c.value(), params.junction) >= params.junction.min_branches) {
            dropRelay(rb, rb.point, t, "junction", RelayDrop());
          }
        }
        break;
      }
      case RelayPolicyKind::kRss: {
        for (RobotState& rb : robots) {
          if (!rb.known || rb.relays_left <= 0) continue;
          if (rb.best_static_rss_dbm < params.rss_drop_dbm) dropRelay(rb, rb.point, t, "rss", RelayDrop());
        }
        break;
      }
      case RelayPolicyKind::kPropeml: {
        if (t + 1e-9 < next_advice) break;
        while (next_advice <= t + 1e-9) next_advice += params.advice_period_s;
        bool any = false;
        for (const RobotState& rb : robots) any = any || (rb.known && rb.relays_left > 0);
        if (!any) break;
        const auto models = learner->models();
        const PathLossModel* model = models->find(learner->params().default_model);
        if (!model) return E::failure("no model '" + learner->params().default_model + "'");
        const double thr = params.threshold_dbm;
        auto cells = signalMapCells(map, params.cells);
        if (!cells || cells->empty()) {
          ++res.advice_errors;
          break;
        }
        auto graph = CellGraph::build(cells.value(), cgp);
        if (!graph) return E::failure(graph.error());
        // The radio graph over the static radios (predicted edges + the recent
        // reports) and each cell's connection; recomputed after every drop so
        // the next robot's advice knows the new relay.
        std::vector<double> p_conn;
        auto connectCells = [&]() -> Expected<void> {
          auto rg = predictedRadioGraph(*model, t);
          if (!rg) return Expected<void>::failure(rg.error());
          // Each cell's connection through its best first radio.
          p_conn.assign(graph->size(), 0.0);
          std::vector<double> p_links;
          for (std::size_t c = 0; c < graph->size(); ++c) {
            p_conn[c] = predictedCell(*model, rg.value(), graph->cell(c), p_links).p_connected;
          }
          return Expected<void>::success();
        };
        if (auto st = connectCells(); !st) return E::failure(st.error());
        const double relay_power = params.relay_tx_power_dbm;
        const double min_d = feature_params.min_link_distance_m;
        LinkProbabilityFn p_link = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
          if ((a - b).norm() < min_d) return 1.0;
          auto f = extractor.compute(map, a, b);
          if (!f) return 0.0;
          return model->linkProbability(f.value(), relay_power, thr);
        };
        for (RobotState& rb : robots) {
          if (!rb.known || rb.relays_left <= 0) continue;
          auto adv = adviseRelay(graph.value(), p_conn, rb.position, {}, p_link, params.advice);
          if (!adv) {
            ++res.advice_errors;
            continue;
          }
          ++res.advice[toString(adv->action)];
          {
            // the diagnostic: the robot's predicted connection against the truth now
            const std::vector<TruthRadio> radios = truthRadios();
            const bool now = truthRobotConnected(truth, radios, truthConnectedStatics(truth, radios, thr), rb.point,
                                                 rb.tx_power_dbm, thr);
            ++res.diagnostic.advice_checked;
            if (!now) ++res.diagnostic.advice_disconnected[toString(adv->action)];
            if (adv->robot_p_connected >= params.advice.p_drop) {
              ++res.diagnostic.advice_robot_confident;
              if (!now) ++res.diagnostic.advice_robot_confident_disconnected;
            }
          }
          if (adv->cells_gained == 0) continue;  // a relay that connects nothing new is not worth dropping
          if (adv->action != RelayAction::kDropNow && adv->action != RelayAction::kGoBack) continue;
          auto diagnosed = [&](std::size_t point) {
            RelayDrop d;
            predictDrop(*model, t, adv->drop_position, point, d);
            d.predicted_p_connected = adv->drop_p_connected;  // what the advice used
            return d;
          };
          if (adv->action == RelayAction::kDropNow) {
            dropRelay(rb, rb.point, t, "drop_now", diagnosed(rb.point));
          } else if (adv->action == RelayAction::kGoBack) {
            // The robot's past route point nearest the advised drop position.
            const auto passed = truth.passedPoints(rb.id, t);
            std::size_t best = rb.point;
            double best_d = (truth.point(rb.point).position_m - adv->drop_position).norm();
            for (std::size_t p : passed) {
              const double d = (truth.point(p).position_m - adv->drop_position).norm();
              if (d < best_d) {
                best_d = d;
                best = p;
              }
            }
            dropRelay(rb, best, t, "go_back", diagnosed(best));
          }
          if (auto st = connectCells(); !st) return E::failure(st.error());
        }
        break;
      }
    }
    res.seconds_policy += since(t0);

    // --- truth connectivity at this step (after the step's drops)
    const std::vector<TruthRadio> radios = truthRadios();
    const std::vector<bool> conn = truthConnectedStatics(truth, radios, params.threshold_dbm);
    std::vector<std::size_t> linked;
    for (const RobotState& rb : robots) {
      if (!rb.known) continue;
      ++res.robot_steps;
      ++res.robot_steps_by_robot[rb.id];
      const TruthLinkState ls =
          truthRobotLinkState(truth, radios, conn, rb.point, rb.tx_power_dbm, params.threshold_dbm, &linked);
      if (ls == TruthLinkState::kConnected) {
        ++res.connected_steps;
        ++res.connected_steps_by_robot[rb.id];
        continue;
      }
      RelayDiagnostic& dg = res.diagnostic;
      ++dg.disconnected_steps;
      if (ls == TruthLinkState::kNoLink) {
        ++dg.no_link_steps;
        if (rb.relays_left > 0) ++dg.no_link_steps_relays_left;
        continue;
      }
      ++dg.stranded_steps;
      bool on_false_confident = false;
      for (std::size_t i : linked) {
        if (i < n_bases || i - n_bases >= res.drops.size()) continue;  // a base is always connected
        RelayDrop& d = res.drops[i - n_bases];
        ++d.stranded_robot_steps;
        on_false_confident = on_false_confident || d.false_confident;
      }
      if (on_false_confident) ++dg.false_confident_steps;
    }
  }
  summarizeDrops(res.drops, params.threshold_dbm, res.diagnostic);
  return res;
}

}  // namespace propeml
