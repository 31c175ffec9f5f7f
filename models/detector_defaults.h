// The default detector's defaults, in one place: the library's option structs, the proto
// conversion and the API's documentation all take them from here.
#ifndef TIF_MODELS_DETECTOR_DEFAULTS_H_
#define TIF_MODELS_DETECTOR_DEFAULTS_H_

namespace tif::defaults {

inline constexpr double kFalseAlarmBudget = 0.01;   // share of clean messages flagged
inline constexpr double kMaxConditionScale = 25;    // in d2: sensor noise up to 5x the baseline's
inline constexpr double kPlacementShare = 0.25;     // of the budget, for the placement evidence

}  // namespace tif::defaults

#endif  // TIF_MODELS_DETECTOR_DEFAULTS_H_
