#pragma once
/// @file propeml/learning/scoring.h
/// The prequential scores of the learning layer (OnlineLearner) and of the
/// paper evaluation (scoreModels): the MAE of the path loss, the
/// calibration of the predictive distribution and the MAE by revisit band.

#include <array>
#include <cmath>
#include <cstddef>
#include <deque>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "propeml/models/prediction.h"
#include "propeml/learning/replay.h"

namespace propeml {

/// Bins of the reliability diagram (predicted link probability in [i/10, (i+1)/10)).
constexpr int kReliabilityBins = 10;

/// Revisit bands of the online scores: the distance of a sample's receiving
/// position from the nearest position measured earlier with the same static
/// radio (RevisitTracker): 0-2 m, 2-10 m, > 10 m, never.
constexpr int kRevisitBands = 4;
/// Positions nearer than this to a kept one are not kept again [m] (RevisitTracker).
constexpr double kRevisitMerge_m = 0.25;
/// Whether a squared distance d2 is within kRevisitMerge_m: sqrt(d2) <= it (NaN: no).
inline bool revisitMergeable(double d2) { return std::sqrt(d2) <= kRevisitMerge_m; }
const std::array<const char*, kRevisitBands>& revisitBandNames();  ///< "0-2m", "2-10m", "gt10m", "never"

/// How well a model's predictive distribution is calibrated over a set of
/// samples. Interval coverage and width: measured samples only. The link
/// event "RSS >= link_threshold_dbm" (an augmented noise-floor sample is a
/// lost link), predicted as PathLossModel::linkProbability with the
/// sample's transmit power (rss_dbm + path_loss_db): Brier score, log loss
/// (natural log, p clamped to [1e-6, 1 - 1e-6]) and expected calibration
/// error over kReliabilityBins bins, over all samples. `*_constant_std`:
/// the reference, the same mean with the constant std of the model's
/// offline training residuals (ResidualScale::constantStdDb) and its own
/// online link recalibration (ResidualScale::referencePrediction; offline
/// none, so the same as raw); `*_constant_std_raw`: that reference without
/// any recalibration. `*_first_600s`: over the samples of the first 600 s
/// of the stream (from its first sample's time). `up_share_p_link_*`: the
/// share of the samples predicted with p_link >= 0.9 (<= 0.1) whose link
/// was up (NaN with none; `n_p_link_*` how many). NaN when empty.
struct CalibrationScore {
  double coverage_50 = 0, coverage_80 = 0, coverage_90 = 0;
  double interval_width_90_db = 0;  ///< mean width of the central 90 % interval
  double brier = 0, log_loss = 0, ece = 0;
  double brier_constant_std = 0, log_loss_constant_std = 0, ece_constant_std = 0;
  double brier_constant_std_raw = 0, ece_constant_std_raw = 0;
  double coverage_90_constant_std = 0;
  double coverage_90_first_600s = 0, interval_width_90_first_600s_db = 0, brier_first_600s = 0;
  double brier_constant_std_first_600s = 0;
  std::size_t n_first_600s = 0;
  double up_share_p_link_ge_0_9 = 0, up_share_p_link_le_0_1 = 0;
  std::size_t n_p_link_ge_0_9 = 0, n_p_link_le_0_1 = 0;
  /// Reliability diagram: per bin, samples, mean predicted probability,
  /// observed frequency of the link (NaN for an empty bin).
  std::array<std::size_t, kReliabilityBins> bin_n{}, bin_n_constant_std{};
  std::array<double, kReliabilityBins> bin_predicted{}, bin_observed{};
  std::array<double, kReliabilityBins> bin_predicted_constant_std{}, bin_observed_constant_std{};
};

/// Sums a model's predictions into a CalibrationScore.
struct CalibrationAccumulator {
  /// `p` the model's distribution for the sample, `constant_std_db` the
  /// reference std (no recalibration); the sample counts in no first-600-s figure.
  void add(const Prediction& p, double constant_std_db, const Sample& s, double link_threshold_dbm);
  /// `reference` the reference distribution (ResidualScale::referencePrediction),
  /// `first_600s` whether the sample is one of the first 600 s of the stream.
  void add(const Prediction& p, const Prediction& reference, const Sample& s, double link_threshold_dbm,
           bool first_600s);
  CalibrationScore score() const;

