#include "propeml/io/mission.h"

#include "propeml/common/param_table.h"

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <optional>
#include <set>
#include <sstream>

#include "propeml/io/io.h"

namespace propeml {

const Radio* Mission::radio(const std::string& id) const {
  for (const Radio& r : radios) {
    if (r.id == id) return &r;
  }
  return nullptr;
}

double Mission::startTime() const {
  double t = std::numeric_limits<double>::infinity();
  for (const auto& [id, samples] : poses) {
    if (!samples.empty()) t = std::min(t, samples.front().t_s);
  }
  if (!scans.empty()) t = std::min(t, scans.front().t_s);
  if (!rss.empty()) t = std::min(t, rss.front().t_s);
  return std::isfinite(t) ? t : 0.0;
}

double Mission::endTime() const {
  double t = -std::numeric_limits<double>::infinity();
  for (const auto& [id, samples] : poses) {
    if (!samples.empty()) t = std::max(t, samples.back().t_s);
  }
  if (!scans.empty()) t = std::max(t, scans.back().t_s);
  if (!rss.empty()) t = std::max(t, rss.back().t_s);
  return std::isfinite(t) ? t : 0.0;
}

namespace {

bool fileExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

/// mission.yaml's keys: value and line.
using FlatYaml = std::map<std::string, std::pair<std::string, int>>;

/// mission.yaml is a flat map of `key: value` lines (comments with #, values
/// optionally quoted); that is all propeml-mission/1 uses.
Expected<FlatYaml> readFlatYaml(const std::string& path) {
  using Result = Expected<FlatYaml>;
  std::ifstream in(path);
  if (!in) return Result::failure(path + ": cannot open file");
  FlatYaml kv;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    std::string s = line;
    bool quoted = false;
    char q = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {  // strip a comment outside quotes
      if (quoted) {
        if (s[i] == q) quoted = false;
      } else if (s[i] == '"' || s[i] == '\'') {
        quoted = true;
        q = s[i];
      } else if (s[i] == '#') {
        s.resize(i);
        break;
      }
    }
    s = trim(s);
    if (s.empty() || s == "---") continue;
    const auto colon = s.find(':');
    if (colon == std::string::npos || line[0] == ' ' || line[0] == '\t') {
      return Result::failure(path + ":" + std::to_string(n) + ": expected 'key: value' (a flat map)");
    }
    const std::string key = trim(s.substr(0, colon));
    std::string value = trim(s.substr(colon + 1));
    if (value.size() >= 2 && (value[0] == '"' || value[0] == '\'') && value.back() == value[0]) {
      value = value.substr(1, value.size() - 2);
    }
    if (!kv.emplace(key, std::make_pair(value, n)).second) {
      return Result::failure(path + ":" + std::to_string(n) + ": duplicated key '" + key + "'");
    }
  }
  return kv;
}

/// Reads a CSV table and checks its columns; errors are final.
Expected<CsvTable> readTable(const std::string& path, const std::vector<std::string>& columns) {
  auto t = CsvTable::read(path);
  if (!t) return t;
  if (const Expected<void> st = t->requireColumns(columns); !st) return Expected<CsvTable>::failure(st.error());
  return t;
}

struct Warner {
  LoadReport* report;
  void skip(const std::string& message) {
    if (report) {
      report->warnings.push_back(message + " (row skipped)");
      ++report->skipped_rows;
    }
  }
  void warn(const std::string& message) {
    if (report) report->warnings.push_back(message);
  }
};

/// Reads numeric columns of row r; none (and a skip warning) on the first bad one.
std::optional<std::vector<double>> numbers(const CsvTable& t, std::size_t r, const std::vector<std::string>& cols,
                                           Warner& w) {
  std::vector<double> out;
  for (const auto& c : cols) {
    auto v = t.number(r, c);
    if (!v) {
      w.skip(v.error());
      return std::nullopt;
    }
    out.push_back(v.value());
  }
  return out;
}

/// A finite number from the value of `key`; an error naming the line otherwise.
Expected<double> yamlNumber(const FlatYaml& kv, const std::string& yaml_path, const std::string& key) {
  const auto& [text, line] = kv.at(key);
  char* end = nullptr;
  const double out = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(out)) {
    return Expected<double>::failure(yaml_path + ":" + std::to_string(line) + ": " + key + ": '" + text +
                                     "' is not a finite number");
  }
  return out;
}

