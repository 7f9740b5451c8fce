// The lidar tests' helpers: the shared scratch folders, files and error checks.
#pragma once
#include "tests/support/files.h"
#include "tests/support/scratch.h"
