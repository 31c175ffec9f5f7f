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
// whole new one: write to "<path>.tmp.<pid>", fsync it, rename over `path`, fsync the directory.
// On failure the old file is untouched and the temporary is removed.
absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents);

// Removes `path` and fsyncs its directory, so the removal survives a crash. OK when the file
// does not exist.
absl::Status RemoveFileDurably(const std::string& path);

}  // namespace tif

#endif  // TIF_COMMON_FILE_IO_H_
