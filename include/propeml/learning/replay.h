#pragma once
/// @file propeml/learning/replay.h
/// Causal replay of a mission into training samples, exactly as the node
/// sees the data live: scans are integrated in time order and each RSS row is
/// featurised on the map as it was known at its time.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"
#include "propeml/features/sample.h"
#include "propeml/io/mission.h"
#include "propeml/map/occupancy_map.h"

namespace propeml {

struct ReplayParams {
  TrackParams tracks;
  /// Add noise-floor samples for links that went silent (the paper, after
  /// Miyagusuku et al.).
  bool augment = true;
  /// A pair of radios, both with known positions, with no report in either
  /// direction for this long [s] gets noise-floor samples. (0, 3600].
  double augment_silence_s = 120.0;
  /// ... at most one per pair per this period [s]. (0, 60].
  double augment_period_s = 1.0;
  /// Threads featurising each batch of samples (LinkBatchParams::threads of
  /// LinkFeatureExtractor::computeBatch), [1, 64]. The features do not depend
  /// on it (tested). Offline tools only (propeml_features, propeml_eval
  /// `--threads`): not in the parameter table, so not a node parameter (the
  /// node featurises on its own threads).
  int feature_threads = 1;
  /// Throws ParamError (`<prefix><field>`; the node's keys: sampling.).
  void validate(const std::string& prefix = "replay.") const;
};

struct ReplayStats {
  std::size_t scans_integrated = 0;
  std::size_t scans_failed = 0;  ///< unreadable PCD or bad origin (warned)
  std::size_t points_integrated = 0;
  std::size_t rss_rows = 0;
  std::size_t samples_measured = 0;
  std::size_t samples_augmented = 0;
  std::size_t dropped_unknown_position = 0;  ///< tx or rx position unknown within 1 s
  std::size_t dropped_outlier = 0;           ///< a static radio off its median
  std::size_t dropped_degenerate = 0;        ///< no features (tx == rx, ...)
  double load_s = 0.0;       ///< reading PCD files
  double integrate_s = 0.0;  ///< inserting scans into the map
  double features_s = 0.0;   ///< featurising samples
  std::vector<std::string> warnings;
};

/// Replays one mission. The map is owned by the replay and left in its final
/// state (e.g. for a signal map or a saved .bt).
class MissionReplay {
 public:
  /// Throws ParamError on invalid parameters.
  MissionReplay(const Mission& mission, const MapParams& map_params, const FeatureParams& feature_params,
                const ReplayParams& replay_params = ReplayParams());

  /// Processes every event in time order (at equal times: scans, then RSS
  /// rows, then augmentation) and calls `on_sample` for each sample, in time
  /// order. The samples made between two scans are featurised together
  /// (LinkFeatureExtractor::computeBatch, one read view, on
  /// ReplayParams::feature_threads threads) and handed to
  /// `on_sample` before the next scan is integrated: the features are those
  /// of the map at the time each sample was made.
  ReplayStats run(const std::function<void(const Sample&)>& on_sample);

  /// Convenience: run() collecting the samples.
  std::vector<Sample> runAll(ReplayStats* stats = nullptr);

  const OccupancyMap& map() const { return map_; }

 private:
  const Mission& mission_;
  OccupancyMap map_;
  LinkFeatureExtractor extractor_;
  ReplayParams params_;
};

/// CSV header and row of a sample (time, ids, positions, path loss, flags,
/// true_los, every link feature).
std::string sampleCsvHeader();
std::string sampleCsvRow(const Sample& s);

}  // namespace propeml
