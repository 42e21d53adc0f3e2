// Unit tests of the strict parameter loader (parseNodeParams) and of
// config/propeml.yaml against the NodeParams defaults. No roscore: the
// parameter trees are built by hand or converted from the yaml file by
// /usr/bin/python3 (PyYAML / rosparam) into XML-RPC, the form the parameter
// server hands to roscpp.
#include <gtest/gtest.h>
#include <xmlrpcpp/XmlRpcException.h>
#include <xmlrpcpp/XmlRpcValue.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "propeml/ros/params_loader.h"
#include "test_util.h"

namespace propeml {
namespace {

using XmlRpc::XmlRpcValue;

// ---------------------------------------------------------------------------
// Helpers

/// An empty mapping (TypeStruct with no member).
XmlRpcValue emptyStruct() {
  XmlRpcValue v;
  v.begin();  // turns an invalid value into an empty struct
  return v;
}

XmlRpcValue list(const std::vector<XmlRpcValue>& items) {
  XmlRpcValue v;
  v.setSize(int(items.size()));
  for (std::size_t i = 0; i < items.size(); ++i) v[int(i)] = items[i];
  return v;
}
XmlRpcValue dlist(std::initializer_list<double> xs) {
  std::vector<XmlRpcValue> items;
  for (double x : xs) items.emplace_back(x);
  return list(items);
}
XmlRpcValue slist(std::initializer_list<const char*> xs) {
  std::vector<XmlRpcValue> items;
  for (const char* x : xs) items.emplace_back(std::string(x));
  return list(items);
}
XmlRpcValue str(const char* s) { return XmlRpcValue(std::string(s)); }

XmlRpcValue robot(const char* id) {
  XmlRpcValue r;
  r["id"] = str(id);
  return r;
}
XmlRpcValue staticRadio(const char* id, double x, double y, double z) {
  XmlRpcValue r;
  r["id"] = str(id);
  r["position_m"] = dlist({x, y, z});
  return r;
}

/// The what() of the ParamError parseNodeParams throws, or a description of what happened instead.
std::string paramErrorOf(const XmlRpcValue& root) {
  try {
    parseNodeParams(root);
  } catch (const ParamError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("<not a ParamError: ") + e.what() + ">";
  } catch (const XmlRpc::XmlRpcException& e) {
    return "<XmlRpcException: " + e.getMessage() + ">";
  } catch (...) {
    return "<unknown exception>";
  }
  return "<no exception>";
}

/// Every field of `got` equals the one of `want`.
void expectSameParams(const NodeParams& got, const NodeParams& want) {
  // top level
  EXPECT_EQ(got.map_frame, want.map_frame);
  EXPECT_EQ(got.transform_timeout_s, want.transform_timeout_s);
  EXPECT_EQ(got.scan_queue_size, want.scan_queue_size);
  EXPECT_EQ(got.keyed_queue_size, want.keyed_queue_size);
  EXPECT_EQ(got.correction_batch_window_s, want.correction_batch_window_s);
  EXPECT_EQ(got.scan_store.max_memory_mb, want.scan_store.max_memory_mb);
  EXPECT_EQ(got.scan_store.point_quantum_m, want.scan_store.point_quantum_m);
  EXPECT_EQ(got.pose_sample_hz, want.pose_sample_hz);
  EXPECT_EQ(got.query_margin_m, want.query_margin_m);
  EXPECT_EQ(got.status_hz, want.status_hz);
  // diagnostics
  EXPECT_EQ(got.diagnostics.lag_warn_s, want.diagnostics.lag_warn_s);
  EXPECT_EQ(got.diagnostics.lag_error_s, want.diagnostics.lag_error_s);
  EXPECT_EQ(got.diagnostics.drop_warn_fraction, want.diagnostics.drop_warn_fraction);
  EXPECT_EQ(got.diagnostics.drop_error_fraction, want.diagnostics.drop_error_fraction);
  EXPECT_EQ(got.diagnostics.learning_warn_periods, want.diagnostics.learning_warn_periods);
  EXPECT_EQ(got.diagnostics.learning_error_periods, want.diagnostics.learning_error_periods);
  EXPECT_EQ(got.diagnostics.signal_map_warn_periods, want.diagnostics.signal_map_warn_periods);
  EXPECT_EQ(got.diagnostics.signal_map_error_periods, want.diagnostics.signal_map_error_periods);
  EXPECT_EQ(got.on_shutdown.models_directory, want.on_shutdown.models_directory);
  EXPECT_EQ(got.on_shutdown.top_view_png, want.on_shutdown.top_view_png);
  EXPECT_EQ(got.on_shutdown.signal_map_csv, want.on_shutdown.signal_map_csv);
  EXPECT_EQ(got.robots.size(), want.robots.size());
  EXPECT_EQ(got.static_radios.size(), want.static_radios.size());
  // map
  EXPECT_EQ(got.map.resolution_m, want.map.resolution_m);
  EXPECT_EQ(got.map.prob_hit, want.map.prob_hit);
  EXPECT_EQ(got.map.prob_miss, want.map.prob_miss);
  EXPECT_EQ(got.map.clamping_min, want.map.clamping_min);
  EXPECT_EQ(got.map.clamping_max, want.map.clamping_max);
  EXPECT_EQ(got.map.max_range_m, want.map.max_range_m);
  EXPECT_EQ(got.map.free_threshold, want.map.free_threshold);
  EXPECT_EQ(got.map.occupied_threshold, want.map.occupied_threshold);
  EXPECT_EQ(got.map.one_ray_per_end_voxel, want.map.one_ray_per_end_voxel);
  EXPECT_EQ(got.map.surface_planes, want.map.surface_planes);
  EXPECT_EQ(got.map.surface_max_thickness_m, want.map.surface_max_thickness_m);
  EXPECT_EQ(got.map.integration_threads, want.map.integration_threads);
  // features
  EXPECT_EQ(got.features.carrier_frequency_hz, want.features.carrier_frequency_hz);
  EXPECT_EQ(got.features.min_link_distance_m, want.features.min_link_distance_m);
  EXPECT_EQ(got.features.max_link_distance_m, want.features.max_link_distance_m);
  EXPECT_EQ(got.features.reflection_floor_db, want.features.reflection_floor_db);
  EXPECT_EQ(got.features.floor_search_m, want.features.floor_search_m);
  EXPECT_EQ(got.features.default_antenna_height_m, want.features.default_antenna_height_m);
  EXPECT_EQ(got.features.min_antenna_height_m, want.features.min_antenna_height_m);
  EXPECT_EQ(got.features.sweep_step_voxels, want.features.sweep_step_voxels);
  EXPECT_EQ(got.features.fresnel_search_factor, want.features.fresnel_search_factor);
  EXPECT_EQ(got.features.max_edge_search_m, want.features.max_edge_search_m);
  EXPECT_EQ(got.features.end_clearance_m, want.features.end_clearance_m);
  // sampling
  EXPECT_EQ(got.sampling.tracks.max_pose_gap_s, want.sampling.tracks.max_pose_gap_s);
  EXPECT_EQ(got.sampling.tracks.static_outlier_m, want.sampling.tracks.static_outlier_m);
  EXPECT_EQ(got.sampling.augment, want.sampling.augment);
  EXPECT_EQ(got.sampling.augment_silence_s, want.sampling.augment_silence_s);
  EXPECT_EQ(got.sampling.augment_period_s, want.sampling.augment_period_s);
  EXPECT_EQ(got.sampling_node.noise_floor_dbm, want.sampling_node.noise_floor_dbm);
  EXPECT_EQ(got.sampling_node.max_keyframe_gap_s, want.sampling_node.max_keyframe_gap_s);
  // learning
  EXPECT_EQ(got.learning.models_directory, want.learning.models_directory);
  EXPECT_EQ(got.learning.default_model, want.learning.default_model);
  EXPECT_EQ(got.learning.update_period_s, want.learning.update_period_s);
  EXPECT_EQ(got.learning.epochs, want.learning.epochs);
  EXPECT_EQ(got.learning.window_s, want.learning.window_s);
  EXPECT_EQ(got.learning.max_samples, want.learning.max_samples);
  EXPECT_EQ(got.learning.threads, want.learning.threads);
  EXPECT_EQ(got.learning.mlp.hidden, want.learning.mlp.hidden);
  EXPECT_EQ(got.learning.mlp.layers, want.learning.mlp.layers);
  EXPECT_EQ(got.learning.mlp.learning_rate, want.learning.mlp.learning_rate);
  EXPECT_EQ(got.learning.mlp.beta1, want.learning.mlp.beta1);
  EXPECT_EQ(got.learning.mlp.beta2, want.learning.mlp.beta2);
  EXPECT_EQ(got.learning.mlp.epsilon, want.learning.mlp.epsilon);
  EXPECT_EQ(got.learning.mlp.batch_size, want.learning.mlp.batch_size);
  EXPECT_EQ(got.learning.mlp.max_epochs, want.learning.mlp.max_epochs);
  EXPECT_EQ(got.learning.mlp.validation_fraction, want.learning.mlp.validation_fraction);
  EXPECT_EQ(got.learning.mlp.patience, want.learning.mlp.patience);
  EXPECT_EQ(got.learning.mlp.seed, want.learning.mlp.seed);
  EXPECT_EQ(got.learning.mlp.online_holdout_fraction, want.learning.mlp.online_holdout_fraction);
  EXPECT_EQ(got.learning.mlp.online_min_gain_db, want.learning.mlp.online_min_gain_db);
  EXPECT_EQ(got.learning.mlp.online_rehearsal, want.learning.mlp.online_rehearsal);
  EXPECT_EQ(got.learning.uncertainty.prior_std_db, want.learning.uncertainty.prior_std_db);
  EXPECT_EQ(got.learning.uncertainty.min_std_db, want.learning.uncertainty.min_std_db);
  EXPECT_EQ(got.learning.uncertainty.aci_step_global, want.learning.uncertainty.aci_step_global);
  EXPECT_EQ(got.learning.uncertainty.aci_step_bin, want.learning.uncertainty.aci_step_bin);
  EXPECT_EQ(got.learning.uncertainty.shrinkage_examples, want.learning.uncertainty.shrinkage_examples);
  EXPECT_EQ(got.learning.uncertainty.max_log_scale, want.learning.uncertainty.max_log_scale);
  EXPECT_EQ(got.learning.uncertainty.link_step, want.learning.uncertainty.link_step);
  EXPECT_EQ(got.learning.uncertainty.link_step_unknown, want.learning.uncertainty.link_step_unknown);
  EXPECT_EQ(got.learning.uncertainty.link_threshold_dbm, want.learning.uncertainty.link_threshold_dbm);
  EXPECT_EQ(got.learning.uncertainty.max_waveguide_gain_db, want.learning.uncertainty.max_waveguide_gain_db);
  EXPECT_EQ(got.learning.uncertainty.unknown_std_db_per_m, want.learning.uncertainty.unknown_std_db_per_m);
  EXPECT_EQ(got.learning.uncertainty.max_unknown_std_db, want.learning.uncertainty.max_unknown_std_db);
  EXPECT_EQ(got.learning.uncertainty.novelty_std_db, want.learning.uncertainty.novelty_std_db);
  EXPECT_EQ(got.learning.uncertainty.novelty_free, want.learning.uncertainty.novelty_free);
  EXPECT_EQ(got.learning.uncertainty.aci_step_unknown, want.learning.uncertainty.aci_step_unknown);
  EXPECT_EQ(got.learning.uncertainty.carrier_frequency_hz, want.learning.uncertainty.carrier_frequency_hz);
  // signal_map
  EXPECT_EQ(got.signal_map.resolution_m, want.signal_map.resolution_m);
  EXPECT_EQ(got.signal_map.antenna_height_m, want.signal_map.antenna_height_m);
  EXPECT_EQ(got.signal_map.floor_search_m, want.signal_map.floor_search_m);
  EXPECT_EQ(got.signal_map.min_clearance_m, want.signal_map.min_clearance_m);
  EXPECT_EQ(got.signal_map.refresh_period_s, want.signal_map.refresh_period_s);
  EXPECT_EQ(got.signal_map.connectivity_threshold_dbm, want.signal_map.connectivity_threshold_dbm);
  EXPECT_EQ(got.signal_map.max_cells, want.signal_map.max_cells);
  EXPECT_EQ(got.signal_map.threads, want.signal_map.threads);
  EXPECT_EQ(got.signal_map.max_refresh_s, want.signal_map.max_refresh_s);
  EXPECT_EQ(got.signal_map.link_field, want.signal_map.link_field);
  // top_view
  EXPECT_EQ(got.top_view.pixels_per_m, want.top_view.pixels_per_m);
  EXPECT_EQ(got.top_view.rss_min_dbm, want.top_view.rss_min_dbm);
  EXPECT_EQ(got.top_view.rss_max_dbm, want.top_view.rss_max_dbm);
  EXPECT_EQ(got.top_view.max_image_px, want.top_view.max_image_px);
  EXPECT_EQ(got.top_view.title, want.top_view.title);
  // radio_graph, planning, relay_advice
  EXPECT_EQ(got.radio_graph.connectivity_threshold_dbm, want.radio_graph.connectivity_threshold_dbm);
  EXPECT_EQ(got.radio_graph.measurement_window_s, want.radio_graph.measurement_window_s);
  EXPECT_EQ(got.radio_graph.measurement_std_db, want.radio_graph.measurement_std_db);
  EXPECT_EQ(got.radio_graph.min_p_link, want.radio_graph.min_p_link);
  EXPECT_EQ(got.planning.resolution_m, want.planning.resolution_m);
  EXPECT_EQ(got.planning.max_step_m, want.planning.max_step_m);
  EXPECT_EQ(got.planning.snap_distance_m, want.planning.snap_distance_m);
  EXPECT_EQ(got.relay_advice.p_drop, want.relay_advice.p_drop);
  EXPECT_EQ(got.relay_advice.p_min, want.relay_advice.p_min);
  EXPECT_EQ(got.relay_advice.p_keep, want.relay_advice.p_keep);
  EXPECT_EQ(got.relay_advice.max_candidates, want.relay_advice.max_candidates);
  EXPECT_EQ(got.relay_advice.max_link_distance_m, want.relay_advice.max_link_distance_m);
  EXPECT_EQ(got.relay_advice.goal_radius_m, want.relay_advice.goal_radius_m);
  EXPECT_EQ(got.relay_advice.publish_period_s, want.relay_advice.publish_period_s);
  EXPECT_EQ(got.relay_advice.min_static_spacing_m, want.relay_advice.min_static_spacing_m);
  EXPECT_EQ(got.relay_advice.ahead_share, want.relay_advice.ahead_share);
  EXPECT_EQ(got.relay_advice.pace_share, want.relay_advice.pace_share);
  EXPECT_EQ(got.relay_advice.retreat_p_lost, want.relay_advice.retreat_p_lost);
  EXPECT_EQ(got.relay_advice.route_place_radius_m, want.relay_advice.route_place_radius_m);
  EXPECT_EQ(got.relay_advice.route_max_places, want.relay_advice.route_max_places);
  EXPECT_EQ(got.relay_advice.measured_places, want.relay_advice.measured_places);
}

/// A tree setting EVERY key of propeml_node (robots / static_radios: empty
/// lists) to a valid value different from its default.
XmlRpcValue everyKeyNonDefault() {
  XmlRpcValue v;
  v["map_frame"] = str("world");
  v["transform_timeout_s"] = 0.25;
  v["scan_queue_size"] = 25;
  v["keyed_queue_size"] = 500;
  v["correction_batch_window_s"] = 0.5;
  v["pose_sample_hz"] = 10.0;
  v["query_margin_m"] = 50.0;
  v["status_hz"] = 2.0;

  XmlRpcValue& m = v["map"];
  m["resolution_m"] = 0.25;
  m["prob_hit"] = 0.8;
  m["prob_miss"] = 0.3;
  m["clamping_min"] = 0.1;
  m["clamping_max"] = 0.99;
  m["max_range_m"] = 30.0;
  m["free_threshold"] = 0.4;
  m["occupied_threshold"] = 0.7;
  m["one_ray_per_end_voxel"] = true;
  m["surface_planes"] = false;
  m["surface_max_thickness_m"] = 0.1;
  m["integration_threads"] = 1;

  XmlRpcValue& f = v["features"];
  f["carrier_frequency_hz"] = 5.8e9;
  f["min_link_distance_m"] = 0.1;
  f["max_link_distance_m"] = 1500.0;
  f["reflection_floor_db"] = -30.0;
  f["floor_search_m"] = 8.0;
  f["default_antenna_height_m"] = 0.6;
  f["min_antenna_height_m"] = 0.07;
  f["sweep_step_voxels"] = 0.5;
  f["fresnel_search_factor"] = 1.5;
  f["max_edge_search_m"] = 12.0;
  f["end_clearance_m"] = 0.0;

  XmlRpcValue& s = v["sampling"];
  s["max_pose_gap_s"] = 2.0;
  s["static_outlier_m"] = 4.0;
  s["augment"] = false;
  s["augment_silence_s"] = 90.0;
  s["augment_period_s"] = 2.0;
  s["noise_floor_dbm"] = -97.0;
  s["max_keyframe_gap_s"] = 4.0;

  XmlRpcValue& l = v["learning"];
  l["models_directory"] = str("/tmp/models");
  l["default_model"] = str("knife_edge");
  l["update_period_s"] = 30.0;
  l["epochs"] = 5;
  l["window_s"] = 120.0;
  l["max_samples"] = 5000;
  l["threads"] = 3;
  XmlRpcValue& mlp = l["mlp"];
  mlp["hidden"] = 32;
  mlp["layers"] = 2;
  mlp["learning_rate"] = 0.005;
  mlp["beta1"] = 0.8;
  mlp["beta2"] = 0.99;
  mlp["epsilon"] = 1e-7;
  mlp["batch_size"] = 512;
  mlp["max_epochs"] = 50;
  mlp["validation_fraction"] = 0.1;
  mlp["patience"] = 5;
  mlp["seed"] = 42;
  mlp["online_holdout_fraction"] = 0.5;
  mlp["online_min_gain_db"] = 1.0;
  mlp["online_rehearsal"] = 2.0;
  XmlRpcValue& u = l["uncertainty"];
  u["prior_std_db"] = 6.0;
  u["min_std_db"] = 1.0;
  u["aci_step_global"] = 0.05;
  u["aci_step_bin"] = 0.01;
  u["shrinkage_examples"] = 20.0;
  u["max_log_scale"] = 2.0;
  u["link_step"] = 0.1;
  u["link_step_unknown"] = 0.2;
  u["max_waveguide_gain_db"] = 6.0;
  u["unknown_std_db_per_m"] = 0.25;
  u["max_unknown_std_db"] = 12.0;
  u["novelty_std_db"] = 7.5;
  u["novelty_free"] = 0.75;
  u["aci_step_unknown"] = 0.125;

  XmlRpcValue& sm = v["signal_map"];
  sm["resolution_m"] = 2.0;
  sm["antenna_height_m"] = 1.0;
  sm["floor_search_m"] = 4.0;
  sm["min_clearance_m"] = 2.5;
  sm["refresh_period_s"] = 5.0;
  sm["connectivity_threshold_dbm"] = -80.0;
  sm["max_cells"] = 5000;
  sm["threads"] = 3;
  sm["max_refresh_s"] = 4.0;
  sm["link_field"] = true;

  XmlRpcValue& tv = v["top_view"];
  tv["pixels_per_m"] = 4.0;
  tv["rss_min_dbm"] = -110.0;
  tv["rss_max_dbm"] = -40.0;
  tv["max_image_px"] = 2048;
  tv["title"] = str("Mine");

  XmlRpcValue& rg = v["radio_graph"];
  rg["measurement_window_s"] = 20.0;
  rg["measurement_std_db"] = 4.0;
  rg["min_p_link"] = 1e-4;
  XmlRpcValue& pl = v["planning"];
  pl["max_step_m"] = 0.4;
  pl["snap_distance_m"] = 3.0;
  XmlRpcValue& ra = v["relay_advice"];
  ra["p_drop"] = 0.85;
  ra["p_min"] = 0.7;
  ra["p_keep"] = 0.95;
  ra["max_candidates"] = 20;
  ra["max_link_distance_m"] = 100.0;
  ra["goal_radius_m"] = 15.0;
  ra["publish_period_s"] = 2.0;
  ra["min_static_spacing_m"] = 5.0;
  ra["ahead_share"] = 0.6;
  ra["pace_share"] = 1.0;
  ra["retreat_p_lost"] = 0.3;
  ra["route_place_radius_m"] = 2.0;
  ra["route_max_places"] = 500;
  ra["measured_places"] = false;

  XmlRpcValue& dg = v["diagnostics"];
  dg["lag_warn_s"] = 0.5;
  dg["lag_error_s"] = 3.0;
  dg["drop_warn_fraction"] = 0.1;
  dg["drop_error_fraction"] = 0.9;
  dg["learning_warn_periods"] = 2.0;
  dg["learning_error_periods"] = 4.0;
  dg["signal_map_warn_periods"] = 6.0;
  dg["signal_map_error_periods"] = 30.0;

  XmlRpcValue& ss = v["scan_store"];
  ss["max_memory_mb"] = 512.0;
  ss["point_quantum_m"] = 0.002;

  XmlRpcValue& sd = v["on_shutdown"];
  sd["models_directory"] = str("/tmp/shutdown_models");
  sd["top_view_png"] = str("/tmp/top_view.png");
  sd["signal_map_csv"] = str("/tmp/cells.csv");

  v["robots"] = list({});
  v["static_radios"] = list({});
  return v;
}

/// The NodeParams everyKeyNonDefault() should give.
NodeParams everyKeyNonDefaultExpected() {
  NodeParams n;
  n.map_frame = "world";
  n.transform_timeout_s = 0.25;
  n.scan_queue_size = 25;
  n.keyed_queue_size = 500;
  n.correction_batch_window_s = 0.5;
  n.scan_store.max_memory_mb = 512.0;
  n.scan_store.point_quantum_m = 0.002;
  n.pose_sample_hz = 10.0;
  n.query_margin_m = 50.0;
  n.status_hz = 2.0;
  n.map.resolution_m = 0.25;
  n.map.prob_hit = 0.8;
  n.map.prob_miss = 0.3;
  n.map.clamping_min = 0.1;
  n.map.clamping_max = 0.99;
  n.map.max_range_m = 30.0;
  n.map.free_threshold = 0.4;
  n.map.occupied_threshold = 0.7;
  n.map.one_ray_per_end_voxel = true;
  n.map.surface_planes = false;
  n.map.surface_max_thickness_m = 0.1;
  n.map.integration_threads = 1;
  n.features.carrier_frequency_hz = 5.8e9;
  n.features.min_link_distance_m = 0.1;
  n.features.max_link_distance_m = 1500.0;
  n.features.reflection_floor_db = -30.0;
  n.features.floor_search_m = 8.0;
  n.features.default_antenna_height_m = 0.6;
  n.features.min_antenna_height_m = 0.07;
  n.features.sweep_step_voxels = 0.5;
  n.features.fresnel_search_factor = 1.5;
  n.features.max_edge_search_m = 12.0;
  n.features.end_clearance_m = 0.0;
  n.sampling.tracks.max_pose_gap_s = 2.0;
  n.sampling.tracks.static_outlier_m = 4.0;
  n.sampling.augment = false;
  n.sampling.augment_silence_s = 90.0;
  n.sampling.augment_period_s = 2.0;
  n.sampling_node.noise_floor_dbm = -97.0;
  n.sampling_node.max_keyframe_gap_s = 4.0;
  n.learning.models_directory = "/tmp/models";
  n.learning.default_model = "knife_edge";
  n.learning.update_period_s = 30.0;
  n.learning.epochs = 5;
  n.learning.window_s = 120.0;
  n.learning.max_samples = 5000;
  n.learning.threads = 3;
  n.learning.mlp.hidden = 32;
  n.learning.mlp.layers = 2;
  n.learning.mlp.learning_rate = 0.005;
  n.learning.mlp.beta1 = 0.8;
  n.learning.mlp.beta2 = 0.99;
  n.learning.mlp.epsilon = 1e-7;
  n.learning.mlp.batch_size = 512;
  n.learning.mlp.max_epochs = 50;
  n.learning.mlp.validation_fraction = 0.1;
  n.learning.mlp.patience = 5;
  n.learning.mlp.seed = 42;
  n.learning.mlp.online_holdout_fraction = 0.5;
  n.learning.mlp.online_min_gain_db = 1.0;
  n.learning.mlp.online_rehearsal = 2.0;
  n.learning.uncertainty.prior_std_db = 6.0;
  n.learning.uncertainty.min_std_db = 1.0;
  n.learning.uncertainty.aci_step_global = 0.05;
  n.learning.uncertainty.aci_step_bin = 0.01;
  n.learning.uncertainty.shrinkage_examples = 20.0;
  n.learning.uncertainty.max_log_scale = 2.0;
  n.learning.uncertainty.link_step = 0.1;
  n.learning.uncertainty.link_step_unknown = 0.2;
  n.learning.uncertainty.max_waveguide_gain_db = 6.0;
  n.learning.uncertainty.unknown_std_db_per_m = 0.25;
  n.learning.uncertainty.max_unknown_std_db = 12.0;
  n.learning.uncertainty.novelty_std_db = 7.5;
  n.learning.uncertainty.novelty_free = 0.75;
  n.learning.uncertainty.aci_step_unknown = 0.125;
  n.signal_map.resolution_m = 2.0;
  n.signal_map.antenna_height_m = 1.0;
  n.signal_map.floor_search_m = 4.0;
  n.signal_map.min_clearance_m = 2.5;
  n.signal_map.refresh_period_s = 5.0;
  n.signal_map.connectivity_threshold_dbm = -80.0;
  n.learning.uncertainty.link_threshold_dbm = -80.0;  // the node sets it to the signal map's threshold
  n.learning.uncertainty.carrier_frequency_hz = 5.8e9;  // the node sets it to the features' carrier
  n.signal_map.max_cells = 5000;
  n.signal_map.threads = 3;
  n.signal_map.max_refresh_s = 4.0;
  n.signal_map.link_field = true;
  n.top_view.pixels_per_m = 4.0;
  n.top_view.rss_min_dbm = -110.0;
  n.top_view.rss_max_dbm = -40.0;
  n.top_view.max_image_px = 2048;
  n.top_view.title = "Mine";
  n.radio_graph.connectivity_threshold_dbm = -80.0;  // the node sets it to the signal map's threshold
  n.radio_graph.measurement_window_s = 20.0;
  n.radio_graph.measurement_std_db = 4.0;
  n.radio_graph.min_p_link = 1e-4;
  n.planning.resolution_m = 2.0;  // the node sets it to the signal map's resolution
  n.planning.max_step_m = 0.4;
  n.planning.snap_distance_m = 3.0;
  n.relay_advice.p_drop = 0.85;
  n.relay_advice.p_min = 0.7;
  n.relay_advice.p_keep = 0.95;
  n.relay_advice.max_candidates = 20;
  n.relay_advice.max_link_distance_m = 100.0;
  n.relay_advice.goal_radius_m = 15.0;
  n.relay_advice.publish_period_s = 2.0;
  n.relay_advice.min_static_spacing_m = 5.0;
  n.relay_advice.ahead_share = 0.6;
  n.relay_advice.pace_share = 1.0;
  n.relay_advice.retreat_p_lost = 0.3;
  n.relay_advice.route_place_radius_m = 2.0;
  n.relay_advice.route_max_places = 500;
  n.relay_advice.measured_places = false;
  n.diagnostics.lag_warn_s = 0.5;
  n.diagnostics.lag_error_s = 3.0;
  n.diagnostics.drop_warn_fraction = 0.1;
  n.diagnostics.drop_error_fraction = 0.9;
  n.diagnostics.learning_warn_periods = 2.0;
  n.diagnostics.learning_error_periods = 4.0;
  n.diagnostics.signal_map_warn_periods = 6.0;
  n.diagnostics.signal_map_error_periods = 30.0;
  n.on_shutdown.models_directory = "/tmp/shutdown_models";
  n.on_shutdown.top_view_png = "/tmp/top_view.png";
  n.on_shutdown.signal_map_csv = "/tmp/cells.csv";
  return n;
}

/// Dotted paths of the leaves of a tree (structs are descended, lists are leaves).
void leafKeys(const XmlRpcValue& v, const std::string& prefix, std::set<std::string>& out) {
  if (v.getType() != XmlRpcValue::TypeStruct) {
    out.insert(prefix);
    return;
  }
  for (auto it = v.begin(); it != v.end(); ++it) {
    leafKeys(it->second, prefix.empty() ? it->first : prefix + "." + it->first, out);
  }
}

// ---------------------------------------------------------------------------
// Defaults

TEST(ParseNodeParams, InvalidValueGivesTheDefaults) {
  const NodeParams p = parseNodeParams(XmlRpcValue());
  const NodeParams d;
  EXPECT_EQ(p.map_frame, "map");
  EXPECT_EQ(p.map.resolution_m, d.map.resolution_m);
  EXPECT_EQ(p.learning.default_model, d.learning.default_model);
  EXPECT_EQ(p.scan_queue_size, d.scan_queue_size);
  EXPECT_TRUE(p.robots.empty());
  EXPECT_TRUE(p.static_radios.empty());
  expectSameParams(p, d);
}

TEST(ParseNodeParams, EmptyMappingGivesTheDefaults) {
  const XmlRpcValue root = emptyStruct();
  ASSERT_EQ(root.getType(), XmlRpcValue::TypeStruct);
  const NodeParams p = parseNodeParams(root);
  const NodeParams d;
  EXPECT_EQ(p.features.carrier_frequency_hz, d.features.carrier_frequency_hz);
  EXPECT_EQ(p.sampling.augment, d.sampling.augment);
  EXPECT_EQ(p.signal_map.max_cells, d.signal_map.max_cells);
  expectSameParams(p, d);
}

TEST(ParseNodeParams, EmptySectionsAndListsGiveTheDefaults) {
  XmlRpcValue root;
  for (const char* s : {"map", "features", "sampling", "learning", "signal_map", "top_view", "on_shutdown"}) {
    root[s] = emptyStruct();
  }
  root["learning"]["mlp"] = emptyStruct();
  root["robots"] = list({});
  root["static_radios"] = list({});
  expectSameParams(parseNodeParams(root), NodeParams());
}

// ---------------------------------------------------------------------------
// Good values

TEST(ParseNodeParams, EveryKeyIsReadIntoItsField) {
  const NodeParams p = parseNodeParams(everyKeyNonDefault());
  expectSameParams(p, everyKeyNonDefaultExpected());
}

TEST(ParseNodeParams, EveryKeyNonDefaultValuesDifferFromTheDefaults) {
  // Guards the test above: had one of its values been the default, a loader
  // ignoring that key would pass it.
  const NodeParams a = everyKeyNonDefaultExpected();
  const NodeParams d;
  EXPECT_NE(a.map.resolution_m, d.map.resolution_m);
  EXPECT_NE(a.keyed_queue_size, d.keyed_queue_size);
  EXPECT_NE(a.correction_batch_window_s, d.correction_batch_window_s);
  EXPECT_NE(a.scan_store.max_memory_mb, d.scan_store.max_memory_mb);
  EXPECT_NE(a.scan_store.point_quantum_m, d.scan_store.point_quantum_m);
  EXPECT_NE(a.map.one_ray_per_end_voxel, d.map.one_ray_per_end_voxel);
  EXPECT_NE(a.map.surface_planes, d.map.surface_planes);
  EXPECT_NE(a.map.surface_max_thickness_m, d.map.surface_max_thickness_m);
  EXPECT_NE(a.features.carrier_frequency_hz, d.features.carrier_frequency_hz);
  EXPECT_NE(a.sampling.augment, d.sampling.augment);
  EXPECT_NE(a.sampling_node.noise_floor_dbm, d.sampling_node.noise_floor_dbm);
  EXPECT_NE(a.learning.mlp.seed, d.learning.mlp.seed);
  EXPECT_NE(a.learning.mlp.epsilon, d.learning.mlp.epsilon);
  EXPECT_NE(a.signal_map.max_cells, d.signal_map.max_cells);
  EXPECT_NE(a.signal_map.link_field, d.signal_map.link_field);
  EXPECT_NE(a.top_view.title, d.top_view.title);
  EXPECT_NE(a.radio_graph.measurement_window_s, d.radio_graph.measurement_window_s);
  EXPECT_NE(a.planning.max_step_m, d.planning.max_step_m);
  EXPECT_NE(a.relay_advice.publish_period_s, d.relay_advice.publish_period_s);
  EXPECT_NE(a.relay_advice.min_static_spacing_m, d.relay_advice.min_static_spacing_m);
  EXPECT_NE(a.relay_advice.ahead_share, d.relay_advice.ahead_share);
  EXPECT_NE(a.relay_advice.pace_share, d.relay_advice.pace_share);
  EXPECT_NE(a.relay_advice.retreat_p_lost, d.relay_advice.retreat_p_lost);
  EXPECT_NE(a.relay_advice.route_place_radius_m, d.relay_advice.route_place_radius_m);
  EXPECT_NE(a.relay_advice.route_max_places, d.relay_advice.route_max_places);
  EXPECT_NE(a.relay_advice.measured_places, d.relay_advice.measured_places);
  EXPECT_NE(a.status_hz, d.status_hz);
  EXPECT_NE(a.diagnostics.lag_warn_s, d.diagnostics.lag_warn_s);
  EXPECT_NE(a.diagnostics.drop_error_fraction, d.diagnostics.drop_error_fraction);
  EXPECT_NE(a.diagnostics.signal_map_error_periods, d.diagnostics.signal_map_error_periods);
  EXPECT_NE(a.on_shutdown.models_directory, d.on_shutdown.models_directory);
  EXPECT_NE(a.on_shutdown.top_view_png, d.on_shutdown.top_view_png);
  EXPECT_NE(a.on_shutdown.signal_map_csv, d.on_shutdown.signal_map_csv);
}

TEST(ParseNodeParams, IntegerForADoubleKeyIsAccepted) {
  XmlRpcValue root;
  root["map"]["resolution_m"] = 1;  // int
  root["features"]["carrier_frequency_hz"] = 900000000;
  root["transform_timeout_s"] = 2;
  root["sampling"]["noise_floor_dbm"] = -90;
  ASSERT_EQ(root["map"]["resolution_m"].getType(), XmlRpcValue::TypeInt);
  const NodeParams p = parseNodeParams(root);
  EXPECT_EQ(p.map.resolution_m, 1.0);
  EXPECT_EQ(p.features.carrier_frequency_hz, 9e8);
  EXPECT_EQ(p.learning.uncertainty.carrier_frequency_hz, 9e8);  // the models' lower bound at the same carrier
  EXPECT_EQ(p.transform_timeout_s, 2.0);
  EXPECT_EQ(p.sampling_node.noise_floor_dbm, -90.0);
}

TEST(ParseNodeParams, IntegralDoubleForAnIntKeyIsAccepted) {
  XmlRpcValue root;
  root["scan_queue_size"] = 20.0;  // double
  root["learning"]["epochs"] = 7.0;
  root["learning"]["mlp"]["seed"] = 3.0;
  root["signal_map"]["max_cells"] = 5000.0;
  root["top_view"]["max_image_px"] = 1024.0;
  ASSERT_EQ(root["scan_queue_size"].getType(), XmlRpcValue::TypeDouble);
  const NodeParams p = parseNodeParams(root);
  EXPECT_EQ(p.scan_queue_size, 20);
  EXPECT_EQ(p.learning.epochs, 7);
  EXPECT_EQ(p.learning.mlp.seed, 3u);
  EXPECT_EQ(p.signal_map.max_cells, 5000u);
  EXPECT_EQ(p.top_view.max_image_px, 1024);
}

TEST(ParseNodeParams, BoundaryValuesAreAccepted) {
  XmlRpcValue root;
  root["map"]["resolution_m"] = 0.2;
  root["scan_queue_size"] = 1000;
  root["status_hz"] = 0.1;
  root["pose_sample_hz"] = 200;
  root["transform_timeout_s"] = 10;
  root["query_margin_m"] = 0;
  root["sampling"]["noise_floor_dbm"] = -200;
  root["signal_map"]["threads"] = 64;
  root["signal_map"]["max_cells"] = 1;
  root["learning"]["mlp"]["seed"] = 0;
  XmlRpcValue r = robot("a");
  r["tx_power_dbm"] = 40;
  XmlRpcValue r2 = robot("b");
  r2["tx_power_dbm"] = -30;
  root["robots"] = list({r, r2});
  const NodeParams p = parseNodeParams(root);
  EXPECT_EQ(p.map.resolution_m, 0.2);
  EXPECT_EQ(p.scan_queue_size, 1000);
  EXPECT_EQ(p.status_hz, 0.1);
  EXPECT_EQ(p.pose_sample_hz, 200.0);
  EXPECT_EQ(p.query_margin_m, 0.0);
  EXPECT_EQ(p.signal_map.threads, 64);
  EXPECT_EQ(p.signal_map.max_cells, 1u);
  EXPECT_EQ(p.learning.mlp.seed, 0u);
  ASSERT_EQ(p.robots.size(), 2u);
  EXPECT_EQ(p.robots[0].tx_power_dbm, 40.0);
  EXPECT_EQ(p.robots[1].tx_power_dbm, -30.0);
}

TEST(ParseNodeParams, RobotDefaults) {
  XmlRpcValue r = robot("husky1");
  XmlRpcValue root;
  root["robots"] = list({r});
  const NodeParams p = parseNodeParams(root);
  ASSERT_EQ(p.robots.size(), 1u);
  const RobotParams& got = p.robots[0];
  EXPECT_EQ(got.id, "husky1");
  EXPECT_EQ(got.radio_id, "husky1");
  EXPECT_EQ(got.frame, "husky1/base_link");
  EXPECT_EQ(got.pose_source, PoseSource::kTf);
  EXPECT_EQ(got.pose_topic, "");
  EXPECT_EQ(got.tx_power_dbm, 20.0);
  EXPECT_EQ(got.antenna_offset_m, Eigen::Vector3d::Zero());
  EXPECT_EQ(got.cloud_topics, std::vector<std::string>({"husky1/points"}));  // relative: remapped in launch files
  // pose / odometry robots: <id>/pose, <id>/odom
  XmlRpcValue a = robot("a"), b = robot("b");
  a["pose_source"] = str("pose");
  b["pose_source"] = str("odometry");
  root["robots"] = list({a, b});
  const NodeParams q = parseNodeParams(root);
  EXPECT_EQ(q.robots[0].pose_topic, "a/pose");
  EXPECT_EQ(q.robots[1].pose_topic, "b/odom");
  // keyframe robots: placed from their keyed scans, no pose topic
  XmlRpcValue k = robot("k");
  k["pose_source"] = str("keyframes");
  k["keyed_scan_topic"] = str("k/keyed_scans");
  root["robots"] = list({k});
  const NodeParams kp = parseNodeParams(root);
  EXPECT_EQ(kp.robots[0].pose_source, PoseSource::kKeyframes);
  EXPECT_EQ(kp.robots[0].pose_topic, "");
  EXPECT_STREQ(toString(kp.robots[0].pose_source), "keyframes");
}

TEST(ParseNodeParams, RobotEveryKey) {
  XmlRpcValue r = robot("spot");
  r["radio_id"] = str("radio7");
  r["tx_power_dbm"] = -25;  // int for a double
  r["pose_source"] = str("odometry");
  r["frame"] = str("spot/body");
  r["pose_topic"] = str("spot/odom");
  XmlRpcValue off;
  off.setSize(3);
  off[0] = 0.1;
  off[1] = 0;  // int inside the list
  off[2] = 1;
  r["antenna_offset_m"] = off;
  r["cloud_topics"] = slist({"spot/front", "spot/rear"});
  r["keyed_scan_topic"] = str("spot/lamp/keyed_scans");
  r["pose_graph_topic"] = str("spot/lamp/pose_graph_incremental");
  XmlRpcValue r2 = robot("husky");
  r2["pose_source"] = str("pose");
  r2["pose_topic"] = str("husky/pose_cov");
  r2["cloud_topics"] = list({});
  XmlRpcValue r3 = robot("tfbot");
  r3["pose_source"] = str("tf");
  XmlRpcValue root;
  root["robots"] = list({r, r2, r3});
  const NodeParams p = parseNodeParams(root);
  ASSERT_EQ(p.robots.size(), 3u);
  const RobotParams& a = p.robots[0];
  EXPECT_EQ(a.id, "spot");
  EXPECT_EQ(a.radio_id, "radio7");
  EXPECT_EQ(a.tx_power_dbm, -25.0);
  EXPECT_EQ(a.pose_source, PoseSource::kOdometry);
  EXPECT_EQ(a.frame, "spot/body");
  EXPECT_EQ(a.pose_topic, "spot/odom");
  EXPECT_EQ(a.antenna_offset_m, Eigen::Vector3d(0.1, 0.0, 1.0));
  EXPECT_EQ(a.cloud_topics, std::vector<std::string>({"spot/front", "spot/rear"}));
  EXPECT_EQ(a.keyed_scan_topic, "spot/lamp/keyed_scans");
  EXPECT_EQ(a.pose_graph_topic, "spot/lamp/pose_graph_incremental");
  EXPECT_TRUE(p.keyedInputs());
  EXPECT_EQ(p.robots[1].keyed_scan_topic, "");  // none by default
  EXPECT_EQ(p.robots[1].pose_graph_topic, "");
  EXPECT_EQ(p.robots[1].id, "husky");
  EXPECT_EQ(p.robots[1].pose_source, PoseSource::kPose);
  EXPECT_EQ(p.robots[1].pose_topic, "husky/pose_cov");
  EXPECT_EQ(p.robots[1].frame, "husky/base_link");
  EXPECT_TRUE(p.robots[1].cloud_topics.empty());
  EXPECT_EQ(p.robots[2].pose_source, PoseSource::kTf);
}

TEST(ParseNodeParams, StaticRadios) {
  XmlRpcValue base = staticRadio("base", 0.0, 0.0, 1.5);
  XmlRpcValue relay;
  relay["id"] = str("relay1");
  relay["kind"] = str("relay");
  XmlRpcValue pos;
  pos.setSize(3);
  pos[0] = 10;  // ints for doubles
  pos[1] = -2;
  pos[2] = 1;
  relay["position_m"] = pos;
  relay["tx_power_dbm"] = 15.5;
  XmlRpcValue explicit_base = staticRadio("base2", 3.0, 4.0, 5.0);
  explicit_base["kind"] = str("base");
  XmlRpcValue root;
  root["static_radios"] = list({base, relay, explicit_base});
  root["robots"] = list({robot("husky")});
  const NodeParams p = parseNodeParams(root);
  ASSERT_EQ(p.static_radios.size(), 3u);
  EXPECT_EQ(p.static_radios[0].id, "base");
  EXPECT_EQ(p.static_radios[0].kind, RadioKind::kBase);
  EXPECT_EQ(p.static_radios[0].position_m, Eigen::Vector3d(0.0, 0.0, 1.5));
  EXPECT_EQ(p.static_radios[0].tx_power_dbm, 20.0);
  EXPECT_EQ(p.static_radios[1].id, "relay1");
  EXPECT_EQ(p.static_radios[1].kind, RadioKind::kRelay);
  EXPECT_EQ(p.static_radios[1].position_m, Eigen::Vector3d(10.0, -2.0, 1.0));
  EXPECT_EQ(p.static_radios[1].tx_power_dbm, 15.5);
  EXPECT_EQ(p.static_radios[2].kind, RadioKind::kBase);
  EXPECT_EQ(p.static_radios[2].position_m, Eigen::Vector3d(3.0, 4.0, 5.0));
  ASSERT_EQ(p.robots.size(), 1u);
}

TEST(ParseNodeParams, ToStringOfPoseSource) {
  EXPECT_STREQ(toString(PoseSource::kTf), "tf");
  EXPECT_STREQ(toString(PoseSource::kPose), "pose");
  EXPECT_STREQ(toString(PoseSource::kOdometry), "odometry");
}

// ---------------------------------------------------------------------------
// Bad values: each one throws a ParamError `<key> = <value>: <requirement>`.

struct BadCase {
  std::string name;                          ///< gtest name
  std::function<void(XmlRpcValue&)> set;     ///< builds the tree (from an empty one)
  std::string key;                           ///< the full key the message must start with
  std::string value;                         ///< must appear after "<key> = "
};

std::ostream& operator<<(std::ostream& os, const BadCase& c) { return os << c.name; }

using test::kNaN;

std::vector<BadCase> badCases() {
  std::vector<BadCase> c;
  auto add = [&c](std::string name, std::function<void(XmlRpcValue&)> set, std::string key, std::string value) {
    c.push_back({std::move(name), std::move(set), std::move(key), std::move(value)});
  };
  // --- map
  add("map_resolution_too_fine", [](XmlRpcValue& v) { v["map"]["resolution_m"] = 0.05; }, "map.resolution_m", "0.05");
  add("map_resolution_too_coarse", [](XmlRpcValue& v) { v["map"]["resolution_m"] = 2; }, "map.resolution_m", "2");
  add("map_prob_hit_below_half", [](XmlRpcValue& v) { v["map"]["prob_hit"] = 0.4; }, "map.prob_hit", "0.4");
  add("map_prob_miss_nan", [](XmlRpcValue& v) { v["map"]["prob_miss"] = kNaN; }, "map.prob_miss", "nan");
  add("map_clamping_max_one", [](XmlRpcValue& v) { v["map"]["clamping_max"] = 1.0; }, "map.clamping_max", "1");
  add("map_max_range_negative", [](XmlRpcValue& v) { v["map"]["max_range_m"] = -5.0; }, "map.max_range_m", "-5");
  add("map_free_above_occupied", [](XmlRpcValue& v) { v["map"]["free_threshold"] = 0.7; }, "map.free_threshold",
      "0.7");
  add("map_bool_given_int", [](XmlRpcValue& v) { v["map"]["one_ray_per_end_voxel"] = 1; },
      "map.one_ray_per_end_voxel", "1");
  add("map_surface_thickness_zero", [](XmlRpcValue& v) { v["map"]["surface_max_thickness_m"] = 0.0; },
      "map.surface_max_thickness_m", "0");
  add("map_number_given_string", [](XmlRpcValue& v) { v["map"]["resolution_m"] = str("0.5"); }, "map.resolution_m",
      "'0.5'");
  add("map_typo_key", [](XmlRpcValue& v) { v["map"]["resolutoin_m"] = 0.5; }, "map.resolutoin_m", "0.5");
  add("map_not_a_mapping", [](XmlRpcValue& v) { v["map"] = 3; }, "map", "3");
  // --- features
  add("features_carrier_too_low", [](XmlRpcValue& v) { v["features"]["carrier_frequency_hz"] = 1e5; },
      "features.carrier_frequency_hz", "100000");
  add("features_end_clearance_negative", [](XmlRpcValue& v) { v["features"]["end_clearance_m"] = -0.5; },
      "features.end_clearance_m", "-0.5");
  add("features_carrier_given_string", [](XmlRpcValue& v) { v["features"]["carrier_frequency_hz"] = str("2.4e9"); },
      "features.carrier_frequency_hz", "'2.4e9'");
  add("features_max_link_below_1", [](XmlRpcValue& v) { v["features"]["max_link_distance_m"] = 0.5; },
      "features.max_link_distance_m", "0.5");
  add("features_reflection_floor_positive", [](XmlRpcValue& v) { v["features"]["reflection_floor_db"] = 3.0; },
      "features.reflection_floor_db", "3");
  add("features_sweep_step_too_big", [](XmlRpcValue& v) { v["features"]["sweep_step_voxels"] = 11.0; },
      "features.sweep_step_voxels", "11");
  add("features_typo_key", [](XmlRpcValue& v) { v["features"]["carrier_frequency"] = 2.4e9; },
      "features.carrier_frequency", "2400000000");
  // --- sampling (its keys are ReplayParams / TrackParams fields)
  add("sampling_max_pose_gap_zero", [](XmlRpcValue& v) { v["sampling"]["max_pose_gap_s"] = 0.0; },
      "sampling.max_pose_gap_s", "0");
  add("sampling_static_outlier_negative", [](XmlRpcValue& v) { v["sampling"]["static_outlier_m"] = -1.5; },
      "sampling.static_outlier_m", "-1.5");
  add("sampling_augment_silence_too_long", [](XmlRpcValue& v) { v["sampling"]["augment_silence_s"] = 4000.0; },
      "sampling.augment_silence_s", "4000");
  add("sampling_augment_period_too_long", [](XmlRpcValue& v) { v["sampling"]["augment_period_s"] = 61.5; },
      "sampling.augment_period_s", "61.5");
  add("sampling_noise_floor_positive", [](XmlRpcValue& v) { v["sampling"]["noise_floor_dbm"] = 10.0; },
      "sampling.noise_floor_dbm", "10");
  add("sampling_bool_given_string", [](XmlRpcValue& v) { v["sampling"]["augment"] = str("yes"); },
      "sampling.augment", "'yes'");
  add("sampling_bool_given_double", [](XmlRpcValue& v) { v["sampling"]["augment"] = 0.5; }, "sampling.augment",
      "0.5");
  // --- learning
  add("learning_unknown_model", [](XmlRpcValue& v) { v["learning"]["default_model"] = str("nn_none"); },
      "learning.default_model", "'nn_none'");
  add("learning_epochs_given_fraction", [](XmlRpcValue& v) { v["learning"]["epochs"] = 2.5; }, "learning.epochs",
      "2.5");
  add("learning_epochs_too_many", [](XmlRpcValue& v) { v["learning"]["epochs"] = 1001; }, "learning.epochs", "1001");
  add("learning_max_samples_too_few", [](XmlRpcValue& v) { v["learning"]["max_samples"] = 50; },
      "learning.max_samples", "50");
  add("learning_update_period_too_short", [](XmlRpcValue& v) { v["learning"]["update_period_s"] = 0.5; },
      "learning.update_period_s", "0.5");
  add("learning_models_directory_given_number", [](XmlRpcValue& v) { v["learning"]["models_directory"] = 7; },
      "learning.models_directory", "7");
  add("learning_mlp_hidden_zero", [](XmlRpcValue& v) { v["learning"]["mlp"]["hidden"] = 0; }, "learning.mlp.hidden",
      "0");
  add("learning_mlp_layers_too_many", [](XmlRpcValue& v) { v["learning"]["mlp"]["layers"] = 9; },
      "learning.mlp.layers", "9");
  add("learning_mlp_beta1_one", [](XmlRpcValue& v) { v["learning"]["mlp"]["beta1"] = 1.0; }, "learning.mlp.beta1",
      "1");
  add("learning_mlp_validation_fraction_high", [](XmlRpcValue& v) { v["learning"]["mlp"]["validation_fraction"] = 0.95; },
      "learning.mlp.validation_fraction", "0.95");
  add("learning_mlp_seed_negative", [](XmlRpcValue& v) { v["learning"]["mlp"]["seed"] = -1; }, "learning.mlp.seed",
      "-1");
  add("learning_mlp_typo_key", [](XmlRpcValue& v) { v["learning"]["mlp"]["layerz"] = 2; }, "learning.mlp.layerz",
      "2");
  // --- signal_map
  add("signal_map_finer_than_map", [](XmlRpcValue& v) { v["signal_map"]["resolution_m"] = 0.25; },
      "signal_map.resolution_m", "0.25");
  add("signal_map_antenna_too_high", [](XmlRpcValue& v) { v["signal_map"]["antenna_height_m"] = 6.0; },
      "signal_map.antenna_height_m", "6");
  add("signal_map_threads_too_many", [](XmlRpcValue& v) { v["signal_map"]["threads"] = 65; }, "signal_map.threads",
      "65");
  add("signal_map_max_cells_zero", [](XmlRpcValue& v) { v["signal_map"]["max_cells"] = 0; }, "signal_map.max_cells",
      "0");
  add("signal_map_max_cells_negative", [](XmlRpcValue& v) { v["signal_map"]["max_cells"] = -3; },
      "signal_map.max_cells", "-3");
  add("signal_map_refresh_too_fast", [](XmlRpcValue& v) { v["signal_map"]["refresh_period_s"] = 0.25; },
      "signal_map.refresh_period_s", "0.25");
  // --- top_view
  add("top_view_max_below_min", [](XmlRpcValue& v) { v["top_view"]["rss_max_dbm"] = -120.0; },
      "top_view.rss_max_dbm", "-120");
  add("top_view_image_too_small", [](XmlRpcValue& v) { v["top_view"]["max_image_px"] = 100; },
      "top_view.max_image_px", "100");
  add("top_view_pixels_per_m_zero", [](XmlRpcValue& v) { v["top_view"]["pixels_per_m"] = 0.0; },
      "top_view.pixels_per_m", "0");
  add("top_view_title_given_number", [](XmlRpcValue& v) { v["top_view"]["title"] = 5; }, "top_view.title", "5");
  // --- radio_graph, planning, relay_advice
  add("radio_graph_std_zero", [](XmlRpcValue& v) { v["radio_graph"]["measurement_std_db"] = 0.0; },
      "radio_graph.measurement_std_db", "0");
  add("radio_graph_threshold_is_derived", [](XmlRpcValue& v) { v["radio_graph"]["connectivity_threshold_dbm"] = -80.0; },
      "radio_graph.connectivity_threshold_dbm", "-80");
  add("planning_resolution_is_derived", [](XmlRpcValue& v) { v["planning"]["resolution_m"] = 2.0; },
      "planning.resolution_m", "2");
  add("planning_max_step_negative", [](XmlRpcValue& v) { v["planning"]["max_step_m"] = -0.5; }, "planning.max_step_m",
      "-0.5");
  add("relay_advice_keep_below_drop", [](XmlRpcValue& v) { v["relay_advice"]["p_keep"] = 0.5; },
      "relay_advice.p_keep", "0.5");
  add("relay_advice_period_too_short", [](XmlRpcValue& v) { v["relay_advice"]["publish_period_s"] = 0.1; },
      "relay_advice.publish_period_s", "0.1");
  add("relay_advice_typo_key", [](XmlRpcValue& v) { v["relay_advice"]["p_mni"] = 0.5; }, "relay_advice.p_mni", "0.5");
  // --- top level
  add("root_not_a_mapping", [](XmlRpcValue& v) { v = 5; }, "(root)", "5");
  add("map_frame_empty", [](XmlRpcValue& v) { v["map_frame"] = str(""); }, "map_frame", "''");
  add("map_frame_with_space", [](XmlRpcValue& v) { v["map_frame"] = str("my map"); }, "map_frame", "'my map'");
  // the topics are relative names remapped in launch files, no longer parameters
  add("rss_topic_is_gone", [](XmlRpcValue& v) { v["rss_topic"] = str("/rss"); }, "rss_topic", "'/rss'");
  add("relay_topic_is_gone", [](XmlRpcValue& v) { v["relay_topic"] = str("/relays"); }, "relay_topic",
      "'/relays'");
  add("transform_timeout_too_long", [](XmlRpcValue& v) { v["transform_timeout_s"] = 11.0; }, "transform_timeout_s",
      "11");
  add("transform_timeout_zero", [](XmlRpcValue& v) { v["transform_timeout_s"] = 0; }, "transform_timeout_s", "0");
  add("scan_queue_too_long", [](XmlRpcValue& v) { v["scan_queue_size"] = 1001; }, "scan_queue_size", "1001");
  add("scan_queue_given_fraction", [](XmlRpcValue& v) { v["scan_queue_size"] = 10.5; }, "scan_queue_size", "10.5");
  add("scan_queue_given_string", [](XmlRpcValue& v) { v["scan_queue_size"] = str("10"); }, "scan_queue_size", "'10'");
  add("pose_sample_hz_too_slow", [](XmlRpcValue& v) { v["pose_sample_hz"] = 0.5; }, "pose_sample_hz", "0.5");
  add("status_hz_too_slow", [](XmlRpcValue& v) { v["status_hz"] = 0.05; }, "status_hz", "0.05");
  add("query_margin_negative", [](XmlRpcValue& v) { v["query_margin_m"] = -1.0; }, "query_margin_m", "-1");
  // the node logs ROS time: the bag's time offset is mission_to_bag's business
  add("mission_time_offset_is_gone", [](XmlRpcValue& v) { v["mission_time_offset_s"] = 1000.0; },
      "mission_time_offset_s", "1000");
  add("top_level_typo_key", [](XmlRpcValue& v) { v["rss_topik"] = str("/rss"); }, "rss_topik", "'/rss'");
  add("top_level_unknown_section", [](XmlRpcValue& v) { v["mapp"]["resolution_m"] = 0.5; }, "mapp", "0.5");
  add("diagnostics_lag_error_below_warn", [](XmlRpcValue& v) { v["diagnostics"]["lag_error_s"] = 1.0; },
      "diagnostics.lag_error_s", "1");
  add("diagnostics_drop_fraction_above_one", [](XmlRpcValue& v) { v["diagnostics"]["drop_error_fraction"] = 1.5; },
      "diagnostics.drop_error_fraction", "1.5");
  add("diagnostics_typo_key", [](XmlRpcValue& v) { v["diagnostics"]["lag_warn"] = 1.0; }, "diagnostics.lag_warn",
      "1");
  add("on_shutdown_png_given_number", [](XmlRpcValue& v) { v["on_shutdown"]["top_view_png"] = 5; },
      "on_shutdown.top_view_png", "5");
  add("on_shutdown_typo_key", [](XmlRpcValue& v) { v["on_shutdown"]["models_dir"] = str("/m"); },
      "on_shutdown.models_dir", "'/m'");
  add("on_shutdown_not_a_mapping", [](XmlRpcValue& v) { v["on_shutdown"] = str("/tmp"); }, "on_shutdown", "'/tmp'");
  add("noise_floor_at_top_level", [](XmlRpcValue& v) { v["noise_floor_dbm"] = -94.0; }, "noise_floor_dbm", "-94");
  // --- robots
  add("robots_not_a_list", [](XmlRpcValue& v) { v["robots"] = str("husky"); }, "robots", "'husky'");
  add("robots_item_not_a_mapping", [](XmlRpcValue& v) { v["robots"] = list({str("husky")}); }, "robots[0]",
      "'husky'");
  add("robot_missing_id",
      [](XmlRpcValue& v) {
        XmlRpcValue r;
        r["cloud_topics"] = slist({"b/points"});
        v["robots"] = list({robot("a"), r});
      },
      "robots[1].id", "''");
  add("robot_id_given_number",
      [](XmlRpcValue& v) {
        XmlRpcValue r;
        r["id"] = 3;
        v["robots"] = list({r});
      },
      "robots[0].id", "3");
  add("robot_duplicate_id",
      [](XmlRpcValue& v) {
        XmlRpcValue b = robot("a");
        b["radio_id"] = str("other");
        v["robots"] = list({robot("a"), b});
      },
      "robots[1].id", "'a'");
  add("robot_duplicate_radio_id",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a"), b = robot("b");
        a["radio_id"] = str("r");
        b["radio_id"] = str("r");
        v["robots"] = list({a, b});
      },
      "robots[1].radio_id", "'r'");
  add("robot_default_radio_id_taken",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["radio_id"] = str("b");
        v["robots"] = list({a, robot("b")});
      },
      "robots[1].radio_id", "'b'");
  add("robot_bad_pose_source",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["pose_source"] = str("gps");
        v["robots"] = list({a});
      },
      "robots[0].pose_source", "'gps'");
  add("robot_pose_empty_topic",
      [](XmlRpcValue& v) {
        XmlRpcValue b = robot("b");
        b["pose_source"] = str("pose");
        b["pose_topic"] = str("");
        v["robots"] = list({robot("a"), b});
      },
      "robots[1].pose_topic", "''");
  add("robot_pose_absolute_topic",
      [](XmlRpcValue& v) {
        XmlRpcValue b = robot("b");
        b["pose_source"] = str("pose");
        b["pose_topic"] = str("/b/pose");
        v["robots"] = list({b});
      },
      "robots[0].pose_topic", "'/b/pose'");
  add("robot_cloud_topic_absolute",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["cloud_topics"] = slist({"/a/points"});
        v["robots"] = list({a});
      },
      "robots[0].cloud_topics[0]", "'/a/points'");
  add("robot_cloud_topic_private",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["cloud_topics"] = slist({"~points"});
        v["robots"] = list({a});
      },
      "robots[0].cloud_topics[0]", "'~points'");
  add("robot_odometry_bad_topic",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["pose_source"] = str("odometry");
        a["pose_topic"] = str("odom topic");
        v["robots"] = list({a});
      },
      "robots[0].pose_topic", "'odom topic'");
  add("robot_antenna_offset_two_elements",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["antenna_offset_m"] = dlist({0.0, 0.25});
        v["robots"] = list({a});
      },
      "robots[0].antenna_offset_m", "0.25");
  add("robot_antenna_offset_element_string",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        XmlRpcValue off = dlist({0.0, 0.0, 0.0});
        off[1] = str("up");
        a["antenna_offset_m"] = off;
        v["robots"] = list({a});
      },
      "robots[0].antenna_offset_m[1]", "'up'");
  add("robot_antenna_offset_too_far",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["antenna_offset_m"] = dlist({0.0, 0.0, 11.0});
        v["robots"] = list({a});
      },
      "robots[0].antenna_offset_m", "11");
  add("robot_cloud_topic_twice_across_robots",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a"), b = robot("b");
        a["cloud_topics"] = slist({"a/points"});
        b["cloud_topics"] = slist({"b/points", "a/points"});
        v["robots"] = list({a, b});
      },
      "robots[1].cloud_topics[1]", "'a/points'");
  add("robot_keyframes_without_keyed_scans",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["pose_source"] = str("keyframes");
        a["pose_graph_topic"] = str("a/pose_graph");
        v["robots"] = list({a});
      },
      "robots[0].pose_source", "keyframes");
  add("robot_keyed_scan_topic_is_a_cloud_topic",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["cloud_topics"] = slist({"a/points"});
        a["keyed_scan_topic"] = str("a/points");
        v["robots"] = list({a});
      },
      "robots[0].keyed_scan_topic", "'a/points'");
  add("robot_pose_graph_topic_absolute",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["pose_graph_topic"] = str("/a/pose_graph");
        v["robots"] = list({a});
      },
      "robots[0].pose_graph_topic", "'/a/pose_graph'");
  add("scan_store_quantum_short_of_max_range",
      [](XmlRpcValue& v) { v["scan_store"]["point_quantum_m"] = 0.001; }, "scan_store.point_quantum_m", "0.001");
  add("robot_cloud_topic_twice_in_one_robot",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["cloud_topics"] = slist({"p", "p"});
        v["robots"] = list({a});
      },
      "robots[0].cloud_topics[1]", "'p'");
  add("robot_cloud_topics_not_a_list",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["cloud_topics"] = str("/a/points");
        v["robots"] = list({a});
      },
      "robots[0].cloud_topics", "'/a/points'");
  add("robot_cloud_topic_given_number",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["cloud_topics"] = dlist({4.5});
        v["robots"] = list({a});
      },
      "robots[0].cloud_topics[0]", "4.5");
  add("robot_power_too_high",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["tx_power_dbm"] = 45.0;
        v["robots"] = list({a});
      },
      "robots[0].tx_power_dbm", "45");
  add("robot_power_too_low",
      [](XmlRpcValue& v) {
        XmlRpcValue b = robot("b");
        b["tx_power_dbm"] = -31;
        v["robots"] = list({robot("a"), b});
      },
      "robots[1].tx_power_dbm", "-31");
  add("robot_frame_empty",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["frame"] = str("");
        v["robots"] = list({a});
      },
      "robots[0].frame", "''");
  add("robot_typo_key",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("a");
        a["radioid"] = str("x");
        v["robots"] = list({a});
      },
      "robots[0].radioid", "'x'");
  // --- static_radios
  add("static_radio_missing_position",
      [](XmlRpcValue& v) { v["static_radios"] = list({robot("base")}); }, "static_radios[0].position_m", "(missing)");
  add("static_radio_kind_robot",
      [](XmlRpcValue& v) {
        XmlRpcValue s = staticRadio("base", 0, 0, 1);
        s["kind"] = str("robot");
        v["static_radios"] = list({s});
      },
      "static_radios[0].kind", "'robot'");
  add("static_radio_position_nan",
      [](XmlRpcValue& v) { v["static_radios"] = list({staticRadio("base", 0.0, kNaN, 1.0)}); },
      "static_radios[0].position_m", "nan");
  add("static_radio_position_absurd",
      [](XmlRpcValue& v) { v["static_radios"] = list({staticRadio("base", 1e9, 0.0, 1.0)}); },
      "static_radios[0].position_m", "1e+09");
  add("static_radio_position_four_elements",
      [](XmlRpcValue& v) {
        XmlRpcValue s = staticRadio("base", 0, 0, 1);
        s["position_m"] = dlist({1.0, 2.0, 3.0, 4.25});
        v["static_radios"] = list({s});
      },
      "static_radios[0].position_m", "4.25");
  add("static_radio_position_element_string",
      [](XmlRpcValue& v) {
        XmlRpcValue s = staticRadio("base", 0, 0, 1);
        s["position_m"][2] = str("high");
        v["static_radios"] = list({s});
      },
      "static_radios[0].position_m[2]", "'high'");
  add("static_radio_id_is_a_robot_radio_id",
      [](XmlRpcValue& v) {
        XmlRpcValue a = robot("husky");
        a["radio_id"] = str("r1");
        v["robots"] = list({a});
        v["static_radios"] = list({staticRadio("base", 0, 0, 1), staticRadio("r1", 5, 0, 1)});
      },
      "static_radios[1].id", "'r1'");
  add("static_radio_id_is_a_robot_default_radio_id",
      [](XmlRpcValue& v) {
        v["robots"] = list({robot("husky")});
        v["static_radios"] = list({staticRadio("husky", 0, 0, 1)});
      },
      "static_radios[0].id", "'husky'");
  add("static_radio_duplicate_id",
      [](XmlRpcValue& v) { v["static_radios"] = list({staticRadio("b", 0, 0, 1), staticRadio("b", 1, 0, 1)}); },
      "static_radios[1].id", "'b'");
  add("static_radio_missing_id",
      [](XmlRpcValue& v) {
        XmlRpcValue s;
        s["position_m"] = dlist({0.0, 0.0, 1.0});
        v["static_radios"] = list({s});
      },
      "static_radios[0].id", "''");
  add("static_radio_bad_kind",
      [](XmlRpcValue& v) {
        XmlRpcValue s = staticRadio("base", 0, 0, 1);
        s["kind"] = str("tower");
        v["static_radios"] = list({s});
      },
      "static_radios[0].kind", "'tower'");
  add("static_radio_power_too_high",
      [](XmlRpcValue& v) {
        XmlRpcValue s = staticRadio("base", 0, 0, 1);
        s["tx_power_dbm"] = 50;
        v["static_radios"] = list({s});
      },
      "static_radios[0].tx_power_dbm", "50");
  add("static_radio_typo_key",
      [](XmlRpcValue& v) {
        XmlRpcValue s = staticRadio("base", 0, 0, 1);
        s["tx_power"] = 10;
        v["static_radios"] = list({s});
      },
      "static_radios[0].tx_power", "10");
  return c;
}

