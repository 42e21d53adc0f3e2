// propeml_relays: relay policies on a simulated mission whose radio truth is
// known: the fraction of robot-time connected to a base and the relays used,
// per policy, with the reliability of the predicted connection.
//
//   propeml_relays MISSION_DIR --policy distance|rss|rss_ladder|marble|propeml|oracle|all [--models DIR]
//                  [--relays-per-robot K] [--threshold-dbm T] [--seed S] [--json OUT]

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "propeml/common/parallel_for.h"
#include "propeml/io/io.h"
#include "propeml/io/mission.h"
#include "propeml/learning/online_learner.h"
#include "propeml/decisions/relay_policy.h"
#include "cli.h"

namespace {

using propeml::cli::fail;

const char* kDescription =
    "Relay policies on a simulated mission with the truth link table: the fraction of robot-time connected to a "
    "base and the relays used.";

const char* kFooter = R"(
Needs MISSION_DIR/route_points.csv and truth_links.csv (docs/mission_format.md,
"Truth links"). Replays the robots' routes and scans in steps of --step-s
(include/propeml/decisions/relay_policy.h says it all). Every policy gets the same
routes, relay budget (--relays-per-robot) and noise: a report's noise is a
function of the seed, the link's two route points and the step. Each robot
follows its route in its own route time; a go_back drop makes it retrace
its route at the speed it drove it, drop, drive forward again and resume,
the walk's time lost and scored. The static radios are the bases and the
relays dropped (at route points, never within 1 m of another). A robot is
connected at a step when a path robot -> relays -> base exists whose every
hop has truth RSS (tx power + path gain of the weaker direction, no noise)
>= --threshold-dbm; robots do not relay. A pair without a truth row does not
hear each other (silence). Policies:
  distance    drop after --distance-m of path since the last static radio
              the robot passed (within 3 m) or dropped, or at a junction of
              the explored free space (>= 3 branches of signal-map cells
              crossing a ring of --junction-radius-m, >= 10 m after the last);
  rss         the paper's rule: drop when the measured RSS (truth + N(0, 2
              dB)) from every static radio is below --rss-drop-dbm (an SNR
              threshold: the noise floor is -94 dBm);
  rss_ladder  the k-th relay when that RSS falls below the k-th step of
              -55, -60, ..., -85, -86 dBm;
  marble      MARBLE's beacon rules: none within 10 m of a base; the first
              after 100 m of route; then when no static radio is within 30
              m, at a junction unless one is within 10 m, at a turn (>= 4 m
              moved, >= 30 deg) unless one is within 15 m;
  propeml     every --advice-period-s, the node's own advice (the radio
              graph with the recent reports and silence, the connectivity
              map as the node keeps it: refreshed every
              --refresh-period-s (10 s) and when a relay is dropped,
              adviseRelay) on the models learning online, offering only
              places near the robot's past route points; the p at the drop
              point, with what the robot measured there, must reach
              relay_advice/p_drop (--p-drop, 0.98);
  oracle      knows the truth: drops where the robot is connected and would
              not be one step ahead; a robot already cut off walks back to
              its latest point where a relay connects (the same actions and
              budget): the reference for "of oracle".
  all         every policy, one after the other.
connected_fraction_per_relay = connected_fraction / relays_used (null
without a relay); share_of_oracle = connected_fraction / the oracle's.
The reliability (text and JSON policies.<name>.reliability,
ece_p_connected): the predicted p_connected of every robot-step (propeml:
its learner's default model; the rules: the starting models', for
information) against the truth, in 10 bins, and at every drop.
The diagnostic (JSON drops[].predicted_* / truth_*, policies.<name>.diagnostic):
each drop's predicted probability of a connection against the truth at its
time; false-confident drops (p >= 0.9, not connected); the robot-steps not
connected, split into no link, stranded on relays not connected, and on
false-confident relays.

Exit status: 0 ok; 1 the run failed; 2 bad input (command line, mission,
truth tables, models).)";

[[noreturn]] void badInput(const std::string& msg) {
  std::cerr << "propeml_relays: " << msg << "\n";
  std::exit(2);
}

