// propeml_eval: trains the eleven PropEM-L models on one mission and scores
// them there (holdout), on other missions (offline) and while adapting to
// them (online), as in the paper's Tables I-III.
//
//   propeml_eval --train MISSION_DIR [--eval MISSION_DIR ...] [--online]
//                [--seed N] [--json FILE] [--save-models DIR] [--split-s T]

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <cairo.h>

#include "propeml/learning/evaluation.h"
#include "propeml/io/mission.h"
#include "propeml/models/model_store.h"
#include "propeml/learning/replay.h"
#include "cli.h"

namespace {

using propeml::cli::fail;
using Clock = std::chrono::steady_clock;

const char* kDescription =
    "Trains the 11 PropEM-L models on one mission and scores them there (holdout), on other missions "
    "(offline) and while adapting to them (online).";

const char* kFooter = R"(
Trains all 11 models (6 conventional, 5 MLPs) on a random 70 % of the train
mission's samples and scores them (mean absolute error of the path loss, dB):
  holdout  on the other 30 % of the train mission (the paper's shuffled
           split: a test sample usually has a training sample of the same
           link a report earlier);
  holdout_time  the same models trained on 70 % of the train mission's
           --time-block-s (60 s) blocks and scored on the other 30 % (a
           seeded draw of whole blocks; training samples within 10 s of a
           test block left out): at ~1 m/s a block is ~60 m of route, past
           the 10 m within which a neighbour predicts a sample;
  offline  on every sample of each --eval mission;
  online   (--online) on each --eval mission, replayed in time order from the
           offline models into the node's online learner (OnlineLearner,
           learning.update_period_s = --period): every --period s of
           mission time the
           conventional models are refit on the mission so far and each MLP
           is updated on the last period's samples, guarded: a copy trains
           up to --epochs epochs on them (and on --online-rehearsal
           times as many older samples of the mission) but the newest
           --online-holdout of them; the epoch count that predicts
           those best is taken, and only if it beats the current model there
           by more than --online-min-gain dB, as many epochs on all of
           them; otherwise the MLP stays as it was. (--online-holdout 0
           --online-rehearsal 0 --epochs 10: the unguarded rule before.)
           Each sample is predicted before any update that used it.
Every model's offline std comes from out-of-fold residuals (--std-folds,
5: the 60 s blocks dealt to 5 folds; each fold predicted by a copy fitted
on the other four), not from its own training residuals.
With --split-s T the split is in time instead: the models train on every
sample of the train mission with t < T s, holdout scores its samples with
t >= T, and offline / online score only the samples with t >= T of each
--eval mission (each mission is still replayed from its start, so the map
and features are those the node would have). `--train M --eval M --split-s T`
trains on the first part of a mission and evaluates on the rest.
The predictive distribution of every model (mean and std: its residual
scale, calibrated online with every sample in online mode) is scored on each
(mission, mode): coverage of the central 50 / 80 / 90 % intervals and the
mean width of the 90 % one (measured samples), and for the link event
RSS >= --link-threshold-dbm (-85; a noise-floor sample is a lost link) the
Brier score, log loss and expected calibration error (10 bins), each beside
the same model with a constant std from its training residuals; online
also the MAE by how far the receiver is from where the same static radio
was measured in an earlier update period (0-2 m, 2-10 m, > 10 m, never).
--plots DIR writes a reliability diagram of the default model (nn_all) per
(mission, mode) as DIR/reliability_<mission>_<mode>.png.
Prints the MAE tables, the feature correlations with the measured RSS, how
the map's visibility classes agree with the true line of sight (rss.csv's
optional `los`) per pair kind, and the fitted parameters; --json writes
them; --save-models writes the models
trained on the train mission (DIR/<model>.model, for the node).

Exit status: 0 ok; 1 a mission could not be read or the run failed; 2 bad
command line.)";

struct Options {
  std::string train;
  std::vector<std::string> eval;
  bool online = false;
  bool augment = true;
  double split_s = std::numeric_limits<double>::quiet_NaN();  ///< --split-s T (NaN: random holdout split)
  propeml::MapParams map;  ///< --no-surface-planes: map.surface_planes = false
  double end_clearance_m = propeml::FeatureParams().end_clearance_m;  ///< --end-clearance-m M
  std::string json, save_models, plots;
  propeml::EvalParams params;  ///< params.threads: --threads (also the replay's featurising threads)
  /// The online learner's parameters: --period its update_period_s (the
  /// rest from `params`: onlineLearningParams).
  propeml::LearningParams learning;
};

/// The default of --threads: the machine's cores, at most 8.
int defaultThreads() {
  const unsigned n = std::thread::hardware_concurrency();
  return int(std::clamp(n, 1u, 8u));
}