/// mission.yaml: the format, name, frame and radio constants into `m`.
Expected<void> readMissionYaml(const std::string& directory, Mission& m, Warner& w) {
  using Result = Expected<void>;
  const std::string yaml_path = joinPath(directory, "mission.yaml");
  auto yaml = readFlatYaml(yaml_path);
  if (!yaml) return Result::failure(yaml.error());
  const FlatYaml& kv = yaml.value();
  const std::set<std::string> required = {"format", "name", "frame_id", "carrier_frequency_hz", "noise_floor_dbm"};
  const std::set<std::string> optional = {"description", "generator", "seed", "scene", "duration_s"};
  for (const auto& key : required) {
    if (!kv.count(key)) return Result::failure(yaml_path + ": missing required key '" + key + "'");
  }
  for (const auto& [key, value] : kv) {
    if (!required.count(key) && !optional.count(key)) {
      w.warn(yaml_path + ":" + std::to_string(value.second) + ": unknown key '" + key + "' ignored");
    }
  }
  if (kv.at("format").first != "propeml-mission/1") {
    return Result::failure(yaml_path + ":" + std::to_string(kv.at("format").second) + ": format '" +
                           kv.at("format").first + "' is not propeml-mission/1");
  }
  m.name = kv.at("name").first;
  m.frame_id = kv.at("frame_id").first;
  if (m.name.empty() || m.frame_id.empty()) return Result::failure(yaml_path + ": name and frame_id must not be empty");
  const Expected<double> frequency = yamlNumber(kv, yaml_path, "carrier_frequency_hz");
  if (!frequency) return Result::failure(frequency.error());
  m.carrier_frequency_hz = frequency.value();
  const Expected<double> noise_floor = yamlNumber(kv, yaml_path, "noise_floor_dbm");
  if (!noise_floor) return Result::failure(noise_floor.error());
  m.noise_floor_dbm = noise_floor.value();
  if (!(m.carrier_frequency_hz > 1e6 && m.carrier_frequency_hz < 1e12)) {
    return Result::failure(yaml_path + ": carrier_frequency_hz must be in (1e6, 1e12) Hz");
  }
  return Result::success();
}

/// radios.csv into m.radios (errors are final: everything else refers to it).
Expected<void> readRadios(const std::string& directory, Mission& m) {
  using Result = Expected<void>;
  const std::string radios_path = joinPath(directory, "radios.csv");
  auto radios = readTable(radios_path, {"radio_id", "kind", "tx_power_dbm"});
  if (!radios) return Result::failure(radios.error());
  for (std::size_t r = 0; r < radios->rows(); ++r) {
    const std::string where = radios_path + ":" + std::to_string(radios->line(r)) + ": ";
    Radio radio;
    radio.id = radios->text(r, "radio_id");
    if (radio.id.empty()) return Result::failure(where + "empty radio_id");
    if (m.radio(radio.id)) return Result::failure(where + "duplicated radio_id '" + radio.id + "'");
    const std::string kind = radios->text(r, "kind");
    if (kind == "base") {
      radio.kind = RadioKind::kBase;
    } else if (kind == "relay") {
      radio.kind = RadioKind::kRelay;
    } else if (kind == "robot") {
      radio.kind = RadioKind::kRobot;
    } else {
      return Result::failure(where + "kind '" + kind + "' is not base, relay or robot");
    }
    auto p = radios->number(r, "tx_power_dbm");
    if (!p) return Result::failure(p.error());
    radio.tx_power_dbm = p.value();
    m.radios.push_back(radio);
  }
  if (m.radios.empty()) return Result::failure(radios_path + ": no radio");
  return Result::success();
}

