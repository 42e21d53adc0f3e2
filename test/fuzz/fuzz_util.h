#pragma once
/// @file fuzz_util.h
/// Helpers of the libFuzzer targets: a scratch directory (in /dev/shm when
/// there is one: every input is written to a file) and file writing.

#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

namespace propeml_fuzz {

/// A directory private to this process, made on first use.
inline const std::string& scratchDir() {
  static const std::string dir = [] {
    struct stat st {};
    std::string tmpl = (::stat("/dev/shm", &st) == 0 && S_ISDIR(st.st_mode)) ? "/dev/shm" : "/tmp";
    tmpl += "/propeml-fuzz-XXXXXX";
    if (!::mkdtemp(tmpl.data())) {
      std::perror("mkdtemp");
      std::abort();
    }
    return tmpl;
  }();
  return dir;
}

/// Writes bytes to a file (aborts on failure: the harness is broken then).
inline void writeFile(const std::string& path, const void* data, std::size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), std::streamsize(size));
  out.close();
  if (!out) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::abort();
  }
}
inline void writeFile(const std::string& path, const std::string& text) { writeFile(path, text.data(), text.size()); }

/// Aborts with a message (a property of the code under test does not hold).
[[noreturn]] inline void fail(const std::string& what) {
  std::fprintf(stderr, "property violated: %s\n", what.c_str());
  std::abort();
}

}  // namespace propeml_fuzz
