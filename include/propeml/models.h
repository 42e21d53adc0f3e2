#pragma once
/// @file models.h
/// The eleven path-loss models of PropEM-L: six conventional models fitted by
/// least squares (Ceres) and five MLPs (mlp.h). Every model predicts the path
/// loss [dB] of a link from its LinkFeatureSet.

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "propeml/expected.h"
#include "propeml/link_features.h"
#include "propeml/mlp.h"

namespace propeml {

/// A labelled example: the features of a link and its measured path loss.
struct Example {
  LinkFeatureSet features;
  double path_loss_db = 0.0;
};

class PathLossModel {
 public:
  virtual ~PathLossModel() = default;
  virtual std::string name() const = 0;
  /// Fits from scratch on the examples (offline training).
  virtual Expected<bool> fit(const std::vector<Example>& examples) = 0;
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
  virtual Expected<bool> update(const std::vector<Example>& recent, const std::vector<Example>& all,
                                int epochs) = 0;
  /// Predicted path loss [dB]; finite for any finite features.
  virtual double predict(const LinkFeatureSet& f) const = 0;
  /// Fitted parameters by name ("environment inference"); empty for MLPs.
  virtual std::map<std::string, double> parameters() const { return {}; }
  virtual bool fitted() const = 0;
  virtual std::unique_ptr<PathLossModel> clone() const = 0;
  /// Writes the model to a file atomically; returns "" or an error.
  virtual std::string save(const std::string& path) const = 0;
};

/// The model names, in table order: simple_path_loss, visibility,
/// shadowing_heuristic, two_ray, knife_edge, reflection_diffraction, nn_vis,
/// nn_vox, nn_ref, nn_diff, nn_all.
const std::vector<std::string>& modelNames();

/// A new, unfitted model by name; an error for an unknown name. MLPs use
/// `mlp` (hidden width, depth, Adam, epochs, seed).
Expected<std::unique_ptr<PathLossModel>> makeModel(const std::string& name, const MlpParams& mlp = MlpParams());

/// Reads a model written by PathLossModel::save (the name is in the file).
Expected<std::unique_ptr<PathLossModel>> loadModel(const std::string& path, const MlpParams& mlp = MlpParams());

/// The MLP input vector of a model (empty name -> error).
std::vector<double> mlpInputs(const std::string& model, const LinkFeatureSet& f);

}  // namespace propeml