  std::size_t n = 0, n_measured = 0;
  double covered[3] = {0, 0, 0}, covered_90_constant = 0, width_90 = 0;
  double brier = 0, brier_constant = 0, brier_raw = 0, log_loss = 0, log_loss_constant = 0;
  std::array<std::size_t, kReliabilityBins> bin_n{}, bin_n_c{}, bin_n_r{};
  std::array<double, kReliabilityBins> bin_p{}, bin_y{}, bin_p_c{}, bin_y_c{}, bin_p_r{}, bin_y_r{};
  std::size_t n_first = 0, n_measured_first = 0;
  double covered_90_first = 0, width_90_first = 0, brier_first = 0, brier_constant_first = 0;
  std::size_t n_hi = 0, n_lo = 0;
  double up_hi = 0, up_lo = 0;
};

/// Mean absolute error of predicted vs measured path loss [dB].
struct Score {
  double mae_db = 0.0;           ///< over every sample (augmented included)
  std::size_t n = 0;
  double mae_measured_db = 0.0;  ///< over the measured samples only
  std::size_t n_measured = 0;
  /// The predictive distribution (scoreModels, OnlineLearner; NaN elsewhere).
  CalibrationScore calibration;
  /// OnlineLearner: MAE over every sample by revisit band (RevisitTracker); NaN when empty or not computed.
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
  /// The same with the reference distribution and the first-600-s flag (CalibrationAccumulator).
  void add(const Prediction& p, const Prediction& reference, const Sample& s, double link_threshold_dbm,
           bool first_600s, int revisit_band);
  Score score() const;
  CalibrationAccumulator calibration;
  std::array<double, kRevisitBands> sum_by_revisit{};
  std::array<std::size_t, kRevisitBands> n_by_revisit{};
};

/// The revisit band of each sample of a stream (in time order), one sample
/// after the other: the distance from the position of one end of the link to
/// the nearest position of that end in an earlier measured sample in which
/// the other end was the same radio at the same place (within 0.5 m: a
/// static radio, or a robot that stood still), the smaller over the two
/// ends: 0 (0-2 m), 1 (2-10 m), 2 (> 10 m), 3 (never: no such sample).
/// "Earlier" means in an earlier update period (periods of period_s from the
/// first sample's time, OnlineSchedule's boundaries): the samples the models
/// had learned from when this one was predicted. The earlier positions are
/// hashed (a query looks only at those that could be within 2 m or 10 m).
/// Memory grows with the space measured in, not with time: an earlier
/// sample within kRevisitMerge_m of one kept (both of its ends) is not kept
/// again, so a band can be off by up to that much at its edges (0.5 m for
/// the same place, 2 m, 10 m). (Before, every distinct position of every
/// measured sample was kept: ~280 bytes a sample, ~29 MB an hour at 29
/// samples/s.)
class RevisitTracker {
 public:
  /// period_s > 0 (else every band is 3).
  explicit RevisitTracker(double period_s);
  ~RevisitTracker();
  RevisitTracker(RevisitTracker&&) noexcept;
  RevisitTracker& operator=(RevisitTracker&&) noexcept;
  /// The band of the next sample of the stream.
  int add(const Sample& s);
  /// Forgets every sample (a new stream).
  void clear();
  /// The (radio, other end's position) entries kept so far: each sample
  /// adds two at most (one per end), none within kRevisitMerge_m of one
  /// kept in the same group.
  std::size_t kept() const { return kept_; }

 private:
  struct Radios;
  struct Pending {
    double t_s;
    bool augmented;
    std::string tx_id, rx_id;
    Eigen::Vector3d tx, rx;
  };
  double period_s_;
  bool started_ = false;
  double t0_ = 0.0;
  std::deque<Pending> pending_;  // samples of the current period and later, not yet among the earlier ones
  std::unique_ptr<Radios> seen_;  // per radio id: the earlier measured samples it was in
  std::size_t kept_ = 0;
};

/// RevisitTracker's bands of every sample, in order.
std::vector<int> revisitBands(const std::vector<Sample>& samples, double period_s);

}  // namespace propeml
