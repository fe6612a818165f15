// The whole public API of mopt in one include.
#pragma once

#include "mopt/datasets.h"
#include "mopt/error.h"
#include "mopt/model.h"
#include "mopt/panoptic.h"
#include "mopt/pipeline.h"
#include "mopt/postops.h"
#include "mopt/run.h"
#include "mopt/session.h"
#include "mopt/tensor.h"
