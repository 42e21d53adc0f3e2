// libFuzzer target: the PCD reader (loadPcd: ascii, binary,
// binary_compressed). The input is the file. A file that loads is written
// back with savePcd and read again: the same points (bit for bit) must return.
#include <cstdint>
#include <cstring>
#include <string>

#include "fuzz_util.h"
#include "propeml/io/io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string in_path = propeml_fuzz::scratchDir() + "/in.pcd";
  static const std::string out_path = propeml_fuzz::scratchDir() + "/out.pcd";
  propeml_fuzz::writeFile(in_path, data, size);
  auto pts = propeml::loadPcd(in_path);
  if (!pts) return 0;
  if (!propeml::savePcd(out_path, pts.value())) propeml_fuzz::fail("savePcd of loaded points failed");
  auto again = propeml::loadPcd(out_path);
  if (!again) propeml_fuzz::fail("a saved cloud does not load: " + again.error());
  if (again->size() != pts->size() ||
      (!pts->empty() && std::memcmp(again->data(), pts->data(), pts->size() * sizeof(Eigen::Vector3f)) != 0)) {
    propeml_fuzz::fail("points changed by a save/load round trip");
  }
  return 0;
}
