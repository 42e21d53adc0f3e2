#pragma once
/// @file propeml/learning/link_sampler.h
/// The sampling rules of PropEM-L, shared by the causal replay of a mission
/// and the live node, so both make the same samples from the same data:
/// - an RSS report becomes a sample if both radios' positions are known at
///   its time (robots: a pose within TrackParams::max_pose_gap_s, the 1 s
///   rule, or, for a robot that follows its keyframes, its keyframes around
///   that time: KeyframeTracks; static radios: put down before it and not an
///   outlier);
/// - augmentation: a pair of radios, both positions known, with no report in
///   either direction for ReplayParams::augment_silence_s gets a noise-floor
///   sample every augment_period_s.
/// Features are computed by the caller (on its map, at the sample's time).

#include <map>
#include <string>
#include <vector>

#include "propeml/io/mission.h"
#include "propeml/learning/keyframe_tracks.h"
#include "propeml/learning/replay.h"

namespace propeml {

class LinkSampler {
 public:
  /// Throws ParamError if `params` is invalid.
  LinkSampler(const ReplayParams& params, double noise_floor_dbm);
  /// Every radio and pose row of a mission (its noise floor; static radios'
  /// outlier rows flagged).
  LinkSampler(const ReplayParams& params, const Mission& mission);

  /// Adds a radio, or updates its transmit power (its kind stays). Radios
  /// are kept in the order they were first added (augmentation order).
  void setRadio(const Radio& radio);
  /// nullptr for an unknown id.
  const Radio* radio(const std::string& id) const;
  const std::vector<Radio>& radios() const { return radios_; }

  /// Where the radios are: add samples here (RadioTracks::addSample).
  RadioTracks& tracks() { return tracks_; }
  const RadioTracks& tracks() const { return tracks_; }
  /// The radios whose positions come from their robot's keyframes
  /// (KeyframeTracks::addRadio), in place of tracks(). Default: none, a
  /// keyframe gap of kDefaultKeyframeGap_s.
  KeyframeTracks& keyframes() { return keyframes_; }
  const KeyframeTracks& keyframes() const { return keyframes_; }
  static constexpr double kDefaultKeyframeGap_s = 10.0;
  /// Where radio `id` is at t_s as known now: its keyframes' if it follows
  /// them, else its track's.
  RadioPosition positionOf(const std::string& id, double t_s) const;
  /// A sample after a pose-graph correction: each of its radios that follows
  /// keyframes is placed again at the sample's time as the keyframes are
  /// now (one whose position became unknown keeps its old one). True if a
  /// position changed (by more than kMoved_m): its features must be computed again.
  bool replace(Sample& s) const;
  static constexpr double kMoved_m = 1e-6;

  enum class Outcome { kSample, kUnknownRadio, kSameRadio, kOutlier, kUnknownPosition };
  /// One RSS report. On kSample, `out` holds the sample (features not yet
  /// computed: the caller computes them, and drops the sample if it cannot).
  /// A report of known radios counts as "heard" for augmentation whatever
  /// the outcome.
  Outcome onReport(const RssRecord& row, Sample& out);

  /// The augmentation samples due at t_s (call every augment_period_s, in
  /// time order; none if augmentation is off). Features not yet computed.
  std::vector<Sample> tick(double t_s);

  const ReplayParams& params() const { return params_; }

 private:
  struct PairState {
    double last_report = 0.0;
    bool heard = false;
    double known_since = 0.0;
    bool known = false;
  };
  PairState& pair(std::size_t a, std::size_t b);

  ReplayParams params_;
  double noise_floor_dbm_;
  std::vector<Radio> radios_;
  std::map<std::string, std::size_t> index_;
  std::vector<std::vector<PairState>> pairs_;  // [max][min] (lower triangle)
  RadioTracks tracks_;
  KeyframeTracks keyframes_;
};

}  // namespace propeml