class BadParam : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadParam, ThrowsParamErrorNamingTheKeyAndTheValue) {
  const BadCase& c = GetParam();
  XmlRpcValue root = emptyStruct();
  c.set(root);
  const std::string msg = paramErrorOf(root);
  const std::string prefix = c.key + " = ";
  ASSERT_EQ(msg.compare(0, prefix.size(), prefix), 0) << "expected a message starting with '" << prefix
                                                      << "', got: " << msg;
  EXPECT_NE(msg.find(c.value, prefix.size()), std::string::npos)
      << "the value '" << c.value << "' is not named after the key in: " << msg;
  EXPECT_NE(msg.find(": ", prefix.size()), std::string::npos) << "no requirement in: " << msg;
}

INSTANTIATE_TEST_SUITE_P(Table, BadParam, ::testing::ValuesIn(badCases()),
                         [](const ::testing::TestParamInfo<BadCase>& info) { return info.param.name; });

TEST(BadParamTable, CoversEverySection) {
  const std::vector<BadCase> cases = badCases();
  EXPECT_GE(cases.size(), 25u);
  std::set<std::string> names;
  for (const BadCase& c : cases) EXPECT_TRUE(names.insert(c.name).second) << "duplicate case " << c.name;
  for (const char* section : {"map.", "features.", "sampling.", "learning.", "learning.mlp.", "signal_map.",
                              "top_view.", "robots[", "static_radios["}) {
    bool found = false;
    for (const BadCase& c : cases) found = found || c.key.rfind(section, 0) == 0;
    EXPECT_TRUE(found) << "no case for " << section;
  }
}

