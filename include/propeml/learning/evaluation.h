#pragma once
/// @file propeml/learning/evaluation.h
/// The evaluation of the paper (Tables I-III): holdout, offline transfer to
/// other missions, prequential online adaptation (driving the learning
/// layer's OnlineLearner), and feature correlations.

#include <array>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "propeml/models/model_set.h"
#include "propeml/models/models.h"
#include "propeml/learning/online_learner.h"
#include "propeml/learning/online_schedule.h"
#include "propeml/learning/replay.h"
#include "propeml/learning/scoring.h"

namespace propeml {

struct EvalParams {
  double holdout_train_fraction = 0.7;  ///< of the train mission's samples, (0, 1)
  std::uint64_t seed = 1;               ///< holdout split and MLP weights
  /// Most MLP epochs of an online update (LearningParams::epochs, PathLossModel::update), [1, 1000].
  int online_epochs = 100;
  /// The link event scored by the calibration figures: RSS >= this [dBm], [-200, 50].
  double link_threshold_dbm = -85.0;
  /// Threads of the online learner (LearningParams::threads: its models
  /// train and predict side by side), [1, 64]. The scores do not depend on it (tested).
  int threads = 1;
  /// The offline std from out-of-fold residuals (ModelSet::fit); its
  /// block_s is also the block of the holdout_time split.
  CrossFitParams cross_fit;
  /// holdout_time: training samples this close in time to a test block are
  /// left out (a report 2 s before a block's start is a neighbour), [0, 600] s.
  double holdout_time_purge_s = 10.0;
  MlpParams mlp;
  UncertaintyParams uncertainty;
  void validate() const;  ///< throws ParamError (`eval.<field>`)
};

/// The holdout_time split of a mission's samples (in time order): blocks
/// of cross_fit.block_s from the first sample; a seeded random
/// 1 - holdout_train_fraction of the blocks (at least one, and at least one
/// left to train on) are the test part; the training part is every sample
/// of the other blocks farther than holdout_time_purge_s in time from every
/// test block. Fewer than two blocks: empty parts.
void timeBlockHoldout(const std::vector<Sample>& samples, const EvalParams& params, std::vector<Sample>& train,
                      std::vector<Sample>& test);

/// Scores every model on the samples: MAE and the calibration of the
/// distribution for the link event RSS >= link_threshold_dbm.
std::map<std::string, Score> scoreModels(const ModelSet& models, const std::vector<Sample>& samples,
                                         double link_threshold_dbm = -85.0);

/// The learner of an online evaluation (`propeml_eval --online`):
/// `learning` (its update_period_s: --period) with its MLPs on the samples
/// since the previous update (window_s = update_period_s), eval's
/// online_epochs, threads, mlp and uncertainty (the link event scored and
/// recalibrated at eval.link_threshold_dbm), and every sample of a mission
/// kept for the conventional refits (max_samples at its most).
LearningParams onlineLearningParams(const EvalParams& eval, LearningParams learning = LearningParams());

/// Prequential online evaluation of one mission (samples in time order, as
/// MissionReplay makes them) by the one engine of online learning: an
/// OnlineLearner(learning) starting from `models` is fed the samples in
/// order (addSample; updateDue whenever addSample says an update is due) and
/// its totalScores() are returned (MAE, calibration, revisit bands: see
/// OnlineLearner). So the node, which drives its OnlineLearner the same way,
/// scores as this does by construction. `models` ends adapted (the
/// learner's models). Throws ParamError on invalid `learning`.
std::map<std::string, Score> onlineScore(ModelSet& models, const std::vector<Sample>& samples,
                                         const LearningParams& learning);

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
