// mission_to_bag: converts a propeml-mission/1 directory (docs/mission_format.md)
// into a rosbag the propeml node can be fed with (`rosbag play --clock`), and
// optionally the node's radio parameters as a rosparam yaml. Needs no roscore.
//
// Run `mission_to_bag --help` for the options and the conventions (frames,
// topics, time offset).

#include <boost/make_shared.hpp>
#include <rosbag/bag.h>
#include <rosbag/exceptions.h>
#include <ros/time.h>
#include <geometry_msgs/TransformStamped.h>
#include <sensor_msgs/PointCloud2.h>
#include <sensor_msgs/PointField.h>
#include <tf2_msgs/TFMessage.h>

#include <propeml/KeyedScan.h>
#include <propeml/PoseGraphUpdate.h>
#include <propeml/RelayAnnouncement.h>
#include <propeml/RssMeasurement.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "cli.h"
#include "propeml/io/drift.h"
#include "propeml/io/io.h"
#include "propeml/io/mission.h"
#include "propeml/ros/conversions.h"

namespace {

using propeml::cli::fmt;

const char* kDescription =
    "mission_to_bag: converts a propeml-mission/1 directory into a rosbag for the propeml node\n"
    "(play it with `rosbag play --clock OUT.bag`; no roscore is needed to convert).";

const char* kFooter = R"(
Time: bag time = mission time + offset. The offset is 0 if the mission starts
at or after 1000 s (e.g. Unix times), else the smallest multiple of 1000 s
that brings the mission start to >= 1000 s (ROS time 0 is invalid, and nodes
computing `now - duration` must not go below 0). It is printed and written
as a comment into the params yaml (# time_offset_s: ...); the node logs ROS
time.

Frames (REP-105 style, what a robot publishes):
  FRAME -> <robot>/base_link  the robot's pose (translation = its antenna
                              position of poses.csv, identity rotation)
  <robot>/base_link -> <robot>/lidar  static: the scan origin minus the pose
                              at the scan's time (linear between pose rows),
                              estimated per robot from every scan of the
                              mission whose pose is known (per-axis median).
                              It must be constant within 1 mm; if it is not,
                              or a robot's scans have no pose, the tool
                              refuses (exit 2) unless --per-scan-lidar-tf.

Topics:
  /tf_static          tf2_msgs/TFMessage, latched, one message at the window
                      start: <robot>/base_link -> <robot>/lidar of every
                      robot with scans
  /tf                 tf2_msgs/TFMessage, one transform per message:
                      FRAME -> <robot>/base_link at every pose row of a robot,
                      and at every scan stamp without a pose row of its robot
                      (translation = scan origin - lidar offset), so that a
                      tf2 lookup at a cloud's stamp is exact, not interpolated
                      (--per-scan-lidar-tf: FRAME -> <robot>/lidar at every
                      scan instead, = the scan origin; no /tf_static)
  /<robot>/points     sensor_msgs/PointCloud2 in <robot>/lidar, stamp = the
                      scan's: x y z float32, the PCD's points minus the scan
                      origin
  /rss                propeml/RssMeasurement, one per rss.csv row (noise NaN)
  /relays             propeml/RelayAnnouncement: a base or relay at each pose
                      row that is not an outlier (> 3 m from the per-axis median
                      of its rows) and moved by > 0.01 m since its last
                      announcement. A radio put down before the window is
                      announced at the window start (header stamp = its
                      put-down time).
At equal times the bag holds, in this order: /tf_static, robot tf, relays,
(lidar tf +) cloud, rss.

--keyed: a SLAM's view instead of clouds and tf (io/drift.h). Every scan of a
robot is a keyframe (key = its scans.csv row index, 0-based, over the whole
file), written as
  /<robot>/keyed_scans  propeml/KeyedScan: the cloud (PCD points minus the scan
                        origin) in the keyframe frame, the keyframe pose
                        DRIFTED: a scale error of +-(--drift-scale) of the
                        distance between keyframes and a heading random walk
                        of --drift-yaw-walk-deg deg/sqrt(m) (seeded,
                        --drift-seed), restarted from the true pose at each
                        correction;
  /<robot>/pose_graph   propeml/PoseGraphUpdate at each loop closure (a
                        keyframe within --loop-radius-m of one at least
                        --loop-min-age-s older, at most one per that time)
                        and at the robot's last keyframe: the true poses
                        (scan origin, identity orientation) of every keyframe
                        of the robot up to it, written 0.5 s after that
                        keyframe is;
and no /tf, /tf_static or /<robot>/points (the params yaml places the robots
by their keyframes: pose_source keyframes). --out-of-range ROBOT:START:END
(seconds from the mission start, repeatable): what the robot stamps in
[START, END) (keyed scans, its RSS reports, its corrections) is written at
bag time END, in stamp order (keyframes, then reports, then corrections),
with its own header stamps: the burst of a robot back in range.
--no-corrections: the same drift without /<robot>/pose_graph (the map of a
node that gets no back end's corrections).

Exit status: 0 ok (skipped scans and mission warnings are printed on stderr);
2 bad command line, mission load failure, a lidar offset that is not
constant, unwritable output.
)";

constexpr double kMinBagTime_s = 1000.0;
/// --keyed: a correction is written this long [s] after the keyframe that
/// closes its loop is delivered (a back end's optimisation takes time; a
/// player publishes topics independently, and a correction that overtook
/// its keyframe's scan would be refused).
constexpr double kCorrectionDelay_s = 0.5;
constexpr double kRelayMoved_m = 0.01;
/// The largest spread [m] (per axis, from the median) of a robot's scan origin
/// minus pose that still is one static base_link -> lidar transform.
constexpr double kLidarOffsetTolerance_m = 1e-3;

struct Options {
  std::string mission_dir;
  std::string bag_path;
  std::string params_path;
  double start_s = 0.0;
  std::optional<double> duration_s;
  std::string map_frame;  // empty: the mission's frame_id
  bool per_scan_lidar_tf = false;
  bool keyed = false;
  bool no_corrections = false;  // --keyed: drift, but no pose-graph update
  propeml::DriftParams drift;
  std::vector<propeml::OutOfRange> out_of_range;  // seconds from the mission start (shifted in run())
};

/// An error that ends the program with exit status 2.
struct Fatal {
  std::string message;
};

[[noreturn]] void usageError(const std::string& msg) {
  throw Fatal{msg + "\n(see mission_to_bag --help)"};
}

/// A frame id tf2 accepts: non-empty, no leading '/', no blanks.
bool validFrame(const std::string& f) {
  if (f.empty() || f[0] == '/') return false;
  for (char c : f) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '/' || c == '-' || c == '.')) return false;
  }
  return true;
}

