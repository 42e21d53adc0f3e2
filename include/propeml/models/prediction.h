#pragma once
/// @file propeml/models/prediction.h
/// The predictive distribution of a link's path loss, and the residual-scale
/// model that gives every PathLossModel its standard deviation, and the
/// physical lower bound of the path loss every model's mean respects.
///
/// A prediction is Gaussian in dB: PL ~ N(mean_db, std_db^2), so the RSS is
/// N(tx_power_dbm - mean_db, std_db^2). The mean is at least
/// pathLossLowerBoundDb (free space minus a bounded waveguide gain). std_db^2
/// = (sigma_bin(f) * exp(g + b_bin(f)))^2 + (u(f) exp(h))^2, u(f) = min(
/// sqrt(m(f)^2 + v(f)^2), max_unknown_std_db), the ignorance of the model
/// about this link, with its own online factor exp(h), h <= 0 (evidence can
/// only shrink it):
///  - m(f) = unknown_std_db_per_m * (unknown + maybe length of the line of
///    sight): space no LiDAR has seen;
///  - v(f) = novelty_std_db * max(0, n(f) - novelty_free): a link unlike
///    those the model learned from. n(f) is the distance from the link's
///    features (log10 distance, voxel counts by class, line-of-sight class,
///    diffraction loss; each z-scored by the offline training set) to the
///    nearest of up to kNoveltyReferences references: the offline
///    examples, then a reservoir sample of everything observed online (so a
///    new environment stops being new as its samples arrive);
///  - sigma_bin: learned offline from the model's training residuals, per
///    bin of (line-of-sight class: strictly visible / strictly not visible /
///    neither) x (distance band: < 10, 10-30, 30-100, >= 100 m), as the 90 %
///    quantile of sqrt(residual^2 - (1.645 u)^2) / 1.645 (the smallest scale
///    whose whole std covers 90 % of the bin's training residuals; |residual|
///    / 1.645 without unknown space; a bin with few examples is shrunk to
///    the global value);
///  - g, b_bin: online log-scale corrections by adaptive conformal inference
///    (Gibbs & Candes 2021) on the central 90 % interval: after each measured
///    sample, g += gamma_global (miss - 0.1) and b_bin += gamma_bin (miss -
///    0.1), miss = 1 if the residual fell outside mean +- 1.645 std (the
///    whole std, u included). The long-run miss rate goes to 10 % whatever
///    the drift, globally and per bin, as long as the factor can reach it
///    (u alone may over-cover a link through much unknown space);
///  - h: the same step for the unknown-space part, weighted by its share of
///    the variance w = (u e^h)^2 / std^2: h += aci_step_unknown w (miss -
///    0.1), h in [-max_log_scale, 0]. A new environment starts at h = 0
///    (as wide as the unseen space says); once its samples show the links
///    through unseen space are covered more often than 90 %, h shrinks that
///    part, and only that part (offline fitting resets h to 0);
///  - the link probability P(RSS >= threshold) = Phi((a + e w) z + c + d
///    w), z = (tx - threshold - mean) / std, w = (u e^h)^2 / std^2 the share
///    of the variance that is ignorance (unseen space, novelty), with (a,
///    c, d, e) = (1, 0, 0, 0) (the Gaussian) corrected online from every
///    sample, measured or noise floor (a lost link), by a stochastic step
///    towards calibration: a -= step (p - y) z, c -= step (p - y), d -=
///    step_u (p - y) w, e -= step_u (p - y) w z (step = link_step, step_u =
///    link_step_unknown), y = 1 for a link at
///    UncertaintyParams::link_threshold_dbm; a + e w is kept in [0.1, 10].
///    Its fixed point has E[p - y] = 0 and E[(p - y) z] = 0, and the same
///    weighted by w: a link whose std is mostly ignorance gets its own
///    offset and slope (a wide std alone only pulls its p towards Phi(c),
///    the offset learned on the known links). The intervals stay those of
///    the Gaussian. The constant-std reference of the scores
///    (constantStdDb) gets a recalibration of its own by the same step
///    (referencePrediction): its std has no ignorance part (w = 0), so d
///    and e stay 0 for it, and it is compared on equal terms.
/// See docs/propem.md, "The predictive distribution".

#include <array>
#include <cmath>
#include <cstdint>
#include <iosfwd>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"

namespace propeml {

/// Standard normal CDF and its inverse (p in (0, 1); clamped to 1e-12 .. 1 - 1e-12).
double normalCdf(double z);
double normalQuantile(double p);

/// A Gaussian predictive distribution of the path loss [dB].
struct Prediction {
  double mean_db = 0.0;  ///< predicted path loss (PathLossModel::predict)
  double std_db = 1.0;   ///< predictive standard deviation, > 0
  /// The online recalibration of linkProbability (1, 0: the Gaussian's own).
  double link_slope = 1.0, link_offset = 0.0;

