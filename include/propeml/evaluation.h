#pragma once
/// @file evaluation.h
/// The evaluation of the paper (Tables I-III): holdout, offline transfer to
/// other missions, prequential online adaptation, and feature correlations.

#include <array>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "propeml/models.h"
#include "propeml/replay.h"

namespace propeml {

struct EvalParams {
  double holdout_train_fraction = 0.7;  ///< of the train mission's samples, (0, 1)
  std::uint64_t seed = 1;               ///< holdout split and MLP weights
  double online_period_s = 60.0;        ///< online update every ... of mission time, > 0
  int online_epochs = 100;              ///< most MLP epochs of an online update (PathLossModel::update), >= 1
  /// The link event scored by the calibration figures: RSS >= this [dBm], [-200, 50].
  double link_threshold_dbm = -85.0;
  /// Threads of onlineScore (its models run side by side, one per thread at
  /// a time), [1, 64]. The scores do not depend on it (tested).
  int threads = 1;
  MlpParams mlp;
  UncertaintyParams uncertainty;
  void validate() const;  ///< throws ParamError (`eval.<field>`)
};

/// Bins of the reliability diagram (predicted link probability in [i/10, (i+1)/10)).
constexpr int kReliabilityBins = 10;

/// Revisit bands of onlineScore: the distance of a sample's receiving
/// position from the nearest position measured earlier with the same static
/// radio (revisitBands): 0-2 m, 2-10 m, > 10 m, never.
constexpr int kRevisitBands = 4;
const std::array<const char*, kRevisitBands>& revisitBandNames();  ///< "0-2m", "2-10m", "gt10m", "never"

/// How well a model's predictive distribution is calibrated over a set of
/// samples. Interval coverage and width: measured samples only. The link
/// event "RSS >= link_threshold_dbm" (an augmented noise-floor sample is a
/// lost link), predicted as PathLossModel::linkProbability with the
/// sample's transmit power (rss_dbm + path_loss_db): Brier score, log loss
/// (natural log, p clamped to [1e-6, 1 - 1e-6]) and expected calibration
/// error over kReliabilityBins bins, over all samples. `*_constant_std`:
/// the same mean with the constant std of the model's offline training
/// residuals (ResidualScale::constantStdDb), the reference. NaN when empty.
struct CalibrationScore {
  double coverage_50 = 0, coverage_80 = 0, coverage_90 = 0;
  double interval_width_90_db = 0;  ///< mean width of the central 90 % interval
  double brier = 0, log_loss = 0, ece = 0;
  double brier_constant_std = 0, log_loss_constant_std = 0, ece_constant_std = 0;
  double coverage_90_constant_std = 0;
  /// Reliability diagram: per bin, samples, mean predicted probability,
  /// observed frequency of the link (NaN for an empty bin).
  std::array<std::size_t, kReliabilityBins> bin_n{}, bin_n_constant_std{};
  std::array<double, kReliabilityBins> bin_predicted{}, bin_observed{};
  std::array<double, kReliabilityBins> bin_predicted_constant_std{}, bin_observed_constant_std{};
};

/// Sums a model's predictions into a CalibrationScore.
struct CalibrationAccumulator {
  /// `p` the model's distribution for the sample, `constant_std_db` the reference std.
  void add(const Prediction& p, double constant_std_db, const Sample& s, double link_threshold_dbm);
  CalibrationScore score() const;

