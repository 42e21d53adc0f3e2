#include "propeml/models/model_store.h"

#include <dirent.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <vector>

#include "propeml/io/io.h"

namespace propeml {

namespace {

constexpr const char* kManifest = "models.manifest";
constexpr const char* kManifestMagic = "propeml-model-set/1";
constexpr const char* kLock = "save.lock";
constexpr const char* kSetPrefix = "set-";

std::string sysError(const std::string& path, const char* what) {
  return path + ": " + what + " (" + std::strerror(errno) + ")";
}

bool isDirectory(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

/// Closes a file descriptor when it goes out of scope.
struct Fd {
  int fd = -1;
  explicit Fd(int f) : fd(f) {}
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
};

/// fsync of a file or a directory.
Expected<void> syncPath(const std::string& path, bool directory) {
  Fd f(::open(path.c_str(), (directory ? O_RDONLY | O_DIRECTORY : O_RDONLY) | O_CLOEXEC));
  if (f.fd < 0) return Expected<void>::failure(sysError(path, "cannot open"));
  if (::fsync(f.fd) != 0) return Expected<void>::failure(sysError(path, "cannot fsync"));
  return Expected<void>::success();
}

/// Entries of a directory (no "." and ".."), sorted; "<path>: cannot list (...)".
Expected<std::vector<std::string>> listDirectory(const std::string& path) {
  DIR* d = ::opendir(path.c_str());
  if (!d) return Expected<std::vector<std::string>>::failure(sysError(path, "cannot list"));
  std::vector<std::string> names;
  while (const dirent* e = ::readdir(d)) {
    const std::string n = e->d_name;
    if (n != "." && n != "..") names.push_back(n);
  }
  ::closedir(d);
  std::sort(names.begin(), names.end());
  return names;
}

/// N of "set-N" (N decimal), or -1.
long long setNumber(const std::string& name) {
  if (name.compare(0, std::strlen(kSetPrefix), kSetPrefix) != 0) return -1;
  const std::string digits = name.substr(std::strlen(kSetPrefix));
  if (digits.empty() || digits.size() > 15 || digits.find_first_not_of("0123456789") != std::string::npos) return -1;
  return std::stoll(digits);
}

/// Removes a set directory and the files in it (sets hold only files).
void removeSet(const std::string& path) {
  if (const auto names = listDirectory(path)) {  // best effort: rmdir fails if it cannot list
    for (const auto& n : names.value()) ::unlink((path + "/" + n).c_str());
  }
  ::rmdir(path.c_str());
}

/// Whole file; "<path>: <what> (<errno text>)" if unreadable.
Expected<std::string> readFile(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Expected<std::string>::failure(sysError(path, what));
  std::ostringstream s;
  s << in.rdbuf();
  if (in.bad()) return Expected<std::string>::failure(sysError(path, what));
  return s.str();
}

unsigned long crc32Of(const std::string& bytes) {
  return ::crc32(::crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(bytes.data()), uInt(bytes.size()));
}

struct ManifestEntry {
  std::string file;
  std::size_t bytes = 0;
  unsigned long crc = 0;
};
struct Manifest {
  std::string set;  ///< "set-N"
  std::vector<ManifestEntry> files;
};

/// Parses DIR/models.manifest. A missing manifest is not an error (nullopt).
Expected<std::optional<Manifest>> readManifest(const std::string& directory) {
  using R = Expected<std::optional<Manifest>>;
  const std::string path = directory + "/" + kManifest;
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 && errno == ENOENT) return std::optional<Manifest>();
  const Expected<std::string> text = readFile(path, "cannot read");
  if (!text) return R::failure(text.error());
  std::istringstream in(text.value());
  std::string magic, key;
  Manifest m;
  if (!std::getline(in, magic) || magic != kManifestMagic) {
    return R::failure(path + ": not a " + std::string(kManifestMagic) + " manifest");
  }
  if (!(in >> key >> m.set) || key != "set" || setNumber(m.set) < 0) return R::failure(path + ": corrupt set line");
  while (in >> key && key == "file") {
    ManifestEntry e;
    if (!(in >> e.file >> e.bytes >> std::hex >> e.crc >> std::dec) || e.file.find('/') != std::string::npos ||
        e.file == "." || e.file == "..") {
      return R::failure(path + ": corrupt file line");
    }
    m.files.push_back(e);
  }
  if (key != "end" || m.files.empty()) return R::failure(path + ": truncated manifest");
  return std::optional<Manifest>(std::move(m));
}

/// Takes DIR/save.lock exclusively for the lifetime of the object.
class SaveLock {
 public:
  explicit SaveLock(const std::string& directory) : path_(directory + "/" + kLock) {
    fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
    if (fd_ < 0) {
      status_ = Expected<void>::failure(sysError(path_, "cannot create the lock file"));
      return;
    }
    while (::flock(fd_, LOCK_EX) != 0) {
      if (errno != EINTR) {
        status_ = Expected<void>::failure(sysError(path_, "cannot lock"));
        return;
      }
    }
  }
  ~SaveLock() {
    if (fd_ >= 0) ::close(fd_);  // releases the lock
  }
  SaveLock(const SaveLock&) = delete;
  SaveLock& operator=(const SaveLock&) = delete;
  /// Whether the lock is held (an error naming the lock file if not).
  const Expected<void>& status() const { return status_; }