TEST(ParseNodeParams, ErrorTypeIsParamError) {
  XmlRpcValue root;
  root["map"]["resolution_m"] = 0.05;
  EXPECT_THROW(parseNodeParams(root), ParamError);
  XmlRpcValue typo;
  typo["map"]["resolutoin_m"] = 0.5;
  EXPECT_THROW(parseNodeParams(typo), ParamError);
}

// ---------------------------------------------------------------------------
// config/propeml.yaml

/// Runs `command`, returns its stdout; `*status` = pclose status.
std::string runCommand(const std::string& command, int* status) {
  std::string out;
  FILE* f = popen(command.c_str(), "r");
  if (!f) {
    *status = -1;
    return out;
  }
  char buf[4096];
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
  *status = pclose(f);
  return out;
}

/// The yaml file as a parameter tree, via /usr/bin/python3 and XML-RPC
/// (python's xmlrpc.client marshals int / float / bool / str / list / dict
/// exactly as rosparam sends them to the parameter server).
/// mode "rosparam": rosparam.load_file, what roslaunch's <rosparam command="load"> does (YAML 1.1, PyYAML).
/// mode "yaml12": PyYAML safe_load plus YAML 1.2 floats (an exponent without a sign, e.g. 2.4e9, is a float).
XmlRpcValue yamlToXmlRpc(const std::string& path, const std::string& mode) {
  const std::string script =
      "import sys, xmlrpc.client\n"
      "mode, path = sys.argv[1], sys.argv[2]\n"
      "if mode == \"rosparam\":\n"
      "    import rosparam\n"
      "    data = rosparam.load_file(path)[0][0]\n"
      "else:\n"
      "    import re, yaml\n"
      "    L = yaml.SafeLoader\n"
      "    L.add_implicit_resolver(\"tag:yaml.org,2002:float\",\n"
      "        re.compile(r\"^[-+]?([0-9]+([.][0-9]*)?|[.][0-9]+)[eE][-+]?[0-9]+$\"), list(\"-+0123456789.\"))\n"
      "    data = yaml.load(open(path), Loader=L)\n"
      "sys.stdout.write(xmlrpc.client.dumps((data,)))\n";
  int status = 0;
  const std::string xml = runCommand("/usr/bin/python3 -c '" + script + "' " + mode + " '" + path + "'", &status);
  EXPECT_EQ(status, 0) << "python3 failed converting " << path << " (" << mode << ")";
  const std::size_t at = xml.find("<value>");
  EXPECT_NE(at, std::string::npos) << "no XML-RPC value in: " << xml;
  if (at == std::string::npos) return XmlRpcValue();
  int offset = int(at);
  XmlRpcValue v(xml, &offset);
  EXPECT_EQ(v.getType(), XmlRpcValue::TypeStruct) << xml;
  return v;
}

