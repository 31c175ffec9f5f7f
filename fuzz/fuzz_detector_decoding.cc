// Detector deserialisation: sealed filter-model bytes as a server reads them back from its data
// dir. Corrupt, truncated or hostile bytes must be refused with a status; bytes that decode must
// give a model that scores a valid frame without crashing.
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz/fuzz_common.h"
#include "models/agent_filter.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::vector<tif::Episode>* probe =
      new std::vector<tif::Episode>(tif::fuzz::StraightFlights(1, 5));
  auto model = tif::FilterModel::FromBytes(
      absl::string_view(reinterpret_cast<const char*>(data), size));
  if (!model.ok()) return 0;
  tif::AgentFilter filter(*model);
  for (const tif::Frame& f : (*probe)[0]) (void)filter.Filter(f);
  // What decodes must encode to something that decodes again.
  if (!tif::FilterModel::FromBytes((*model)->ToBytes()).ok()) abort();
  return 0;
}
