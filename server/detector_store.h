// Persistence of fitted detectors: one file per agent, <data_dir>/swarms/<swarm>/<agent>.tifm,
// holding the sealed FilterModel bytes (magic, version, checksum) plus the fit metadata. Writes
// are atomic (temporary file, fsync, rename, fsync of the directory), so a crash leaves either the
// old file or the whole new one. Ids are validated ([A-Za-z0-9_.-], not "." or ".."), so they are
// safe as path components.
#ifndef TIF_SERVER_DETECTOR_STORE_H_
#define TIF_SERVER_DETECTOR_STORE_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "models/agent_filter.h"
#include "server/service_core.h"
#include "tif/v1/trust_service.pb.h"

namespace tif::server {

struct StoredDetector {
  std::string swarm;
  std::string agent;
  double fit_seconds = 0;
  uint64_t generation = 0;  // 0 in files written before generations were stored (format 1)
  FitEpisodes episodes;     // 0 in files written before they were stored (formats 1 and 2)
  std::shared_ptr<const FilterModel> model;
};

struct RestoreReport {
  std::vector<StoredDetector> detectors;
  std::vector<std::string> skipped;  // "path: reason" for every unreadable or corrupt file
};

class DetectorStore final : public DetectorPersistence {
 public:
  explicit DetectorStore(std::string data_dir) : data_dir_(std::move(data_dir)) {}

  absl::Status Save(const tif::v1::Detector& detector, const FilterModel& model) const override;
  // OK when there is no file.
  absl::Status Remove(const std::string& swarm, const std::string& agent) const override;
  // Reads every stored detector; a corrupt file is reported in `skipped`, never half-loaded.
  RestoreReport LoadAll() const;

  std::string PathFor(const std::string& swarm, const std::string& agent) const;

 private:
  std::string data_dir_;
};

}  // namespace tif::server

#endif  // TIF_SERVER_DETECTOR_STORE_H_
