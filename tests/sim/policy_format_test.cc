// The policy files shipped in models/ (format versions 1 and 2) load and act as they did when
// their traces in tests/sim/fixtures were recorded (actions in hex, so the comparison is exact).
//
// Regenerate a trace only when adding a policy file:
//   TIF_WRITE_FORMAT_FIXTURES=1 build/bin/sim_test \
//       --gtest_also_run_disabled_tests --gtest_filter='*DISABLED_WriteTraces*'
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/file_io.h"
#include "gtest/gtest.h"
#include "sim/mappo_policy.h"

namespace tif::sim {
namespace {

struct PolicyFixture {
  const char* file;
  uint32_t version;
};

constexpr PolicyFixture kPolicies[] = {
    {"policy_3drones.tifp", 1},
    {"policy_10drones.tifp", 2},
    {"policy_5drones_3d.tifp", 2},
};

std::string PolicyPath(const char* file) { return absl::StrCat(TIF_SOURCE_DIR, "/models/", file); }
std::string TracePath(const char* file) {
  return absl::StrCat(TIF_SOURCE_DIR, "/tests/sim/fixtures/", file, ".trace");
}

// Every agent's action on fixed observations (raw engine bits: the same on every library).
std::string ActionTrace(const MappoPolicy& policy) {
  std::string out =
      absl::StrCat(policy.num_agents(), " agents ", policy.spatial_dims(), "D shared ",
                   policy.shared(), " observation ", policy.observation_size(), " scale ",
                   absl::StrFormat("%a", policy.action_scale()), "\n");
  std::mt19937_64 rng(42);
  for (int agent = 0; agent < policy.num_agents(); ++agent) {
    for (int k = 0; k < 3; ++k) {
      Eigen::VectorXd obs(policy.observation_size());
      for (Eigen::Index i = 0; i < obs.size(); ++i) {
        obs(i) = 4 * (static_cast<double>(rng() >> 11) * 0x1p-53) - 2;
      }
      const Eigen::VectorXd a = policy.Act(agent, obs);
      absl::StrAppend(&out, agent);
      for (Eigen::Index i = 0; i < a.size(); ++i) {
        absl::StrAppend(&out, " ", absl::StrFormat("%a", a(i)));
      }
      absl::StrAppend(&out, "\n");
    }
  }
  return out;
}

TEST(PolicyFormatTest, ShippedPoliciesOfEveryVersionLoadAndActAsRecorded) {
  for (const PolicyFixture& f : kPolicies) {
    auto bytes = ReadFile(PolicyPath(f.file));
    ASSERT_TRUE(bytes.ok()) << bytes.status();
    auto policy = MappoPolicy::FromBytes(*bytes);
    ASSERT_TRUE(policy.ok()) << f.file << ": " << policy.status();
    auto trace = ReadFile(TracePath(f.file));
    ASSERT_TRUE(trace.ok()) << trace.status();
    EXPECT_EQ(ActionTrace(*policy), *trace) << f.file;
    const std::string rewritten = policy->ToBytes();
    if (f.version == MappoPolicy::kFormatVersion) {
      EXPECT_TRUE(rewritten == *bytes) << f.file << ": today's writer gives other bytes";
    }
    auto again = MappoPolicy::FromBytes(rewritten);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(ActionTrace(*again), *trace) << f.file << " written again";
  }
}

TEST(PolicyFormatTest, DISABLED_WriteTraces) {
  if (std::getenv("TIF_WRITE_FORMAT_FIXTURES") == nullptr) {
    GTEST_SKIP() << "set TIF_WRITE_FORMAT_FIXTURES=1 to write the traces";
  }
  for (const PolicyFixture& f : kPolicies) {
    auto policy = MappoPolicy::LoadFile(PolicyPath(f.file));
    ASSERT_TRUE(policy.ok()) << policy.status();
    std::ofstream out(TracePath(f.file), std::ios::trunc);
    out << ActionTrace(*policy);
    ASSERT_TRUE(out.good());
  }
}

}  // namespace
}  // namespace tif::sim
