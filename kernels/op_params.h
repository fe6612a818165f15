// Parameters of the kernels, one struct per op: what the graph's attributes hold and what the
// reference and fast kernels take. The structs and their enums are generated from the op tables of
// graphs/schema/mopt.fbs (graphs/schema/gen_attributes.py, at build time): an attribute is added
// by editing the schema. Neutral: no graph types, so kernels/ stands below runtime/src.
#pragma once

#include "op_attributes.h"
