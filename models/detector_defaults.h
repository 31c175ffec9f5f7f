// Every default of a detector spec, in one table: the library's option structs (FilterSpec,
// DetectorSpec, DynamicsOptions, MessageSchema), the proto conversion (proto/convert.cc, what a
// service request gets for a field it leaves out) and the Python package (checked equal by
// client/python/tests/test_defaults.py) all take them from here.
//
// Where the families differ the table says so, rather than one place silently disagreeing
// with another: re-synchronisation (resync_after) and the recovery differ by detector family,
// and a request that names no detector gets the dynamics detector while the library's
// DetectorSpec keeps the paper's LOF (its protocol, which tif-sim and the paper's comparisons
// reproduce).
#ifndef TIF_MODELS_DETECTOR_DEFAULTS_H_
#define TIF_MODELS_DETECTOR_DEFAULTS_H_

namespace tif::defaults {

// The detector and its recovery when a service request names none.
inline constexpr char kServiceDetectorKind[] = "dynamics";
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
