// The scenario grid of an evaluation run: every combination of compromise type x process x rate x
// detector x feature configuration x recovery, in that nesting order (so a grid's indices are
// stable for the same lists), and the slice of it one shard runs. A takeover process does not use
// the rate: it contributes its scenarios once per type, at rate 0, whatever the rates list.
#ifndef TIF_CLIENT_GRID_H_
#define TIF_CLIENT_GRID_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/evaluation.h"

namespace tif::client {

// Comma-separated names, as on the command line.
struct GridOptions {
  std::string types = "noise,offset,freeze,random";
  std::string processes = "independent";
  std::string rates = "0.1,0.2,0.3";
  // The recommended default: the dynamics detector with its own recovery. The dynamics detector
  // ignores `configurations`; feature detectors skip the "model" recovery.
  std::string detectors = "dynamics";
  std::string configurations = "comprehensive";
  std::string recoveries = "model";
  // Magnitudes, burst length, the faulty-agent mode, the takeover's parameters and dt shared by
  // every scenario; type, rate and process are overwritten per scenario.
  sim::CompromiseSpec compromise;
};

// INVALID_ARGUMENT naming the list and the bad entry (and what is accepted) on any unknown name,
// non-numeric rate, empty list or invalid magnitude.
absl::StatusOr<std::vector<ScenarioSpec>> BuildGrid(const GridOptions& options);

// One slice of a grid: scenario j belongs to shard (j mod count). Interleaving keeps shards
// balanced when the expensive scenarios cluster at one end of the grid.
struct Shard {
  int index = 0;
  int count = 1;
  bool Owns(int grid_index) const { return grid_index % count == index; }
};

// "i/n" with 0 <= i < n; INVALID_ARGUMENT otherwise. Empty text is the whole grid (0/1).
absl::StatusOr<Shard> ParseShard(const std::string& text);

}  // namespace tif::client

#endif  // TIF_CLIENT_GRID_H_
