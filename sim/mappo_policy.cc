#include "sim/mappo_policy.h"

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "models/byte_io.h"

namespace tif::sim {
namespace {
constexpr char kMagic[] = "TIFPOL";
constexpr char kWhat[] = "policy file";
}  // namespace

Eigen::VectorXd MappoPolicy::Act(int agent, const Eigen::VectorXd& observation) const {
  const Actor& a = actors_[agent];
  const Eigen::VectorXd z = a.observation_normalizer.Normalize(observation);
  return action_scale_ * a.network.Predict(z);
}

absl::Status MappoPolicy::CheckCompatible(const SwarmConfig& config) const {
  if (num_agents() != config.num_agents) {
    return absl::InvalidArgumentError(absl::StrCat("policy was trained for ", num_agents(),
                                                   " drones, the swarm has ", config.num_agents));
  }
  if (observation_size() != ObservationSize(config.num_agents)) {
    return absl::InvalidArgumentError(
        absl::StrCat("policy reads observations of ", observation_size(),
                     " values, the environment gives ", ObservationSize(config.num_agents)));
  }
  return absl::OkStatus();
}

std::string MappoPolicy::ToBytes() const {
  ByteWriter out;
  std::string body(kMagic);
  out.U32(kFormatVersion);
  out.U32(static_cast<uint32_t>(num_agents()));
  out.U32(static_cast<uint32_t>(observation_size()));
  out.U32(static_cast<uint32_t>(actors_.front().network.output_size()));
  out.F64(action_scale_);
  for (const Actor& a : actors_) {
    a.observation_normalizer.Serialize(out);
    a.network.Serialize(out);
    out.Vector(a.log_std);
  }
  body += out.data();
  return SealWithChecksum(std::move(body));
}

absl::StatusOr<MappoPolicy> MappoPolicy::FromBytes(absl::string_view bytes) {
  auto body = OpenSealed(bytes, kWhat);
  if (!body.ok()) return body.status();
  ByteReader r(*body, kWhat);
  if (auto s = r.ExpectMagic(kMagic); !s.ok()) return s;
  auto version = r.U32();
  if (!version.ok()) return version.status();
  if (*version != kFormatVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        "policy file has format version ", *version, ", this build reads version ", kFormatVersion));
  }
  auto agents = r.U32();
  if (!agents.ok()) return agents.status();
  auto obs_size = r.U32();
  if (!obs_size.ok()) return obs_size.status();
  auto action_size = r.U32();
  if (!action_size.ok()) return action_size.status();
  auto scale = r.F64();
  if (!scale.ok()) return scale.status();
  if (*agents < 1 || *agents > 64 || *action_size != kActionSize || !(*scale > 0)) {
    return r.Error(absl::StrCat("header says ", *agents, " agents, action size ", *action_size,
                                ", action scale ", *scale));
  }
  std::vector<Actor> actors;
  for (uint32_t i = 0; i < *agents; ++i) {
    auto norm = RunningNormalizer::Deserialize(r);
    if (!norm.ok()) return norm.status();
    auto net = Mlp::Deserialize(r);
    if (!net.ok()) return net.status();
    auto log_std = r.Vector();
    if (!log_std.ok()) return log_std.status();
    if (net->input_size() != static_cast<int>(*obs_size) || norm->size() != net->input_size() ||
        net->output_size() != static_cast<int>(*action_size) ||
        log_std->size() != static_cast<int>(*action_size)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "policy file: actor ", i, " has sizes (normalizer ", norm->size(), ", input ",
          net->input_size(), ", output ", net->output_size(), ") but the header says observation ",
          *obs_size, " and action ", *action_size));
    }
    actors.push_back(Actor{*std::move(norm), *std::move(net), *std::move(log_std)});
  }
  if (auto s = r.ExpectEnd(); !s.ok()) return s;
  return MappoPolicy(std::move(actors), *scale);
}

absl::StatusOr<MappoPolicy> MappoPolicy::LoadFile(const std::string& path) {
  auto bytes = ReadFile(path);
  if (!bytes.ok()) return bytes.status();
  auto policy = FromBytes(*bytes);
  if (!policy.ok()) {
    return absl::Status(policy.status().code(),
                        absl::StrCat(path, ": ", policy.status().message()));
  }
  return policy;
}

absl::Status MappoPolicy::SaveFile(const std::string& path) const {
  return WriteFileAtomically(path, ToBytes());
}

}  // namespace tif::sim
