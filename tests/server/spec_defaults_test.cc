// What a service request gets for every field it leaves out is models/detector_defaults.h's
// value, per detector family, and the library's specs resolve the family's defaults the same way.
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "models/detector_defaults.h"
#include "proto/convert.h"

namespace tif::convert {
namespace {

tif::v1::DetectorSpec WithSchema(const std::string& kind) {
  tif::v1::DetectorSpec p;
  p.set_kind(kind);
  p.mutable_schema()->set_message_size(4);
  p.mutable_schema()->set_position_offset(0);
  p.mutable_schema()->set_velocity_offset(2);
  return p;
}

TEST(SpecDefaultsTest, ARequestNamingNoDetectorGetsTheDynamicsDefaults) {
  auto spec = SpecFromProto(WithSchema(""));
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(DetectorKindName(spec->detector.kind), defaults::kServiceDetectorKind);
  EXPECT_EQ(spec->configuration, kDynamicsConfiguration);
  EXPECT_EQ(RecoveryMethodName(spec->recovery), defaults::kDynamicsRecovery);
  EXPECT_EQ(spec->resync_after, defaults::kDynamicsResyncAfter);
  EXPECT_EQ(spec->detector.false_alarm_budget, defaults::kFalseAlarmBudget);
  EXPECT_EQ(spec->detector.max_condition_scale, defaults::kMaxConditionScale);
  EXPECT_EQ(spec->detector.placement_share, defaults::kPlacementShare);
  EXPECT_EQ(spec->calibration_fraction, defaults::kCalibrationFraction);
  EXPECT_EQ(spec->history_window, defaults::kHistoryWindow);
  EXPECT_EQ(TemporalReferenceName(spec->temporal_reference), defaults::kTemporalReference);
  EXPECT_EQ(spec->schema.spatial_dims, defaults::kSpatialDims);
  EXPECT_EQ(spec->schema.dt, defaults::kDt);
}

TEST(SpecDefaultsTest, AFeatureDetectorGetsTheFeatureDefaults) {
  auto spec = SpecFromProto(WithSchema("lof"));
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->configuration, defaults::kFeatureConfiguration);
  EXPECT_EQ(RecoveryMethodName(spec->recovery), defaults::kFeatureRecovery);
  EXPECT_EQ(spec->resync_after, defaults::kFeatureResyncAfter);
  EXPECT_EQ(spec->detector.contamination, defaults::kContamination);
  EXPECT_EQ(spec->detector.n_neighbors, defaults::kLofNeighbors);
  // The library's own spec structs have the same feature-family values.
  const FilterSpec library = WithFamilyDefaults(FilterSpec());
  EXPECT_EQ(library.configuration, spec->configuration);
  EXPECT_EQ(library.resync_after, spec->resync_after);
  EXPECT_EQ(library.detector.contamination, spec->detector.contamination);
  EXPECT_EQ(library.history_window, spec->history_window);
  EXPECT_EQ(DynamicsOptions().resync_after, defaults::kDynamicsResyncAfter);
}

// A library spec naming a family gets that family's value from the table, as a request naming it
// does.
TEST(SpecDefaultsTest, TheLibraryResolvesEachFamilysDefaultsAsTheServiceDoes) {
  for (const auto& [kind, name] : kDetectorKindNames) {
    const int family = kind == DetectorKind::kDynamics ? defaults::kDynamicsResyncAfter
                                                       : defaults::kFeatureResyncAfter;
    FilterSpec library;
    library.detector.kind = kind;
    EXPECT_EQ(WithFamilyDefaults(library).resync_after, family) << name;
    auto service = SpecFromProto(WithSchema(std::string(name)));
    ASSERT_TRUE(service.ok()) << name << ": " << service.status();
    EXPECT_EQ(service->resync_after, family) << name;
  }
}

// The entry points' default detectors differ on purpose, and the table states both.
TEST(SpecDefaultsTest, TheLibrarysDefaultDetectorIsTheTablesPapersLof) {
  EXPECT_EQ(DetectorKindName(DetectorSpec().kind), defaults::kLibraryDetectorKind);
  EXPECT_EQ(DetectorKindName(FilterSpec().detector.kind), defaults::kLibraryDetectorKind);
  EXPECT_STREQ(defaults::kLibraryDetectorKind, "lof") << "the paper's protocol";
}

// Leaving the field out is how a request asks for the family's value; a negative one is refused,
// not taken for the library's "family default".
TEST(SpecDefaultsTest, ANegativeResyncAfterIsRefused) {
  tif::v1::DetectorSpec p = WithSchema("dynamics");
  p.set_resync_after(kResyncAfterFamilyDefault);
  auto spec = SpecFromProto(p);
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(spec.status().message()), ::testing::HasSubstr("spec.resync_after"));
  p.set_resync_after(0);
  ASSERT_TRUE(SpecFromProto(p).ok());
  EXPECT_EQ(SpecFromProto(p)->resync_after, 0);
}

}  // namespace
}  // namespace tif::convert
