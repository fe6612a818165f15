// The file `mopt eval --partial` writes and `--merge` reads: one shard's per-sequence statistics
// (eval/metrics.h's Partial) as JSON. Doubles are written with round-trip precision, so merged
// shards give the same bits as one run.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "eval/metrics.h"

namespace mopt::eval {

std::string partial_json(const Partial& partial);
// Throws mopt::Error naming `where` (the file) and the field on a malformed file.
Partial parse_partial(const std::string& text, const std::string& where);
// Adds `from`'s sequences to `into` (empty `into`: takes everything). Throws naming `where` when a
// sequence is in both, or the class sets or options differ.
void merge_partial(Partial& into, const Partial& from, const std::string& where);

nlohmann::json options_to_json(const Options& o);

}  // namespace mopt::eval
