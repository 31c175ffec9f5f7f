// Every stored format models/ writes, and every earlier version its readers still accept, as
// fixed bytes in tests/models/fixtures/formats, with what the loaded object did on fixed inputs
// when the fixture was made (a `.trace` beside it, doubles in hex so the comparison is exact).
//
// The fixtures were written by the code of their day; the older versions (dynamics v1 to v3,
// filter v1) by cutting the current bytes down to the layouts those readers document, and then
// loaded by those readers to record the trace. Dynamics v4 and v5 are what those writers wrote
// (the current fixtures of their day, renamed when the next version came; the generator leaves
// them alone). A change to a reader or writer must keep every trace identical; a change of
// format adds a fixture, it never rewrites one (the generator rewrites the files it knows:
// restore the committed ones with git checkout before committing the new).
//
// The fixture bytes are never rewritten: they are what older builds wrote. Two ways to write:
//   * A new format version adds fixtures (and the generator below learns to write them):
//       TIF_WRITE_FORMAT_FIXTURES=1 build/bin/models_test \
//           --gtest_also_run_disabled_tests --gtest_filter='*DISABLED_WriteFixtures*'
//     (it refits every model, so on an unchanged build it gives the committed bytes again: a
//     check that fitting did not change).
//   * A deliberate change of detection (its commit says so) re-records the traces only, from
//     the committed bytes:
//       TIF_WRITE_FORMAT_FIXTURES=1 build/bin/models_test \
//           --gtest_also_run_disabled_tests --gtest_filter='*DISABLED_WriteTraces*'
//   A refactoring changes neither.
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/file_io.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/agent_filter.h"
#include "models/byte_io.h"
#include "models/message_schema.h"
#include "models/mlp.h"
#include "models/running_normalizer.h"
#include "models/standard_scaler.h"
#include "models/trust_model.h"

namespace tif {
namespace {

std::string FixturePath(const std::string& name) {
  return absl::StrCat(TIF_SOURCE_DIR, "/tests/models/fixtures/formats/", name);
}

// Uniform numbers in [0, 1) from the raw engine output, which the standard fixes (its
// distributions it does not), so the inputs are the same on every library.
class Uniform {
 public:
  explicit Uniform(uint64_t seed) : rng_(seed) {}
  double Next() { return static_cast<double>(rng_() >> 11) * 0x1p-53; }
  double Centered(double half_width) { return half_width * (2 * Next() - 1); }

 private:
  std::mt19937_64 rng_;
};

// A receiver (drone 0) and `senders` peers circling a common centre in 2D or 3D, messages
// [p, v], with a little jitter on every value.
class Swarm {
 public:
  Swarm(uint64_t seed, int dims, int senders) : u_(seed), dims_(dims), senders_(senders) {
    cx_ = u_.Centered(10);
    cy_ = u_.Centered(10);
    radius_ = 3 + 2 * u_.Next();
    omega_ = 0.2 + 0.2 * u_.Next();
    phase_ = 6.28 * u_.Next();
  }
  Eigen::VectorXd True(int drone, int64_t step) const {
    const double t = 0.1 * static_cast<double>(step);
    const double a = omega_ * t + phase_ + 1.5 * drone;
    const double r = radius_ + 0.7 * drone;
    Eigen::VectorXd m = Eigen::VectorXd::Zero(2 * dims_);
    m(0) = cx_ + r * std::cos(a);
    m(1) = cy_ + r * std::sin(a);
    m(dims_) = -r * omega_ * std::sin(a);
    m(dims_ + 1) = r * omega_ * std::cos(a);
    if (dims_ == 3) {
      m(2) = 5 + 0.5 * drone + 0.3 * std::sin(0.5 * t + drone);
      m(5) = 0.15 * std::cos(0.5 * t + drone);
    }
    return m;
  }
  Frame At(int64_t step) {
    Frame f;
    f.step = step;
    f.own = Jittered(True(0, step));
    for (int s = 1; s <= senders_; ++s) {
      f.senders.push_back(s);
      f.messages.push_back(Jittered(True(s, step)));
    }
    return f;
  }
  Episode Run(int steps) {
    Episode e;
    for (int t = 0; t < steps; ++t) e.push_back(At(t));
    return e;
  }

