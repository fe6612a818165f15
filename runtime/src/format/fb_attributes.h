// Conversion between the FlatBuffers OpAttributes union and the in-memory Attributes.
#pragma once

#include <flatbuffers/flatbuffers.h>

#include "graph/attributes.h"
#include "mopt_generated.h"

namespace mopt::format {

// Throws mopt::Error (without file/node prefix) for an unknown or missing union member.
Attributes attributes_from_fb(const fb::Node& node);

// Writes `attrs` into `fbb`; sets `type` to the union tag.
flatbuffers::Offset<void> attributes_to_fb(flatbuffers::FlatBufferBuilder& fbb, const Attributes& attrs,
                                           fb::OpAttributes& type);

}  // namespace mopt::format
