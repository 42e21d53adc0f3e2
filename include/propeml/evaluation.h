#pragma once
/// @file evaluation.h
/// The evaluation of the paper (Tables I-III): holdout, offline transfer to
/// other missions, prequential online adaptation, and feature correlations.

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
  MlpParams mlp;
  void validate() const;  ///< throws ParamError (`eval.<field>`)
};

/// Mean absolute error of predicted vs measured path loss [dB].
struct Score {
  double mae_db = 0.0;           ///< over every sample (augmented included)
  std::size_t n = 0;
  double mae_measured_db = 0.0;  ///< over the measured samples only
  std::size_t n_measured = 0;
};

/// Sums absolute errors into a Score (NaN MAE when empty).
struct ScoreAccumulator {
  double sum = 0, sum_measured = 0;
  std::size_t n = 0, n_measured = 0;
  void add(double abs_error_db, bool augmented);
  Score score() const;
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
  static Expected<ModelSet> create(const MlpParams& mlp);
  /// Fits every model on the samples; the first failure is returned.
  Expected<bool> fit(const std::vector<Sample>& samples);
  /// Writes every model as DIR/<name>.model (atomically, one by one).
  std::string save(const std::string& directory) const;
  /// Reads DIR/<name>.model for every model.
  static Expected<ModelSet> load(const std::string& directory, const MlpParams& mlp = MlpParams());

  std::vector<std::unique_ptr<PathLossModel>>& models() { return models_; }
  const std::vector<std::unique_ptr<PathLossModel>>& models() const { return models_; }
  const PathLossModel* find(const std::string& name) const;

 private:
  std::vector<std::unique_ptr<PathLossModel>> models_;
};

std::vector<Example> toExamples(const std::vector<Sample>& samples);

/// Scores every model on the samples.
std::map<std::string, Score> scoreModels(const ModelSet& models, const std::vector<Sample>& samples);

/// Prequential online evaluation of one mission (samples in time order,
/// as MissionReplay makes them), starting from `models`: every
/// online_period_s of mission time the MLPs are updated on the samples of
/// the last period (up to online_epochs epochs, guarded: PathLossModel::update)
/// and the conventional models are refit on every
/// sample of this mission so far; each sample is predicted by the models as
/// they were before any update that used it. `models` ends adapted.
std::map<std::string, Score> onlineScore(ModelSet& models, const std::vector<Sample>& samples,
                                         const EvalParams& params);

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