void expectConfigIsTheDefaults(const XmlRpcValue& tree) {
  ASSERT_EQ(tree.getType(), XmlRpcValue::TypeStruct);
  NodeParams p;
  try {
    p = parseNodeParams(tree);
  } catch (const ParamError& e) {
    FAIL() << "config/propeml.yaml is refused: " << e.what();
  }
  expectSameParams(p, NodeParams());
  EXPECT_TRUE(p.robots.empty());
  EXPECT_TRUE(p.static_radios.empty());
}

TEST(ConfigYaml, DocumentsEveryKey) {
  const XmlRpcValue tree = yamlToXmlRpc(PROPEML_CONFIG_YAML, "yaml12");
  std::set<std::string> in_yaml, every_key;
  leafKeys(tree, "", in_yaml);
  leafKeys(everyKeyNonDefault(), "", every_key);
  EXPECT_EQ(in_yaml, every_key);
  // the value types the loader needs (an int for an int key, a double written with a point or an exponent)
  XmlRpcValue t = tree;
  EXPECT_EQ(t["features"]["carrier_frequency_hz"].getType(), XmlRpcValue::TypeDouble);
  EXPECT_EQ(t["learning"]["mlp"]["epsilon"].getType(), XmlRpcValue::TypeDouble);
  EXPECT_EQ(t["learning"]["epochs"].getType(), XmlRpcValue::TypeInt);
  EXPECT_EQ(t["map"]["one_ray_per_end_voxel"].getType(), XmlRpcValue::TypeBoolean);
  EXPECT_EQ(t["learning"]["models_directory"].getType(), XmlRpcValue::TypeString);
  EXPECT_EQ(t["robots"].getType(), XmlRpcValue::TypeArray);
}