 private:
  Eigen::VectorXd Jittered(Eigen::VectorXd m) {
    for (Eigen::Index i = 0; i < m.size(); ++i) m(i) += u_.Centered(0.01);
    return m;
  }
  Uniform u_;
  int dims_, senders_;
  double cx_, cy_, radius_, omega_, phase_;
};

std::vector<Episode> Baseline(int episodes, int steps, uint64_t first_seed, int dims) {
  std::vector<Episode> out;
  for (int e = 0; e < episodes; ++e) out.push_back(Swarm(first_seed + e, dims, 2).Run(steps));
  return out;
}

// The flight every filter fixture is replayed on: an offset, a lost sender and a freeze.
Episode TestFlight(int dims) {
  Episode e = Swarm(9001, dims, 2).Run(80);
  for (int t = 30; t < 45; ++t) e[t].messages[1](0) += 3;  // sender 2 offset by 3 m
  for (int t = 50; t < 53; ++t) {                          // sender 2 lost
    e[t].senders.resize(1);
    e[t].messages.resize(1);
  }
  for (int t = 60; t < 66; ++t) e[t].messages[0] = e[59].messages[0];  // sender 1 frozen
  e[70].messages[0](1) += 40;                                          // one wild value
  return e;
}

std::string Hex(double v) { return absl::StrFormat("%a", v); }

std::string Values(const Eigen::VectorXd& v) {
  std::string out;
  for (Eigen::Index i = 0; i < v.size(); ++i) absl::StrAppend(&out, " ", Hex(v(i)));
  return out;
}

std::string VerdictLine(const char* tag, const MessageVerdict& m) {
  return absl::StrCat("  ", tag, " ", m.sender, " score ", Hex(m.score), " trust ", Hex(m.trust),
                      " flags ", m.trusted, m.recovered, m.withheld, m.missing, " out",
                      Values(m.output), "\n");
}

// What a filter model says and does: its summary, then a replay of the test flight through
// Score (which must change nothing) and Filter.
std::string FilterTrace(const FilterModel& model, int dims) {
  std::string out = absl::StrCat(
      "configuration ", model.spec().configuration, " kind ",
      DetectorKindName(model.spec().detector.kind), " resync ", model.spec().resync_after,
      " recovery ", static_cast<int>(model.spec().recovery), " threshold ", Hex(model.threshold()),
      " fit ", model.fit_vectors(), " calibration ", model.calibration_vectors(), " dim ",
      model.feature_dimension(), "\n");
  AgentFilter filter(std::shared_ptr<const FilterModel>(&model, [](const FilterModel*) {}));
  for (const Frame& frame : TestFlight(dims)) {
    auto scored = filter.Score(frame);
    auto v = filter.Filter(frame);
    if (!scored.ok() || !v.ok()) {
      absl::StrAppend(&out, "step ", frame.step, " error ", scored.status().ToString(), " ",
                      v.status().ToString(), "\n");
      continue;
    }
    absl::StrAppend(&out, "step ", v->step, " condition ", Hex(v->condition_scale), "\n");
    for (size_t k = 0; k < v->messages.size(); ++k) {
      absl::StrAppend(&out, VerdictLine("score", scored->messages[k]));
      absl::StrAppend(&out, VerdictLine("filter", v->messages[k]));
    }
    for (const MessageVerdict& m : v->absent) absl::StrAppend(&out, VerdictLine("absent", m));
  }
  return out;
}

// Fixed feature vectors around the scaler's mean.
std::string TrustTrace(const TrustModel& model) {
  std::string out =
      absl::StrCat("kind ", DetectorKindName(model.spec().kind), " dim ", model.dimension(), "\n");
  Uniform u(77);
  for (int i = 0; i < 40; ++i) {
    Eigen::VectorXd x(model.dimension());
    for (Eigen::Index j = 0; j < x.size(); ++j) x(j) = u.Centered(i < 30 ? 1.0 : 20.0);
    const TrustDecision d = model.Decide(x);
    absl::StrAppend(&out, Hex(d.score), " ", Hex(d.trust), " ", d.trusted, "\n");
  }
  return out;
}

std::string MlpTrace(const Mlp& mlp) {
  std::string out;
  Uniform u(5);
  for (int i = 0; i < 10; ++i) {
    Eigen::VectorXd x(mlp.input_size());
    for (Eigen::Index j = 0; j < x.size(); ++j) x(j) = u.Centered(2);
    absl::StrAppend(&out, Values(mlp.Predict(x)), "\n");
  }
  return out;
}

std::string ScalerTrace(const StandardScaler& s) {
  std::string out = absl::StrCat("mean", Values(s.mean()), "\nscale", Values(s.scale()), "\n");
  Eigen::VectorXd x = Eigen::VectorXd::LinSpaced(s.dimension(), -1, 2);
  return absl::StrCat(out, "transform", Values(s.Transform(x)), "\n");
}

std::string NormalizerTrace(const RunningNormalizer& n) {
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(n.size(), 3);
  for (Eigen::Index c = 0; c < 3; ++c) x.col(c).setLinSpaced(n.size(), -3.0 * c, 4.0);
  std::string out = absl::StrCat("mean", Values(n.mean()), "\nstd", Values(n.stddev()), "\n");
  const Eigen::MatrixXd z = n.Normalize(x);
  for (Eigen::Index c = 0; c < 3; ++c) absl::StrAppend(&out, "z", Values(z.col(c)), "\n");
  const Eigen::MatrixXd back = n.Denormalize(z);
  for (Eigen::Index c = 0; c < 3; ++c) absl::StrAppend(&out, "x", Values(back.col(c)), "\n");
  return out;
}

std::string SchemaTrace(const MessageSchema& s) {
  return absl::StrCat(s.message_size, " ", s.spatial_dims, " ", s.position_offset, " ",
                      s.velocity_offset, " ", Hex(s.dt), "\n");
}

std::string ReadFixture(const std::string& name) {
  auto bytes = ReadFile(FixturePath(name));
  EXPECT_TRUE(bytes.ok()) << bytes.status();
  return bytes.ok() ? *bytes : std::string();
}

// ---------------------------------------------------------------------------------------------
// The filter model ("TIFFLT"): every detector family, and the versions still read.

struct FilterFixture {
  const char* file;
  int dims;
  bool current;  // written by today's writer: ToBytes must give these bytes back
};

constexpr FilterFixture kFilterFixtures[] = {
    {"filter_lof.v2.tifflt", 2, true},
    {"filter_lof_last_received.v2.tifflt", 2, true},
    {"filter_iforest.v2.tifflt", 2, true},
    {"filter_autoencoder.v2.tifflt", 2, true},
    {"filter_dynamics.v2.tifflt", 2, true},
    {"filter_dynamics_3d.v2.tifflt", 3, true},
    {"filter_lof.v1.tifflt", 2, false},
    {"filter_dynamics.v2_dynamics_v5.tifflt", 2, false},
    {"filter_dynamics_3d.v2_dynamics_v5.tifflt", 3, false},
    {"filter_dynamics.v2_dynamics_v4.tifflt", 2, false},
    {"filter_dynamics_3d.v2_dynamics_v4.tifflt", 3, false},
    {"filter_dynamics.v2_dynamics_v3.tifflt", 2, false},
    {"filter_dynamics.v2_dynamics_v2.tifflt", 2, false},
    {"filter_dynamics.v2_dynamics_v1.tifflt", 2, false},
};

class FilterFormatTest : public ::testing::TestWithParam<FilterFixture> {};

TEST_P(FilterFormatTest, LoadsAndDecidesAsWhenItWasWritten) {
  const FilterFixture& f = GetParam();
  const std::string bytes = ReadFixture(f.file);
  auto model = FilterModel::FromBytes(bytes);
  ASSERT_TRUE(model.ok()) << f.file << ": " << model.status();
  EXPECT_EQ(FilterTrace(**model, f.dims), ReadFixture(absl::StrCat(f.file, ".trace")));
  const std::string rewritten = (*model)->ToBytes();
  if (f.current) {
    EXPECT_TRUE(rewritten == bytes) << f.file << ": today's writer gives other bytes";
  }
  // Whatever version it came in, the model written again today decides the same.
  auto again = FilterModel::FromBytes(rewritten);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(FilterTrace(**again, f.dims), FilterTrace(**model, f.dims));
}

TEST_P(FilterFormatTest, AnyFlippedOrMissingByteIsRefused) {
  const std::string bytes = ReadFixture(GetParam().file);
  ASSERT_FALSE(bytes.empty());
  for (size_t at : {size_t{0}, size_t{7}, bytes.size() / 3, bytes.size() / 2, bytes.size() - 1}) {
    std::string bad = bytes;
    bad[at] ^= 0x10;
    EXPECT_FALSE(FilterModel::FromBytes(bad).ok()) << "flipped byte " << at;
  }
  for (size_t keep : {size_t{0}, size_t{5}, bytes.size() / 2, bytes.size() - 1}) {
    EXPECT_FALSE(FilterModel::FromBytes(bytes.substr(0, keep)).ok()) << "kept " << keep;
  }
}

INSTANTIATE_TEST_SUITE_P(Fixtures, FilterFormatTest, ::testing::ValuesIn(kFilterFixtures),
                         [](const ::testing::TestParamInfo<FilterFixture>& info) {
                           std::string name = info.param.file;
                           for (char& c : name) {
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return name;
                         });

// ---------------------------------------------------------------------------------------------
// The detector file ("TIFDET") and the parts stored inside others.

TEST(TrustModelFormatTest, EveryDetectorKindLoadsAndDecidesAsWhenItWasWritten) {
  for (const char* file :
       {"trust_lof.v1.tifdet", "trust_iforest.v1.tifdet", "trust_autoencoder.v1.tifdet"}) {
    const std::string bytes = ReadFixture(file);
    auto model = TrustModel::FromBytes(bytes);
    ASSERT_TRUE(model.ok()) << file << ": " << model.status();
    EXPECT_EQ(TrustTrace(**model), ReadFixture(absl::StrCat(file, ".trace"))) << file;
    EXPECT_TRUE((*model)->ToBytes() == bytes) << file << ": today's writer gives other bytes";
  }
}

// Reads a part that has no envelope of its own, checks every byte was used, and writes it back.
template <typename T, typename Load>
void ExpectPartRoundTrip(const char* file, Load load, std::string (*trace)(const T&)) {
  const std::string bytes = ReadFixture(file);
  ByteReader r(bytes, file);
  auto part = load(r);
  ASSERT_TRUE(part.ok()) << file << ": " << part.status();
  EXPECT_TRUE(r.ExpectEnd().ok()) << file;
  EXPECT_EQ(trace(*part), ReadFixture(absl::StrCat(file, ".trace"))) << file;
  ByteWriter w;
  part->Serialize(w);
  EXPECT_TRUE(w.data() == bytes) << file << ": today's writer gives other bytes";
}

TEST(PartFormatTest, MlpScalerNormalizerAndSchemaLoadAsWhenWritten) {
  ExpectPartRoundTrip<Mlp>(
      "mlp.bin", [](ByteReader& r) { return Mlp::Deserialize(r); }, &MlpTrace);
  ExpectPartRoundTrip<StandardScaler>(
      "standard_scaler.bin", [](ByteReader& r) { return StandardScaler::Deserialize(r); },
      &ScalerTrace);
  ExpectPartRoundTrip<RunningNormalizer>(
      "running_normalizer.bin", [](ByteReader& r) { return RunningNormalizer::Deserialize(r); },
      &NormalizerTrace);
  ExpectPartRoundTrip<MessageSchema>(
      "message_schema_3d.bin", [](ByteReader& r) { return MessageSchema::Deserialize(r); },
      &SchemaTrace);
}

// ---------------------------------------------------------------------------------------------
// Writing the fixtures (disabled: see the file comment).

void WriteFixture(const std::string& name, const std::string& bytes) {
  std::ofstream out(FixturePath(name), std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << "cannot write " << FixturePath(name);
}

// Byte offsets of a filter model v2 body (after unsealing) that the older layouts cut at.
struct FilterLayout {
  size_t family_flag = 0;       // the u32 detector family flag (added in filter v2)
  size_t dynamics_version = 0;  // the dynamics model's u32 version
  size_t horizon_end = 0;       // after the horizon scales (v1 continues with the contexts)
  size_t start_end = 0;         // after the aided and start scales (added in dynamics v2)
  size_t contexts_end = 0;      // after the sender contexts (dynamics v1 and v2 end here)
  size_t velocity_end = 0;      // after the condition levels and velocity contexts (v3 ends)
};

// Walks a body the way the readers of today do, noting where each section ends.
FilterLayout Walk(absl::string_view body, bool dynamics) {
  FilterLayout at;
  ByteReader r(body, "fixture");
  const auto pos = [&] { return body.size() - r.remaining(); };
  EXPECT_TRUE(r.ExpectMagic("TIFFLT").ok());
  (void)r.U32();
  (void)r.Bytes();
  EXPECT_TRUE(MessageSchema::Deserialize(r).ok());
  (void)r.F64();
  for (int i = 0; i < 6; ++i) (void)r.U32();
  at.family_flag = pos();
  (void)r.U32();
  if (!dynamics) return at;
  at.dynamics_version = pos();
  (void)r.U32();
  auto schema = MessageSchema::Deserialize(r);
  EXPECT_TRUE(schema.ok());
  (void)r.F64(), (void)r.F64(), (void)r.U32(), (void)r.U32();
  for (int i = 0; i < 4; ++i) (void)r.Matrix();
  (void)r.U32();
  for (int i = 0; i < 4; ++i) (void)r.F64();
  (void)r.U64(), (void)r.U64(), (void)r.U32(), (void)r.F64(), (void)r.F64();
  (void)r.Vector();
  at.horizon_end = pos();
  (void)r.Vector(), (void)r.Vector();
  at.start_end = pos();
  auto contexts = r.U32();
  EXPECT_TRUE(contexts.ok());
  for (uint32_t k = 0; k < *contexts; ++k) (void)r.U32(), (void)r.Vector(), (void)r.Matrix();
  at.contexts_end = pos();
  for (int i = 0; i < 4; ++i) (void)r.F64();
  (void)r.U32();
  for (uint32_t k = 0; k < *contexts; ++k) (void)r.U32(), (void)r.Vector(), (void)r.Matrix();
  at.velocity_end = pos();
  return at;
}

std::string SetU32(std::string s, size_t at, uint32_t v) {
  std::memcpy(&s[at], &v, sizeof(v));
  return s;
}

void WriteFilter(const std::string& name, const FilterModel& model, int dims) {
  const std::string bytes = model.ToBytes();
  WriteFixture(name, bytes);
  auto loaded = FilterModel::FromBytes(bytes);
  ASSERT_TRUE(loaded.ok()) << name << ": " << loaded.status();
  WriteFixture(absl::StrCat(name, ".trace"), FilterTrace(**loaded, dims));
}

// An older layout cut from `body`, sealed, loaded by today's reader (it must accept it), traced.
void WriteLegacyFilter(const std::string& name, const std::string& body, int dims) {
  const std::string bytes = SealWithChecksum(body);
  auto loaded = FilterModel::FromBytes(bytes);
  ASSERT_TRUE(loaded.ok()) << name << ": " << loaded.status();
  WriteFixture(name, bytes);
  WriteFixture(absl::StrCat(name, ".trace"), FilterTrace(**loaded, dims));
}

void WriteLegacyDynamics(const FilterModel& model) {
  const std::string sealed = model.ToBytes();
  const std::string body(*OpenSealed(sealed, "fixture"));
  const FilterLayout at = Walk(body, true);
  const std::string v3 = SetU32(body.substr(0, at.velocity_end), at.dynamics_version, 3);
  const std::string v2 = SetU32(body.substr(0, at.contexts_end), at.dynamics_version, 2);
  const std::string v1 = SetU32(
      body.substr(0, at.horizon_end) + body.substr(at.start_end, at.contexts_end - at.start_end),
      at.dynamics_version, 1);
  WriteLegacyFilter("filter_dynamics.v2_dynamics_v3.tifflt", v3, 2);
  WriteLegacyFilter("filter_dynamics.v2_dynamics_v2.tifflt", v2, 2);
  WriteLegacyFilter("filter_dynamics.v2_dynamics_v1.tifflt", v1, 2);
}

void WriteLegacyFilterV1(const FilterModel& model) {
  const std::string sealed = model.ToBytes();
  std::string body(*OpenSealed(sealed, "fixture"));
  const FilterLayout at = Walk(body, false);
  body = SetU32(body, 6, 1);  // the version after the magic
  body.erase(at.family_flag, sizeof(uint32_t));
  WriteLegacyFilter("filter_lof.v1.tifflt", body, 2);
}

FilterSpec FeatureSpec(DetectorKind kind) {
  FilterSpec spec;
  spec.configuration = "comprehensive";
  spec.schema = SwarmMessageSchema();
  spec.detector.kind = kind;
  // Small models keep the fixtures small.
  spec.detector.n_estimators = 10;
  spec.detector.max_samples = 64;
  spec.detector.autoencoder_epochs = 5;
  spec.detector.seed = 3;
  return spec;
}

FilterSpec DynamicsSpec(int dims) {
  FilterSpec spec;
  spec.configuration = kDynamicsConfiguration;
  spec.schema = SwarmMessageSchema(dims);
  spec.detector.kind = DetectorKind::kDynamics;
  spec.recovery = RecoveryMethod::kModel;
  spec.resync_after = 50;
  return spec;
}

std::shared_ptr<const FilterModel> FitOrDie(const std::vector<Episode>& baseline,
                                            const FilterSpec& spec) {
  auto model = FilterModel::Fit(baseline, spec);
  EXPECT_TRUE(model.ok()) << model.status();
  return model.ok() ? *model : nullptr;
}

TEST(StoredFormatFixtures, DISABLED_WriteTraces) {
  if (std::getenv("TIF_WRITE_FORMAT_FIXTURES") == nullptr) {
    GTEST_SKIP() << "set TIF_WRITE_FORMAT_FIXTURES=1 to write the traces";
  }
  for (const FilterFixture& f : kFilterFixtures) {
    auto model = FilterModel::FromBytes(ReadFixture(f.file));
    ASSERT_TRUE(model.ok()) << f.file << ": " << model.status();
    WriteFixture(absl::StrCat(f.file, ".trace"), FilterTrace(**model, f.dims));
  }
  for (const char* file :
       {"trust_lof.v1.tifdet", "trust_iforest.v1.tifdet", "trust_autoencoder.v1.tifdet"}) {
    auto model = TrustModel::FromBytes(ReadFixture(file));
    ASSERT_TRUE(model.ok()) << file << ": " << model.status();
    WriteFixture(absl::StrCat(file, ".trace"), TrustTrace(**model));
  }
}

TEST(StoredFormatFixtures, DISABLED_WriteFixtures) {
  if (std::getenv("TIF_WRITE_FORMAT_FIXTURES") == nullptr) {
    GTEST_SKIP() << "set TIF_WRITE_FORMAT_FIXTURES=1 to write the fixtures";
  }
  const std::vector<Episode> small = Baseline(5, 50, 100, 2);
  auto lof = FitOrDie(small, FeatureSpec(DetectorKind::kLof));
  ASSERT_NE(lof, nullptr);
  WriteFilter("filter_lof.v2.tifflt", *lof, 2);
  WriteLegacyFilterV1(*lof);
  FilterSpec last_received = FeatureSpec(DetectorKind::kLof);
  last_received.temporal_reference = TemporalReference::kLastReceived;
  last_received.recovery = RecoveryMethod::kTrendExtrapolation;
  last_received.configuration = "spatial_aware";
  auto lr = FitOrDie(small, last_received);
  ASSERT_NE(lr, nullptr);
  WriteFilter("filter_lof_last_received.v2.tifflt", *lr, 2);
  auto forest = FitOrDie(small, FeatureSpec(DetectorKind::kIsolationForest));
  ASSERT_NE(forest, nullptr);
  WriteFilter("filter_iforest.v2.tifflt", *forest, 2);
  auto ae = FitOrDie(small, FeatureSpec(DetectorKind::kAutoencoder));
  ASSERT_NE(ae, nullptr);
  WriteFilter("filter_autoencoder.v2.tifflt", *ae, 2);

  for (const auto& [name, model] :
       {std::pair<const char*, const FilterModel*>{"trust_lof.v1.tifdet", lof.get()},
        {"trust_iforest.v1.tifdet", forest.get()},
        {"trust_autoencoder.v1.tifdet", ae.get()}}) {
    WriteFixture(name, model->trust_model().ToBytes());
    auto loaded = TrustModel::FromBytes(model->trust_model().ToBytes());
    ASSERT_TRUE(loaded.ok()) << loaded.status();
    WriteFixture(absl::StrCat(name, ".trace"), TrustTrace(**loaded));
  }

  auto dynamics = FitOrDie(Baseline(12, 120, 200, 2), DynamicsSpec(2));
  ASSERT_NE(dynamics, nullptr);
  WriteFilter("filter_dynamics.v2.tifflt", *dynamics, 2);
  WriteLegacyDynamics(*dynamics);
  auto dynamics_3d = FitOrDie(Baseline(12, 120, 300, 3), DynamicsSpec(3));
  ASSERT_NE(dynamics_3d, nullptr);
  WriteFilter("filter_dynamics_3d.v2.tifflt", *dynamics_3d, 3);

  MlpOptions o;
  o.input_size = 5;
  o.hidden_sizes = {8, 6};
  o.output_size = 3;
  o.hidden_activation = Activation::kRelu;
  auto mlp = Mlp::Create(o, 7);
  ASSERT_TRUE(mlp.ok());
  Eigen::MatrixXd x(30, 4);
  Uniform u(11);
  for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = u.Centered(3) + (i % 4);
  auto scaler = StandardScaler::Fit(x);
  ASSERT_TRUE(scaler.ok());
  RunningNormalizer normalizer(4, 5.0);
  normalizer.Update(x.transpose());
  normalizer.Update(2 * x.topRows(10).transpose());
  const auto write_part = [](const std::string& name, const auto& part, const std::string& trace) {
    ByteWriter w;
    part.Serialize(w);
    WriteFixture(name, w.data());
    WriteFixture(absl::StrCat(name, ".trace"), trace);
  };
  write_part("mlp.bin", *mlp, MlpTrace(*mlp));
  write_part("standard_scaler.bin", *scaler, ScalerTrace(*scaler));
  write_part("running_normalizer.bin", normalizer, NormalizerTrace(normalizer));
  write_part("message_schema_3d.bin", SwarmMessageSchema(3), SchemaTrace(SwarmMessageSchema(3)));
}

}  // namespace
}  // namespace tif
