#include "propeml/param_table.h"

#include <cstdio>
#include <cstdlib>

#include "propeml/link_features.h"
#include "propeml/mission.h"
#include "propeml/mlp.h"
#include "propeml/occupancy_map.h"
#include "propeml/online_learner.h"
#include "propeml/prediction.h"
#include "propeml/radio_graph.h"
#include "propeml/relay_planning.h"
#include "propeml/replay.h"
#include "propeml/signal_map.h"
#include "propeml/top_view.h"

namespace propeml {

namespace {

/// The shortest text of v that reads back exactly, in exponent form (1.5e+06
/// -> mantissa "1.5", exponent "6") or fixed form ("0.45", "60").
void shortest(double v, bool exponent, std::string& mant, std::string& exp) {
  char buf[64];
  for (int prec = 0; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof buf, exponent ? "%.*e" : "%.*f", prec, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  std::string s = buf;
  const std::size_t e = s.find('e');
  mant = s.substr(0, e);
  exp.clear();
  if (e == std::string::npos) return;
  exp = s.substr(e + 1);
  std::string sign = exp[0] == '-' ? "-" : "";
  exp = exp.substr(1);
  while (exp.size() > 1 && exp[0] == '0') exp = exp.substr(1);
  exp = sign + exp;
}

bool wantsExponent(double v, double big) { return std::fabs(v) >= big || (v != 0.0 && std::fabs(v) < 1e-4); }

}  // namespace

std::string formatParamNumber(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  std::string mant, exp;
  const bool e = wantsExponent(v, 1e5);
  shortest(v, e, mant, exp);
  return e ? mant + "e" + exp : mant;
}

std::string formatYamlDouble(double v) {
  if (!std::isfinite(v)) return formatParamNumber(v);
  std::string mant, exp;
  const bool e = wantsExponent(v, 1e6);
  shortest(v, e, mant, exp);
  if (mant.find('.') == std::string::npos) mant += ".0";
  if (!e) return mant;
  return mant + "e" + (exp[0] == '-' ? exp : "+" + exp);
}

std::string ParamRange::text() const {
  const bool has_lo = std::isfinite(lo), has_hi = std::isfinite(hi);
  if (has_lo && has_hi) {
    return std::string(lo_open ? "(" : "[") + formatParamNumber(lo) + ", " + formatParamNumber(hi) +
           (hi_open ? ")" : "]");
  }
  if (has_lo) return std::string(lo_open ? "> " : ">= ") + formatParamNumber(lo);
  if (has_hi) return std::string(hi_open ? "< " : "<= ") + formatParamNumber(hi);
  return "";
}

using R = ParamRange;

void MlpParams::validate() const { checkRanges(*this, "mlp."); }

template <>
const ParamTable<MapParams>& paramTable<MapParams>() {
  using P = MapParams;
  static const ParamTable<P> t = {
      {"resolution_m", &P::resolution_m, R::closed(0.2, 1.5), "m", "Voxel edge", ""},
      {"prob_hit", &P::prob_hit, R::open(0.5, 1.0), "", "Occupancy probability of a scan end point's voxel", ""},
      {"prob_miss", &P::prob_miss, R::open(0.0, 0.5), "", "... of a voxel a ray passes through", ""},
      {"clamping_min", &P::clamping_min, R::open(0.0, 0.5), "", "Log-odds clamping bounds, as probabilities", ""},
      {"clamping_max", &P::clamping_max, R::open(0.5, 1.0), "", "", ""},
      {"max_range_m", &P::max_range_m, R::leftOpen(0.0, 1000.0), "m",
       "Longer rays clear free space up to here and mark nothing", ""},
      {"free_threshold", &P::free_threshold, R::open(0.0, 1.0), "",
       "p <= this: free (>= clamping_min, < occupied_threshold)", ""},
      {"occupied_threshold", &P::occupied_threshold, R::open(0.0, 1.0), "",
       "p >= this: occupied, between: maybe occupied (<= clamping_max)", ""},
      {"one_ray_per_end_voxel", &P::one_ray_per_end_voxel, R::any(), "",
       "Cast one ray per end voxel instead of per point (dense LiDARs: several x faster; every hit kept, a few free "
       "voxels miss an update). See README \"Speed\".",
       ""},
      {"surface_planes", &P::surface_planes, R::any(), "",
       "A plane fitted to each voxel's LiDAR hits: a line of sight is blocked only where it meets the surface "
       "(antennas near floors, walls, ceilings); off: every occupied voxel is solid. See docs/propem.md \"Surfaces "
       "inside voxels\"",
       ""},
      {"surface_max_thickness_m", &P::surface_max_thickness_m, R::closed(0.005, 1.0), "m",
       "Hits farther than this (RMS) from their fitted plane are no surface: the voxel stays solid", ""},
      {"integration_threads", &P::integration_threads, R::closed(1, 2), "",
       "Threads of one scan's integration: 2 fits the surface planes beside the ray casting (the same map)", ""},
  };
  return t;
}

template <>
const ParamTable<FeatureParams>& paramTable<FeatureParams>() {
  using P = FeatureParams;
  static const ParamTable<P> t = {
      {"carrier_frequency_hz", &P::carrier_frequency_hz, R::open(1e6, 1e12), "Hz",
       "Write exponents with a sign (rosparam reads 2.4e9 as a string)", ""},
      {"min_link_distance_m", &P::min_link_distance_m, R::leftOpen(0.0, 10.0), "m",
       "Shorter links (tx == rx) are refused", ""},
      {"max_link_distance_m", &P::max_link_distance_m, R::closed(1.0, 1e5), "m",
       "Longer links are refused (> min_link_distance_m)", ""},
      {"reflection_floor_db", &P::reflection_floor_db, R::rightOpen(-200.0, 0.0), "dB",
       "Two-ray: lowest reflection term", ""},
      {"floor_search_m", &P::floor_search_m, R::leftOpen(0.0, 1000.0), "m",
       "Two-ray: floor searched this far below an antenna", ""},
      {"default_antenna_height_m", &P::default_antenna_height_m, R::leftOpen(0.0, 100.0), "m",
       "Two-ray: height when no floor is found", ""},
      {"min_antenna_height_m", &P::min_antenna_height_m, R::leftOpen(0.0, 100.0), "m",
       "Two-ray: heights are at least this (antenna inside an occupied voxel)", ""},
      {"sweep_step_voxels", &P::sweep_step_voxels, R::leftOpen(0.0, 10.0), "voxels", "Fresnel-zone sweep step", ""},
      {"fresnel_search_factor", &P::fresnel_search_factor, R::leftOpen(0.0, 10.0), "",
       "Sweep radius in first-Fresnel-zone radii", ""},
      {"max_edge_search_m", &P::max_edge_search_m, R::leftOpen(0.0, 1000.0), "m",
       "Deepest knife edge searched through occupied voxels", ""},
      {"end_clearance_m", &P::end_clearance_m, R::closed(0.0, 5.0), "m",
       "Line of sight: unknown voxels this close to an antenna count as free (an antenna is in air); 0: off", ""},
  };
  return t;
}

template <>
const ParamTable<TrackParams>& paramTable<TrackParams>() {
  using P = TrackParams;
  static const ParamTable<P> t = {
      {"max_pose_gap_s", &P::max_pose_gap_s, R::leftOpen(0.0, 60.0), "s",
       "A robot's position is unknown without a pose within this", ""},
      {"static_outlier_m", &P::static_outlier_m, R::leftOpen(0.0, 1000.0), "m",
       "Mission files only: static radio rows this far off their median", ""},
  };
  return t;
}

template <>
const ParamTable<ReplayParams>& paramTable<ReplayParams>() {
  using P = ReplayParams;
  static const ParamTable<P> t = {
      {"augment", &P::augment, R::any(), "", "Noise-floor samples for links that went silent", ""},
      {"augment_silence_s", &P::augment_silence_s, R::leftOpen(0.0, 3600.0), "s",
       "... silent (no report either way) for this long", ""},
      {"augment_period_s", &P::augment_period_s, R::leftOpen(0.0, 60.0), "s", "... one per pair per this period",
       ""},
  };
  return t;
}

template <>
const ParamTable<MlpParams>& paramTable<MlpParams>() {
  using P = MlpParams;
  static const ParamTable<P> t = {
      {"hidden", &P::hidden, R::closed(1, 1024), "", "Units per hidden layer (must match saved models)", ""},
      {"layers", &P::layers, R::closed(1, 8), "", "Hidden layers (must match saved models)", ""},
      {"learning_rate", &P::learning_rate, R::leftOpen(0.0, 1.0), "", "Adam step size", ""},
      {"beta1", &P::beta1, R::rightOpen(0.0, 1.0), "", "Adam", ""},
      {"beta2", &P::beta2, R::rightOpen(0.0, 1.0), "", "Adam", ""},
      {"epsilon", &P::epsilon, R::open(0.0, 1.0), "", "Adam", ""},
      {"batch_size", &P::batch_size, R::closed(1, 1e6), "", "Examples per Adam step", ""},
      {"max_epochs", &P::max_epochs, R::closed(1, 1e5), "", "Offline training only", ""},
      {"validation_fraction", &P::validation_fraction, R::closed(0.0, 0.9), "",
       "Offline early stopping: share held out", ""},
      {"patience", &P::patience, R::closed(1, 1e5), "", "Epochs without validation gain before stopping", ""},
      {"seed", &P::seed, R::atLeast(0), "", "Weights, shuffling, validation split", ""},
      {"online_holdout_fraction", &P::online_holdout_fraction, R::closed(0.0, 0.9), "",
       "Online update: newest share of the recent samples held back to judge it; 0: no check, always applied", ""},
      {"online_min_gain_db", &P::online_min_gain_db, R::closed(0.0, 100.0), "dB",
       "Online update: applied only if it lowers the held-back MAE by more than this", ""},
      {"online_rehearsal", &P::online_rehearsal, R::closed(0.0, 100.0), "",
       "Online update: older samples of the mission trained on per recent sample (keeps what was learned)", ""},
  };
  return t;
}

template <>
const ParamTable<LearningParams>& paramTable<LearningParams>() {
  using P = LearningParams;
  static const ParamTable<P> t = {
      {"models_directory", &P::models_directory, R::any(), "",
       "Starting models (propeml_eval --save-models DIR); \"\" = untrained (log-distance prior)", ""},
      {"default_model", &P::default_model, R::any(), "",
       "Model of predict_rss with no model name, and of the signal map: simple_path_loss, visibility, "
       "shadowing_heuristic, two_ray, knife_edge, reflection_diffraction, nn_vis, nn_vox, nn_ref, nn_diff, nn_all",
       "a model name"},
      {"update_period_s", &P::update_period_s, R::closed(1.0, 3600.0), "s",
       "Online update period (sample time from the first sample, as propeml_eval --online)", ""},
      {"epochs", &P::epochs, R::closed(1, 1000), "",
       "Most MLP epochs of an update (the held-back newest samples choose how many; none if no count predicts them "
       "better)",
       ""},
      {"window_s", &P::window_s, R::closed(1.0, 3600.0), "s", "MLPs train on the samples of the last window_s", ""},
      {"max_samples", &P::max_samples, R::closed(100, 1e7), "",
       "Samples kept for the conventional refits (oldest dropped)", ""},
      {"threads", &P::threads, R::closed(1, 64), "",
       "Threads of an update (the models train side by side) and of scoring waiting samples; the results do not "
       "depend on it",
       ""},
  };
  return t;
}

template <>
const ParamTable<SignalMapParams>& paramTable<SignalMapParams>() {
  using P = SignalMapParams;
  static const ParamTable<P> t = {
      {"resolution_m", &P::resolution_m, R::leftOpen(0.0, 20.0), "m", "Cell edge (>= map.resolution_m)", ""},
      {"antenna_height_m", &P::antenna_height_m, R::leftOpen(0.0, 5.0), "m",
       "Receiver antenna height above the floor", ""},
      {"floor_search_m", &P::floor_search_m, R::leftOpen(0.0, 20.0), "m",
       "The floor is searched this far below a free voxel", ""},
      {"min_clearance_m", &P::min_clearance_m, R::closed(0.0, 10.0), "m",
       "Headroom a cell needs above its floor (no occupied voxel); 0 = no check", ""},
      {"refresh_period_s", &P::refresh_period_s, R::closed(0.5, 3600.0), "s",
       "Recomputed this often (worker thread)", ""},
      {"connectivity_threshold_dbm", &P::connectivity_threshold_dbm, R::closed(-200.0, 50.0), "dBm",
       "A cell at least this strong has a link", ""},
      {"max_cells", &P::max_cells, R::atLeast(1), "", "Bound on the cells of one refresh", ""},
      {"threads", &P::threads, R::closed(1, 64), "", "Worker threads of one refresh", ""},
  };
  return t;
}

template <>
const ParamTable<TopViewParams>& paramTable<TopViewParams>() {
  using P = TopViewParams;
  static const ParamTable<P> t = {
      {"pixels_per_m", &P::pixels_per_m, R::leftOpen(0.0, 100.0), "px/m", "Scale of the PNG", ""},
      {"rss_min_dbm", &P::rss_min_dbm, R::closed(-300.0, 100.0), "dBm", "Colour scale: weakest", ""},
      {"rss_max_dbm", &P::rss_max_dbm, R::closed(-300.0, 100.0), "dBm", "... strongest (> rss_min_dbm)", ""},
      {"max_image_px", &P::max_image_px, R::closed(512, 16384), "px", "Larger side of the PNG", ""},
      {"title", &P::title, R::any(), "", "Title of the PNG", ""},
  };
  return t;
}

template <>
const ParamTable<UncertaintyParams>& paramTable<UncertaintyParams>() {
  // link_threshold_dbm is no key of its own: the node sets it to
  // signal_map.connectivity_threshold_dbm, propeml_eval to --link-threshold-dbm;
  // nor is carrier_frequency_hz (features.carrier_frequency_hz; propeml_eval:
  // the training mission's).
  using P = UncertaintyParams;
  static const ParamTable<P> t = {
      {"prior_std_db", &P::prior_std_db, R::leftOpen(0.0, 100.0), "dB",
       "Std of an untrained model or of a model file without one (propeml-model/1)", ""},
      {"min_std_db", &P::min_std_db, R::leftOpen(0.0, 50.0), "dB", "The smallest std ever predicted", ""},
      {"aci_step_global", &P::aci_step_global, R::closed(0.0, 1.0), "",
       "Online calibration of the std (adaptive conformal inference): step of the global log scale per measured "
       "sample; 0: the offline scale only",
       ""},
      {"aci_step_bin", &P::aci_step_bin, R::closed(0.0, 1.0), "",
       "... step of a bin's own log scale (line-of-sight class x distance band)", ""},
      {"shrinkage_examples", &P::shrinkage_examples, R::closed(0.0, 1e6), "",
       "Offline: a bin's std is shrunk to the global one as if it had this many more examples", ""},
      {"max_log_scale", &P::max_log_scale, R::leftOpen(0.0, 10.0), "",
       "The online log scales stay within +- this (3: 20x)", ""},
      {"link_step", &P::link_step, R::closed(0.0, 1.0), "",
       "Online recalibration of p_link at signal_map/connectivity_threshold_dbm, step per sample; 0: the Gaussian's "
       "probability",
       ""},
      {"max_waveguide_gain_db", &P::max_waveguide_gain_db, R::closed(0.0, 100.0), "dB",
       "No model predicts a path loss below free space (features.carrier_frequency_hz) minus this: the most a tunnel "
       "gives over free space (path-loss exponents down to ~1.5-1.8 at 2.4 GHz)",
       ""},
      {"unknown_std_db_per_m", &P::unknown_std_db_per_m, R::closed(0.0, 100.0), "dB/m",
       "Std added in quadrature per metre of the line of sight in unknown or maybe-occupied voxels; 0: none", ""},
      {"novelty_std_db", &P::novelty_std_db, R::closed(0.0, 100.0), "dB",
       "Std added per unit of feature-space distance (z-scored) to the nearest link learned from, beyond "
       "novelty_free; 0: none",
       ""},
      {"novelty_free", &P::novelty_free, R::closed(0.0, 100.0), "", "... the distance that adds nothing", ""},
      {"max_unknown_std_db", &P::max_unknown_std_db, R::closed(0.0, 100.0), "dB",
       "The std added for unseen space and novelty together is at most this", ""},
      {"aci_step_unknown", &P::aci_step_unknown, R::closed(0.0, 1.0), "",
       "Online: step of that part's own log scale (<= 0, weighted by its share of the variance); 0: as the map says",
       ""},
  };
  return t;
}

template <>
const ParamTable<RadioGraphParams>& paramTable<RadioGraphParams>() {
  using P = RadioGraphParams;
  static const ParamTable<P> t = {
      {"connectivity_threshold_dbm", &P::connectivity_threshold_dbm, R::closed(-200.0, 50.0), "dBm",
       "A link is up when its RSS is at least this (both directions)", ""},
      {"measurement_window_s", &P::measurement_window_s, R::closed(0.0, 3600.0), "s",
       "RSS reports of a pair newer than this count for its edge", ""},
      {"measurement_std_db", &P::measurement_std_db, R::leftOpen(0.0, 50.0), "dB", "Noise of one RSS report", ""},
      {"min_p_link", &P::min_p_link, R::rightOpen(0.0, 1.0), "", "Edges less probable than this are left out of paths",
       ""},
  };
  return t;
}

template <>
const ParamTable<CellGraphParams>& paramTable<CellGraphParams>() {
  using P = CellGraphParams;
  static const ParamTable<P> t = {
      {"resolution_m", &P::resolution_m, R::leftOpen(0.0, 20.0), "m", "Cell edge (signal_map.resolution_m)", ""},
      {"max_step_m", &P::max_step_m, R::leftOpen(0.0, 10.0), "m",
       "Largest height difference between neighbouring cells a robot drives", ""},
      {"snap_distance_m", &P::snap_distance_m, R::leftOpen(0.0, 100.0), "m",
       "A query position is snapped to the nearest cell within this", ""},
  };
  return t;
}

template <>
const ParamTable<RelayAdviceParams>& paramTable<RelayAdviceParams>() {
  using P = RelayAdviceParams;
  static const ParamTable<P> t = {
      {"p_drop", &P::p_drop, R::leftOpen(0.0, 1.0), "", "A relay is dropped only where its own connection is at least this",
       ""},
      {"p_min", &P::p_min, R::leftOpen(0.0, 1.0), "", "A cell counts as connected at this probability", ""},
      {"p_keep", &P::p_keep, R::leftOpen(0.0, 1.0), "",
       "Above this the robot's own connection is comfortable: keep exploring (>= p_drop)", ""},
      {"max_candidates", &P::max_candidates, R::closed(1, 10000), "", "Candidate drop cells evaluated", ""},
      {"max_link_distance_m", &P::max_link_distance_m, R::leftOpen(0.0, 1e4), "m",
       "Cells farther than this from a candidate are not counted as covered by it", ""},
      {"goal_radius_m", &P::goal_radius_m, R::leftOpen(0.0, 1000.0), "m",
       "With goals: the cells within this of a goal are what should stay connected", ""},
      {"publish_period_s", &P::publish_period_s, R::closed(0.5, 3600.0), "s",
       "~relay_advice: each robot's advice is published this often (worker thread)", ""},
      {"min_static_spacing_m", &P::min_static_spacing_m, R::closed(0.0, 1000.0), "m",
       "No drop cell within this of a base or relay (it would connect little new)", ""},
      {"ahead_share", &P::ahead_share, R::leftOpen(0.0, 1.0), "",
       "With goals: drop now while still well connected when this share of the goal cells is not connected", ""},
      {"pace_share", &P::pace_share, R::closed(0.0, 10.0), "",
       "With a budget: an early drop waits pace_share x (time left / relays left) after the last", ""},
  };
  return t;
}

}  // namespace propeml