Options parse(int argc, char** argv) {
  Options o;
  o.params.threads = defaultThreads();
  CLI::App app(kDescription, "propeml_eval");
  propeml::cli::configure(app);
  app.footer(kFooter);
  app.add_option("--train", o.train, "mission directory to train on")->required()->type_name("MISSION_DIR");
  app.add_option("--eval", o.eval, "mission directory to score offline / online on (repeatable)")
      ->type_name("MISSION_DIR")
      ->default_str("")
      ->allow_extra_args(false);
  app.add_flag("--online", o.online, "also score online learning on each --eval mission");
  app.add_option("--seed", o.params.seed, "holdout split and MLP weights")
      ->type_name("N")
      ->check(propeml::cli::nonNegativeInteger());
  app.add_option("--json", o.json, "write the results as JSON")->type_name("FILE");
  app.add_option("--save-models", o.save_models, "write the models trained on the train mission")
      ->type_name("DIR");
  app.add_option("--period", o.learning.update_period_s,
                 "learning.update_period_s: online update period of mission time [s]")
      ->type_name("S");
  app.add_option("--epochs", o.params.online_epochs, "most MLP epochs of an online update")->type_name("N");
  app.add_option("--online-holdout", o.params.mlp.online_holdout_fraction,
                 "share of an update's newest samples held back to choose the epochs")
      ->type_name("F");
  app.add_option("--online-min-gain", o.params.mlp.online_min_gain_db,
                 "gain on the held-back samples an update must beat [dB]")
      ->type_name("DB");
  app.add_option("--online-rehearsal", o.params.mlp.online_rehearsal,
                 "older samples of the mission per new one in an update")
      ->type_name("R");
  app.add_flag_function("--no-augment", [&o](std::int64_t) { o.augment = false; }, "no noise-floor samples for silent links");
  app.add_option("--std-folds", o.params.cross_fit.folds,
                 "the offline std from out-of-fold residuals of this many time-block folds (0: training residuals)")
      ->type_name("K");
  app.add_option("--time-block-s", o.params.cross_fit.block_s,
                 "the time block of those folds and of the holdout_time split [s]")
      ->type_name("S");
  app.add_option("--split-s", o.split_s, "split the train mission in time at T [s] instead of at random")
      ->type_name("T")
      ->default_str("none: random split")
      ->check(propeml::cli::finite());
  app.add_flag_function("--no-surface-planes", [&o](std::int64_t) { o.map.surface_planes = false; },
               "every occupied voxel solid (the features before the surface planes)");
  app.add_option("--end-clearance-m", o.end_clearance_m, "features.end_clearance_m")->type_name("M");
  app.add_option("--link-threshold-dbm", o.params.link_threshold_dbm,
                 "the link event of the calibration scores: RSS >= this [dBm]")
      ->type_name("DBM")
      ->check(propeml::cli::finite());
  app.add_option("--plots", o.plots, "write reliability diagrams (PNG) of nn_all to this directory")
      ->type_name("DIR");
  app.add_option("--aci-step-global", o.params.uncertainty.aci_step_global,
                 "uncertainty.aci_step_global: online step of the global log std scale")
      ->type_name("G");
  app.add_option("--aci-step-bin", o.params.uncertainty.aci_step_bin,
                 "uncertainty.aci_step_bin: online step of a link bin's log std scale")
      ->type_name("G");
  app.add_option("--link-step", o.params.uncertainty.link_step,
                 "uncertainty.link_step: online step of the link-probability recalibration (0: the Gaussian's)")
      ->type_name("S");
  app.add_option("--link-step-unknown", o.params.uncertainty.link_step_unknown,
                 "uncertainty.link_step_unknown: online step of that recalibration's own offset and slope for links "
                 "whose std is mostly unseen space or novelty (0: one recalibration for every link)")
      ->type_name("S");
  app.add_option("--max-waveguide-gain-db", o.params.uncertainty.max_waveguide_gain_db,
                 "uncertainty.max_waveguide_gain_db: no path loss predicted below free space minus this [dB]")
      ->type_name("DB");
  app.add_option("--unknown-std-db-per-m", o.params.uncertainty.unknown_std_db_per_m,
                 "uncertainty.unknown_std_db_per_m: std added per metre of unknown or maybe-occupied line of sight "
                 "(0: none)")
      ->type_name("K");
  app.add_option("--max-unknown-std-db", o.params.uncertainty.max_unknown_std_db,
                 "uncertainty.max_unknown_std_db: that added std is at most this [dB]")
      ->type_name("DB");
  app.add_option("--novelty-std-db", o.params.uncertainty.novelty_std_db,
                 "uncertainty.novelty_std_db: std added per unit of feature distance to the nearest link learned from "
                 "beyond --novelty-free (0: none)")
      ->type_name("DB");
  app.add_option("--novelty-free", o.params.uncertainty.novelty_free,
                 "uncertainty.novelty_free: the feature distance that adds nothing")
      ->type_name("N");
  app.add_option("--aci-step-unknown", o.params.uncertainty.aci_step_unknown,
                 "uncertainty.aci_step_unknown: online step of that added std's own log scale (<= 0; 0: none)")
      ->type_name("G");
  app.add_option("--train-epochs", o.params.mlp.max_epochs, "mlp.max_epochs: most epochs of the offline MLP training")
      ->type_name("N");
  app.add_option("--patience", o.params.mlp.patience, "mlp.patience: epochs without validation gain before stopping")
      ->type_name("N");
  app.add_option("--threads", o.params.threads,
                 "threads featurising the replay's samples and training / predicting the online models side by side "
                 "(the results do not depend on it)")
      ->type_name("N")
      ->default_str("the cores, at most 8");
  propeml::cli::parseOrExit(app, argc, argv);
  o.params.mlp.seed = o.params.seed;
  o.params.uncertainty.link_threshold_dbm = o.params.link_threshold_dbm;  // the event recalibrated online
  o.learning = propeml::onlineLearningParams(o.params, o.learning);
  propeml::FeatureParams fp;
  fp.end_clearance_m = o.end_clearance_m;
  for (const auto& valid :
       {propeml::validateParams(o.params), propeml::validateParams(o.learning), propeml::validateParams(fp)}) {
    if (!valid) propeml::cli::usageError(app, valid.error());
  }
  return o;
}