/// poses.csv into m.poses, each radio's in time order.
Expected<void> readPoses(const std::string& directory, Mission& m, Warner& w) {
  const std::string poses_path = joinPath(directory, "poses.csv");
  auto poses = readTable(poses_path, {"t_s", "radio_id", "x_m", "y_m", "z_m"});
  if (!poses) return Expected<void>::failure(poses.error());
  for (std::size_t r = 0; r < poses->rows(); ++r) {
    const std::string id = poses->text(r, "radio_id");
    if (!m.radio(id)) {
      w.skip(poses_path + ":" + std::to_string(poses->line(r)) + ": unknown radio_id '" + id + "'");
      continue;
    }
    const auto nums = numbers(*poses, r, {"t_s", "x_m", "y_m", "z_m"}, w);
    if (!nums) continue;
    const std::vector<double>& v = *nums;
    m.poses[id].push_back({v[0], Eigen::Vector3d(v[1], v[2], v[3])});
  }
  for (auto& [id, samples] : m.poses) {
    std::stable_sort(samples.begin(), samples.end(),
                     [](const PoseSample& a, const PoseSample& b) { return a.t_s < b.t_s; });
  }
  return Expected<void>::success();
}

/// scans.csv into m.scans, in time order (a row whose PCD file is missing is skipped).
Expected<void> readScans(const std::string& directory, Mission& m, Warner& w) {
  const std::string scans_path = joinPath(directory, "scans.csv");
  auto scans = readTable(scans_path, {"t_s", "robot_id", "origin_x_m", "origin_y_m", "origin_z_m", "file"});
  if (!scans) return Expected<void>::failure(scans.error());
  for (std::size_t r = 0; r < scans->rows(); ++r) {
    const auto nums = numbers(*scans, r, {"t_s", "origin_x_m", "origin_y_m", "origin_z_m"}, w);
    if (!nums) continue;
    const std::vector<double>& v = *nums;
    ScanRecord s;
    s.t_s = v[0];
    s.origin = Eigen::Vector3d(v[1], v[2], v[3]);
    s.robot_id = scans->text(r, "robot_id");
    s.line = scans->line(r);
    s.path = joinPath(directory, scans->text(r, "file"));
    if (!fileExists(s.path)) {
      w.skip(scans_path + ":" + std::to_string(s.line) + ": PCD file '" + s.path + "' not found");
      continue;
    }
    m.scans.push_back(s);
  }
  std::stable_sort(m.scans.begin(), m.scans.end(),
                   [](const ScanRecord& a, const ScanRecord& b) { return a.t_s < b.t_s; });
  return Expected<void>::success();
}

/// rss.csv into m.rss, in time order (rows naming an unknown radio, or the
/// same radio twice, are skipped).
Expected<void> readRss(const std::string& directory, Mission& m, Warner& w) {
  const std::string rss_path = joinPath(directory, "rss.csv");
  auto rss = readTable(rss_path, {"t_s", "tx_id", "rx_id", "rss_dbm"});
  if (!rss) return Expected<void>::failure(rss.error());
  const bool has_los = rss->has("los");  // optional: the true line of sight
  for (std::size_t r = 0; r < rss->rows(); ++r) {
    const std::string where = rss_path + ":" + std::to_string(rss->line(r)) + ": ";
    RssRecord row;
    row.tx_id = rss->text(r, "tx_id");
    row.rx_id = rss->text(r, "rx_id");
    row.line = rss->line(r);
    if (!m.radio(row.tx_id)) {
      w.skip(where + "unknown tx_id '" + row.tx_id + "'");
      continue;
    }
    if (!m.radio(row.rx_id)) {
      w.skip(where + "unknown rx_id '" + row.rx_id + "'");
      continue;
    }
    if (row.tx_id == row.rx_id) {
      w.skip(where + "tx_id == rx_id '" + row.tx_id + "'");
      continue;
    }
    const auto nums = numbers(*rss, r, {"t_s", "rss_dbm"}, w);
    if (!nums) continue;
    const std::vector<double>& v = *nums;
    row.t_s = v[0];
    row.rss_dbm = v[1];
    if (has_los) {
      const std::string& los = rss->text(r, "los");
      if (los == "1" || los == "0") {
        row.true_los = los == "1" ? 1 : 0;
      } else if (!los.empty()) {
        w.warn(where + "column 'los': '" + los + "' is not 0, 1 or empty (line of sight unknown)");
      }
    }
    m.rss.push_back(row);
  }
  std::stable_sort(m.rss.begin(), m.rss.end(), [](const RssRecord& a, const RssRecord& b) { return a.t_s < b.t_s; });
  return Expected<void>::success();
}

