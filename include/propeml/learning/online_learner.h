#pragma once
/// @file propeml/learning/online_learner.h
/// Online learning of the node (ROS-free): samples stream in; every update
/// the MLPs train on the samples of the last window, guarded (an update is
/// applied only if it predicts the window's newest quarter better: see
/// PathLossModel::update), and the conventional models refit on every
/// sample of this mission. It is the one engine of online learning: the
/// node, `propeml_eval --online` (onlineScore, evaluation.h) and the relay
/// simulation all drive one, so they learn and score alike by construction.
/// The updates follow an OnlineSchedule (online_schedule.h): one is due
/// every update_period_s of sample time from the first sample, when a
/// sample passes the boundary (addSample) or the clock does (tick), and
/// trains on the samples that had arrived by then (updateDue).
/// update() is an update on every sample up to now, off the schedule. With window_s
/// longer than update_period_s the held-back newest samples may include
/// some the previous update trained on, which favours the current model (a
/// more cautious check). Predictions always use a consistent snapshot
/// of the models: training works on a copy that is swapped in when done, so
/// a caller never waits on training. Every model's predictive std is
/// calibrated online with each sample once it is scored (as
/// PathLossModel::calibrateOnline: ResidualScale::observeLink and, if
/// measured, observe with the residual of the current snapshot's
/// prediction); models() returns a snapshot with the scales as of the last
/// scored sample (a new snapshot only when they changed).
///
/// Every sample is scored prequentially, by the models before they trained
/// on it (ScoreAccumulator::add with the model's predictive distribution, the
/// constant-std reference and the revisit band of RevisitTracker, scoring.h):
/// MAE, the calibration of the link event RSS >= uncertainty.link_threshold_dbm
/// and the MAE by revisit band, over the whole run (totalScores), per update
/// period (UpdateReport::period_scores) and per minute (minuteScores). The
/// revisit tracker keeps the positions of the run's measured samples (not
/// capped by max_samples) kRevisitMerge_m apart: it grows with the space
/// the radios measured in, not with time.
///
/// Threads: an update trains the models side by side on `threads` threads,
/// and a batch of waiting samples is predicted by the models side by side;
/// the scales and scores are summed in sample order, so neither the models
/// nor the scores depend on the thread count.
///
/// Thread safety: every method may be called from any thread. update() is
/// meant for one worker thread (concurrent update() calls are serialised).

#include <deque>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "propeml/models/model_set.h"
#include "propeml/learning/online_schedule.h"
#include "propeml/learning/scoring.h"

namespace propeml {

struct LearningParams {
  /// Starting models: a directory written by `propeml_eval --save-models` or
  /// the save_models service ("" : untrained models, a log-distance prior).
  std::string models_directory;
  /// The model answering predict_rss with an empty model name and drawing the signal map.
  std::string default_model = "nn_all";
  /// Online update every ... [s] of sample time (from the first sample:
  /// OnlineSchedule, as propeml_eval --online's --period), [1, 3600].
  double update_period_s = 60.0;
  /// The most MLP epochs of an update (the held-back newest samples choose
  /// how many, 0 included: PathLossModel::update), [1, 1000].
  int epochs = 100;
  /// MLPs train on the samples of the last window_s [s], [1, 3600].
  double window_s = 60.0;
  /// Samples kept for the conventional refits (the oldest go first), [100, 1e7].
  int max_samples = 200000;
  /// Threads of an update (the models train side by side) and of scoring a
  /// batch of waiting samples, [1, 64]. The models and scores do not depend on it.
  int threads = 1;
  MlpParams mlp;
  /// The predictive std of every model (prediction.h), calibrated online with every measured sample.
  UncertaintyParams uncertainty;
  void validate() const;  ///< throws ParamError (`learning.<field>`, `learning.mlp.<field>`, `learning.uncertainty.<field>`)
};

/// What one update did.
struct UpdateReport {
  bool ran = false;            ///< false: no new sample since the last update
  std::size_t recent = 0;      ///< samples of the MLPs' window (`recent` of PathLossModel::update)
  std::size_t all = 0;         ///< samples the conventional models refit on
  std::vector<std::string> errors;  ///< models whose update failed (they stay as they were)
  std::vector<std::string> kept;    ///< MLPs whose guarded update was not applied (PathLossModel::update)
  double train_s = 0.0;        ///< wall time of the training
  /// Prequential scores of each model on the samples scored since the
  /// previous update, predicted by the models of their update period.
  std::map<std::string, Score> period_scores;
};

/// Prequential scores of one minute of sample time.
struct MinuteScore {
  long minute = 0;  ///< floor((t - first sample's t) / 60)
  std::map<std::string, Score> scores;
};

class OnlineLearner {
 public:
  /// Loads the starting models (or makes untrained ones). Errors: invalid
  /// parameters (message names the key), unknown default model, unreadable
  /// model files.
  static Expected<std::unique_ptr<OnlineLearner>> create(const LearningParams& params);
  /// Starts from `models` instead (params.models_directory is not read):
  /// the evaluator's trained models, their residual scales with the settings
  /// params.uncertainty (as loading them with it does). Errors: invalid parameters, unknown
  /// default model, a set that is not the eleven models in modelNames() order.
  static Expected<std::unique_ptr<OnlineLearner>> create(const LearningParams& params, ModelSet models);

