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
constexpr uint32_t kVersion = 1;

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
    if (it->path().filename().string().find(std::string(kSuffix) + ".tmp.") != std::string::npos) {
      // A temporary of a write that a crash interrupted: the old file (if any) is intact.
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
    auto seconds = agent.ok() ? r.F64() : absl::StatusOr<double>(agent.status());
    auto model_bytes = seconds.ok() ? r.Bytes() : absl::StatusOr<std::string>(seconds.status());
    if (!model_bytes.ok()) {
      fail(model_bytes.status());
      continue;
    }
    if (*version != kVersion) {
      fail(absl::FailedPreconditionError(absl::StrCat("store format version ", *version)));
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
    report.detectors.push_back({*swarm, *agent, *seconds, *std::move(model)});
  }
  if (ec) report.skipped.push_back(absl::StrCat(root.string(), ": ", ec.message()));
  return report;
}

}  // namespace tif::server