/// A valid ROS graph name component (a robot id becomes /<id>/points).
bool validNameComponent(const std::string& id) {
  if (id.empty() || !std::isalpha(static_cast<unsigned char>(id[0]))) return false;
  for (char c : id) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_')) return false;
  }
  return true;
}

Options parseArgs(int argc, char** argv) {
  Options o;
  CLI::App app(kDescription, "mission_to_bag");
  propeml::cli::configure(app);
  app.footer(kFooter);
  app.add_option("MISSION_DIR", o.mission_dir, "the propeml-mission/1 directory")->required();
  app.add_option("OUT.bag", o.bag_path, "the bag to write (atomically)")->required();
  app.add_option("--params", o.params_path,
                 "also write the node's rosparam yaml (radios, carrier, noise floor; the time offset as a "
                 "comment); written atomically")
      ->type_name("OUT.yaml");
  app.add_option("--start-s", o.start_s, "first event at mission start + S [s]")
      ->type_name("S")
      ->check(propeml::cli::finite())
      ->check(CLI::NonNegativeNumber);
  app.add_option_function<double>(
         "--duration-s", [&o](double d) { o.duration_s = d; },
         "last event at mission start + S + D [s]; the window is closed: [start+S, start+S+D]")
      ->type_name("D")
      ->default_str("the whole mission")
      ->check(propeml::cli::finite())
      ->check(CLI::NonNegativeNumber);
  app.add_option("--map-frame", o.map_frame, "the map frame")
      ->type_name("FRAME")
      ->default_str("the mission's frame_id")
      ->check(CLI::Validator(
          [](std::string& f) -> std::string {
            return validFrame(f) ? std::string()
                                 : "'" + f + "' is not a tf2 frame id (non-empty, no leading '/', [A-Za-z0-9_/.-])";
          },
          ""));
  app.add_flag("--per-scan-lidar-tf", o.per_scan_lidar_tf,
               "FRAME -> <robot>/lidar on /tf at every scan instead of a static base_link -> lidar (for "
               "missions whose lidar offset is not constant)");
  app.add_flag("--keyed", o.keyed,
               "write keyed scans at drifted poses and pose-graph corrections instead of clouds and tf (see below)");
  app.add_flag("--no-corrections", o.no_corrections,
               "--keyed: write no /<robot>/pose_graph (the drifted map as it stays without a back end); the drift "
               "still restarts at each loop closure, as with the corrections");
  app.add_option("--drift-scale", o.drift.scale_error, "--keyed: odometry scale error (0.015: 1.5 % of the distance)")
      ->type_name("F")
      ->default_str("0.015")
      ->check(CLI::Range(0.0, 0.2));
  app.add_option("--drift-yaw-walk-deg", o.drift.yaw_walk_deg_per_sqrt_m, "--keyed: heading random walk [deg/sqrt(m)]")
      ->type_name("DEG")
      ->default_str("0.3")
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--drift-seed", o.drift.seed, "--keyed: seed of the drift")->type_name("N")->default_str("1");
  app.add_option("--loop-radius-m", o.drift.loop_radius_m, "--keyed: a loop closes within this distance [m]")
      ->type_name("M")
      ->default_str("3")
      ->check(CLI::Range(1e-3, 100.0));
  app.add_option("--loop-min-age-s", o.drift.loop_min_age_s,
                 "--keyed: ... of a keyframe at least this much older [s] (and at most one closure per this time)")
      ->type_name("S")
      ->default_str("60")
      ->check(CLI::Range(1e-3, 1e5));
  app.add_option_function<std::vector<std::string>>(
         "--out-of-range",
         [&o](const std::vector<std::string>& v) {
           for (const std::string& spec : v) {
             const std::size_t a = spec.find(':'), b = spec.rfind(':');
             propeml::OutOfRange w;
             char* end = nullptr;
             bool ok = a != std::string::npos && b != a && a > 0;
             if (ok) {
               w.robot = spec.substr(0, a);
               const std::string s0 = spec.substr(a + 1, b - a - 1), s1 = spec.substr(b + 1);
               w.start_s = std::strtod(s0.c_str(), &end);
               ok = !s0.empty() && *end == '\0';
               w.end_s = std::strtod(s1.c_str(), &end);
               ok = ok && !s1.empty() && *end == '\0' && std::isfinite(w.start_s) && std::isfinite(w.end_s) &&
                    w.start_s >= 0.0 && w.end_s > w.start_s;
             }
             if (!ok) throw CLI::ValidationError("--out-of-range", "'" + spec + "' is not ROBOT:START:END with 0 <= START < END");
             o.out_of_range.push_back(w);
           }
         },
         "--keyed: ROBOT is out of range in [START, END) s from the mission start (repeatable)")
      ->type_name("ROBOT:START:END");
  propeml::cli::parseOrExit(app, argc, argv);
  if (!o.keyed && !o.out_of_range.empty()) propeml::cli::usageError(app, "--out-of-range needs --keyed");
  if (!o.keyed && o.no_corrections) propeml::cli::usageError(app, "--no-corrections needs --keyed");
  if (o.keyed && o.per_scan_lidar_tf) propeml::cli::usageError(app, "--keyed writes no lidar tf: drop --per-scan-lidar-tf");
  if (o.mission_dir.empty()) propeml::cli::usageError(app, "empty MISSION_DIR");
  if (o.bag_path.empty()) propeml::cli::usageError(app, "empty OUT.bag");
  if (app.count("--params") && o.params_path.empty()) propeml::cli::usageError(app, "--params: empty path");
  if (!o.params_path.empty() && o.params_path == o.bag_path) {
    propeml::cli::usageError(app, "--params and OUT.bag are the same file");
  }
  return o;
}

/// Shortest text that reads back as the same double, always with a '.' so
/// that YAML 1.1 (PyYAML, rosparam) reads it as a float ("20.0", "2400000000.0").
std::string yamlFloat(double x) {
  if (std::isnan(x)) return ".nan";
  if (std::isinf(x)) return x > 0 ? ".inf" : "-.inf";
  if (x == std::floor(x) && std::fabs(x) < 1e15) {
    std::ostringstream os;
    os << std::fixed << std::setprecision(1) << x;
    return os.str();
  }
  std::string s;
  for (int p = 1; p <= 17; ++p) {
    std::ostringstream os;
    os << std::setprecision(p) << x;
    s = os.str();
    if (std::strtod(s.c_str(), nullptr) == x) break;
  }
  const auto e = s.find_first_of("eE");
  // YAML 1.1 floats need a '.' ("1e-05" would be a string; iostreams sign the exponent)
  if (e != std::string::npos && s.find('.') == std::string::npos) s.insert(e, ".0");
  return s;
}

