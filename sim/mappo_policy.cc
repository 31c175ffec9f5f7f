#include "sim/mappo_policy.h"

#include <optional>

#include "absl/strings/str_cat.h"
#include "common/file_io.h"
#include "models/byte_io.h"
#include "models/stored_format.h"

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

namespace {

constexpr SealedFormat kPolicyFile{kMagic, kWhat, MappoPolicy::kFormatVersion, 1};

// A policy file's header, after the magic and the format version.
struct PolicyHeader {
  uint32_t agents = 0;
  uint32_t dims = 2;  // version 1 is a per-drone 2D policy
  uint32_t shared = 0;
  uint32_t obs_size = 0;
  uint32_t action_size = 0;
  double scale = 0;
};

// An actor as read, before its sizes are checked against the header.
struct StoredActor {
  RunningNormalizer observation_normalizer;
  std::optional<Mlp> network;
  Eigen::VectorXd log_std;
};

// The stored fields, in order (models/stored_format.h): the header, then each actor's.
template <typename Fields, typename Header>
void HeaderFields(Fields& f, Header& h) {
  f.Field("agents", h.agents);
  if (f.version() >= 2) {
    f.Field("spatial dimensions", h.dims);
    f.Field("shared actor", h.shared);
  }
  f.Field("observation size", h.obs_size);
  f.Field("action size", h.action_size);
  f.Field("action scale", h.scale);
}

template <typename Fields, typename A>
void ActorFields(Fields& f, A& actor) {
  f.Part("observation normalizer", actor.observation_normalizer);
  f.Part("actor network", actor.network);
  f.Field("log std", actor.log_std);
}

absl::Status CheckHeader(const PolicyHeader& h, ByteReader& r) {
  if (h.agents < 1 || h.agents > 64 || (h.dims != 2 && h.dims != 3) || h.shared > 1 ||
      h.action_size != static_cast<uint32_t>(ActionSize(static_cast<int>(h.dims))) ||
      !(h.scale > 0)) {
    return r.Error(absl::StrCat("header says ", h.agents, " agents, ", h.dims,
                                " dimensions, shared ", h.shared, ", action size ", h.action_size,
                                ", action scale ", h.scale,
                                "; expected 1..64 agents, 2 or 3 dimensions, shared 0 or 1, "
                                "one action per dimension, a positive scale"));
  }
  return absl::OkStatus();
}

absl::Status CheckActor(const PolicyHeader& h, size_t i, const StoredActor& a) {
  const uint32_t input_size = h.obs_size + (h.shared ? h.agents : 0);
  const Mlp& net = *a.network;
  if (net.input_size() != static_cast<int>(input_size) ||
      a.observation_normalizer.size() != net.input_size() ||
      net.output_size() != static_cast<int>(h.action_size) ||
      a.log_std.size() != static_cast<int>(h.action_size)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "policy file: actor ", i, " has sizes (normalizer ", a.observation_normalizer.size(),
        ", input ", net.input_size(), ", output ", net.output_size(),
        ") but the header says input ", input_size, " and action ", h.action_size));
  }
  return absl::OkStatus();
}

}  // namespace

std::string MappoPolicy::ToBytes() const {
  const PolicyHeader header{static_cast<uint32_t>(num_agents()),
                            static_cast<uint32_t>(spatial_dims()),
                            shared() ? 1u : 0u,
                            static_cast<uint32_t>(observation_size()),
                            static_cast<uint32_t>(actors_.front().network.output_size()),
                            action_scale_};
  return Seal(kPolicyFile, [&](FieldWriter& f) {
    HeaderFields(f, header);
    for (const Actor& a : actors_) ActorFields(f, a);
  });
}

absl::StatusOr<MappoPolicy> MappoPolicy::FromBytes(absl::string_view bytes) {
  PolicyHeader header;
  std::vector<Actor> actors;
  auto status = Unseal(kPolicyFile, bytes, [&](FieldReader& f) -> absl::Status {
    HeaderFields(f, header);
    if (!f.ok()) return f.status();
    if (auto s = CheckHeader(header, f.bytes()); !s.ok()) return s;
    const uint32_t num_actors = header.shared ? 1 : header.agents;
    for (uint32_t i = 0; i < num_actors; ++i) {
      StoredActor a;
      ActorFields(f, a);
      if (!f.ok()) return f.status();
      if (auto s = CheckActor(header, i, a); !s.ok()) return s;
      actors.push_back(
          Actor{std::move(a.observation_normalizer), *std::move(a.network), std::move(a.log_std)});
    }
    return absl::OkStatus();
  });
  if (!status.ok()) return status;
  return MappoPolicy(std::move(actors), header.scale,
                     PolicyLayout{static_cast<int>(header.agents), static_cast<int>(header.dims),
                                  header.shared == 1});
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
