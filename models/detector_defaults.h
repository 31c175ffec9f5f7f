// Every default of a detector spec, in one table: the library's option structs (FilterSpec,
// DetectorSpec, DynamicsOptions, MessageSchema), the proto conversion (proto/convert.cc, what a
// service request gets for a field it leaves out) and the Python package (checked equal by
// client/python/tests/test_defaults.py) all take them from here.
//
// Where the families differ the table says so, rather than one place silently disagreeing
// with another: re-synchronisation (resync_after) and the recovery differ by detector family;
// a spec that leaves resync_after to its family (the library's FilterSpec by default, a request
// without the field) gets its family's value, resolved in one place (WithFamilyDefaults,
// models/agent_filter.h). The default detector differs by entry point, and both are here: a
// request that names none gets the dynamics detector, the library's DetectorSpec the paper's LOF
// (its protocol, which tif-sim and the paper's comparisons reproduce).
#ifndef TIF_MODELS_DETECTOR_DEFAULTS_H_
#define TIF_MODELS_DETECTOR_DEFAULTS_H_

namespace tif::defaults {

// The detector when a service request names none, and the library's DetectorSpec's.
inline constexpr char kServiceDetectorKind[] = "dynamics";
inline constexpr char kLibraryDetectorKind[] = "lof";  // the paper's protocol
// What a request that names none gets: the recovery, by family, and the temporal reference.
inline constexpr char kDynamicsRecovery[] = "model";
inline constexpr char kFeatureRecovery[] = "historical_average";
inline constexpr char kTemporalReference[] = "last_trusted";

// The dynamics detector.
inline constexpr double kFalseAlarmBudget = 0.01;   // share of clean messages flagged
inline constexpr double kMaxConditionScale = 25;    // in d2: sensor noise up to 5x the baseline's
inline constexpr double kPlacementShare = 0.25;     // of the budget, for the placement evidence
inline constexpr int kDynamicsResyncAfter = 50;     // steps untrusted before re-acquiring

// The paper's feature detectors.
inline constexpr char kFeatureConfiguration[] = "comprehensive";
inline constexpr double kContamination = 0.05;  // share of normal data flagged
inline constexpr int kLofNeighbors = 20;
inline constexpr int kFeatureResyncAfter = 10;  // steps untrusted before re-synchronising

// Both families.
inline constexpr double kCalibrationFraction = 0.2;  // of the baseline episodes, held out
inline constexpr int kHistoryWindow = 5;             // trusted messages kept per sender

// The message schema.
inline constexpr int kSpatialDims = 2;
inline constexpr double kDt = 0.1;  // seconds between steps

}  // namespace tif::defaults

#endif  // TIF_MODELS_DETECTOR_DEFAULTS_H_