/// A YAML scalar for a string: plain when unambiguous, else double-quoted.
std::string yamlString(const std::string& s) {
  static const char* kSpecial[] = {"y", "n", "yes", "no", "on", "off", "true", "false", "null", "~"};
  bool plain = !s.empty() && (std::isalpha(static_cast<unsigned char>(s[0])) || s[0] == '_' || s[0] == '/');
  for (char c : s) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '/' || c == '.' || c == '-')) plain = false;
  }
  std::string lower = s;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  for (const char* w : kSpecial) {
    if (lower == w) plain = false;
  }
  if (plain) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      q += '\\';
      q += c;
    } else if (c == '\n') {
      q += "\\n";
    } else {
      q += c;
    }
  }
  return q + "\"";
}

std::string oneLine(std::string s) {
  for (char& c : s) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return s;
}

/// Offset [s] added to mission times: 0 if the mission starts at or after
/// kMinBagTime_s, else the smallest multiple of 1000 s bringing it there.
double timeOffset(double mission_start) {
  if (mission_start >= kMinBagTime_s) return 0.0;
  return std::ceil((kMinBagTime_s - mission_start) / 1000.0) * 1000.0;
}

ros::Time bagTime(double mission_t, double offset) {
  ros::Time t;
  t.fromSec(mission_t + offset);
  return t;
}

std::string tmpName(const std::string& path) { return path + ".tmp." + std::to_string(::getpid()); }

geometry_msgs::TransformStamped transform(const ros::Time& stamp, const std::string& parent, const std::string& child,
                                          const Eigen::Vector3d& translation) {
  geometry_msgs::TransformStamped tf;
  tf.header.stamp = stamp;
  tf.header.frame_id = parent;
  tf.child_frame_id = child;
  tf.transform.translation.x = translation.x();
  tf.transform.translation.y = translation.y();
  tf.transform.translation.z = translation.z();
  tf.transform.rotation.x = 0.0;
  tf.transform.rotation.y = 0.0;
  tf.transform.rotation.z = 0.0;
  tf.transform.rotation.w = 1.0;
  return tf;
}

/// A scan as a cloud in its lidar frame: the points (map frame) less the scan origin.
sensor_msgs::PointCloud2 cloudMessage(const std::vector<Eigen::Vector3f>& points, const Eigen::Vector3d& origin,
                                      const ros::Time& stamp, const std::string& frame) {
  std::vector<Eigen::Vector3f> local(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) local[i] = (points[i].cast<double>() - origin).cast<float>();
  sensor_msgs::PointCloud2 c = propeml::pointsToCloud(local, frame);
  c.header.stamp = stamp;
  return c;
}

/// A robot's static base_link -> lidar translation, estimated from its scans.
struct LidarOffset {
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  ///< per-axis median of (scan origin - pose)
  std::size_t scans = 0;                              ///< scans with a known pose it is estimated from
  double spread_m = 0.0;  ///< largest per-axis distance of a scan's (origin - pose) from `offset`
};

/// The lidar offset of every robot with scans (valid ROS names only: the
/// others' scans are skipped): scan origin minus the robot's pose at the
/// scan's time (poses.csv interpolated as the replay does; no rotation, so
/// the map axes are the base frame's). Every scan of the mission counts, not
/// only the window's: the offset belongs to the robot. Throws Fatal when a
/// robot's offset is not constant within kLidarOffsetTolerance_m or none of
/// its scans has a known pose.
std::map<std::string, LidarOffset> estimateLidarOffsets(const propeml::Mission& m, const propeml::RadioTracks& tracks) {
  std::map<std::string, std::vector<const propeml::ScanRecord*>> by_robot;
  for (const propeml::ScanRecord& s : m.scans) {
    if (validNameComponent(s.robot_id)) by_robot[s.robot_id].push_back(&s);
  }
  std::map<std::string, LidarOffset> out;
  for (const auto& [robot, scans] : by_robot) {
    std::vector<Eigen::Vector3d> d;
    std::vector<const propeml::ScanRecord*> used;
    for (const propeml::ScanRecord* s : scans) {
      const propeml::RadioPosition pose = tracks.at(robot, s->t_s);
      if (!pose.known()) continue;
      d.push_back(s->origin - pose.position);
      used.push_back(s);
    }
    if (d.empty()) {
      throw Fatal{"robot '" + robot + "': none of its " + std::to_string(scans.size()) +
                  " scans has a known pose (poses.csv, within 1 s), so its base_link -> lidar offset is unknown; "
                  "pass --per-scan-lidar-tf to write map -> " + robot + "/lidar at every scan instead"};
    }
    LidarOffset lo;
    lo.scans = d.size();
    for (int k = 0; k < 3; ++k) {
      std::vector<double> v;
      for (const Eigen::Vector3d& x : d) v.push_back(x[k]);
      std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
      lo.offset[k] = v[v.size() / 2];
    }
    std::size_t worst = 0;
    for (std::size_t i = 0; i < d.size(); ++i) {
      const double e = (d[i] - lo.offset).cwiseAbs().maxCoeff();
      if (e > lo.spread_m) {
        lo.spread_m = e;
        worst = i;
      }
    }
    if (lo.spread_m > kLidarOffsetTolerance_m) {
      const Eigen::Vector3d& w = d[worst];
      throw Fatal{"robot '" + robot + "': scan origin minus pose is not constant (median (" + fmt(lo.offset.x(), 4) +
                  ", " + fmt(lo.offset.y(), 4) + ", " + fmt(lo.offset.z(), 4) + ") m, scans.csv:" +
                  std::to_string(used[worst]->line) + " has (" + fmt(w.x(), 4) + ", " + fmt(w.y(), 4) + ", " +
                  fmt(w.z(), 4) + ") m, " + fmt(lo.spread_m * 1000.0, 1) + " mm off, more than " +
                  fmt(kLidarOffsetTolerance_m * 1000.0, 1) + " mm): no static base_link -> lidar transform fits; "
                  "pass --per-scan-lidar-tf to write map -> " + robot + "/lidar at every scan instead"};
    }
    out[robot] = lo;
  }
  return out;
}