struct MissionData {
  std::string name;
  double carrier_frequency_hz = 0.0;
  std::vector<propeml::Sample> samples;
  /// The map's visibility classes against the true line of sight, per pair kind.
  std::map<std::string, propeml::VisibilityAgreement> visibility;
};

MissionData replay(const std::string& dir, bool augment, const propeml::MapParams& map_params,
                   double end_clearance_m, int threads) {
  const auto t0 = Clock::now();
  propeml::LoadReport report;
  auto mission = propeml::loadMission(dir, &report);
  if (!mission) fail(mission.error());
  for (const auto& w : report.warnings) std::cerr << "warning: " << w << "\n";
  propeml::FeatureParams fp;
  fp.carrier_frequency_hz = mission->carrier_frequency_hz;
  fp.end_clearance_m = end_clearance_m;
  propeml::ReplayParams rp;
  rp.augment = augment;
  rp.feature_threads = threads;
  propeml::MissionReplay r(mission.value(), map_params, fp, rp);
  propeml::ReplayStats st;
  MissionData d{mission->name, mission->carrier_frequency_hz, r.runAll(&st), {}};
  d.visibility = propeml::visibilityAgreement(d.samples, mission.value());
  std::fprintf(stderr,
               "[eval] %s: %zu samples (%zu measured, %zu augmented) in %.1f s (%zu scans, %zu points: reading PCDs "
               "%.1f s, integrating %.1f s, featurising %.1f s)\n",
               d.name.c_str(), d.samples.size(), st.samples_measured, st.samples_augmented,
               std::chrono::duration<double>(Clock::now() - t0).count(), st.scans_integrated, st.points_integrated,
               st.load_s, st.integrate_s, st.features_s);
  return d;
}

struct Result {
  std::string mission, mode;
  std::map<std::string, propeml::Score> scores;
};

/// One panel of a reliability diagram at (x0, y0), size w x h: the mean
/// predicted probability against the observed frequency per bin (dots
/// sized by the bin's share of samples), the diagonal, the title.
void drawReliability(cairo_t* cr, double x0, double y0, double w, double h, const std::string& title,
                     const std::array<std::size_t, propeml::kReliabilityBins>& n,
                     const std::array<double, propeml::kReliabilityBins>& p,
                     const std::array<double, propeml::kReliabilityBins>& y, double ece, double brier) {
  const double m = 48, pw = w - 2 * m, ph = h - 2 * m;
  auto X = [&](double v) { return x0 + m + v * pw; };
  auto Y = [&](double v) { return y0 + m + (1 - v) * ph; };
  cairo_set_source_rgb(cr, 0.96, 0.96, 0.96);
  cairo_rectangle(cr, X(0), Y(1), pw, ph);
  cairo_fill(cr);
  cairo_set_line_width(cr, 1.0);
  cairo_set_source_rgb(cr, 0.8, 0.8, 0.8);
  for (int i = 1; i < 10; ++i) {
    cairo_move_to(cr, X(i / 10.0), Y(0));
    cairo_line_to(cr, X(i / 10.0), Y(1));
    cairo_move_to(cr, X(0), Y(i / 10.0));
    cairo_line_to(cr, X(1), Y(i / 10.0));
  }
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0.4, 0.4, 0.4);
  cairo_move_to(cr, X(0), Y(0));
  cairo_line_to(cr, X(1), Y(1));
  cairo_stroke(cr);
  std::size_t total = 0;
  for (std::size_t c : n) total += c;
  cairo_set_source_rgb(cr, 0.1, 0.35, 0.75);
  cairo_set_line_width(cr, 2.0);
  bool first = true;
  for (int b = 0; b < propeml::kReliabilityBins; ++b) {
    if (!n[std::size_t(b)]) continue;
    if (first) {
      cairo_move_to(cr, X(p[std::size_t(b)]), Y(y[std::size_t(b)]));
    } else {
      cairo_line_to(cr, X(p[std::size_t(b)]), Y(y[std::size_t(b)]));
    }
    first = false;
  }
  cairo_stroke(cr);
  for (int b = 0; b < propeml::kReliabilityBins; ++b) {
    if (!n[std::size_t(b)]) continue;
    const double share = total ? double(n[std::size_t(b)]) / double(total) : 0.0;
    cairo_arc(cr, X(p[std::size_t(b)]), Y(y[std::size_t(b)]), 3.0 + 12.0 * std::sqrt(share), 0, 2 * M_PI);
    cairo_fill(cr);
  }
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, X(0), Y(1), pw, ph);
  cairo_set_line_width(cr, 1.0);
  cairo_stroke(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 12);
  for (int i = 0; i <= 10; i += 2) {
    char buf[8];
    std::snprintf(buf, sizeof buf, "%.1f", i / 10.0);
    cairo_move_to(cr, X(i / 10.0) - 8, Y(0) + 16);
    cairo_show_text(cr, buf);
    cairo_move_to(cr, X(0) - 28, Y(i / 10.0) + 4);
    cairo_show_text(cr, buf);
  }
  cairo_move_to(cr, X(0.25), Y(0) + 34);
  cairo_show_text(cr, "predicted P(link)");
  cairo_save(cr);
  cairo_move_to(cr, X(0) - 36, Y(0.25));
  cairo_rotate(cr, -M_PI / 2);
  cairo_show_text(cr, "observed frequency");
  cairo_restore(cr);
  cairo_set_font_size(cr, 13);
  cairo_move_to(cr, X(0), Y(1) - 24);
  cairo_show_text(cr, title.c_str());
  char stats[96];
  std::snprintf(stats, sizeof stats, "ECE %.3f   Brier %.4f   n %zu", ece, brier, total);
  cairo_set_font_size(cr, 12);
  cairo_move_to(cr, X(0), Y(1) - 8);
  cairo_show_text(cr, stats);
}

