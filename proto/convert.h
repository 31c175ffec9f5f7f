// Conversions between the service contract (tif.v1 messages) and the engine's types
// (models/), with every default of the contract filled in and every field checked. Their own
// small target, so a client needs neither the server nor its internals to speak the contract.
#ifndef TIF_PROTO_CONVERT_H_
#define TIF_PROTO_CONVERT_H_

#include "absl/status/statusor.h"
#include "models/agent_filter.h"
#include "tif/v1/trust_service.pb.h"

namespace tif::convert {

// The engine's spec for a contract spec, defaults filled in. INVALID_ARGUMENT naming the field
// ("spec.schema", "spec.kind", ...) for anything the engine would refuse.
absl::StatusOr<FilterSpec> SpecFromProto(const tif::v1::DetectorSpec& spec);
// Every field set, so a client sees the defaults it was given.
tif::v1::DetectorSpec SpecToProto(const FilterSpec& spec);
// No checks: the engine validates frames against its schema where they are used.
Frame FrameFromProto(const tif::v1::Frame& frame);
tif::v1::Frame FrameToProto(const Frame& frame);

}  // namespace tif::convert

#endif  // TIF_PROTO_CONVERT_H_
