#pragma once
/// @file propeml/io/mission.h
/// The propeml-mission/1 directory format (docs/mission_format.md) and its
/// loader, plus the radio position tracks (interpolation, 1 s rule, static
/// radios and their outliers).

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "propeml/common/expected.h"

namespace propeml {

enum class RadioKind { kBase, kRelay, kRobot };

struct Radio {
  std::string id;
  RadioKind kind = RadioKind::kRobot;
  double tx_power_dbm = 0.0;
  /// Base stations and relays stay where they were put.
  bool isStatic() const { return kind != RadioKind::kRobot; }
};

struct PoseSample {
  double t_s = 0.0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< antenna, map frame [m]
};

struct ScanRecord {
  double t_s = 0.0;
  std::string robot_id;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  ///< sensor origin, map frame [m]
  std::string path;                                  ///< PCD file (resolved)
  int line = 0;                                      ///< line in scans.csv
};

struct RssRecord {
  double t_s = 0.0;
  std::string tx_id;
  std::string rx_id;
  double rss_dbm = 0.0;
  int line = 0;  ///< line in rss.csv
  /// The true geometric line of sight of the link at this time, from the
  /// optional `los` column (a simulator's ground truth): 1 visible, 0
  /// blocked, -1 unknown (no column, an empty or a bad cell).
  std::int8_t true_los = -1;
};

/// A loaded mission: everything but the point clouds (read during replay).
struct Mission {
  std::string directory;
  std::string name;
  std::string frame_id;
  double carrier_frequency_hz = 2.4e9;
  double noise_floor_dbm = -94.0;
  std::vector<Radio> radios;                          ///< in radios.csv order
  std::map<std::string, std::vector<PoseSample>> poses;  ///< per radio, sorted by time
  std::vector<ScanRecord> scans;                       ///< sorted by time (stable)
  std::vector<RssRecord> rss;                          ///< sorted by time (stable)

  /// nullptr for an unknown id.
  const Radio* radio(const std::string& id) const;
  /// Earliest and latest time of any pose, scan or RSS row (0 if empty).
  double startTime() const;
  double endTime() const;
};

/// Longest time span a mission may cover (7 days) [s].
constexpr double kMaxMissionSpan_s = 7.0 * 86400.0;

/// Warnings of a load: rows skipped, unknown yaml keys. Every message names
/// the file and line.
struct LoadReport {
  std::vector<std::string> warnings;  ///< all of them, in file order
  std::size_t skipped_rows = 0;
};

/// Loads `<directory>/mission.yaml`, radios.csv, poses.csv, scans.csv and
/// rss.csv. Errors (the load stops, message names file and line): a missing
/// file, a missing required yaml key or CSV column, a wrong `format`, a bad
/// yaml value, a ragged CSV row, a radios.csv row with a bad kind, power or a
/// duplicated id, no radio at all. Skipped with a warning (counted): a
/// poses/scans/rss row with a bad or non-finite number, an unknown radio id,
/// a missing PCD file, an RSS row with tx == rx. Unknown yaml keys warn, and
/// so does an rss.csv `los` cell other than 0, 1 or empty (kept: truth unknown).
/// Times spanning more than kMaxMissionSpan_s are an error (mixed units).
Expected<Mission> loadMission(const std::string& directory, LoadReport* report = nullptr);

/// Where a radio is at a time.
struct RadioPosition {
  enum class Status { kKnown, kUnknown, kOutlier };
  Status status = Status::kUnknown;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  bool known() const { return status == Status::kKnown; }
};

struct TrackParams {
  /// A robot's position is unknown at t if no pose sample lies within this [s].
  double max_pose_gap_s = 1.0;
  /// A static radio's pose row farther than this [m] from the median of its
  /// rows is an outlier: samples using it are dropped.
  double static_outlier_m = 3.0;
  /// Throws ParamError (`<prefix><field>`; the node's keys: sampling.).
  void validate(const std::string& prefix = "replay.") const;
};

/// Position lookups over a mission's pose rows.
class RadioTracks {
 public:
  /// No radio yet (live use: radios and samples are added as they come).
  explicit RadioTracks(const TrackParams& params);
  /// Every radio and pose row of a mission (static radios' outliers flagged).
  RadioTracks(const Mission& mission, const TrackParams& params);

  /// Adds a radio with no sample (no-op if known; its kind stays).
  void addRadio(const std::string& radio_id, bool is_static);
  /// Adds a position sample (kept in time order; a sample at the time of an
  /// existing one replaces it). Live samples are never outliers. Fails (and
  /// changes nothing) for an unknown radio or a non-finite time or position.
  Expected<void> addSample(const std::string& radio_id, const PoseSample& sample);
  /// Forgets a robot's samples older than t_s, keeping the last one before
  /// it (bounded memory in a long mission). Static radios keep everything.
  void prune(double t_s);

  /// Robots: linear interpolation between the samples around t, the nearest
  /// sample held at the ends; unknown if no sample within max_pose_gap_s.
  /// Static radios: unknown before their first row, then the latest row at
  /// or before t (kOutlier if that row is an outlier).
  RadioPosition at(const std::string& radio_id, double t_s) const;
  /// The time of a radio's first sample (a static radio: when it was put
  /// down); NaN for a radio with none.
  double firstTime(const std::string& radio_id) const;

 private:
  struct Track {
    bool is_static = false;
    std::vector<PoseSample> samples;
    std::vector<bool> outlier;
  };
  std::map<std::string, Track> tracks_;
  TrackParams params_;
};

}  // namespace propeml