TEST(ConfigYaml, ParsesToExactlyTheDefaults) {
  expectConfigIsTheDefaults(yamlToXmlRpc(PROPEML_CONFIG_YAML, "yaml12"));
}

// What the node gets from `roslaunch propeml propeml.launch`: rosparam (PyYAML,
// YAML 1.1) loads the file into the parameter server.
TEST(ConfigYaml, LoadedByRosparamParsesToExactlyTheDefaults) {
  expectConfigIsTheDefaults(yamlToXmlRpc(PROPEML_CONFIG_YAML, "rosparam"));
}

// config/robots.example.yaml, the commented team the README's quick start
// copies: loaded as roslaunch loads robots_config (rosparam) on top of
// config/propeml.yaml, parsed by the node's own loader; every key is read
// into its field, and every key line of it carries a comment.
TEST(RobotsExampleYaml, LoadsWithTheNodesLoader) {
  XmlRpcValue tree = yamlToXmlRpc(PROPEML_CONFIG_YAML, "rosparam");
  const XmlRpcValue team = yamlToXmlRpc(PROPEML_ROBOTS_EXAMPLE_YAML, "rosparam");
  ASSERT_EQ(team.getType(), XmlRpcValue::TypeStruct);
  for (auto it = const_cast<XmlRpcValue&>(team).begin(); it != const_cast<XmlRpcValue&>(team).end(); ++it) {
    tree[it->first] = it->second;  // rosparam load: the second file's keys replace the first's
  }
  NodeParams p;
  try {
    p = parseNodeParams(tree);
  } catch (const ParamError& e) {
    FAIL() << "config/robots.example.yaml is refused: " << e.what();
  }
  ASSERT_EQ(p.robots.size(), 2u);
  const RobotParams& tf_robot = p.robots[0];
  EXPECT_EQ(tf_robot.id, "husky1");
  EXPECT_EQ(tf_robot.pose_source, PoseSource::kTf);
  EXPECT_EQ(tf_robot.frame, "husky1/base_link");
  EXPECT_EQ(tf_robot.antenna_offset_m, Eigen::Vector3d(0.0, 0.0, 0.5));
  EXPECT_EQ(tf_robot.cloud_topics, std::vector<std::string>({"husky1/velodyne_points"}));
  const RobotParams& odom_robot = p.robots[1];
  EXPECT_EQ(odom_robot.id, "spot1");
  EXPECT_EQ(odom_robot.radio_id, "spot1_radio");
  EXPECT_EQ(odom_robot.tx_power_dbm, 17.0);
  EXPECT_EQ(odom_robot.pose_source, PoseSource::kOdometry);
  EXPECT_EQ(odom_robot.frame, "spot1/body");
  EXPECT_EQ(odom_robot.pose_topic, "spot1/odom");
  ASSERT_EQ(p.static_radios.size(), 2u);
  EXPECT_EQ(p.static_radios[0].id, "base");
  EXPECT_EQ(p.static_radios[0].kind, RadioKind::kBase);
  EXPECT_EQ(p.static_radios[0].position_m, Eigen::Vector3d(0.0, 0.0, 1.5));
  EXPECT_EQ(p.static_radios[1].id, "relay1");
  EXPECT_EQ(p.static_radios[1].kind, RadioKind::kRelay);
  EXPECT_EQ(p.static_radios[1].position_m, Eigen::Vector3d(25.0, 4.0, 1.0));
  // the rest is config/propeml.yaml's: the defaults
  NodeParams rest = p;
  rest.robots.clear();
  rest.static_radios.clear();
  expectSameParams(rest, NodeParams());

  std::ifstream in(PROPEML_ROBOTS_EXAMPLE_YAML);
  ASSERT_TRUE(in) << PROPEML_ROBOTS_EXAMPLE_YAML;
  std::string line;
  int n = 0, keys = 0;
  while (std::getline(in, line)) {
    ++n;
    const auto first = line.find_first_not_of(" -");
    if (first == std::string::npos || line[first] == '#') continue;
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    const bool section = line.find_first_not_of(' ', colon + 1) == std::string::npos;  // robots:, static_radios:
    if (section) continue;
    ++keys;
    EXPECT_NE(line.find(" # ", colon), std::string::npos) << "line " << n << " has no comment: " << line;
  }
  EXPECT_GE(keys, 20);
}

}  // namespace
}  // namespace propeml