  const LearningParams& params() const { return params_; }

  /// A new sample (features computed): stored, then scored (prequential:
  /// see the file comment) and used to calibrate the std by the models of its
  /// update period: at once, or, when it came after a
  /// boundary whose update has not run yet (it is due or training), once
  /// that update is done (updateDue()), in arrival order. So the scores do
  /// not depend on how long training takes. At most max_samples wait:
  /// beyond, the oldest is scored by the current models (updateDue() never
  /// called). True if it passed an update boundary of the schedule (it is
  /// the first sample of the new period): an update on the samples before
  /// it is due (call updateDue()).
  bool addSample(const Sample& s);

  /// The clock (ROS time) at now_s, called every second or so: for when the
  /// samples stopped. The sample time now is estimated as the newest
  /// sample's time + the clock time since a tick first saw it (stamps need
  /// not be ROS time); once that passed the next update boundary by
  /// kLateSample_s with no sample after the boundary, an update on the
  /// samples so far is due (true: call updateDue()). Before the first sample
  /// it does nothing.
  bool tick(double now_s);
  /// A sample stamped before a boundary may arrive this late [s] and still
  /// be in the update at it when no later sample came (tick).
  static constexpr double kLateSample_s = 1.0;

  /// The updates made due by addSample() / tick() and not run yet, oldest
  /// first, each on the samples that had arrived when it was made due (the
  /// MLPs on those of the window_s before its boundary); ran = false if none
  /// was due or the window held no sample. The report is the last update's.
  UpdateReport updateDue();
  /// Forgets the schedule's phase (ROS time went back): the next sample starts it again.
  void restartSchedule();

  /// One online update with the samples up to now, off the schedule (the
  /// MLPs on those of the window_s before the newest one). It stands for
  /// every update made due before it (they are dropped: it trains on their
  /// samples and more). The samples waiting for them are first scored and
  /// fed to the std and link calibration by the models as they are, which
  /// never trained on them (prequential), and only then trained on. The
  /// node, the evaluator and the relay simulation use updateDue(); this is
  /// for tests and tools that want an update now.
  UpdateReport update();

  /// Re-places and re-featurises the stored samples (after a pose-graph
  /// correction moved their radios or the map under them: the node's
  /// NodeContext::refreshSamples). `refresh` is called on a copy of every
  /// stored sample, oldest first, in chunks, outside the learner's lock; a
  /// copy it changed (returned true) replaces the stored sample, unless that
  /// one was dropped meanwhile (max_samples). The updates after it train on
  /// the new positions and features; the scores of the samples already
  /// scored stay as they were (prequential: predicted from what was known
  /// then), and so do the waiting samples' (scored on what they came with).
  /// Serialised with the updates. Returns how many samples were replaced.
  std::size_t refreshSamples(const std::function<bool(Sample&)>& refresh);

  /// The current models (an immutable snapshot: keep it for a batch of
  /// predictions), with their std calibrated up to the newest sample.
  std::shared_ptr<const ModelSet> models() const;

