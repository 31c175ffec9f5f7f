// Small, status-returning file helpers shared by the binaries, the simulator's policy files and the
// server's persistence. The numeric core (models/) never touches files; callers hand it bytes.
#ifndef TIF_COMMON_FILE_IO_H_
#define TIF_COMMON_FILE_IO_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace tif {

// Reads the whole file. NOT_FOUND when it does not exist, PERMISSION_DENIED or INTERNAL otherwise.
absl::StatusOr<std::string> ReadFile(const std::string& path);

// Writes `contents` so that a reader (or a crash at any moment) sees either the old file or the
// whole new one: write to a temporary in the same directory, fsync it, rename over `path`, fsync
// the directory. On failure the old file is untouched and the temporary is removed. Temporaries
// are named "~<name>.<pid>.<n>" (n counts this process's writes, so concurrent writes of one path
// never share a temporary); IsTemporaryName recognises them.
absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents);

// Whether a file name (no directory) is one of WriteFileAtomically's temporaries: what a crash in
// the middle of a write leaves behind. A caller whose own names can never begin with '~' may
// delete such files at start-up.
bool IsTemporaryName(const std::string& file_name);

// Removes `path` and fsyncs its directory, so the removal survives a crash. OK when the file
// does not exist.
absl::Status RemoveFileDurably(const std::string& path);

}  // namespace tif

#endif  // TIF_COMMON_FILE_IO_H_