namespace propeml {
namespace {

template <class P>
void expectReferenceRows(const std::string& reference, const std::string& section) {
  for (const ParamDecl<P>& d : paramTable<P>()) {
    const std::string row = markdownRow(d, section);
    EXPECT_NE(reference.find(row + "\n"), std::string::npos) << "docs/reference.md lacks the row (or it differs):\n"
                                                              << row;
  }
}

// The node's own keys have tables like the core's: the reference's rows are
// printed from them, and a value outside a table's range is refused naming it.
TEST(NodeParamTables, ReferenceRowsAreTheTables) {
  const std::string reference = test::readFile(PROPEML_REFERENCE_MD);
  ASSERT_FALSE(reference.empty());
  expectReferenceRows<NodeParams>(reference, "");
  expectReferenceRows<NodeSamplingParams>(reference, "sampling/");
  expectReferenceRows<ShutdownParams>(reference, "on_shutdown/");
}

TEST(NodeParamTables, EveryNumericKeyOfTheTablesIsCheckedAtItsBounds) {
  for (const ParamDecl<NodeParams>& d : paramTable<NodeParams>()) {
    if (!d.numeric()) continue;
    for (const double bad : {d.range.lo - 1.0, d.range.hi + 1.0}) {
      XmlRpc::XmlRpcValue root;
      if (d.member.index() == 1) {
        root[d.key] = static_cast<int>(bad);
      } else {
        root[d.key] = bad;
      }
      try {
        parseNodeParams(root);
        ADD_FAILURE() << d.key << " = " << bad << " was accepted";
      } catch (const ParamError& e) {
        EXPECT_EQ(std::string(e.what()).rfind(d.key + " = ", 0), 0u) << e.what();
      }
    }
  }
}

}  // namespace
}  // namespace propeml