/// 10 bins: [{"p_lo", "p_hi", "n", "mean_p", "share_true"}] (mean_p / share_true null when empty).
propeml::cli::Json reliabilityJson(const propeml::ReliabilityTable& t) {
  propeml::cli::Json js = propeml::cli::Json::array();
  for (int b = 0; b < propeml::ReliabilityTable::kBins; ++b) {
    const std::size_t n = t.n[std::size_t(b)];
    js.push_back({{"p_lo", 0.1 * b},
                  {"p_hi", 0.1 * (b + 1)},
                  {"n", n},
                  {"mean_p", n ? t.sum_p[std::size_t(b)] / double(n) : std::nan("")},
                  {"share_true", n ? double(t.n_true[std::size_t(b)]) / double(n) : std::nan("")}});
  }
  return js;
}

struct Options {
  std::string mission;
  std::vector<std::string> policies;
  std::string models, json;
  int relays_per_robot = -1;  ///< -1: from the mission
  double relay_power_dbm = std::nan("");
  double update_period_s = propeml::LearningParams().update_period_s;
  int jobs = 2;
  int threads = 2;  ///< propeml's learning updates and connectivity maps
  propeml::RelayPolicyParams params;
};

Options parse(int argc, char** argv) {
  Options o;
  CLI::App app(kDescription, "propeml_relays");
  propeml::cli::configure(app);
  app.footer(kFooter);
  app.add_option("mission", o.mission, "mission directory with route_points.csv and truth_links.csv")
      ->required()
      ->type_name("MISSION_DIR");
  app.add_option("--policy", o.policies, "distance, rss, rss_ladder, marble, propeml, oracle or all (repeatable)")
      ->required()
      ->type_name("P");
  app.add_option("--models", o.models, "starting models of the propeml policy (propeml_eval --save-models)")
      ->type_name("DIR");
  app.add_option("--relays-per-robot", o.relays_per_robot,
                 "relays each robot carries (default: as many as the mission's robots dropped, else 3)")
      ->type_name("K")
      ->default_str("from the mission")
      ->check(propeml::cli::nonNegativeInteger());
  app.add_option("--threshold-dbm", o.params.threshold_dbm, "a hop is connected at this truth RSS")
      ->type_name("T")
      ->check(propeml::cli::finite());
  app.add_option("--seed", o.params.seed, "measurement noise")->type_name("S")->check(propeml::cli::nonNegativeInteger());
  app.add_option("--json", o.json, "write the results as JSON")->type_name("OUT");
  app.add_option("--step-s", o.params.step_s, "replay step (the mission's report period)")
      ->type_name("S")
      ->check(propeml::cli::finite());
  app.add_option("--relay-power-dbm", o.relay_power_dbm, "power of a dropped relay")
      ->type_name("DBM")
      ->default_str("the mission's relays', else 17")
      ->check(propeml::cli::finite());
  app.add_option("--distance-m", o.params.distance_m, "distance: path between drops")
      ->type_name("M")
      ->check(propeml::cli::finite());
  app.add_option("--junction-radius-m", o.params.junction.ring_radius_m, "distance: ring of the junction test")
      ->type_name("M")
      ->check(propeml::cli::finite());
  app.add_option("--rss-drop-dbm", o.params.rss_drop_dbm, "rss: drop below this from every static radio")
      ->type_name("DBM")
      ->check(propeml::cli::finite());
  app.add_option("--advice-period-s", o.params.advice.publish_period_s,
                 "propeml: advice period of mission time (relay_advice/publish_period_s: the node's ~relay_advice period)")
      ->type_name("S")
      ->check(propeml::cli::finite());
  app.add_option("--advice-lookahead-s", o.params.advice_lookahead_s,
                 "propeml: the advice's goal is the robot's route this far ahead (0: no goal)")
      ->type_name("S")
      ->check(propeml::cli::finite());
  app.add_option("--fading-drop", o.params.fading_drop,
                 "propeml: drop where the robot's link fades even if no explored cell ahead is known to gain (0/1)");
  app.add_option("--retreat-on-loss", o.params.retreat_on_loss,
                 "propeml: a robot that lost the chain by its measurements, with no drop the advice trusts, walks back "
                 "to its newest point with a measured link and drops there (0/1)");
  app.add_option("--ask-on-loss", o.params.ask_on_loss,
                 "propeml: a robot that stops hearing the chain asks for advice at once, not at the next advice "
                 "period (0/1)");
  app.add_option("--measured-places", o.params.advice.measured_places,
                 "propeml: the cells where a robot measured take p from its measurements there, not the prediction "
                 "(relay_advice/measured_places; 0/1)");
  app.add_option("--p-drop", o.params.advice.p_drop,
                 "propeml: a relay is dropped only where its own connection is at least this (relay_advice/p_drop)")
      ->type_name("P")
      ->check(propeml::cli::finite());
  app.add_option("--p-keep", o.params.advice.p_keep,
                 "propeml: above this the robot's own connection is comfortable (relay_advice/p_keep)")
      ->type_name("P")
      ->check(propeml::cli::finite());
  app.add_option("--min-static-spacing-m", o.params.advice.min_static_spacing_m,
                 "propeml: no drop within this of a base or relay (relay_advice/min_static_spacing_m)")
      ->type_name("M")
      ->check(propeml::cli::finite());
  app.add_option("--ahead-share", o.params.advice.ahead_share,
                 "propeml: drop while still connected when this share of the goal's cells is not "
                 "(relay_advice/ahead_share)")
      ->type_name("X")
      ->check(propeml::cli::finite());
  app.add_option("--pace-share", o.params.advice.pace_share,
                 "propeml: an early drop waits this x (time left / relays left) after the last "
                 "(relay_advice/pace_share; 0: no pacing)")
      ->type_name("X")
      ->check(propeml::cli::finite());
  app.add_option("--jobs", o.jobs,
                 "run up to N of: the rules (side by side on one map), propeml, oracle at once (the results do not "
                 "depend on N; memory: a map each)")
      ->type_name("N")
      ->check(CLI::Range(1, 16).description(""));
  app.add_option("--threads", o.threads,
                 "propeml: threads of its learner's updates (learning/threads) and of its connectivity maps "
                 "(signal_map/threads); the results do not depend on N")
      ->type_name("N")
      ->check(CLI::Range(1, 64).description(""));
  app.add_option("--update-period-s", o.update_period_s, "propeml: the learner's update period (learning/update_period_s)")
      ->type_name("S")
      ->check(propeml::cli::finite());
  app.add_option("--refresh-period-s", o.params.cells.refresh_period_s,
                 "propeml: its connectivity map is computed this often (signal_map/refresh_period_s) and when a relay "
                 "is dropped")
      ->type_name("S")
      ->check(propeml::cli::finite());
  app.add_option("--cells-resolution-m", o.params.cells.resolution_m, "propeml / junctions: cell edge")
      ->type_name("M")
      ->check(propeml::cli::finite());
  app.add_option("--max-cells", o.params.cells.max_cells, "propeml / junctions: most cells")
      ->type_name("N")
      ->check(propeml::cli::nonNegativeInteger());
  propeml::cli::parseOrExit(app, argc, argv);
  o.params.cells.threads = o.threads;
  for (const std::string& p : o.policies) {
    if (p == "all") continue;
    auto k = propeml::parseRelayPolicy(p);
    if (!k) propeml::cli::usageError(app, "--policy: " + k.error());
  }
  if (const auto valid = propeml::validateParams(o.params); !valid) propeml::cli::usageError(app, valid.error());
  return o;
}

