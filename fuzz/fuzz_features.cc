// Feature extraction on arbitrary values: the input picks a configuration of the paper's
// Table 2 and a schema, then fills the message, the reference, the other messages and the
// heading with arbitrary doubles (NaN, Inf and denormals included; the service validates
// messages before this point, but the extractor must stay memory-safe on anything).
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "models/features.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 4) return 0;
  const auto& configurations = tif::NamedConfigurations();
  const tif::FeatureConfiguration& configuration = configurations[data[0] % configurations.size()];
  tif::MessageSchema schema;
  schema.message_size = 1 + data[1] % 12;
  schema.spatial_dims = 2 + data[2] % 2;
  schema.position_offset = (data[3] & 1) ? 0 : -1;
  schema.velocity_offset = (data[3] & 2) ? schema.spatial_dims : -1;
  schema.dt = 0.1;
  const int num_others = 1 + (data[3] >> 2) % 6;
  auto extractor = tif::FeatureExtractor::Create(configuration, schema, num_others);
  if (!extractor.ok()) return 0;
  size_t at = 4;
  auto next = [&]() {
    double v = 0;
    if (at + sizeof(double) <= size) {
      std::memcpy(&v, data + at, sizeof(double));
      at += sizeof(double);
    }
    return v;
  };
  auto vector = [&]() {
    Eigen::VectorXd v(schema.message_size);
    for (int i = 0; i < v.size(); ++i) v(i) = next();
    return v;
  };
  const Eigen::VectorXd message = vector(), reference = vector();
  std::vector<Eigen::VectorXd> others;
  for (int k = 0; k < num_others; ++k) others.push_back(vector());
  tif::MessageContext context;
  context.message = &message;
  context.reference = (data[3] & 0x80) ? &reference : nullptr;
  context.steps_since_reference = 1 + (data[2] >> 1) % 20;
  for (const auto& o : others) context.others.push_back(&o);
  context.heading = tif::FrameHeading(schema, &others[0], others);
  Eigen::VectorXd out(extractor->dimension());
  extractor->Extract(context, out);
  return 0;
}
