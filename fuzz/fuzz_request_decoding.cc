// Request decoding and validation: the input is a sequence of length-prefixed protobuf messages
// of the service (Fit streams, Score, Filter and stream requests, selected by a tag byte),
// decoded and handed to the core exactly as the gRPC adapter does. Nothing may crash, hang or
// leak, whatever the bytes; a Fit that validates is fitted (the limits keep it small).
#include <cstddef>
#include <cstdint>

#include "google/protobuf/stubs/logging.h"
#include <memory>

#include "fuzz/fuzz_common.h"
#include "proto/convert.h"
#include "server/trust_core.h"
#include "tif/v1/trust_service.pb.h"

namespace {

tif::server::TrustCore& Core() {
  static tif::server::TrustCore* core = [] {
    tif::server::Limits limits;
    limits.max_agents = 8;
    limits.max_baseline_vectors = 600;
    limits.max_message_values = 16;
    limits.max_senders = 8;
    limits.max_frames_per_request = 8;
    auto* c = new tif::server::TrustCore(limits);
    auto model = tif::FilterModel::Fit(tif::fuzz::StraightFlights(6, 40), tif::fuzz::SmallSpec());
    if (!model.ok()) abort();
    if (!c->Install("s", "a", *model, 0).ok()) abort();
    return c;
  }();
  return *core;
}

}  // namespace

// Protobuf logs every string field with invalid UTF-8 it refuses; at fuzzing rates that is most
// of the time spent. The refusal itself is what is tested.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  tif::server::TrustCore& core = Core();
  tif::server::FitSession session(core.limits());
  bool fit_ok = true;
  size_t i = 0;
  while (i + 3 <= size) {
    const uint8_t tag = data[i];
    const size_t n = std::min<size_t>(size - i - 3, data[i + 1] | (data[i + 2] << 8));
    const uint8_t* body = data + i + 3;
    i += 3 + n;
    switch (tag % 5) {
      case 0: {
        tif::v1::FitRequest r;
        if (r.ParseFromArray(body, static_cast<int>(n)) && fit_ok) fit_ok = session.Add(r).ok();
        break;
      }
      case 1: {
        tif::v1::ScoreRequest r;
        if (r.ParseFromArray(body, static_cast<int>(n))) (void)core.Score(r);
        break;
      }
      case 2: {
        tif::v1::FilterRequest r;
        if (r.ParseFromArray(body, static_cast<int>(n))) (void)core.Filter(r);
        break;
      }
      case 3: {
        tif::v1::StreamFilterRequest r;
        if (r.ParseFromArray(body, static_cast<int>(n))) (void)core.StreamStep(r);
        break;
      }
      case 4: {
        tif::v1::DetectorSpec spec;
        if (spec.ParseFromArray(body, static_cast<int>(n))) (void)tif::convert::SpecFromProto(spec);
        break;
      }
    }
  }
  if (fit_ok && session.Finish().ok()) {
    auto fitted = core.FitModel(session);
    if (fitted.ok()) (void)core.Install(fitted->swarm, fitted->agent, fitted->model, 0);
  }
  return 0;
}
