#include "models/features.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace tif {
namespace {

constexpr uint32_t kAllGroups = kTemporal | kMotion | kInterAgent | kFormation | kAnomaly;
constexpr FeatureGroup kGroupOrder[] = {kTemporal, kMotion, kInterAgent, kFormation, kAnomaly};

}  // namespace

const std::vector<FeatureConfiguration>& NamedConfigurations() {
  static const auto* configurations = new std::vector<FeatureConfiguration>{
      {"comprehensive", kTemporal | kMotion | kInterAgent | kFormation},
      {"temporal_only", kTemporal},
      {"spatial_temporal", kTemporal | kMotion},
      {"spatial_aware", kTemporal | kMotion | kFormation},
      {"temporal_inter_agent", kTemporal | kInterAgent},
      {"formation_motion", kFormation | kMotion},
      {"motion_only", kMotion},
      {"full_suite", kAllGroups},
      {"anomaly_patterns_only", kAnomaly},
      {"inter_agent_only", kInterAgent},
      {"spatial_inter_agent", kInterAgent | kFormation},
      {"formation_only", kFormation},
  };
  return *configurations;
}

absl::StatusOr<FeatureConfiguration> ConfigurationByName(const std::string& name) {
  std::vector<std::string> names;
  for (const auto& c : NamedConfigurations()) {
    if (c.name == name) return c;
    names.push_back(c.name);
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown feature configuration '", name,
                                                 "', expected one of: ",
                                                 absl::StrJoin(names, ", ")));
}

Eigen::Vector2d FrameHeading(const MessageSchema& schema, const Eigen::VectorXd* own,
                             const std::vector<Eigen::VectorXd>& messages) {
  constexpr double kMinSpeed = 0.05;
  if (!schema.has_kinematics()) return Eigen::Vector2d::UnitX();
  Eigen::Vector2d v = Eigen::Vector2d::Zero();
  if (own != nullptr && own->size() == schema.message_size) {
    v = own->segment<2>(schema.velocity_offset);
  } else {
    for (const auto& m : messages) v += m.segment<2>(schema.velocity_offset);
    if (!messages.empty()) v /= static_cast<double>(messages.size());
  }
  const double speed = v.norm();
  return speed > kMinSpeed ? Eigen::Vector2d(v / speed) : Eigen::Vector2d::UnitX();
}

int FeatureExtractor::GroupDimension(uint32_t group, const MessageSchema& schema, int num_others) {
  switch (group) {
    case kTemporal:
      return schema.message_size + 1;
    case kMotion:
    case kFormation:
      return 2;
    case kInterAgent:
      return num_others + 3;
    case kAnomaly:
      return schema.has_kinematics() ? 3 : 2;
    default:
      return 0;
  }
}

absl::StatusOr<FeatureExtractor> FeatureExtractor::Create(
    const FeatureConfiguration& configuration, const MessageSchema& schema, int num_others) {
  if (auto s = ValidateSchema(schema); !s.ok()) return s;
  if (configuration.groups == 0 || (configuration.groups & ~kAllGroups) != 0) {
    return absl::InvalidArgumentError(absl::StrCat("feature configuration '", configuration.name,
                                                   "' has invalid group mask ",
                                                   configuration.groups));
  }
  if ((configuration.groups & (kMotion | kFormation)) && !schema.has_kinematics()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "feature configuration '", configuration.name,
        "' uses motion or formation features, which need schema.position_offset and "
        "schema.velocity_offset"));
  }
  if ((configuration.groups & kInterAgent) && num_others < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "feature configuration '", configuration.name,
        "' uses inter-agent features, which need at least one other message per frame"));
  }
  if (num_others < 0 || num_others > 4096) {
    return absl::InvalidArgumentError(absl::StrCat("num_others is ", num_others,
                                                   ", expected 0..4096"));
  }
  int dimension = 0;
  for (FeatureGroup g : kGroupOrder) {
    if (configuration.groups & g) dimension += GroupDimension(g, schema, num_others);
  }
  return FeatureExtractor(configuration, schema, num_others, dimension);
}

std::vector<std::string> FeatureExtractor::FeatureNames() const {
  std::vector<std::string> names;
  const uint32_t groups = configuration_.groups;
  if (groups & kTemporal) {
    names.push_back("T.change_norm");
    for (int i = 0; i < schema_.message_size; ++i) names.push_back(absl::StrCat("T.delta[", i, "]"));
  }
  if (groups & kMotion) {
    names.push_back("M.speed");
    names.push_back("M.position_discrepancy");
  }
  if (groups & kInterAgent) {
    for (int k = 0; k < num_others_; ++k) names.push_back(absl::StrCat("I.sorted_distance[", k, "]"));
    names.push_back("I.mean");
    names.push_back("I.max");
    names.push_back("I.min");
  }
  if (groups & kFormation) {
    names.push_back("F.centroid_distance");
    names.push_back("F.velocity_alignment");
  }
  if (groups & kAnomaly) {
    names.push_back("A.variance");
    names.push_back("A.extreme_ratio");
    if (schema_.has_kinematics()) names.push_back("A.position_velocity_ratio");
  }
  return names;
}

