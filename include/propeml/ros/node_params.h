#pragma once
/// @file node_params.h
/// Every parameter of propeml_node: the core Params structs plus the ROS
/// wiring (frames, topics, robots, static radios). ROS-free: filled by
/// params_loader.h from the parameter server, validated here. Defaults are
/// the struct defaults; config/propeml.yaml documents every key.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "propeml/common/param_table.h"
#include "propeml/features/link_features.h"
#include "propeml/io/mission.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/map/scan_store.h"
#include "propeml/learning/online_learner.h"
#include "propeml/decisions/radio_graph.h"
#include "propeml/decisions/relay_planning.h"
#include "propeml/learning/replay.h"
#include "propeml/ros/diagnostics.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/draw/top_view.h"

namespace propeml {

/// How the node learns where a robot is.
enum class PoseSource {
  kTf,        ///< tf2: map_frame -> frame
  kPose,      ///< geometry_msgs/PoseStamped on pose_topic (map frame)
  kOdometry,  ///< nav_msgs/Odometry on pose_topic (pose in the map frame)
  /// its keyframes (keyed_scan_topic, corrected by pose_graph_topic):
  /// KeyframeTracks, interpolated between the keyframes around a report,
  /// moved by every correction
  kKeyframes,
};

/// One robot: its radio, its pose source and its LiDAR topics.
struct RobotParams {
  std::string id;        ///< robots[i].id, required, unique
  std::string radio_id;  ///< the id its RSS reports use (default: id)
  double tx_power_dbm = 20.0;  ///< [-30, 40] dBm
  PoseSource pose_source = PoseSource::kTf;
  /// tf: the robot's frame (its pose is map_frame -> frame); pose/odometry:
  /// the frame the pose describes (clouds in another frame are related to it
  /// by a static tf). Default "<id>/base_link".
  std::string frame;
  /// pose: geometry_msgs/PoseStamped, odometry: nav_msgs/Odometry; a
  /// relative name (remap it in the launch file). Default "<id>/pose" or
  /// "<id>/odom"; unused for tf robots.
  std::string pose_topic;
  Eigen::Vector3d antenna_offset_m = Eigen::Vector3d::Zero();  ///< antenna in `frame` [m]
  /// sensor_msgs/PointCloud2 topics of this robot's LiDARs: relative names
  /// (remap them in the launch file). Default ["<id>/points"].
  std::vector<std::string> cloud_topics;
  /// propeml/KeyedScan topic of this robot's SLAM (keyframe scans with their
  /// poses: no tf needed); a relative name, "" (default): none.
  std::string keyed_scan_topic;
  /// propeml/PoseGraphUpdate topic of this robot's SLAM back end (corrected
  /// keyframe poses); a relative name, "" (default): none.
  std::string pose_graph_topic;
};

/// A static radio known from the start (a base station, a relay placed before the run).
struct StaticRadioParams {
  std::string id;
  RadioKind kind = RadioKind::kBase;  ///< "base" or "relay"
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  ///< antenna, map frame [m]
  double tx_power_dbm = 20.0;  ///< [-30, 40] dBm
};

/// Key "sampling": the node's own key beside ReplayParams' (the replay reads
/// the noise floor from the mission file).
struct NodeSamplingParams {
  double noise_floor_dbm = -94.0;  ///< RSS of an augmented sample [dBm], [-200, 0]
  /// Keyframe robots (pose_source keyframes): a report is placed between the
  /// keyframes before and after it if they are at most this far apart [s]
  /// (else held at the nearest within max_pose_gap_s), and waits at most
  /// this long past its stamp for the keyframe after it. (0, 600].
  double max_keyframe_gap_s = 10.0;
};

/// Key "on_shutdown": written when the node shuts down ("" : not written).
struct ShutdownParams {
  std::string models_directory;  ///< the learned models
  std::string top_view_png;      ///< the last signal map as a PNG top view
  std::string signal_map_csv;    ///< ... as CSV
};

/// Every key of the node. Its own scalar keys (map_frame, transform_timeout_s,
/// ...) have a parameter table like every core struct (paramTable<NodeParams>,
/// node_params.cpp), as have NodeSamplingParams and ShutdownParams; the
/// robots and static radios are lists, checked by validate().
struct NodeParams {
  std::string map_frame = "map";  ///< REP-105 map frame: every position is in it
  MapParams map;
  FeatureParams features;
  ReplayParams sampling;          ///< key "sampling": the 1 s rule and augmentation
  NodeSamplingParams sampling_node;  ///< key "sampling" too: noise_floor_dbm
  LearningParams learning;
  SignalMapParams signal_map;
  TopViewParams top_view;
  /// Key "radio_graph"; its connectivity_threshold_dbm is no key: the node
  /// sets it to signal_map.connectivity_threshold_dbm.
  RadioGraphParams radio_graph;
  /// Key "planning" (paths through the explored space); its resolution_m is
  /// no key: the node sets it to signal_map.resolution_m.
  CellGraphParams planning;
  RelayAdviceParams relay_advice;  ///< key "relay_advice" (also p_min of ~nearest_connected)
  std::vector<RobotParams> robots;
  std::vector<StaticRadioParams> static_radios;
  /// A cloud waits at most this long [s] for its transform / pose at its
  /// stamp, then it is dropped (counted, warned). (0, 10].
  double transform_timeout_s = 0.5;
  /// Clouds waiting to be integrated; when full the oldest is dropped (counted). [1, 1000].
  int scan_queue_size = 10;
  /// Keyed scans and pose-graph updates waiting for the integration thread
  /// (a burst of minutes of keyframes); when full the oldest keyed scan is
  /// dropped (counted). [1, 100000].
  int keyed_queue_size = 2000;
  /// A pose-graph update the integration thread takes waits this long [s] for
  /// more (a team's back end sends every robot's at once; a keyed scan queued
  /// ends the wait): they are rebuilt together, once. 0: no wait. [0, 10].
  double correction_batch_window_s = 0.05;
  /// Key "scan_store": the stored scans that pose-graph corrections move.
  ScanStoreParams scan_store;
  /// tf robots: their pose is sampled from tf at this rate [Hz] for the radio tracks. [1, 200].
  double pose_sample_hz = 20.0;
  /// Queries (services) with an end farther than this [m] outside the box of
  /// the known voxels are refused (a typo in a coordinate, a wrong frame);
  /// no check while the map is empty. [0, 1e5].
  double query_margin_m = 100.0;
  ShutdownParams on_shutdown;  ///< key "on_shutdown"
  /// ~status is published at this rate [Hz]. [0.1, 100].
  double status_hz = 1.0;
  DiagnosticsParams diagnostics;  ///< key "diagnostics": thresholds of the /diagnostics levels

  /// Throws ParamError naming the key (e.g. `robots[1].pose_topic`) and the value.
  void validate() const;
  /// True if a robot has a keyed scan or pose-graph topic: the node keeps its scans (ScanStore).
  bool keyedInputs() const;
};

const char* toString(PoseSource s);

template <>
const ParamTable<NodeParams>& paramTable<NodeParams>();
template <>
const ParamTable<NodeSamplingParams>& paramTable<NodeSamplingParams>();
template <>
const ParamTable<ShutdownParams>& paramTable<ShutdownParams>();

}  // namespace propeml