/// One message (or message pair) to write, sorted by time then rank.
struct Event {
  enum Kind { kRobotTf = 0, kRelay = 1, kScan = 2, kRss = 3, kCorrection = 4 };
  double t = 0.0;  // bag (write) time, mission time
  Kind kind = kRobotTf;
  std::size_t seq = 0;  // source order among equal (t, kind)
  // payload
  const std::string* radio = nullptr;  // robot / static radio id
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double stamp_t = 0.0;  // header stamp (mission time; differs from t only for pre-window relays)
  std::size_t index = 0;  // scan / rss index; --keyed: a correction's index in KeyedPlan::plan.events
  std::size_t keyframe = 0;  // --keyed: a scan's keyframe index (KeyedPlan)
};

/// --keyed: the keyframes (every scan of a robot in the window) and the drift plan of them.
struct KeyedPlan {
  std::vector<std::size_t> scan_of;  // keyframe index -> scans.csv index
  propeml::DriftPlan plan;
};

struct TopicCount {
  std::size_t messages = 0;
  double first = std::numeric_limits<double>::infinity();
  double last = -std::numeric_limits<double>::infinity();
  void add(double t) {
    ++messages;
    first = std::min(first, t);
    last = std::max(last, t);
  }
};

std::string buildParams(const propeml::Mission& m, const Options& o, const std::string& map_frame, double offset,
                        double t0, double t1) {
  std::ostringstream y;
  y << "# generated by mission_to_bag from " << oneLine(o.mission_dir) << "\n";
  y << "# mission '" << oneLine(m.name) << "', events in mission time [" << fmt(t0, 3) << ", " << fmt(t1, 3)
    << "] s\n";
  y << "# bag / ROS time = mission time + time_offset_s (the node logs ROS time)\n";
  y << "# time_offset_s: " << yamlFloat(offset) << "\n";
  y << "map_frame: " << yamlString(map_frame) << "\n";
  y << "sampling:\n  noise_floor_dbm: " << yamlFloat(m.noise_floor_dbm) << "\n";
  y << "features:\n  carrier_frequency_hz: " << yamlFloat(m.carrier_frequency_hz) << "\n";
  y << "robots:";
  bool any = false;
  for (const propeml::Radio& r : m.radios) {
    if (r.kind != propeml::RadioKind::kRobot) continue;
    any = true;
    y << "\n  - id: " << yamlString(r.id) << "\n";
    y << "    radio_id: " << yamlString(r.id) << "\n";
    y << "    tx_power_dbm: " << yamlFloat(r.tx_power_dbm) << "\n";
    if (o.keyed) {
      y << "    pose_source: keyframes\n";
      y << "    antenna_offset_m: [0.0, 0.0, 0.0]\n";
      y << "    cloud_topics: []\n";
      y << "    keyed_scan_topic: " << yamlString(r.id + "/keyed_scans") << "\n";
      y << "    pose_graph_topic: " << yamlString(r.id + "/pose_graph");
    } else {
      y << "    pose_source: tf\n";
      y << "    frame: " << yamlString(r.id + "/base_link") << "\n";
      y << "    antenna_offset_m: [0.0, 0.0, 0.0]\n";
      y << "    cloud_topics: [" << yamlString(r.id + "/points") << "]";
    }
  }
  y << (any ? "\n" : " []\n");
  if (o.keyed) {
    y << "# the node subscribes to rss, relays, <robot>/keyed_scans and <robot>/pose_graph (relative names):\n"
         "# in the root namespace they are this bag's topics\n";
  } else {
    y << "# the node subscribes to rss, relays and <robot>/points (relative names): in the root namespace\n"
         "# they are this bag's /rss, /relays and /<robot>/points\n";
  }
  return y.str();
}

