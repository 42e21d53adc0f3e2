#pragma once
// Helpers shared by the test binaries.
#include <gtest/gtest.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <system_error>

namespace propeml {
namespace test {

/// Non-finite inputs for the tests of bad values (one definition: the ROS
/// unit tests are a unity build, where two files' file-scope constants of
/// the same name would collide in one batch).
inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
inline constexpr double kInf = std::numeric_limits<double>::infinity();
inline constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();
inline constexpr float kInff = std::numeric_limits<float>::infinity();

/// A fresh directory under /tmp, removed with everything in it when the
/// object goes out of scope. Keep the object (not a copy of its path) alive
/// for as long as the test uses the files: binding a temporary to a string,
/// `std::string d = test::tempDir();`, does not compile (it would remove the
/// directory at once).
class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/propeml_test_XXXXXX";
    if (!mkdtemp(tmpl)) throw std::runtime_error(std::string("mkdtemp failed: ") + std::strerror(errno));
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;  // never throws; a failure leaves the directory behind
    if (!path_.empty()) std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::string& path() const { return path_; }
  /// path() + "/" + name
  std::string operator/(const std::string& name) const { return path_ + "/" + name; }
  operator const std::string&() const& { return path_; }
  operator std::string() const&& = delete;  // a temporary's path would dangle

 private:
  std::string path_;
};

/// A fresh directory for one test's files (see TempDir); C++17 elides the copy.
inline TempDir tempDir() { return TempDir(); }

/// The whole text of a file ("" if it cannot be read).
inline std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace test
}  // namespace propeml