  /// Saves the current models into DIR all or nothing (saveModelSet, model_store.h:
  /// a reader sees the old set or the new one); on an error the models stay.
  /// The directory is created if missing.
  Expected<void> save(const std::string& directory) const;
  /// Replaces every model by the set saved in DIR (loadModelSet: a manifest
  /// set, or a plain DIR/<name>.model directory), all or nothing (on an
  /// error the current models stay).
  Expected<void> load(const std::string& directory);

  /// Samples ever added (also those dropped past max_samples), measured and augmented.
  std::size_t numSamples() const;
  std::size_t numMeasured() const;
  std::size_t numAugmented() const;
  std::size_t numUpdates() const;
  /// Updates made due and not run yet (updateDue()).
  std::size_t numDue() const;
  /// Samples waiting for their update period's models to be scored (addSample).
  std::size_t numUnscored() const;
  /// Prequential scores per minute of sample time (every model), in minute
  /// order, of the samples scored so far.
  std::vector<MinuteScore> minuteScores() const;
  /// Prequential scores of every model over the samples scored so far
  /// (MAE, calibration, revisit bands).
  std::map<std::string, Score> totalScores() const;

 private:
  explicit OnlineLearner(const LearningParams& params)
      : params_(params), schedule_(params.update_period_s, params.window_s), revisit_(params.update_period_s) {}

  LearningParams params_;
  std::mutex update_mutex_;        // serialises update()
  mutable std::mutex mutex_;       // guards everything below
  mutable std::shared_ptr<const ModelSet> models_;  // scales as of the last publish
  std::vector<ResidualScale> scales_;  // live scales, models_' order
  mutable bool scales_changed_ = false;  // scales_ differ from models_'
  std::size_t generation_ = 0;         // +1 whenever update() or load() swaps new means in
  void takeScales();                   // scales_ = models_' (mutex_ held)
  void publishScales() const;          // models_ gets scales_ if changed (mutex_ held)
  /// Trains a copy of `current` on the sets and swaps it in (update_mutex_ held, mutex_ not).
  void train(const std::vector<Example>& recent, const std::vector<Example>& all,
             const std::shared_ptr<const ModelSet>& current, UpdateReport& rep);
  std::deque<Sample> samples_;     // this mission, oldest first (a deque: max_samples drops at the front in O(1))
  std::size_t added_ = 0;          // samples ever added (samples_ holds the newest of them)
  OnlineSchedule schedule_;
  struct DueUpdate {
    double boundary_s;  // the update's boundary
    std::size_t end;    // samples added before it was made due (an added_ count)
  };
  std::vector<DueUpdate> due_;           // made due, not run yet, oldest first
  std::size_t dues_made_ = 0, dues_done_ = 0;  // updates ever made due / run or skipped
  struct Unscored {
    Sample sample;
    std::size_t dues_before;  // dues_made_ when it arrived: scored once dues_done_ reaches it
    int revisit_band;         // RevisitTracker's, at its arrival
  };
  std::deque<Unscored> unscored_;  // waiting for their period's models, arrival order
  bool scoring_ = false;           // a thread is in scorePending (the others leave theirs to it)
  /// Scores the waiting samples whose period's models are in, oldest first
  /// (mutex_ not held; predictions outside it).
  void scorePending();
  double newest_t_ = -std::numeric_limits<double>::infinity();  // the newest sample's time
  // tick(): the newest sample's time when a tick first saw added_ at tick_added_, and that tick's clock
  std::size_t tick_added_ = 0;
  double tick_newest_t_ = 0.0, tick_seen_s_ = 0.0;
  std::size_t n_measured_ = 0, n_augmented_ = 0, n_updates_ = 0;
  std::size_t new_since_update_ = 0;
  RevisitTracker revisit_;          // the revisit bands of the samples, in arrival order
  std::vector<std::string> names_;  // the models' names, models_' order (the accumulators' too)
  std::vector<ScoreAccumulator> period_, total_;
  std::map<long, std::vector<ScoreAccumulator>> minutes_;
  std::map<std::string, Score> scoresOf(const std::vector<ScoreAccumulator>& accs) const;
  double first_t_ = 0.0;
  bool have_first_ = false;
};

}  // namespace propeml