namespace {

// The inter-agent group at out(at...): the sorted distances to the others, their mean, max and
// min. Returns the index after it.
int ExtractInterAgent(const MessageContext& context, Eigen::Ref<Eigen::VectorXd> out, int at) {
  const Eigen::VectorXd& m = *context.message;
  double* distances = out.data() + at;
  const int k = static_cast<int>(context.others.size());
  for (int j = 0; j < k; ++j) distances[j] = (m - *context.others[j]).norm();
  std::sort(distances, distances + k);
  double sum = 0;
  for (int j = 0; j < k; ++j) sum += distances[j];
  at += k;
  out(at++) = sum / k;
  out(at++) = distances[k - 1];
  out(at++) = distances[0];
  return at;
}

// The formation group at out(at...): the distance to the swarm's centroid and the alignment
// with its mean velocity. Returns the index after it.
int ExtractFormation(const MessageSchema& schema, const MessageContext& context,
                     Eigen::Ref<Eigen::VectorXd> out, int at) {
  const Eigen::VectorXd& m = *context.message;
  const int dims = schema.spatial_dims;
  const auto p = m.segment(schema.position_offset, dims);
  const auto v = m.segment(schema.velocity_offset, dims);
  Eigen::VectorXd centroid = p;
  Eigen::VectorXd mean_velocity = v;
  for (const Eigen::VectorXd* o : context.others) {
    centroid += o->segment(schema.position_offset, dims);
    mean_velocity += o->segment(schema.velocity_offset, dims);
  }
  const double count = 1.0 + context.others.size();
  centroid /= count;
  mean_velocity /= count;
  out(at++) = (p - centroid).norm();
  const double nv = v.norm();
  const double nm = mean_velocity.norm();
  out(at++) = (nv < 1e-6 || nm < 1e-6) ? 1.0 : v.dot(mean_velocity) / (nv * nm);
  return at;
}

}  // namespace

void FeatureExtractor::Extract(const MessageContext& context,
                               Eigen::Ref<Eigen::VectorXd> out) const {
  const Eigen::VectorXd& m = *context.message;
  const Eigen::VectorXd& r = context.reference != nullptr ? *context.reference : m;
  const double gap = static_cast<double>(std::max<int64_t>(1, context.steps_since_reference));
  const uint32_t groups = configuration_.groups;
  const int dims = schema_.spatial_dims;
  int at = 0;

  if (groups & kTemporal) {
    Eigen::VectorXd delta = (m - r) / gap;
    if (schema_.has_kinematics()) {
      const double c = context.heading.x(), s = context.heading.y();
      for (int offset : {schema_.position_offset, schema_.velocity_offset}) {
        const double x = delta(offset), y = delta(offset + 1);
        delta(offset) = c * x + s * y;
        delta(offset + 1) = -s * x + c * y;
      }
    }
    out(at++) = delta.norm();
    out.segment(at, delta.size()) = delta;
    at += static_cast<int>(delta.size());
  }
  if (groups & kMotion) {
    const auto p = m.segment(schema_.position_offset, dims);
    const auto v = m.segment(schema_.velocity_offset, dims);
    const auto p_ref = r.segment(schema_.position_offset, dims);
    const auto v_ref = r.segment(schema_.velocity_offset, dims);
    out(at++) = v.norm();
    out(at++) = ((p - p_ref) / gap - v_ref * schema_.dt).norm();
  }
  if (groups & kInterAgent) at = ExtractInterAgent(context, out, at);
  if (groups & kFormation) at = ExtractFormation(schema_, context, out, at);
  if (groups & kAnomaly) {
    const double mean = m.mean();
    out(at++) = (m.array() - mean).square().mean();
    const Eigen::ArrayXd abs = m.array().abs();
    out(at++) = abs.maxCoeff() / (abs.mean() + 1e-9);
    if (schema_.has_kinematics()) {
      const auto p = m.segment(schema_.position_offset, dims);
      const auto v = m.segment(schema_.velocity_offset, dims);
      out(at++) = p.norm() / (v.norm() + 1e-3);
    }
  }
}

}  // namespace tif