  /// The q-quantile of the path loss [dB], q in (0, 1) (clamped to 1e-12 .. 1 - 1e-12).
  double quantile(double q) const;
  /// The central interval of the path loss holding `coverage` (0, 1) of the
  /// probability: {lower, upper} [dB].
  std::array<double, 2> interval(double coverage) const;
  /// The same interval of the RSS [dBm] for a transmit power: {lower, upper}.
  std::array<double, 2> rssInterval(double tx_power_dbm, double coverage) const;
  /// P(RSS >= threshold_dbm) = Phi(link_slope z + link_offset), z =
  /// (tx_power_dbm - threshold_dbm - mean_db) / std_db, in [0, 1]; with
  /// (1, 0) exactly P(PL <= tx_power_dbm - threshold_dbm) of the Gaussian.
  double linkProbability(double tx_power_dbm, double threshold_dbm) const;
};

/// Settings of the residual-scale model and of the path-loss lower bound
/// (one set for every model).
struct UncertaintyParams {
  /// Std of an untrained model, or of one loaded from a file written before
  /// the distribution existed (propeml-model/1) [dB], (0, 100].
  double prior_std_db = 8.0;
  /// The smallest std ever predicted [dB], (0, 50].
  double min_std_db = 0.5;
  /// ACI step of the global log scale per measured sample, [0, 1]; 0: no
  /// online correction (the offline scale only).
  double aci_step_global = 0.02;
  /// ACI step of a bin's own log scale per measured sample of that bin, [0, 1].
  double aci_step_bin = 0.02;
  /// Offline: a bin with n training examples gets sigma^2 = (n sigma_bin^2
  /// + k sigma_global^2) / (n + k), this k, [0, 1e6].
  double shrinkage_examples = 50.0;
  /// The log scales stay within +- this (exp(3) = 20x), (0, 10].
  double max_log_scale = 3.0;
  /// The link event whose probability is recalibrated online: RSS >= this [dBm], [-200, 50].
  double link_threshold_dbm = -85.0;
  /// Step of that recalibration per sample, [0, 1]; 0: the Gaussian's probability.
  double link_step = 0.03;
  /// Step of its terms for the ignorance share w of the variance (the
  /// offset d and slope e of the links whose std is mostly unseen space or
  /// novelty), [0, 1]; 0: none (every link shares a and c). With link_step
  /// 0 nothing is recalibrated, these terms neither.
  double link_step_unknown = 0.05;
  /// The lower bound of every predicted path loss is free space minus this
  /// [dB], [0, 100]: the most a tunnel (waveguide, multipath) can give over
  /// free space. 10 dB: tunnel measurements at 2.4 GHz find path-loss
  /// exponents down to ~1.5-1.8 in the far zone, i.e. 2-5 dB per decade
  /// below free space; over the decade or two (10-200 m) of the links here
  /// that is 2-10 dB, plus a few dB of constructive multipath.
  double max_waveguide_gain_db = 10.0;
  /// Std [dB] added (in quadrature, outside the online factor) per metre of
  /// the line of sight in unknown or maybe-occupied voxels, [0, 100]; 0: none.
  double unknown_std_db_per_m = 0.5;
  /// Std [dB] added per unit of feature-space distance to the nearest
  /// reference link beyond novelty_free, [0, 100]; 0: none.
  double novelty_std_db = 30.0;
  /// The distance a link may have from the references and add nothing
  /// (the 90 % quantile of the out-of-fold distances within a mission is ~0.5), [0, 100].
  double novelty_free = 0.5;
  /// The added std (unseen space and novelty together) is at most this [dB], [0, 100].
  double max_unknown_std_db = 20.0;
  /// ACI step of the unknown-space part's log scale h per measured sample
  /// (weighted by that part's share of the variance), [0, 1]; 0: u stays
  /// as the map says.
  double aci_step_unknown = 0.05;
  /// The carrier frequency of the bound [Hz], (1e6, 1e12). Not a key of its
  /// own: whoever builds the models sets it to features.carrier_frequency_hz
  /// (the node, propeml_eval: the mission's).
  double carrier_frequency_hz = 2.4e9;
  /// Throws ParamError (`<prefix><field>`; in LearningParams: learning.uncertainty.).
  void validate(const std::string& prefix = "uncertainty.") const;
};

/// Free-space path loss 20 log10(4 pi d f / c) [dB] (negative below d =
/// lambda / (4 pi)).
double freeSpacePathLossDb(double distance_m, double frequency_hz);
/// The physical lower bound of the path loss of a link [dB]: free space at
/// its distance minus p.max_waveguide_gain_db, at least 0 (a passive
/// channel); finite for any input (a non-finite distance: 0).
double pathLossLowerBoundDb(const LinkFeatureSet& f, const UncertaintyParams& p);

/// One residual of a model: features of the link and measured - predicted path loss [dB].
struct Residual {
  LinkFeatureSet features;
  double residual_db = 0.0;
};

/// The residual-scale model of one PathLossModel (see the file comment).
/// A value type: copied with the model (PathLossModel::clone).
class ResidualScale {
 public:
  static constexpr int kVisClasses = 3;
  static constexpr int kDistanceBands = 4;
  static constexpr int kBins = kVisClasses * kDistanceBands;

