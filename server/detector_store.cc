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
// 2 adds the generation after fit_seconds; 1 is still read (generation 0: the next one).
constexpr uint32_t kVersion = 2;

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
  w.Bytes(model.ToBytes());
  return WriteFileAtomically(PathFor(detector.swarm(), detector.agent()),
                             SealWithChecksum(std::string(kMagic) + w.data()));
}

absl::Status DetectorStore::Remove(const std::string& swarm, const std::string& agent) const {
  if (auto s = ValidateId(swarm, "swarm"); !s.ok()) return s;
  if (auto s = ValidateId(agent, "agent"); !s.ok()) return s;
  return RemoveFileDurably(PathFor(swarm, agent));
}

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
    auto fail = [&](const absl::Status& s) {
      report.skipped.push_back(absl::StrCat(path, ": ", s.ToString()));
    };
    auto bytes = ReadFile(path);
    if (!bytes.ok()) {
      fail(bytes.status());
      continue;
    }
    auto body = OpenSealed(*bytes, "stored detector");
    if (!body.ok()) {
      fail(body.status());
      continue;
    }
    ByteReader r(*body, "stored detector");
    if (auto s = r.ExpectMagic(kMagic); !s.ok()) {
      fail(s);
      continue;
    }
    auto version = r.U32();
    auto swarm = version.ok() ? r.Bytes() : absl::StatusOr<std::string>(version.status());
    auto agent = swarm.ok() ? r.Bytes() : absl::StatusOr<std::string>(swarm.status());
    if (version.ok() && *version != kVersion && *version != 1) {
      fail(absl::FailedPreconditionError(absl::StrCat("store format version ", *version,
                                                      ", this build reads 1 and ", kVersion)));
      continue;
    }
    auto seconds = agent.ok() ? r.F64() : absl::StatusOr<double>(agent.status());
    absl::StatusOr<uint64_t> generation = uint64_t{0};
    if (seconds.ok() && *version >= 2) generation = r.U64();
    if (!seconds.ok()) generation = seconds.status();
    auto model_bytes =
        generation.ok() ? r.Bytes() : absl::StatusOr<std::string>(generation.status());
    if (!model_bytes.ok()) {
      fail(model_bytes.status());
      continue;
    }
    if (auto s = r.ExpectEnd(); !s.ok()) {
      fail(s);
      continue;
    }
    auto model = FilterModel::FromBytes(*model_bytes);
    if (!model.ok()) {
      fail(model.status());
      continue;
    }
    report.detectors.push_back({*swarm, *agent, *seconds, *generation, *std::move(model)});
  }
  if (ec) report.skipped.push_back(absl::StrCat(root.string(), ": ", ec.message()));
  return report;
}

}  // namespace tif::server
