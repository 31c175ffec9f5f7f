// (--replay: the throughput of the C++ client on a flight of that shape, e.g. the one the Python
// package's benchmark writes, bench/python_stream_bench.py.)
//
// tif-flight: a recorded compromised flight and the C++ client's decisions on it, as JSON, for
// clients in other languages to reproduce bit for bit (client/python's parity test).
//
// It records clean baseline flights and one compromised flight of the pre-trained policy (open
// loop: each drone's inbox as received), fits every drone's default detector through the
// service, and runs the C++ TIF arm (client::ServiceFilter, the one tif-client evaluates) over
// the compromised flight. The JSON holds, with full double precision:
//   baseline: [episode][step][receiver][sender][value]  (the diagonal: the drone's own state)
//   flight:   [step][receiver][sender][value]
//   values:   [step][receiver][sender][value]  what the C++ client shows the policy
//   trusted:  [step][receiver][sender]          false where the service did not trust it
//   swarm, spec (the DetectorSpec in the protobuf JSON mapping)
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "client/trust_client.h"
#include "common/channel_security.h"
#include "common/file_io.h"
#include "google/protobuf/util/json_util.h"
#include "nlohmann/json.hpp"
#include "server/embedded_server.h"
#include "sim/baseline_recorder.h"
#include "sim/compromise.h"
#include "sim/mappo_policy.h"
#include "sim/swarm_env.h"

ABSL_FLAG(std::string, policy, "models/policy_3drones.tifp", "the pre-trained policy");
ABSL_FLAG(std::string, server, "", "trust service address; empty: run it in this process");
ABSL_FLAG(std::string, swarm, "flight-export", "swarm name the detectors are fitted under");
ABSL_FLAG(int, baseline_episodes, 10, "clean flights recorded for fitting");
ABSL_FLAG(uint64_t, baseline_seed, 200000, "seed of the first clean flight");
ABSL_FLAG(uint64_t, flight_seed, 700000, "seed of the compromised flight");
ABSL_FLAG(std::string, type, "offset",
          "compromise type: noise, offset, freeze, random, drift, ar1, gauss_all, replay, spoof, "
          "mimic (their parameters at sim/compromise.h's defaults)");
ABSL_FLAG(double, rate, 0.2, "compromise rate");
ABSL_FLAG(std::string, process, "bursts", "compromise process: independent, bursts or takeover");
ABSL_FLAG(std::string, out, "flight.json", "where to write the JSON");
ABSL_FLAG(std::string, replay, "",
          "instead: read a JSON of this shape (baseline and flight, any swarm size), fit it and "
          "stream the flight through the C++ client for --seconds, and print messages per second");
ABSL_FLAG(double, seconds, 5.0, "replay: how long to stream");

