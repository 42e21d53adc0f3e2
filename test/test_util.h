#pragma once
// Helpers shared by the test binaries.
#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

namespace propeml {
namespace test {

/// A fresh directory under /tmp for one test's files.
inline std::string tempDir() {
  char tmpl[] = "/tmp/propeml_test_XXXXXX";
  const char* d = mkdtemp(tmpl);
  EXPECT_NE(d, nullptr);
  return d ? d : "/tmp";
}

}  // namespace test
}  // namespace propeml
