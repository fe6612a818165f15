// Printing evaluation results: the paper's table layout, and JSON with every number.
#pragma once

#include <map>
#include <string>

#include "eval/metrics.h"

namespace mopt::eval {

// Scores in percent with two decimals, in the paper's column order, then STQ, VPQ and per-class
// rows.
std::string results_table(const Results& r, bool per_class);
// Every number as a fraction in [0, 1] (or a count), plus `info` (inputs, notes) under "info".
std::string results_json(const Results& r, const std::map<std::string, std::string>& info);

}  // namespace mopt::eval