/// A stray time (0 among UNIX times, milliseconds among seconds) would make
/// the replay step through years of 1 s augmentation ticks: refuse it.
Expected<void> checkTimeSpan(const std::string& directory, const Mission& m) {
  const double span = m.endTime() - m.startTime();
  if (span > kMaxMissionSpan_s) {
    std::ostringstream os;
    os << directory << ": times span " << span << " s (from " << m.startTime() << " to " << m.endTime()
       << " s), more than " << kMaxMissionSpan_s / 86400.0 << " days: a time column is in other units or wrong";
    return Expected<void>::failure(os.str());
  }
  return Expected<void>::success();
}

}  // namespace

Expected<Mission> loadMission(const std::string& directory, LoadReport* report) {
  using Result = Expected<Mission>;
  Warner w{report};
  Mission m;
  m.directory = directory;
  if (const Expected<void> st = readMissionYaml(directory, m, w); !st) return Result::failure(st.error());
  if (const Expected<void> st = readRadios(directory, m); !st) return Result::failure(st.error());
  if (const Expected<void> st = readPoses(directory, m, w); !st) return Result::failure(st.error());
  if (const Expected<void> st = readScans(directory, m, w); !st) return Result::failure(st.error());
  if (const Expected<void> st = readRss(directory, m, w); !st) return Result::failure(st.error());
  if (const Expected<void> st = checkTimeSpan(directory, m); !st) return Result::failure(st.error());
  return m;
}

// ---------------------------------------------------------------------------
// Radio tracks

template <>
const ParamTable<TrackParams>& paramTable<TrackParams>() {
  using P = TrackParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"max_pose_gap_s", &P::max_pose_gap_s, R::leftOpen(0.0, 60.0), "s",
       "A robot's position is unknown without a pose within this", ""},
      {"static_outlier_m", &P::static_outlier_m, R::leftOpen(0.0, 1000.0), "m",
       "Mission files only: static radio rows this far off their median", ""},
  };
  return t;
}

void TrackParams::validate(const std::string& prefix) const { checkRanges(*this, prefix); }

RadioTracks::RadioTracks(const TrackParams& params) : params_(params) { params_.validate(); }

void RadioTracks::addRadio(const std::string& radio_id, bool is_static) {
  if (tracks_.count(radio_id)) return;
  Track tr;
  tr.is_static = is_static;
  tracks_[radio_id] = std::move(tr);
}

Expected<void> RadioTracks::addSample(const std::string& radio_id, const PoseSample& sample) {
  auto it = tracks_.find(radio_id);
  if (it == tracks_.end()) return Expected<void>::failure("position of an unknown radio '" + radio_id + "'");
  if (!std::isfinite(sample.t_s) || !sample.position.allFinite()) {
    std::ostringstream os;
    os << "radio '" << radio_id << "': position sample (t " << sample.t_s << " s, " << sample.position.x() << ", "
       << sample.position.y() << ", " << sample.position.z() << ") is not finite";
    return Expected<void>::failure(os.str());
  }
  Track& tr = it->second;
  auto pos = std::lower_bound(tr.samples.begin(), tr.samples.end(), sample.t_s,
                              [](const PoseSample& p, double t) { return p.t_s < t; });
  const std::size_t i = std::size_t(pos - tr.samples.begin());
  if (pos != tr.samples.end() && pos->t_s == sample.t_s) {
    *pos = sample;
    tr.outlier[i] = false;
  } else {
    tr.samples.insert(pos, sample);
    tr.outlier.insert(tr.outlier.begin() + long(i), false);
  }
  return Expected<void>::success();
}

