#include "server/detector_store.h"

#include <filesystem>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "models/byte_io.h"
#include "server/trust_core.h"

namespace tif::server {
namespace {

constexpr char kMagic[] = "TIFSTORE";
constexpr char kSuffix[] = ".tifm";
// 2 adds the generation after fit_seconds, 3 the baseline and calibration episode counts after
// it; 1 and 2 are still read (generation 0: the next one; episode counts 0).
constexpr uint32_t kVersion = 3;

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
  ByteWriter w;
  w.U32(kVersion);
  w.Bytes(detector.swarm());
  w.Bytes(detector.agent());
  w.F64(detector.fit_seconds());
  w.U64(detector.generation());
  w.U32(static_cast<uint32_t>(detector.baseline_episodes()));
  w.U32(static_cast<uint32_t>(detector.calibration_episodes()));
  w.Bytes(model.ToBytes());
  return WriteFileAtomically(PathFor(detector.swarm(), detector.agent()),
                             SealWithChecksum(std::string(kMagic) + w.data()));
}

absl::Status DetectorStore::Remove(const std::string& swarm, const std::string& agent) const {
  if (auto s = ValidateId(swarm, "swarm"); !s.ok()) return s;
  if (auto s = ValidateId(agent, "agent"); !s.ok()) return s;
  return RemoveFileDurably(PathFor(swarm, agent));
}

namespace {

// The detector stored in the file at `path` (any format version from 1 to kVersion).
absl::StatusOr<StoredDetector> ReadStoredDetector(const std::string& path) {
  auto bytes = ReadFile(path);
  if (!bytes.ok()) return bytes.status();
  auto body = OpenSealed(*bytes, "stored detector");
  if (!body.ok()) return body.status();
  ByteReader r(*body, "stored detector");
  if (auto s = r.ExpectMagic(kMagic); !s.ok()) return s;
  auto version = r.U32();
  auto swarm = version.ok() ? r.Bytes() : absl::StatusOr<std::string>(version.status());
  auto agent = swarm.ok() ? r.Bytes() : absl::StatusOr<std::string>(swarm.status());
  if (version.ok() && (*version < 1 || *version > kVersion)) {
    return absl::FailedPreconditionError(absl::StrCat("store format version ", *version,
                                                      ", this build reads 1 to ", kVersion));
  }
  auto seconds = agent.ok() ? r.F64() : absl::StatusOr<double>(agent.status());
  absl::StatusOr<uint64_t> generation = uint64_t{0};
  if (seconds.ok() && *version >= 2) generation = r.U64();
  if (!seconds.ok()) generation = seconds.status();
  absl::StatusOr<uint32_t> baseline_episodes = 0u, calibration_episodes = 0u;
  if (generation.ok() && *version >= 3) {
    baseline_episodes = r.U32();
    calibration_episodes =
        baseline_episodes.ok() ? r.U32() : absl::StatusOr<uint32_t>(baseline_episodes.status());
  }
  if (!generation.ok()) calibration_episodes = generation.status();
  auto model_bytes = calibration_episodes.ok()
                         ? r.Bytes()
                         : absl::StatusOr<std::string>(calibration_episodes.status());
  if (!model_bytes.ok()) return model_bytes.status();
  if (auto s = r.ExpectEnd(); !s.ok()) return s;
  auto model = FilterModel::FromBytes(*model_bytes);
  if (!model.ok()) return model.status();
  return StoredDetector{*swarm, *agent, *seconds, *generation,
                        FitEpisodes{static_cast<int>(*baseline_episodes),
                                    static_cast<int>(*calibration_episodes)},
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