struct Row {
  std::string name;
  propeml::RelayPolicyResult r;
  double seconds = 0.0;
};

std::vector<propeml::RelayPolicyKind> policyKinds(const Options& opt) {
  std::vector<propeml::RelayPolicyKind> kinds;
  for (const std::string& p : opt.policies) {
    if (p == "all") {
      kinds = propeml::allRelayPolicies();
      break;
    }
    kinds.push_back(propeml::parseRelayPolicy(p).value());
  }
  return kinds;
}

/// The relay budget (K per robot) and the relays' power: the options', else
/// the mission's relays' (relay_<robot>_<n>), else 3 and 17 dBm.
void setBudget(Options& opt, const propeml::Mission& mission) {
  std::map<std::string, int> dropped;
  std::size_t n_relays = 0, n_robots = 0;
  double mission_relay_power = std::nan("");
  for (const auto& r : mission.radios) {
    if (r.kind == propeml::RadioKind::kRobot) ++n_robots;
    if (r.kind != propeml::RadioKind::kRelay) continue;
    ++n_relays;
    if (!std::isfinite(mission_relay_power)) mission_relay_power = r.tx_power_dbm;
    for (const auto& rb : mission.radios) {
      if (rb.kind == propeml::RadioKind::kRobot && r.id.rfind("relay_" + rb.id + "_", 0) == 0) ++dropped[rb.id];
    }
  }
  if (opt.relays_per_robot >= 0) {
    opt.params.relays_per_robot = opt.relays_per_robot;
  } else if (!dropped.empty()) {
    int k = 0;
    for (const auto& [robot, n] : dropped) k = std::max(k, n);
    opt.params.relays_per_robot = k;
  } else if (n_relays > 0 && n_robots > 0) {
    opt.params.relays_per_robot = int((n_relays + n_robots - 1) / n_robots);
  } else {
    opt.params.relays_per_robot = 3;
  }
  opt.params.relay_tx_power_dbm = std::isfinite(opt.relay_power_dbm)        ? opt.relay_power_dbm
                                  : std::isfinite(mission_relay_power) ? mission_relay_power
                                                                       : 17.0;
  opt.params.noise_floor_dbm = mission.noise_floor_dbm;
  if (const auto valid = propeml::validateParams(opt.params); !valid) badInput(valid.error());
}

