// Clean flights of the committed 3-drone policy, recorded once per (episodes, seed) and shared
// by the tests of one binary: what every drone received, [agent][episode][step].
#ifndef TIF_TESTS_TESTING_RECORDINGS_H_
#define TIF_TESTS_TESTING_RECORDINGS_H_

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>

#include "gtest/gtest.h"
#include "sim/baseline_recorder.h"
#include "sim/mappo_policy.h"

namespace tif::testing {

inline const sim::SwarmBaseline& PolicyFlights(int episodes, uint64_t seed) {
  static std::mutex mu;
  static auto* cache = new std::map<std::pair<int, uint64_t>, sim::SwarmBaseline>;
  std::lock_guard<std::mutex> lock(mu);
  auto it = cache->find({episodes, seed});
  if (it == cache->end()) {
    auto policy = sim::MappoPolicy::LoadFile(std::string(TIF_SOURCE_DIR) +
                                             "/models/policy_3drones.tifp");
    EXPECT_TRUE(policy.ok()) << policy.status();
    auto flights = sim::RecordBaseline(sim::SwarmConfig{}, *policy, {}, episodes, seed);
    EXPECT_TRUE(flights.ok()) << flights.status();
    it = cache->emplace(std::make_pair(episodes, seed), *std::move(flights)).first;
  }
  return it->second;
}

}  // namespace tif::testing

#endif  // TIF_TESTS_TESTING_RECORDINGS_H_
