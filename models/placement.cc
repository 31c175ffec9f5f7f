#include "models/placement.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "models/formation_frame.h"
#include "models/order_statistics.h"
#include "models/stored_format.h"

namespace tif {
namespace {

using Columns = Eigen::Map<const Eigen::MatrixXd>;  // samples (SampleColumns)

// Squared Mahalanobis distances of the samples (columns) from `mean` under `covariance`.
std::vector<double> DistancesOf(const Columns& xs, const Eigen::VectorXd& mean,
                                const Eigen::LDLT<Eigen::MatrixXd>& covariance) {
  std::vector<double> d2(static_cast<size_t>(xs.cols()));
  Eigen::VectorXd u;
  for (Eigen::Index i = 0; i < xs.cols(); ++i) {
    u = xs.col(i) - mean;
    d2[i] = Mahalanobis(covariance, u);
  }
  return d2;
}

// The moments of the samples, twice dropping the farthest 5% under the previous estimate.
SampleMoments TrimmedMoments(const Columns& xs) {
  std::vector<bool> keep(static_cast<size_t>(xs.cols()), true);
  SampleMoments m = FlooredMoments(xs, &keep);
  for (int pass = 0; pass < 2; ++pass) {
    const std::vector<double> d2 = DistancesOf(xs, m.mean, m.covariance.ldlt());
    const double cut = ConformalQuantile(d2, 0.05);
    for (size_t i = 0; i < d2.size(); ++i) keep[i] = d2[i] <= cut;
    m = FlooredMoments(xs, &keep);
  }
  return m;
}

// What the slot holds of a message: its position and velocity relative to the receiver, in the
// sender's formation frame. The velocity is there because a genuine drone's controller answers
// its offset from the slot: displaced one way, it moves back, so offset and relative velocity
// are correlated over the baseline and the joint spread says which velocities go with which
// offsets. A lie that walks away from the slot at a steady velocity (a spoof, a mimic) shows a
// velocity that does not correct its offset, which the positions alone see only once the offset
// is large. `dims` is the slot's size: p (position only, as models stored before kept it) or 2p.
bool SlotVector(const MessageSchema& schema, const Eigen::VectorXd& message,
                const Eigen::VectorXd& own, bool world, int dims, Eigen::VectorXd& out) {
  const int p = schema.spatial_dims;
  // Scratch per thread: the detector takes this for every trusted message.
  thread_local Eigen::VectorXd r, v;
  if (!RelativePosition(schema, message, own, world, r)) return false;
  if (dims == p) {
    out = r;
    return true;
  }
  if (!RelativeVelocity(schema, message, own, world, v)) return false;
  out.resize(2 * p);
  out << r, v;
  return true;
}

// The 99th percentile (the largest of fewer than 100 values).
double Upper(std::vector<double> values) {
  const double q = ConformalQuantile(values, 0.01);
  if (std::isfinite(q) || values.empty()) return q;
  return *std::max_element(values.begin(), values.end());
}

}  // namespace

PlacementEvidence PlacementEvidence::Fit(const MessageSchema& schema,
                                         const std::vector<LinkSequence>& fit,
                                         const std::vector<LinkSequence>& calibration,
                                         const std::vector<std::pair<int, bool>>& frames,
                                         double alarm_share) {
  PlacementEvidence out;
  if (!(alarm_share > 0) || !schema.has_kinematics()) return out;
  const int dims = 2 * schema.spatial_dims;
  std::map<int, bool> world_of(frames.begin(), frames.end());
  std::map<int, std::vector<double>> relative;  // per sender, the samples one after the other
  std::map<int, std::vector<int64_t>> ages;
  Eigen::VectorXd r;
  for (const LinkSequence& s : fit) {
    const auto frame = world_of.find(s.sender);
    if (frame == world_of.end()) continue;
    for (size_t i = 0; i < s.messages.size() && i < s.own.size(); ++i) {
      if (s.own[i] == nullptr ||
          !SlotVector(schema, s.messages[i], *s.own[i], frame->second, dims, r)) {
        continue;
      }
      AppendSample(r, relative[s.sender]);
      ages[s.sender].push_back(s.steps[i] - s.steps[0]);
    }
  }
  std::vector<std::pair<int64_t, double>> samples;
  for (const auto& [sender, flat] : relative) {
    const Columns xs = SampleColumns(flat, dims);
    if (xs.cols() < 20 * dims) continue;
    SampleMoments m = TrimmedMoments(xs);
    Slot slot{sender, world_of[sender], std::move(m.mean), std::move(m.covariance), {}};
    slot.ldlt = slot.covariance.ldlt();
    const std::vector<double> d2 = DistancesOf(xs, slot.mean, slot.ldlt);
    for (size_t i = 0; i < d2.size(); ++i) samples.emplace_back(ages[sender][i], d2[i]);
    out.slots_.push_back(std::move(slot));
  }
  if (samples.size() < 1000) return PlacementEvidence();
  out.FitAgeScales(std::move(samples));
  if (!(out.reference_ > 0) || !std::isfinite(out.reference_)) return PlacementEvidence();
  // The alarm is a far tail of the sums: without kMinExceedances clean messages beyond it the
  // quantile is a guess (a few calibration flights, each with its own formation), and a guess
  // too low costs more false alarms than the one-step test's whole budget.
  CalibrationRun run = out.RunCalibration(schema, calibration.empty() ? fit : calibration);
  if (static_cast<double>(run.sums.size()) * alarm_share < kMinExceedances) {
    return PlacementEvidence();
  }
  out.alarm_ = ConformalQuantile(std::move(run.sums), alarm_share);
  if (!std::isfinite(out.alarm_)) return PlacementEvidence();
  out.levels_ = ConditionLevels::Fit(std::move(run.logs), std::move(run.levels));
  return out;
}

void PlacementEvidence::FitAgeScales(std::vector<std::pair<int64_t, double>> samples) {
  // Settled: past kAges, or, for shorter flights, their second half.
  int64_t last = 0;
  for (const auto& s : samples) last = std::max(last, s.first);
  const int64_t settled_from = std::min<int64_t>(kAges + 1, last / 2 + 1);
  std::vector<std::vector<double>> by_age(kAges);
  std::vector<double> settled;
  for (const auto& [age, d2] : samples) {
    if (age >= settled_from) {
      settled.push_back(d2);
    } else if (age >= 1) {
      by_age[age - 1].push_back(d2);
    }
  }
  reference_ = Upper(settled);
  age_scale_.assign(kAges, 1.0);
  for (int a = 0; a < kAges; ++a) {
    if (!by_age[a].empty()) age_scale_[a] = std::max(1.0, Upper(by_age[a]) / reference_);
  }
  // Non-increasing: a later age is never judged more loosely than an earlier one.
  for (int a = kAges - 2; a >= 0; --a) age_scale_[a] = std::max(age_scale_[a], age_scale_[a + 1]);
  if (!std::all_of(age_scale_.begin(), age_scale_.end(),
                   [](double s) { return std::isfinite(s); })) {
    age_scale_.assign(kAges, 1.0);
  }
}

PlacementEvidence::CalibrationRun PlacementEvidence::RunCalibration(
    const MessageSchema& schema, const std::vector<LinkSequence>& calibration) const {
  CalibrationRun run;
  const Eigen::VectorXd no_own;
  for (const LinkSequence& s : calibration) {
    if (FindSlot(s.sender) == nullptr) continue;
    double sum = 0;
    ResidualWindow window;
    for (size_t i = 0; i < s.messages.size(); ++i) {
      const Eigen::VectorXd& own = i < s.own.size() && s.own[i] != nullptr ? *s.own[i] : no_own;
      const double d = Distance(schema, s.sender, s.steps[i] - s.steps[0], s.messages[i], own);
      sum = Next(sum, d);  // the alarm is still unset (infinite): the ceiling does not bind
      if (i > 0) run.sums.push_back(sum);
      if (d < 0) continue;
      window.Add(d);
      run.logs.push_back(std::log(std::clamp(d, 1e-300, 1e300)));
      if (const auto level = window.Level(WindowCap())) run.levels.push_back(*level);
    }
  }
  return run;
}

const PlacementEvidence::Slot* PlacementEvidence::FindSlot(int sender) const {
  const auto it = std::lower_bound(slots_.begin(), slots_.end(), sender,
                                   [](const Slot& s, int id) { return s.sender < id; });
  return it == slots_.end() || it->sender != sender ? nullptr : &*it;
}

double PlacementEvidence::AgeScale(int64_t age) const {
  if (age < 1 || age_scale_.empty()) return 1;
  return age <= static_cast<int64_t>(age_scale_.size()) ? age_scale_[age - 1] : 1;
}

double PlacementEvidence::Distance(const MessageSchema& schema, int sender, int64_t age,
                                   const Eigen::VectorXd& message,
                                   const Eigen::VectorXd& own) const {
  const Slot* slot = FindSlot(sender);
  if (slot == nullptr) return -1;
  thread_local Eigen::VectorXd r;  // scratch per thread (SlotVector)
  if (!SlotVector(schema, message, own, slot->world_frame, static_cast<int>(slot->mean.size()),
                  r)) {
    return -1;
  }
  r -= slot->mean;
  return Mahalanobis(slot->ldlt, r) / AgeScale(age);
}

double PlacementEvidence::Next(double sum, double distance) const {
  if (!(distance >= 0) || !(reference_ > 0)) return sum;
  const double k = reference_;
  const double next = std::max(0.0, sum + std::min(distance, kCap * k) - k);
  return std::min(next, alarm_ + kCeiling * k);
}

size_t PlacementEvidence::MemoryBytes() const {
  size_t doubles = age_scale_.size();
  // The mean, the covariance and its factorisation (the factor and D).
  for (const Slot& s : slots_) doubles += s.mean.size() + 2 * s.covariance.size() + s.mean.size();
  return sizeof(*this) + slots_.size() * sizeof(Slot) + sizeof(double) * doubles;
}

template <typename Fields, typename Self>
void PlacementEvidence::StoredFields(Fields& f, Self& self) {
  f.Field("placement reference", self.reference_);
  f.Field("placement alarm", self.alarm_);
  f.Field("placement level reference", self.levels_.reference);
  f.Field("placement level trigger", self.levels_.trigger);
  f.Field("placement level margin", self.levels_.margin);
  f.Field("placement age scales", self.age_scale_);
  f.Sequence("placement slots", self.slots_, 1000000, [&f](auto& slot) {
    f.Field("placement slot sender", slot.sender);
    f.Field("placement slot frame", slot.world_frame);
    f.Field("placement slot mean", slot.mean);
    f.Field("placement slot covariance", slot.covariance);
  });
}

void PlacementEvidence::Serialize(ByteWriter& w) const {
  FieldWriter f(w);
  StoredFields(f, *this);
}

absl::Status PlacementEvidence::CheckStored(ByteReader& r, const MessageSchema& schema) {
  if (!std::isfinite(levels_.reference) || !(levels_.trigger >= 0) ||
      !(levels_.margin >= 0 && levels_.margin < 100)) {
    return r.Error("placement condition levels are truncated or out of range");
  }
  const bool scales_ok = std::all_of(age_scale_.begin(), age_scale_.end(),
                                     [](double s) { return std::isfinite(s) && s >= 1; });
  if (!(reference_ >= 0) || !std::isfinite(reference_) || !(alarm_ >= 0) ||
      age_scale_.size() > 100000 || !scales_ok) {
    return r.Error("placement evidence fields are out of range");
  }
  const int p = schema.spatial_dims;
  for (size_t k = 0; k < slots_.size(); ++k) {
    Slot& s = slots_[k];
    s.ldlt = s.covariance.ldlt();
    const Eigen::Index dims = s.mean.size();  // position only (stored before), or with velocity
    if ((dims != p && dims != 2 * p) || s.covariance.rows() != dims ||
        s.covariance.cols() != dims ||
        !s.mean.allFinite() || !s.covariance.allFinite() || s.ldlt.info() != Eigen::Success ||
        !(s.ldlt.vectorD().array() > 0).all() || (k > 0 && s.sender <= slots_[k - 1].sender)) {
      return r.Error("placement slot is malformed");
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<PlacementEvidence> PlacementEvidence::Deserialize(ByteReader& r,
                                                                 const MessageSchema& schema) {
  PlacementEvidence out;
  FieldReader f(r);
  StoredFields(f, out);
  if (!f.ok()) return f.status();
  if (auto s = out.CheckStored(r, schema); !s.ok()) return s;
  return out;
}

}  // namespace tif
