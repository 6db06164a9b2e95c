// Tests that need the set-up's default model (synth/default_models.h) skip without it.
#pragma once

#include <gtest/gtest.h>

#include "synth/default_models.h"

#define EMBODY_REQUIRE_DEFAULT_MODEL()                                       \
  do {                                                                       \
    if (!::embody::loadedDefaultModel())                                     \
      GTEST_SKIP() << "no default model at " << ::embody::defaultModelPath() \
                   << ": scripts/setup.sh builds it";                        \
  } while (0)