  std::size_t n = 0, n_measured = 0;
  double covered[3] = {0, 0, 0}, covered_90_constant = 0, width_90 = 0;
  double brier = 0, brier_constant = 0, log_loss = 0, log_loss_constant = 0;
  std::array<std::size_t, kReliabilityBins> bin_n{}, bin_n_c{};
  std::array<double, kReliabilityBins> bin_p{}, bin_y{}, bin_p_c{}, bin_y_c{};
};

/// Mean absolute error of predicted vs measured path loss [dB].
struct Score {
  double mae_db = 0.0;           ///< over every sample (augmented included)
  std::size_t n = 0;
  double mae_measured_db = 0.0;  ///< over the measured samples only
  std::size_t n_measured = 0;
  /// The predictive distribution (scoreModels, onlineScore; NaN elsewhere).
  CalibrationScore calibration;
  /// onlineScore: MAE over every sample by revisit band (revisitBands); NaN when empty or not computed.
  std::array<double, kRevisitBands> mae_by_revisit_db{};
  std::array<std::size_t, kRevisitBands> n_by_revisit{};
};

/// Sums absolute errors into a Score (NaN MAE when empty).
struct ScoreAccumulator {
  double sum = 0, sum_measured = 0;
  std::size_t n = 0, n_measured = 0;
  void add(double abs_error_db, bool augmented);
  /// add() plus the calibration of the model's distribution and the revisit band (-1: none).
  void add(const Prediction& p, double constant_std_db, const Sample& s, double link_threshold_dbm,
           int revisit_band = -1);
  Score score() const;
  CalibrationAccumulator calibration;
  std::array<double, kRevisitBands> sum_by_revisit{};
  std::array<std::size_t, kRevisitBands> n_by_revisit{};
};

/// All eleven models, in modelNames() order.
class ModelSet {
 public:
  ModelSet() = default;
  ModelSet(const ModelSet& other);
  ModelSet& operator=(const ModelSet& other);
  ModelSet(ModelSet&&) = default;
  ModelSet& operator=(ModelSet&&) = default;

  /// Unfitted models.
  static Expected<ModelSet> create(const MlpParams& mlp, const UncertaintyParams& uncertainty = UncertaintyParams());
  /// Fits every model on the samples; the first failure is returned.
  Expected<void> fit(const std::vector<Sample>& samples);
  /// Writes every model as DIR/<name>.model (atomically, one by one); the
  /// first failure is returned.
  Expected<void> save(const std::string& directory) const;
  /// Reads DIR/<name>.model for every model (loadModel).
  static Expected<ModelSet> load(const std::string& directory, const MlpParams& mlp = MlpParams(),
                                 const UncertaintyParams& uncertainty = UncertaintyParams());

  std::vector<std::unique_ptr<PathLossModel>>& models() { return models_; }
  const std::vector<std::unique_ptr<PathLossModel>>& models() const { return models_; }
  const PathLossModel* find(const std::string& name) const;

 private:
  std::vector<std::unique_ptr<PathLossModel>> models_;
};

std::vector<Example> toExamples(const std::vector<Sample>& samples);

/// Scores every model on the samples: MAE and the calibration of the
/// distribution for the link event RSS >= link_threshold_dbm.
std::map<std::string, Score> scoreModels(const ModelSet& models, const std::vector<Sample>& samples,
                                         double link_threshold_dbm = -85.0);

/// For each sample (in time order), its revisit band: the distance from
/// the position of one end of the link to the nearest position of that end
/// in an earlier measured sample in which the other end was the same radio
/// at the same place (within 0.5 m: a static radio, or a robot that stood
/// still), the smaller over the two ends: 0 (0-2 m), 1 (2-10 m), 2 (> 10 m),
/// 3 (never: no such sample). "Earlier" means in an earlier update period
/// of onlineScore (periods of period_s from the first sample's time): the
/// samples the models had learned from when this one was predicted.
std::vector<int> revisitBands(const std::vector<Sample>& samples, double period_s);

/// When the online updates happen and what they train on, shared by
/// onlineScore (offline) and OnlineLearner (the node) so that both learn at
/// the same instants of sample time from the same samples. The boundaries
/// are the first sample's time + k period_s (k = 1, 2, ...). An update is
/// due at a boundary when the first sample at or after it arrives (before
/// that sample is scored; the node's clock passing it does too:
/// OnlineLearner::tick); it trains on every sample that arrived before, the
/// MLPs on those of the window_s before the boundary (`recent` of
/// PathLossModel::update; with window_s = period_s the samples since the
/// previous update). Boundaries passed at once (a gap in the samples) make
/// one update, at the first of them (the later ones would have no recent
/// sample); the next boundary is the first after the sample.
class OnlineSchedule {
 public:
  /// period_s, window_s > 0 (validated by the callers' parameters).
  OnlineSchedule(double period_s, double window_s) : period_s_(period_s), window_s_(window_s) {}
  /// A sample (or the clock) at t_s: true if an update is due before it, at
  /// boundary(). The first call only starts the schedule at t_s.
  bool due(double t_s);
  /// Whether due() has been called since the start or the last restart().
  bool started() const { return started_; }
  /// The boundary of the update due() made due last (NaN before any).
  double boundary() const { return boundary_; }
  /// The next boundary (NaN before the first sample).
  double next() const { return started_ ? next_ : std::numeric_limits<double>::quiet_NaN(); }
  /// Whether a sample at t_s is one the MLPs train on at the update at boundary():
  /// boundary() - window_s <= t_s < boundary().
  bool recent(double t_s) const { return inWindow(t_s, boundary_, window_s_); }
  /// boundary_s - window_s <= t_s < boundary_s.
  static bool inWindow(double t_s, double boundary_s, double window_s) {
    return t_s >= boundary_s - window_s && t_s < boundary_s;
  }
  /// Forgets the phase: the next due() starts the schedule again (ROS time went back).
  void restart() { started_ = false; }