  ResidualScale() = default;
  /// Throws ParamError on bad params.
  explicit ResidualScale(const UncertaintyParams& p);

  const UncertaintyParams& params() const { return params_; }
  /// New settings; the learned scales are kept. Throws ParamError on bad ones.
  void setParams(const UncertaintyParams& p);

  /// The bin of a link: vis class (0 strictly visible, 1 strictly not
  /// visible, 2 neither) * kDistanceBands + distance band.
  static int bin(const LinkFeatureSet& f);

  /// Learns sigma_bin from offline residuals (the model's training
  /// residuals of measured examples; the unknown-space part of each is
  /// taken out, see the file comment) and resets the online corrections.
  /// Fewer than 10 residuals: the prior. Non-finite residuals are skipped.
  void fitOffline(const std::vector<Residual>& residuals);
  /// One online step of adaptive conformal inference with a prequential
  /// residual (measured sample, predicted before the model learned from it).
  /// A non-finite residual is ignored.
  void observe(const LinkFeatureSet& f, double residual_db);
  /// One step of the link-probability recalibration with a sample of the
  /// link event at params().link_threshold_dbm: `z` as in
  /// Prediction::linkProbability for that threshold (clamped to +-10),
  /// `unknown_share` the link's w (StdParts::unknownShare, clamped to [0,
  /// 1]), `linked` whether the RSS reached it (false for a noise-floor
  /// sample). A non-finite z or share is ignored.
  void observeLink(double z, double unknown_share, bool linked);
  /// a and c (the recalibration of a link with w = 0).
  double linkSlope() const { return link_a_; }
  double linkOffset() const { return link_c_; }
  /// e and d (what w adds to the slope and the offset).
  double linkUnknownSlope() const { return link_e_; }
  double linkUnknownOffset() const { return link_d_; }
  /// The recalibration of a link with ignorance share w: a + e w (in [0.1, 10]) and c + d w.
  double linkSlope(double unknown_share) const;
  double linkOffset(double unknown_share) const;
  /// The same step for the constant-std reference: `z` with constantStdDb()
  /// as the std, no ignorance share (the scores' reference, not part of
  /// any prediction).
  void observeReferenceLink(double z, bool linked);
  /// The reference distribution of the scores: `mean_db`, constantStdDb(),
  /// the reference's own link recalibration.
  Prediction referencePrediction(double mean_db) const {
    return {mean_db, constant_std_db_, ref_link_a_, ref_link_c_};
  }

  /// The two parts of a link's std, each computed once.
  struct StdParts {
    double scaled_db = 1.0;   ///< scaledStdDb
    double unknown_db = 0.0;  ///< unknownStdDb
    double stdDb() const { return std::sqrt(scaled_db * scaled_db + unknown_db * unknown_db); }
    /// w = unknown^2 / std^2, in [0, 1].
    double unknownShare() const;
  };
  StdParts stdParts(const LinkFeatureSet& f) const { return stdParts(f, noveltyPart(f)); }
  /// The same with the link's noveltyPart given (`novelty_past`).
  StdParts stdParts(const LinkFeatureSet& f, double novelty_past) const {
    return {scaledStdDb(f), priorUnknownStdDb(f, novelty_past) * std::exp(unknown_log_)};
  }
  /// The predictive distribution of a link with mean `mean_db`: stdDb(f)
  /// and the link recalibration at its ignorance share (what
  /// PathLossModel::predictDistribution returns).
  Prediction prediction(double mean_db, const LinkFeatureSet& f) const { return prediction(mean_db, f, noveltyPart(f)); }
  /// The same with the link's noveltyPart given: the same value, to the
  /// bit, while noveltyRevision() is the one it was computed at.
  Prediction prediction(double mean_db, const LinkFeatureSet& f, double novelty_past) const;

