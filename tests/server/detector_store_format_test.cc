// The detector store's files ("TIFSTORE", versions 1 to 3) as fixed bytes in
// tests/server/fixtures/store: today's version written by DetectorStore::Save, the older ones cut
// from it to the layouts the reader documents (no generation in 1, no episode counts in 1 and
// 2). Each holds a filter model fixture of tests/models/fixtures/formats, whose own test checks
// what it decides; here the store must give back that model (as today's writer writes it) and
// the recorded fields. The dynamics files hold a dynamics model of version 4, so the check that
// today's writer gives the whole file back runs on the LOF file alone.
//
// Regenerate (only when adding a version, never to make a failing test pass):
//   TIF_WRITE_FORMAT_FIXTURES=1 build/bin/server_store_test \
//       --gtest_also_run_disabled_tests --gtest_filter='*DISABLED_WriteFixtures*'
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "gtest/gtest.h"
#include "models/agent_filter.h"
#include "models/byte_io.h"
#include "server/detector_store.h"

namespace tif::server {
namespace {

std::string StorePath(const std::string& name) {
  return absl::StrCat(TIF_SOURCE_DIR, "/tests/server/fixtures/store/", name);
}
std::string ModelPath(const std::string& name) {
  return absl::StrCat(TIF_SOURCE_DIR, "/tests/models/fixtures/formats/", name);
}

struct StoreFixture {
  const char* file;
  const char* model;  // the filter model fixture it holds
  uint32_t version;
};

constexpr StoreFixture kStoreFixtures[] = {
    {"dynamics.v3.tifm", "filter_dynamics.v2_dynamics_v4.tifflt", 3},
    {"lof.v3.tifm", "filter_lof.v2.tifflt", 3},
    {"dynamics.v2.tifm", "filter_dynamics.v2_dynamics_v4.tifflt", 2},
    {"dynamics.v1.tifm", "filter_dynamics.v2_dynamics_v4.tifflt", 1},
};

tif::v1::Detector Described() {
  tif::v1::Detector d;
  d.set_swarm("alpha");
  d.set_agent("drone_1");
  d.set_fit_seconds(1.25);
  d.set_generation(7);
  d.set_baseline_episodes(12);
  d.set_calibration_episodes(3);
  return d;
}

// A fresh data directory, removed when the test ends.
class StoreDir {
 public:
  StoreDir()
      : path_((std::filesystem::temp_directory_path() /
               absl::StrCat("tif_store_format_", getpid(), "_", counter_++))
                  .string()) {
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_ + "/swarms/alpha");
  }
  ~StoreDir() { std::filesystem::remove_all(path_); }
  const std::string& path() const { return path_; }