propeml::LearningParams learningParams(const Options& opt, const propeml::Mission& mission) {
  propeml::LearningParams lp;
  lp.models_directory = opt.models;
  lp.uncertainty.link_threshold_dbm = opt.params.threshold_dbm;
  lp.uncertainty.carrier_frequency_hz = mission.carrier_frequency_hz;  // the physical bound's
  lp.update_period_s = opt.update_period_s;
  lp.threads = opt.threads;
  return lp;
}

/// Runs every policy of `kinds` on the mission: the rules side by side on
/// one map (runRelayPolicies: their robots never walk back, so their maps
/// are the same, integrated once), propeml and oracle each on its own map;
/// these (up to) three jobs run --jobs at a time on threads of their own
/// (each has its own map, learners and state: the results do not depend on
/// it). The rows are in the order of `kinds`.
std::vector<Row> runPolicies(const Options& opt, const std::vector<propeml::RelayPolicyKind>& kinds,
                             const propeml::Mission& mission, const propeml::TruthLinks& truth) {
  propeml::MapParams map_params;
  propeml::FeatureParams feature_params;
  feature_params.carrier_frequency_hz = mission.carrier_frequency_hz;
  const propeml::LearningParams lp = learningParams(opt, mission);
  auto createLearner = [&]() {
    auto l = propeml::OnlineLearner::create(lp);
    if (!l) badInput(l.error());
    return std::move(l.value());
  };
  struct Policy {
    std::size_t row = 0;  // index into kinds
    std::unique_ptr<propeml::OnlineLearner> learner;
    // The rules' drops are scored, for information, by the starting models'
    // default model (not learning: the rules' runs simulate no reports
    // between static radios and feed no learner).
    std::unique_ptr<propeml::OnlineLearner> diagnostic_learner;
    std::shared_ptr<const propeml::ModelSet> diagnostic_models;
    propeml::RelayPolicyRun run;
  };
  auto makePolicy = [&](std::size_t i) {
    auto job = std::make_unique<Policy>();
    job->row = i;
    job->run.params = opt.params;
    job->run.params.policy = kinds[i];
    if (kinds[i] == propeml::RelayPolicyKind::kPropeml) {
      if (opt.models.empty()) std::cerr << "warning: --policy propeml without --models: untrained models\n";
      job->learner = createLearner();
      job->run.learner = job->learner.get();
    } else if (!opt.models.empty()) {
      job->diagnostic_learner = createLearner();
      job->diagnostic_models = job->diagnostic_learner->models();
      job->run.diagnostic_model = job->diagnostic_models->find(lp.default_model);
    }
    return job;
  };
  // the jobs: the rules together, then propeml and oracle each alone
  std::vector<std::vector<std::unique_ptr<Policy>>> jobs(1);
  for (std::size_t i = 0; i < kinds.size(); ++i) {
    if (propeml::followsTheRoutes(kinds[i])) {
      jobs[0].push_back(makePolicy(i));
    } else {
      jobs.emplace_back();
      jobs.back().push_back(makePolicy(i));
    }
  }
  if (jobs[0].empty()) jobs.erase(jobs.begin());
  std::vector<std::optional<Row>> rows(kinds.size());
  std::vector<std::string> errors(jobs.size());
  std::mutex print_mutex;
  auto runJob = [&](std::size_t j) {
    std::vector<propeml::RelayPolicyRun> runs;
    for (const auto& p : jobs[j]) runs.push_back(p->run);
    auto r = propeml::runRelayPolicies(mission, truth, runs, map_params, feature_params);
    if (!r) {
      errors[j] = r.error();
      return;
    }
    const std::lock_guard<std::mutex> lock(print_mutex);  // each job's lines when it ends
    for (std::size_t k = 0; k < runs.size(); ++k) {
      const std::size_t i = jobs[j][k]->row;
      const propeml::RelayPolicyResult& res = r.value()[k];
      for (const auto& w : res.warnings) std::cerr << "warning: " << w << "\n";
      std::fprintf(stderr,
                   "[relays] %s: %.1f s (map %.1f, learning %.1f, policy %.1f, scoring %.1f), %zu samples (+%zu noise "
                   "floor), %zu updates\n",
                   propeml::toString(kinds[i]), res.seconds_total, res.seconds_map, res.seconds_learning,
                   res.seconds_policy, res.seconds_score, res.samples_measured, res.samples_augmented,
                   res.learner_updates);
      if (res.connectivity_maps > 0) {
        std::fprintf(stderr,
                     "[relays] %s: %zu connectivity maps (%.1f s of the policy's), %zu links, %zu reused (%.1f %%; "
                     "their prediction %zu, else their mean %zu, their novelty term %zu, its search updated %zu); "
                     "%zu cells, %zu at a cell of the map before (%.1f %%); %zu over --max-cells (at most %zu candidate cells), %zu advice errors\n",
                     propeml::toString(kinds[i]), res.connectivity_maps, res.seconds_connectivity,
                     res.connectivity_links, res.connectivity_links_reused,
                     100.0 * double(res.connectivity_links_reused) / double(std::max<std::size_t>(1, res.connectivity_links)),
                     res.connectivity_predictions_reused, res.connectivity_means_reused,
                     res.connectivity_novelties_reused, res.connectivity_novelties_updated,
                     res.connectivity_cells, res.connectivity_cells_matched,
                     100.0 * double(res.connectivity_cells_matched) / double(std::max<std::size_t>(1, res.connectivity_cells)),
                     res.connectivity_maps_truncated, res.connectivity_most_candidate_cells, res.advice_errors);
      }
      const double seconds = res.seconds_total;
      rows[i] = Row{propeml::toString(kinds[i]), std::move(r.value()[k]), seconds};
    }
  };
  propeml::parallelFor(jobs.size(), opt.jobs, runJob);
  for (const auto& e : errors) {
    if (!e.empty()) fail(e);
  }
  std::vector<Row> out;
  for (auto& row : rows) out.push_back(std::move(*row));
  return out;
}