  /// The predictive std [dB] of a link (>= min_std_db, finite):
  /// sqrt(scaledStdDb^2 + unknownStdDb^2).
  double stdDb(const LinkFeatureSet& f) const;
  /// The learned part: sigma_bin * exp(g + b_bin) [dB] (>= min_std_db, finite).
  double scaledStdDb(const LinkFeatureSet& f) const;
  /// The part for unseen space: min(unknown_std_db_per_m * (unknown_length_m
  /// + maybe_length_m), max_unknown_std_db) * exp(h) [dB] (finite, >= 0).
  double unknownStdDb(const LinkFeatureSet& f) const { return priorUnknownStdDb(f) * std::exp(unknown_log_); }
  /// The same before the online factor exp(h).
  double priorUnknownStdDb(const LinkFeatureSet& f) const { return priorUnknownStdDb(f, noveltyPart(f)); }
  double priorUnknownStdDb(const LinkFeatureSet& f, double novelty_past) const;
  /// What the std reads of the novelty: noveltyPast(f, novelty_free), or 0
  /// where the std has no novelty term (novelty_std_db 0, no reference).
  /// The costly part of a prediction's std; it changes only with
  /// noveltyRevision().
  double noveltyPart(const LinkFeatureSet& f) const {
    NoveltyMemo memo;
    return noveltyPart(f, memo);
  }
  /// What noveltyPart's search ended at for a link: the squared distance
  /// and the reference that gave it (its stamp; 0: no search, no
  /// reference), so that the part can be brought up to date after the
  /// references changed (noveltyPartUpdated) without the whole search.
  struct NoveltyMemo {
    double best2 = std::numeric_limits<double>::infinity();
    std::uint64_t ref = 0;
  };
  /// noveltyPart(f), and its memo.
  double noveltyPart(const LinkFeatureSet& f, NoveltyMemo& memo) const;
  /// noveltyPart of the memo's answer, as it was when made (while
  /// noveltyRevision is the same: the part itself).
  double noveltyPartOf(const NoveltyMemo& memo) const;
  /// The references as they are (the base of their z-scoring and the
  /// stamps of those held, ascending): what a later scale compares against.
  struct NoveltyState {
    std::uint64_t base = 0;
    std::vector<std::uint64_t> stamps;
  };
  NoveltyState noveltyState() const { return {novelty_base_, stamps_ascending_}; }
  /// The slots of this scale's references that `then` did not hold (the
  /// references taken since), or nothing if memos made at `then` cannot be
  /// brought up to date (another base: fitOffline, read, setParams since).
  std::optional<std::vector<std::size_t>> referencesSince(const NoveltyState& then) const;
  /// noveltyPart(f), the same value to the bit, from a memo made by a scale
  /// at state `then` and `added` = referencesSince(then): while the memo's
  /// reference is still held, only the added ones are searched; else the
  /// whole search. The memo is brought up to date.
  /// `searched_all` (if given): whether the whole search was made.
  double noveltyPartUpdated(const LinkFeatureSet& f, NoveltyMemo& memo, const std::vector<std::size_t>& added,
                            bool* searched_all = nullptr) const;
  /// A value that changes whenever noveltyPart may have changed (the
  /// references or their z-scoring: fitOffline, a reference the online
  /// reservoir takes, read; the params), never with the std's online
  /// factors or the link recalibration. Unique across the scales of the
  /// process, never 0; a copy keeps it.
  std::uint64_t noveltyRevision() const { return novelty_revision_; }
  /// n(f): the feature-space distance to the nearest reference (0 with none).
  double novelty(const LinkFeatureSet& f) const;
  /// max(0, n(f) - free), exactly, without the whole search when it is 0:
  /// the search stops at the first reference within `free` (most links of
  /// a familiar place have one among the first references). What the std
  /// reads (priorUnknownStdDb, with free = novelty_free).
  double noveltyPast(const LinkFeatureSet& f, double free) const;
  /// References of the novelty (offline examples, then the online reservoir), at most kNoveltyReferences.
  std::size_t noveltyReferences() const { return refs_.size() / kNoveltyDims; }
  static constexpr int kNoveltyDims = 8;
  static constexpr std::size_t kNoveltyReferences = 400;
  /// h, the online log scale of the unknown-space part (<= 0).
  double unknownLogScale() const { return unknown_log_; }
  /// RMS of the offline residuals [dB] (the constant-std reference; the
  /// prior before fitOffline).
  double constantStdDb() const { return constant_std_db_; }
  bool fitted() const { return fitted_; }
  double globalLogScale() const { return global_log_; }
  std::size_t observations() const { return n_observed_; }

