#pragma once
/// @file propeml/models/model_store.h
/// A model set on disk, saved all or nothing: a reader (another process, a
/// restarted node, the next load_models) sees the old set or the new one,
/// never a mix, even if the writer is killed at any point of a save or the
/// disk fills up. As databases do: the new set is written beside the old one
/// and committed by one atomic rename of a manifest, written (and fsync'ed)
/// last.
///
/// Layout of DIR:
///   DIR/models.manifest   "propeml-model-set/1", "set <name>", one line
///                         "file <file> <bytes> <crc32>" per file of the set, "end"
///   DIR/set-<N>/          the committed set (ModelSet::save's <model>.model files)
///   DIR/set-<M>/          the previous set, kept for a reader that read the
///                         manifest just before the commit; older sets, and a
///                         set a killed save left unfinished, go at the next save
///   DIR/save.lock         serialises concurrent savers (flock)
/// A directory without a manifest is a plain directory of <model>.model
/// files (written by propeml before the manifest existed, or by hand): it
/// loads as before; the first save into it commits a manifest and then
/// removes those top-level files (a reader would otherwise find stale ones).

#include <string>
#include <utility>

#include "propeml/models/model_set.h"
#include "propeml/common/expected.h"

namespace propeml {

/// Saves every model of `models` into `directory` (created if missing; its
/// parent must exist), all or nothing (see the file comment). An error names
/// the path (the directory then holds the previous set, unchanged).
Expected<void> saveModelSet(const ModelSet& models, const std::string& directory);

/// The directory holding the committed set of `directory`: DIR/set-<N> named
/// by the manifest, after checking every file against the manifest's size
/// and CRC-32; DIR itself when there is no manifest (the plain layout).
/// Errors: no such directory, an unreadable or corrupt manifest, a missing
/// or changed file of the set.
Expected<std::string> committedModelSetDirectory(const std::string& directory);

/// Loads the committed set of `directory`: ModelSet::load(committed
/// directory, args...). If a concurrent save removed the set between the
/// manifest read and the load (two saves during one load), the manifest is
/// read again (at most 3 times).
template <typename... Args>
Expected<ModelSet> loadModelSet(const std::string& directory, const Args&... args) {
  std::string last_error;
  for (int attempt = 0; attempt < 3; ++attempt) {
    auto dir = committedModelSetDirectory(directory);
    if (!dir) return Expected<ModelSet>::failure(dir.error());
    auto set = ModelSet::load(dir.value(), args...);
    if (set) return set;
    last_error = set.error();
    auto again = committedModelSetDirectory(directory);
    if (!again || again.value() == dir.value()) break;  // not a concurrent commit: a real error
  }
  return Expected<ModelSet>::failure(last_error);
}

}  // namespace propeml