double perRelay(const propeml::RelayPolicyResult& r) {
  return r.drops.empty() ? std::nan("") : r.connectedFraction() / double(r.drops.size());
}

/// The oracle's connected fraction among `rows` (NaN: no oracle run).
double oracleFraction(const std::vector<Row>& rows) {
  double oracle = std::nan("");
  for (const Row& row : rows) {
    if (row.name == "oracle") oracle = row.r.connectedFraction();
  }
  return oracle;
}

double ofOracle(double oracle, const propeml::RelayPolicyResult& r) {
  return oracle > 0 ? r.connectedFraction() / oracle : std::nan("");
}

void printSummary(const Options& opt, const propeml::Mission& mission, const std::vector<Row>& rows) {
  std::printf("%s: threshold %.1f dBm, at most %d relays per robot (%.0f dBm), step %.1f s\n", mission.name.c_str(),
              opt.params.threshold_dbm, opt.params.relays_per_robot, opt.params.relay_tx_power_dbm,
              opt.params.step_s);
  const double oracle = oracleFraction(rows);
  std::printf("%-10s %10s %7s %10s %9s %8s %12s  %s\n", "policy", "connected", "relays", "per relay", "of oracle",
              "ECE p", "robot-steps", "drops (robot@t s: reason)");
  for (const Row& row : rows) {
    std::string drops;
    for (const auto& d : row.r.drops) {
      char buf[96];
      std::snprintf(buf, sizeof buf, "%s%s@%.0f:%s", drops.empty() ? "" : " ", d.robot_id.c_str(), d.t_s,
                    d.reason.c_str());
      drops += buf;
    }
    std::printf("%-10s %9.1f%% %7zu %10.3f %9.3f %8.3f %12zu  %s\n", row.name.c_str(),
                100.0 * row.r.connectedFraction(), row.r.drops.size(), perRelay(row.r), ofOracle(oracle, row.r),
                row.r.reliability_steps.ece(), row.r.robot_steps, drops.c_str());
  }
}