void RadioTracks::prune(double t_s) {
  for (auto& [id, tr] : tracks_) {
    if (tr.is_static) continue;
    auto first_kept = std::lower_bound(tr.samples.begin(), tr.samples.end(), t_s,
                                       [](const PoseSample& p, double t) { return p.t_s < t; });
    if (first_kept == tr.samples.begin()) continue;
    const long n = long(first_kept - tr.samples.begin()) - 1;  // keep the one just before t
    tr.samples.erase(tr.samples.begin(), tr.samples.begin() + n);
    tr.outlier.erase(tr.outlier.begin(), tr.outlier.begin() + n);
  }
}

RadioTracks::RadioTracks(const Mission& mission, const TrackParams& params) : params_(params) {
  params_.validate();
  for (const Radio& radio : mission.radios) {
    Track tr;
    tr.is_static = radio.isStatic();
    auto it = mission.poses.find(radio.id);
    if (it != mission.poses.end()) tr.samples = it->second;
    tr.outlier.assign(tr.samples.size(), false);
    if (tr.is_static && !tr.samples.empty()) {
      Eigen::Vector3d median;
      for (int k = 0; k < 3; ++k) {
        std::vector<double> c;
        for (const auto& s : tr.samples) c.push_back(s.position[k]);
        std::nth_element(c.begin(), c.begin() + long(c.size() / 2), c.end());
        median[k] = c[c.size() / 2];
      }
      for (std::size_t i = 0; i < tr.samples.size(); ++i) {
        tr.outlier[i] = (tr.samples[i].position - median).norm() > params_.static_outlier_m;
      }
    }
    tracks_[radio.id] = std::move(tr);
  }
}

double RadioTracks::firstTime(const std::string& radio_id) const {
  const auto it = tracks_.find(radio_id);
  if (it == tracks_.end() || it->second.samples.empty()) return std::numeric_limits<double>::quiet_NaN();
  return it->second.samples.front().t_s;
}

RadioPosition RadioTracks::at(const std::string& radio_id, double t_s) const {
  RadioPosition out;
  auto it = tracks_.find(radio_id);
  if (it == tracks_.end() || it->second.samples.empty() || !std::isfinite(t_s)) return out;
  const Track& tr = it->second;
  const auto& s = tr.samples;
  // first sample later than t
  const auto next = std::upper_bound(s.begin(), s.end(), t_s,
                                     [](double t, const PoseSample& p) { return t < p.t_s; });
  if (tr.is_static) {
    if (next == s.begin()) return out;  // not put down yet
    const std::size_t i = std::size_t(next - s.begin()) - 1;
    out.position = s[i].position;
    out.status = tr.outlier[i] ? RadioPosition::Status::kOutlier : RadioPosition::Status::kKnown;
    return out;
  }
  const bool has_prev = next != s.begin();
  const bool has_next = next != s.end();
  const double gap_prev = has_prev ? t_s - (next - 1)->t_s : std::numeric_limits<double>::infinity();
  const double gap_next = has_next ? next->t_s - t_s : std::numeric_limits<double>::infinity();
  if (std::min(gap_prev, gap_next) > params_.max_pose_gap_s) return out;
  if (has_prev && has_next) {
    const PoseSample& a = *(next - 1);
    const PoseSample& b = *next;
    const double span = b.t_s - a.t_s;
    const double w = span > 0.0 ? (t_s - a.t_s) / span : 0.0;
    out.position = (1.0 - w) * a.position + w * b.position;
  } else {
    out.position = has_prev ? (next - 1)->position : next->position;
  }
  out.status = RadioPosition::Status::kKnown;
  return out;
}

}  // namespace propeml
