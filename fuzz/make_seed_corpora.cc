// Writes the committed seed corpora of the fuzz targets (fuzz/corpus/<target>/): valid inputs
// of each kind, so fuzzing starts from the shapes the service really sees.
//   build-fuzz/bin/make_seed_corpora fuzz/corpus
#include <cstdio>
#include <filesystem>
#include <string>

#include "common/file_io.h"
#include "fuzz/fuzz_common.h"
#include "proto/convert.h"
#include "tif/v1/trust_service.pb.h"

namespace {

// The framing of fuzz_request_decoding: tag, 16-bit little-endian length, bytes.
std::string Framed(uint8_t tag, const google::protobuf::Message& m) {
  const std::string bytes = m.SerializeAsString();
  std::string out;
  out.push_back(static_cast<char>(tag));
  out.push_back(static_cast<char>(bytes.size() & 0xff));
  out.push_back(static_cast<char>((bytes.size() >> 8) & 0xff));
  return out + bytes;
}

void Write(const std::string& dir, const std::string& name, const std::string& bytes) {
  std::filesystem::create_directories(dir);
  if (!tif::WriteFileAtomically(dir + "/" + name, bytes).ok()) {
    std::fprintf(stderr, "cannot write %s/%s\n", dir.c_str(), name.c_str());
    std::exit(1);
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seed_corpora OUT_DIR\n");
    return 2;
  }
  const std::string out = argv[1];
  const auto flights = tif::fuzz::StraightFlights(6, 40);
  // Requests: a whole small Fit stream, then Score, Filter and a stream step on agent s/a.
  {
    std::string fit;
    tif::v1::FitRequest header;
    header.mutable_header()->set_swarm("s");
    header.mutable_header()->set_agent("b");
    auto* spec = header.mutable_header()->mutable_spec();
    spec->mutable_schema()->set_message_size(4);
    spec->mutable_schema()->set_position_offset(0);
    spec->mutable_schema()->set_velocity_offset(2);
    fit += Framed(0, header);
    for (int e = 0; e < 3; ++e) {
      for (int t = 0; t < 40; t += 2) {
        tif::v1::FitRequest r;
        r.mutable_frame()->set_episode(e);
        *r.mutable_frame()->mutable_frame() = tif::convert::FrameToProto(flights[e][t]);
        fit += Framed(0, r);
      }
    }
    Write(out + "/fuzz_request_decoding", "fit_stream", fit);
    tif::v1::ScoreRequest score;
    score.set_swarm("s");
    score.set_agent("a");
    *score.mutable_frame() = tif::convert::FrameToProto(flights[1][3]);
    tif::v1::FilterRequest filter;
    filter.set_swarm("s");
    filter.set_agent("a");
    *filter.mutable_frame() = score.frame();
    tif::v1::StreamFilterRequest stream;
    stream.set_swarm("s");
    stream.set_reset(true);
    auto* f = stream.add_frames();
    f->set_agent("a");
    *f->mutable_frame() = score.frame();
    Write(out + "/fuzz_request_decoding", "score_filter_stream",
          Framed(1, score) + Framed(2, filter) + Framed(3, stream) + Framed(4, *spec));
    // The same requests as REST calls: method byte, path, newline, JSON body.
    Write(out + "/fuzz_rest", "score", std::string(1, 0) + "swarms/s/agents/a:score\n" +
                                           R"({"frame": {"step": 3, "own": [0, 0, 1, 0], )"
                                           R"("messages": [{"sender": 1, "values": [0, 2, 1, 0]}]}})");
    Write(out + "/fuzz_rest", "get", std::string(1, 1) + "swarms/s/agents/a");
    Write(out + "/fuzz_rest", "list", std::string(1, 1) + "detectors");
    Write(out + "/fuzz_rest", "fit", std::string(1, 0) + "swarms/s/agents/c:fit\n" +
                                         R"({"spec": {"schema": {"messageSize": 4}}, "frames": []})");
    Write(out + "/fuzz_rest", "stream", std::string(1, 0) + "swarms/s:streamStep\n" +
                                            R"({"reset": true, "frames": [{"agent": "a", "frame": {}}]})");
  }
  // A real sealed model, as the server stores it.
  auto model = tif::FilterModel::Fit(flights, tif::fuzz::SmallSpec());
  if (!model.ok()) return 1;
  Write(out + "/fuzz_detector_decoding", "lof_comprehensive", (*model)->ToBytes());
  // Feature inputs: every configuration over the swarm schema with ordinary values.
  for (int c = 0; c < 12; ++c) {
    std::string bytes = {static_cast<char>(c), 3, 0, static_cast<char>(3 | (2 << 2) | 0x80)};
    for (int i = 0; i < 4 * 5; ++i) {
      const double v = 0.5 * i - 3;
      bytes.append(reinterpret_cast<const char*>(&v), sizeof v);
    }
    Write(out + "/fuzz_features", "configuration_" + std::to_string(c), bytes);
  }
  std::printf("seed corpora written to %s\n", out.c_str());
  return 0;
}