namespace tif::client {
namespace {

using nlohmann::json;

json Values(const Eigen::VectorXd& v) {
  json out = json::array();
  for (Eigen::Index k = 0; k < v.size(); ++k) out.push_back(v(k));
  return out;
}

// The swarm's inboxes at each step of one recorded episode (frames per receiver).
std::vector<std::vector<sim::Inbox>> Inboxes(const sim::SwarmBaseline& recorded, int episode) {
  const int n = static_cast<int>(recorded.size());
  const size_t steps = recorded[0][episode].size();
  std::vector<std::vector<sim::Inbox>> out(steps, std::vector<sim::Inbox>(n));
  for (size_t t = 0; t < steps; ++t) {
    for (int i = 0; i < n; ++i) {
      const Frame& f = recorded[i][episode][t];
      sim::Inbox& inbox = out[t][i];
      inbox.messages.resize(n);
      inbox.messages[i].payload = f.own;
      for (size_t k = 0; k < f.senders.size(); ++k) {
        inbox.messages[f.senders[k]].payload = f.messages[k];
      }
    }
  }
  return out;
}

json InboxJson(const std::vector<sim::Inbox>& step) {
  json out = json::array();
  for (const auto& inbox : step) {
    json row = json::array();
    for (const auto& m : inbox.messages) row.push_back(Values(m.payload));
    out.push_back(row);
  }
  return out;
}

// Inboxes from the JSON layout [step][receiver][sender][value].
std::vector<std::vector<sim::Inbox>> InboxesFromJson(const json& steps) {
  std::vector<std::vector<sim::Inbox>> out;
  for (const auto& step : steps) {
    std::vector<sim::Inbox> inboxes;
    for (const auto& row : step) {
      sim::Inbox inbox;
      for (const auto& values : row) {
        sim::ReceivedMessage m;
        const auto v = values.get<std::vector<double>>();
        m.payload = Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
        inbox.messages.push_back(std::move(m));
      }
      inboxes.push_back(std::move(inbox));
    }
    out.push_back(std::move(inboxes));
  }
  return out;
}

// --server, or an embedded server started into `embedded` when it is empty.
std::string ServerAddress(std::unique_ptr<server::EmbeddedServer>& embedded) {
  if (!absl::GetFlag(FLAGS_server).empty()) return absl::GetFlag(FLAGS_server);
  embedded = std::make_unique<server::EmbeddedServer>();
  return embedded->address();
}

int Replay(TrustClient& client, const std::string& swarm) {
  auto text = ReadFile(absl::GetFlag(FLAGS_replay));
  if (!text.ok()) {
    std::fprintf(stderr, "tif-flight: --replay: %s\n", text.status().ToString().c_str());
    return 1;
  }
  json in;
  try {
    in = json::parse(*text);
    const auto flight = InboxesFromJson(in.at("flight"));
    const int n = static_cast<int>(flight.at(0).size());
    std::vector<std::vector<Episode>> baseline(n);
    for (const auto& episode : in.at("baseline")) {
      const auto steps = InboxesFromJson(episode);
      for (int i = 0; i < n; ++i) {
        Episode e;
        for (size_t t = 0; t < steps.size(); ++t) {
          e.push_back(sim::FrameFromInbox(static_cast<int64_t>(t), i, steps[t][i]));
        }
        baseline[i].push_back(std::move(e));
      }
    }
    for (int i = 0; i < n; ++i) {
      auto fitted = client.Fit(swarm, "drone_" + std::to_string(i), SwarmDetectorSpec(),
                               baseline[i]);
      if (!fitted.ok()) {
        std::fprintf(stderr, "tif-flight: fit drone_%d: %s\n", i,
                     fitted.status().ToString().c_str());
        return 1;
      }
    }
    ServiceFilter filter(&client, swarm);
    const auto started = std::chrono::steady_clock::now();
    const auto seconds = [&] {
      return std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    };
    int64_t steps = 0;
    while (seconds() < absl::GetFlag(FLAGS_seconds)) {
      for (size_t t = 0; t < flight.size(); ++t) {
        auto inboxes = flight[t];
        if (auto s = filter.Filter(static_cast<int>(t), inboxes); !s.ok()) {
          std::fprintf(stderr, "tif-flight: step %zu: %s\n", t, s.ToString().c_str());
          return 1;
        }
        ++steps;
      }
    }
    const double elapsed = seconds();
    std::printf("tif-flight: replay of %d drones: %lld swarm steps in %.2f s, %.0f messages/s\n",
                n, static_cast<long long>(steps), elapsed,
                static_cast<double>(steps) * n * (n - 1) / elapsed);
  } catch (const json::exception& e) {
    std::fprintf(stderr, "tif-flight: --replay: not a flight JSON (baseline, flight): %s\n",
                 e.what());
    return 1;
  }
  return 0;
}

// The compromise the flags ask for, checked against the swarm it is to fly in.
absl::StatusOr<sim::CompromiseSpec> CompromiseFromFlags(const sim::SwarmConfig& config) {
  auto type = sim::CompromiseTypeByName(absl::GetFlag(FLAGS_type));
  auto process = sim::CompromiseProcessByName(absl::GetFlag(FLAGS_process));
  if (!type.ok() || !process.ok()) return !type.ok() ? type.status() : process.status();
  sim::CompromiseSpec compromise;
  compromise.type = *type;
  compromise.process = *process;
  compromise.rate = absl::GetFlag(FLAGS_rate);
  compromise.dt = config.dt;
  if (auto s = sim::ValidateCompromiseForSwarm(compromise, config.num_agents); !s.ok()) return s;
  return compromise;
}

// The first `episodes` episodes of a baseline: per episode, per step, every drone's inbox.
json BaselineJson(const sim::SwarmBaseline& baseline, int episodes) {
  json out = json::array();
  for (int e = 0; e < episodes; ++e) {
    json episode = json::array();
    for (const auto& step : Inboxes(baseline, e)) episode.push_back(InboxJson(step));
    out.push_back(episode);
  }
  return out;
}

// Runs the recorded flight through the service, step by step, into out["flight"] (what came),
// out["values"] (what the policy would see) and out["trusted"]; false (after saying why) on an
// error. `steps` and `untrusted` count the steps and the messages not trusted.
bool FilterFlight(TrustClient& client, const std::string& swarm, const sim::SwarmBaseline& flight,
                  json& out, int& steps, int& untrusted) {
  out["flight"] = json::array();
  out["values"] = json::array();
  out["trusted"] = json::array();
  ServiceFilter filter(&client, swarm);
  int& step = steps;
  for (auto& inboxes : Inboxes(flight, 0)) {
    out["flight"].push_back(InboxJson(inboxes));
    if (auto s = filter.Filter(step, inboxes); !s.ok()) {
      std::fprintf(stderr, "tif-flight: step %d: %s\n", step, s.ToString().c_str());
      return false;
    }
    out["values"].push_back(InboxJson(inboxes));
    json trusted = json::array();
    for (const auto& inbox : inboxes) {
      json row = json::array();
      for (const auto& m : inbox.messages) {
        row.push_back(!m.flagged);
        untrusted += m.flagged ? 1 : 0;
      }
      trusted.push_back(row);
    }
    out["trusted"].push_back(trusted);
    ++step;
  }
  return true;
}

// The --policy file, if it flies `config` (tif-flight flies the default swarm).
absl::StatusOr<sim::MappoPolicy> PolicyFor(const sim::SwarmConfig& config) {
  auto policy = sim::MappoPolicy::LoadFile(absl::GetFlag(FLAGS_policy));
  if (!policy.ok()) return policy.status();
  if (auto s = policy->CheckCompatible(config); !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(s.message(), " (tif-flight flies the default swarm)"));
  }
  return policy;
}

int Run() {
  if (!absl::GetFlag(FLAGS_replay).empty()) {
    std::unique_ptr<server::EmbeddedServer> embedded;
    TrustClient client(ServerAddress(embedded));
    return Replay(client, absl::GetFlag(FLAGS_swarm));
  }
  const sim::SwarmConfig config;
  auto policy = PolicyFor(config);
  if (!policy.ok()) {
    std::fprintf(stderr, "tif-flight: --policy: %s\n", policy.status().ToString().c_str());
    return 1;
  }
  auto compromise = CompromiseFromFlags(config);
  if (!compromise.ok()) {
    std::fprintf(stderr, "tif-flight: %s\n", compromise.status().ToString().c_str());
    return 1;
  }
  auto baseline = sim::RecordBaseline(config, *policy, {}, absl::GetFlag(FLAGS_baseline_episodes),
                                      absl::GetFlag(FLAGS_baseline_seed));
  auto flight = sim::RecordBaseline(
      config, *policy,
      [&] { return std::make_unique<sim::CompromisedChannel>(*compromise); }, 1,
      absl::GetFlag(FLAGS_flight_seed));
  if (!baseline.ok() || !flight.ok()) {
    std::fprintf(stderr, "tif-flight: recording: %s\n",
                 (!baseline.ok() ? baseline.status() : flight.status()).ToString().c_str());
    return 1;
  }
  std::unique_ptr<server::EmbeddedServer> embedded;
  TrustClient client(ServerAddress(embedded));
  const std::string swarm = absl::GetFlag(FLAGS_swarm);
  const tif::v1::DetectorSpec spec = SwarmDetectorSpec();
  const int n = static_cast<int>(baseline->size());
  for (int i = 0; i < n; ++i) {
    auto fitted = client.Fit(swarm, "drone_" + std::to_string(i), spec, (*baseline)[i]);
    if (!fitted.ok()) {
      std::fprintf(stderr, "tif-flight: fit drone_%d: %s\n", i, fitted.status().ToString().c_str());
      return 1;
    }
  }
  json out;
  out["swarm"] = swarm;
  std::string spec_json;
  (void)google::protobuf::util::MessageToJsonString(spec, &spec_json);
  out["spec"] = json::parse(spec_json);
  out["baseline"] = BaselineJson(*baseline, absl::GetFlag(FLAGS_baseline_episodes));
  int step = 0;
  int untrusted = 0;
  if (!FilterFlight(client, swarm, *flight, out, step, untrusted)) return 1;
  if (auto s = WriteFileAtomically(absl::GetFlag(FLAGS_out), out.dump()); !s.ok()) {
    std::fprintf(stderr, "tif-flight: --out: %s\n", s.ToString().c_str());
    return 1;
  }
  std::printf("tif-flight: %d steps of %d drones, %d messages not trusted, written to %s\n", step,
              n, untrusted, absl::GetFlag(FLAGS_out).c_str());
  return 0;
}

}  // namespace
}  // namespace tif::client

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "tif-flight [flags]: a compromised flight and the C++ client's decisions on it, as JSON");
  absl::ParseCommandLine(argc, argv);
  return tif::client::Run();
}
