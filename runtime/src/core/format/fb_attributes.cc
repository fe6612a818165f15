// The FlatBuffers mapping of the op attributes: the two functions are generated from
// graphs/schema/mopt.fbs (fb_attributes.inc, graphs/schema/gen_attributes.py); the helpers they
// call are here.
#include "core/format/fb_attributes.h"

#include <string>

#include "mopt/error.h"

namespace mopt::format {

namespace {

// An enum field's value, checked against the schema's range (a corrupt file can hold any byte).
template <typename E>
E enum_value(int v, int max, const char* field) {
  if (v < 0 || v > max) throw Error(std::string(field) + ": unknown value " + std::to_string(v));
  return static_cast<E>(v);
}

FusedActivation act(fb::Activation a, float slope) {
  const int v = static_cast<int>(a);
  if (v < 0 || v > static_cast<int>(Activation::Sigmoid))
    throw Error("unknown activation " + std::to_string(v));
  return {static_cast<Activation>(v), slope};
}

Padding pad(int t, int l, int b, int r) { return {t, l, b, r}; }

template <typename T>
std::vector<T> vec(const flatbuffers::Vector<T>* v, const char* field) {
  check_aligned(v, field);
  return v ? std::vector<T>(v->begin(), v->end()) : std::vector<T>{};
}

}  // namespace

#include "fb_attributes.inc"

}  // namespace mopt::format