 private:
  static inline int counter_ = 0;
  std::string path_;
};

TEST(DetectorStoreFormatTest, EveryVersionLoadsWithItsFieldsAndItsModelsBytes) {
  for (const StoreFixture& f : kStoreFixtures) {
    auto bytes = ReadFile(StorePath(f.file));
    ASSERT_TRUE(bytes.ok()) << bytes.status();
    auto model_bytes = ReadFile(ModelPath(f.model));
    ASSERT_TRUE(model_bytes.ok()) << model_bytes.status();
    StoreDir dir;
    DetectorStore store(dir.path());
    ASSERT_TRUE(WriteFileAtomically(store.PathFor("alpha", "drone_1"), *bytes).ok());
    const RestoreReport report = store.LoadAll();
    ASSERT_EQ(report.skipped.size(), 0u) << f.file << ": " << report.skipped[0];
    ASSERT_EQ(report.detectors.size(), 1u) << f.file;
    const StoredDetector& d = report.detectors[0];
    EXPECT_EQ(d.swarm, "alpha");
    EXPECT_EQ(d.agent, "drone_1");
    EXPECT_EQ(d.fit_seconds, 1.25);
    EXPECT_EQ(d.generation, f.version >= 2 ? 7u : 0u) << f.file;
    EXPECT_EQ(d.episodes.baseline, f.version >= 3 ? 12 : 0) << f.file;
    EXPECT_EQ(d.episodes.calibration, f.version >= 3 ? 3 : 0) << f.file;
    // The model as today's writer writes it (a model of an older format is rewritten in today's).
    auto model = FilterModel::FromBytes(*model_bytes);
    ASSERT_TRUE(model.ok()) << model.status();
    const std::string today = (*model)->ToBytes();
    EXPECT_TRUE(d.model->ToBytes() == today) << f.file << ": the model came back changed";
    if (f.version == 3 && today == *model_bytes) {
      // Today's writer gives the same file back (when the model it holds is of today's format).
      ASSERT_TRUE(store.Save(Described(), *d.model).ok());
      auto again = ReadFile(store.PathFor("alpha", "drone_1"));
      ASSERT_TRUE(again.ok());
      EXPECT_TRUE(*again == *bytes) << f.file << ": today's writer gives other bytes";
    }
  }
}

TEST(DetectorStoreFormatTest, AFlippedByteOrAnotherVersionIsSkippedNotLoaded) {
  auto bytes = ReadFile(StorePath("dynamics.v3.tifm"));
  ASSERT_TRUE(bytes.ok());
  std::string body = bytes->substr(0, bytes->size() - 8);
  const uint32_t version = 4;
  std::memcpy(body.data() + 8, &version, sizeof(version));  // after the 8-byte magic
  std::string flipped = *bytes;
  flipped[flipped.size() / 2] ^= 0x20;
  for (const auto& [bad, code] : {std::pair<std::string, const char*>{flipped, "DATA_LOSS"},
                                  {SealWithChecksum(body), "FAILED_PRECONDITION"}}) {
    StoreDir dir;
    DetectorStore store(dir.path());
    ASSERT_TRUE(WriteFileAtomically(store.PathFor("alpha", "drone_1"), bad).ok());
    const RestoreReport report = store.LoadAll();
    EXPECT_EQ(report.detectors.size(), 0u);
    ASSERT_EQ(report.skipped.size(), 1u);
    EXPECT_NE(report.skipped[0].find(code), std::string::npos) << report.skipped[0];
  }
}

// Cuts a version 3 body down to version `to`: 2 lacks the episode counts, 1 the generation too.
std::string Downgrade(const std::string& sealed, uint32_t to) {
  std::string body = sealed.substr(0, sealed.size() - 8);
  ByteReader r(absl::string_view(body).substr(12), "fixture");  // after magic and version
  (void)r.Bytes();
  (void)r.Bytes();
  (void)r.F64();
  const size_t generation_at = body.size() - r.remaining();
  const size_t counts_at = generation_at + 8;
  body.erase(counts_at, 8);
  if (to == 1) body.erase(generation_at, 8);
  std::memcpy(body.data() + 8, &to, sizeof(to));
  return SealWithChecksum(body);
}

TEST(DetectorStoreFormatTest, DISABLED_WriteFixtures) {
  if (std::getenv("TIF_WRITE_FORMAT_FIXTURES") == nullptr) {
    GTEST_SKIP() << "set TIF_WRITE_FORMAT_FIXTURES=1 to write the fixtures";
  }
  std::filesystem::create_directories(StorePath(""));
  for (const char* model_file : {"filter_dynamics.v2.tifflt", "filter_lof.v2.tifflt"}) {
    auto model = FilterModel::FromBytes(*ReadFile(ModelPath(model_file)));
    ASSERT_TRUE(model.ok()) << model.status();
    StoreDir dir;
    DetectorStore store(dir.path());
    ASSERT_TRUE(store.Save(Described(), **model).ok());
    auto v3 = ReadFile(store.PathFor("alpha", "drone_1"));
    ASSERT_TRUE(v3.ok());
    const std::string kind =
        std::string(model_file).find("dynamics") != std::string::npos ? "dynamics" : "lof";
    ASSERT_TRUE(WriteFileAtomically(StorePath(kind + ".v3.tifm"), *v3).ok());
    if (kind == "dynamics") {
      ASSERT_TRUE(WriteFileAtomically(StorePath("dynamics.v2.tifm"), Downgrade(*v3, 2)).ok());
      ASSERT_TRUE(WriteFileAtomically(StorePath("dynamics.v1.tifm"), Downgrade(*v3, 1)).ok());
    }
  }
}

}  // namespace
}  // namespace tif::server