/// The mission directory, loaded (its warnings printed) and checked: the
/// map frame and every robot id must make valid ROS names.
propeml::Mission loadCheckedMission(const Options& o, propeml::LoadReport& report) {
  struct stat st {};
  if (::stat(o.mission_dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    throw Fatal{"mission directory '" + o.mission_dir + "' does not exist or is not a directory"};
  }
  auto loaded = propeml::loadMission(o.mission_dir, &report);
  for (const std::string& w : report.warnings) std::cerr << "mission_to_bag: warning: " << w << "\n";
  if (!loaded) throw Fatal{"cannot load mission '" + o.mission_dir + "': " + loaded.error()};
  return std::move(loaded.value());
}

/// The map frame (--map-frame, else the mission's frame_id, else "map"),
/// checked with the robot ids.
std::string checkedMapFrame(const Options& o, const propeml::Mission& m) {
  const std::string map_frame = !o.map_frame.empty() ? o.map_frame : (m.frame_id.empty() ? "map" : m.frame_id);
  if (!validFrame(map_frame)) {
    throw Fatal{"the mission's frame_id '" + map_frame + "' is not a tf2 frame id: pass --map-frame"};
  }
  for (const propeml::Radio& r : m.radios) {
    if (r.kind == propeml::RadioKind::kRobot && !validNameComponent(r.id)) {
      throw Fatal{"robot id '" + r.id + "' cannot be part of a ROS name (topic /<robot>/points, frame <robot>/base_link): "
                  "it must start with a letter and hold only [A-Za-z0-9_]"};
    }
  }
  return map_frame;
}

/// The events' window in mission time and the offset to bag time.
struct Window {
  double start = 0.0;  // the mission's start
  double t0 = 0.0, t1 = 0.0;  // the window, closed
  double offset = 0.0;  // bag time = mission time + offset
  bool contains(double t) const { return t >= t0 && t <= t1; }
};

/// The window of --start-s and --duration-s (refused if it starts after the
/// mission ends; it ends at the mission end at the latest).
Window eventWindow(const Options& o, const propeml::Mission& m) {
  Window w;
  w.start = m.startTime();
  w.t0 = w.start + o.start_s;
  if (w.t0 > m.endTime()) {
    usageError("--start-s " + fmt(o.start_s, 3) + ": the mission '" + m.name + "' lasts " +
               fmt(m.endTime() - w.start, 3) + " s (mission time [" + fmt(w.start, 3) + ", " + fmt(m.endTime(), 3) +
               "] s)");
  }
  // no event lies after the mission end: a longer window ends there
  w.t1 = o.duration_s ? std::min(w.t0 + *o.duration_s, m.endTime()) : m.endTime();
  w.offset = timeOffset(w.start);
  constexpr double kMaxRosTime = double(std::numeric_limits<uint32_t>::max()) - 1.0;
  if (m.endTime() + w.offset > kMaxRosTime) {
    throw Fatal{"mission times up to " + fmt(m.endTime(), 3) + " s do not fit ROS time (< 2^32 s)"};
  }
  return w;
}

/// What was written and skipped, for the summary.
struct Tally {
  std::map<std::string, TopicCount> counts;
  std::size_t lidar_tfs = 0, base_tfs = 0, points = 0, nonfinite_clouds = 0;
  std::size_t scans_skipped = 0;  // bad robot name, unreadable PCD
  std::size_t scan_base_tfs = 0;  // base_link transforms at scan stamps without a pose row
  std::size_t outlier_rows = 0;   // static-radio rows that are outliers
};

/// The events of the window, in the order they are collected (the source
/// order among equal times and kinds).
class EventCollector {
 public:
  EventCollector(const propeml::Mission& m, const Window& w, const propeml::RadioTracks& tracks,
                 const std::map<std::string, LidarOffset>& lidar_offsets, Tally& tally, KeyedPlan* keyed = nullptr,
                 const std::vector<propeml::OutOfRange>* out_of_range = nullptr,
                 const propeml::DriftParams* drift = nullptr, bool no_corrections = false)
      : m_(m), w_(w), tracks_(tracks), lidar_offsets_(lidar_offsets), tally_(tally), keyed_(keyed),
        out_of_range_(out_of_range), drift_(drift), no_corrections_(no_corrections) {}

  /// Every event, sorted by time, then kind, then source order.
  std::vector<Event> collect() {
    staticRadios();
    if (keyed_) {
      keyedEvents();
    } else {
      robotPoses();
      scans();
      rss();
    }
    std::sort(events_.begin(), events_.end(), [](const Event& a, const Event& b) {
      if (a.t != b.t) return a.t < b.t;
      if (a.kind != b.kind) return a.kind < b.kind;
      return a.seq < b.seq;
    });
    return std::move(events_);
  }

 private:
  void addRadioEvent(double t, double stamp_t, Event::Kind kind, const std::string& radio,
                     const Eigen::Vector3d& position) {
    Event e;
    e.t = t;
    e.stamp_t = stamp_t;
    e.kind = kind;
    e.seq = seq_++;
    e.radio = &radio;
    e.position = position;
    events_.push_back(e);
  }
  void addIndexEvent(double t, Event::Kind kind, std::size_t index) {
    Event e;
    e.t = e.stamp_t = t;
    e.kind = kind;
    e.seq = seq_++;
    e.index = index;
    events_.push_back(e);
  }

  /// FRAME -> <robot>/base_link at every pose row of a robot.
  void robotPoses() {
    for (const propeml::Radio& r : m_.radios) {
      if (r.kind != propeml::RadioKind::kRobot) continue;
      auto it = m_.poses.find(r.id);
      if (it == m_.poses.end()) continue;
      for (const propeml::PoseSample& p : it->second) {
        if (!w_.contains(p.t_s)) continue;
        addRadioEvent(p.t_s, p.t_s, Event::kRobotTf, r.id, p.position);
        pose_row_times_[r.id].insert(p.t_s);
      }
    }
  }

  /// The announcements of the bases and relays: where one is at the window
  /// start if put down before it, then wherever it moved to.
  void staticRadios() {
    for (const propeml::Radio& r : m_.radios) {
      if (!r.isStatic()) continue;
      auto it = m_.poses.find(r.id);
      if (it == m_.poses.end()) continue;
      std::optional<Eigen::Vector3d> announced;
      // put down before the window: announce where it is at the window start
      const propeml::PoseSample* before = nullptr;
      for (const propeml::PoseSample& p : it->second) {
        if (p.t_s < w_.t0) before = &p;
      }
      if (before) {
        const propeml::RadioPosition pos = tracks_.at(r.id, before->t_s);
        if (pos.known()) {
          addRadioEvent(w_.t0, before->t_s, Event::kRelay, r.id, pos.position);
          announced = pos.position;
        }
      }
      for (const propeml::PoseSample& p : it->second) {
        if (!w_.contains(p.t_s)) continue;
        const propeml::RadioPosition pos = tracks_.at(r.id, p.t_s);
        if (pos.status == propeml::RadioPosition::Status::kOutlier) {
          ++tally_.outlier_rows;
          continue;
        }
        if (!pos.known()) continue;
        if (announced && (pos.position - *announced).norm() <= kRelayMoved_m) continue;
        addRadioEvent(p.t_s, p.t_s, Event::kRelay, r.id, pos.position);
        announced = pos.position;
      }
    }
  }

  /// Every scan of a robot with a valid name, with a base_link transform at
  /// its stamp if its robot has no pose row there.
  void scans() {
    std::set<std::string> scan_robots_warned;
    for (std::size_t i = 0; i < m_.scans.size(); ++i) {
      if (!w_.contains(m_.scans[i].t_s)) continue;
      const std::string& robot = m_.scans[i].robot_id;
      if (!validNameComponent(robot)) {
        std::cerr << "mission_to_bag: warning: scans.csv:" << m_.scans[i].line << ": robot_id '" << robot
                  << "' cannot be part of a ROS name: scan skipped\n";
        ++tally_.scans_skipped;
        continue;
      }
      const propeml::Radio* radio = m_.radio(robot);
      if ((!radio || radio->kind != propeml::RadioKind::kRobot) && scan_robots_warned.insert(robot).second) {
        std::cerr << "mission_to_bag: warning: scans of '" << robot << "', which is no robot of radios.csv: its clouds "
                  << "are written to /" << robot << "/points but the params yaml does not list it\n";
      }
      // a base_link transform at the scan's own stamp: tf2 then returns the
      // exact origin there, not one interpolated between pose rows
      auto lo = lidar_offsets_.find(robot);
      if (lo != lidar_offsets_.end() && pose_row_times_[robot].insert(m_.scans[i].t_s).second) {
        addRadioEvent(m_.scans[i].t_s, m_.scans[i].t_s, Event::kRobotTf, robot, m_.scans[i].origin - lo->second.offset);
        ++tally_.scan_base_tfs;
      }
      addIndexEvent(m_.scans[i].t_s, Event::kScan, i);
    }
  }

  /// Every rss.csv row.
  void rss() {
    for (std::size_t i = 0; i < m_.rss.size(); ++i) {
      if (w_.contains(m_.rss[i].t_s)) addIndexEvent(m_.rss[i].t_s, Event::kRss, i);
    }
  }

  /// --keyed: every scan of a robot a keyframe, its rss rows and the
  /// corrections, at their delivery times (planDrift).
  void keyedEvents() {
    std::vector<std::size_t> idx;
    for (std::size_t i = 0; i < m_.scans.size(); ++i) {
      const propeml::Radio* radio = m_.radio(m_.scans[i].robot_id);
      if (!w_.contains(m_.scans[i].t_s)) continue;
      if (!radio || radio->kind != propeml::RadioKind::kRobot) {
        std::cerr << "mission_to_bag: warning: scans.csv:" << m_.scans[i].line << ": robot_id '"
                  << m_.scans[i].robot_id << "' is no robot of radios.csv: scan skipped (--keyed)\n";
        ++tally_.scans_skipped;
        continue;
      }
      idx.push_back(i);
    }
    // each robot's keyframes in time order (planDrift's input order)
    std::stable_sort(idx.begin(), idx.end(), [this](std::size_t a, std::size_t b) {
      return m_.scans[a].t_s < m_.scans[b].t_s;
    });
    std::vector<propeml::TrueKeyframe> keyframes;
    for (const std::size_t i : idx) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() = m_.scans[i].origin;
      keyframes.push_back({m_.scans[i].robot_id, m_.scans[i].t_s, T});
      keyed_->scan_of.push_back(i);
    }
    std::vector<propeml::PlannedReport> reports;
    std::vector<std::size_t> rss_of;
    for (std::size_t i = 0; i < m_.rss.size(); ++i) {
      if (!w_.contains(m_.rss[i].t_s)) continue;
      propeml::PlannedReport r{m_.rss[i].t_s, {}};
      for (const std::string* id : {&m_.rss[i].tx_id, &m_.rss[i].rx_id}) {
        const propeml::Radio* radio = m_.radio(*id);
        if (radio && radio->kind == propeml::RadioKind::kRobot) r.robots.push_back(*id);
      }
      reports.push_back(r);
      rss_of.push_back(i);
    }
    std::vector<propeml::OutOfRange> windows = *out_of_range_;
    for (propeml::OutOfRange& w : windows) {
      w.start_s += w_.start;
      w.end_s += w_.start;
    }
    keyed_->plan = propeml::planDrift(keyframes, reports, *drift_, windows);
    const auto& events = keyed_->plan.events;
    for (std::size_t k = 0; k < events.size(); ++k) {
      const propeml::DriftEvent& d = events[k];
      Event e;
      e.t = d.deliver_s;
      e.stamp_t = d.stamp_s;
      e.seq = seq_++;
      switch (d.kind) {
        case propeml::DriftEvent::Kind::kKeyframe:
          e.kind = Event::kScan;
          e.keyframe = d.index;
          e.index = keyed_->scan_of[d.index];
          break;
        case propeml::DriftEvent::Kind::kReport:
          e.kind = Event::kRss;
          e.index = rss_of[d.index];
          break;
        case propeml::DriftEvent::Kind::kCorrection:
          if (no_corrections_) continue;
          e.kind = Event::kCorrection;
          e.index = k;
          e.t += kCorrectionDelay_s;  // the back end's optimisation; its keyframe's scan is in by then
          break;
      }
      events_.push_back(e);
    }
  }

  const propeml::Mission& m_;
  const Window& w_;
  const propeml::RadioTracks& tracks_;
  const std::map<std::string, LidarOffset>& lidar_offsets_;
  Tally& tally_;
  KeyedPlan* keyed_;
  const std::vector<propeml::OutOfRange>* out_of_range_;
  const propeml::DriftParams* drift_;
  bool no_corrections_;
  std::vector<Event> events_;
  std::size_t seq_ = 0;
  std::map<std::string, std::set<double>> pose_row_times_;  // robot -> times with a base_link transform
};

