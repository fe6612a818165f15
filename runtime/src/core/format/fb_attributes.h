// Conversion between the FlatBuffers OpAttributes union and the in-memory Attributes.
#pragma once

#include <flatbuffers/flatbuffers.h>

#include <cstdint>
#include <string>

#include "core/graph/attributes.h"
#include "mopt/error.h"
#include "mopt_generated.h"

namespace mopt::format {

// FlatBuffers' verifier (Debian's 2.0) checks a vector's length field, not the alignment of its
// elements: a corrupt file can place a vector of 8-byte values at an address that is only 4-byte
// aligned, and reading it is undefined behaviour. Throws mopt::Error naming `what` then.
template <typename T>
void check_aligned(const flatbuffers::Vector<T>* v, const std::string& what) {
  if (v && reinterpret_cast<uintptr_t>(v->data()) % alignof(T) != 0)
    throw Error(what + ": misaligned vector of " + std::to_string(sizeof(T)) +
                "-byte values (corrupt file)");
}

// Throws mopt::Error (without file/node prefix) for an unknown or missing union member.
Attributes attributes_from_fb(const fb::Node& node);

// Writes `attrs` into `fbb`; sets `type` to the union tag.
flatbuffers::Offset<void> attributes_to_fb(flatbuffers::FlatBufferBuilder& fbb,
                                           const Attributes& attrs, fb::OpAttributes& type);

}  // namespace mopt::format
