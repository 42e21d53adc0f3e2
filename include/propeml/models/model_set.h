#pragma once
/// @file propeml/models/model_set.h
/// The eleven models as one set (the learning layer: the node's
/// OnlineLearner, the paper evaluation and the relay simulation all hold one).

#include <memory>
#include <string>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/models/models.h"
#include "propeml/features/sample.h"

namespace propeml {

/// Time-block cross-fitting of the offline std (ModelSet::fit): the
/// samples fall into blocks of block_s from the first sample's time, block
/// b into fold b mod folds, so that a held-out sample's fold holds none of
/// the samples of the same minute of the same link (which a shuffled split
/// would). folds < 2: the models' own training residuals.
struct CrossFitParams {
  int folds = 5;          ///< [0, 20]; 0 or 1: none
  double block_s = 60.0;  ///< (0, 1e6] s
};

/// The fold of each sample (CrossFitParams), in order.
std::vector<int> timeBlockFolds(const std::vector<Sample>& samples, const CrossFitParams& cross_fit);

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
  /// The same with each model's offline std from out-of-fold residuals
  /// (PathLossModel::fit with timeBlockFolds), the models on up to
  /// `threads` threads.
  Expected<void> fit(const std::vector<Sample>& samples, const CrossFitParams& cross_fit, int threads = 1);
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

/// A sample as a model's training example.
Example toExample(const Sample& s);
std::vector<Example> toExamples(const std::vector<Sample>& samples);

/// PathLossModel::update(recent, all, epochs) of every model of the set, on
/// up to `threads` threads (the calling thread one of them; the models are
/// independent, so the result is that of updating them one after another).
/// `results` (optional): each model's result, in models() order.
void updateModels(ModelSet& models, const std::vector<Example>& recent, const std::vector<Example>& all, int epochs,
                  int threads, std::vector<Expected<bool>>* results = nullptr);

}  // namespace propeml