/// Writes the events into an open bag, counting them in `tally`.
class BagWriter {
 public:
  BagWriter(rosbag::Bag& bag, const Options& o, const propeml::Mission& m, const std::string& map_frame,
            const Window& w, Tally& tally, const KeyedPlan* keyed = nullptr)
      : bag_(bag), o_(o), m_(m), map_frame_(map_frame), w_(w), tally_(tally), keyed_(keyed) {}

  /// One latched message (as a robot's static_transform_publisher): rosbag
  /// play publishes it latched, so a node started later gets it too.
  void tfStatic(const std::map<std::string, LidarOffset>& lidar_offsets) {
    const ros::Time bt = bagTime(w_.t0, w_.offset);
    tf2_msgs::TFMessage msg;
    for (const auto& [robot, lo] : lidar_offsets) {
      msg.transforms.push_back(transform(bt, robot + "/base_link", robot + "/lidar", lo.offset));
    }
    auto header = boost::make_shared<ros::M_string>();
    (*header)["callerid"] = "/mission_to_bag";
    (*header)["latching"] = "1";
    (*header)["type"] = ros::message_traits::datatype(msg);
    (*header)["md5sum"] = ros::message_traits::md5sum(msg);
    (*header)["message_definition"] = ros::message_traits::definition(msg);
    bag_.write("/tf_static", bt, msg, header);
    tally_.counts["/tf_static"].add(w_.t0);
  }

  void event(const Event& e) {
    const ros::Time bt = bagTime(e.t, w_.offset);
    switch (e.kind) {
      case Event::kRobotTf: {
        tf2_msgs::TFMessage msg;
        msg.transforms.push_back(transform(bt, map_frame_, *e.radio + "/base_link", e.position));
        bag_.write("/tf", bt, msg);
        tally_.counts["/tf"].add(e.t);
        ++tally_.base_tfs;
        break;
      }
      case Event::kRelay: relay(e, bt); break;
      case Event::kScan: keyed_ ? keyedScan(e, bt) : scan(e, bt); break;
      case Event::kCorrection: correction(e, bt); break;
      case Event::kRss: {
        const propeml::RssRecord& r = m_.rss[e.index];
        propeml::RssMeasurement msg;
        msg.header.stamp = bagTime(e.stamp_t, w_.offset);  // (--keyed: a late one keeps its stamp)
        msg.tx_id = r.tx_id;
        msg.rx_id = r.rx_id;
        msg.rss_dbm = static_cast<float>(r.rss_dbm);
        msg.noise_dbm = std::numeric_limits<float>::quiet_NaN();
        bag_.write("/rss", bt, msg);
        tally_.counts["/rss"].add(e.t);
        break;
      }
    }
  }