/// DIR/reliability_<mission>_<mode>.png: the model's distribution beside
/// the constant-std reference. "" or an error.
std::string writeReliabilityPng(const std::string& path, const std::string& what, const std::string& model,
                                const propeml::CalibrationScore& c, double threshold_dbm) {
  const int W = 900, H = 470;
  cairo_surface_t* surface = cairo_image_surface_create(CAIRO_FORMAT_RGB24, W, H);
  cairo_t* cr = cairo_create(surface);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  char head[200];
  std::snprintf(head, sizeof head, "%s, %s: P(RSS >= %.0f dBm), reliability", what.c_str(), model.c_str(),
                threshold_dbm);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_BOLD);
  cairo_set_font_size(cr, 14);
  cairo_move_to(cr, 16, 20);
  cairo_show_text(cr, head);
  drawReliability(cr, 0, 20, W / 2.0, H - 20, "residual scale + online calibration", c.bin_n, c.bin_predicted,
                  c.bin_observed, c.ece, c.brier);
  drawReliability(cr, W / 2.0, 20, W / 2.0, H - 20, "constant std (training residuals)", c.bin_n_constant_std,
                  c.bin_predicted_constant_std, c.bin_observed_constant_std, c.ece_constant_std,
                  c.brier_constant_std);
  cairo_destroy(cr);
  const std::string tmp = path + ".tmp";
  const cairo_status_t st = cairo_surface_write_to_png(surface, tmp.c_str());
  cairo_surface_destroy(surface);
  if (st != CAIRO_STATUS_SUCCESS) return path + ": cannot write PNG (" + cairo_status_to_string(st) + ")";
  if (std::rename(tmp.c_str(), path.c_str()) != 0) return path + ": cannot write";
  return "";
}

std::string fileSafe(std::string s) {
  for (char& c : s) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.')) c = '_';
  }
  return s;
}

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

/// The train and --eval missions, replayed.
struct Missions {
  MissionData train;
  std::vector<MissionData> evals;
  /// The train mission, then the --eval ones.
  std::vector<const MissionData*> all() const {
    std::vector<const MissionData*> out = {&train};
    for (const auto& e : evals) out.push_back(&e);
    return out;
  }
};

/// Replays every mission; sets the models' lower bound (free space at the
/// train mission's carrier), warning of an --eval mission at another one.
Missions replayMissions(Options& opt) {
  Missions ms{replay(opt.train, opt.augment, opt.map, opt.end_clearance_m, opt.params.threads), {}};
  for (const auto& e : opt.eval) {
    ms.evals.push_back(replay(e, opt.augment, opt.map, opt.end_clearance_m, opt.params.threads));
  }
  opt.params.uncertainty.carrier_frequency_hz = ms.train.carrier_frequency_hz;
  for (const auto& e : ms.evals) {
    if (e.carrier_frequency_hz != ms.train.carrier_frequency_hz) {
      std::fprintf(stderr, "[eval] warning: %s is at %g Hz, the models' lower bound at %g Hz (%s)\n", e.name.c_str(),
                   e.carrier_frequency_hz, ms.train.carrier_frequency_hz, ms.train.name.c_str());
    }
  }
  if (ms.train.samples.size() < 10) {
    fail(ms.train.name + ": only " + std::to_string(ms.train.samples.size()) + " samples");
  }
  return ms;
}

