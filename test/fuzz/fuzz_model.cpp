// libFuzzer target: the model file reader (loadModel: conventional models and
// MLPs). The input is the file. A model that loads must predict a finite path
// loss for finite features (PathLossModel::predict) and survive a save/load
// round trip with the same predictions.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "fuzz_util.h"
#include "propeml/models/models.h"

namespace {

std::vector<propeml::LinkFeatureSet> probes() {
  std::vector<propeml::LinkFeatureSet> out;
  out.emplace_back();  // all zero
  propeml::LinkFeatureSet f;
  f.distance_m = 25.0;
  f.log10_distance = std::log10(25.0);
  f.n_free = 40;
  f.n_occupied = 3;
  f.n_maybe = 2;
  f.n_unknown = 5;
  f.not_free_length_m = 4.0;
  f.strictly_not_visible = true;
  f.reflection_loss_db = -3.0;
  f.max_v = 1.2;
  f.diffraction_loss_db = 14.0;
  out.push_back(f);
  propeml::LinkFeatureSet g = f;  // the extremes the extractor can produce
  g.distance_m = 2000.0;
  g.log10_distance = std::log10(2000.0);
  g.n_free = 0;
  g.n_occupied = 0;
  g.n_unknown = 16000;
  g.not_free_length_m = 2000.0;
  g.reflection_loss_db = -40.0;
  g.max_v = 1e3;
  g.diffraction_loss_db = 80.0;
  out.push_back(g);
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string in_path = propeml_fuzz::scratchDir() + "/in.model";
  static const std::string out_path = propeml_fuzz::scratchDir() + "/out.model";
  static const std::vector<propeml::LinkFeatureSet> fs = probes();
  propeml_fuzz::writeFile(in_path, data, size);
  auto m = propeml::loadModel(in_path);
  if (!m) return 0;
  const propeml::PathLossModel& model = *m.value();
  std::vector<double> before;
  for (const auto& f : fs) {
    const double p = model.predict(f);
    if (!std::isfinite(p)) propeml_fuzz::fail(model.name() + " predicts a non-finite path loss");
    before.push_back(p);
  }
  for (const auto& [k, v] : model.parameters()) {
    if (!std::isfinite(v)) propeml_fuzz::fail(model.name() + " parameter " + k + " is not finite");
  }
  if (const propeml::Expected<void> saved = model.save(out_path); !saved) {
    propeml_fuzz::fail("save of a loaded model failed: " + saved.error());
  }
  auto again = propeml::loadModel(out_path);
  if (!again) propeml_fuzz::fail("a saved model does not load: " + again.error());
  if (again.value()->name() != model.name()) propeml_fuzz::fail("model name changed by a round trip");
  for (std::size_t i = 0; i < fs.size(); ++i) {
    if (again.value()->predict(fs[i]) != before[i]) propeml_fuzz::fail(model.name() + ": prediction changed by a round trip");
  }
  return 0;
}
