#pragma once
/// @file propeml/models/models.h
/// The eleven path-loss models of PropEM-L: six conventional models fitted by
/// least squares (Ceres) and five MLPs (mlp.h). Every model predicts the path
/// loss [dB] of a link from its LinkFeatureSet, and its predictive
/// distribution (predictDistribution: mean and standard deviation, from the
/// model's ResidualScale, prediction.h).

#include <algorithm>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"
#include "propeml/models/mlp_params.h"
#include "propeml/models/prediction.h"

namespace propeml {

/// A labelled example: the features of a link and its measured path loss.
struct Example {
  LinkFeatureSet features;
  double path_loss_db = 0.0;
  /// A noise-floor sample (the link was silent): its path loss is a lower
  /// bound. Trained on like any other, never used to calibrate the std.
  bool augmented = false;
  /// The transmit power of the link [dBm] (NaN: unknown), for the online
  /// recalibration of the link probability (PathLossModel::calibrateOnline).
  double tx_power_dbm = std::numeric_limits<double>::quiet_NaN();
};

class PathLossModel {
 public:
  virtual ~PathLossModel() = default;
  virtual std::string name() const = 0;
  /// Fits from scratch on the examples (offline training), then learns the
  /// residual scale from the fitted model's residuals on the measured
  /// examples (ResidualScale::fitOffline; the online corrections restart).
  /// A failed fit leaves the model as it was.
  Expected<void> fit(const std::vector<Example>& examples);
  /// The same, with the residual scale learned from out-of-fold residuals
  /// (cross-fitting): `fold[i]` in [0, folds) is example i's fold; for each
  /// fold a copy of the model fits its mean on the other folds and predicts
  /// that fold, and those residuals (predicted by a mean that never saw
  /// them) make the offline scale. The mean is fitted on every example, as
  /// fit() does. folds < 2, a `fold` of another size, or no fold with >= 10
  /// training examples: fit().
  Expected<void> fit(const std::vector<Example>& examples, const std::vector<int>& fold, int folds);
  /// The online update: `recent` are the examples since the last update,
  /// `all` every example of the current mission so far (`recent` its newest
  /// part), both in time order. Conventional models refit on `all` (a few
  /// parameters on many examples; not guarded). An MLP's update is guarded
  /// so that it does not make a model that already fits worse
  /// (Mlp::updateOnline, MlpParams::online_*): the newest 25 % of `recent`
  /// are held back; a candidate copy trains from the current weights on the
  /// rest of `recent` plus as many older examples of the mission (a seeded
  /// random draw from `all` before `recent`, so that an update on one area
  /// does not forget the areas seen before) for 1 to `epochs` epochs, and
  /// the epoch count with the lowest MAE on the held-back examples is
  /// chosen. Only if that beats the current model's MAE there by more than
  /// 0.3 dB does the model train that many epochs on all of them, held-back
  /// examples included; otherwise it stays exactly as it was. An untrained
  /// MLP is fitted on `all` instead. The value: whether the model changed
  /// (false: the guard kept it). A failed update leaves the model as it was.
  Expected<bool> update(const std::vector<Example>& recent, const std::vector<Example>& all, int epochs);
  /// Predicted path loss [dB]: max(pathLossLowerBoundDb(f, uncertainty().params()),
  /// predictUnbounded(f)), so never below free space minus
  /// UncertaintyParams::max_waveguide_gain_db; finite for any finite features.
  /// Not virtual: no model can predict past the bound; the models implement predictUnbounded.
  double predict(const LinkFeatureSet& f) const {
    return std::max(lowerBoundDb(f), predictUnbounded(f));
  }
  /// The physical lower bound of predict() for this link [dB].
  double lowerBoundDb(const LinkFeatureSet& f) const { return pathLossLowerBoundDb(f, uncertainty_.params()); }