/// The train mission's samples split into training and holdout ones.
struct HoldoutSplit {
  std::vector<propeml::Sample> train_part, test_part;
};

/// The holdout split: random, or in time (--split-s; then the --eval
/// missions keep only their samples at or after it).
HoldoutSplit holdoutSplit(const Options& opt, Missions& ms) {
  HoldoutSplit h;
  const MissionData& train = ms.train;
  if (std::isfinite(opt.split_s)) {
    for (const auto& s : train.samples) (s.t_s < opt.split_s ? h.train_part : h.test_part).push_back(s);
    if (h.train_part.size() < 10) {
      fail(train.name + ": only " + std::to_string(h.train_part.size()) + " samples before --split-s");
    }
    for (auto& e : ms.evals) {
      e.samples.erase(std::remove_if(e.samples.begin(), e.samples.end(),
                                     [&](const propeml::Sample& s) { return s.t_s < opt.split_s; }),
                      e.samples.end());
      if (e.samples.empty()) fail(e.name + ": no sample at or after --split-s");
    }
    std::fprintf(stderr, "[eval] split at t = %.1f s: %zu samples before, %zu after\n", opt.split_s,
                 h.train_part.size(), h.test_part.size());
    return h;
  }
  std::vector<std::size_t> idx(train.samples.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  std::mt19937_64 rng(opt.params.seed);
  std::shuffle(idx.begin(), idx.end(), rng);
  const std::size_t n_train = std::size_t(std::round(opt.params.holdout_train_fraction * double(idx.size())));
  std::vector<std::size_t> tr(idx.begin(), idx.begin() + long(n_train)), te(idx.begin() + long(n_train), idx.end());
  std::sort(tr.begin(), tr.end());
  std::sort(te.begin(), te.end());
  for (auto i : tr) h.train_part.push_back(train.samples[i]);
  for (auto i : te) h.test_part.push_back(train.samples[i]);
  return h;
}

/// The 11 models fitted on the training part of the train mission.
propeml::ModelSet fitModels(const Options& opt, const std::vector<propeml::Sample>& samples,
                            const std::string& train_name) {
  auto models = propeml::ModelSet::create(opt.params.mlp, opt.params.uncertainty);
  if (!models) fail(models.error());
  std::fprintf(stderr, "[eval] training 11 models on %zu samples of %s\n", samples.size(), train_name.c_str());
  if (auto f = models.value().fit(samples, opt.params.cross_fit, opt.params.threads); !f) fail(f.error());
  return std::move(models.value());
}

/// holdout_time: whole blocks of time held out (a test sample has no
/// training sample of the same link seconds before it, as in the shuffled
/// split), the models of the same kind trained on the rest. Appended to
/// `results` unless the train mission is too short.
void scoreHoldoutTime(const Options& opt, const MissionData& train, std::vector<Result>& results) {
  std::vector<propeml::Sample> train_time, test_time;
  propeml::timeBlockHoldout(train.samples, opt.params, train_time, test_time);
  if (train_time.size() >= 10 && !test_time.empty()) {
    auto time_models = propeml::ModelSet::create(opt.params.mlp, opt.params.uncertainty);
    if (!time_models) fail(time_models.error());
    std::fprintf(stderr, "[eval] holdout_time: %zu samples in %.0f s blocks held out, %zu trained on\n",
                 test_time.size(), opt.params.cross_fit.block_s, train_time.size());
    if (auto f = time_models.value().fit(train_time, opt.params.cross_fit, opt.params.threads); !f) fail(f.error());
    results.push_back({train.name, "holdout_time",
                       propeml::scoreModels(time_models.value(), test_time, opt.params.link_threshold_dbm)});
  } else {
    std::fprintf(stderr, "[eval] holdout_time: %s is too short for %.0f s blocks (no holdout_time)\n",
                 train.name.c_str(), opt.params.cross_fit.block_s);
  }
}

/// Online learning on each --eval mission, appended to `results`. It starts
/// from the models as a node loads them from --save-models: through their
/// files, which keep the weights, scaling and std but not the optimiser's
/// state (a node starts with a fresh Adam). Continuing offline training's
/// Adam state instead gave other online figures (mine -> urban: nn_vox 5.06
/// dB vs 4.62, nn_vis 6.87 vs 6.35) and a node that disagreed with this tool
/// (scripts/node_vs_eval.sh).
void scoreOnline(const Options& opt, const propeml::ModelSet& models, const std::vector<MissionData>& evals,
                 std::vector<Result>& results) {
  const std::string start_dir = std::string(std::getenv("TMPDIR") ? std::getenv("TMPDIR") : "/tmp") +
                                "/propeml_eval_start_" + std::to_string(::getpid());
  if (auto saved = propeml::saveModelSet(models, start_dir); !saved) fail(saved.error());
  auto start = propeml::loadModelSet(start_dir, opt.params.mlp, opt.params.uncertainty);
  std::error_code ec;
  std::filesystem::remove_all(start_dir, ec);
  if (!start) fail(start.error());
  for (const auto& e : evals) {
    std::fprintf(stderr, "[eval] online on %s (%zu samples, update every %.0f s)\n", e.name.c_str(),
                 e.samples.size(), opt.learning.update_period_s);
    // the node's engine: an OnlineLearner fed the samples in order
    propeml::ModelSet adapting = start.value();
    results.push_back({e.name, "online", propeml::onlineScore(adapting, e.samples, opt.learning)});
  }
}

/// The MAE of every model in every (mission, mode), and the sample counts.
void printMaeTable(const std::vector<Result>& results) {
  std::printf("Mean absolute error of the path loss [dB] (all samples / measured only)\n");
  std::printf("%-24s", "model");
  for (const auto& r : results) std::printf(" %22s", (r.mission + "/" + r.mode).substr(0, 22).c_str());
  std::printf("\n");
  for (const auto& name : propeml::modelNames()) {
    std::printf("%-24s", name.c_str());
    for (const auto& r : results) {
      const auto& s = r.scores.at(name);
      std::printf("        %6.2f / %6.2f", s.mae_db, s.mae_measured_db);
    }
    std::printf("\n");
  }
  std::printf("%-24s", "samples");
  for (const auto& r : results) {
    const auto& s = r.scores.begin()->second;
    std::printf("    %8zu / %8zu", s.n, s.n_measured);
  }
  std::printf("\n");
}

/// The online MAE of every model by revisit band.
void printRevisitTable(const Result& r) {
  std::printf("Online MAE [dB] by the receiver's distance from the nearest position measured in an earlier "
              "period with the same static radio (samples)\n%-24s", "model");
  for (const char* b : propeml::revisitBandNames()) std::printf(" %16s", b);
  std::printf("\n");
  for (const auto& name : propeml::modelNames()) {
    const auto& s = r.scores.at(name);
    std::printf("%-24s", name.c_str());
    for (int b = 0; b < propeml::kRevisitBands; ++b) {
      std::printf("   %6.2f (%5zu)", s.mae_by_revisit_db[std::size_t(b)], s.n_by_revisit[std::size_t(b)]);
    }
    std::printf("\n");
  }
}

/// The predictive distribution's scores of one (mission, mode): the whole
/// of it, the first 600 s and, online, the MAE by revisit band.
void printCalibration(const Result& r, const propeml::ModelSet& models, double thr) {
  std::printf(
      "\nPredictive distribution, %s/%s: interval coverage (measured samples) and the link event RSS >= "
      "%.1f dBm (all samples); [c]: constant std from the training residuals\n",
      r.mission.c_str(), r.mode.c_str(), thr);
  std::printf("%-24s %6s %6s %6s %8s %7s %7s %9s %9s %7s %7s %8s\n", "model", "cov50", "cov80", "cov90",
              "width90", "cov90c", "brier", "brier[c]", "logloss", "ece", "ece[c]", "std[c]");
  for (const auto& name : propeml::modelNames()) {
    const auto& c = r.scores.at(name).calibration;
    const auto* m = models.find(name);
    std::printf("%-24s %6.3f %6.3f %6.3f %8.1f %7.3f %7.4f %9.4f %9.3f %7.3f %7.3f %8.2f\n", name.c_str(),
                c.coverage_50, c.coverage_80, c.coverage_90, c.interval_width_90_db, c.coverage_90_constant_std,
                c.brier, c.brier_constant_std, c.log_loss, c.ece, c.ece_constant_std,
                m ? m->uncertainty().constantStdDb() : std::nan(""));
  }
  std::printf("%s/%s: the first 600 s; the links predicted up (p_link >= 0.9) and down (<= 0.1): the share "
              "up (samples); brier[c]: the reference with its own recalibration, [raw] without\n",
              r.mission.c_str(), r.mode.c_str());
  std::printf("%-24s %9s %9s %9s %9s %16s %16s %9s\n", "model", "cov90@600", "width@600", "brier@600",
              "brier[c]@", "up|p>=0.9", "up|p<=0.1", "brier[raw]");
  for (const auto& name : propeml::modelNames()) {
    const auto& c = r.scores.at(name).calibration;
    std::printf("%-24s %9.3f %9.1f %9.4f %9.4f %7.3f (%6zu) %7.3f (%6zu) %9.4f\n", name.c_str(),
                c.coverage_90_first_600s, c.interval_width_90_first_600s_db, c.brier_first_600s,
                c.brier_constant_std_first_600s, c.up_share_p_link_ge_0_9, c.n_p_link_ge_0_9,
                c.up_share_p_link_le_0_1, c.n_p_link_le_0_1, c.brier_constant_std_raw);
  }
  if (r.mode == "online") printRevisitTable(r);
}

/// --plots: a reliability diagram of nn_all per (mission, mode).
void writePlots(const std::string& dir, const std::vector<Result>& results, double thr) {
  ::mkdir(dir.c_str(), 0755);
  for (const auto& r : results) {
    const std::string path = dir + "/reliability_" + fileSafe(r.mission) + "_" + r.mode + ".png";
    const std::string err =
        writeReliabilityPng(path, r.mission + "/" + r.mode, "nn_all", r.scores.at("nn_all").calibration, thr);
    if (!err.empty()) fail(err);
    std::fprintf(stderr, "[eval] %s\n", path.c_str());
  }
}

/// Per mission, each feature's correlation with the measured RSS.
using Correlations = std::map<std::string, std::map<std::string, double>>;

/// The feature correlations of every mission, printed; returned for the JSON.
Correlations printCorrelations(const std::vector<const MissionData*>& all_missions) {
  std::printf("\nPearson correlation with the measured RSS\n%-24s", "feature");
  Correlations corr;
  for (const auto* m : all_missions) {
    corr[m->name] = propeml::featureCorrelations(m->samples);
    std::printf(" %14s", m->name.substr(0, 14).c_str());
  }
  std::printf("\n");
  for (const auto& f : propeml::correlationFeatures()) {
    std::printf("%-24s", f.c_str());
    for (const auto* m : all_missions) std::printf(" %14.3f", corr[m->name][f]);
    std::printf("\n");
  }
  return corr;
}

/// "12.3 %", or "-" for no share, 7 characters wide.
std::string percent(double share) {
  char buf[16];
  if (std::isfinite(share)) {
    std::snprintf(buf, sizeof buf, "%5.1f %%", 100.0 * share);
  } else {
    std::snprintf(buf, sizeof buf, "%7s", "-");
  }
  return std::string(buf);
}

/// How the map's visibility classes agree with the true line of sight, per
/// mission and pair kind.
void printVisibility(const std::vector<const MissionData*>& all_missions) {
  std::printf(
      "\nThe map's visibility classes against the true line of sight (rss.csv los), measured samples\n"
      "%-16s %-12s %13s %24s %13s %28s\n",
      "mission", "pair kind", "truly visible", "as strictly_visible", "truly blocked", "as strictly_not_visible");
  for (const auto* m : all_missions) {
    if (m->visibility.empty()) std::printf("%-16s no line-of-sight truth\n", m->name.substr(0, 16).c_str());
    for (const auto& kind : propeml::pairKinds()) {
      const auto it = m->visibility.find(kind);
      if (it == m->visibility.end()) continue;
      const auto& a = it->second;
      std::printf("%-16s %-12s %13zu %14zu (%s) %13zu %18zu (%s)\n", m->name.substr(0, 16).c_str(), kind.c_str(),
                  a.n_true_visible, a.n_visible_strictly_visible, percent(a.visibleAsStrictlyVisible()).c_str(),
                  a.n_true_blocked, a.n_blocked_strictly_not_visible,
                  percent(a.blockedAsStrictlyNotVisible()).c_str());
    }
  }
}

/// The fitted parameters of every model that has any.
void printParameters(const propeml::ModelSet& models, const std::string& train_name) {
  std::printf("\nFitted parameters (trained on %s)\n", train_name.c_str());
  for (const auto& m : models.models()) {
    const auto p = m->parameters();
    if (p.empty()) continue;
    std::printf("%-24s", m->name().c_str());
    for (const auto& [k, v] : p) std::printf(" %s=%.3f", k.c_str(), v);
    std::printf("\n");
  }
}

/// One model's scores in one (mission, mode), as JSON.
propeml::cli::Json scoreJson(const propeml::Score& s, bool online) {
  propeml::cli::Json jm;
  jm["mae_db"] = s.mae_db;
  jm["n"] = s.n;
  jm["mae_measured_db"] = s.mae_measured_db;
  jm["n_measured"] = s.n_measured;
  const auto& c = s.calibration;
  jm["coverage_50"] = c.coverage_50;
  jm["coverage_80"] = c.coverage_80;
  jm["coverage_90"] = c.coverage_90;
  jm["interval_width_90_db"] = c.interval_width_90_db;
  jm["brier"] = c.brier;
  jm["log_loss"] = c.log_loss;
  jm["ece"] = c.ece;
  jm["brier_constant_std"] = c.brier_constant_std;
  jm["coverage_90_constant_std"] = c.coverage_90_constant_std;
  jm["log_loss_constant_std"] = c.log_loss_constant_std;
  jm["ece_constant_std"] = c.ece_constant_std;
  jm["brier_constant_std_raw"] = c.brier_constant_std_raw;
  jm["ece_constant_std_raw"] = c.ece_constant_std_raw;
  jm["coverage_90_first_600s"] = c.coverage_90_first_600s;
  jm["interval_width_90_first_600s_db"] = c.interval_width_90_first_600s_db;
  jm["brier_first_600s"] = c.brier_first_600s;
  jm["brier_constant_std_first_600s"] = c.brier_constant_std_first_600s;
  jm["n_first_600s"] = c.n_first_600s;
  jm["up_share_p_link_ge_0_9"] = c.up_share_p_link_ge_0_9;
  jm["n_p_link_ge_0_9"] = c.n_p_link_ge_0_9;
  jm["up_share_p_link_le_0_1"] = c.up_share_p_link_le_0_1;
  jm["n_p_link_le_0_1"] = c.n_p_link_le_0_1;
  if (online) {
    auto& jb = jm["mae_by_revisit_db"] = propeml::cli::Json::object();
    for (int b = 0; b < propeml::kRevisitBands; ++b) {
      jb[propeml::revisitBandNames()[std::size_t(b)]] = {{"mae_db", s.mae_by_revisit_db[std::size_t(b)]},
                                                        {"n", s.n_by_revisit[std::size_t(b)]}};
    }
  }
  return jm;
}

/// The correlations, visibility agreement and fitted parameters, as JSON
/// members of `js`.
void addMissionJson(propeml::cli::Json& js, const std::vector<const MissionData*>& all_missions,
                    const Correlations& corr, const propeml::ModelSet& models) {
  auto& jc = js["correlation"] = propeml::cli::Json::object();
  for (const auto* m : all_missions) {
    auto& jmc = jc[m->name] = propeml::cli::Json::object();
    for (const auto& f : propeml::correlationFeatures()) jmc[f] = corr.at(m->name).at(f);
  }
  auto& jv = js["visibility_agreement"] = propeml::cli::Json::object();
  for (const auto* m : all_missions) {
    auto& jmv = jv[m->name] = propeml::cli::Json::object();
    for (const auto& kind : propeml::pairKinds()) {
      const auto it = m->visibility.find(kind);
      if (it == m->visibility.end()) continue;
      const auto& a = it->second;
      jmv[kind] = {{"n_true_visible", a.n_true_visible},
                   {"n_visible_strictly_visible", a.n_visible_strictly_visible},
                   {"visible_as_strictly_visible", a.visibleAsStrictlyVisible()},
                   {"n_true_blocked", a.n_true_blocked},
                   {"n_blocked_strictly_not_visible", a.n_blocked_strictly_not_visible},
                   {"blocked_as_strictly_not_visible", a.blockedAsStrictlyNotVisible()}};
    }
  }
  auto& jp = js["parameters"] = propeml::cli::Json::object();
  for (const auto& m : models.models()) {
    const auto p = m->parameters();
    if (p.empty()) continue;
    auto& jmp = jp[m->name()] = propeml::cli::Json::object();
    for (const auto& [k, v] : p) jmp[k] = v;
  }
}

/// --json: every result, the correlations, the visibility agreement and the
/// fitted parameters, written atomically to `path`.
void writeJson(const std::string& path, const Missions& ms, const std::vector<Result>& results,
               const Correlations& corr, const propeml::ModelSet& models, double thr) {
  propeml::cli::Json js;
  js["train"] = ms.train.name;
  js["link_threshold_dbm"] = thr;
  js["results"] = propeml::cli::Json::array();
  for (const auto& r : results) {
    propeml::cli::Json jr;
    jr["mission"] = r.mission;
    jr["mode"] = r.mode;
    jr["models"] = propeml::cli::Json::object();
    for (const auto& name : propeml::modelNames()) {
      jr["models"][name] = scoreJson(r.scores.at(name), r.mode == "online");
    }
    js["results"].push_back(std::move(jr));
  }
  addMissionJson(js, ms.all(), corr, models);
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!(out << propeml::cli::jsonText(js)) || !out.flush()) fail(path + ": cannot write");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) fail(path + ": cannot write");
}

}  // namespace