 private:
  double period_s_, window_s_;
  bool started_ = false;
  double next_ = 0.0;
  double boundary_ = std::numeric_limits<double>::quiet_NaN();
};

/// Prequential online evaluation of one mission (samples in time order,
/// as MissionReplay makes them), starting from `models`, on the updates of
/// OnlineSchedule(online_period_s, online_period_s): at each the MLPs are
/// updated on the samples of the last period (up to online_epochs epochs,
/// guarded: PathLossModel::update) and the conventional models are refit on
/// every sample of this mission so far; each sample is predicted by the
/// models as they were before any update that used it. After each sample is scored,
/// every model's std is calibrated online with it
/// (PathLossModel::calibrateOnline, a prequential residual).
/// The scores hold the calibration (params.link_threshold_dbm) and the MAE
/// by revisit band. `models` ends adapted. The models share nothing: each
/// runs the mission on its own, params.threads models at a time; the
/// scores and the adapted models are those of the models taking turns at
/// every sample (tested).
std::map<std::string, Score> onlineScore(ModelSet& models, const std::vector<Sample>& samples,
                                         const EvalParams& params);

/// PathLossModel::update(recent, all, epochs) of every model of the set, on
/// up to `threads` threads (the calling thread one of them; the models are
/// independent, so the result is that of updating them one after another).
/// `results` (optional): each model's result, in models() order.
void updateModels(ModelSet& models, const std::vector<Example>& recent, const std::vector<Example>& all, int epochs,
                  int threads, std::vector<Expected<bool>>* results = nullptr);

/// Pearson correlation of log10_distance, strictly_visible, n_not_free,
/// reflection_loss_db and diffraction_loss_db with the measured RSS (measured
/// samples only); NaN for a constant feature.
std::map<std::string, double> featureCorrelations(const std::vector<Sample>& samples);

/// The names of featureCorrelations(), in table order.
const std::vector<std::string>& correlationFeatures();

/// How the map's visibility classes agree with the true line of sight
/// (Sample::true_los) over one set of samples.
struct VisibilityAgreement {
  std::size_t n_true_visible = 0;                  ///< samples truly in line of sight
  std::size_t n_visible_strictly_visible = 0;      ///< ... of them features.strictly_visible
  std::size_t n_true_blocked = 0;                  ///< samples truly blocked
  std::size_t n_blocked_strictly_not_visible = 0;  ///< ... of them features.strictly_not_visible
  /// Shares of the above (NaN when there is no such sample).
  double visibleAsStrictlyVisible() const;
  double blockedAsStrictlyNotVisible() const;
};

/// The unordered kinds of a pair of radios, base before relay before robot:
/// "base-robot", "relay-relay", ...
std::string pairKind(RadioKind a, RadioKind b);

/// Every pair kind, in table order: base-robot, base-relay, relay-robot,
/// relay-relay, robot-robot, base-base.
const std::vector<std::string>& pairKinds();

/// visibilityAgreement per pair kind (the radios' kinds from the mission),
/// over the measured samples with a known true_los; augmented samples, those
/// of unknown truth and those of a radio not in the mission are left out. A
/// pair kind with no such sample is absent: an empty map when the mission
/// has no line-of-sight truth.
std::map<std::string, VisibilityAgreement> visibilityAgreement(const std::vector<Sample>& samples,
                                                               const Mission& mission);

}  // namespace propeml
