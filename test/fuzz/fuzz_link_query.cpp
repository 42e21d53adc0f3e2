// libFuzzer target: what the node's get_link_features and predict_rss
// services compute, with random and extreme request values. The service
// handlers are members of PropemlNode, which needs a roscore; they check that
// both ends are finite and within query_margin_m of the mapped box and that
// tx_power_dbm is in [-100, 100], then call LinkFeatureExtractor::compute and
// every model's predict. This target calls those functions directly, on a
// tunnel map, WITHOUT the handlers' margin check (any end, however far or
// odd, reaches the extractor): an answer must be an error or finite
// features, and every model's prediction must be finite.
#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "fuzz_util.h"
#include "propeml/learning/evaluation.h"
#include "propeml/features/link_features.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/io/synthetic.h"

namespace {

struct World {
  propeml::OccupancyMap map;
  propeml::LinkFeatureExtractor extractor;
  propeml::ModelSet models;
  World() {
    const propeml::BoxWorld tunnel = propeml::straightTunnel(40.0, 4.0, 3.0);
    propeml::LidarModel lidar;
    lidar.azimuth_steps = 256;
    for (double x = 2.0; x < 40.0; x += 6.0) {
      const Eigen::Vector3d o(x, 0.0, 1.0);
      if (!map.insertScan(o, propeml::simulateScan(tunnel, o, lidar, 1))) propeml_fuzz::fail("fixture scan");
    }
    auto trained = propeml::ModelSet::load(PROPEML_FUZZ_MODELS_DIR);  // the demo's trained models
    if (trained) {
      models = std::move(trained.value());
    } else {
      auto fresh = propeml::ModelSet::create(propeml::MlpParams());
      if (!fresh) propeml_fuzz::fail("ModelSet::create: " + fresh.error());
      models = std::move(fresh.value());
    }
  }
};

double coordinate(FuzzedDataProvider& in) {
  static const double kSpecial[] = {0.0,
                                    -0.0,
                                    1e-310,
                                    0.25,  // a voxel boundary
                                    16383.75,
                                    16384.0,
                                    -16384.0,
                                    32767.5,
                                    32768.0,
                                    -32768.5,
                                    1e9,
                                    -1e9,
                                    std::numeric_limits<double>::max(),
                                    std::numeric_limits<double>::lowest(),
                                    std::numeric_limits<double>::infinity(),
                                    -std::numeric_limits<double>::infinity(),
                                    std::numeric_limits<double>::quiet_NaN()};
  switch (in.ConsumeIntegralInRange<int>(0, 3)) {
    case 0:
      return in.ConsumeFloatingPointInRange(-5.0, 45.0);  // in and around the tunnel
    case 1:
      return kSpecial[in.ConsumeIntegralInRange<std::size_t>(0, std::size(kSpecial) - 1)];
    case 2:
      return in.ConsumeFloatingPointInRange(-3000.0, 3000.0);
    default:
      return in.ConsumeFloatingPoint<double>();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static World w;
  FuzzedDataProvider in(data, size);
  Eigen::Vector3d tx, rx;
  for (int i = 0; i < 3; ++i) tx[i] = coordinate(in);
  if (in.ConsumeBool()) {
    for (int i = 0; i < 3; ++i) rx[i] = coordinate(in);
  } else {  // near tx: degenerate and short links
    for (int i = 0; i < 3; ++i) rx[i] = tx[i] + in.ConsumeFloatingPointInRange(-0.1, 0.1);
  }
  auto f = w.extractor.compute(w.map, tx, rx);
  if (!f) {
    if (f.error().empty()) propeml_fuzz::fail("an error without a message");
    return 0;
  }
  const propeml::FeatureParams& p = w.extractor.params();
  if (!tx.allFinite() || !rx.allFinite()) propeml_fuzz::fail("features of a non-finite end");
  if (!(f->distance_m >= p.min_link_distance_m && f->distance_m <= p.max_link_distance_m)) {
    propeml_fuzz::fail("link length outside [min_link_distance_m, max_link_distance_m]");
  }
  const auto names = propeml::linkFeatureNames();
  const auto values = propeml::linkFeatureValues(f.value());
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) propeml_fuzz::fail("feature " + names[i] + " is not finite");
  }
  if (f->n_free < 0 || f->n_occupied < 0 || f->n_maybe < 0 || f->n_unknown < 0 || f->n_voxels() < 1) {
    propeml_fuzz::fail("voxel counts");
  }
  const double tx_power_dbm = in.ConsumeFloatingPointInRange(-100.0, 100.0);
  for (const auto& m : w.models.models()) {
    const double pl = m->predict(f.value());
    if (!std::isfinite(pl) || !std::isfinite(tx_power_dbm - pl)) propeml_fuzz::fail(m->name() + ": prediction not finite");
  }
  return 0;
}
