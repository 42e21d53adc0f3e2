#pragma once
/// @file propeml/models/mlp_params.h
/// The MLP's parameters and reports (mlp.h is the network itself). Apart
/// from mlp.h so that the headers that only pass these around (models.h,
/// and through it most of the package) do not compile the network's Eigen
/// code in every translation unit: mlp.h costs ~3.5 s of parsing per
/// file that includes it (g++ 12, -O3).

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>

namespace propeml {

struct MlpParams {
  int hidden = 16;              ///< units per hidden layer, [1, 1024]
  int layers = 1;               ///< hidden layers, [1, 8]
  double learning_rate = 1e-2;  ///< Adam step size, (0, 1]
  double beta1 = 0.9;           ///< Adam, [0, 1)
  double beta2 = 0.999;         ///< Adam, [0, 1)
  double epsilon = 1e-8;        ///< Adam, > 0
  int batch_size = 2048;        ///< [1, 1e6]
  int max_epochs = 100;         ///< [1, 1e5]
  double validation_fraction = 0.2;  ///< held out for early stopping, [0, 0.9]
  int patience = 10;            ///< epochs without validation gain before stopping, [1, 1e5]
  std::uint64_t seed = 1;       ///< weights, shuffling, validation split
  // The guarded online update (Mlp::updateOnline, the MLP models' update()):
  /// Newest share of the recent examples held back to judge an update,
  /// [0, 0.9]; 0: no check, every update trains all its epochs (the rule
  /// before the guard).
  double online_holdout_fraction = 0.25;
  /// An update is applied only if it lowers the MAE on the held-back
  /// examples by more than this [dB], [0, 100].
  double online_min_gain_db = 0.3;
  /// Older examples of this mission (drawn at random, seeded, from before
  /// the recent ones) trained on with them, per recent example, [0, 100]; 0:
  /// recent examples only. Keeps an update on one area from forgetting the
  /// areas the mission saw before; the price: after a change of environment
  /// within a mission, the older examples of the other one slow the
  /// adaptation down until they are a minority.
  double online_rehearsal = 1.0;

  /// Throws ParamError (`mlp.<field>`) for a value outside its range (param_table.h).
  /// Throws ParamError (`<prefix><field>`; in LearningParams: learning.mlp.).
  void validate(const std::string& prefix = "mlp.") const;
};

struct MlpTrainReport {
  int epochs = 0;
  double train_mse = 0.0;       ///< in target units^2 (dB^2)
  double validation_mse = 0.0;  ///< NaN without a validation part
  bool early_stopped = false;
};

/// What a guarded online update (Mlp::updateOnline) did.
struct MlpOnlineReport {
  bool accepted = false;       ///< the weights changed
  int epochs = 0;              ///< epochs of the applied update (0: none)
  std::size_t n_train = 0;     ///< examples the candidate trained on
  std::size_t n_holdout = 0;   ///< newest examples held back to judge it (0: no check)
  double holdout_mae_before = std::numeric_limits<double>::quiet_NaN();  ///< current model [dB]
  double holdout_mae_after = std::numeric_limits<double>::quiet_NaN();   ///< best candidate [dB]
};

}  // namespace propeml