 private:
  void relay(const Event& e, const ros::Time& bt) {
    const propeml::Radio* r = m_.radio(*e.radio);
    propeml::RelayAnnouncement msg;
    msg.header.stamp = bagTime(e.stamp_t, w_.offset);
    msg.header.frame_id = map_frame_;
    msg.radio_id = *e.radio;
    msg.kind = r->kind == propeml::RadioKind::kBase ? propeml::RelayAnnouncement::BASE
                                                    : propeml::RelayAnnouncement::RELAY;
    msg.position.x = e.position.x();
    msg.position.y = e.position.y();
    msg.position.z = e.position.z();
    msg.tx_power_dbm = static_cast<float>(r->tx_power_dbm);
    bag_.write("/relays", bt, msg);
    tally_.counts["/relays"].add(e.t);
  }

  /// The scan's PCD; an error is warned about and counted as a skipped scan.
  auto loadScan(const propeml::ScanRecord& s) -> decltype(propeml::loadPcd(s.path)) {
    auto pcd = propeml::loadPcd(s.path);
    if (!pcd) {
      std::cerr << "mission_to_bag: warning: scans.csv:" << s.line << ": scan skipped: " << pcd.error() << "\n";
      ++tally_.scans_skipped;
    }
    return pcd;
  }

  /// The scan's cloud (skipped with a warning if its PCD cannot be read),
  /// after FRAME -> <robot>/lidar with --per-scan-lidar-tf.
  void scan(const Event& e, const ros::Time& bt) {
    const propeml::ScanRecord& s = m_.scans[e.index];
    auto pcd = loadScan(s);
    if (!pcd) return;
    const std::string lidar = s.robot_id + "/lidar";
    if (o_.per_scan_lidar_tf) {
      tf2_msgs::TFMessage tf;
      tf.transforms.push_back(transform(bt, map_frame_, lidar, s.origin));
      bag_.write("/tf", bt, tf);
      tally_.counts["/tf"].add(e.t);
      ++tally_.lidar_tfs;
    }
    const sensor_msgs::PointCloud2 cloud = cloudMessage(pcd.value(), s.origin, bt, lidar);
    if (!cloud.is_dense) ++tally_.nonfinite_clouds;
    tally_.points += pcd.value().size();
    const std::string topic = "/" + s.robot_id + "/points";
    bag_.write(topic, bt, cloud);
    tally_.counts[topic].add(e.t);
  }

  /// --keyed: the scan as a keyed scan at its keyframe's drifted pose.
  void keyedScan(const Event& e, const ros::Time& bt) {
    const propeml::ScanRecord& s = m_.scans[e.index];
    auto pcd = loadScan(s);
    if (!pcd) return;
    const ros::Time stamp = bagTime(e.stamp_t, w_.offset);
    propeml::KeyedScan msg;
    msg.header.stamp = stamp;
    msg.header.frame_id = map_frame_;
    msg.robot_id = s.robot_id;
    msg.key = e.index;
    msg.pose = propeml::toPoseMsg(keyed_->plan.drifted[e.keyframe]);
    msg.cloud = cloudMessage(pcd.value(), s.origin, stamp, s.robot_id + "/keyframe");
    if (!msg.cloud.is_dense) ++tally_.nonfinite_clouds;
    tally_.points += pcd.value().size();
    const std::string topic = "/" + s.robot_id + "/keyed_scans";
    bag_.write(topic, bt, msg);
    tally_.counts[topic].add(e.t);
  }

  /// --keyed: a loop closure's corrected poses (the true ones).
  void correction(const Event& e, const ros::Time& bt) {
    const propeml::DriftEvent& d = keyed_->plan.events[e.index];
    propeml::PoseGraphUpdate msg;
    msg.header.stamp = bagTime(e.stamp_t, w_.offset);
    msg.header.frame_id = map_frame_;
    msg.robot_id = d.robot;
    for (const std::size_t k : d.keyframes) {
      const std::size_t scan = keyed_->scan_of[k];
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() = m_.scans[scan].origin;
      msg.keys.push_back(scan);
      msg.poses.push_back(propeml::toPoseMsg(T));
    }
    const std::string topic = "/" + d.robot + "/pose_graph";
    bag_.write(topic, bt, msg);
    tally_.counts[topic].add(e.t);
  }

  rosbag::Bag& bag_;
  const Options& o_;
  const propeml::Mission& m_;
  const std::string& map_frame_;
  const Window& w_;
  Tally& tally_;
  const KeyedPlan* keyed_;
};

/// Files removed when it goes out of scope (the temporary outputs).
struct Cleanup {
  std::vector<std::string> files;
  ~Cleanup() {
    for (const auto& f : files) std::remove(f.c_str());
  }
};

/// The bag and (--params) the params yaml, both written to temporary files
/// and renamed at the end.
void writeOutputs(const Options& o, const propeml::Mission& m, const std::string& map_frame, const Window& w,
                  const std::map<std::string, LidarOffset>& lidar_offsets, const std::vector<Event>& events,
                  Tally& tally, const KeyedPlan* keyed) {
  const std::string bag_tmp = tmpName(o.bag_path);
  const std::string params_tmp = o.params_path.empty() ? std::string() : tmpName(o.params_path);
  Cleanup cleanup;
  if (!o.params_path.empty()) {
    cleanup.files.push_back(params_tmp);
    std::ofstream f(params_tmp, std::ios::out | std::ios::trunc);
    if (!f) throw Fatal{"cannot write the params file '" + o.params_path + "' (" + std::strerror(errno) + ")"};
    f << buildParams(m, o, map_frame, w.offset, w.t0, w.t1);
    f.close();
    if (!f) throw Fatal{"cannot write the params file '" + o.params_path + "'"};
  }
  {
    rosbag::Bag bag;
    cleanup.files.push_back(bag_tmp);
    try {
      bag.open(bag_tmp, rosbag::bagmode::Write);
    } catch (const rosbag::BagException& e) {
      throw Fatal{"cannot write the bag '" + o.bag_path + "': " + e.what()};
    }
    try {
      BagWriter writer(bag, o, m, map_frame, w, tally, keyed);
      if (!events.empty() && !lidar_offsets.empty()) writer.tfStatic(lidar_offsets);
      for (const Event& e : events) writer.event(e);
      bag.close();
    } catch (const rosbag::BagException& e) {
      throw Fatal{"writing the bag '" + o.bag_path + "' failed: " + e.what()};
    }
  }
  if (std::rename(bag_tmp.c_str(), o.bag_path.c_str()) != 0) {
    throw Fatal{"cannot write the bag '" + o.bag_path + "' (rename: " + std::strerror(errno) + ")"};
  }
  cleanup.files.erase(std::find(cleanup.files.begin(), cleanup.files.end(), bag_tmp));
  if (!o.params_path.empty()) {
    if (std::rename(params_tmp.c_str(), o.params_path.c_str()) != 0) {
      throw Fatal{"cannot write the params file '" + o.params_path + "' (rename: " + std::strerror(errno) + ")"};
    }
    cleanup.files.clear();
  }
}

