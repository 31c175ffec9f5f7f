#include "server/detector_store.h"

#include <filesystem>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "models/stored_format.h"
#include "server/trust_core.h"

namespace tif::server {
namespace {

constexpr char kSuffix[] = ".tifm";
// 2 adds the generation after fit_seconds, 3 the baseline and calibration episode counts after
// it; 1 and 2 are still read (generation 0: the next one; episode counts 0).
constexpr SealedFormat kStoreFile{"TIFSTORE", "stored detector", 3, 1};

// What a store file holds: the detector's description and its sealed filter model.
struct StoredFile {
  std::string swarm;
  std::string agent;
  double fit_seconds = 0;
  uint64_t generation = 0;
  int baseline_episodes = 0;
  int calibration_episodes = 0;
  std::string model;  // FilterModel::ToBytes
};

// The stored fields, in order (models/stored_format.h).
template <typename Fields, typename Self>
void StoredFields(Fields& f, Self& self) {
  f.Field("swarm", self.swarm);
  f.Field("agent", self.agent);
  f.Field("fit seconds", self.fit_seconds);
  if (f.version() >= 2) f.Field("generation", self.generation);
  if (f.version() >= 3) {
    f.Field("baseline episodes", self.baseline_episodes);
    f.Field("calibration episodes", self.calibration_episodes);
  }
  f.Field("filter model", self.model);
}

}  // namespace

std::string DetectorStore::PathFor(const std::string& swarm, const std::string& agent) const {
  return absl::StrCat(data_dir_, "/swarms/", swarm, "/", agent, kSuffix);
}

absl::Status DetectorStore::Save(const tif::v1::Detector& detector,
                                 const FilterModel& model) const {
  if (auto s = ValidateId(detector.swarm(), "swarm"); !s.ok()) return s;
  if (auto s = ValidateId(detector.agent(), "agent"); !s.ok()) return s;
  const std::string dir = absl::StrCat(data_dir_, "/swarms/", detector.swarm());
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    return absl::UnavailableError(absl::StrCat("cannot create '", dir, "': ", ec.message()));
  }
  const StoredFile stored{detector.swarm(),
                          detector.agent(),
                          detector.fit_seconds(),
                          detector.generation(),
                          detector.baseline_episodes(),
                          detector.calibration_episodes(),
                          model.ToBytes()};
  const std::string bytes =
      Seal(kStoreFile, [&stored](FieldWriter& f) { StoredFields(f, stored); });
  return WriteFileAtomically(PathFor(detector.swarm(), detector.agent()), bytes);
}

absl::Status DetectorStore::Remove(const std::string& swarm, const std::string& agent) const {
  if (auto s = ValidateId(swarm, "swarm"); !s.ok()) return s;
  if (auto s = ValidateId(agent, "agent"); !s.ok()) return s;
  return RemoveFileDurably(PathFor(swarm, agent));
}

namespace {

// The detector stored in the file at `path` (any format version kStoreFile reads).
absl::StatusOr<StoredDetector> ReadStoredDetector(const std::string& path) {
  auto bytes = ReadFile(path);
  if (!bytes.ok()) return bytes.status();
  StoredFile stored;
  auto status = Unseal(kStoreFile, *bytes, [&stored](FieldReader& f) { StoredFields(f, stored); });
  if (!status.ok()) return status;
  auto model = FilterModel::FromBytes(stored.model);
  if (!model.ok()) return model.status();
  return StoredDetector{stored.swarm,
                        stored.agent,
                        stored.fit_seconds,
                        stored.generation,
                        FitEpisodes{stored.baseline_episodes, stored.calibration_episodes},
                        *std::move(model)};
}

}  // namespace

RestoreReport DetectorStore::LoadAll() const {
  RestoreReport report;
  const std::filesystem::path root = std::filesystem::path(data_dir_) / "swarms";
  std::error_code ec;
  if (!std::filesystem::exists(root, ec)) return report;
  for (auto it = std::filesystem::recursive_directory_iterator(root, ec);
       !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
    if (!it->is_regular_file()) continue;
    if (IsTemporaryName(it->path().filename().string())) {
      // A temporary of a write that a crash interrupted: the old file (if any) is intact. No id
      // begins with '~', so this is never a detector's file.
      std::error_code ignored;
      std::filesystem::remove(it->path(), ignored);
      continue;
    }
    if (it->path().extension() != kSuffix) continue;
    const std::string path = it->path().string();
    auto detector = ReadStoredDetector(path);
    if (!detector.ok()) {
      report.skipped.push_back(absl::StrCat(path, ": ", detector.status().ToString()));
      continue;
    }
    report.detectors.push_back(*std::move(detector));
  }
  if (ec) report.skipped.push_back(absl::StrCat(root.string(), ": ", ec.message()));
  return report;
}

}  // namespace tif::server