void printReliability(const std::vector<Row>& rows) {
  // p_connected against the truth: 10 bins over the robot-steps and the drops
  std::printf("\nreliability of the predicted p_connected (bin: n, mean p, share connected in truth); ECE\n");
  auto reliabilityLine = [](const char* what, const propeml::ReliabilityTable& t) {
    std::string line;
    for (int b = 0; b < propeml::ReliabilityTable::kBins; ++b) {
      const std::size_t n = t.n[std::size_t(b)];
      if (n == 0) continue;
      char buf[80];
      std::snprintf(buf, sizeof buf, " [%.1f,%.1f): %zu %.2f %.2f;", 0.1 * b, 0.1 * (b + 1), n,
                    t.sum_p[std::size_t(b)] / double(n), double(t.n_true[std::size_t(b)]) / double(n));
      line += buf;
    }
    std::printf("  %-6s ECE %.3f over %zu:%s\n", what, t.ece(), t.total(), line.empty() ? " none" : line.c_str());
  };
  for (const Row& row : rows) {
    std::printf(
        "%s (walks %.0f s, advice refused at the drop point %zu, drop_now where the robot heard no static radio %zu, "
        "no free point %zu, retreats %zu)\n",
        row.name.c_str(), row.r.walk_s, row.r.advice_refused_at_point, row.r.advice_refused_unheard,
        row.r.advice_no_free_point, row.r.advice_retreats);
    reliabilityLine("steps", row.r.reliability_steps);
    reliabilityLine("drops", row.r.reliability_drops);
  }
}

void printDiagnostic(const std::vector<Row>& rows, const propeml::TruthLinks& truth) {
  // The diagnostic: each drop's prediction against the truth at its time,
  // and why robots were not connected.
  auto pct = [](std::size_t n, std::size_t of) { return of ? 100.0 * double(n) / double(of) : 0.0; };
  auto dbm = [](double v) {
    char buf[32];
    if (std::isnan(v)) return std::string("?");
    if (std::isinf(v)) return std::string(v > 0 ? "same point" : "none");
    std::snprintf(buf, sizeof buf, "%.1f", v);
    return std::string(buf);
  };
  std::printf("\ndrops: predicted p of a connection at the drop point (propeml: the advice's; rules: the starting "
              "models', for information) against the truth then\n");
  for (const Row& row : rows) {
    const auto& g = row.r.diagnostic;
    std::printf("%s: %zu drops, %zu with a prediction, %zu connected when dropped; false confident (p >= %.2f, not "
                "connected) %zu: first hop down in truth %zu, upstream relay not connected %zu, no first hop %zu\n",
                row.name.c_str(), row.r.drops.size(), g.drops_predicted, g.drops_connected, g.p_drop,
                g.false_confident, g.false_confident_first_hop, g.false_confident_upstream,
                g.false_confident_no_first);
    std::printf("  not connected %.1f %% of robot-steps (%zu): no link %.1f %% (with relays left %.1f %%), stranded "
                "on unconnected relays %.1f %%, of which on false-confident relays %.1f %%\n",
                pct(g.disconnected_steps, row.r.robot_steps), g.disconnected_steps,
                pct(g.no_link_steps, row.r.robot_steps), pct(g.no_link_steps_relays_left, row.r.robot_steps),
                pct(g.stranded_steps, row.r.robot_steps), pct(g.false_confident_steps, row.r.robot_steps));
    if (g.advice_checked) {
      std::string by;
      for (const auto& [a, n] : g.advice_disconnected) by += " " + a + " " + std::to_string(n);
      std::printf("  advice %zu: robot predicted p >= %.2f %zu, of which not connected in truth %zu; advice to a "
                  "robot not connected:%s\n",
                  g.advice_checked, g.p_drop, g.advice_robot_confident, g.advice_robot_confident_disconnected,
                  by.empty() ? " none" : by.c_str());
    }
    for (const auto& d : row.r.drops) {
      std::printf("  %s@%.0f %-8s %-14s (%.1f, %.1f) p %s (at point %s, %.1f m off) first %s p_link %s pred %s dBm "
                  "truth %s dBm%s | truth: %s, best hop %s %s dBm (any: %s %s dBm)%s; stranded %zu robot-steps\n",
                  d.robot_id.c_str(), d.t_s, d.reason.c_str(), truth.point(d.point).id.c_str(),
                  truth.point(d.point).position_m.x(), truth.point(d.point).position_m.y(),
                  std::isnan(d.predicted_p_connected) ? "?" : dbm(d.predicted_p_connected * 100.0).c_str(),
                  std::isnan(d.predicted_p_at_point) ? "?" : dbm(d.predicted_p_at_point * 100.0).c_str(),
                  d.advised_offset_m, d.predicted_first_radio.empty() ? "-" : d.predicted_first_radio.c_str(),
                  std::isnan(d.predicted_first_hop_p_link) ? "?" : dbm(d.predicted_first_hop_p_link * 100.0).c_str(),
                  dbm(d.predicted_first_hop_rss_dbm).c_str(), dbm(d.truth_first_hop_rss_dbm).c_str(),
                  d.predicted_first_radio.empty() ? "" : (d.truth_first_radio_connected ? " (connected)" : " (not connected)"),
                  d.truth_connected ? "connected" : "NOT connected",
                  d.truth_best_radio.empty() ? "-" : d.truth_best_radio.c_str(), dbm(d.truth_best_hop_rss_dbm).c_str(),
                  d.truth_best_any_radio.empty() ? "-" : d.truth_best_any_radio.c_str(),
                  dbm(d.truth_best_any_hop_rss_dbm).c_str(), d.false_confident ? " FALSE CONFIDENT" : "",
                  d.stranded_robot_steps);
      if (!d.advice.empty()) std::printf("    advice: %s\n", d.advice.c_str());
    }
  }
}