/// The message count of every topic, with what the /tf ones are.
void printTopicCounts(const Options& o, const Tally& tally) {
  for (const auto& [topic, c] : tally.counts) {
    std::cout << "    " << std::left << std::setw(20) << topic << std::right << std::setw(7) << c.messages;
    if (topic == "/tf") {
      std::cout << "  (" << tally.base_tfs << " <robot>/base_link";
      if (tally.scan_base_tfs > 0) {
        std::cout << ", " << tally.scan_base_tfs << " of them at scan stamps without a pose row";
      }
      if (o.per_scan_lidar_tf) std::cout << "; " << tally.lidar_tfs << " <robot>/lidar";
      std::cout << ")";
    }
    std::cout << "\n";
  }
}

/// The summary on stdout (and a warning on stderr for an empty bag).
void printSummary(const Options& o, const propeml::Mission& m, const std::string& map_frame, const Window& w,
                  const std::map<std::string, LidarOffset>& lidar_offsets, const Tally& tally,
                  const propeml::LoadReport& report, double wall_s) {
  double first = std::numeric_limits<double>::infinity(), last = -first;
  std::size_t total = 0;
  for (const auto& [topic, c] : tally.counts) {
    first = std::min(first, c.first);
    last = std::max(last, c.last);
    total += c.messages;
  }
  struct stat bst {};
  const double bag_mb = ::stat(o.bag_path.c_str(), &bst) == 0 ? double(bst.st_size) / 1e6 : 0.0;
  std::cout << "mission_to_bag: " << m.name << " (" << o.mission_dir << ") -> " << o.bag_path << "\n";
  std::cout << "  mission time:  [" << fmt(m.startTime(), 3) << ", " << fmt(m.endTime(), 3) << "] s, window ["
            << fmt(w.t0, 3) << ", " << fmt(w.t1, 3) << "] s\n";
  std::cout << "  time offset:   bag time = mission time + " << fmt(w.offset, 1) << " s\n";
  if (total > 0) {
    std::cout << "  bag time:      [" << fmt(first + w.offset, 3) << ", " << fmt(last + w.offset, 3)
              << "] s (mission [" << fmt(first, 3) << ", " << fmt(last, 3) << "] s)\n";
  } else {
    std::cout << "  bag time:      no message in the window\n";
    std::cerr << "mission_to_bag: warning: no event of the mission lies in the window [" << fmt(w.t0, 3) << ", "
              << fmt(w.t1, 3) << "] s: the bag is empty\n";
  }
  std::cout << "  map frame:     " << map_frame << "\n";
  if (o.per_scan_lidar_tf) {
    std::cout << "  lidar:         " << map_frame << " -> <robot>/lidar on /tf at every scan (--per-scan-lidar-tf)\n";
  }
  for (const auto& [robot, lo] : lidar_offsets) {
    std::cout << "  lidar offset:  " << robot << "/base_link -> " << robot << "/lidar (" << fmt(lo.offset.x(), 4) << ", "
              << fmt(lo.offset.y(), 4) << ", " << fmt(lo.offset.z(), 4) << ") m from " << lo.scans << " scans, spread "
              << fmt(lo.spread_m * 1000.0, 3) << " mm\n";
  }
  std::cout << "  messages:      " << total << "\n";
  printTopicCounts(o, tally);
  std::cout << "  points:        " << tally.points << " (" << tally.nonfinite_clouds
            << " clouds with non-finite points)\n";
  std::cout << "  skipped:       " << tally.scans_skipped << " scans (PCD unreadable or bad robot id), "
            << tally.outlier_rows << " static-radio outlier rows, " << report.skipped_rows << " mission rows at load\n";
  std::cout << "  bag size:      " << fmt(bag_mb, 2) << " MB, " << fmt(wall_s, 2) << " s\n";
  if (!o.params_path.empty()) std::cout << "  params:        " << o.params_path << "\n";
}

int run(int argc, char** argv) {
  const auto wall0 = std::chrono::steady_clock::now();
  const Options o = parseArgs(argc, argv);
  ros::Time::init();  // (only ros::Time(sec) conversions are used; no node, no roscore)
  propeml::LoadReport report;
  const propeml::Mission m = loadCheckedMission(o, report);
  const std::string map_frame = checkedMapFrame(o, m);
  const Window w = eventWindow(o, m);
  // The same interpolation and outlier rules as the replay (RadioTracks itself).
  const propeml::RadioTracks tracks(m, propeml::TrackParams{});
  std::map<std::string, LidarOffset> lidar_offsets;  // empty with --per-scan-lidar-tf or --keyed
  if (!o.per_scan_lidar_tf && !o.keyed) lidar_offsets = estimateLidarOffsets(m, tracks);
  Tally tally;
  KeyedPlan keyed;
  const std::vector<Event> events =
      EventCollector(m, w, tracks, lidar_offsets, tally, o.keyed ? &keyed : nullptr, &o.out_of_range, &o.drift,
                     o.no_corrections)
          .collect();
  writeOutputs(o, m, map_frame, w, lidar_offsets, events, tally, o.keyed ? &keyed : nullptr);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  printSummary(o, m, map_frame, w, lidar_offsets, tally, report, wall_s);
  if (o.keyed) {
    std::cout << "  keyed:         " << keyed.scan_of.size() << " keyframes (" << keyed.plan.late_keyframes
              << " late), " << (o.no_corrections ? 0 : keyed.plan.corrections) << " corrections, " << keyed.plan.late_reports
              << " late RSS reports; drift " << fmt(100.0 * o.drift.scale_error, 2) << " % of distance, yaw walk "
              << fmt(o.drift.yaw_walk_deg_per_sqrt_m, 2) << " deg/sqrt(m), seed " << o.drift.seed << "\n";
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const Fatal& f) {
    std::cerr << "mission_to_bag: " << f.message << "\n";
  } catch (const std::exception& e) {
    std::cerr << "mission_to_bag: error: " << e.what() << "\n";
  } catch (...) {
    std::cerr << "mission_to_bag: unknown error\n";
  }
  return 2;
}