  /// The predictive distribution of the path loss: mean predict(f), std
  /// uncertainty().stdDb(f) (finite, >= UncertaintyParams::min_std_db).
  /// The link probability's online recalibration (ResidualScale::observeLink,
  /// at the link's ignorance share) comes with it.
  Prediction predictDistribution(const LinkFeatureSet& f) const { return uncertainty_.prediction(predict(f), f); }
  /// The two costly parts of predictDistribution(f), each of which changes
  /// less often than the whole: the model's own mean before the bound (it
  /// changes with meanRevision()) and the std's novelty term (it changes
  /// with uncertainty().noveltyRevision()). A cache of a link's parts stays
  /// valid while its revision does.
  struct PredictionParts {
    double unbounded_db = 0.0;  ///< the mean before pathLossLowerBoundDb
    double novelty_past = 0.0;  ///< ResidualScale::noveltyPart
  };
  PredictionParts predictionParts(const LinkFeatureSet& f) const { return {meanPart(f), uncertainty_.noveltyPart(f)}; }
  /// The first part alone: the model's own mean before the bound [dB].
  double meanPart(const LinkFeatureSet& f) const { return predictUnbounded(f); }
  /// predictDistribution(f) from its parts: the same value, to the bit,
  /// when `parts` are predictionParts(f) of a model of the same
  /// meanRevision() and noveltyRevision() (the rest, cheap, is computed).
  Prediction predictDistribution(const LinkFeatureSet& f, const PredictionParts& parts) const {
    return uncertainty_.prediction(std::max(lowerBoundDb(f), parts.unbounded_db), f, parts.novelty_past);
  }
  /// P(RSS >= threshold_dbm) of the link for a transmit power [dBm]:
  /// predictDistribution(f).linkProbability(tx_power_dbm, threshold_dbm).
  double linkProbability(const LinkFeatureSet& f, double tx_power_dbm, double threshold_dbm) const {
    return predictDistribution(f).linkProbability(tx_power_dbm, threshold_dbm);
  }
  /// The online calibration of the std: a measured example (augmented ones
  /// are skipped) is predicted by the model as it is now and its residual
  /// fed to ResidualScale::observe (adaptive conformal inference); every
  /// example with a finite tx_power_dbm (augmented ones too: a lost link)
  /// also steps the link-probability recalibration
  /// (ResidualScale::observeLink, at UncertaintyParams::link_threshold_dbm). Call it
  /// with each new example as it arrives, before the model learns from it,
  /// so the residuals are prequential (onlineScore and
  /// OnlineLearner::addSample do).
  void calibrateOnline(const Example& arrived);
  /// The residual-scale model (state saved with the model).
  const ResidualScale& uncertainty() const { return uncertainty_; }
  /// The same to change: the model gets a new revision() (whoever asks for
  /// it may change it). Not while other threads read the model.
  ResidualScale& mutableUncertainty() {
    revision_ = nextRevision();
    return uncertainty_;
  }
  /// A value that changes whenever anything predictDistribution reads may
  /// have changed (fit, update, calibrateOnline, mutableUncertainty),
  /// unique across the models of the process, never 0. A
  /// clone (or copy) keeps its original's revision: it predicts the same,
  /// until either changes. Equal revisions: the same predictions
  /// (SignalMapCache keeps a refresh's predictions by it).
  std::uint64_t revision() const { return revision_; }
  /// A value that changes whenever the mean model (what predictUnbounded
  /// reads) may have changed: fit, an update that changed the model (not
  /// one the guard kept as it was), never the std's calibration. Unique
  /// across the models of the process, never 0; a clone keeps it.
  std::uint64_t meanRevision() const { return mean_revision_; }
  /// Fitted parameters by name ("environment inference"); empty for MLPs.
  virtual std::map<std::string, double> parameters() const { return {}; }
  virtual bool fitted() const = 0;
  virtual std::unique_ptr<PathLossModel> clone() const = 0;
  /// Writes the model to a file atomically (propeml-model/2: the mean
  /// model and its ResidualScale); fails naming the path.
  virtual Expected<void> save(const std::string& path) const = 0;

 protected:
  /// The fit of the mean (fit() then calibrates the std).
  virtual Expected<void> fitMean(const std::vector<Example>& examples) = 0;
  /// The online update of the mean (what update() does; update() then
  /// gives the model a new revision, and a new meanRevision unless this
  /// returned false: the model must then be exactly as it was).
  virtual Expected<bool> updateMean(const std::vector<Example>& recent, const std::vector<Example>& all,
                                    int epochs) = 0;
  /// The model's own mean [dB], before the lower bound (finite for finite features).
  virtual double predictUnbounded(const LinkFeatureSet& f) const = 0;
  ResidualScale uncertainty_;

 private:
  /// A new revision (a process-wide counter).
  static std::uint64_t nextRevision();
  std::uint64_t revision_ = nextRevision();
  std::uint64_t mean_revision_ = nextRevision();
};

/// One online calibration step of a model's scale with an example it was
/// predicted (mean_db) before it learned from it: the link event (the
/// model's and the constant-std reference's recalibration), then the std
/// (ResidualScale::observe); PathLossModel::calibrateOnline and the
/// OnlineLearner's scoring both take it.
void calibrateScale(ResidualScale& scale, const Example& e, double mean_db);

/// The model names, in table order: simple_path_loss, visibility,
/// shadowing_heuristic, two_ray, knife_edge, reflection_diffraction, nn_vis,
/// nn_vox, nn_ref, nn_diff, nn_all.
const std::vector<std::string>& modelNames();

/// A new, unfitted model by name; an error for an unknown name or bad
/// params. MLPs use `mlp` (hidden width, depth, Adam, epochs, seed); every
/// model's std uses `uncertainty`.
Expected<std::unique_ptr<PathLossModel>> makeModel(const std::string& name, const MlpParams& mlp = MlpParams(),
                                                   const UncertaintyParams& uncertainty = UncertaintyParams());

/// Reads a model written by PathLossModel::save (the name is in the file).
/// Files of format propeml-model/2 hold the residual scale; a
/// propeml-model/1 file (before the predictive distribution) loads with an
/// unfitted scale (std = uncertainty.prior_std_db until the online
/// calibration corrects it; uncertainty().fitted() is false). Any other
/// format is refused, naming the file and the formats this build reads.
Expected<std::unique_ptr<PathLossModel>> loadModel(const std::string& path, const MlpParams& mlp = MlpParams(),
                                                   const UncertaintyParams& uncertainty = UncertaintyParams());

/// The MLP input vector of a model (empty name -> error).
std::vector<double> mlpInputs(const std::string& model, const LinkFeatureSet& f);

}  // namespace propeml