  /// Text form: one line `uncertainty 5 <fitted> <constant> <global> <n>
  /// <12 sigma> <12 log offsets> <link slope> <link offset> <h> <8 feature
  /// means> <8 feature stds> <references seen> <k> <k x 8 references>
  /// <link unknown offset> <link unknown slope>` (version 4, without the
  /// last two (0), 3, without the novelty part, 2, without h, and 1,
  /// without the link and h, also read: no novelty).
  void write(std::ostream& out) const;
  /// Reads write()'s line (this scale is unchanged on an error).
  Expected<void> read(std::istream& in);

 private:
  UncertaintyParams params_;
  bool fitted_ = false;
  double constant_std_db_ = UncertaintyParams().prior_std_db;
  double global_log_ = 0.0;
  std::size_t n_observed_ = 0;
  std::array<double, kBins> sigma_db_ = filled(UncertaintyParams().prior_std_db);
  std::array<double, kBins> bin_log_ = filled(0.0);
  double link_a_ = 1.0, link_c_ = 0.0, link_d_ = 0.0, link_e_ = 0.0;
  double ref_link_a_ = 1.0, ref_link_c_ = 0.0;  // the reference's (not saved: a score's state)
  double unknown_log_ = 0.0;
  // the novelty references, z-scored (row-major, kNoveltyDims a row)
  std::array<double, kNoveltyDims> feat_mean_{}, feat_std_{1, 1, 1, 1, 1, 1, 1, 1};
  std::vector<double> refs_;
  std::uint64_t refs_seen_ = 0;  // examples offered to the reservoir so far
  /// refs_ again, the rows sorted by their first z-score (nearestSquared's
  /// search order and bound); rebuilt by indexReferences whenever refs_
  /// changes (it renews novelty_revision_).
  std::vector<double> sorted_refs_;
  void indexReferences();
  static std::array<double, kNoveltyDims> noveltyVector(const LinkFeatureSet& f);
  std::array<double, kNoveltyDims> zScored(const LinkFeatureSet& f) const;  // noveltyVector, z-scored
  /// The squared distance of f's z-scores to the nearest reference (+inf
  /// with none), the search stopped at the first within `stop_at` (then a
  /// distance within stop_at, not necessarily the nearest). Each distance is
  /// summed in the order of the dimensions, so the nearest is the same
  /// double as a search of every reference; the search goes outward from
  /// f's first z-score through the sorted references and leaves out those
  /// that cannot be nearer (a sum of non-negative terms, rounded, is never
  /// below a partial sum of them).
  double nearestSquared(const LinkFeatureSet& f, double stop_at, std::uint64_t* nearest = nullptr) const;
  /// The squared distance of z-scores z to reference row r, summed in the
  /// order of the dimensions; once a partial sum reaches `bound`, that
  /// partial sum (>= bound: a nearer one is not this).
  static double squaredDistance(const std::array<double, kNoveltyDims>& z, const double* r, double bound);
  /// noveltyPast's answer from a search's squared distance `best2`, for
  /// `free` and its squaredWithin `within`.
  static double pastFrom(double best2, double within, double free);
  /// The same with the params' novelty_free.
  double pastOf(double best2) const { return pastFrom(best2, novelty_within_, params_.novelty_free); }
  /// The largest squared distance whose root is within `free` (-1 for a negative free).
  static double squaredWithin(double free);
  double novelty_within_ = squaredWithin(UncertaintyParams().novelty_free);  // of params_.novelty_free
  std::uint64_t novelty_revision_ = nextNoveltyRevision();
  static std::uint64_t nextNoveltyRevision();  // a process-wide counter (the stamps' too)
  // the z-scoring and params the references are searched with (renewed by
  // fitOffline, read, setParams: every memo void), and each slot's stamp
  // (renewed whenever the slot is written): unique in the process
  std::uint64_t novelty_base_ = nextNoveltyRevision();
  std::vector<std::uint64_t> ref_stamps_;         // per slot of refs_
  std::vector<std::uint64_t> sorted_ref_stamps_;  // per row of sorted_refs_
  std::vector<std::uint64_t> stamps_ascending_;   // ref_stamps_, sorted
  void restampAll();                              // a new base and a new stamp for every slot
  void offerReference(const LinkFeatureSet& f);

  static std::array<double, kBins> filled(double v) {
    std::array<double, kBins> a{};
    a.fill(v);
    return a;
  }
};

}  // namespace propeml