void writeJson(const Options& opt, const propeml::Mission& mission, const propeml::TruthLinks& truth,
               const std::vector<Row>& rows) {
  const double oracle = oracleFraction(rows);
  propeml::cli::Json js;
  js["mission"] = mission.name;
  js["directory"] = opt.mission;
  js["threshold_dbm"] = opt.params.threshold_dbm;
  js["relays_per_robot"] = opt.params.relays_per_robot;
  js["relay_tx_power_dbm"] = opt.params.relay_tx_power_dbm;
  js["step_s"] = opt.params.step_s;
  js["seed"] = opt.params.seed;
  js["models"] = opt.models;
  auto& jpol = js["policies"] = propeml::cli::Json::object();
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const auto& r = rows[i].r;
    auto& jr = jpol[rows[i].name];
    jr["connected_fraction"] = r.connectedFraction();
    jr["relays_used"] = r.drops.size();
    jr["connected_fraction_per_relay"] = perRelay(r);
    jr["robot_steps"] = r.robot_steps;
    jr["connected_steps"] = r.connected_steps;
    jr["share_of_oracle"] = ofOracle(oracle, r);
    jr["ece_p_connected"] = r.reliability_steps.ece();
    jr["ece_p_connected_drops"] = r.reliability_drops.ece();
    jr["reliability"] = {{"steps", reliabilityJson(r.reliability_steps)},
                         {"drops", reliabilityJson(r.reliability_drops)}};
    jr["walk_s"] = r.walk_s;
    jr["advice_refused_at_point"] = r.advice_refused_at_point;
    jr["advice_refused_unheard"] = r.advice_refused_unheard;
    jr["advice_retreats"] = r.advice_retreats;
    jr["advice_no_free_point"] = r.advice_no_free_point;
    auto& jrob = jr["per_robot"] = propeml::cli::Json::object();
    for (const auto& [id, n] : r.robot_steps_by_robot) {
      const auto it = r.connected_steps_by_robot.find(id);
      const std::size_t c = it == r.connected_steps_by_robot.end() ? 0 : it->second;
      jrob[id] = n ? double(c) / double(n) : 0.0;
    }
    auto& jdrops = jr["drops"] = propeml::cli::Json::array();
    for (std::size_t d = 0; d < r.drops.size(); ++d) {
      const auto& x = r.drops[d];
      const auto& pt = truth.point(x.point);
      propeml::cli::Json jd;
      jd["robot"] = x.robot_id;
      jd["relay"] = x.relay_id;
      jd["t_s"] = x.t_s;
      jd["point"] = pt.id;
      jd["x_m"] = pt.position_m.x();
      jd["y_m"] = pt.position_m.y();
      jd["reason"] = x.reason;
      jd["advice"] = x.advice;
      jd["predicted_p_connected"] = x.predicted_p_connected;
      jd["predicted_p_at_point"] = x.predicted_p_at_point;
      jd["advised_offset_m"] = x.advised_offset_m;
      jd["decided_p_connected"] = x.decided_p_connected;
      jd["walk_back_s"] = x.walk_back_s;
      jd["predicted_first_radio"] = x.predicted_first_radio;
      jd["predicted_first_hop_p_link"] = x.predicted_first_hop_p_link;
      jd["predicted_first_hop_rss_dbm"] = x.predicted_first_hop_rss_dbm;
      jd["predicted_first_radio_p_connected"] = x.predicted_first_radio_p_connected;
      jd["truth_connected"] = x.truth_connected;
      jd["truth_best_radio"] = x.truth_best_radio;
      jd["truth_best_hop_rss_dbm"] = x.truth_best_hop_rss_dbm;
      jd["truth_best_any_radio"] = x.truth_best_any_radio;
      jd["truth_best_any_hop_rss_dbm"] = x.truth_best_any_hop_rss_dbm;
      jd["truth_first_hop_rss_dbm"] = x.truth_first_hop_rss_dbm;
      jd["truth_first_radio_connected"] = x.truth_first_radio_connected;
      jd["false_confident"] = x.false_confident;
      jd["stranded_robot_steps"] = x.stranded_robot_steps;
      jdrops.push_back(std::move(jd));
    }
    auto& jsteps = jr["timeline"] = propeml::cli::Json::array();
    for (const auto& st : r.timeline) {
      jsteps.push_back({{"t_s", st.t_s}, {"robot", st.robot}, {"x_m", st.position_m.x()}, {"y_m", st.position_m.y()},
                        {"walk", st.walk}, {"relays_left", st.relays_left}, {"p_connected", st.p_connected},
                        {"connected", st.connected}, {"advice", st.advice},
                        {"advice_robot_p", st.advice_robot_p}});
    }
    const auto& g = r.diagnostic;
    auto frac = [&r](std::size_t n) { return r.robot_steps ? double(n) / double(r.robot_steps) : 0.0; };
    auto& jg = jr["diagnostic"];
    jg["p_drop"] = g.p_drop;
    jg["drops_predicted"] = g.drops_predicted;
    jg["drops_connected"] = g.drops_connected;
    jg["false_confident"] = g.false_confident;
    jg["false_confident_first_hop"] = g.false_confident_first_hop;
    jg["false_confident_upstream"] = g.false_confident_upstream;
    jg["false_confident_no_first"] = g.false_confident_no_first;
    jg["disconnected_steps"] = g.disconnected_steps;
    jg["no_link_steps"] = g.no_link_steps;
    jg["no_link_steps_relays_left"] = g.no_link_steps_relays_left;
    jg["stranded_steps"] = g.stranded_steps;
    jg["false_confident_steps"] = g.false_confident_steps;
    jg["disconnected_fraction"] = frac(g.disconnected_steps);
    jg["no_link_fraction"] = frac(g.no_link_steps);
    jg["stranded_fraction"] = frac(g.stranded_steps);
    jg["false_confident_lost_fraction"] = frac(g.false_confident_steps);
    jg["advice_checked"] = g.advice_checked;
    jg["advice_robot_confident"] = g.advice_robot_confident;
    jg["advice_robot_confident_disconnected"] = g.advice_robot_confident_disconnected;
    auto& jad = jg["advice_disconnected"] = propeml::cli::Json::object();
    for (const auto& [a, n] : g.advice_disconnected) jad[a] = n;
    auto& ja = jr["advice"] = propeml::cli::Json::object();
    for (const auto& [a, n] : r.advice) ja[a] = n;
    jr["advice_errors"] = r.advice_errors;
    jr["samples_measured"] = r.samples_measured;
    jr["samples_augmented"] = r.samples_augmented;
    jr["learner_updates"] = r.learner_updates;
    jr["seconds"] = rows[i].seconds;
  }
  const auto st = propeml::writeFileAtomically(opt.json, propeml::cli::jsonText(js));
  if (!st) fail(st.error());
}

}  // namespace

int main(int argc, char** argv) {
  Options opt = parse(argc, argv);
  const std::vector<propeml::RelayPolicyKind> kinds = policyKinds(opt);
  propeml::LoadReport report;
  auto mission = propeml::loadMission(opt.mission, &report);
  if (!mission) badInput(mission.error());
  auto truth = propeml::TruthLinks::load(opt.mission);
  if (!truth) badInput(truth.error());
  std::fprintf(stderr, "[relays] %s: %zu route points, %zu truth links\n", mission->name.c_str(), truth->size(),
               truth->links());
  setBudget(opt, mission.value());
  const std::vector<Row> rows = runPolicies(opt, kinds, mission.value(), truth.value());
  printSummary(opt, mission.value(), rows);
  printReliability(rows);
  printDiagnostic(rows, truth.value());
  if (!opt.json.empty()) writeJson(opt, mission.value(), truth.value(), rows);
  return 0;
}
