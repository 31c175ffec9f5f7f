#include "sim/mappo_policy.h"

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "models/byte_io.h"

namespace tif::sim {
namespace {
constexpr char kMagic[] = "TIFPOL";
constexpr char kWhat[] = "policy file";
}  // namespace

Eigen::VectorXd SharedActorInput(const Eigen::VectorXd& observation, int agent, int num_agents) {
  Eigen::VectorXd input = Eigen::VectorXd::Zero(observation.size() + num_agents);
  input.head(observation.size()) = observation;
  input(observation.size() + agent) = 1.0;
  return input;
}

Eigen::MatrixXd SharedActorInput(const Eigen::MatrixXd& observations, int agent, int num_agents) {
  Eigen::MatrixXd input = Eigen::MatrixXd::Zero(observations.rows() + num_agents,
                                                observations.cols());
  input.topRows(observations.rows()) = observations;
  input.row(observations.rows() + agent).setOnes();
  return input;
}

Eigen::VectorXd MappoPolicy::Act(int agent, const Eigen::VectorXd& observation) const {
  const Actor& a = actor(agent);
  const Eigen::VectorXd z = a.observation_normalizer.Normalize(
      shared() ? SharedActorInput(observation, agent, num_agents()) : observation);
  return action_scale_ * a.network.Predict(z);
}

absl::Status MappoPolicy::CheckCompatible(const SwarmConfig& config) const {
  if (num_agents() != config.num_agents) {
    return absl::InvalidArgumentError(absl::StrCat("policy was trained for ", num_agents(),
                                                   " drones, the swarm has ", config.num_agents));
  }
  if (spatial_dims() != config.spatial_dims) {
    return absl::InvalidArgumentError(absl::StrCat("policy was trained in ", spatial_dims(),
                                                   "D, the swarm flies in ",
                                                   config.spatial_dims, "D"));
  }
  const int expected = ObservationSize(config.num_agents, config.spatial_dims);
  if (observation_size() != expected) {
    return absl::InvalidArgumentError(absl::StrCat("policy reads observations of ",
                                                   observation_size(),
                                                   " values, the environment gives ", expected));
  }
  return absl::OkStatus();
}

std::string MappoPolicy::ToBytes() const {
  ByteWriter out;
  std::string body(kMagic);
  out.U32(kFormatVersion);
  out.U32(static_cast<uint32_t>(num_agents()));
  out.U32(static_cast<uint32_t>(spatial_dims()));
  out.U32(shared() ? 1 : 0);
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

namespace {

// A policy file's header, after the magic and the format version.
struct PolicyHeader {
  uint32_t agents = 0;
  uint32_t dims = 2;
  uint32_t shared = 0;
  uint32_t obs_size = 0;
  uint32_t action_size = 0;
  double scale = 0;
};

absl::StatusOr<PolicyHeader> ReadHeader(ByteReader& r, uint32_t version) {
  PolicyHeader h;
  auto agents = r.U32();
  if (!agents.ok()) return agents.status();
  h.agents = *agents;
  if (version >= 2) {  // version 1 is a per-drone 2D policy
    auto d = r.U32();
    if (!d.ok()) return d.status();
    auto s = r.U32();
    if (!s.ok()) return s.status();
    h.dims = *d;
    h.shared = *s;
  }
  auto obs_size = r.U32();
  if (!obs_size.ok()) return obs_size.status();
  auto action_size = r.U32();
  if (!action_size.ok()) return action_size.status();
  auto scale = r.F64();
  if (!scale.ok()) return scale.status();
  h.obs_size = *obs_size;
  h.action_size = *action_size;
  h.scale = *scale;
  if (h.agents < 1 || h.agents > 64 || (h.dims != 2 && h.dims != 3) || h.shared > 1 ||
      h.action_size != static_cast<uint32_t>(ActionSize(static_cast<int>(h.dims))) ||
      !(h.scale > 0)) {
    return r.Error(absl::StrCat("header says ", h.agents, " agents, ", h.dims,
                                " dimensions, shared ", h.shared, ", action size ", h.action_size,
                                ", action scale ", h.scale,
                                "; expected 1..64 agents, 2 or 3 dimensions, shared 0 or 1, "
                                "one action per dimension, a positive scale"));
  }
  return h;
}

}  // namespace

absl::StatusOr<MappoPolicy> MappoPolicy::FromBytes(absl::string_view bytes) {
  auto body = OpenSealed(bytes, kWhat);
  if (!body.ok()) return body.status();
  ByteReader r(*body, kWhat);
  if (auto s = r.ExpectMagic(kMagic); !s.ok()) return s;
  auto version = r.U32();
  if (!version.ok()) return version.status();
  if (*version != 1 && *version != kFormatVersion) {
    return absl::FailedPreconditionError(absl::StrCat("policy file has format version ", *version,
                                                      ", this build reads versions 1 and ",
                                                      kFormatVersion));
  }
  auto header = ReadHeader(r, *version);
  if (!header.ok()) return header.status();
  const uint32_t agents = header->agents, dims = header->dims, shared = header->shared;
  const uint32_t action_size = header->action_size;
  const uint32_t input_size = header->obs_size + (shared ? agents : 0);
  const uint32_t num_actors = shared ? 1 : agents;
  std::vector<Actor> actors;
  for (uint32_t i = 0; i < num_actors; ++i) {
    auto norm = RunningNormalizer::Deserialize(r);
    if (!norm.ok()) return norm.status();
    auto net = Mlp::Deserialize(r);
    if (!net.ok()) return net.status();
    auto log_std = r.Vector();
    if (!log_std.ok()) return log_std.status();
    if (net->input_size() != static_cast<int>(input_size) || norm->size() != net->input_size() ||
        net->output_size() != static_cast<int>(action_size) ||
        log_std->size() != static_cast<int>(action_size)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "policy file: actor ", i, " has sizes (normalizer ", norm->size(), ", input ",
          net->input_size(), ", output ", net->output_size(), ") but the header says input ",
          input_size, " and action ", action_size));
    }
    actors.push_back(Actor{*std::move(norm), *std::move(net), *std::move(log_std)});
  }
  if (auto s = r.ExpectEnd(); !s.ok()) return s;
  return MappoPolicy(std::move(actors), header->scale,
                     PolicyLayout{static_cast<int>(agents), static_cast<int>(dims), shared == 1});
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