 private:
  std::string path_;
  Expected<void> status_;
  int fd_ = -1;
};

}  // namespace

Expected<void> saveModelSet(const ModelSet& models, const std::string& directory) {
  using R = Expected<void>;
  if (directory.empty()) return R::failure("empty directory");
  if (models.models().empty()) return R::failure(directory + ": no model to save");
  if (!isDirectory(directory)) {
    // its missing parents first (build/models/mine_seed1 in a fresh checkout)
    const std::string parent = parentDirectory(directory);
    std::error_code ec;
    if (!parent.empty() && !isDirectory(parent) && !std::filesystem::create_directories(parent, ec) &&
        !isDirectory(parent)) {
      return R::failure(directory + ": cannot create its parent directory " + parent + ": " + ec.message());
    }
    if (::mkdir(directory.c_str(), 0777) != 0 && !(errno == EEXIST && isDirectory(directory))) {
      return R::failure(sysError(directory, "cannot create the directory"));
    }
    if (R st = syncPath(parentDirectory(directory), true); !st) return st;
  }
  SaveLock lock(directory);
  if (!lock.status()) return lock.status();

  // had_manifest: a manifest is there, even one that cannot be read or
  // parsed (then no previous set is kept, and no top-level file removed).
  const auto current = readManifest(directory);
  const bool had_manifest = !current || current.value().has_value();
  const Expected<std::vector<std::string>> listed = listDirectory(directory);
  if (!listed) return R::failure(listed.error());
  const std::vector<std::string>& names = listed.value();
  long long next = 1;
  for (const auto& n : names) next = std::max(next, setNumber(n) + 1);
  const std::string set_name = kSetPrefix + std::to_string(next);
  const std::string set_dir = directory + "/" + set_name;

  // 1. The new set beside the old one (not visible to readers yet).
  if (::mkdir(set_dir.c_str(), 0777) != 0) return R::failure(sysError(set_dir, "cannot create"));
  R st = models.save(set_dir);
  if (!st) {
    removeSet(set_dir);
    return st;
  }
  // 2. Durable: every file and the set directory, before the manifest names them.
  Manifest m;
  m.set = set_name;
  const Expected<std::vector<std::string>> files = listDirectory(set_dir);
  if (!files) st = R::failure(files.error());
  for (const auto& f : files ? files.value() : std::vector<std::string>()) {
    if (!st) break;
    ManifestEntry e;
    e.file = f;
    const Expected<std::string> bytes = readFile(set_dir + "/" + f, "cannot read back");
    if (!bytes) {
      st = R::failure(bytes.error());
      break;
    }
    e.bytes = bytes.value().size();
    e.crc = crc32Of(bytes.value());
    m.files.push_back(e);
    st = syncPath(set_dir + "/" + f, false);
  }
  if (st) st = syncPath(set_dir, true);
  // 3. The commit: the manifest, written to a temporary file, fsync'ed, renamed.
  std::ostringstream text;
  text << kManifestMagic << "\nset " << m.set << "\n";
  for (const auto& e : m.files) text << "file " << e.file << " " << e.bytes << " " << std::hex << e.crc << std::dec << "\n";
  text << "end\n";
  const std::string manifest = directory + "/" + kManifest, tmp = manifest + ".tmp";
  if (st) {
    Fd f(::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666));
    const std::string t = text.str();
    if (f.fd < 0) {
      st = R::failure(sysError(tmp, "cannot write"));
    } else if (::write(f.fd, t.data(), t.size()) != ssize_t(t.size())) {
      st = R::failure(sysError(tmp, "cannot write"));
    } else if (::fsync(f.fd) != 0) {
      st = R::failure(sysError(tmp, "cannot fsync"));
    }
  }
  if (st && ::rename(tmp.c_str(), manifest.c_str()) != 0) st = R::failure(sysError(manifest, "cannot replace"));
  if (!st) {
    ::unlink(tmp.c_str());
    removeSet(set_dir);
    return st;
  }
  // Committed once the rename is on disk; a failed directory fsync leaves
  // either set (both complete), so it is reported, not undone.
  st = syncPath(directory, true);

  // 4. Clean-up (failures are harmless): every set but the new and the
  // previous one (a reader may still be loading it), and the plain layout's
  // top-level model files, which the manifest now overrides.
  const std::string previous = (current && current.value()) ? current.value()->set : "";
  for (const auto& n : names) {
    if (setNumber(n) >= 0 && n != previous && n != set_name) removeSet(directory + "/" + n);
  }
  if (!had_manifest) {
    for (const auto& f : m.files) {
      struct stat st {};
      const std::string top = directory + "/" + f.file;
      if (::lstat(top.c_str(), &st) == 0 && S_ISREG(st.st_mode)) ::unlink(top.c_str());
    }
  }
  return st;
}

Expected<std::string> committedModelSetDirectory(const std::string& directory) {
  using R = Expected<std::string>;
  if (directory.empty()) return R::failure("empty directory");
  if (!isDirectory(directory)) return R::failure(directory + ": no such directory");
  const auto m = readManifest(directory);
  if (!m) return R::failure(m.error());
  if (!m.value()) return directory;  // the plain layout
  const std::string set_dir = directory + "/" + m.value()->set;
  for (const auto& e : m.value()->files) {
    const std::string path = set_dir + "/" + e.file;
    const Expected<std::string> bytes = readFile(path, "cannot read");
    if (!bytes) return R::failure(path + ": missing file of the committed set");
    if (bytes.value().size() != e.bytes || crc32Of(bytes.value()) != e.crc) {
      return R::failure(path + ": does not match the manifest (size or CRC-32): the file was changed");
    }
  }
  return set_dir;
}

}  // namespace propeml