int main(int argc, char** argv) {
  Options opt = parse(argc, argv);
  const auto t_start = Clock::now();

  auto t0 = Clock::now();
  Missions ms = replayMissions(opt);
  const double t_replay = secondsSince(t0);
  const HoldoutSplit split = holdoutSplit(opt, ms);

  t0 = Clock::now();
  const propeml::ModelSet models = fitModels(opt, split.train_part, ms.train.name);
  std::vector<Result> results;
  const double thr = opt.params.link_threshold_dbm;
  results.push_back({ms.train.name, "holdout", propeml::scoreModels(models, split.test_part, thr)});
  if (!std::isfinite(opt.split_s)) scoreHoldoutTime(opt, ms.train, results);
  const double t_train = secondsSince(t0);
  for (const auto& e : ms.evals) results.push_back({e.name, "offline", propeml::scoreModels(models, e.samples, thr)});
  t0 = Clock::now();
  if (opt.online) scoreOnline(opt, models, ms.evals, results);
  const double t_online = secondsSince(t0);

  if (!opt.save_models.empty()) {
    const propeml::Expected<void> saved = propeml::saveModelSet(models, opt.save_models);  // all or nothing
    if (!saved) fail(saved.error());
    std::fprintf(stderr, "[eval] models written to %s\n", opt.save_models.c_str());
  }

  printMaeTable(results);
  for (const auto& r : results) printCalibration(r, models, thr);
  if (!opt.plots.empty()) writePlots(opt.plots, results, thr);
  const Correlations corr = printCorrelations(ms.all());
  printVisibility(ms.all());
  printParameters(models, ms.train.name);
  std::fprintf(stderr, "[eval] %.1f s: replay %.1f s, training %.1f s, online %.1f s\n", secondsSince(t_start),
               t_replay, t_train, t_online);
  if (!opt.json.empty()) writeJson(opt.json, ms, results, corr, models, thr);
  return 0;
}
